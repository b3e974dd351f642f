"""Cleaning a map in tiles: fit the stages' global parameters once, then test each tile.

A map is in the world frame and has no sensor origin per point. With a trajectory, each point's
origin is the nearest trajectory position (:mod:`.origins`), so the range split and the
range-scaled tests work; without one, the stages that need an origin are skipped and said so.

A run is a sequence of passes over tiles with halos (:mod:`.tiles`):

1. **fit**: each stage with global parameters (an intensity threshold, the moments of a
   statistic, a beam spacing; :class:`~smokeclean.stages.base.StageFit`) gathers them from the
   sampled points of every tile's core (one point in ``stride`` by map index, so the sample does
   not depend on the tiling) and combines them into fixed option values;
2. **apply**, once per segment of the enabled stages (a segment ends after a stage decided over
   groups, :class:`~smokeclean.stages.base.GroupTest`): the pipeline runs the segment's stages
   on each tile (core and halo) with those fixed values, on the stage codes of the points as
   they were before the pass; the core's codes are kept, and a closing group stage is decided
   over the whole map from the seeds of every tile.

Every test then looks no farther than the halo (the sum of the stages' reaches), so the tiled
result equals the untiled one, whichever tiles run first and on however many processes. In a map
the adaptive r_min has no scan to budget: r_min is ``range.min_range_m`` or the top of
``range.min_range_bounds_m``.

The tile tasks read nothing but what they are sent: a :class:`MapRun` (the map's arrays in a
store a worker opens, the config, the sample stride and the halo) and the task (the tile, the
codes of its points, the stages to run), so the workers may be started by ``fork`` or ``spawn``.
With more than one job the arrays go once into a scratch file the workers map
(:mod:`smokeclean.shared_arrays`), and each task carries only the tile's indices and codes.

No stage is named here: a stage takes part in a map run through its declaration
(:class:`~smokeclean.stages.base.Stage`): ``needs`` (without a trajectory a map meets
``intensity`` only), ``fit`` (the global parameters fixed once), ``reach`` (its share of the
halo) and ``groups`` (a decision over connected groups, which closes a pass).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack
from dataclasses import dataclass

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.config import Config
from smokeclean.errors import EmptyCloudError, InputError, MissingFieldError
from smokeclean.maps.origins import RANGE_EDGES_M, nearest_origins, range_histogram
from smokeclean.maps.tiles import Tile, make_tiles
from smokeclean.pipeline import intensity_field
from smokeclean.shared_arrays import LocalArrays, SharedArrays
from smokeclean.stages import BY_NAME, KEPT, REGISTRY, Partition
from smokeclean.stages.base import Reach

# Neighbour searches without a bound of their own (SOR's, DSOR's k nearest) look this far.
KNN_BOUND_M = 1.0
SAMPLE_POINTS = 200_000


@dataclass
class MapResult(Partition):
    """A stage code per map point, the config with its fitted values, and what each stage did."""

    cloud: Cloud
    stage: np.ndarray
    config: Config
    fitted: dict[str, dict]
    stages: list[dict]
    warnings: list[str]
    notes: list[str]
    tiles: int
    halo_m: float
    origin_ranges: dict
    milliseconds: float
    trajectory: bool
    sample: np.ndarray  # indices of the points the fits sampled
    intensity_field: str | None = None  # the field read as intensity (None: the map has none)
    fit_seen: dict[str, dict] = dataclasses.field(default_factory=dict)  # what the fits saw


@dataclass(frozen=True)
class MapRun:
    """What every tile task of a run reads: ``arrays`` (the map's ``fields``, the ones the
    stages read: x, y, z and the intensity field; with a trajectory also ``origin_index``, each
    point's nearest pose, and ``trajectory_m``, the poses' positions) in a store any process can
    open, the config the tiles run (fitted values fixed), the stride of the fit sample and the
    halo (m)."""

    arrays: LocalArrays | SharedArrays
    fields: tuple[str, ...]
    config: Config
    stride: int
    halo_m: float

    def tile_input(self, tile: Tile) -> tuple[Cloud, object]:
        """The tile's points (core first) and their origins (an (n, 3) array, or "unknown"
        without a trajectory), as :func:`smokeclean.pipeline.prepare` takes them."""
        arrays = self.arrays.open()
        cloud = Cloud({name: np.asarray(arrays[name][tile.points]) for name in self.fields})
        if "origin_index" not in arrays:
            return cloud, "unknown"
        return cloud, arrays["trajectory_m"][arrays["origin_index"][tile.points]]


@dataclass(frozen=True)
class FitTask:
    """Pass 1 on one tile: the fitting stages' parts of the sample."""

    tile: Tile
    stages: tuple[str, ...]


