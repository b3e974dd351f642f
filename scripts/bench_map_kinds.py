#!/usr/bin/env python
"""Every preset on SLAM maps built the way each system builds them, with and without their
trajectories, on a tuning set and a held-out set decided before any tuning.

The split holds out whole factors, not seeds (TUNING_* and HELD_OUT_* below):

* tuning: kinds ``pcl`` (PCL VoxelGrid), ``first`` (first point per voxel), ``fastlio``;
  sensors ``vlp16``, ``os1-64``; scenes ``tunnel``, ``yard``; seeds 0 and 1. A tuning map has
  none of the held-out factors;
* held out, "seen": kinds ``dlo``, ``dlio``, ``liosam``; sensors ``hdl32``, ``vlp32c``,
  ``os0-128``; scenes ``junction``, ``road``; seeds 20 and 21. A held-out map has at least one
  held-out factor (its kind, sensor or scene) and a held-out seed. These 62 maps were looked at
  in the failure analysis of docs/map_kinds.md before the map algorithm changed: they are
  reported as "seen", not as the result;
* fresh held out (FRESH_GRID, the result), declared before any tuning of the map algorithm:
  seeds 40-45, combinations in neither split: sensors with kinds and scenes they were not
  crossed with (HDL-32 in the tunnel, OS0-128 in the yard, VLP-32C in the junction, OS1-64 on
  the road, VLP-16 in the junction; the VLP-16 yard only with the ``legacy`` intensity model),
  leaves 0.1, 0.3 and 0.4 m, aerosols and mixes not used with
  those sensors (smoke+snow, dust+haze, dust+snow), people walking through (``walkers``), one
  session with the ``legacy`` intensity model, and aerosol loads from about 1 % to 45 %. Its
  per-map tables are in docs/map_kinds.md, so it is "seen" from then on, not a result;
* second fresh held out (FRESH2_GRID), declared before any tuning of the changes measured on
  it and run once per algorithm: seeds 60-65, six sessions crossing a sensor with a
  scene (and intensity model) in no other set (HDL-32 on the road with vehicles, VLP-32C in the
  tunnel with dark rubber objects and, with ``legacy`` intensities, in the yard, OS0-128 in the
  tunnel with walkers and on the road with walkers and dark objects, OS1-64 in the junction with
  ``velodyne`` intensities), leaves 0.05-0.4 m, every map kind at least four times (FAST-LIO and
  first-point included), every intensity model of the simulator. Its tables are in
  docs/map_kinds.md, so it is "seen" from then on;
* third fresh held out (FRESH3_GRID), declared before any tuning of the change
  measured on it and run once per algorithm: seeds 80-85, six sessions crossing a sensor, scene
  and intensity model in no other set (VLP-32C in the yard with walkers and a vehicle; OS1-64
  in the junction with walkers and dark objects; HDL-32 in the tunnel and VLP-16 in the tunnel
  with ``ouster`` intensities, the first with dark objects, the second with walkers; OS0-128 in
  the yard with ``legacy`` intensities, two vehicles and a drone hovering in its dust; OS1-64 on
  the road with ``velodyne`` intensities, a walker, vehicles and dark objects), leaves
  0.05-0.4 m (0.15, 0.25 and 0.35 m in no other set), every map kind four to six times. Its
  tables are in docs/map_kinds.md, so it is "seen" from then on;
* fourth fresh held out (FRESH4_GRID, the result), declared before any tuning of the change
  measured on it and run once per algorithm: seeds 100-105, six sessions crossing a sensor,
  scene and intensity model in no other set (HDL-32 in the junction with ``legacy``
  intensities, walkers and a vehicle; VLP-32C on the road with ``ouster`` intensities, a walker
  and dark objects; OS0-128 in the junction with ``velodyne`` intensities and walkers; OS1-64
  in the tunnel with ``legacy`` intensities, dark objects and a drone hovering in its dust;
  VLP-16 in the junction with ``ouster`` intensities, a vehicle and dark objects; OS1-64 in
  the yard with ``velodyne`` intensities, walkers and a vehicle), leaves 0.05-0.4 m (0.12,
  0.18, 0.22 and 0.28 m in no other set), every map kind four or five times.

Each session is simulated once (SessionSpec: the drive, the aerosol, the seed) and every map of
the grid built from it (MapSpec: kind and leaf). The aerosol load of the maps spans about 1 %
to 45 % of their points: thin smoke and FAST-LIO's 2 m blind radius around drone dust give the
light end, dust around a slowly moving drone in voxel maps (dust drawn anew every frame fills
new voxels while the walls fill the same ones) the heavy end. Sessions drive at 1.2 m/s in the
drifts and 3-5 m/s outdoors and are simulated at 2.5-5 scans/s (every second to fourth scan of
a 10 Hz sensor), so that 15-30 scans cover 7-30 m and the keyframe maps (DLO, DLIO, LIO-SAM)
have several keyframes; one heavy-dust session runs at 10 Hz and 0.3 m/s (a drone hovering in
its own dust). Each map is cleaned through ``smokeclean.maps.clean.clean_map`` (what ``smokeclean
map`` runs) for every preset, once with the trajectory file its system writes (read by
``smokeclean.trajectories.read_trajectory``) and once without.

Metrics (aerosol positive): P, R, F1, environment kept, environment within 5 m of the
trajectory kept (the true sensor positions of every scan), small objects kept, removed share,
seconds of ``clean_map``; per map and pooled (counts summed).

    python scripts/bench_map_kinds.py --cache /tmp/bmk            # the full grid
    python scripts/bench_map_kinds.py --cache /tmp/bmk --quick    # three maps
    python scripts/bench_map_kinds.py --cache /tmp/bmk --analyse  # and why default does what
    python scripts/bench_map_kinds.py --cache /tmp/bmk --sets tuning  # only the tuning maps
    python scripts/bench_map_kinds.py --cache /tmp/bmk --sets fresh4 --build-only  # build only
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PRESETS = ("default", "paper", "ror", "sor", "dror", "dsor", "lior", "lidror")
TUNING_KINDS, HELD_OUT_KINDS = ("pcl", "first", "fastlio"), ("dlo", "dlio", "liosam")
TUNING_SENSORS, HELD_OUT_SENSORS = ("vlp16", "os1-64"), ("hdl32", "vlp32c", "os0-128")
TUNING_SCENES, HELD_OUT_SCENES = ("tunnel", "yard"), ("junction", "road")
TUNING_SEEDS, HELD_OUT_SEEDS = (0, 1), (20, 21)
FRESH_SEEDS = (40, 41, 42, 43, 44, 45)
NEAR_M = 5.0


@dataclass(frozen=True)
class SessionSpec:
    sensor: str
    scene: str
    aerosol: str
    frames: int
    speed_mps: float
    rate_hz: float
    seed: int
    walkers: int = 0
    intensity_model: str | None = None  # None: the sensor's own
    vehicles: int = 0
    dark_objects: bool = False

    @property
    def name(self) -> str:
        extra = (f"_w{self.walkers}" if self.walkers else "") + (
            f"_{self.intensity_model}" if self.intensity_model else "") + (
            f"_c{self.vehicles}" if self.vehicles else "") + (
            "_dark" if self.dark_objects else "")
        return (f"{self.sensor}_{self.scene}_{self.aerosol}_f{self.frames}_v{self.speed_mps:g}"
                f"_r{self.rate_hz:g}_s{self.seed}{extra}")


@dataclass(frozen=True)
class MapSpec:
    kind: str
    leaf_m: float | None
    session: SessionSpec

    @property
    def name(self) -> str:
        leaf = "" if self.leaf_m is None else f"_{self.leaf_m:g}"
        return f"{self.kind}{leaf}_{self.session.name}"

    @property
    def held_out(self) -> bool:
        return (self.kind in HELD_OUT_KINDS or self.session.sensor in HELD_OUT_SENSORS
                or self.session.scene in HELD_OUT_SCENES)


def _maps(session: SessionSpec, kinds: dict) -> list[MapSpec]:
    return [MapSpec(kind, leaf, session) for kind, leaves in kinds.items() for leaf in leaves]


TUNING_MAP_KINDS = {"pcl": (0.05, 0.2), "first": (0.1,), "fastlio": (None,)}
HELD_OUT_MAP_KINDS = {"dlo": (0.25, 0.5), "dlio": (0.1, 0.5), "liosam": (0.2, 0.4)}
ALL_MAP_KINDS = {**TUNING_MAP_KINDS, **HELD_OUT_MAP_KINDS}

S = SessionSpec
TUNING_GRID = [
    *_maps(S("vlp16", "tunnel", "smoke+dust", 30, 1.2, 2.5, 0), TUNING_MAP_KINDS),
    *_maps(S("vlp16", "tunnel", "dust", 30, 0.3, 10.0, 1), TUNING_MAP_KINDS),
    *_maps(S("vlp16", "yard", "smoke", 25, 3.0, 5.0, 0), TUNING_MAP_KINDS),
    *_maps(S("os1-64", "tunnel", "smoke", 20, 1.2, 2.5, 1), TUNING_MAP_KINDS),
    *_maps(S("os1-64", "yard", "dust", 20, 3.0, 5.0, 0), TUNING_MAP_KINDS),
]
HELD_OUT_GRID = [
    # held out by kind only: the tuning sensors and scenes, held-out seeds
    *_maps(S("vlp16", "tunnel", "smoke+dust", 30, 1.2, 2.5, 20), HELD_OUT_MAP_KINDS),
    *_maps(S("os1-64", "yard", "dust", 20, 3.0, 5.0, 21), HELD_OUT_MAP_KINDS),
    # held-out sensors and scenes: every kind
    *_maps(S("hdl32", "junction", "smoke", 25, 1.2, 2.5, 20), ALL_MAP_KINDS),
    *_maps(S("vlp32c", "road", "snow", 25, 5.0, 5.0, 20), ALL_MAP_KINDS),
    *_maps(S("os0-128", "junction", "dust", 15, 1.2, 2.5, 21), ALL_MAP_KINDS),
    *_maps(S("vlp16", "road", "smoke+snow", 25, 4.0, 5.0, 21), ALL_MAP_KINDS),
    *_maps(S("hdl32", "yard", "dust", 25, 3.0, 5.0, 21), ALL_MAP_KINDS),
]
# Declared before any tuning of the map algorithm; see the module docstring.
FRESH_GRID = [
    *_maps(S("hdl32", "tunnel", "dust", 25, 1.2, 2.5, 40),
           {"pcl": (0.1, 0.3), "dlo": (0.3,), "dlio": (0.3,), "liosam": (0.3,),
            "fastlio": (None,)}),
    *_maps(S("os0-128", "yard", "smoke+snow", 15, 3.0, 5.0, 41, walkers=3),
           {"pcl": (0.1,), "dlio": (0.1, 0.4), "liosam": (0.3,), "first": (0.3,)}),
    *_maps(S("vlp32c", "junction", "dust+haze", 25, 1.2, 2.5, 42, walkers=2),
           {"pcl": (0.1, 0.4), "dlo": (0.3,), "dlio": (0.3,), "liosam": (0.2,),
            "first": (0.1,)}),
    *_maps(S("os1-64", "road", "dust+snow", 20, 4.0, 5.0, 43),
           {"pcl": (0.3,), "dlo": (0.4,), "liosam": (0.4,), "fastlio": (None,)}),
    *_maps(S("vlp16", "junction", "smoke", 30, 1.2, 2.5, 44, walkers=2),
           {"pcl": (0.1, 0.3), "dlo": (0.3,), "dlio": (0.1,), "liosam": (0.3,),
            "first": (0.3,)}),
    *_maps(S("vlp16", "yard", "dust", 30, 0.3, 10.0, 45, intensity_model="legacy"),
           {"pcl": (0.1,), "dlio": (0.3,), "liosam": (0.4,)}),
]
# The second fresh set, declared before any tuning of the change measured on it (FRESH_GRID's
# per-map tables are in docs/map_kinds.md, so it is seen from then on); see the module docstring.
FRESH2_SEEDS = (60, 61, 62, 63, 64, 65)
FRESH2_GRID = [
    *_maps(S("hdl32", "road", "dust+snow", 20, 4.0, 5.0, 60, vehicles=2),
           {"pcl": (0.2,), "first": (0.2,), "dlo": (0.25,), "liosam": (0.3,),
            "fastlio": (None,)}),
    *_maps(S("vlp32c", "tunnel", "smoke", 30, 1.2, 2.5, 61, dark_objects=True),
           {"pcl": (0.05,), "first": (0.05,), "dlo": (0.4,), "dlio": (0.2,),
            "fastlio": (None,)}),
    *_maps(S("os0-128", "tunnel", "dust+haze", 15, 1.2, 2.5, 62, walkers=2),
           {"pcl": (0.2,), "first": (0.2,), "dlo": (0.2,), "dlio": (0.1,),
            "liosam": (0.1,)}),
    *_maps(S("os1-64", "junction", "smoke+dust", 20, 1.2, 2.5, 63, intensity_model="velodyne"),
           {"pcl": (0.15,), "first": (0.3,), "dlio": (0.3,), "liosam": (0.2,),
            "fastlio": (None,)}),
    *_maps(S("vlp32c", "yard", "smoke+snow", 25, 3.0, 5.0, 64, intensity_model="legacy"),
           {"pcl": (0.3,), "dlo": (0.3,), "dlio": (0.4,), "liosam": (0.4,),
            "fastlio": (None,)}),
    *_maps(S("os0-128", "road", "smoke", 15, 4.0, 5.0, 65, walkers=3, dark_objects=True),
           {"first": (0.4,), "dlo": (0.15,), "dlio": (0.25,), "liosam": (0.25,),
            "fastlio": (None,)}),
]
# The third fresh set, declared before any tuning of the change measured on it (FRESH2_GRID's
# per-map tables are in docs/map_kinds.md, so it is seen from then on); see the module docstring.
FRESH3_SEEDS = (80, 81, 82, 83, 84, 85)
FRESH3_GRID = [
    *_maps(S("vlp32c", "yard", "smoke+dust", 25, 3.0, 5.0, 80, walkers=2, vehicles=1),
           {"pcl": (0.25,), "first": (0.15,), "dlo": (0.35,), "liosam": (0.15,),
            "fastlio": (None,)}),
    *_maps(S("os1-64", "junction", "smoke", 25, 1.2, 2.5, 81, walkers=2, dark_objects=True),
           {"pcl": (0.1,), "first": (0.25,), "dlo": (0.1,), "dlio": (0.15,),
            "liosam": (0.35,)}),
    *_maps(S("hdl32", "tunnel", "smoke+dust", 30, 1.2, 2.5, 82, intensity_model="ouster",
             dark_objects=True),
           {"pcl": (0.35,), "first": (0.05,), "dlio": (0.25,), "liosam": (0.25,),
            "fastlio": (None,)}),
    *_maps(S("os0-128", "yard", "dust", 30, 0.3, 10.0, 83, intensity_model="legacy",
             vehicles=2),
           {"pcl": (0.15,), "dlo": (0.3,), "dlio": (0.35,), "liosam": (0.2,),
            "fastlio": (None,)}),
    *_maps(S("vlp16", "tunnel", "dust+haze", 20, 1.2, 2.5, 84, intensity_model="ouster",
             walkers=2),
           {"first": (0.35,), "dlo": (0.15,), "dlio": (0.05,), "liosam": (0.3,),
            "fastlio": (None,)}),
    *_maps(S("os1-64", "road", "smoke+snow", 20, 4.0, 5.0, 85, intensity_model="velodyne",
             walkers=1, vehicles=2, dark_objects=True),
           {"pcl": (0.4,), "first": (0.2,), "dlo": (0.2,), "dlio": (0.4,),
            "fastlio": (None,)}),
]
# The fourth fresh set, declared before any tuning of the change measured on it (FRESH3_GRID's
# per-map tables are in docs/map_kinds.md, so it is seen from then on); see the module docstring.
FRESH4_SEEDS = (100, 101, 102, 103, 104, 105)
FRESH4_GRID = [
    *_maps(S("hdl32", "junction", "dust+haze", 25, 1.2, 2.5, 100, intensity_model="legacy",
             walkers=2, vehicles=1),
           {"pcl": (0.12,), "first": (0.2,), "dlo": (0.2,), "dlio": (0.3,),
            "fastlio": (None,)}),
    *_maps(S("vlp32c", "road", "smoke+snow", 20, 4.0, 5.0, 101, intensity_model="ouster",
             walkers=1, dark_objects=True),
           {"pcl": (0.3,), "first": (0.1,), "dlio": (0.18,), "liosam": (0.12,),
            "fastlio": (None,)}),
    *_maps(S("os0-128", "junction", "smoke+dust", 20, 1.2, 2.5, 102,
             intensity_model="velodyne", walkers=2),
           {"pcl": (0.22,), "first": (0.4,), "dlo": (0.12,), "dlio": (0.1,),
            "liosam": (0.28,)}),
    *_maps(S("os1-64", "tunnel", "dust", 30, 0.3, 10.0, 103, intensity_model="legacy",
             dark_objects=True),
           {"pcl": (0.05,), "first": (0.12,), "dlo": (0.28,), "liosam": (0.18,),
            "fastlio": (None,)}),
    *_maps(S("vlp16", "junction", "smoke+haze", 25, 1.2, 2.5, 104, intensity_model="ouster",
             vehicles=1, dark_objects=True),
           {"first": (0.28,), "dlo": (0.4,), "dlio": (0.22,), "liosam": (0.05,),
            "fastlio": (None,)}),
    *_maps(S("os1-64", "yard", "dust+snow", 20, 3.0, 5.0, 105, intensity_model="velodyne",
             walkers=3, vehicles=1),
           {"pcl": (0.18,), "dlo": (0.05,), "dlio": (0.28,), "liosam": (0.22,)}),
]
QUICK = ("pcl_0.2_vlp16_tunnel_smoke+dust_f30_v1.2_r2.5_s0",
         "dlo_0.25_vlp16_tunnel_smoke+dust_f30_v1.2_r2.5_s20",
         "liosam_0.2_vlp16_tunnel_smoke+dust_f30_v1.2_r2.5_s20")


def _check_split() -> None:
    """The declared grid keeps to the split: no tuning map has a held-out factor or seed, every
    held-out map has one of each."""
    for spec in TUNING_GRID:
        assert not spec.held_out and spec.session.seed in TUNING_SEEDS, spec.name
    for spec in HELD_OUT_GRID:
        assert spec.held_out and spec.session.seed in HELD_OUT_SEEDS, spec.name
    seen = {(s.kind, s.leaf_m, s.session.sensor, s.session.scene, s.session.aerosol)
            for s in TUNING_GRID + HELD_OUT_GRID}
    crossed = {(s.session.sensor, s.session.scene, s.session.intensity_model)
               for s in TUNING_GRID + HELD_OUT_GRID}
    for grid, seeds in ((FRESH_GRID, FRESH_SEEDS), (FRESH2_GRID, FRESH2_SEEDS),
                        (FRESH3_GRID, FRESH3_SEEDS), (FRESH4_GRID, FRESH4_SEEDS)):
        for spec in grid:
            s = spec.session
            assert s.seed in seeds and (s.sensor, s.scene, s.intensity_model) not in crossed, \
                spec.name
            assert (spec.kind, spec.leaf_m, s.sensor, s.scene, s.aerosol) not in seen, \
                spec.name
        seen |= {(s.kind, s.leaf_m, s.session.sensor, s.session.scene, s.session.aerosol)
                 for s in grid}
        crossed |= {(s.session.sensor, s.session.scene, s.session.intensity_model)
                    for s in grid}
    for grid in (FRESH2_GRID, FRESH3_GRID, FRESH4_GRID):
        kinds = [s.kind for s in grid]
        assert all(kinds.count(kind) >= 4 for kind in ALL_MAP_KINDS), kinds


_check_split()


# --- building (cached) ----------------------------------------------------------------------

def _session_path(cache: Path, spec: SessionSpec) -> Path:
    return cache / "sessions" / f"{spec.name}.npz"


def load_session(cache: Path, spec: SessionSpec):
    """The simulated session of ``spec``, from the cache or simulated and cached (scans, poses
    and times in one npz)."""
    from smokeclean.cloud import Cloud
    from smokeclean.io.atomic import atomic_path
    from smokeclean.sim import Session, simulate_session

    path = _session_path(cache, spec)
    if path.exists():
        with np.load(path) as data:
            bounds = np.r_[0, np.cumsum(data["sizes"])]
            names = [n[len("field_"):] for n in data.files if n.startswith("field_")]
            fields = {n: data[f"field_{n}"] for n in names}
            scans = [Cloud({n: v[a:b] for n, v in fields.items()})
                     for a, b in zip(bounds[:-1], bounds[1:])]
            return Session(spec.sensor, spec.scene, spec.aerosol, spec.seed, scans,
                           data["poses"], data["times"], None)
    session = simulate_session(spec.sensor, spec.scene, spec.aerosol, frames=spec.frames,
                               speed_mps=spec.speed_mps, rate_hz=spec.rate_hz, seed=spec.seed,
                               walkers=spec.walkers, intensity_model=spec.intensity_model,
                               vehicles=spec.vehicles, dark_objects=spec.dark_objects)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(session.scans[0].fields)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, sizes=[len(s) for s in session.scans], poses=session.poses,
                     times=session.times,
                     **{f"field_{n}": np.concatenate([s.fields[n] for s in session.scans])
                        for n in names})
    return session


def map_folder(cache: Path, spec: MapSpec) -> Path:
    return cache / "maps" / spec.name


def build_session_maps(cache: Path, session: SessionSpec, specs: list[MapSpec]) -> float:
    """Simulate ``session`` (if not cached) and write every map of ``specs`` not yet written;
    the seconds spent building maps (simulation excluded)."""
    from smokeclean.sim.maps import MANIFEST, build_map, write_map

    todo = [s for s in specs if not (map_folder(cache, s) / MANIFEST).exists()]
    if not todo:
        return 0.0
    loaded = load_session(cache, session)
    total = 0.0
    for spec in todo:
        started = time.perf_counter()
        slam_map = build_map(loaded, spec.kind, spec.leaf_m)
        seconds = time.perf_counter() - started
        total += seconds
        about = {"sensor": session.sensor, "scene": session.scene, "aerosol": session.aerosol,
                 "seed": session.seed, "frames": session.frames,
                 "speed_mps": session.speed_mps, "rate_hz": session.rate_hz,
                 "build_seconds": round(seconds, 3)}
        write_map(slam_map, map_folder(cache, spec), about)
    return total


# --- cleaning and scoring ---------------------------------------------------------------------

@dataclass
class Run:
    """One preset on one map, with or without the trajectory."""

    map: str
    preset: str
    trajectory: bool
    counts: object
    removed: int
    points: int
    seconds: float
    warnings: list


def _near_offsets(positions: np.ndarray, scan_positions_m: np.ndarray) -> np.ndarray:
    """Each point's offset from the nearest true sensor position (|offset| < 5 m: near)."""
    from smokeclean.maps.origins import nearest_origins

    index, _ = nearest_origins(positions, scan_positions_m)
    return positions - scan_positions_m[index]


