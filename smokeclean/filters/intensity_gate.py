"""The intensity gate of the ``aerosol`` stage: I_th from the lowest intensity mode, on any
intensity scale, quantised or not, with degenerate modes defined.

Real intensities are integer counts with ties and exact zeros, and real aerosol sits on the low
tail of the surfaces (snow: 98 % exact zeros; dust: 1-2 counts where rock is 20-30). The gate
reads the modes of a log-scale histogram whose bins hold whole intensity levels
(:mod:`.intensity_modes`), and takes the first branch of this chain that applies
(:func:`intensity_gate`): ``constant``, ``spike``, ``discrete`` / ``mode``, ``degenerate``,
then without a separate low mode ``reference`` or ``paper`` / ``quantile``. Scale-free: the same
on 0-255 counts, counts x 256 and counts / 255. A threshold is a number (in an
:class:`~smokeclean.filters.intensity.IntensityThreshold`); the caller makes the mask
``intensity <= I_th``.

Intensity against range: the surfaces' reference is the median of the farther half of the
returns (:func:`reference_intensity`), which aerosol near the sensor cannot dominate; a photon
signal (median falling as r^-2, :func:`range_falloff`, :func:`photon_signal`) is compared as
I r^2 (:func:`range_compensated`), which is proportional to reflectivity.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from smokeclean.filters.intensity import PAPER_QUANTILE, IntensityThreshold
from smokeclean.filters.intensity_modes import (
    intensity_histogram,
    lowest_bin_is_a_mode,
    lowest_mode_valley,
)
from smokeclean.filters.weibull import fit_binned_weibull, fit_weibull, weibull_quantile

# The gate's knobs, with the defaults measured on the real frames (docs/quality.md).
QUANTILE = 0.7
FALLBACK_QUANTILE = PAPER_QUANTILE
MAX_RATIO = 0.5
NO_MODE = "paper"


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


def reference_intensity(values: np.ndarray, ranges_m: np.ndarray, share: float = 0.5) -> float:
    """The surfaces' intensity: the median intensity of the farthest ``share`` of the returns
    (range >= the (1 - share) quantile of the ranges; 0.5: the farther half). Aerosol returns
    exist only near the sensor (their backscatter and detection fall with range), so they can
    be most of the near half (dust around a drone) and the cloud's median can be theirs, but
    they are a minority of the farther half unless they are three quarters of the scan, and of
    the farthest quarter unless they are seven eighths of it."""
    far = ranges_m >= np.quantile(ranges_m, 1 - share)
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


def intensity_gate(intensity: np.ndarray, *, quantile: float = QUANTILE,
                   fallback_quantile: float = FALLBACK_QUANTILE,
                   max_ratio: float = MAX_RATIO, reference: float | None = None,
                   no_mode: str = NO_MODE) -> IntensityThreshold:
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
        return IntensityThreshold(None, "constant")
    reference = float(np.median(x)) if reference is None else float(reference)
    cap = max_ratio * reference
    gate = _mode_gate(x, quantile, fallback_quantile, reference,
                      cap if no_mode == "reference" else None)
    threshold, notes = gate.threshold, gate.notes
    if cap > x.min() and threshold > cap:
        threshold, notes = cap, notes + ("capped",)
    if gate.grid is not None:  # dark levels: centre x0 + k q <= threshold (at least level 0)
        q, x0 = gate.grid
        threshold = x0 + q * (max(np.floor((threshold - x0) / q + 1e-9), 0) + 0.5)
    return replace(gate, threshold=float(threshold), notes=notes)


def geometric_gate(intensity: np.ndarray, volumetric: np.ndarray, *,
                   max_ratio: float = MAX_RATIO, reference: float | None = None
                   ) -> IntensityThreshold:
    """I_th where intensity best separates the volumetric points from the surface-like ones:
    the level t maximising D(t) = F_vol(t) - F_flat(t), the two empirical distribution
    functions of intensity (the one-sided Kolmogorov-Smirnov distance), at most max_ratio x
    ``reference`` (default the median); I_th is halfway from t to the next distinct value.

    The geometry names the aerosol (scattered returns fill volumes, surfaces do not) and the
    intensity level follows from it: only the order of the values counts, so the decision is the
    same on counts, their voxel means, 16-bit values, photon counts times r^2 and 0-1 floats.
    ``constant`` when the values hold one level, ``geometry`` otherwise (D(t) <= 0 everywhere:
    the lowest value, noted)."""
    x = np.asarray(intensity, dtype=np.float64)
    keep = np.isfinite(x)
    x, volumetric = x[keep], np.asarray(volumetric, dtype=bool)[keep]
    if len(x) == 0 or x.min() == x.max():
        return IntensityThreshold(None, "constant")
    reference = float(np.median(x)) if reference is None else float(reference)
    order = np.argsort(x, kind="stable")
    sorted_x, vol = x[order], volumetric[order]
    last = np.r_[np.flatnonzero(np.diff(sorted_x) > 0), len(x) - 1]  # the end of each level
    n_vol, n_flat = max(int(vol.sum()), 1), max(int((~vol).sum()), 1)
    distance = np.cumsum(vol)[last] / n_vol - np.cumsum(~vol)[last] / n_flat
    j = int(np.argmax(distance[:-1])) if len(last) > 1 else 0
    level, above = sorted_x[last[j]], sorted_x[min(last[j] + 1, len(x) - 1)]
    threshold, notes = 0.5 * (level + above), (f"KS distance {distance[j]:.3f}",)
    if distance[j] <= 0:
        notes += ("no intensity level where volumetric points are darker",)
    cap = max_ratio * reference
    if cap > x.min() and threshold > cap:
        threshold, notes = cap, notes + ("capped",)
    return IntensityThreshold(float(threshold), "geometry", mode_edge=float(threshold),
                              notes=notes)


def _mode_gate(x: np.ndarray, quantile: float, fallback_quantile: float, reference: float,
               no_mode_threshold: float | None) -> IntensityThreshold:
    edges, counts, widths, grid = intensity_histogram(x, scale=reference)
    if lowest_bin_is_a_mode(counts, widths):
        return IntensityThreshold(float(edges[1]), "spike", mode_levels=1, grid=grid)
    valley, branch = lowest_mode_valley(counts, widths), "discrete" if grid else "mode"
    if valley is None or valley < 1:
        why = "no separate low-intensity mode"
        if no_mode_threshold is not None:
            return IntensityThreshold(no_mode_threshold, "reference", grid=grid, notes=(why,))
        return _fallback(x, fallback_quantile, grid, why, edges, counts)
    fit = fit_binned_weibull(edges[:valley + 1], counts[:valley].astype(np.float64))
    mode_edge = float(edges[valley + 1])
    if fit is None:
        return IntensityThreshold(float(edges[valley]), "degenerate", mode_edge=mode_edge,
                                  mode_levels=valley, grid=grid)
    return IntensityThreshold(min(weibull_quantile(fit, quantile), float(edges[valley])), branch,
                              fit, mode_edge, valley, grid)


def _fallback(x: np.ndarray, fallback_quantile: float, grid: tuple | None, why: str,
              edges: np.ndarray, counts: np.ndarray) -> IntensityThreshold:
    """The paper's reading: a Weibull fitted to every value, I_th = Q(fallback_quantile); on a
    quantised grid the interval-censored fit of the whole histogram (an MLE of exact values
    would be pulled by the ties and by the exact zeros)."""
    if grid is not None:
        fit = fit_binned_weibull(edges, counts.astype(np.float64), truncated=False)
    else:
        fit = fit_weibull(x)
    if fit is not None:
        return IntensityThreshold(weibull_quantile(fit, fallback_quantile), "paper", fit,
                                  grid=grid, notes=(why,))
    return IntensityThreshold(float(np.quantile(x, fallback_quantile, method="lower")),
                              "quantile", grid=grid, notes=(why, "Weibull fit undefined"))
