"""The aerosol stage's intensity gate on every scale users have: integer counts with spikes at
0 and 1, 16-bit (Ouster-style x 257), 0-1 floats, counts with float noise, a scan so dark that
its lower half holds three levels, one value for all."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from smokeclean.filters.intensity_gate import intensity_gate, quantisation_step


def _counts(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(intensities, aerosol mask): rock at 25 +- 6 counts, aerosol at 0-3 counts with many exact
    zeros and ones (rounded Weibull(1.2, 1.2)), as in real dust."""
    rng = np.random.default_rng(seed)
    rock = np.clip(np.round(rng.normal(25, 6, 20000)), 4, 255)
    aerosol = np.round(stats.weibull_min.rvs(1.2, scale=1.2, size=3000, random_state=rng))
    values = np.r_[rock, aerosol]
    return values, np.r_[np.zeros(len(rock), bool), np.ones(len(aerosol), bool)]


SCALES = {"counts": (1.0, 0.0), "16-bit": (257.0, 0.0), "0-1 float": (1 / 255, 0.0),
          "float noise": (1.0, 0.02)}


@pytest.mark.parametrize("name", list(SCALES))
def test_the_gate_picks_the_same_points_on_every_scale(name):
    values, aerosol = _counts()
    factor, noise = SCALES[name]
    rng = np.random.default_rng(1)
    scaled = values * factor + rng.uniform(-noise, noise, len(values))
    grid = quantisation_step(scaled)
    assert grid is not None and grid[0] == pytest.approx(factor, rel=0.05)
    reference = float(np.median(scaled[~aerosol]))
    gate = intensity_gate(scaled, reference=reference, no_mode="reference")
    counts = intensity_gate(values, reference=float(np.median(values[~aerosol])),
                            no_mode="reference")
    assert gate.branch == counts.branch != "constant"
    dark = scaled <= gate.threshold
    assert np.array_equal(dark, values <= counts.threshold)
    # I_th = Q(0.7) of the mode's Weibull: most of the aerosol, no rock
    assert dark[aerosol].mean() > 0.6 and not dark[~aerosol].any()


def test_a_zero_spike_is_the_aerosol_mode():
    """Falling snow: nearly every flake returns exactly 0, the surfaces a few to 60 counts."""
    rng = np.random.default_rng(2)
    values = np.r_[np.zeros(3000), np.round(rng.gamma(3, 8, 20000))]
    gate = intensity_gate(values, no_mode="reference")
    assert gate.branch == "spike" and gate.threshold == 0.5  # halfway to the next level


def test_a_dark_integer_scan_is_still_on_a_grid():
    """Median 2 counts: the lower half holds the levels 0, 1, 2 only, which alone would read as
    clusters; the scan up to its 90th percentile shows the integer grid."""
    rng = np.random.default_rng(3)
    values = np.round(stats.weibull_min.rvs(1.1, scale=3.0, size=50000, random_state=rng))
    assert np.median(values) <= 2
    assert quantisation_step(values) == (1.0, 0.0)


def test_two_or_three_clusters_are_modes_not_a_grid():
    values = np.r_[np.full(500, 1.0), np.full(500, 7.0), np.full(500, 40.0)]
    assert quantisation_step(values) is None


def test_one_value_for_all_has_no_threshold():
    gate = intensity_gate(np.full(1000, 12.0))
    assert gate.branch == "constant" and gate.threshold is None
