"""The robot's speed at each scan, from its poses, and the once-a-second choice of r_min.

The paper couples the range split to the robot: r_max is the RSS safe distance at the robot's
velocity (Eq. 2), and the adaptive r_min is re-chosen once per second of sensor time, not per
scan. Offline the velocity comes from the trajectory: central finite differences of the
positions over time, v_i = |p_{i+1} - p_{i-1}| / (t_{i+1} - t_{i-1}) (one-sided at the ends),
smoothed by a moving average over ``window_s`` seconds, then read at each scan's time by linear
interpolation.
"""

from __future__ import annotations

import numpy as np

from smokeclean.errors import InputError


def speeds_mps(times_s: np.ndarray, positions_m: np.ndarray) -> np.ndarray:
    """|dp/dt| at each pose by central differences (one-sided at the ends); 0 for one pose."""
    times_s = np.asarray(times_s, dtype=np.float64)
    positions_m = np.asarray(positions_m, dtype=np.float64)
    if len(times_s) < 2:
        return np.zeros(len(times_s))
    velocity = np.gradient(positions_m, times_s, axis=0)
    return np.linalg.norm(velocity, axis=1)


def smoothed(times_s: np.ndarray, values: np.ndarray, window_s: float) -> np.ndarray:
    """Moving average of ``values`` over the samples within +-window_s / 2 of each time."""
    times_s = np.asarray(times_s, dtype=np.float64)
    cumulative = np.concatenate([[0.0], np.cumsum(values)])
    lo = np.searchsorted(times_s, times_s - window_s / 2, side="left")
    hi = np.searchsorted(times_s, times_s + window_s / 2, side="right")
    return (cumulative[hi] - cumulative[lo]) / (hi - lo)


def scan_velocities_mps(pose_times_s: np.ndarray, positions_m: np.ndarray,
                        scan_times_s: np.ndarray, window_s: float = 1.0) -> np.ndarray:
    """The smoothed speed of the trajectory at each scan time (clamped to the trajectory's ends).
    """
    if len(pose_times_s) == 0:
        raise InputError("the trajectory holds no poses")
    speed = smoothed(pose_times_s, speeds_mps(pose_times_s, positions_m), window_s)
    return np.interp(np.asarray(scan_times_s, dtype=np.float64), pose_times_s, speed)


def once_per_second(scan_times_s: np.ndarray, period_s: float = 1.0) -> np.ndarray:
    """For each scan, the index of the scan that opened its window: a new window starts at the
    first scan at least ``period_s`` after the previous window's first scan."""
    firsts = np.zeros(len(scan_times_s), dtype=np.int64)
    start = 0
    for i, t in enumerate(scan_times_s):
        if t - scan_times_s[start] >= period_s:
            start = i
        firsts[i] = start
    return firsts
