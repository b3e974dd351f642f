"""Peaks of a short 1-D signal and their prominences, as ``scipy.signal.find_peaks`` gives them.

The intensity gate reads the modes of a histogram of about a hundred bins; importing
``scipy.signal`` for that costs a second of CPU at start-up (it imports ``scipy.stats``), more
than cleaning a scan. The loops run over the signal's samples (bins), never over points.
"""

from __future__ import annotations

import numpy as np


def local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of ``x``: a sample (or a flat run of equal samples, then its
    middle, rounded down) higher than both neighbours; the first and last samples never are."""
    peaks = []
    i, last = 1, len(x) - 1
    while i < last:
        if x[i - 1] < x[i]:
            ahead = i + 1
            while ahead < last and x[ahead] == x[i]:
                ahead += 1
            if x[ahead] < x[i]:
                peaks.append((i + ahead - 1) // 2)
                i = ahead
        i += 1
    return np.array(peaks, dtype=np.intp)


def prominences(x: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """Prominence of each peak: x[peak] - max(lowest value on each side before a higher one
    (or the signal's end))."""
    out = np.empty(len(peaks))
    for j, peak in enumerate(peaks):
        top = x[peak]
        i, left = peak, top
        while i >= 0 and x[i] <= top:
            left = min(left, x[i])
            i -= 1
        i, right = peak, top
        while i < len(x) and x[i] <= top:
            right = min(right, x[i])
            i += 1
        out[j] = top - max(left, right)
    return out


def find_peaks(x: np.ndarray, min_prominence: float) -> tuple[np.ndarray, np.ndarray]:
    """(peaks, their prominences) of ``x`` with a prominence of at least ``min_prominence``:
    ``scipy.signal.find_peaks(x, prominence=min_prominence)`` (no window length)."""
    x = np.asarray(x, dtype=np.float64)
    peaks = local_maxima(x)
    prominence = prominences(x, peaks)
    keep = min_prominence <= prominence
    return peaks[keep], prominence[keep]