def clean_one(cache: Path, spec: MapSpec, presets: tuple[str, ...] = PRESETS,
              overrides: dict | None = None) -> list[Run]:
    """Every preset of ``presets`` on the cached map of ``spec``, with and without its
    trajectory; ``overrides`` (``{"aerosol.k_nn": 24}``) change ``default`` (for tuning)."""
    import smokeclean
    from smokeclean.analysis.metrics import count
    from smokeclean.config import preset_config, resolve
    from smokeclean.maps.clean import clean_map
    from smokeclean.sim.maps import MANIFEST
    from smokeclean.trajectories import read_trajectory

    folder = map_folder(cache, spec)
    facts = json.loads((folder / MANIFEST).read_text())
    cloud = smokeclean.load(folder / facts["map"])
    trajectory = read_trajectory(folder / facts["trajectory"]).positions_m
    labels = cloud.column("label")
    offsets = _near_offsets(cloud.positions, np.asarray(facts["scan_positions_m"]))
    runs = []
    for preset in presets:
        config = resolve(preset, overrides=overrides)[1] if preset == "default" and overrides \
            else preset_config(preset)
        for with_trajectory in (True, False):
            started = time.perf_counter()
            result = clean_map(cloud, config, trajectory if with_trajectory else None, jobs=1)
            seconds = time.perf_counter() - started
            removed = result.smoke_mask
            runs.append(Run(spec.name, preset, with_trajectory,
                            count(labels, removed, offsets, near_m=NEAR_M), int(removed.sum()),
                            len(cloud), seconds, list(result.warnings)))
    return runs


