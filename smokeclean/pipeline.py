"""The filter pipeline: range split, then each enabled stage on its band, then the merge.

:func:`run` reads like the stage table of the design: it splits the cloud into bands, runs the
enabled stages of :data:`smokeclean.stages.REGISTRY` in order on the points of their band that
are still kept, and records which stage removed each point. Nothing is moved or dropped:
:class:`Result` holds one stage code per input point, and ``result.clean`` / ``result.smoke``
are the two sides of one mask.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.config import AUTO, INTENSITY_FIELDS, Config, resolve
from smokeclean.errors import EmptyCloudError, InputError, MissingFieldError
from smokeclean.filters.range import range_inclination
from smokeclean.stages import BEYOND_R_MAX, KEPT, REGISTRY, Partition, ScanView, Stage
from smokeclean.stages.range_split import NAME as SPLIT_NAME
from smokeclean.stages.range_split import RangeSplit, split_ranges

# Stages whose details carry the run's intensity threshold (``threshold``, ``branch``).
THRESHOLD_STAGES = ("aerosol", "intensity")
# What the caller knows about where the sensor was: "sensor" (a scan in its sensor frame, origin
# at 0), "unknown" (a map without a trajectory) or an (N, 3) array of per-point sensor origins.
Origins = str | np.ndarray


def preload(config: Config | None = None) -> None:
    """Import the lazily imported dependencies of the stages ``config`` enables (default: of
    every stage) now: scipy's submodules take up to seconds on a busy machine, so that a timed
    run or a forked worker does not pay for them. :func:`run` calls it before its clock starts,
    so the first scan of a process reports the stages' time, not the imports'."""
    stages = REGISTRY if config is None else [s for s in REGISTRY
                                              if getattr(config, s.name).enabled]
    for name in dict.fromkeys(m for s in stages for m in s.imports):
        importlib.import_module(name)


@dataclass(frozen=True)
class StageReport:
    """What one stage did in one run. ``candidates``: the indices of the points it saw."""

    name: str
    code: int
    band: str
    points_in: int
    removed: int
    milliseconds: float
    details: object | None = None
    notes: tuple[str, ...] = ()
    skipped: str | None = None
    warnings: tuple[str, ...] = ()
    candidates: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False,
                                   compare=False)


@dataclass
class Result(Partition):
    """What a run found: a stage code per input point and the report of every stage."""

    cloud: Cloud
    stage: np.ndarray  # uint8 per input point: 0 kept, else STAGE_NAMES[code] removed it
    split: RangeSplit
    stages: list[StageReport]
    config: Config
    notes: list[str]
    warnings: list[str]
    milliseconds: float
    no_return_points: int
    intensity_field: str | None = None  # the field read as intensity (None: the cloud has none)

    @property
    def preset(self) -> str:
        """The preset the config was built from (``config.modified()`` says if it was changed)."""
        return self.config.base

    @property
    def r_min_m(self) -> float | None:
        return self.split.r_min_m

    @property
    def r_max_m(self) -> float | None:
        return self.split.r_max_m

    def clean_as(self, kind):
        """The kept points as ``kind``: the object given to :func:`clean` (or one like it) gives
        its own kind and layout back (see :func:`smokeclean.interop.like`)."""
        from smokeclean.interop import like

        return like(self.clean, kind)

    def smoke_as(self, kind):
        """The removed points as ``kind`` (see :meth:`clean_as`)."""
        from smokeclean.interop import like

        return like(self.smoke, kind)

    def report(self, name: str) -> StageReport | None:
        """The report of stage ``name`` if it ran in this run."""
        return next((s for s in self.stages if s.name == name), None)

    def threshold_stage(self) -> StageReport | None:
        """The report of the stage that set this run's intensity threshold: ``aerosol`` (the
        default's) or ``intensity`` (the paper's), whichever ran."""
        return next((r for r in self.stages if r.name in THRESHOLD_STAGES), None)



def clean(cloud, preset: str | None = None, config=None, **overrides) -> Result:
    """Clean ``cloud`` with a preset (default: ``default``), optionally a config (object, mapping,
    YAML path) and overrides ``<section>_<option>=value``, e.g. ``clean(c, doscor_radius_m=0.1)``.

    ``cloud`` is a Cloud or any object :func:`smokeclean.interop.as_cloud` takes (an (N, 3) or
    (N, 4) array, a structured array, a dict of arrays, an Open3D PointCloud);
    :meth:`Result.clean_as` gives the result back in its kind.
    """
    from smokeclean.interop import as_cloud, is_legacy_open3d

    _, resolved = resolve(preset, config, overrides)
    try:
        return run(as_cloud(cloud), resolved)
    except MissingFieldError as error:
        if error.field != "intensity" or not is_legacy_open3d(cloud):
            raise
        raise MissingFieldError("intensity", error.available, "a legacy Open3D PointCloud holds "
                                "none: read the file with open3d.t.io.read_point_cloud, which "
                                "keeps every field, or use a preset without intensity stages "
                                "(ror, sor, dror, dsor)") from None


def run(cloud: Cloud, config: Config, *, origins: Origins = "sensor",
        guard_all: bool = True, empty_ok: bool = False) -> Result:
    """Run the pipeline of ``config`` on ``cloud``; see the module docstring and :data:`Origins`.

    ``guard_all``: a stage that would remove every point of its band is passed through. A tile
    of a map is run without it (a tile sees only part of the band); the map checks it once.
    ``empty_ok``: a cloud of 0 points gives an empty result (a session's empty scan) instead of
    an EmptyCloudError (what ``filter`` says).
    """
    preload(config)
    started = time.perf_counter()
    if empty_ok and len(cloud) == 0:
        nothing = np.zeros(0, dtype=bool)
        split = RangeSplit({"close": nothing, "long": nothing, "all": nothing}, nothing, None,
                           None, float("nan"))
        return Result(cloud, np.zeros(0, np.uint8), split, [], config, [],
                      ["the cloud holds 0 points; nothing was tested"], 0.0, 0,
                      intensity_field(cloud, config))
    return run_prepared(prepare(cloud, config, origins), guard_all=guard_all,
                        started=started)


def run_prepared(prepared: Prepared, *, stages: list[Stage] | None = None,
                 codes: np.ndarray | None = None, guard_all: bool = True,
                 started: float | None = None) -> Result:
    """:func:`run` on a prepared input: ``stages`` (default: every enabled one) in order, on the
    points ``codes`` (default: none removed) still keeps; a map tile runs its stages so."""
    started = time.perf_counter() if started is None else started
    scan, valid, have, config = prepared.scan, prepared.valid, prepared.have, prepared.config
    cloud = scan.cloud
    stage = np.zeros(len(cloud), dtype=np.uint8) if codes is None else codes.copy()
    split = prepared.split
    if config.range.beyond_max_range == "remove":
        stage[split.beyond & (stage == KEPT)] = BEYOND_R_MAX
    reports = [StageReport(SPLIT_NAME, BEYOND_R_MAX, "all", int(valid.sum()),
                           int((stage == BEYOND_R_MAX).sum()),
                           (time.perf_counter() - started) * 1000, split.details())]
    for s in prepared.stages if stages is None else stages:
        band = prepared.band(s)
        reports.append(_run_stage(s, band, scan, split.bands[band], stage, config, reports, have,
                                  guard_all))
    notes = [f"{r.name}: {note}" for r in reports for note in r.notes]
    warnings = [f"{r.name}: {r.skipped}" for r in reports if r.skipped]
    warnings += [f"{r.name}: {w}" for r in reports for w in r.warnings]
    return Result(cloud, stage, split, reports, config, notes, warnings,
                  (time.perf_counter() - started) * 1000, int((~valid).sum()),
                  prepared.intensity_field)


@dataclass(frozen=True)
class Prepared:
    """What every stage of a run reads: the scan view, the valid points, the range split, the
    enabled stages, the needs this input meets and the field read as intensity."""

    scan: ScanView
    valid: np.ndarray
    split: RangeSplit
    stages: list[Stage]
    have: set[str]
    config: Config
    intensity_field: str | None

    def band(self, stage: Stage) -> str:
        """The band ``stage`` runs on (``all`` without a split)."""
        return getattr(self.config, stage.name).band if self.split.r_min_m is not None \
            else "all"


def prepare(cloud: Cloud, config: Config, origins: Origins = "sensor") -> Prepared:
    """Check the cloud, compute the spherical coordinates around the origins, split the ranges
    (stage 1): everything :func:`run` and a map's fitting pass share."""
    if len(cloud) == 0:
        raise EmptyCloudError("the cloud holds 0 points; there is nothing to clean")
    positions = cloud.positions
    valid = _valid_points(positions)
    if not valid.any():
        raise EmptyCloudError(f"all {len(cloud)} points are NaN or (0, 0, 0) no-returns")
    stages = [s for s in REGISTRY if getattr(config, s.name).enabled]
    have = _available(origins)
    field = intensity_field(cloud, config)
    needs_intensity = any("intensity" in s.needs for s in stages)
    scan = _scan_view(cloud, positions, origins,
                      _intensity_values(cloud, field, valid) if needs_intensity else None)
    split = _split(scan.ranges_m, valid, config, have)
    return Prepared(scan, valid, split, stages, have, config, field)


def intensity_field(cloud: Cloud, config: Config) -> str | None:
    """The field a run reads as intensity: ``input.intensity_field`` (a MissingFieldError when
    the cloud lacks it), or for ``auto`` the first of :data:`INTENSITY_FIELDS` the cloud has
    (None when it has none)."""
    name = config.input.intensity_field
    if name == AUTO:
        return next((n for n in INTENSITY_FIELDS if cloud.has(n)), None)
    if not cloud.has(name):
        raise MissingFieldError(name, cloud.field_names, "name the cloud's intensity field with "
                                "--intensity-field NAME (input.intensity_field)")
    return name


def adaptive_r_min(cloud: Cloud, config: Config) -> float | None:
    """The r_min the range split would choose for ``cloud`` (None without a split): what a
    session run fixes once per second of sensor time."""
    valid = _valid_points(cloud.positions)
    ranges = np.linalg.norm(cloud.positions, axis=1)
    return split_ranges(ranges, valid, config.range).r_min_m


def _valid_points(positions: np.ndarray) -> np.ndarray:
    """Points that are measurements: finite and not the (0, 0, 0) no-return placeholder."""
    finite = np.isfinite(positions).all(axis=1)
    return finite & np.any(positions != 0, axis=1)


def _intensity_values(cloud: Cloud, field: str | None, valid: np.ndarray) -> np.ndarray:
    if field is None:
        raise MissingFieldError("intensity", cloud.field_names, "none of "
                                f"{', '.join(INTENSITY_FIELDS)} is there: name the cloud's "
                                "intensity field with --intensity-field NAME "
                                "(input.intensity_field), or use a preset without intensity "
                                "stages (ror, sor, dror, dsor)")
    values = cloud.column(field).astype(np.float64)
    bad = valid & ~np.isfinite(values)
    if bad.any():
        raise InputError(f"{field} is NaN or infinite at {int(bad.sum())} points with valid "
                         "coordinates; fix the input or drop those points")
    return values


def _available(origins: Origins) -> set[str]:
    """The stage needs a run can meet: intensity is checked from the cloud itself."""
    if isinstance(origins, str):
        if origins not in ("sensor", "unknown"):
            raise ValueError(f"origins must be 'sensor', 'unknown' or an array, got {origins!r}")
        return {"intensity", "origin", "scan_lines"} if origins == "sensor" else {"intensity"}
    return {"intensity", "origin"}


def _scan_view(cloud: Cloud, positions: np.ndarray, origins: Origins,
               intensity: np.ndarray | None) -> ScanView:
    relative, per_point = positions, None
    if not isinstance(origins, str):
        per_point = np.asarray(origins, dtype=np.float64)
        if per_point.shape != positions.shape:
            raise InputError(f"origins has shape {per_point.shape}; expected {positions.shape}")
        relative = positions - per_point
    ranges, inclination = range_inclination(relative)
    return ScanView(cloud, positions, ranges, inclination, intensity, per_point)


def _split(ranges_m: np.ndarray, valid: np.ndarray, config: Config, have: set[str]) -> RangeSplit:
    """Stage 1; without sensor origins there are no ranges to split by: one band of every point."""
    if "origin" in have:
        return split_ranges(ranges_m, valid, config.range)
    return RangeSplit({"close": valid, "long": valid, "all": valid}, np.zeros_like(valid), None,
                      None, float("nan"))


def _run_stage(stage: Stage, band: str, scan: ScanView, in_band: np.ndarray,
               codes: np.ndarray, config: Config, earlier: list[StageReport],
               have: set[str], guard_all: bool = True) -> StageReport:
    """Run one stage on the points of its band still kept; record what it removed in ``codes``."""
    index = np.flatnonzero(in_band & (codes == KEPT))
    started = time.perf_counter()
    missing = stage.missing(have)
    if missing:
        return StageReport(stage.name, stage.code, band, len(index), 0, 0.0,
                           skipped=f"not run: needs {' and '.join(missing)}, which this input "
                                   "lacks (give a trajectory for a map)", candidates=index)
    if len(index) == 0:
        return StageReport(stage.name, stage.code, band, 0, 0, 0.0,
                           skipped=f"no points left in the {band} band", candidates=index)
    reads = {r.name: r.details for r in earlier if r.name in stage.reads}
    out = stage.apply(scan, index, stage.settings_for(getattr(config, stage.name), have), reads)
    keep, skipped = out.keep, out.skipped
    if guard_all and not keep.any():
        skipped = (f"would remove all {len(index)} points of the {band} band; passed through "
                   "(try a larger radius or fewer neighbours)")
        keep = np.ones(len(index), dtype=bool)
    codes[index[~keep]] = stage.code
    return StageReport(stage.name, stage.code, band, len(index), int((~keep).sum()),
                       (time.perf_counter() - started) * 1000, out.details, out.notes, skipped,
                       out.warnings, index)
