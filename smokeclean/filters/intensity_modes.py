"""Intensity levels and modes: the log-scale histogram the thresholds read the lowest
intensity mode from.

Real intensities are integer counts with ties and exact zeros, and real aerosol sits on the low
tail of the surfaces (snow: 98 % exact zeros; dust: 1-2 counts where rock is 20-30). The
histogram's bins hold whole intensity levels when the values sit on a grid
(:func:`quantisation_step`, :func:`intensity_histogram`); :func:`lowest_mode_valley` finds the
valley after the first peak of its density, :func:`lowest_mode_split` where the lowest mode
ends. Scale-free: the same on 0-255 counts, counts x 256 and counts / 255.
"""

from __future__ import annotations

import numpy as np

from smokeclean.filters.peaks import find_peaks

# Fewer levels below the median than this are clusters (modes), not a quantisation grid.
MIN_LEVELS = 4


def quantisation_step(values: np.ndarray, max_levels: int = 256) -> tuple[float, float] | None:
    """(q, x0) when the intensities sit on a grid x0 + k q (counts, counts x 256, counts / 255,
    counts with float noise), else None. Only the lower half (values <= median) is examined.

    Between-level gaps are far larger than within-level ones: among the ``max_levels`` + 1
    largest gaps of the sorted lower half, the largest ratio between consecutive ones (>= 4)
    separates the two kinds. The levels are the runs between the large gaps; q = median spacing
    of their centres, x0 the lowest. Quantised when >= 90 % of the lower half lies within q / 4
    of the grid, over at least :data:`MIN_LEVELS` levels; a grid finer than ``max_levels`` steps
    up to the median counts as continuous. A scan so dark that its lower half holds fewer levels
    (median 2 counts: levels 0, 1, 2) is examined again up to its 90th percentile.
    """
    for share in (0.5, 0.9):
        top = int(share * (len(values) - 1))
        grid = _grid_of(np.sort(np.partition(values, top)[: top + 1]), max_levels)
        if grid != "few levels":
            return grid
    return None