# --- tables -------------------------------------------------------------------------------------

def _f(value: float, pct: bool = False) -> str:
    if value != value:
        return "n/a"
    return f"{100 * value:.2f}" if pct else f"{value:.3f}"


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    from smokeclean.tables import markdown_table

    return markdown_table(header, rows, [False] + [True] * (len(header) - 1))


def maps_table(cache: Path, specs: list[MapSpec]) -> str:
    from smokeclean.sim.maps import MANIFEST

    rows = []
    for spec in specs:
        facts = json.loads((map_folder(cache, spec) / MANIFEST).read_text())
        s = spec.session
        rows.append([spec.name, spec.kind, "-" if spec.leaf_m is None else f"{spec.leaf_m:g}",
                     s.sensor, s.scene, s.aerosol, str(s.frames), str(len(facts["keyframes"])),
                     str(facts["points"]), f"{100 * facts['aerosol_share']:.1f}",
                     f"{100 * facts['object_share']:.1f}"])
    return _markdown(["map", "kind", "leaf m", "sensor", "scene", "aerosol", "scans",
                      "keyframes", "points", "aerosol %", "objects %"], rows)


def _presets(runs: list[Run]) -> list[str]:
    """The presets that ran, in the order of PRESETS."""
    return [p for p in PRESETS if any(r.preset == p for r in runs)]


