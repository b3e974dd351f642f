"""Stage 1, the range split (paper Sec. III-A, Eqs. 1-2): r_max from the RSS safe distance,
r_min adaptive or fixed; the close band (r < r_min), the long band (r_min <= r <= r_max).

Points beyond r_max pass through uninspected unless ``range.beyond_max_range: remove``; with
``range.apply_max_range: false`` every stage sees every range (the classic filters).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.errors import ConfigError
from smokeclean.filters.range import adaptive_min_range_m, max_range_m, rss_safe_distance_m
from smokeclean.options import Section, option

# The stage code of points removed for lying beyond r_max (range.beyond_max_range: remove).
BEYOND_R_MAX = 1
NAME = "range_split"


@dataclass(frozen=True)
class RangeConfig(Section):
    SECTION = "range"
    split: bool = option(True, "split into close and long bands at r_min (off: one band, 'all')")
    velocity_mps: float = option(1.2, "robot velocity v_r", unit="m/s", lo=0, hi=50, eq="Eq. 2")
    response_time_s: float = option(2.0, "response time eta", unit="s", lo=0, hi=10, eq="Eq. 2")
    accel_mps2: float = option(2.0, "maximum acceleration a_accel", unit="m/s^2", lo=0, hi=20,
                               eq="Eq. 2")
    min_brake_mps2: float = option(0.5, "minimum braking deceleration of the robot a_min,brake",
                                   unit="m/s^2", lo=0, hi=20, lo_open=True, eq="Eq. 2")
    obstacle_max_brake_mps2: float = option(
        1.0, "maximum braking deceleration of the obstacle a_max,brake", unit="m/s^2", lo=0,
        hi=20, lo_open=True, eq="Eq. 2")
    obstacle_velocity_mps: float = option(2.0, "velocity of the dynamic obstacle v_f",
                                          unit="m/s", lo=0, hi=50, eq="Eq. 2")
    max_range_bounds_m: list = option([10.0, 100.0], "clamp of r_max = d_lon", unit="m", lo=0,
                                      hi=1000, eq="Eq. 1")
    max_range_m: float | None = option(None, "fixed r_max instead of the RSS distance",
                                       unit="m", lo=0, hi=10000, lo_open=True, nullable=True)
    min_range_m: float | None = option(None, "fixed r_min; null chooses it adaptively",
                                       unit="m", lo=0, hi=1000, nullable=True)
    min_range_bounds_m: list = option([2.0, 10.0], "interval the adaptive r_min is chosen in",
                                      unit="m", lo=0, hi=1000)
    close_max_points: int = option(30000, "adaptive r_min keeps at most this many close points",
                                   unit="points", lo=1)
    apply_max_range: bool = option(True, "stages see only points within r_max (off: every "
                                   "range, as the classic filters are published)")
    beyond_max_range: str = option("keep", "points beyond r_max: keep (pass through "
                                   "uninspected) or remove", choices=("keep", "remove"))

    def check(self) -> None:
        lo, hi = self.max_range_bounds_m
        if lo > hi:
            raise ConfigError(f"range.max_range_bounds_m must be increasing; got {[lo, hi]}")
        lo, hi = self.min_range_bounds_m
        if lo > hi:
            raise ConfigError(f"range.min_range_bounds_m must be increasing; got {[lo, hi]}")


@dataclass(frozen=True)
class RangeSplit:
    """Stage 1's answer: the bands as masks over the input, and the ranges that made them.

    ``r_min_m`` is None without a split; ``beyond`` holds the valid points past r_max.
    """

    bands: dict[str, np.ndarray]
    beyond: np.ndarray
    r_min_m: float | None
    r_max_m: float | None
    d_lon_m: float

    def details(self) -> dict:
        split = self.r_min_m is not None
        return {"r_max_m": self.r_max_m, "d_lon_m": self.d_lon_m, "r_min_m": self.r_min_m,
                "close_points": int(self.bands["close"].sum()) if split else None,
                "long_points": int(self.bands["long"].sum()) if split else None,
                "beyond_r_max_points": int(self.beyond.sum())}


def split_ranges(ranges_m: np.ndarray, valid: np.ndarray, cfg: RangeConfig) -> RangeSplit:
    """r_max = clamp(d_lon) (Eqs. 1-2) or fixed; r_min adaptive (close band <= close_max_points)
    or fixed; bands close / long / all over the valid points."""
    d_lon = rss_safe_distance_m(cfg.velocity_mps, response_time_s=cfg.response_time_s,
                                accel_mps2=cfg.accel_mps2, min_brake_mps2=cfg.min_brake_mps2,
                                obstacle_max_brake_mps2=cfg.obstacle_max_brake_mps2,
                                obstacle_velocity_mps=cfg.obstacle_velocity_mps)
    r_max = None
    inside = valid
    if cfg.apply_max_range:
        r_max = cfg.max_range_m if cfg.max_range_m is not None else max_range_m(
            d_lon, tuple(cfg.max_range_bounds_m))
        inside = valid & (ranges_m <= r_max)
    beyond = valid & ~inside
    if not cfg.split:  # one band: every stage sees every point up to r_max
        return RangeSplit({"close": inside, "long": inside, "all": inside}, beyond, None, r_max,
                          d_lon)
    r_min = cfg.min_range_m if cfg.min_range_m is not None else adaptive_min_range_m(
        ranges_m[inside], cfg.close_max_points, tuple(cfg.min_range_bounds_m))
    bands = {"close": inside & (ranges_m < r_min), "long": inside & (ranges_m >= r_min),
             "all": inside}
    return RangeSplit(bands, beyond, r_min, r_max, d_lon)