def _grid_of(low: np.ndarray, max_levels: int) -> tuple[float, float] | str | None:
    """:func:`quantisation_step` on the sorted values ``low``: (q, x0), None, or "few levels"
    when they sit on fewer than :data:`MIN_LEVELS` levels."""
    gaps = np.diff(low)
    if len(gaps) < 8 or low[-1] <= low[0]:
        return None
    tiny = 1e-9 * max(abs(low[-1]), abs(low[0]))
    spread = gaps[gaps > tiny]
    top = -np.sort(-spread)[: max_levels + 1]
    if len(spread) <= max_levels + 1:  # every gap seen: exact levels have none within them
        top = np.r_[top, tiny]
    if len(top) < 2:
        return None
    ratios = top[:-1] / top[1:]
    j = int(np.argmax(ratios))
    if ratios[j] < 4:
        return None
    breaks = np.flatnonzero(gaps >= top[j])
    starts, ends = np.r_[0, breaks + 1], np.r_[breaks, len(low) - 1]
    centres = low[(starts + ends) // 2]
    if len(centres) < MIN_LEVELS:  # two or three clusters are modes, not a grid
        return "few levels"
    q = float(np.median(np.diff(centres)))
    x0 = float(centres[0])
    if q <= tiny:
        return None
    offset = (low - x0) / q
    on_grid = np.abs(offset - np.round(offset)) < 0.25
    return (q, x0) if on_grid.mean() >= 0.9 else None


def intensity_histogram(x: np.ndarray, log_bins: int = 96, scale: float | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple | None]:
    """(edges, counts, log_widths, grid) of the intensities on a log scale.

    ``log_bins`` bins of equal width in u = log(1 + I / median) up to its 99.9th percentile
    (aerosol returns are a few percent of the median: a log scale resolves them, as
    ``lowest_mode_split`` does). On a quantised grid (``quantisation_step``; grid = (q, x0)) every
    bin edge moves to the nearest level edge x0 + q (k + 1/2), so a bin holds whole levels and
    the low levels, wider than a log bin, are one bin each. ``log_widths`` are the bins' widths
    in u: counts / log_widths is the density the modes are read from (levels have unequal
    widths in u).
    """
    if scale is None or not scale > 0:
        positive = x[x > 0]
        scale = float(np.median(positive)) if len(positive) else 1.0
    at = int(0.999 * (len(x) - 1))
    top = max(float(np.log1p(max(np.partition(x, at)[at], 0.0) / scale)), 1e-12)
    grid = quantisation_step(x)
    if grid is None:
        counts, log_edges = np.histogram(np.log1p(np.clip(x, 0, None) / scale), bins=log_bins,
                                         range=(0.0, top))
        edges = scale * np.expm1(log_edges)
        return edges, counts, np.diff(log_edges), None
    q, x0 = grid
    level = np.clip(np.round((x - x0) / q), 0, None).astype(np.int64)
    per_level = np.bincount(level)
    # Level k spans [x0 + q (k - 1/2), x0 + q (k + 1/2)); a bin ends at the level edge nearest
    # to each log edge, so it holds whole levels.
    log_edges = scale * np.expm1(np.linspace(0.0, top, log_bins + 1))
    last = np.unique(np.clip(np.round((log_edges - x0) / q - 0.5), 0, len(per_level) - 1)
                     ).astype(np.int64)
    starts = np.r_[0, last[:-1] + 1]
    # Levels above the last edge (the 99.9th percentile) are left out, as np.histogram does.
    counts = np.add.reduceat(per_level[:last[-1] + 1], starts)
    edges = np.r_[max(0.0, x0 - 0.5 * q), x0 + q * (last + 0.5)]
    # Widths from the full level [x0 - q/2, ...): a level at 0 is not half as wide as the rest.
    widths = np.diff(np.log1p(np.r_[max(x0 - 0.5 * q, -0.5 * scale), edges[1:]] / scale))
    return edges, counts, widths, grid


def lowest_bin_is_a_mode(counts: np.ndarray, widths: np.ndarray) -> bool:
    """On densities d = n / w: d0 - d1 > 2 sqrt(n0) / w0 (a peak beyond counting noise) and
    d1 <= d2 (a dip after it)."""
    if len(counts) < 3:
        return False
    d = counts[:3] / widths[:3]
    return bool(d[0] - d[1] > 2 * np.sqrt(counts[0]) / widths[0] and d[1] <= d[2])


def lowest_mode_valley(counts: np.ndarray, widths: np.ndarray) -> int | None:
    """Index of the valley after the first peak of the density n / w smoothed by [1, 2, 1] / 4,
    or None when there are fewer than two peaks. A peak counts when its prominence is >= 2 x
    its counting noise (sqrt(n) / w) and >= 0.5 % of the highest density, so noise makes no
    mode."""
    if len(counts) < 3:
        return None
    density = counts / widths
    noise = np.sqrt(counts) / widths
    padded = np.r_[density[1], density, 0.0]
    smooth = np.convolve(padded, [0.25, 0.5, 0.25], mode="same")[1:-1]
    framed = np.r_[0.0, smooth, 0.0]
    peaks, prominence = find_peaks(framed, 0.005 * smooth.max())
    peaks = peaks - 1
    peaks = peaks[prominence >= 2 * noise[peaks]]
    if len(peaks) < 2:
        return None
    first, second = peaks[0], peaks[1]
    return int(first + np.argmin(smooth[first:second + 1]))


def lowest_mode_split(values: np.ndarray) -> float | None:
    """Where the lowest intensity mode ends: the upper edge of the valley bin after the first
    peak of :func:`intensity_histogram`'s density (:func:`lowest_mode_valley`); None for a single
    mode. The truncation point of the ``intensity`` stage's ``aerosol`` model; the gate reads the
    same valley on a histogram scaled by the surfaces' intensity."""
    x = np.asarray(values, dtype=np.float64)
    x = x[np.isfinite(x)]
    if len(x) < 3 or x.min() == x.max():
        return None
    edges, counts, widths, _ = intensity_histogram(x)
    valley = lowest_mode_valley(counts, widths)
    return None if valley is None or valley < 1 else float(edges[valley + 1])