@dataclass(frozen=True)
class ApplyTask:
    """An apply pass on one tile: ``codes`` are those of ``tile.points`` before the pass;
    ``stages`` the segment's, the last maybe a group stage. ``codes`` None: none removed (the
    first pass), which a task need not carry."""

    tile: Tile
    codes: np.ndarray | None
    stages: tuple[str, ...]


@dataclass(frozen=True)
class TileOutcome:
    """What an apply pass found on one tile: its core's codes; per stage its core counts and
    why it tested nothing (``skipped``, None when it ran); the notes; for a closing group stage
    its seeds, summarised (:class:`~smokeclean.stages.base.GroupTest` ``summarise``)."""

    core_codes: np.ndarray
    counts: list[dict]
    notes: list[str]
    seeds: object | None


def gather_tile(run: MapRun, task: FitTask) -> dict[str, object]:
    """Pass 1 on one tile: each fitting stage's part."""
    from smokeclean.pipeline import prepare

    tile = task.tile
    cloud, origins = run.tile_input(tile)
    prepared = prepare(cloud, run.config, origins)
    sampled = np.zeros(len(tile.points), dtype=bool)
    core = np.arange(len(tile.core))
    sampled[core[tile.core % run.stride == 0]] = True
    parts = {}
    for stage in prepared.stages:
        if stage.name not in task.stages:
            continue
        index = np.flatnonzero(prepared.split.bands[prepared.band(stage)])
        sample = np.flatnonzero(sampled[index])
        parts[stage.name] = stage.fit.gather(prepared.scan, index, sample,
                                             getattr(run.config, stage.name), run.halo_m)
    return parts


def apply_tile(run: MapRun, task: ApplyTask) -> TileOutcome:
    """An apply pass on one tile: the segment's stages on the points still kept (see
    :class:`TileOutcome`)."""
    from smokeclean.pipeline import prepare, run_prepared

    tile = task.tile
    cloud, origins = run.tile_input(tile)
    prepared = prepare(cloud, run.config, origins)
    stages = [s for s in prepared.stages if s.name in task.stages]
    group = stages.pop() if stages and stages[-1].groups is not None else None
    result = run_prepared(prepared, stages=stages, codes=task.codes, guard_all=False)
    n_core = len(tile.core)
    codes = result.stage[:n_core]
    counts = [{"name": r.name, "code": r.code, "points_in": int((r.candidates < n_core).sum()),
               "removed": int((codes == r.code).sum()), "milliseconds": r.milliseconds,
               "skipped": r.skipped} for r in result.stages[1:]]
    seeds = None
    if group is not None:
        started = time.perf_counter()
        index = np.flatnonzero(prepared.split.bands[prepared.band(group)]
                               & (result.stage == KEPT))
        queries = np.flatnonzero(index < n_core)
        found = group.groups.seeds(prepared.scan, index, queries,
                                   getattr(run.config, group.name))
        if found is not None:
            seeds = group.groups.summarise(found, tile.points[index], index >= n_core)
        skipped = (None if found is not None else group.groups.untested) if len(queries) \
            else f"no points left in the {prepared.band(group)} band"
        counts.append({"name": group.name, "code": group.code, "points_in": len(queries),
                       "removed": 0, "milliseconds": (time.perf_counter() - started) * 1000,
                       "skipped": skipped})
    return TileOutcome(codes, counts, result.notes, seeds)


