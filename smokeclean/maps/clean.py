"""Cleaning a map in tiles: fit the stages' global parameters once, then test each tile.

A map is in the world frame and has no sensor origin per point. With a trajectory, each point's
origin is the nearest trajectory position (:mod:`.origins`), so the range split and the
range-scaled tests work; without one, the stages that need an origin are skipped and said so.

Two passes over tiles with halos (:mod:`.tiles`):

1. **fit**: each stage with global parameters (an intensity threshold, the moments of a
   statistic, a beam spacing; :class:`~smokeclean.stages.base.StageFit`) gathers them from the
   sampled points of every tile's core (one point in ``stride`` by map index, so the sample does
   not depend on the tiling) and combines them into fixed option values;
2. **apply**: the pipeline runs on each tile (core and halo) with those fixed values; the core's
   stage codes are kept.

Every test then looks no farther than the halo (the sum of the stages' reaches), so the tiled
result equals the untiled one. In a map the adaptive r_min has no scan to budget: r_min is
``range.min_range_m`` or the top of ``range.min_range_bounds_m``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.config import Config
from smokeclean.errors import EmptyCloudError
from smokeclean.maps.origins import RANGE_EDGES_M, nearest_origins, range_histogram
from smokeclean.maps.tiles import Tile, make_tiles
from smokeclean.stages import KEPT, REGISTRY, Partition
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


def _reach_of(config: Config, reach: Reach) -> float:
    """The halo: how far the tests of the enabled stages can look, added up (a stage's decision
    about a point can depend on earlier stages' decisions about its neighbours)."""
    total = 0.0
    for stage in REGISTRY:
        section = getattr(config, stage.name)
        if section.enabled and stage.reach is not None:
            total += stage.reach(section, reach)
    return max(total, 1e-3)


@dataclass
class _State:
    """What the tile tasks read; set before the worker processes start, so they share it.
    ``origin_index``: each point's nearest trajectory pose (None without a trajectory)."""

    cloud: Cloud
    config: Config
    trajectory_m: np.ndarray | None
    origin_index: np.ndarray | None
    stride: int
    tiles: list[Tile] = field(default_factory=list)
    halo_m: float = 0.0
    fits: list[str] = field(default_factory=list)
    codes: np.ndarray | None = None  # every point's stage code so far
    segment: list = field(default_factory=list)  # the stages this pass runs, the last maybe
    # a group stage (decided over the whole map after the pass)


_STATE: _State | None = None


def _tile_cloud(tile: Tile) -> tuple[Cloud, object]:
    cloud = _STATE.cloud.take(tile.points)
    if _STATE.origin_index is None:
        return cloud, "unknown"
    return cloud, _STATE.trajectory_m[_STATE.origin_index[tile.points]]


def _gather_tile(number: int) -> dict[str, object]:
    """Pass 1 on one tile: each fitting stage's part."""
    from smokeclean.pipeline import prepare

    tile = _STATE.tiles[number]
    cloud, origins = _tile_cloud(tile)
    prepared = prepare(cloud, _STATE.config, origins)
    sampled = np.zeros(len(cloud), dtype=bool)
    core = np.arange(len(tile.core))
    sampled[core[tile.core % _STATE.stride == 0]] = True
    parts = {}
    for stage in prepared.stages:
        if stage.name not in _STATE.fits:
            continue
        index = np.flatnonzero(prepared.split.bands[prepared.band(stage)])
        sample = np.flatnonzero(sampled[index])
        parts[stage.name] = stage.fit.gather(prepared.scan, index, sample,
                                             getattr(_STATE.config, stage.name), _STATE.halo_m)
    return parts


def _apply_tile(number: int):
    """Pass 2 on one tile: the segment's stages on the points still kept; the core's codes,
    per-stage core counts, notes, warnings and, for a closing group stage, its seeds (map
    indices)."""
    from smokeclean.filters.aerosol import Seeds
    from smokeclean.pipeline import prepare, run_prepared

    tile = _STATE.tiles[number]
    cloud, origins = _tile_cloud(tile)
    prepared = prepare(cloud, _STATE.config, origins)
    stages = [s for s in _STATE.segment if s in prepared.stages]
    group = stages.pop() if stages and stages[-1].groups is not None else None
    result = run_prepared(prepared, stages=stages, codes=_STATE.codes[tile.points],
                          guard_all=False)
    n_core = len(tile.core)
    codes = result.stage[:n_core]
    counts = [{"name": r.name, "code": r.code, "points_in": int((r.candidates < n_core).sum()),
               "removed": int((codes == r.code).sum()), "milliseconds": r.milliseconds}
              for r in result.stages[1:]]
    seeds = None
    if group is not None:
        started = time.perf_counter()
        index = np.flatnonzero(prepared.split.bands[prepared.band(group)]
                               & (result.stage == KEPT))
        queries = np.flatnonzero(index < n_core)
        found = group.groups.seeds(prepared.scan, index, queries,
                                   getattr(_STATE.config, group.name))
        if found is not None:
            to_map = tile.points[index]
            seeds = Seeds(to_map[found.candidates], to_map[found.rows],
                          np.where(found.neighbours >= 0, to_map[found.neighbours], -1))
        counts.append({"name": group.name, "code": group.code, "points_in": len(queries),
                       "removed": 0, "milliseconds": (time.perf_counter() - started) * 1000})
    return codes, counts, result.notes, result.warnings, seeds


def _segments(config: Config, have: set[str]) -> list[list]:
    """The enabled stages (those the input can run) cut after each group stage."""
    segments, current = [], []
    for stage in REGISTRY:
        if getattr(config, stage.name).enabled and stage.needs <= have:
            current.append(stage)
            if stage.groups is not None:
                segments.append(current)
                current = []
    return segments + ([current] if current else [])


def _fitting_stages(config: Config, have_origin: bool) -> list[str]:
    names = []
    for stage in REGISTRY:
        section = getattr(config, stage.name)
        if section.enabled and stage.fit is not None and (have_origin or
                                                         "origin" not in stage.needs):
            names.append(stage.name)
    return names


def _pool_map(function: Callable, count: int, jobs: int, advance: Callable[[int], None]):
    """function(i) for i < count, on ``jobs`` forked processes sharing the module state."""
    if jobs <= 1 or count <= 1:
        for i in range(count):
            yield function(i)
            advance(1)
        return
    from smokeclean.workers import worker_pool

    with worker_pool(jobs, "fork") as pool:
        for value in pool.map(function, range(count), chunksize=1):
            yield value
            advance(1)


def clean_map(cloud: Cloud, config: Config, trajectory_positions_m: np.ndarray | None = None,
              *, tile_size_m: float = 50.0, jobs: int = 1,
              advance: Callable[[int], None] = lambda n: None) -> MapResult:
    """Clean ``cloud`` (a map, world frame) in tiles; see the module docstring.

    ``advance(n)`` is called as tiles finish, two passes' worth when stages fit parameters.
    """
    global _STATE
    started = time.perf_counter()
    if len(cloud) == 0:
        raise EmptyCloudError("the map holds 0 points; there is nothing to clean")
    config = map_config(config)
    have_origin = trajectory_positions_m is not None
    x, y = cloud.fields["x"], cloud.fields["y"]
    valid = np.isfinite(x) & np.isfinite(y) & np.isfinite(cloud.fields["z"])
    origin_index, ranges = None, np.zeros(0)
    if have_origin:
        trajectory_positions_m = np.asarray(trajectory_positions_m, dtype=np.float64)
        origin_index, ranges = nearest_origins(cloud, trajectory_positions_m)
    max_range = float(ranges[np.isfinite(ranges)].max()) if len(ranges) else 0.0
    if config.range.apply_max_range:
        max_range = min(max_range, _r_max(config))
    stride = max(1, int(valid.sum()) // SAMPLE_POINTS)
    _STATE = _State(cloud, config, trajectory_positions_m, origin_index, stride,
                    fits=_fitting_stages(config, have_origin))
    fitted = {}
    try:
        if _STATE.fits:
            _STATE.halo_m = KNN_BOUND_M
            _STATE.tiles = make_tiles(x, y, max(tile_size_m, KNN_BOUND_M), KNN_BOUND_M)
            parts = list(_pool_map(_gather_tile, len(_STATE.tiles), jobs, advance))
            for stage in REGISTRY:
                if stage.name in _STATE.fits:
                    section = getattr(config, stage.name)
                    values = stage.fit.combine([p[stage.name] for p in parts
                                                if stage.name in p], section)
                    fitted[stage.name] = values
                    config = dataclasses.replace(
                        config, **{stage.name: dataclasses.replace(section, **values)})
            _STATE.config = config
        r_min = config.range.min_range_m if config.range.split else None
        halo = max(_reach_of(config, Reach(max_range, np.deg2rad(0.2), r_min)), KNN_BOUND_M)
        _STATE.halo_m = halo
        _STATE.tiles = tiles = make_tiles(x, y, max(tile_size_m, halo), halo)
        _STATE.codes = np.zeros(len(cloud), dtype=np.uint8)
        per_stage: dict[str, dict] = {}
        notes, warnings = [], []
        have = {"intensity", "origin"} if have_origin else {"intensity"}
        for segment in _segments(config, have):
            _STATE.segment = segment
            seeds = []
            # every tile of the pass reads the codes as they were before it (so the tiles may
            # run in any order, as the untiled run sees them)
            after = _STATE.codes.copy()
            for tile, (core_codes, counts, tile_notes, tile_warnings, tile_seeds) in zip(
                    tiles, _pool_map(_apply_tile, len(tiles), jobs, advance)):
                after[tile.core] = core_codes
                for entry in counts:
                    total = per_stage.setdefault(entry["name"], {
                        **entry, "points_in": 0, "removed": 0, "milliseconds": 0.0})
                    for key in ("points_in", "removed", "milliseconds"):
                        total[key] += entry[key]
                notes += [n for n in tile_notes if n not in notes]
                warnings += [w for w in tile_warnings if w not in warnings]
                if tile_seeds is not None:
                    seeds.append(tile_seeds)
            _STATE.codes = after
            if segment[-1].groups is not None:
                _resolve_groups(segment[-1], seeds, config, per_stage)
        codes = _STATE.codes
    finally:
        _STATE = None
    if not have_origin:
        skipped = [s.name for s in REGISTRY if getattr(config, s.name).enabled
                   and s.needs & {"origin", "scan_lines"}]
        if skipped:
            warnings.insert(0, f"no trajectory: {', '.join(skipped)} not run (they need each "
                               "point's sensor origin); pass --trajectory")
    warnings += _guard_all(codes, per_stage)
    origin_ranges = {"edges_m": [e if np.isfinite(e) else None for e in RANGE_EDGES_M],
                     "points": range_histogram(ranges).tolist()}
    sample = np.flatnonzero(valid & (np.arange(len(cloud)) % stride == 0))
    return MapResult(cloud, codes, config, fitted, list(per_stage.values()), warnings, notes,
                     len(tiles), halo, origin_ranges, (time.perf_counter() - started) * 1000,
                     have_origin, sample)


def _resolve_groups(stage, seeds: list, config: Config, per_stage: dict) -> None:
    """The group stage's map-wide decision over the seeds of every tile."""
    from smokeclean.filters.aerosol import Seeds

    started = time.perf_counter()
    codes = _STATE.codes
    if seeds:
        merged = Seeds(np.concatenate([s.candidates for s in seeds]),
                       np.concatenate([s.rows for s in seeds]),
                       np.vstack([s.neighbours for s in seeds]))
        removed = stage.groups.resolve(merged, len(codes), getattr(config, stage.name))
        codes[removed & (codes == KEPT)] = stage.code
    entry = per_stage.setdefault(stage.name, {"name": stage.name, "code": stage.code,
                                              "points_in": 0, "removed": 0,
                                              "milliseconds": 0.0})
    entry["removed"] = int((codes == stage.code).sum())
    entry["milliseconds"] += (time.perf_counter() - started) * 1000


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
