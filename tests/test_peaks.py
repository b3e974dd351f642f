"""The gate's peak finder against scipy.signal.find_peaks: the same peaks and prominences on
crafted signals (plateaus, edges, ties) and on random histograms-like ones."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import find_peaks as scipy_find_peaks

from smokeclean.filters.peaks import find_peaks, local_maxima


def _scipy(x: np.ndarray, min_prominence: float) -> tuple[np.ndarray, np.ndarray]:
    peaks, props = scipy_find_peaks(x, prominence=min_prominence)
    return peaks, props["prominences"]


@pytest.mark.parametrize("x, expected", [
    ([0, 1, 0], [1]),
    ([0, 2, 2, 2, 0], [2]),           # a flat peak: its middle
    ([0, 2, 2, 0], [1]),              # even plateau: the middle rounded down
    ([3, 1, 2, 1, 3], [2]),           # the ends are never peaks
    ([0, 1, 1], []),                  # a plateau running to the end is no peak
    ([0, 1, 2, 2, 3, 0], [4]),        # a step on the way up is no peak
    ([], []), ([1.0], []), ([1.0, 2.0], []),
])
def test_local_maxima_on_crafted_signals(x, expected):
    x = np.asarray(x, dtype=np.float64)
    assert local_maxima(x).tolist() == expected
    assert local_maxima(x).tolist() == scipy_find_peaks(x)[0].tolist()


def test_prominence_of_two_modes():
    x = np.array([0.0, 5.0, 1.0, 3.0, 0.0])
    peaks, prominence = find_peaks(x, 0.0)
    assert peaks.tolist() == [1, 3]
    assert prominence.tolist() == [5.0, 2.0]
    assert find_peaks(x, 2.5)[0].tolist() == [1]


@pytest.mark.parametrize("seed", range(40))
def test_same_as_scipy_on_random_signals(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 120))
    # quantised values make plateaus and ties; smoothed ones look like the gate's densities
    x = np.round(rng.gamma(2.0, 3.0, n)) if seed % 2 else np.convolve(
        rng.exponential(1.0, n + 2), [0.25, 0.5, 0.25], mode="valid")
    x = np.r_[0.0, x, 0.0]
    for min_prominence in (0.0, 0.005 * x.max(), 0.3 * x.max()):
        ours, theirs = find_peaks(x, min_prominence), _scipy(x, min_prominence)
        np.testing.assert_array_equal(ours[0], theirs[0])
        np.testing.assert_array_equal(ours[1], theirs[1])
