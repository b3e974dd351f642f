"""Where the sensor was when it saw each map point: the nearest trajectory position.

A map carries no sensor origin per point; the nearest position of the trajectory is the best
guess without the scans, and it is what makes the range-dependent stages work in a map (their
ranges become point-to-origin distances).
"""

from __future__ import annotations

import numpy as np

from smokeclean.errors import InputError
from smokeclean.filters.neighbors import kdtree

# Edges (m) of the point-to-origin range histogram in the map report.
RANGE_EDGES_M = (0.0, 2.0, 5.0, 10.0, 20.0, 30.0, 50.0, 100.0, np.inf)
# A trajectory whose positions are farther than this from most map points is not the map's.
MAX_MEDIAN_GAP_M = 150.0
_CHUNK = 1 << 20


def nearest_origins(positions: np.ndarray, trajectory_positions_m: np.ndarray) -> np.ndarray:
    """(N, 3) the trajectory position nearest to each point (ties: the earlier pose)."""
    tree = kdtree(np.asarray(trajectory_positions_m, dtype=np.float64))
    out = np.empty((len(positions), 3))
    for start in range(0, len(positions), _CHUNK):
        chunk = positions[start:start + _CHUNK]
        _, index = tree.query(chunk, k=1, workers=-1)
        out[start:start + len(chunk)] = tree.data[index]
    return out


def check_trajectory_covers(sample_positions: np.ndarray, trajectory_positions_m: np.ndarray,
                            source: str) -> None:
    """Refuse a trajectory that is not in the map's frame: most points farther than
    MAX_MEDIAN_GAP_M from every pose."""
    finite = sample_positions[np.isfinite(sample_positions).all(axis=1)]
    if not len(finite):
        return
    gaps = np.linalg.norm(finite - nearest_origins(finite, trajectory_positions_m), axis=1)
    median = float(np.median(gaps))
    if median > MAX_MEDIAN_GAP_M:
        raise InputError(f"{source}: the map's points lie a median {median:.0f} m from the "
                         "trajectory; is it the trajectory of this map, in the map's frame?")


def range_histogram(ranges_m: np.ndarray) -> np.ndarray:
    """Counts of point-to-origin ranges between :data:`RANGE_EDGES_M`."""
    finite = ranges_m[np.isfinite(ranges_m)]
    return np.histogram(finite, bins=np.asarray(RANGE_EDGES_M))[0]
