"""Stage 1: spherical coordinates and the range split (paper Sec. III-A, Eqs. 1-2)."""

from __future__ import annotations

import numpy as np


def spherical(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Range r [m], inclination theta [rad] from +z, azimuth phi [rad] in (-pi, pi].

    rho = x^2 + y^2, r = sqrt(rho + z^2), theta = atan(sqrt(rho) / z), phi = atan(y / x)
    (quadrant-aware), as in the paper's conversion from Cartesian to spherical coordinates.
    """
    return (*range_inclination(positions), azimuth(positions))


def range_inclination(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(r [m], theta [rad]) of :func:`spherical`."""
    x, y, z = positions[:, 0], positions[:, 1], positions[:, 2]
    rho = x * x + y * y
    return np.sqrt(rho + z * z), np.arctan2(np.sqrt(rho), z)


def azimuth(positions: np.ndarray) -> np.ndarray:
    """phi [rad] of :func:`spherical`, atan2(y, x)."""
    return np.arctan2(positions[:, 1], positions[:, 0])


def rss_safe_distance_m(velocity_mps: float, *, response_time_s: float, accel_mps2: float,
                        min_brake_mps2: float, obstacle_max_brake_mps2: float,
                        obstacle_velocity_mps: float) -> float:
    """RSS longitudinal safe distance (paper Eq. 2).

    d_lon = v_r eta + a_accel eta^2 / 2 + (v_r + eta a_accel)^2 / (2 a_min,brake)
            - v_f^2 / (2 a_max,brake)
    """
    eta = response_time_s
    return (velocity_mps * eta + 0.5 * accel_mps2 * eta**2
            + (velocity_mps + eta * accel_mps2) ** 2 / (2 * min_brake_mps2)
            - obstacle_velocity_mps**2 / (2 * obstacle_max_brake_mps2))


def max_range_m(safe_distance_m: float, bounds_m: tuple[float, float] = (10.0, 100.0)) -> float:
    """r_max = d_lon clamped to ``bounds_m`` (paper Eq. 1 and Table 1: d_lon in [10, 100] m)."""
    return float(np.clip(safe_distance_m, *bounds_m))


def adaptive_min_range_m(ranges_m: np.ndarray, max_points: int = 30000,
                         bounds_m: tuple[float, float] = (2.0, 10.0)) -> float:
    """The largest r_min in ``bounds_m`` with at most ``max_points`` points closer than it.

    The paper re-chooses r_min so the close band holds at most 30k points (Table 1: r_min in
    [2, 10] m). When even ``bounds_m[0]`` holds more, the lower bound is returned.
    """
    lo, hi = bounds_m
    if len(ranges_m) <= max_points:
        return float(hi)
    kth = float(np.partition(ranges_m, max_points)[max_points])  # (max_points+1)-th smallest
    return float(np.clip(kth, lo, hi))
