"""LIO-SAM's ``save_map`` output, built as its nodes do (TixiaoShan/LIO-SAM,
``config/params.yaml``).

* ``imageProjection``: returns between 1 and 1000 m (``lidarMinRange``, ``lidarMaxRange``) go into
  a range image of ``N_SCAN`` rows (the ring) and ``Horizon_SCAN`` columns, column
  ``-round((atan2(x, y) - 90 deg) / (360 deg / Horizon_SCAN)) + Horizon_SCAN / 2`` (the first
  return of a pixel wins), read out row by row; each ring's first and last 5 points are only
  context.
* ``featureExtraction`` along the read-out: curvature c_i = (sum of the 10 neighbours' ranges -
  10 r_i)^2; occluded points (a range step over 0.3 m within 10 columns: the 6 points on the far
  side) and beams parallel to a surface (both range steps over 2 % of the range) are not picked;
  each ring is cut into 6 sectors; per sector, up to 20 points of largest curvature above 1.0
  are edges (each suppresses its 5 neighbours on either side, unless a 10-column gap lies
  between), then points of curvature below 0.1, smallest first, are surface points and suppress
  theirs; every point of the sector that is not an edge is a surface point, and each ring's
  surface points are voxelised at ``odometrySurfLeafSize``.
* ``mapOptimization``: scans are processed every 0.15 s; keyframes by
  :func:`~.keyframes.liosam_keyframes`; a keyframe keeps its edges voxelised at
  ``mappingCornerLeafSize`` and its surface points at ``mappingSurfLeafSize``, in the lidar frame.
* ``save_map``: ``GlobalMap.pcd`` is every keyframe's edges, then every keyframe's surface
  points, moved into the map frame (no further filter); ``CornerMap.pcd`` and ``SurfMap.pcd`` the
  two parts (resolution 0); ``trajectory.pcd`` the key poses (``x y z intensity``, intensity the
  keyframe index) and ``transformations.pcd`` (``x y z intensity roll pitch yaw time``,
  R = Rz(yaw) Ry(pitch) Rx(roll), time the scan's).

``leaf_m`` is the surface leaf (``odometrySurfLeafSize`` = ``mappingSurfLeafSize``, 0.4 m in
LIO-SAM's outdoor configuration, 0.2 m indoors); the edge leaf is half of it (0.2 m with 0.4 m).
The map frame is the first scan's pose; the simulated scans carry no motion distortion.
"""

from __future__ import annotations

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.sim.maps.base import SessionReturns, SlamMap, labelled, odometry_poses
from smokeclean.sim.maps.keyframes import euler_zyx, liosam_keyframes
from smokeclean.sim.maps.points import MapPoints
from smokeclean.sim.sensors import get_sensor

MIN_RANGE_M = 1.0
MAX_RANGE_M = 1000.0
EDGE_THRESHOLD = np.float32(1.0)
SURF_THRESHOLD = np.float32(0.1)
EDGES_PER_SECTOR = 20
SECTORS = 6
CONTEXT = 5            # points of context at each end of a ring, and neighbours suppressed
COLUMN_GAP = 10


def _round_half_away(x: np.ndarray) -> np.ndarray:
    return np.sign(x) * np.floor(np.abs(x) + 0.5)