class _TileRunner:
    """Runs a pass's tile tasks here (one job, or one tile), or on ``jobs`` worker processes
    started at the first pass with more than one tile; the map's arrays are then written once
    into a shared store the workers open. ``advance(1)`` is called as each tile finishes."""

    def __init__(self, jobs: int, start_method: str | None, stack: ExitStack,
                 advance: Callable[[int], None]):
        self.jobs, self.start_method, self.stack, self.advance = jobs, start_method, stack, advance
        self.pool = self.shared = None

    def map(self, function: Callable, run: MapRun, tasks: Sequence) -> Iterator:
        if self.jobs <= 1 or len(tasks) <= 1:
            for task in tasks:
                yield function(run, task)
                self.advance(1)
            return
        if self.pool is None:
            from smokeclean.shared_arrays import shared_arrays
            from smokeclean.workers import worker_pool

            self.shared = self.stack.enter_context(shared_arrays(run.arrays.open()))
            self.pool = self.stack.enter_context(worker_pool(self.jobs, self.start_method))
        shared = dataclasses.replace(run, arrays=self.shared)
        # the largest tiles first, so that no worker is left with a large one at the end of
        # the pass; the outcomes are still yielded in the order of ``tasks``
        futures = [None] * len(tasks)
        for i in sorted(range(len(tasks)), key=lambda i: -len(tasks[i].tile.points)):
            futures[i] = self.pool.submit(function, shared, tasks[i])
        for future in futures:
            yield future.result()
            self.advance(1)


def map_config(config: Config) -> Config:
    """The config as a map runs it: r_min fixed (no per-scan budget), k-nearest searches bounded
    by :data:`KNN_BOUND_M`."""
    r = config.range
    changes = {"range": dataclasses.replace(
        r, min_range_m=r.min_range_m if r.min_range_m is not None else r.min_range_bounds_m[1])}
    for stage in REGISTRY:
        section = getattr(config, stage.name)
        if hasattr(section, "max_distance_m") and section.max_distance_m is None:
            changes[stage.name] = dataclasses.replace(section, max_distance_m=KNN_BOUND_M)
    return dataclasses.replace(config, **changes)


def check_map(cloud: Cloud, config: Config, name: str = "the map") -> None:
    """Refuse before any work (``name`` says which map): 0 points, no valid point (every one
    NaN, infinite or the (0, 0, 0) no-return), or no intensity (finite at the valid points)
    when an enabled stage needs it."""
    if len(cloud) == 0:
        raise EmptyCloudError(f"{name} holds 0 points; there is nothing to clean")
    valid = _valid(cloud)
    if not valid.any():
        raise EmptyCloudError(f"{name}: all {len(cloud)} points are NaN, infinite or (0, 0, 0) "
                              "no-returns; there is nothing to clean")
    try:
        field = intensity_field(cloud, config)
    except MissingFieldError as error:
        raise MissingFieldError(error.field, error.available, f"in {name}: name the map's "
                                "intensity field with --intensity-field NAME "
                                "(input.intensity_field)") from None
    if not _needs_intensity(config):
        return
    if field is None:
        raise MissingFieldError("intensity", cloud.field_names,
                                f"in {name}, which {config.base} needs: name its intensity "
                                "field with --intensity-field NAME (input.intensity_field), or "
                                "use a preset without intensity stages (ror, sor, dror, dsor)")
    bad = int((valid & ~np.isfinite(cloud.column(field))).sum())
    if bad:
        raise InputError(f"{name}: {field} is NaN or infinite at {bad} points with valid "
                         "coordinates; fix the map or drop those points")


def _needs_intensity(config: Config) -> bool:
    return any("intensity" in s.needs for s in REGISTRY if getattr(config, s.name).enabled)