def per_map_table(runs: list[Run], specs: list[MapSpec], with_trajectory: bool) -> str:
    """F1 of every preset per map, and what default keeps and removes."""
    presets = _presets(runs)
    by = {(r.map, r.preset): r for r in runs if r.trajectory == with_trajectory}
    rows = []
    for spec in specs:
        if (spec.name, "default") not in by:
            continue
        d = by[(spec.name, "default")]
        rows.append([spec.name, *(_f(by[(spec.name, p)].counts.f1) for p in presets),
                     _f(d.counts.env_kept, True), _f(d.counts.env_kept_near, True),
                     _f(d.counts.objects_kept_frac, True), _f(d.removed / d.points, True)])
    return _markdown(["map", *presets, "default env kept %", "default env <5 m kept %",
                      "default objects kept %", "default removed %"], rows)


def pooled_table(runs: list[Run], with_trajectory: bool) -> str:
    from smokeclean.analysis.metrics import pooled

    rows = []
    for preset in _presets(runs):
        chosen = [r for r in runs if r.preset == preset and r.trajectory == with_trajectory]
        if not chosen:
            continue
        c = pooled(r.counts for r in chosen)
        removed = sum(r.removed for r in chosen) / max(sum(r.points for r in chosen), 1)
        rows.append([preset, str(c.aerosol), _f(c.precision), _f(c.recall), _f(c.f1),
                     _f(c.env_kept, True), _f(c.env_kept_near, True),
                     _f(c.objects_kept_frac, True), _f(removed, True),
                     f"{sum(r.seconds for r in chosen):.1f}"])
    return _markdown(["preset", "aerosol pts", "P", "R", "F1", "env kept %", "env <5 m kept %",
                      "objects kept %", "removed %", "seconds"], rows)


