"""The aerosol stage (``default``): an intensity gate from the lowest intensity mode, then the
geometry of the dark points: isolated for their range (snow, haze) or a volume near the sensor
(dust, thick smoke), with dark neighbours, in large connected groups.

It follows the paper's reading of aerosol (weak returns, Sec. III-B; sparse or scattered in
depth, Sec. III-C) and was measured on real snow and mine-dust frames and on simulated variants
(docs/quality.md): the gate is :mod:`smokeclean.filters.intensity_gate`, the geometry
:mod:`smokeclean.filters.aerosol`. Before the gate, a photon signal (an intensity whose median
falls as r^-2) can be range-compensated to I r^2; the gate's reference is the median intensity
of the farther half of the returns, which aerosol near the sensor cannot dominate.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from smokeclean.filters.aerosol import (
    Seeds,
    aerosol_seeds,
    direction_tree,
    floor_by_range,
    in_front,
    local_extent,
    nearest_others,
    range_coherent,
    resolve_seeds,
    seen_through,
    surface_floor_m,
    volume_ratio,
)
from smokeclean.filters.intensity import IntensityThreshold
from smokeclean.filters.intensity_gate import (
    FALLBACK_QUANTILE,
    MAX_RATIO,
    NO_MODE,
    QUANTILE,
    geometric_gate,
    intensity_gate,
    photon_signal,
    range_compensated,
    reference_intensity,
)
from smokeclean.filters.neighbors import kdtree, kdtree_soon
from smokeclean.filters.radius import azimuth_ratios, azimuth_resolution_rad
from smokeclean.filters.seed_groups import TileGroups, resolve_groups, tile_groups
from smokeclean.filters.weibull import WeibullFit
from smokeclean.options import Section, band_option, option, search_bound_option
from smokeclean.stages.base import GroupTest, ScanView, Stage, StageFit, StageOutput

# "Almost nothing removed": at most this share of the points the stage saw.
QUIET_SHARE = 0.001

# Why the stage tests nothing when its gate is undefined.
UNTESTED = ("intensity holds one value, so there is no dark return to test "
            "(aerosol.constant_intensity: geometry tests every point)")


@dataclass(frozen=True)
class AerosolConfig(Section):
    SECTION = "aerosol"
    enabled: bool = option(False, "run the aerosol stage (the default preset's)")
    band: str = band_option("all")
    quantile: float = option(QUANTILE, "I_th = Q(p) of the Weibull fitted to the lowest intensity "
                             "mode (interval-censored, right-truncated)", lo=0, hi=1,
                             lo_open=True, hi_open=True, eq="Eq. 4b")
    fallback_quantile: float = option(FALLBACK_QUANTILE, "no separate low mode: the paper's "
                                      "Weibull of every value, I_th = Q(p)", lo=0, hi=1,
                                      lo_open=True, hi_open=True, eq="Eq. 4b")
    reference_share: float = option(0.5, "scans without range compensation: the surfaces' "
                                    "intensity is the larger of the medians of the farther "
                                    "half and of the farthest this share of the returns "
                                    "(0.5: the farther half; maps: the farther half)", lo=0,
                                    hi=1, lo_open=True)
    max_ratio: float = option(MAX_RATIO, "I_th is at most this times the surfaces' intensity (the "
                              "median of the farther half of the returns; scans: "
                              "reference_share)", lo=0, lo_open=True)
    no_mode: str = option(NO_MODE, "no separate low mode: reference (I_th = max_ratio x the "
                          "surfaces' intensity; the geometry decides) or paper (the Weibull of "
                          "every value, fallback_quantile)", choices=("reference", "paper"))
    range_compensation: str = option("off", "I r^2 instead of I: auto (when the median "
                                     "intensity falls faster than r^-1: a photon signal), on, "
                                     "off (maps: auto is decided once)",
                                     choices=("auto", "on", "off"))
    sparse_ratio: float = option(2.0, "the isolated test looks at I <= sparse_ratio x I_th",
                                 lo=1)
    k_nn: int = option(16, "neighbours per candidate: thickness, graph and join",
                       unit="points", lo=3, hi=64)
    k_context: int = option(8, "dark context: these nearest neighbours ...", unit="points",
                            lo=1, hi=64)
    context_ratio: float = option(1.5, "... all darker than context_ratio x the branch's gate",
                                  lo=0, lo_open=True)
    context_share: float = option(1.0, "... at least this share of them (1: all; maps: "
                                  "map_context_share, fixed by the fit)", lo=0, hi=1,
                                  lo_open=True)
    map_context_share: float = option(1.0, "maps: the dark context's context_share", lo=0,
                                      hi=1, lo_open=True)
    context_mode: bool = option(False, "... or within the lowest intensity mode (its end, at "
                                "most max_ratio x the surfaces' intensity)")
    beta: float = option(3.0, "isolated: no other point within beta alpha r (DROR's beta)",
                         lo=0, lo_open=True)
    thickness: float = option(0.8, "volume: sqrt(lambda_3) of the k_nn neighbourhood > "
                              "thickness alpha r ...", lo=0)
    noise_multiple: float = option(3.0, "... and > noise_multiple x the scan's surface floor",
                                   lo=0)
    floor_bins: int = option(0, "the surface floor per range: linear between the medians of "
                             "this many range bins of the surfaces sampled (0: one floor)",
                             unit="bins", lo=0, hi=50)
    isolated: bool = option(True, "run the isolated test (off without an origin: without the "
                            "range, a far sparse surface looks as isolated as a snowflake)")
    map_gate: str = option("modes", "maps: I_th from the lowest intensity mode (modes) or "
                           "from the geometry (geometry: the level that best separates the "
                           "volumetric sampled points from the surface-like ones)",
                           choices=("modes", "geometry"))
    map_volume_ratio: float = option(0.0, "maps: a point is volumetric when sqrt(lambda_3 / "
                                     "lambda_1) of its k_context and of its k_nn nearest "
                                     "points exceeds this; the "
                                     "geometry gate's split and the volume test's second "
                                     "bound (0: off)", lo=0, hi=1)
    volume_ratio: float = option(0.0, "volume: ... or sqrt(lambda_3 / lambda_1) > this (0: "
                                 "off; maps: map_volume_ratio, fixed by the fit)", lo=0, hi=1)
    volume_min_thickness: float = option(0.0, "volume: ... the ratio counts only where "
                                         "sqrt(lambda_3) > this x s_min, the spacing floor "
                                         "(0: off; maps: map_volume_min_thickness, fixed by "
                                         "the fit)", lo=0)
    flat_ratio: float = option(0.0, "volume: ... and a neighbourhood whose ratio is at most "
                               "this is a surface, however thick in metres (0: off; maps: "
                               "map_flat_ratio, fixed by the fit)", lo=0, hi=1)
    map_flat_ratio: float = option(0.0, "maps: flat_ratio", lo=0, hi=1)
    wide_ratio: float = option(0.0, "volume: ... and so is one whose ratio over its wide_k "
                               "nearest points is at most this (0: off; maps: "
                               "map_wide_ratio, fixed by the fit)", lo=0, hi=1)
    map_wide_ratio: float = option(0.0, "maps: wide_ratio", lo=0, hi=1)
    wide_k: int = option(64, "volume: the wide scale of wide_ratio", unit="points", lo=3,
                         hi=256)
    map_volume_min_thickness: float = option(0.0, "maps: volume_min_thickness (a neighbourhood "
                                             "thinner than this share of the spacing floor is "
                                             "a surface at the map's own scale)", lo=0)
    dense_range_m: float = option(10.0, "the volume test runs within this range (paper: r_min "
                                  "<= 10 m)", unit="m", lo=0)
    min_component: int = option(64, "seeds in k-nn graph components smaller than this are "
                                "kept", unit="points", lo=1)
    join_share: float = option(0.375, "a candidate joins when this share of k_nn kept seeds "
                               "list it among their nearest", lo=0, hi=1)
    direction_k: int = option(8, "scans: the returns nearest in direction (the range image) "
                              "that the direction tests (front_ratio, front_share, "
                              "coherent_tolerance, seen through) compare with",
                              unit="points", lo=1, hi=64)
    front_ratio: float = option(0.0, "scans: a near dark candidate that fails the volume test "
                                "is a seed when one of its direction_k returns reaches beyond "
                                "its range / front_ratio: it floats in front of the surface "
                                "the beams beside it see (0: off)", lo=0, hi=1)
    front_share: float = option(0.0, "scans: a component of seeds is kept when fewer than "
                                "this share of them float in front of the surface the beams "
                                "beside them see (one of their direction_k returns beyond "
                                "their range / front_ratio, 0.5 when front_ratio is 0): a "
                                "solid surface, nothing seen past it (0: off)", lo=0, hi=1)
    coherent_tolerance: float = option(0.0, "scans: an isolated candidate beyond "
                                       "dense_range_m is no seed when "
                                       "coherent_share of its direction_k returns lie at its "
                                       "range within this share of it: a dark surface, not a "
                                       "flake (0: off)", lo=0, hi=1)
    coherent_share: float = option(0.5, "... this share of them", lo=0, hi=1, lo_open=True)
    dense_ratio: float = option(1.0, "scans: the volume test looks at I <= dense_ratio x I_th "
                                "(its dark context stays at context_ratio x I_th)", lo=1)
    surface_share: float = option(0.0, "scans: a component of seeds is kept when at least this "
                                  "share of them are range-coherent within surface_tolerance "
                                  "(coherent_share of their direction_k returns): one smooth "
                                  "surface in the range image (0: off)", lo=0, hi=1)
    snowfall_share: float = option(0.0, "scans: in a component of which at least this share "
                                   "of the seeds are isolated (a snowfall), the seeds that are "
                                   "not isolated but range-coherent within surface_tolerance "
                                   "are kept: a dark surface among the flakes (0: off)", lo=0,
                                   hi=1)
    surface_tolerance: float = option(0.01, "... |r_n - r| <= this x r", lo=0, hi=1,
                                      lo_open=True)
    through_front: float = option(0.0, "scans: a removed point that is not an isolated seed "
                                  "stays when one of its direction_k returns is nearer than "
                                  "through_front x its range ... (0: off)", lo=0, hi=1)
    through_back: float = option(0.97, "... and it is the farthest of them (range >= "
                                 "through_back x their largest): a surface seen through "
                                 "aerosol", lo=0, hi=1, lo_open=True)
    constant_intensity: str = option("off", "one intensity value: off (remove nothing, with a "
                                     "warning) or geometry (every point a candidate)",
                                     choices=("off", "geometry"))
    threshold: float | None = option(None, "fixed I_th on the sensor's scale (null: fitted per "
                                     "run; maps: fitted once)", nullable=True)
    sparse_threshold: float | None = option(None, "fixed gate of the isolated test (with "
                                            "threshold)", nullable=True)
    beam_spacing_rad: float = option(0.0, "alpha (0: measured from the cloud; maps: fitted "
                                     "once)", unit="rad", lo=0, hi=0.2)
    min_spacing_m: float = option(0.0, "s_min: the point spacing is at least this, s(r) = "
                                  "max(alpha r, s_min) (maps: fitted once, the median "
                                  "nearest-neighbour distance of the nearer half of the map)",
                                  unit="m", lo=0)
    surface_floor_m: float | None = option(None, "fixed surface floor, one for all ranges "
                                           "(null: measured; maps: fitted once)", unit="m",
                                           lo=0, nullable=True)
    max_distance_m: float | None = search_bound_option()

    def check(self) -> None:
        from smokeclean.errors import ConfigError

        if self.k_context > self.k_nn:
            raise ConfigError(f"aerosol.k_context must be at most aerosol.k_nn; got "
                              f"{self.k_context} > {self.k_nn}")


@dataclass(frozen=True)
class AerosolDetails:
    """What the stage found: the gate's branch and I_th (``sparse_threshold`` for the isolated
    test; on the I r^2 scale when ``range_compensated``), its Weibull and where the lowest
    intensity mode ends, alpha, the surface floor (the median over the candidates when it
    depends on range), the candidates, the seeds at each step and the removed points kept as
    surfaces seen through aerosol."""

    branch: str
    threshold: float | None = None
    sparse_threshold: float | None = None
    fit: WeibullFit | None = None
    mode_edge: float | None = None
    alpha_rad: float | None = None
    floor_m: float | None = None
    candidates: int = 0
    seeds_dense: int = 0
    seeds_sparse: int = 0
    seeds_kept: int = 0
    seen_through: int = 0
    range_compensated: bool = False
    notes: tuple[str, ...] = ()
    gate_seen: dict | None = None


def gate_seen(values: np.ndarray, threshold: float | None, gate: IntensityThreshold) -> dict:
    """What the gate saw on ``values`` (on its own scale): its branch and notes, I_th, how many
    of the points fell at or below I_th, and the share of the lowest intensity mode (the points
    at or below where it ends, which for the geometry gate is I_th; None when the gate found no
    separate low mode)."""
    n = len(values)
    edge = gate.mode_edge if gate.mode_edge is not None else (
        threshold if gate.branch == "spike" else None)
    dark = int((values <= threshold).sum()) if threshold is not None and n else 0
    return {"branch": gate.branch, "I_th": threshold, "points": n, "at_or_below_I_th": dark,
            "at_or_below_share": dark / n if n else 0.0,
            "lowest_mode_share": float((values <= edge).mean()) if edge is not None and n
            else None, "notes": list(gate.notes)}


def quiet_warning(seen: dict | None, removed: int, points_in: int) -> str | None:
    """The line for a run that removed at most :data:`QUIET_SHARE` of the points it saw: what
    the gate saw, so a clean cloud can be told from aerosol the gate missed."""
    if seen is None or seen["I_th"] is None or points_in == 0 \
            or removed > QUIET_SHARE * points_in:
        return None
    threshold = "none" if seen["I_th"] is None else f"{seen['I_th']:.4g}"
    mode = "no separate low mode" if seen["lowest_mode_share"] is None else \
        f"the lowest intensity mode holds {100 * seen['lowest_mode_share']:.1f} %"
    sampled = " sampled" if seen["points"] < points_in else ""
    notes = f" ({', '.join(seen['notes'])})" if seen.get("notes") else ""
    return (f"removed {removed} of {points_in} points ({100 * removed / points_in:.2f} %): the "
            f"gate took its {seen['branch']} branch{notes}, I_th {threshold}; "
            f"{seen['at_or_below_I_th']} of {seen['points']}{sampled} points "
            f"({100 * seen['at_or_below_share']:.1f} %) at or below it, {mode} (a clean cloud, "
            "or aerosol the gate missed: see docs/quality.md)")


def _gate(values: np.ndarray, reference: float, cfg: AerosolConfig
          ) -> tuple[float | None, float | None, IntensityThreshold]:
    """(I_th, the isolated test's gate, the gate) from ``values`` unless fixed."""
    if cfg.threshold is not None:
        sparse = cfg.sparse_threshold if cfg.sparse_threshold is not None \
            else cfg.sparse_ratio * cfg.threshold
        return cfg.threshold, sparse, IntensityThreshold(cfg.threshold, "fixed")
    gate = intensity_gate(values, quantile=cfg.quantile, fallback_quantile=cfg.fallback_quantile,
                          max_ratio=cfg.max_ratio, reference=reference, no_mode=cfg.no_mode)
    if gate.threshold is None:
        return None, None, gate
    return gate.threshold, gate.scaled(cfg.sparse_ratio), gate


def _bound(cfg: AerosolConfig) -> float:
    return np.inf if cfg.max_distance_m is None else cfg.max_distance_m


def _compensates(values: np.ndarray, ranges_m: np.ndarray, cfg: AerosolConfig) -> bool:
    """I r^2 instead of I: ``range_compensation`` on, or auto and a photon signal."""
    return cfg.range_compensation == "on" or (cfg.range_compensation == "auto"
                                              and photon_signal(values, ranges_m))


def _reference(values: np.ndarray, ranges_m: np.ndarray, share: float = 0.5) -> float:
    """The surfaces' intensity (:func:`reference_intensity`): the median of the farther half of
    the returns or, with another ``share``, the larger of it and the median of the farthest
    ``share`` (aerosol can only lower a median: dust filling 70 % of a scan within a metre is
    a third of the farther half, none of the farthest quarter)."""
    if not len(values):
        return 0.0
    half = reference_intensity(values, ranges_m)
    return half if share == 0.5 else max(half, reference_intensity(values, ranges_m, share))


def seeds_of(scan: ScanView, index: np.ndarray, cfg: AerosolConfig, queries=None,
             directions=None, dense_ratio: float = 1.0):
    """(Seeds with indices into ``index``, details) of the candidates among ``queries``
    (positions within ``index``; default all), or (None, details) when nothing is tested.
    ``directions``: the :func:`direction_tree` of a scan (one sensor origin) for
    ``front_ratio``; maps have none. ``dense_ratio``: a scan's ``dense_ratio`` (maps: 1)."""
    ranges = scan.ranges_m[index]
    values = scan.intensity[index]
    points = scan.positions[index]
    tree = kdtree_soon(points)  # built while the gate is fitted
    compensated = _compensates(values, ranges, cfg)
    if compensated:
        values = range_compensated(values, ranges)
    # I r^2 of the farthest returns carries the range law's error squared: the farther half only
    reference = _reference(values, ranges, 0.5 if compensated else cfg.reference_share)
    threshold, sparse_threshold, gate = _gate(values, reference, cfg)
    geometry = threshold is None and cfg.constant_intensity == "geometry"
    seen = gate_seen(values, threshold, gate)
    if threshold is None and not geometry:
        return None, AerosolDetails(gate.branch, gate_seen=seen)
    if geometry:
        threshold = sparse_threshold = np.inf
    alpha = cfg.beam_spacing_rad or azimuth_resolution_rad(points, scan.ranges_xy_m[index],
                                                           sample=500, tree=tree)
    floor = cfg.surface_floor_m
    if floor is None:
        floor = _measured_floor(points, ranges, values, reference, sparse_threshold, tree, cfg)
    seeds = aerosol_seeds(points, ranges, values, threshold=threshold,
                          sparse_threshold=sparse_threshold, alpha_rad=alpha, floor_m=floor,
                          min_spacing_m=cfg.min_spacing_m,
                          k_nn=cfg.k_nn, k_context=cfg.k_context,
                          context_ratio=cfg.context_ratio, beta=cfg.beta,
                          context_min=_context_min(gate, reference, cfg),
                          context_share=cfg.context_share,
                          thickness=cfg.thickness, noise_multiple=cfg.noise_multiple,
                          dense_range_m=cfg.dense_range_m, geometry_only=geometry,
                          min_volume_ratio=cfg.volume_ratio,
                          volume_min_thickness=cfg.volume_min_thickness,
                          flat_ratio=cfg.flat_ratio, wide_ratio=cfg.wide_ratio,
                          wide_k=cfg.wide_k, isolated=cfg.isolated,
                          max_distance_m=_bound(cfg), queries=queries, tree=tree,
                          front_ratio=cfg.front_ratio if directions is not None else 0.0,
                          front_k=cfg.direction_k, directions=directions,
                          coherent_tolerance=cfg.coherent_tolerance if directions is not None
                          else 0.0, coherent_share=cfg.coherent_share,
                          dense_ratio=dense_ratio)
    notes = tuple(gate.notes) + (("range-compensated: I r^2",) if compensated else ())
    details = AerosolDetails(gate.branch, threshold, sparse_threshold,
                             gate.fit if np.isfinite(threshold) else None, gate.mode_edge, alpha,
                             _floor_summary(floor, seeds.candidates), len(seeds.candidates),
                             seeds.dense, seeds.sparse, range_compensated=compensated,
                             notes=notes, gate_seen=seen)
    return seeds, details


def _context_min(gate: IntensityThreshold, reference: float, cfg: AerosolConfig) -> float:
    """With ``context_mode``: the end of the lowest intensity mode, at most max_ratio x the
    reference; neighbours within the aerosol's own mode count as dark. I_th = Q(0.7) of that
    mode leaves 30 % of the aerosol above it, and a dense candidate needs all its k_context
    neighbours dark: with context_ratio alone, the mode's upper tail breaks the context of
    most of a cloud whose mode is wide."""
    if not cfg.context_mode or gate.mode_edge is None:
        return 0.0
    return min(gate.mode_edge, cfg.max_ratio * reference)


def _measured_floor(points: np.ndarray, ranges: np.ndarray, values: np.ndarray,
                    reference: float, sparse_threshold: float, tree, cfg: AerosolConfig
                    ) -> float | np.ndarray:
    """The surface floor of the points brighter than the reference within the candidates'
    90th-percentile range: their median, or one per point by range (``floor_bins``)."""
    dark = values <= sparse_threshold
    near = ranges <= np.percentile(ranges[dark], 90) if dark.any() \
        else np.zeros(len(values), dtype=bool)
    picks, floors = surface_floor_m(points, (values > reference) & near, cfg.k_nn,
                                    max_distance_m=_bound(cfg), tree=tree)
    if not len(floors):
        return 0.0
    if cfg.floor_bins:
        return floor_by_range(ranges, ranges[picks], floors, cfg.floor_bins)
    return float(np.median(floors))


def _floor_summary(floor: float | np.ndarray, candidates: np.ndarray) -> float:
    """One number for the report: the floor, or its median over the candidates."""
    if not np.ndim(floor):
        return float(floor)
    return float(np.median(floor[candidates] if len(candidates) else floor))


def apply(scan: ScanView, index: np.ndarray, cfg: AerosolConfig, earlier) -> StageOutput:
    points, ranges = scan.positions[index], scan.ranges_m[index]
    directions = direction_tree(points, ranges, soon=True) \
        if cfg.front_ratio or cfg.through_front or cfg.coherent_tolerance or cfg.front_share \
        or cfg.surface_share or cfg.snowfall_share else None
    seeds, details = seeds_of(scan, index, cfg, directions=directions,
                              dense_ratio=cfg.dense_ratio)
    if seeds is None:
        return StageOutput.keep_all(len(index), UNTESTED, details)
    floating = surface = None
    if cfg.front_share:
        floating = in_front(points, ranges, seeds.rows, k=cfg.direction_k,
                            ratio=cfg.front_ratio or 0.5, tree=directions)
    if cfg.surface_share or cfg.snowfall_share:
        surface = range_coherent(points, ranges, seeds.rows, k=cfg.direction_k,
                                 tolerance=cfg.surface_tolerance, share=cfg.coherent_share,
                                 tree=directions)
    removed, kept = _resolve(seeds, len(index), cfg, floating, surface)
    through = 0
    if cfg.through_front:
        tested = removed.copy()
        tested[seeds.rows[seeds.isolated]] = False  # nothing need be behind an isolated return
        rows = np.flatnonzero(tested)
        surface = rows[seen_through(points, ranges, rows, k=cfg.direction_k,
                                    back_ratio=cfg.through_back,
                                    front_ratio=cfg.through_front, tree=directions)]
        removed[surface] = False
        through = len(surface)
    quiet = quiet_warning(details.gate_seen, int(removed.sum()), len(index))
    return StageOutput(~removed, replace(details, seeds_kept=kept, seen_through=through),
                       details.notes, warnings=(quiet,) if quiet else ())


def _resolve(seeds: Seeds, n_points: int, cfg: AerosolConfig,
             floating: np.ndarray | None = None, surface: np.ndarray | None = None
             ) -> tuple[np.ndarray, int]:
    return resolve_seeds(seeds.candidates, seeds.rows, seeds.neighbours, n_points,
                         min_component=cfg.min_component, join_share=cfg.join_share,
                         k_nn=cfg.k_nn, floating=floating, front_share=cfg.front_share,
                         surface=surface, surface_share=cfg.surface_share,
                         isolated=seeds.isolated, snowfall_share=cfg.snowfall_share)


# --- maps: fit once, seeds per tile, components over the whole map ----------------------------

def _gather(scan: ScanView, index: np.ndarray, sample: np.ndarray, cfg: AerosolConfig,
            bound_m: float) -> tuple[np.ndarray, ...]:
    """The sampled points' intensities and ranges, beam-spacing ratios, nearest-neighbour
    distances, and the thickness of their neighbourhoods within the volume test's range (with
    their intensities and ranges)."""
    values, ranges = scan.intensity[index], scan.ranges_m[index]
    points = scan.positions[index]
    tree = kdtree(points)
    ratios = np.zeros(0) if cfg.beam_spacing_rad else azimuth_ratios(
        points, scan.ranges_xy_m[index], sample, tree=tree, max_distance_m=bound_m)
    nearest, shape, floors = np.full(len(sample), np.inf), np.zeros(len(sample)), np.zeros(0)
    near = ranges[sample] <= cfg.dense_range_m
    picks = sample[near]
    if len(sample):
        # one k_nn query and one eigen-decomposition per sampled point serve all three: the
        # nearest distance, the volume ratio and (within the volume test's range) the floor
        dist, nbr = nearest_others(tree, points, sample, cfg.k_nn, bound_m)
        nearest = dist[:, 0]
        extent = local_extent(points, nbr)
        if cfg.map_gate == "geometry" or cfg.map_volume_ratio:
            shape = volume_ratio(points, nbr, cfg.k_context, extent)
        floors = extent[1][near]
    return (values[sample], ranges[sample], ratios, nearest, floors, values[picks],
            ranges[picks], shape)


def _min_spacing_m(nearest_m: np.ndarray, ranges_m: np.ndarray) -> float:
    """s_min of a map: the median nearest-neighbour distance of the sampled points nearer than
    the median range (a voxel map's voxel size; small for a map of overlapping raw scans)."""
    found = np.isfinite(nearest_m) & (nearest_m > 0)
    near = found & (ranges_m <= np.median(ranges_m)) if found.any() else found
    return float(np.median(nearest_m[near])) if near.any() else 0.0


def _pooled(parts: list) -> tuple[np.ndarray, ...]:
    """The tiles' parts (:func:`_gather`) concatenated."""
    return tuple(np.concatenate([p[i] for p in parts]) if parts else np.zeros(0)
                 for i in range(8))


def _map_gate(values: np.ndarray, shape: np.ndarray, reference: float, cfg: AerosolConfig
              ) -> tuple[float | None, float | None, IntensityThreshold]:
    """(I_th, the isolated test's gate, the gate) of a map's pooled sample: ``geometry``
    (:func:`geometric_gate`, volumetric = sqrt(lambda_3 / lambda_1) > map_volume_ratio) or the
    scans' gate (:func:`_gate`)."""
    if not len(values):
        return None, None, IntensityThreshold(None, "constant")
    if cfg.map_gate != "geometry" or cfg.threshold is not None:
        return _gate(values, reference, cfg)
    gate = geometric_gate(values, shape > cfg.map_volume_ratio, max_ratio=cfg.max_ratio,
                          reference=reference)
    if gate.threshold is None:
        return None, None, gate
    return gate.threshold, gate.scaled(cfg.sparse_ratio), gate


def _seen(parts: list, cfg: AerosolConfig) -> dict:
    """What the map's gate saw on the pooled sample (:func:`gate_seen`)."""
    values, ranges, *_, shape = _pooled(parts)
    if _compensates(values, ranges, cfg):
        values = range_compensated(values, ranges)
    threshold, _, gate = _map_gate(values, shape, _reference(values, ranges), cfg)
    return gate_seen(values, threshold, gate)


# A map's k-nn searches reach at least this many spacing floors s_min: k_nn = 16 points of a
# surface sampled every s_min lie within about sqrt(16 / pi) s_min = 2.3 s_min, so a coarse voxel
# map (0.3-0.5 m leaves) keeps whole neighbourhoods where the tile halo's 1 m would cut them.
SEARCH_SPACINGS = 4.0


def _combine(parts: list, cfg: AerosolConfig) -> dict:
    """Over the pooled sample: whether to range-compensate (``auto`` decided once), I_th, alpha
    (median ratio), s_min (:func:`_min_spacing_m`), the search bound (at least
    :data:`SEARCH_SPACINGS` x s_min) and the surface floor (median thickness of the sampled
    neighbourhoods brighter than the surfaces' reference)."""
    values, ranges, ratios, nearest, floors, floor_values, floor_ranges, shape = _pooled(parts)
    if len(floors) < 3 * cfg.k_nn:  # as surface_floor_m on one cloud: too few to measure
        floors = floor_values = floor_ranges = np.zeros(0)
    on = _compensates(values, ranges, cfg)
    if on:
        values = range_compensated(values, ranges)
        floor_values = range_compensated(floor_values, floor_ranges)
    reference = _reference(values, ranges)
    bright = floor_values > reference
    alpha = float(np.median(ratios)) if len(ratios) else np.deg2rad(0.2)
    spacing = _min_spacing_m(nearest, ranges) if len(ranges) else 0.0
    out = {"beam_spacing_rad": cfg.beam_spacing_rad or alpha, "min_spacing_m": spacing,
           "surface_floor_m": float(np.median(floors[bright])) if bright.any() else 0.0,
           "range_compensation": "on" if on else "off", "volume_ratio": cfg.map_volume_ratio,
           "context_share": cfg.map_context_share,
           "volume_min_thickness": cfg.map_volume_min_thickness,
           "flat_ratio": cfg.map_flat_ratio, "wide_ratio": cfg.map_wide_ratio}
    if cfg.max_distance_m is not None:
        out["max_distance_m"] = max(cfg.max_distance_m, SEARCH_SPACINGS * spacing)
    threshold, sparse, _ = _map_gate(values, shape, reference, cfg)
    if threshold is not None:
        out.update(threshold=threshold, sparse_threshold=sparse)
    return out


# Origin-free: alpha this small makes s(r) = max(alpha r, s_min) the spacing floor s_min, and
# the volume test runs within this range of the map's origin (everywhere).
ORIGIN_FREE_ALPHA_RAD = 1e-9
ORIGIN_FREE_RANGE_M = 1e9


def without_origin(cfg: AerosolConfig) -> AerosolConfig:
    """The origin-free aerosol stage (a map without a trajectory): s(r) = s_min, the map's
    spacing floor (alpha ~ 0), so the volume test's bounds are the surface floor and the volume
    ratio; no isolated test (a map of raw scans is sparse far from the sensor, and without the
    range that cannot be told from isolated returns), no range compensation, no range bands
    (the volume test runs everywhere, the floor is one for all ranges), and no test along the
    beams."""
    return replace(cfg, beam_spacing_rad=ORIGIN_FREE_ALPHA_RAD, range_compensation="off",
                   isolated=False, dense_range_m=ORIGIN_FREE_RANGE_M, floor_bins=0,
                   front_ratio=0.0, through_front=0.0, coherent_tolerance=0.0, front_share=0.0,
                   surface_share=0.0, snowfall_share=0.0)


def _tile_seeds(scan: ScanView, index: np.ndarray, queries: np.ndarray,
                cfg: AerosolConfig) -> Seeds | None:
    return seeds_of(scan, index, cfg, queries)[0]


def _resolve_map(tiles: list[TileGroups], n_points: int, cfg: AerosolConfig) -> np.ndarray:
    return resolve_groups(tiles, n_points, min_component=cfg.min_component,
                          join_share=cfg.join_share, k_nn=cfg.k_nn)[0]


STAGE = Stage(12, "The aerosol stage (default)", AerosolConfig, apply,
              needs=frozenset({"intensity", "origin"}),
              fit=StageFit(_gather, _combine, _seen, quiet_warning),
              reach=lambda cfg, reach: _bound(cfg),
              groups=GroupTest(_tile_seeds, tile_groups, _resolve_map, UNTESTED),
              imports=("scipy.spatial", "scipy.sparse.csgraph"), without_origin=without_origin)
