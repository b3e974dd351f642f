"""Stage 4: Savitzky-Golay range outlier removal along scan lines (paper Sec. III-D, Eqs. 6-8).

Points are ordered along each scan line (ring, then azimuth); the range signal g(r) = r + eps is
smoothed with an SG filter whose window w and order n depend on the point's range band (edges r_d).
SG only detects: a point whose range departs from the smooth curve by more than a robust noise
bound is an outlier; no point is moved.
"""

from __future__ import annotations

from math import comb, factorial

import numpy as np


def rings_from_elevation(inclination_rad: np.ndarray, min_gap_deg: float = 0.08) -> np.ndarray:
    """Ring index per point from its elevation, for clouds without a ring field.

    Beams sit at fixed elevations: sorted elevations form tight clusters separated by gaps of
    about the beam spacing. A gap counts when it exceeds ``min_gap_deg`` and 5x the median gap
    (zero gaps included: a beam whose points share one elevation exactly is a tight cluster too).
    Ring 0 is the lowest beam.
    """
    if len(inclination_rad) == 0:
        return np.zeros(0, dtype=np.int64)
    elevation = np.pi / 2 - inclination_rad
    order = np.argsort(elevation, kind="stable")
    gaps = np.diff(elevation[order])
    threshold = max(np.deg2rad(min_gap_deg), 5 * np.median(gaps) if len(gaps) else 0)
    ring_sorted = np.concatenate([[0], np.cumsum(gaps > threshold)])
    rings = np.empty(len(order), dtype=np.int64)
    rings[order] = ring_sorted
    return rings


def scan_line_order(rings: np.ndarray, azimuth_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, starts): indices sorting points by ring then azimuth, and where each ring starts."""
    order = np.lexsort((azimuth_rad, rings))
    sorted_rings = rings[order]
    starts = np.flatnonzero(np.r_[True, sorted_rings[1:] != sorted_rings[:-1]])
    return order, np.r_[starts, len(order)]


def optimal_window(signal_segments: list[np.ndarray], polyorder: int, max_window: int) -> int:
    """w_opt (paper Eq. 8, exponent read as 1/(2n+5)), rounded to an odd integer in range: at most
    ``max_window`` and at least the smallest window for order n (n + 2 made odd), which wins.

    w_opt = [2(n+2) ((2n+3)!)^2 / ((n+1)!)^2 * sigma^2 / nu_n]^(1/(2n+5)), with sigma^2 the noise
    variance (from the MAD of second differences: var(D^2 eps) = 6 sigma^2) and nu_n the mean
    squared (n+2)-th derivative of the noise-free signal (from the (n+2)-th differences, less their
    noise part C(2m, m) sigma^2; medians, so depth edges do not dominate).
    """
    n = polyorder
    m = n + 2
    smallest = n + 2 if (n + 2) % 2 else n + 3
    pieces = [s for s in signal_segments if len(s) > m + 2]
    if not pieces:
        return smallest
    d2 = np.concatenate([np.diff(s, 2) for s in pieces])
    sigma2 = (1.4826 * np.median(np.abs(d2 - np.median(d2)))) ** 2 / 6
    dm = np.concatenate([np.diff(s, m) for s in pieces])
    nu = max(np.median(dm**2) - comb(2 * m, m) * sigma2, 1e-12)
    constant = 2 * (n + 2) * factorial(2 * n + 3) ** 2 / factorial(n + 1) ** 2
    w = (constant * sigma2 / nu) ** (1 / (2 * n + 5)) if sigma2 > 0 else smallest
    w = int(max(min(np.floor(w), max_window), smallest))
    return w if w % 2 else w - 1  # an even w is above the (odd) smallest


def _residuals(signal: np.ndarray, starts: np.ndarray, band: np.ndarray, polyorder: list[int],
               windows: list[int]) -> np.ndarray:
    """signal - SG(signal), each point with its band's (w, n).

    One convolution with the SG coefficients over all scan lines laid end to end (the interior of
    ``savgol_filter``); the w // 2 points at each end of a line, whose window would reach into the
    next line, get residual 0 and are not tested.
    """
    from scipy.signal import savgol_coeffs

    residual = np.zeros(len(signal))
    position = np.arange(len(signal))
    line_start = np.repeat(starts[:-1], np.diff(starts))
    line_end = np.repeat(starts[1:], np.diff(starts))
    for b, (n, w) in enumerate(zip(polyorder, windows)):
        in_band = band == b
        if not in_band.any() or len(signal) < w:
            continue
        smooth = np.convolve(signal, savgol_coeffs(w, n), mode="same")
        half = w // 2
        interior = in_band & (position - line_start >= half) & (line_end - 1 - position >= half)
        residual[interior] = signal[interior] - smooth[interior]
    return residual


def savgol_outliers(ranges_m: np.ndarray, rings: np.ndarray, azimuth_rad: np.ndarray, *,
                    band_edges_m: list[float], polyorder: list[int], window: list[int],
                    max_window: int = 31, outlier_sigma: float = 4.0,
                    min_residual_m: float = 0.05, isolated_only: bool = False
                    ) -> tuple[np.ndarray, list[int]]:
    """(outlier mask, windows used per band).

    Range band b (edges r_d) uses window w_b (0: :func:`optimal_window`) and order n_b. A point is
    an outlier when |r - r_smooth| > max(outlier_sigma * 1.4826 MAD_b, min_residual_m), MAD_b over
    the residuals of its band. Two passes: the outliers of the first are replaced by the running
    median of their scan line (window: the largest w) before smoothing again, so a spike neither
    drags its neighbours out with it nor survives in the repaired signal.
    ``isolated_only`` also asks that the point's range differ by more than the bound from both its
    scan-line neighbours, which keeps points at depth edges. The w // 2 points at either end of a
    scan line are left alone.
    """
    if len(ranges_m) == 0:
        return np.zeros(0, dtype=bool), []
    order, starts = scan_line_order(rings, azimuth_rad)
    signal = ranges_m[order]
    band = np.searchsorted(np.asarray(band_edges_m), signal, side="right")
    windows = [w or optimal_window([signal[lo:hi][band[lo:hi] == b]
                                    for lo, hi in zip(starts[:-1], starts[1:])], n, max_window)
               for b, (n, w) in enumerate(zip(polyorder, window))]
    # Range steps to the previous and next point of the same scan line (inf at line ends).
    step_prev = np.abs(np.diff(signal, prepend=np.nan))
    step_next = np.abs(np.diff(signal, append=np.nan))
    step_prev[starts[:-1]] = np.inf
    step_next[starts[1:] - 1] = np.inf

    def flag(residual: np.ndarray) -> np.ndarray:
        flagged = np.zeros(len(signal), dtype=bool)
        for b in range(len(polyorder)):
            in_band = band == b
            if in_band.sum() < 3:
                continue
            res = residual[in_band]
            noise = 1.4826 * np.median(np.abs(res - np.median(res)))
            bound = max(outlier_sigma * noise, min_residual_m)
            hit = np.abs(res) > bound
            if isolated_only:
                hit &= (step_prev[in_band] > bound) & (step_next[in_band] > bound)
            flagged[in_band] = hit
        return flagged

    from scipy.ndimage import median_filter

    residual = _residuals(signal, starts, band, polyorder, windows)
    first = flag(residual)
    repaired = np.where(first, median_filter(signal, size=max(windows), mode="nearest"), signal)
    flagged = flag(signal - (repaired - _residuals(repaired, starts, band, polyorder, windows)))
    outliers = np.zeros(len(ranges_m), dtype=bool)
    outliers[order] = flagged
    return outliers, windows