def _cdiv(a: int, b: int) -> int:
    """C integer division (truncation toward zero)."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def range_image(points: MapPoints, ring: np.ndarray, beams: int, columns: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(indices of the points read out of the range image row by row, their column, their
    range (float32)) of a scan in the sensor frame (``imageProjection``)."""
    xyz = points.xyz
    range_m = np.sqrt((xyz.astype(np.float32) ** 2).sum(axis=1))
    horizon_deg = np.degrees(np.arctan2(xyz[:, 0].astype(np.float64), xyz[:, 1]))
    column = (-_round_half_away((horizon_deg - 90.0) / (360.0 / columns))
              + columns // 2).astype(np.int64)
    column = np.where(column >= columns, column - columns, column)
    ok = ((range_m >= MIN_RANGE_M) & (range_m <= MAX_RANGE_M) & (ring >= 0) & (ring < beams)
          & (column >= 0) & (column < columns))
    index = np.flatnonzero(ok)
    pixel = ring[index].astype(np.int64) * columns + column[index]
    _, first = np.unique(pixel, return_index=True)       # the first return of each pixel
    index = index[first]                                   # sorted by pixel: row by row
    return index, column[index], range_m[index]


def _ring_bounds(ring_of_point: np.ndarray, beams: int) -> tuple[np.ndarray, np.ndarray]:
    """start_ring_index and end_ring_index of ``cloudExtraction``."""
    counts = np.bincount(ring_of_point, minlength=beams)
    end_count = np.cumsum(counts)
    start_count = end_count - counts
    return start_count - 1 + CONTEXT, end_count - 1 - CONTEXT


def _curvature(range_m: np.ndarray) -> np.ndarray:
    n = len(range_m)
    curvature = np.zeros(n, np.float32)
    if n <= 2 * CONTEXT:
        return curvature
    r = range_m.astype(np.float32)
    middle = slice(CONTEXT, n - CONTEXT)
    total = np.zeros(n - 2 * CONTEXT, np.float32)
    for offset in range(-CONTEXT, CONTEXT + 1):
        term = r[CONTEXT + offset:n - CONTEXT + offset]
        total = total - term * np.float32(10) if offset == 0 else total + term
    curvature[middle] = total * total
    return curvature


def _unpickable(range_m: np.ndarray, column: np.ndarray) -> np.ndarray:
    """``markOccludedPoints``: occluded points and beams parallel to a surface."""
    n = len(range_m)
    picked = np.zeros(n, bool)
    if n < 2 * CONTEXT + 2:
        return picked
    i = np.arange(CONTEXT, n - CONTEXT - 1)
    r = range_m.astype(np.float32)
    step = (r[i] - r[i + 1]).astype(np.float64)
    close = np.abs(column[i + 1] - column[i]) < COLUMN_GAP
    near_far = i[close & (step > 0.3)]
    far_near = i[close & ~(step > 0.3) & (-step > 0.3)]
    for offset in range(CONTEXT + 1):
        picked[near_far - offset] = True
        picked[far_near + 1 + offset] = True
    before = np.abs(r[i - 1] - r[i]).astype(np.float64)
    after = np.abs(r[i + 1] - r[i]).astype(np.float64)
    picked[i[(before > 0.02 * r[i]) & (after > 0.02 * r[i])]] = True
    return picked


def extract_features(range_m: np.ndarray, column: np.ndarray, ring_of_point: np.ndarray,
                     beams: int) -> tuple[np.ndarray, np.ndarray]:
    """(edge mask, surface mask) over the read-out points (``featureExtraction``; see the
    module docstring)."""
    n = len(range_m)
    curvature = _curvature(range_m)
    picked = bytearray(_unpickable(range_m, column).astype(np.uint8).tobytes())
    col = column.tolist()
    edge = np.zeros(n, bool)
    surface = np.zeros(n, bool)
    starts, ends = _ring_bounds(ring_of_point, beams)

    def suppress(ind: int) -> None:
        for step in (1, -1):
            for lag in range(1, CONTEXT + 1):
                j = ind + step * lag
                if not 0 <= j < n or abs(col[j] - col[j - step]) > COLUMN_GAP:
                    break
                picked[j] = 1

    for start, end in zip(starts.tolist(), ends.tolist()):
        for j in range(SECTORS):
            sp = _cdiv(start * (SECTORS - j) + end * j, SECTORS)
            ep = _cdiv(start * (SECTORS - 1 - j) + end * (j + 1), SECTORS) - 1
            if sp >= ep:
                continue
            # std::sort over [sp, ep) leaves ep where it was, last in the ascending order.
            order = np.r_[sp + np.argsort(curvature[sp:ep], kind="stable"), ep]
            edges = 0
            for ind in order[::-1][curvature[order[::-1]] > EDGE_THRESHOLD].tolist():
                if picked[ind]:
                    continue
                edges += 1
                if edges > EDGES_PER_SECTOR:
                    break
                edge[ind] = True
                picked[ind] = 1
                suppress(ind)
            for ind in order[curvature[order] < SURF_THRESHOLD].tolist():
                if not picked[ind]:
                    picked[ind] = 1
                    suppress(ind)
            surface[sp:ep + 1] = ~edge[sp:ep + 1]
    return edge, surface


def keyframe_features(points: MapPoints, ring: np.ndarray, sensor, surf_leaf_m: float
                      ) -> tuple[MapPoints, MapPoints]:
    """(edges, surface points) a keyframe keeps, voxelised, in the lidar frame."""
    index, column, range_m = range_image(points, ring, sensor.beams, sensor.columns)
    extracted = points.take(index)
    ring_of_point = ring[index].astype(np.int64)
    edge, surface = extract_features(range_m, column, ring_of_point, sensor.beams)
    corners, _ = extracted.select(edge).voxelised(surf_leaf_m / 2)
    rings = [extracted.select(surface & (ring_of_point == r)) for r in range(sensor.beams)]
    per_ring = [points.voxelised(surf_leaf_m)[0] for points in rings if len(points)]
    surfs = (MapPoints.joined(per_ring).voxelised(surf_leaf_m)[0] if per_ring
             else extracted.select(surface))
    return corners, surfs


def _pose_clouds(odom: np.ndarray, keys: list[int], times_s: np.ndarray
                 ) -> tuple[Cloud, Cloud]:
    """trajectory.pcd and transformations.pcd of the key poses."""
    xyz = odom[keys, :3, 3].astype(np.float32)
    index = np.arange(len(keys), dtype=np.float32)
    rpy = np.array([euler_zyx(odom[k, :3, :3]) for k in keys], dtype=np.float32).reshape(-1, 3)
    trajectory = Cloud.from_arrays(xyz, intensity=index)
    transformations = Cloud.from_arrays(xyz, intensity=index, roll=rpy[:, 0], pitch=rpy[:, 1],
                                        yaw=rpy[:, 2],
                                        time=np.asarray(times_s, np.float64)[keys])
    return trajectory, transformations


def build_liosam(session, leaf_m: float, sensor=None) -> SlamMap:
    """LIO-SAM's ``save_map`` files with surface leaf ``leaf_m`` (see the module docstring)."""
    sensor = get_sensor(sensor or session.sensor)
    returns = SessionReturns.of(session.scans)
    odom = odometry_poses(session.poses)
    keys = liosam_keyframes(odom, session.times)
    corners, surfs = [], []
    for k in keys:
        scan = session.scans[k]
        edge, surface = keyframe_features(MapPoints.of_scan(scan, returns.first[k]),
                                          scan.fields["ring"], sensor, leaf_m)
        corners.append(edge.moved(odom[k]))
        surfs.append(surface.moved(odom[k]))
    corner_map, surf_map = MapPoints.joined(corners), MapPoints.joined(surfs)
    global_map = MapPoints.joined([corner_map, surf_map])
    trajectory, transformations = _pose_clouds(odom, keys, session.times)
    files = {name: labelled(points, returns, {"intensity": points.values["intensity"]})
             for name, points in (("GlobalMap.pcd", global_map), ("CornerMap.pcd", corner_map),
                                  ("SurfMap.pcd", surf_map))}
    files.update({"trajectory.pcd": trajectory, "transformations.pcd": transformations})
    return SlamMap("liosam", leaf_m, files, "GlobalMap.pcd", "transformations.pcd",
                   odom[:, :3, 3], keys, global_map)
