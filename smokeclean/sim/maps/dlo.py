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

from smokeclean.sessions.poses import Trajectory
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

CROP_HALF_SIZE_M = 1.0     # preprocessing/cropBoxFilter/size
SCAN_LEAF_M = 0.25         # preprocessing/voxelFilter/(scan/)res
DLO_SUBMAP_LEAF_M = 0.5    # DLO preprocessing/voxelFilter/submap/res
MAP_LEAF_M = 0.25          # DLO mapNode/leafSize, DLIO map/sparse/leafSize


def _scans(session):
    returns = SessionReturns.of(session.scans)
    cropped = [crop_box(MapPoints.of_scan(scan, first), CROP_HALF_SIZE_M)
               for scan, first in zip(session.scans, returns.first)]
    return returns, cropped


def build_dlo(session, leaf_m: float, sensor=None) -> SlamMap:
    """DLO's saved map at ``save_pcd`` leaf ``leaf_m`` (see the module docstring)."""
    returns, cropped = _scans(session)
    odom = odometry_poses(session.poses)
    scans = [points.voxelised(SCAN_LEAF_M)[0] for points in cropped]
    medians = [float(np.median(np.linalg.norm(p.xyz, axis=1))) if len(p) else 0.0
               for p in scans]
    keys = dlo_keyframes(odom, dlo_distance_m(spaciousness(np.array(medians))))
    parts = []
    for k in keys:
        submap, _ = scans[k].moved(odom[k]).voxelised(DLO_SUBMAP_LEAF_M)
        parts.append(submap.voxelised(MAP_LEAF_M)[0])
    points, notes = saved_map(parts, leaf_m)
    cloud = labelled(points, returns, {"intensity": points.values["intensity"]})
    files = {"dlo_map.pcd": cloud,
             "kitti_traj.txt": TrajectoryFile(Trajectory(odom[1:]), "kitti")}
    return SlamMap("dlo", leaf_m, files, "dlo_map.pcd", "kitti_traj.txt", odom[:, :3, 3], keys,
                   points, notes)


def build_dlio(session, leaf_m: float, sensor=None) -> SlamMap:
    """DLIO's saved map at ``save_pcd`` leaf ``leaf_m`` (see the module docstring)."""
    returns, cropped = _scans(session)
    odom = odometry_poses(session.poses)
    medians = [float(np.median(np.hypot(p.xyz[:, 0], p.xyz[:, 1]))) if len(p) else 0.0
               for p in cropped]
    keys = dlo_keyframes(odom, dlio_distance_m(spaciousness(np.array(medians))))
    parts = []
    for k in keys:
        deskewed, _ = cropped[k].moved(odom[k]).voxelised(SCAN_LEAF_M)
        parts.append(deskewed.voxelised(MAP_LEAF_M)[0])
    points, notes = saved_map(parts, leaf_m)
    n = len(points)
    cloud = labelled(points, returns, {"intensity": points.values["intensity"],
                                       "t": np.zeros(n, np.uint32),
                                       "time": np.zeros(n, np.float32),
                                       "timestamp": np.zeros(n, np.float64)})
    files = {"dlio_map.pcd": cloud,
             "poses_tum.txt": TrajectoryFile(Trajectory(odom, session.times), "tum")}
    return SlamMap("dlio", leaf_m, files, "dlio_map.pcd", "poses_tum.txt", odom[:, :3, 3], keys,
                   points, notes)