def _valid(cloud: Cloud) -> np.ndarray:
    """The points that are measurements (as the pipeline's): finite and not (0, 0, 0)."""
    x, y, z = (cloud.fields[a] for a in "xyz")
    return np.isfinite(x) & np.isfinite(y) & np.isfinite(z) & ((x != 0) | (y != 0) | (z != 0))


def _reach_of(config: Config, reach: Reach) -> float:
    """The halo: how far the tests of the enabled stages can look, added up (a stage's decision
    about a point can depend on earlier stages' decisions about its neighbours)."""
    total = 0.0
    for stage in REGISTRY:
        section = getattr(config, stage.name)
        if section.enabled and stage.reach is not None:
            total += stage.reach(section, reach)
    return max(total, 1e-3)


def _segments(config: Config, have: set[str]) -> list[list]:
    """The enabled stages (those the input can run) cut after each group stage."""
    segments, current = [], []
    for stage in REGISTRY:
        if getattr(config, stage.name).enabled and not stage.missing(have):
            current.append(stage)
            if stage.groups is not None:
                segments.append(current)
                current = []
    return segments + ([current] if current else [])


def _fitting_stages(config: Config, have: set[str]) -> tuple[str, ...]:
    return tuple(stage.name for stage in REGISTRY
                 if getattr(config, stage.name).enabled and stage.fit is not None
                 and not stage.missing(have))


def _origin_free(config: Config, have: set[str]) -> tuple[Config, list[str]]:
    """Without an origin: the config with each enabled stage's origin-free settings
    (:attr:`~smokeclean.stages.base.Stage.without_origin`), and a note per such stage."""
    changes, notes = {}, []
    for stage in REGISTRY:
        section = getattr(config, stage.name)
        free = stage.settings_for(section, have)
        if section.enabled and free is not section:
            changes[stage.name] = free
            notes.append(f"{stage.name}: no trajectory: ran origin-free (the map's spacing "
                         "floor for s(r), no range-dependent terms)")
    return dataclasses.replace(config, **changes), notes


def _map_arrays(cloud: Cloud, fields: tuple[str, ...], trajectory_m: np.ndarray | None,
                origin_index: np.ndarray | None) -> dict[str, np.ndarray]:
    arrays = {name: cloud.fields[name] for name in fields}
    if trajectory_m is not None:
        arrays.update(origin_index=origin_index, trajectory_m=trajectory_m)
    return arrays


def _fit_pass(run: MapRun, tiles: list[Tile], names: tuple[str, ...],
              runner: _TileRunner) -> tuple[dict[str, dict], dict[str, dict]]:
    """Pass 1: the fitted option values of each fitting stage, and what the fits that say so
    saw (:class:`~smokeclean.stages.base.StageFit` ``seen``)."""
    parts = list(runner.map(gather_tile, run, [FitTask(tile, names) for tile in tiles]))
    fitted, seen = {}, {}
    for name in names:
        fit, settings = BY_NAME[name].fit, getattr(run.config, name)
        mine = [p[name] for p in parts if name in p]
        fitted[name] = fit.combine(mine, settings)
        if fit.seen is not None:
            seen[name] = fit.seen(mine, settings)
    return fitted, seen


def _apply_pass(run: MapRun, tiles: list[Tile], codes: np.ndarray, segment: list,
                runner: _TileRunner, per_stage: dict[str, dict], notes: list[str]
                ) -> np.ndarray:
    """One apply pass: the codes after it; each stage's totals and the notes are added to."""
    names = tuple(stage.name for stage in segment)
    removed = bool(codes.any())
    tasks = [ApplyTask(tile, codes[tile.points] if removed else None, names) for tile in tiles]
    after = codes.copy()
    seeds = []
    for tile, outcome in zip(tiles, runner.map(apply_tile, run, tasks)):
        after[tile.core] = outcome.core_codes
        for entry in outcome.counts:
            total = per_stage.setdefault(entry["name"], {
                "name": entry["name"], "code": entry["code"], "points_in": 0, "removed": 0,
                "milliseconds": 0.0, "skipped": []})
            for key in ("points_in", "removed", "milliseconds"):
                total[key] += entry[key]
            if entry["skipped"] is not None:
                total["skipped"].append((entry["points_in"], entry["skipped"]))
            else:
                total["ran"] = True
        notes += [n for n in outcome.notes if n not in notes]
        if outcome.seeds is not None:
            seeds.append(outcome.seeds)
    if segment[-1].groups is not None:
        _resolve_groups(segment[-1], seeds, after, run.config, per_stage)
    return after