def kind_table(runs: list[Run], specs: list[MapSpec], with_trajectory: bool) -> str:
    """F1 of every preset pooled per map kind, and what default keeps."""
    from smokeclean.analysis.metrics import pooled

    kind_of = {s.name: s.kind for s in specs}
    presets = _presets(runs)
    rows = []
    for kind in dict.fromkeys(s.kind for s in specs):
        counts = {}
        for preset in presets:
            chosen = [r for r in runs if r.preset == preset and r.trajectory == with_trajectory
                      and kind_of.get(r.map) == kind]
            counts[preset] = pooled(r.counts for r in chosen) if chosen else None
        if counts["default"] is None:
            continue
        d = counts["default"]
        maps = sum(1 for s in specs if s.kind == kind)
        rows.append([kind, str(maps), *(_f(counts[p].f1) for p in presets),
                     _f(d.env_kept, True), _f(d.env_kept_near, True),
                     _f(d.objects_kept_frac, True)])
    return _markdown(["kind", "maps", *presets, "default env kept %", "default env <5 m kept %",
                      "default objects kept %"], rows)


def report(title: str, runs: list[Run], specs: list[MapSpec]) -> str:
    parts = []
    for with_trajectory in (True, False):
        mode = "with their trajectories" if with_trajectory else "without a trajectory"
        parts += [f"**{title}, {mode}**, F1 per preset per map\n",
                  per_map_table(runs, specs, with_trajectory),
                  f"\n{title}, {mode}, pooled (counts summed over the maps)\n",
                  pooled_table(runs, with_trajectory),
                  f"\n{title}, {mode}, F1 pooled per map kind\n",
                  kind_table(runs, specs, with_trajectory), ""]
    warned = sorted({w for r in runs if r.preset == "default" for w in r.warnings})
    if warned:
        parts.append(f"{title}: what `default` warned\n\n" + "\n".join(f"- {w}"
                                                                          for w in warned))
    return "\n".join(parts)


