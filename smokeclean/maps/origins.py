"""Where the sensor was when it saw each map point: the nearest trajectory position.

A map carries no sensor origin per point; the nearest position of the trajectory is the best
guess without the scans, and it is what makes the range-dependent stages work in a map (their
ranges become point-to-origin distances).
"""

from __future__ import annotations

import numpy as np

from smokeclean.errors import InputError
from smokeclean.filters.neighbors import kdtree, query_workers

# Edges (m) of the point-to-origin range histogram in the map report.
RANGE_EDGES_M = (0.0, 2.0, 5.0, 10.0, 20.0, 30.0, 50.0, 100.0, np.inf)
# A trajectory whose positions are farther than this from most map points is not the map's.
MAX_MEDIAN_GAP_M = 150.0
_CHUNK = 1 << 20


def nearest_origins(positions, trajectory_positions_m: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(index of the nearest trajectory position (int32), distance to it (float32)) per point;
    non-finite points get index 0 and distance inf. ``positions``: (N, 3), or a Cloud (read in
    chunks, so no (N, 3) float64 copy of a large map is made)."""
    tree = kdtree(np.asarray(trajectory_positions_m, dtype=np.float64))
    count = len(positions)
    index = np.zeros(count, dtype=np.int32)
    distance = np.full(count, np.inf, dtype=np.float32)
    for start in range(0, count, _CHUNK):
        chunk = _chunk(positions, start, start + _CHUNK)
        finite = np.isfinite(chunk).all(axis=1)
        d, i = tree.query(chunk[finite], k=1, workers=query_workers())
        index[start:start + len(chunk)][finite] = i
        distance[start:start + len(chunk)][finite] = d
    return index, distance


def _chunk(positions, start: int, stop: int) -> np.ndarray:
    if isinstance(positions, np.ndarray):
        return positions[start:stop]
    return np.column_stack([positions.fields[a][start:stop] for a in "xyz"]).astype(np.float64)


def check_trajectory_covers(cloud, trajectory_positions_m: np.ndarray, source: str) -> None:
    """Refuse a trajectory that is not in the map's frame: most of ``cloud``'s points (an even
    sample of about 100,000) farther than MAX_MEDIAN_GAP_M from every pose."""
    sample = cloud.take(slice(None, None, max(1, len(cloud) // 100_000)))
    _, gaps = nearest_origins(sample.positions, trajectory_positions_m)
    gaps = gaps[np.isfinite(gaps)]
    if not len(gaps):
        return
    median = float(np.median(gaps))
    if median > MAX_MEDIAN_GAP_M:
        raise InputError(f"{source}: the map's points lie a median {median:.0f} m from the "
                         "trajectory; is it the trajectory of this map, in the map's frame?")


def range_histogram(ranges_m: np.ndarray) -> np.ndarray:
    """Counts of point-to-origin ranges between :data:`RANGE_EDGES_M`."""
    finite = ranges_m[np.isfinite(ranges_m)]
    return np.histogram(finite, bins=np.asarray(RANGE_EDGES_M))[0]
