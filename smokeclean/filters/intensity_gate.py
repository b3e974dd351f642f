"""The intensity gate of the ``aerosol`` stage: I_th from the lowest intensity mode, on any
intensity scale, quantised or not, with degenerate modes defined.

Real intensities are integer counts with ties and exact zeros, and real aerosol sits on the low
tail of the surfaces (snow: 98 % exact zeros; dust: 1-2 counts where rock is 20-30). The gate
reads the modes of a log-scale histogram whose bins hold whole intensity levels
(:func:`quantisation_step`, :func:`intensity_histogram`), and takes the first branch of this
chain that applies (:func:`intensity_gate`): ``constant``, ``spike``, ``discrete`` / ``mode``,
``degenerate``, then without a separate low mode ``reference`` or ``paper`` / ``quantile``.
Scale-free: the same on 0-255 counts, counts x 256 and counts / 255. A threshold is a number;
the caller makes the mask ``intensity <= I_th``.

Intensity against range: the surfaces' reference is the median of the farther half of the
returns (:func:`reference_intensity`), which aerosol near the sensor cannot dominate; a photon
signal (median falling as r^-2, :func:`range_falloff`, :func:`photon_signal`) is compared as
I r^2 (:func:`range_compensated`), which is proportional to reflectivity.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from smokeclean.filters.intensity import WeibullFit, fit_weibull, weibull_quantile
from smokeclean.filters.peaks import find_peaks

# The gate's knobs, with the defaults measured on the real frames (docs/quality.md).
QUANTILE = 0.7
FALLBACK_QUANTILE = 0.10
MAX_RATIO = 0.5
# Fewer levels below the median than this are clusters (modes), not a quantisation grid.
MIN_LEVELS = 4


@dataclass(frozen=True)
class Gate:
    """I_th (dark = intensity <= threshold) and how the chain found it."""

    threshold: float | None
    branch: str
    mode_levels: int = 0          # histogram bins in the lowest mode (whole levels on a grid)
    fit: tuple | None = None      # (shape, scale) of the Weibull behind the quantile
    grid: tuple | None = None     # (q, x0) when the intensities are quantised
    notes: list = field(default_factory=list)
    mode_edge: float | None = None  # where the lowest mode ends (the valley bin's upper edge)

    def scaled(self, ratio: float) -> float:
        """ratio x I_th; on a quantised grid snapped down to a level edge x0 + q (k + 1/2), so a
        threshold never lands on a level (2 x 0.5 would otherwise take every 1 along)."""
        t = ratio * self.threshold
        if self.grid is None:
            return t
        q, x0 = self.grid
        k = np.floor((t - x0) / q - 0.5 + 1e-9)
        return float(max(x0 + q * (k + 0.5), self.threshold))


# ---------------------------------------------------------------------------------------------
# Intensity against range: the surfaces' reference and the photon signal's fall-off

# Range bins (equal counts) of the range profile, and at most this many points sampled for it.
RANGE_BINS = 10
PROFILE_SAMPLE = 20000
# A median intensity falling faster than r^FALLOFF_LIMIT is a photon signal (r^-2), not a
# calibrated reflectivity (flat: real Velodyne counts fall by r^-0.5 at most).
FALLOFF_LIMIT = -1.0
# ... measured over a range span of at least this ratio (r^-2 then falls by 4 times).
MIN_SPAN = 2.0


def range_profile(values: np.ndarray, ranges_m: np.ndarray, bins: int = RANGE_BINS,
                  sample: int = PROFILE_SAMPLE) -> tuple[np.ndarray, np.ndarray]:
    """(median range [m], median intensity) of ``bins`` range bins of equal counts, over an
    evenly strided sample of at most ``sample`` points."""
    step = max(1, len(values) // sample)
    r, v = ranges_m[::step], values[::step]
    order = np.argsort(r, kind="stable")
    chunks = np.array_split(order, bins)
    chunks = [c for c in chunks if len(c)]
    return (np.array([np.median(r[c]) for c in chunks]),
            np.array([np.median(v[c]) for c in chunks]))


def reference_intensity(values: np.ndarray, ranges_m: np.ndarray) -> float:
    """The surfaces' intensity: the median intensity of the farther half of the returns (range
    >= the median range). Aerosol returns exist only near the sensor (their backscatter and
    detection fall with range), so they can be most of the near half (dust around a drone) and
    the cloud's median can be theirs, but they are a minority of the farther half unless they
    are three quarters of the scan."""
    far = ranges_m >= np.median(ranges_m)
    return float(np.median(values[far]))


def range_falloff(values: np.ndarray, ranges_m: np.ndarray) -> float:
    """Exponent b of median(I) ~ r^b: the least-squares slope of ln median I against ln median r
    over the farther half of the range bins of :func:`range_profile` (the nearer ones may be
    aerosol, darker than the surfaces behind it). 0 (not measurable) when fewer than 3 of them
    have a positive median or when they span less than a range ratio of :data:`MIN_SPAN`: over
    a short span, patches of dark and bright surfaces mimic any slope. Calibrated reflectivity:
    b ~ 0; a photon signal (Ouster's ``intensity``): b ~ -2."""
    r, v = range_profile(values, ranges_m)
    r, v = r[len(r) // 2:], v[len(v) // 2:]
    keep = (v > 0) & (r > 0)
    if keep.sum() < 3 or r[keep][-1] < MIN_SPAN * r[keep][0]:
        return 0.0
    return float(np.polyfit(np.log(r[keep]), np.log(v[keep]), 1)[0])


def photon_signal(values: np.ndarray, ranges_m: np.ndarray) -> bool:
    """Whether the intensities are a photon signal: their median falls faster than
    r^FALLOFF_LIMIT with range (:func:`range_falloff`)."""
    return len(values) >= 3 * RANGE_BINS and range_falloff(values, ranges_m) <= FALLOFF_LIMIT


def range_compensated(values: np.ndarray, ranges_m: np.ndarray) -> np.ndarray:
    """I r^2 (r in metres). A photon signal is reflectivity over r^2 (inverse-square law), so
    I r^2 ~ reflectivity: near aerosol, bright in photons, is then as dark as its small
    equivalent reflectivity, and the surfaces behind it as bright as theirs."""
    return values * ranges_m * ranges_m


# ---------------------------------------------------------------------------------------------
# Intensity levels and the lowest mode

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


def _lowest_bin_is_a_mode(counts: np.ndarray, widths: np.ndarray) -> bool:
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
    mode (the criterion of ``smokeclean.filters.intensity.lowest_mode_split``, on any bins)."""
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


def fit_binned_weibull(edges: np.ndarray, counts: np.ndarray, truncated: bool = True
                       ) -> tuple[float, float] | None:
    """Interval-censored 2-parameter Weibull MLE of binned values: (shape, scale) or None.

    Bin j holds n_j values in [e_j, e_j+1). ``truncated``: the sample is the part of a Weibull
    below e_J (the upper edge), log L = sum_j n_j ln[(F(e_j+1) - F(e_j)) / F(e_J)]; otherwise
    the last bin is open, [e_J-1, inf), and nothing is renormalised. F(x) = 1 - exp(-(x/a)^k).
    Maximised on a log-spaced grid of (k, a) refined three times around the best cell (global,
    no starting point; the truncated likelihood can be flat). Undefined (None) with fewer than
    3 occupied bins: two bin shares cannot fix a shape and a scale under truncation.
    """
    occupied = counts > 0
    if occupied.sum() < 3:
        return None
    top = edges[-1]
    e = edges / top
    n = counts[occupied]

    def loglik(log_k: np.ndarray, log_a: np.ndarray) -> np.ndarray:
        k, a = np.exp(log_k)[..., None], np.exp(log_a)[..., None]
        with np.errstate(all="ignore"):
            cdf = -np.expm1(-(e / a) ** k)
            if truncated:
                share = np.diff(cdf, axis=-1)[..., occupied] / cdf[..., -1:]
            else:
                cdf = np.concatenate([cdf[..., :-1], np.ones_like(cdf[..., -1:])], axis=-1)
                share = np.diff(cdf, axis=-1)[..., occupied]
            value = (n * np.log(share)).sum(axis=-1)
        return np.where(np.isfinite(value), value, -np.inf)

    log_k, log_a = np.log(0.1), np.log(0.01)
    step_k, step_a = (np.log(20.0) - log_k) / 24, (np.log(100.0) - log_a) / 24
    centre_k, centre_a = log_k + 12 * step_k, log_a + 12 * step_a
    for _ in range(4):
        ks = centre_k + step_k * np.arange(-12, 13)
        As = centre_a + step_a * np.arange(-12, 13)
        grid = loglik(ks[:, None], As[None, :])
        if not np.isfinite(grid).any():
            return None
        i, j = np.unravel_index(np.argmax(grid), grid.shape)
        centre_k, centre_a = ks[i], As[j]
        step_k, step_a = step_k / 6, step_a / 6
    return float(np.exp(centre_k)), float(np.exp(centre_a) * top)


def intensity_gate(intensity: np.ndarray, *, quantile: float = QUANTILE,
                   fallback_quantile: float = FALLBACK_QUANTILE,
                   max_ratio: float = MAX_RATIO, reference: float | None = None,
                   no_mode: str = "paper") -> Gate:
    """I_th for ``dark = intensity <= I_th``, from the lowest intensity mode; scale-free.

    ``reference`` is the surfaces' intensity (:func:`reference_intensity`; default the median):
    the histogram's scale and the cap. The histogram is ``intensity_histogram`` (log bins; whole
    levels per bin when quantised), modes are read from its density. The chain, first branch
    that applies:
    * ``constant``  : one distinct value: no threshold (intensity carries no contrast).
    * ``spike``     : the lowest bin is a peak of the density beyond counting noise, with a dip
                      after it: that bin alone is the aerosol mode (snow: 98 % exact zeros);
                      I_th = its upper edge (halfway to the next level).
    * ``discrete`` / ``mode``: ``lowest_mode_valley`` bounds the mode (bins below the valley);
                      with >= 3 occupied bins the interval-censored, right-truncated Weibull
                      (``fit_binned_weibull``) gives I_th = Q(quantile), at most the mode's upper
                      edge (``discrete`` on a quantised grid, ``mode`` otherwise).
    * ``degenerate``: 1-2 occupied bins below the valley: the mode itself, I_th = its upper edge.
    * no separate low mode, ``no_mode``:
      ``reference``: I_th = max_ratio x reference: aerosol that dominates the near field (dust
                      around a drone) or only shows as a shoulder of the surfaces makes no mode
                      of its own; every point darker than that is a candidate and the geometry
                      decides (a clean scan has no dark volume to find).
      ``paper``     : Weibull fitted to every value (``fit_weibull``, the paper's reading),
                      I_th = Q(fallback_quantile); ``quantile`` when that fit is undefined: the
                      fallback-quantile value (ties included).
    Finally I_th <= max_ratio x reference (``capped`` is noted when this binds), and on a
    quantised grid I_th moves to the upper edge of the last level whose centre it reaches
    (halfway between levels, so float noise on integer counts cannot split a level).
    """
    x = np.asarray(intensity, dtype=np.float64)
    x = x[np.isfinite(x)]
    if len(x) == 0 or x.min() == x.max():
        return Gate(None, "constant")
    reference = float(np.median(x)) if reference is None else float(reference)
    cap = max_ratio * reference
    gate = _mode_gate(x, quantile, fallback_quantile, reference,
                      cap if no_mode == "reference" else None)
    notes = gate.notes
    threshold = gate.threshold
    if cap > x.min() and threshold > cap:
        threshold, notes = cap, notes + ["capped"]
    if gate.grid is not None:  # dark levels: centre x0 + k q <= threshold (at least level 0)
        q, x0 = gate.grid
        threshold = x0 + q * (max(np.floor((threshold - x0) / q + 1e-9), 0) + 0.5)
    return Gate(float(threshold), gate.branch, gate.mode_levels, gate.fit, gate.grid, notes,
                gate.mode_edge)


def _mode_gate(x: np.ndarray, quantile: float, fallback_quantile: float, reference: float,
               no_mode_threshold: float | None) -> Gate:
    edges, counts, widths, grid = intensity_histogram(x, scale=reference)
    if _lowest_bin_is_a_mode(counts, widths):
        return Gate(float(edges[1]), "spike", 1, grid=grid)
    valley, branch = lowest_mode_valley(counts, widths), "discrete" if grid else "mode"
    if valley is None or valley < 1:
        why = "no separate low-intensity mode"
        if no_mode_threshold is not None:
            return Gate(no_mode_threshold, "reference", 0, None, grid, [why])
        return _fallback(x, fallback_quantile, grid, why, edges, counts)
    fit = fit_binned_weibull(edges[:valley + 1], counts[:valley].astype(np.float64))
    mode_edge = float(edges[valley + 1])
    if fit is None:
        return Gate(float(edges[valley]), "degenerate", valley, grid=grid, mode_edge=mode_edge)
    q_p = weibull_quantile(WeibullFit(fit[0], fit[1], 0.0, 0), quantile)
    return Gate(min(q_p, float(edges[valley])), branch, valley, fit, grid, mode_edge=mode_edge)


def _fallback(x: np.ndarray, fallback_quantile: float, grid: tuple | None, why: str,
              edges: np.ndarray, counts: np.ndarray) -> Gate:
    """The paper's reading: a Weibull fitted to every value, I_th = Q(fallback_quantile); on a
    quantised grid the interval-censored fit of the whole histogram (an MLE of exact values
    would be pulled by the ties and by the exact zeros)."""
    if grid is not None:
        shape_scale = fit_binned_weibull(edges, counts.astype(np.float64), truncated=False)
        fit = None if shape_scale is None else WeibullFit(*shape_scale, 0.0, len(x))
    else:
        fit = fit_weibull(x)
    if fit is not None:
        return Gate(weibull_quantile(fit, fallback_quantile), "paper", 0,
                    (fit.shape, fit.scale), grid, [why])
    return Gate(float(np.quantile(x, fallback_quantile, method="lower")), "quantile", 0,
                None, grid, [why, "Weibull fit undefined"])


def lowest_mode_split(values: np.ndarray) -> float | None:
    """Where the lowest intensity mode ends: the upper edge of the valley bin after the first
    peak of :func:`intensity_histogram`'s density (:func:`lowest_mode_valley`); None for a single
    mode. The truncation point of the ``intensity`` stage's ``aerosol`` model."""
    x = np.asarray(values, dtype=np.float64)
    x = x[np.isfinite(x)]
    if len(x) < 3 or x.min() == x.max():
        return None
    edges, counts, widths, _ = intensity_histogram(x)
    valley = lowest_mode_valley(counts, widths)
    return None if valley is None or valley < 1 else float(edges[valley + 1])