# --- running ----------------------------------------------------------------------------------

def _build_task(args):
    cache, session, specs = args
    return build_session_maps(cache, session, specs)


def _clean_task(args):
    cache, spec, presets, overrides = args
    return clean_one(cache, spec, presets, overrides)


def run(cache: Path, specs: list[MapSpec], jobs: int, presets: tuple[str, ...] = PRESETS,
        overrides: dict | None = None) -> tuple[list[Run], dict]:
    """Build what is missing, clean every map with ``presets`` (none: only build); (runs,
    timings)."""
    from smokeclean.workers import worker_pool

    sessions: dict[SessionSpec, list[MapSpec]] = {}
    for spec in specs:
        sessions.setdefault(spec.session, []).append(spec)
    timings = {}
    started = time.perf_counter()
    tasks = [(cache, session, chosen) for session, chosen in sessions.items()]
    with worker_pool(jobs) as pool:
        build_seconds = list(pool.map(_build_task, tasks))
        timings["build"] = time.perf_counter() - started
        timings["map building"] = sum(build_seconds)
        started = time.perf_counter()
        runs = [r for rs in pool.map(_clean_task, [(cache, s, presets, overrides)
                                                    for s in specs if presets]) for r in rs]
    timings["cleaning"] = time.perf_counter() - started
    return runs, timings


