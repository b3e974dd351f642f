"""Maps of every scan of a session put into the world frame, thinned by a voxel grid:

* ``pcl``: PCL's ``VoxelGrid`` (centroid and mean intensity per voxel), what ``pcl_voxel_grid``
  makes of an accumulated ``x y z intensity`` cloud and what FAST-LIO's and LIO-SAM's map
  downsampling does;
* ``first``: the first point of each voxel with every field, as ``smokeclean map --session
  --voxel`` builds it (no value averaged or invented).

Both are written as ``map.pcd`` with the session's ``poses.txt`` (TUM, world frame).
"""

from __future__ import annotations

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.maps.accumulate import first_per_voxel, to_world
from smokeclean.sim.maps.base import (
    SessionReturns,
    SlamMap,
    TrajectoryFile,
    labelled,
    saved_map,
)
from smokeclean.sim.maps.points import MapPoints
from smokeclean.trajectories import Trajectory

MAP_FILE = "map.pcd"
TRAJECTORY_FILE = "poses.txt"


def _trajectory(session) -> dict[str, TrajectoryFile]:
    return {TRAJECTORY_FILE: TrajectoryFile(Trajectory(session.poses, session.times), "tum")}


def build_pcl(session, leaf_m: float, sensor=None) -> SlamMap:
    """Every scan in the world frame through one ``VoxelGrid`` at ``leaf_m``."""
    returns = SessionReturns.of(session.scans)
    points, notes = saved_map([MapPoints.of_scan(scan, first).moved(pose) for scan, first, pose
                               in zip(session.scans, returns.first, session.poses)], leaf_m)
    cloud = labelled(points, returns, {"intensity": points.values["intensity"]})
    return SlamMap("pcl", leaf_m, {MAP_FILE: cloud, **_trajectory(session)}, MAP_FILE,
                   TRAJECTORY_FILE, session.poses[:, :3, 3], list(range(len(session.scans))),
                   points, notes)


def build_first(session, leaf_m: float, sensor=None) -> SlamMap:
    """Every scan in the world frame, the first point of each ``leaf_m`` voxel kept."""
    world = np.concatenate([to_world(scan, pose) for scan, pose in zip(session.scans,
                                                                       session.poses)])
    keep = first_per_voxel(world, leaf_m)
    fields = {axis: world[keep, i].astype(np.float32) for i, axis in enumerate("xyz")}
    for name in session.scans[0].fields:
        if name not in fields:
            fields[name] = np.concatenate([scan.fields[name] for scan in session.scans])[keep]
    n = len(keep)
    made_of = MapPoints(np.column_stack([fields[a] for a in "xyz"]),
                        {"intensity": fields["intensity"]}, keep.astype(np.int64),
                        np.arange(n, dtype=np.int64))
    return SlamMap("first", leaf_m, {MAP_FILE: Cloud(fields), **_trajectory(session)}, MAP_FILE,
                   TRAJECTORY_FILE, session.poses[:, :3, 3], list(range(len(session.scans))),
                   made_of)