def _skip_warnings(per_stage: dict[str, dict]) -> list[str]:
    """A stage that tested no point in any tile, with why: the reasons of the tiles that had
    points in its band, else that its band was empty (what one run over the map would say); a
    stage that ran in some tile is not warned about for the tiles where it could not."""
    out = []
    for entry in per_stage.values():
        skipped = entry.pop("skipped")
        if entry.pop("ran", False) or not skipped:
            continue
        reasons = [why for seen, why in skipped if seen] or [why for _, why in skipped]
        out += [f"{entry['name']}: {why}" for why in dict.fromkeys(reasons)]
    return out


def clean_map(cloud: Cloud, config: Config, trajectory_positions_m: np.ndarray | None = None,
              *, tile_size_m: float = 50.0, jobs: int = 1,
              advance: Callable[[int], None] = lambda n: None,
              start_method: str | None = None) -> MapResult:
    """Clean ``cloud`` (a map, world frame) in tiles; see the module docstring.

    ``jobs`` worker processes (started by ``start_method``: ``fork``, ``forkserver``, ``spawn``
    or the platform's default); ``advance(n)`` is called as tiles finish, one pass' worth per
    pass.
    """
    started = time.perf_counter()
    check_map(cloud, config)
    config = map_config(config)
    have_origin = trajectory_positions_m is not None
    x, y = cloud.fields["x"], cloud.fields["y"]
    valid = np.isfinite(x) & np.isfinite(y) & np.isfinite(cloud.fields["z"])
    origin_index, ranges = None, np.zeros(0)
    if have_origin:
        trajectory_positions_m = np.ascontiguousarray(trajectory_positions_m, dtype=np.float64)
        origin_index, ranges = nearest_origins(cloud, trajectory_positions_m)
    max_range = float(ranges[np.isfinite(ranges)].max()) if len(ranges) else 0.0
    if config.range.apply_max_range:
        max_range = min(max_range, _r_max(config))
    stride = max(1, int(valid.sum()) // SAMPLE_POINTS)
    field = intensity_field(cloud, config)
    fields = ("x", "y", "z", *((field,) if field is not None and _needs_intensity(config)
                               else ()))
    run = MapRun(LocalArrays(_map_arrays(cloud, fields, trajectory_positions_m, origin_index)),
                 fields, config, stride, KNN_BOUND_M)
    have = {"intensity", "origin"} if have_origin else {"intensity"}
    config, notes = _origin_free(config, have)
    run = dataclasses.replace(run, config=config)
    fitting = _fitting_stages(config, have)
    per_stage: dict[str, dict] = {}
    fitted, seen = {}, {}
    with ExitStack() as stack:
        runner = _TileRunner(jobs, start_method, stack, advance)
        fit_tiles = None
        if fitting:
            fit_tiles = make_tiles(x, y, max(tile_size_m, KNN_BOUND_M), KNN_BOUND_M)
            fitted, seen = _fit_pass(run, fit_tiles, fitting, runner)
            config = dataclasses.replace(config, **{
                name: dataclasses.replace(getattr(config, name), **values)
                for name, values in fitted.items()})
        r_min = config.range.min_range_m if config.range.split else None
        halo = max(_reach_of(config, Reach(max_range, np.deg2rad(0.2), r_min)), KNN_BOUND_M)
        run = dataclasses.replace(run, config=config, halo_m=halo)
        # the fit pass's tiles serve again when the halo is the same (default: the 1 m bound)
        tiles = fit_tiles if fit_tiles is not None and halo == KNN_BOUND_M \
            else make_tiles(x, y, max(tile_size_m, halo), halo)
        del fit_tiles
        codes = np.zeros(len(cloud), dtype=np.uint8)
        for segment in _segments(config, have):
            codes = _apply_pass(run, tiles, codes, segment, runner, per_stage, notes)
    warnings = _skip_warnings(per_stage)
    if not have_origin:
        skipped = [s.name for s in REGISTRY if getattr(config, s.name).enabled
                   and s.needs & {"origin", "scan_lines"} and s.missing(have)]
        if skipped:
            warnings.insert(0, f"no trajectory: {', '.join(skipped)} not run (they need each "
                               "point's sensor origin); pass --trajectory")
    warnings += _guard_all(codes, per_stage)
    warnings += _quiet_warnings(seen, per_stage)
    origin_ranges = {"edges_m": [e if np.isfinite(e) else None for e in RANGE_EDGES_M],
                     "points": range_histogram(ranges).tolist()}
    sample = np.flatnonzero(valid & (np.arange(len(cloud)) % stride == 0))
    return MapResult(cloud, codes, config, fitted, list(per_stage.values()), warnings, notes,
                     len(tiles), halo, origin_ranges, (time.perf_counter() - started) * 1000,
                     have_origin, sample, field, seen)


def _resolve_groups(stage, seeds: list, codes: np.ndarray, config: Config,
                    per_stage: dict) -> None:
    """The group stage's map-wide decision over the seeds of every tile, written into
    ``codes``."""
    started = time.perf_counter()
    if seeds:
        removed = stage.groups.resolve(seeds, len(codes), getattr(config, stage.name))
        codes[removed & (codes == KEPT)] = stage.code
    entry = per_stage[stage.name]
    entry["removed"] = int((codes == stage.code).sum())
    entry["milliseconds"] += (time.perf_counter() - started) * 1000


def _quiet_warnings(seen: dict[str, dict], per_stage: dict[str, dict]) -> list[str]:
    """For each stage that ran and whose fit says what it saw: its line when it removed almost
    nothing from the whole map (:class:`~smokeclean.stages.base.StageFit` ``quiet``)."""
    out = []
    for name, what in seen.items():
        entry, quiet = per_stage.get(name), BY_NAME[name].fit.quiet
        if entry is None or quiet is None:
            continue
        line = quiet(what, entry["removed"], entry["points_in"])
        if line:
            out.append(f"{name}: {line}")
    return out


def _r_max(config: Config) -> float:
    """r_max of the range split (Eqs. 1-2), the farthest range a stage inspects."""
    from smokeclean.filters.range import max_range_m, rss_safe_distance_m

    r = config.range
    if r.max_range_m is not None:
        return r.max_range_m
    d_lon = rss_safe_distance_m(r.velocity_mps, response_time_s=r.response_time_s,
                                accel_mps2=r.accel_mps2, min_brake_mps2=r.min_brake_mps2,
                                obstacle_max_brake_mps2=r.obstacle_max_brake_mps2,
                                obstacle_velocity_mps=r.obstacle_velocity_mps)
    return max_range_m(d_lon, tuple(r.max_range_bounds_m))


def _guard_all(codes: np.ndarray, per_stage: dict[str, dict]) -> list[str]:
    """A stage that removed every point it saw in the whole map is passed through (as a scan
    run does), with a warning."""
    out = []
    for entry in per_stage.values():
        if entry["points_in"] and entry["removed"] == entry["points_in"]:
            codes[codes == entry["code"]] = KEPT
            out.append(f"{entry['name']}: would remove all {entry['points_in']} points it saw; "
                       "passed through (try a larger radius or fewer neighbours)")
            entry["removed"] = 0
    return out
