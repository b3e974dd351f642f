"""Intensity and range statistics of a labelled cloud, the figures the simulator is matched to.

"aerosol" is label 1, "environment" every other point (as in the real frames' tables). Shares
are fractions of the class; percentiles use numpy's linear interpolation.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from smokeclean.tables import markdown_table

RANGE_BANDS_M = ((0.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, np.inf))


@dataclass(frozen=True)
class IntensityStats:
    points: int
    aerosol_share: float
    integer: bool                 # every intensity is a whole number
    aerosol_p50: float
    aerosol_p90: float
    aerosol_zero: float           # share of aerosol points with intensity exactly 0
    env_p5: float
    env_p50: float
    env_zero: float
    env_at_most_2: float          # share of environment points with intensity <= 2
    env_at_most_aerosol_p50: float  # scale-free overlap: environment share <= aerosol median
    aerosol_range_p5_m: float
    aerosol_range_p50_m: float
    aerosol_range_p90_m: float
    aerosol_within_6_m: float
    aerosol_within_11_m: float
    env_p50_by_range: tuple[float, ...]   # environment median per RANGE_BANDS_M band


def _percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else float("nan")


def _share(mask: np.ndarray) -> float:
    return float(np.mean(mask)) if len(mask) else float("nan")


def intensity_stats(positions: np.ndarray, intensity: np.ndarray,
                    label: np.ndarray) -> IntensityStats:
    """The statistics of one cloud (or of several concatenated) with per-point labels."""
    intensity = np.asarray(intensity, dtype=np.float64).reshape(-1)
    label = np.asarray(label).reshape(len(intensity), -1)[:, 0]
    ranges = np.linalg.norm(np.asarray(positions, dtype=np.float64), axis=1)
    aerosol = label == 1
    i_a, i_e, r_a, r_e = intensity[aerosol], intensity[~aerosol], ranges[aerosol], ranges[~aerosol]
    aerosol_p50 = _percentile(i_a, 50)
    by_range = tuple(_percentile(i_e[(r_e >= lo) & (r_e < hi)], 50) for lo, hi in RANGE_BANDS_M)
    return IntensityStats(
        points=len(intensity), aerosol_share=_share(aerosol),
        integer=bool(np.all(intensity == np.round(intensity))),
        aerosol_p50=aerosol_p50, aerosol_p90=_percentile(i_a, 90), aerosol_zero=_share(i_a == 0),
        env_p5=_percentile(i_e, 5), env_p50=_percentile(i_e, 50), env_zero=_share(i_e == 0),
        env_at_most_2=_share(i_e <= 2),
        env_at_most_aerosol_p50=_share(i_e <= aerosol_p50) if len(i_a) else float("nan"),
        aerosol_range_p5_m=_percentile(r_a, 5), aerosol_range_p50_m=_percentile(r_a, 50),
        aerosol_range_p90_m=_percentile(r_a, 90), aerosol_within_6_m=_share(r_a <= 6.0),
        aerosol_within_11_m=_share(r_a <= 11.0), env_p50_by_range=by_range)


def cloud_stats(clouds, intensity_fields=None) -> IntensityStats:
    """:func:`intensity_stats` of the clouds pooled (each needs its intensity field, named by
    ``intensity_fields`` per cloud, ``intensity`` by default, and ``label``)."""
    clouds = list(clouds)
    names = list(intensity_fields) if intensity_fields is not None else ["intensity"] * len(clouds)
    hint = "the statistics need labelled clouds"
    return intensity_stats(
        np.concatenate([c.positions for c in clouds]),
        np.concatenate([c.field(name, hint).reshape(-1) for c, name in zip(clouds, names)]),
        np.concatenate([c.field("label", hint).reshape(len(c), -1)[:, 0] for c in clouds]))


def _cell(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, tuple):
        return " / ".join(_cell(v) for v in value)
    if isinstance(value, int):
        return str(value)
    if not np.isfinite(value):
        return "-"
    return f"{value:.3f}" if abs(value) < 1 and value != 0 else f"{value:.4g}"


def stats_table(rows: list[tuple[str, IntensityStats]]) -> str:
    """A markdown table: one column per named :class:`IntensityStats`, one row per figure."""
    names = [f.name for f in fields(IntensityStats)]
    header = ["figure"] + [name for name, _ in rows]
    body = [[name] + [_cell(getattr(s, name)) for _, s in rows] for name in names]
    return markdown_table(header, body, [False] + [True] * len(rows))