def _override(text: str) -> tuple[str, object]:
    """``aerosol.k_nn=24`` -> ("aerosol.k_nn", 24): the value read as JSON, else a string."""
    key, sep, value = text.partition("=")
    if not sep:
        raise SystemExit(f"--set {text}: write SECTION.OPTION=VALUE")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cache", type=Path, required=True,
                        help="folder caching the simulated sessions and built maps")
    parser.add_argument("--quick", action="store_true", help=f"only {len(QUICK)} maps")
    parser.add_argument("--analyse", action="store_true",
                        help="also print what default's intensity gate and geometry saw")
    parser.add_argument("-j", "--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--sets", default="fresh4,fresh3,fresh2,fresh,seen,tuning",
                        help="which sets to run, comma-separated: fresh4 (the fourth fresh "
                             "held-out maps: the result), fresh3 (the third fresh set, seen "
                             "since its tables were read), fresh2 (the second fresh set, seen "
                             "since its tables were read), fresh (the first fresh set, seen "
                             "since its tables were read), seen (the held-out maps of the "
                             "analysis), tuning")
    parser.add_argument("--presets", default=",".join(PRESETS),
                        help="which presets to run, comma-separated")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.OPTION=VALUE",
                        help="change an option of default (tuning; repeatable), e.g. "
                             "aerosol.k_nn=24")
    parser.add_argument("--build-only", action="store_true",
                        help="build the maps and print their table; clean nothing")
    args = parser.parse_args(argv)

    grids = {"fresh4": ("Fourth fresh held-out maps (the result)", FRESH4_GRID),
             "fresh3": ("Third fresh held-out maps (seen, not a result)", FRESH3_GRID),
             "fresh2": ("Second fresh held-out maps (seen, not a result)", FRESH2_GRID),
             "fresh": ("First fresh held-out maps (seen, not a result)", FRESH_GRID),
             "seen": ("Held-out maps seen in the analysis (not a result)", HELD_OUT_GRID),
             "tuning": ("Tuning maps (what may be tuned on, not a result)", TUNING_GRID)}
    chosen = [name for name in grids if name in args.sets.split(",")]
    sets = {name: [s for s in grids[name][1] if not args.quick or s.name in QUICK]
            for name in chosen}
    specs = [s for name in chosen for s in sets[name]]
    presets = () if args.build_only else tuple(p for p in PRESETS
                                               if p in args.presets.split(","))
    started = time.perf_counter()
    overrides = dict(_override(text) for text in args.set)
    runs, timings = run(args.cache, specs, args.jobs, presets, overrides)
    print("**The maps**\n")
    print(maps_table(args.cache, specs))
    for name in chosen if presets else ():
        names = {s.name for s in sets[name]}
        print()
        print(report(grids[name][0], [r for r in runs if r.map in names], sets[name]))
    if args.analyse:
        from map_kinds_analysis import analyse

        print()
        print(analyse(args.cache, specs))
    print(f"\n(building {timings['build']:.0f} s wall, of which map building "
          f"{timings['map building']:.0f} s; cleaning {timings['cleaning']:.0f} s; in all "
          f"{time.perf_counter() - started:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
