"""FAST-LIO's ``PCD/scans.pcd``, built as ``laserMapping.cpp`` saves it (hku-mars/FAST_LIO).

Every scan goes through FAST-LIO's preprocessing: one point in ``point_filter_num`` is kept
(4 for Velodyne, counted over the driver's firing order, column by column; 3 for Ouster,
counted over the organised image, beam rows from the top) and points within ``blind`` of the
sensor are dropped (2 m Velodyne, 1 m Ouster: ``mapping_velodyne.launch``,
``mapping_ouster64.launch``, ``config/*.yaml``). The undistorted scan (``feats_undistort``,
sorted by point time) is moved into the world frame and appended, not voxel-filtered.

``scans.pcd`` has FAST-LIO's point type ``PointXYZINormal``: ``x y z intensity normal_x normal_y
normal_z curvature``. The preprocessing stores each point's time (ms) in ``curvature``, but
``RGBpointBodyToWorld`` copies only x y z and intensity into a new point, so the saved normals
and curvature are all 0. FAST-LIO saves no trajectory; its odometry is written as
``poses_tum.txt`` (TUM). The frame is the odometry frame (the first scan's pose is the
identity); the simulated scans carry no motion distortion.
"""

from __future__ import annotations

import numpy as np

from smokeclean.sim.maps.base import (
    SessionReturns,
    SlamMap,
    TrajectoryFile,
    labelled,
    odometry_poses,
)
from smokeclean.sim.maps.points import MapPoints
from smokeclean.sim.sensors import get_sensor
from smokeclean.trajectories import Trajectory

POINT_FILTER_NUM = {"velodyne": 4, "ouster": 3}
BLIND_M = {"velodyne": 2.0, "ouster": 1.0}
NORMAL_FIELDS = ("normal_x", "normal_y", "normal_z", "curvature")


def driver(sensor) -> str:
    """``ouster`` for the Ouster sensors, else ``velodyne``: which FAST-LIO handler reads it."""
    return "ouster" if sensor.intensity_model == "ouster" else "velodyne"


def undistorted(scan, first_id: int, sensor) -> MapPoints:
    """FAST-LIO's preprocessed scan (``feats_undistort``) in the sensor frame."""
    points = MapPoints.of_scan(scan, first_id)
    ring = scan.fields["ring"].astype(np.int64)
    time_s = scan.fields["t"].astype(np.float64)
    column = np.rint(time_s * sensor.columns * sensor.rate_hz).astype(np.int64)
    kind = driver(sensor)
    if kind == "velodyne":
        firing = np.lexsort((ring, column))
        counted = np.empty(len(scan), np.int64)
        counted[firing] = np.arange(len(scan))
    else:
        counted = (sensor.beams - 1 - ring) * sensor.columns + column
    squared = (points.xyz.astype(np.float64) ** 2).sum(axis=1)
    blind = BLIND_M[kind] ** 2
    near = squared <= blind if kind == "velodyne" else squared < blind
    keep = (counted % POINT_FILTER_NUM[kind] == 0) & ~near
    index = np.flatnonzero(keep)
    return points.take(index[np.argsort(time_s[index], kind="stable")])


def build_fastlio(session, leaf_m: float | None = None, sensor=None) -> SlamMap:
    """``scans.pcd`` of the whole session (see the module docstring); ``leaf_m`` unused."""
    sensor = get_sensor(sensor or session.sensor)
    returns = SessionReturns.of(session.scans)
    odom = odometry_poses(session.poses)
    points = MapPoints.joined([undistorted(scan, first, sensor).moved(pose) for scan, first, pose
                               in zip(session.scans, returns.first, odom)])
    cloud = labelled(points, returns, {"intensity": points.values["intensity"],
                                       **{name: np.zeros(len(points), np.float32)
                                          for name in NORMAL_FIELDS}})
    files = {"scans.pcd": cloud,
             "poses_tum.txt": TrajectoryFile(Trajectory(odom, session.times), "tum")}
    return SlamMap("fastlio", None, files, "scans.pcd", "poses_tum.txt", odom[:, :3, 3],
                   list(range(len(session.scans))), points)
