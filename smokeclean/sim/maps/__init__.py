"""SLAM maps of simulated sessions, built the way each system builds and saves them, labelled.

>>> from smokeclean.sim import simulate_session
>>> from smokeclean.sim.maps import build_map, write_map
>>> session = simulate_session("vlp16", "tunnel", "smoke+dust", frames=40)   # doctest: +SKIP
>>> slam_map = build_map(session, "dlo", leaf_m=0.25)                      # doctest: +SKIP
>>> write_map(slam_map, "dlo/")             # dlo_map.pcd, kitti_traj.txt   # doctest: +SKIP

Kinds (:data:`KINDS`), their files and what ``leaf_m`` means:

=========  ===================================================  ==========================
kind       files                                                ``leaf_m`` (default)
=========  ===================================================  ==========================
pcl        map.pcd (PCL VoxelGrid of every scan), poses.txt     the VoxelGrid leaf (0.1)
dlo        dlo_map.pcd, kitti_traj.txt                          ``save_pcd`` leaf (0.25)
dlio       dlio_map.pcd, poses_tum.txt                          ``save_pcd`` leaf (0.25)
liosam     GlobalMap.pcd, CornerMap.pcd, SurfMap.pcd,           surface leaf (0.4; edges
           trajectory.pcd, transformations.pcd                  half of it)
fastlio    scans.pcd, poses_tum.txt                             none (not voxel-filtered)
first      map.pcd (first point per voxel), poses.txt           the voxel (0.1)
=========  ===================================================  ==========================

Every map carries ``label`` (uint8: 0 environment, 1 aerosol, 2 small object) and ``source``
(uint8, :mod:`smokeclean.sim.codes`) after the system's own fields: the majority of the
simulated returns that made each point. Each builder's module says what it reproduces.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import ConfigError
from smokeclean.sim.maps.accumulated import build_first, build_pcl
from smokeclean.sim.maps.base import SlamMap, TrajectoryFile
from smokeclean.sim.maps.dlo import build_dlio, build_dlo
from smokeclean.sim.maps.fastlio import build_fastlio
from smokeclean.sim.maps.liosam import build_liosam

BUILDERS: dict[str, Callable[..., SlamMap]] = {
    "pcl": build_pcl, "dlo": build_dlo, "dlio": build_dlio, "liosam": build_liosam,
    "fastlio": build_fastlio, "first": build_first,
}
KINDS = tuple(BUILDERS)
DEFAULT_LEAF_M = {"pcl": 0.1, "dlo": 0.25, "dlio": 0.25, "liosam": 0.4, "fastlio": None,
                  "first": 0.1}
MIN_LEAF_M, MAX_LEAF_M = 0.01, 10.0
MANIFEST = "simulation.json"

__all__ = ["BUILDERS", "DEFAULT_LEAF_M", "KINDS", "SlamMap", "build_map", "check_leaf",
           "write_map"]


def check_leaf(kind: str, leaf_m: float | None) -> float | None:
    """The leaf ``kind`` is built with: ``leaf_m``, or the kind's default; a ConfigError for an
    unknown kind, a leaf out of [0.01, 10] m, or a leaf given to ``fastlio``."""
    if kind not in BUILDERS:
        raise ConfigError(f"unknown map kind '{kind}'; choose one of: {', '.join(KINDS)}")
    if leaf_m is None:
        return DEFAULT_LEAF_M[kind]
    if DEFAULT_LEAF_M[kind] is None:
        raise ConfigError(f"a {kind} map is not voxel-filtered; give no leaf")
    if not (np.isfinite(leaf_m) and MIN_LEAF_M <= leaf_m <= MAX_LEAF_M):
        raise ConfigError(f"leaf must be within [{MIN_LEAF_M}, {MAX_LEAF_M}] m, got {leaf_m}")
    return float(leaf_m)


def build_map(session, kind: str, leaf_m: float | None = None, sensor=None) -> SlamMap:
    """The map ``kind`` builds from ``session`` (a :class:`~smokeclean.sim.Session`) at
    ``leaf_m`` (None: the kind's default); ``sensor`` when the session's was not one of
    :data:`~smokeclean.sim.SENSORS` (LIO-SAM and FAST-LIO need its beams and columns)."""
    leaf_m = check_leaf(kind, leaf_m)
    return BUILDERS[kind](session, leaf_m, sensor)


def summary(slam_map: SlamMap) -> dict:
    """What a map is made of: points, aerosol share, keyframes, files, notes, and every scan's
    sensor position in the map's frame (the truth, also where no trajectory file has it)."""
    label = slam_map.cloud.fields["label"]
    return {"kind": slam_map.kind, "leaf_m": slam_map.leaf_m, "map": slam_map.map_file,
            "trajectory": slam_map.trajectory_file, "points": int(len(label)),
            "aerosol_share": float(np.mean(label == 1)) if len(label) else 0.0,
            "object_share": float(np.mean(label == 2)) if len(label) else 0.0,
            "keyframes": [int(k) for k in slam_map.keyframes],
            "files": sorted(slam_map.files), "notes": slam_map.notes,
            "scan_positions_m": np.round(slam_map.scan_positions_m, 6).tolist()}


def write_map(slam_map: SlamMap, folder: str | os.PathLike, about: dict | None = None) -> Path:
    """Write every file of ``slam_map`` into ``folder`` (created), atomically, and
    ``simulation.json`` (:func:`summary` and ``about``, e.g. how the session was simulated)."""
    from smokeclean.io import save
    from smokeclean.io.atomic import atomic_path
    from smokeclean.trajectories import write_poses

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, content in slam_map.files.items():
        if isinstance(content, Cloud):
            save(content, folder / name)
        elif isinstance(content, TrajectoryFile):
            write_poses(content.trajectory, folder / name, content.format)
    with atomic_path(folder / MANIFEST) as tmp:
        tmp.write_text(json.dumps({**summary(slam_map), **(about or {})}, indent=2) + "\n")
    return folder
