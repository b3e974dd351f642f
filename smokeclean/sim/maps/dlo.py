"""DLO's ``dlo_map.pcd`` and DLIO's ``dlio_map.pcd``, built as their odometry and map nodes do
(vectr-ucla/direct_lidar_odometry and direct_lidar_inertial_odometry, ``cfg/params.yaml``):

* **DLO**: each scan is cropped (the 1 m cube around the sensor removed) and voxelised at
  0.25 m in the sensor frame; a keyframe scan (:func:`~.keyframes.dlo_keyframes`, DLO's stepped
  distance) is moved into the odometry frame and voxelised at 0.5 m (the submap filter); the map
  node voxelises each keyframe again at 0.25 m and appends it; ``save_pcd LEAF`` voxelises the
  whole map at LEAF and writes ``x y z intensity``. ``save_traj`` writes ``kitti_traj.txt``: the
  pose of every scan after the first (12 numbers per line, no times).
* **DLIO**: each scan is cropped (1 m), deskewed into the odometry frame and voxelised there at
  0.25 m; a keyframe (DLIO's clamped distance) is voxelised again at 0.25 m by the map node;
  ``save_pcd LEAF`` as DLO. Its point type is ``x y z intensity`` and a union of ``t`` (uint32
  ns), ``time`` (float32 s) and ``timestamp`` (float64 s): PCL's ``VoxelGrid`` averages only
  x y z and intensity of such a point and leaves the union at the zero of a freshly allocated
  cloud, so the saved ``t``, ``time`` and ``timestamp`` are 0. DLIO saves no trajectory; its
  odometry is written as ``poses_tum.txt`` (TUM), as users export it.

Every frame is the odometry frame: the first scan's sensor pose is the identity. The simulated
scans carry no motion distortion, so deskewing moves a scan by its pose.
"""

from __future__ import annotations

import numpy as np

from smokeclean.sim.maps.base import (
    SessionReturns,
    SlamMap,
    TrajectoryFile,
    crop_box,
    labelled,
    odometry_poses,
    saved_map,
)
from smokeclean.sim.maps.keyframes import (
    dlio_distance_m,
    dlo_distance_m,
    dlo_keyframes,
    spaciousness,
)
from smokeclean.sim.maps.points import MapPoints
from smokeclean.trajectories import Trajectory

CROP_HALF_SIZE_M = 1.0     # preprocessing/cropBoxFilter/size
SCAN_LEAF_M = 0.25         # preprocessing/voxelFilter/(scan/)res
DLO_SUBMAP_LEAF_M = 0.5    # DLO preprocessing/voxelFilter/submap/res
MAP_LEAF_M = 0.25          # DLO mapNode/leafSize, DLIO map/sparse/leafSize


def _keyframe_map(session, leaf_m: float, scan_leaf_m: float | None,
                  world_leaves_m: tuple[float, ...], median_range_m, distance_m):
    """(returns, odometry poses, keyframes, map points, notes) of a DLO-like map: each scan
    cropped, and voxelised at ``scan_leaf_m`` in the sensor frame when given; keyframes by
    ``distance_m`` of the spaciousness of ``median_range_m`` of those scans; each keyframe moved
    into the odometry frame and voxelised at each of ``world_leaves_m``; the whole map voxelised
    at ``leaf_m``."""
    returns = SessionReturns.of(session.scans)
    scans = [crop_box(MapPoints.of_scan(scan, first), CROP_HALF_SIZE_M)
             for scan, first in zip(session.scans, returns.first)]
    if scan_leaf_m is not None:
        scans = [points.voxelised(scan_leaf_m)[0] for points in scans]
    odom = odometry_poses(session.poses)
    medians = np.array([median_range_m(p.xyz) if len(p) else 0.0 for p in scans])
    keys = dlo_keyframes(odom, distance_m(spaciousness(medians)))
    parts = []
    for k in keys:
        points = scans[k].moved(odom[k])
        for world_leaf_m in world_leaves_m:
            points = points.voxelised(world_leaf_m)[0]
        parts.append(points)
    points, notes = saved_map(parts, leaf_m)
    return returns, odom, keys, points, notes


def build_dlo(session, leaf_m: float, sensor=None) -> SlamMap:
    """DLO's saved map at ``save_pcd`` leaf ``leaf_m`` (see the module docstring)."""
    returns, odom, keys, points, notes = _keyframe_map(
        session, leaf_m, SCAN_LEAF_M, (DLO_SUBMAP_LEAF_M, MAP_LEAF_M),
        lambda xyz: float(np.median(np.linalg.norm(xyz, axis=1))), dlo_distance_m)
    cloud = labelled(points, returns, {"intensity": points.values["intensity"]})
    files = {"dlo_map.pcd": cloud,
             "kitti_traj.txt": TrajectoryFile(Trajectory(odom[1:]), "kitti")}
    return SlamMap("dlo", leaf_m, files, "dlo_map.pcd", "kitti_traj.txt", odom[:, :3, 3], keys,
                   points, notes)


def build_dlio(session, leaf_m: float, sensor=None) -> SlamMap:
    """DLIO's saved map at ``save_pcd`` leaf ``leaf_m`` (see the module docstring)."""
    returns, odom, keys, points, notes = _keyframe_map(
        session, leaf_m, None, (SCAN_LEAF_M, MAP_LEAF_M),
        lambda xyz: float(np.median(np.hypot(xyz[:, 0], xyz[:, 1]))), dlio_distance_m)
    n = len(points)
    cloud = labelled(points, returns, {"intensity": points.values["intensity"],
                                       "t": np.zeros(n, np.uint32),
                                       "time": np.zeros(n, np.float32),
                                       "timestamp": np.zeros(n, np.float64)})
    files = {"dlio_map.pcd": cloud,
             "poses_tum.txt": TrajectoryFile(Trajectory(odom, session.times), "tum")}
    return SlamMap("dlio", leaf_m, files, "dlio_map.pcd", "poses_tum.txt", odom[:, :3, 3], keys,
                   points, notes)
