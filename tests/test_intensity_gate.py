"""The aerosol stage's intensity gate on every scale users have: integer counts with spikes at
0 and 1, 16-bit (Ouster-style x 257), 0-1 floats, counts with float noise, a scan so dark that
its lower half holds three levels, one value for all."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from smokeclean.filters.intensity import IntensityThreshold
from smokeclean.filters.intensity_gate import (
    intensity_gate,
    photon_signal,
    range_falloff,
    range_profile,
    reference_intensity,
)
from smokeclean.filters.intensity_modes import (
    intensity_histogram,
    lowest_bin_is_a_mode,
    lowest_mode_split,
    lowest_mode_valley,
    quantisation_step,
)
from smokeclean.filters.weibull import fit_binned_weibull, fit_weibull, weibull_quantile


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


# --- known answers of the gate's parts on small crafted inputs --------------------------------


def test_scaled_moves_to_the_level_edge_below_on_a_grid():
    """On the integer grid, ratio x I_th drops to the edge x0 + q (k + 1/2) at or below it, never
    below I_th; an exact edge stays; off a grid it is ratio x I_th."""
    on_grid = IntensityThreshold(0.5, "spike", grid=(1.0, 0.0))
    assert on_grid.scaled(3.0) == 1.5  # exactly on an edge
    assert on_grid.scaled(2.9) == 0.5  # 1.45 reaches no further edge
    assert on_grid.scaled(1.0) == 0.5
    assert on_grid.scaled(10.2) == 4.5
    offset = IntensityThreshold(11.0, "discrete", grid=(2.0, 10.0))  # levels 10, 12, 14, ...
    assert offset.scaled(2.5) == 27.0  # 27.5 -> edge 27 between the levels 26 and 28
    assert offset.scaled(3.0) == 33.0
    assert IntensityThreshold(0.3, "mode").scaled(2.5) == pytest.approx(0.75)


def test_range_profile_has_equal_count_bins_in_scan_order():
    """100 returns at 1..100 m, intensity 2 r: ten bins of ten; a sample of 50 takes every second
    return. Tied ranges keep their scan order: returns alternating between 1 m and 2 m fill the
    first five bins with the 1 m ones in order."""
    r = np.arange(1.0, 101.0)
    ranges, medians = range_profile(2 * r, r)
    assert np.array_equal(ranges, np.arange(5.5, 100, 10))
    assert np.array_equal(medians, 2 * ranges)
    sampled, _ = range_profile(2 * r, r, sample=50)
    assert np.array_equal(sampled, np.arange(5.0, 100, 10))
    tied = np.tile([1.0, 2.0], 50)
    _, medians = range_profile(np.arange(100.0), tied)
    assert np.array_equal(medians, [9, 29, 49, 69, 89, 10, 30, 50, 70, 90])


def test_reference_is_the_median_of_the_returns_at_or_beyond_the_median_range():
    values = np.array([0.0, 0.0, 10.0, 20.0, 30.0])
    assert reference_intensity(values, np.array([1.0, 2.0, 3.0, 4.0, 5.0])) == 20.0


def _falloff_scan(bin_ranges, bin_values, per_bin=10):
    """Ten range bins of ``per_bin`` returns each, range and intensity constant within a bin."""
    return np.repeat(np.asarray(bin_values, float), per_bin), np.repeat(
        np.asarray(bin_ranges, float), per_bin)


def test_range_falloff_is_the_slope_over_the_farther_bins():
    """I = 0.01 r^-2 over 0.05-1 m (intensities below 1, ranges below 1 m): exponent -2. The
    nearer five bins, darker here, do not count."""
    r = np.geomspace(0.05, 1.0, 10)
    values, ranges = _falloff_scan(r, np.r_[np.full(5, 1e-4), 0.01 / r[5:] ** 2])
    assert range_falloff(values, ranges) == pytest.approx(-2.0)
    assert photon_signal(values, ranges)
    assert range_falloff(values * 0.5, ranges) == pytest.approx(-2.0)


def test_range_falloff_skips_dark_bins_and_needs_three_and_a_span_of_two():
    """Bins of median intensity 0 are left out; three positive ones are enough; a far span of
    exactly 2 (10 to 20 m) is measurable, one short of it is not."""
    r = np.array([2.0, 3, 4, 5, 6, 10, 12, 14, 16, 20])
    v = 100 / r**2
    v[[6, 8]] = 0.0
    assert range_falloff(*_falloff_scan(r, v)) == pytest.approx(-2.0)
    v[7] = 0.0
    assert range_falloff(*_falloff_scan(r, v)) == 0.0  # two positive bins left
    assert range_falloff(*_falloff_scan(r, 100 / r**2)) == pytest.approx(-2.0)
    short = r.copy()
    short[-1] = 19.5
    assert range_falloff(*_falloff_scan(short, 100 / short**2)) == 0.0


def test_returns_at_range_zero_do_not_enter_the_falloff():
    """Six of ten bins at range 0 (no return): the four farther bins fit -2 alone."""
    r = np.r_[np.zeros(6), 5.0, 7, 9, 12]
    assert range_falloff(*_falloff_scan(r, np.r_[np.full(6, 3.0), 100 / r[6:] ** 2])) == \
        pytest.approx(-2.0)


def test_a_photon_signal_needs_three_returns_per_range_bin():
    r = np.geomspace(1.0, 30.0, 30)
    assert photon_signal(100 / r**2, r)
    assert not photon_signal(100 / r[:29] ** 2, r[:29])
    assert not photon_signal(np.full(30, 7.0), r)


def test_quantisation_step_needs_nine_values_below_the_median():
    """The lower half of 0..16 holds nine values, on five levels; that of 0..9 only five."""
    assert quantisation_step(np.arange(17.0)) == (1.0, 0.0)
    assert quantisation_step(np.arange(10.0)) is None


def test_a_lower_half_of_zeros_and_one_level_is_looked_at_up_to_the_90th_percentile():
    """Nine zeros and a one below the median are two clusters; up to the 90th percentile the
    levels 0-5 show the integer grid."""
    values = np.r_[np.zeros(9), [1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6]]
    assert quantisation_step(values) == (1.0, 0.0)
    assert quantisation_step(values * 2 + 10) == (2.0, 10.0)
    assert quantisation_step(values + 0.3) == (1.0, 0.3)
    # a lower half of one 0 and nine 5s: two clusters; the levels 0-15 up to the 90th percentile
    assert quantisation_step(np.r_[0, [5] * 9, [10] * 4, [15] * 4, [20] * 2] * 1.0) == (5.0, 0.0)


def test_four_levels_below_the_median_are_a_grid():
    """Levels 0-3 (five values each) below the median, continuous values above: the grid is
    read from the lower half alone."""
    rng = np.random.default_rng(3)
    values = np.r_[np.repeat(np.arange(4.0), 5), rng.uniform(3.5, 20, 20)]
    assert quantisation_step(values) == (1.0, 0.0)


def test_histogram_of_continuous_values_has_equal_log_bins_up_to_the_999th_percentile():
    """Floats 0-1 with exact zeros and a few slightly negative ones: the scale is the median of
    the positive values, 96 bins of equal width in log(1 + I / scale) from 0 to the 99.9th
    percentile, values at or below 0 in the first bin."""
    rng = np.random.default_rng(7)
    x = np.r_[np.zeros(300), -1e-3 * rng.random(20), rng.uniform(0.05, 0.6, 2000)]
    edges, counts, widths, grid = intensity_histogram(x)
    scale = float(np.median(x[x > 0]))
    top = np.log1p(np.quantile(x, 0.999, method="lower") / scale)
    assert grid is None and len(counts) == 96
    assert edges[0] == 0.0 and edges[-1] == pytest.approx(np.quantile(x, 0.999, method="lower"))
    assert np.allclose(widths, top / 96)
    assert np.allclose(edges, scale * np.expm1(np.linspace(0, top, 97)))
    assert counts[0] == 320 + np.count_nonzero(x[x > 0] < edges[1])
    assert counts.sum() == np.count_nonzero(x <= edges[-1])
    assert np.array_equal(intensity_histogram(x, scale=0.0)[0], edges)  # no scale: the median
    other, _, _, _ = intensity_histogram(x, scale=2.0)
    assert other[-1] == pytest.approx(edges[-1]) and other[1] > edges[1]
    small, _, _, _ = intensity_histogram(x, scale=0.1)  # a scale below 1 is used as given
    assert np.allclose(small, 0.1 * np.expm1(np.linspace(0, np.log1p(edges[-1] / 0.1), 97)))


def test_histogram_of_only_non_positive_values_is_on_the_unit_scale():
    x = -np.random.default_rng(7).random(50)
    edges, counts, _, _ = intensity_histogram(x)
    assert edges[-1] == pytest.approx(1e-12) and counts.sum() == 50


def test_histogram_bins_on_a_grid_hold_whole_levels():
    """Levels 10 + 2 k (k = 0..60): the edges sit halfway between levels, the first a half step
    below the lowest level, each bin counts the levels inside it, the last bin every level up,
    and each bin's width is its width in log(1 + I / scale) (level 10's from 9)."""
    rng = np.random.default_rng(8)
    k = np.r_[np.zeros(30), np.round(rng.gamma(4, 6, 5000)).clip(0, 60), np.full(40, 60)]
    x = 10 + 2 * k
    scale = 70.0
    edges, counts, widths, grid = intensity_histogram(x, scale=scale)
    assert grid == (2.0, 10.0)
    assert edges[0] == 9.0
    assert np.allclose((edges[1:] - 11) / 2, np.round((edges[1:] - 11) / 2))
    assert counts.sum() == len(x)
    inside = np.histogram(x, bins=edges)[0]
    assert np.array_equal(counts[:-1], inside[:-1])
    assert counts[-1] == np.count_nonzero(x > edges[-2])
    assert np.allclose(widths, np.diff(np.log1p(edges / scale)))
    # the bins end at the level edges nearest to the 97 equal steps in log(1 + I / scale)
    top = np.log1p(np.quantile(x, 0.999, method="lower") / scale)
    log_edges = scale * np.expm1(np.linspace(0, top, 97))
    nearest = 11 + 2 * np.clip(np.round((log_edges - 11) / 2), 0, None)
    assert np.array_equal(edges[1:], np.unique(np.minimum(nearest, x.max() + 1)))


def test_a_level_at_zero_is_as_wide_as_the_others():
    """Integer counts from 0: level 0 spans [-1/2, 1/2) in the widths, not [0, 1/2)."""
    rng = np.random.default_rng(9)
    x = np.r_[np.zeros(30), np.round(rng.gamma(4, 6, 5000))]
    edges, _, widths, grid = intensity_histogram(x, scale=20.0)
    assert grid == (1.0, 0.0) and edges[0] == 0.0 and edges[1] == 0.5
    assert widths[0] == pytest.approx(np.log1p(0.5 / 20) - np.log1p(-0.5 / 20))


def test_lowest_mode_valley_on_crafted_densities():
    """Densities n / w of two modes: the valley is the smoothed minimum between the first two
    peaks; a second peak has to stand out by 2 x its counting noise and 0.5 % of the highest."""
    counts = np.array([50, 400, 100, 20, 30, 60, 300, 500, 200, 40.0])
    widths = np.array([1, 1, 1, 1, 2, 2, 2, 2, 2, 2.0])
    assert lowest_mode_valley(counts, widths) == 4
    assert lowest_mode_valley(counts, np.ones(10)) == 4
    assert lowest_mode_valley(counts[:3], widths[:3]) is None
    assert lowest_mode_valley(np.array([400, 100, 20, 30, 25, 300, 10.0]), np.ones(7)) == 3
    # one bin of a few counts is noise, not a mode: prominence 6.25 < 2 x sqrt(25) = 10
    assert lowest_mode_valley(np.array([400, 100, 0, 0, 25, 0, 0, 0.0]), np.ones(8)) is None
    # a bump of 2.4 x its noise is a mode: prominence 340 / 4, noise sqrt(1240) = 35.2
    bump = np.array([10000, 4000, 900, 900, 1240, 900, 900, 900.0])
    assert lowest_mode_valley(bump, np.ones(8)) == 3
    # a bump of 1000 on 10000 at 1e6: 10 x its noise but below 0.5 % of the highest density
    big = np.array([1e6, 4e5, 1e4, 1e4, 1.4e4, 1e4, 1e4, 1e4])
    assert lowest_mode_valley(big, np.ones(8)) is None
    # the valley is looked for between the peaks only: a lower point after the second one
    assert lowest_mode_valley(np.array([800, 100, 0, 300, 0, 0, 0.0]), np.ones(7)) == 2
    # the last bin can be the second peak
    assert lowest_mode_valley(np.array([400, 100, 10, 10, 300.0]), np.ones(5)) == 2
    # densities below 1 (wide bins): the first bin is still a peak
    assert lowest_mode_valley(np.array([30, 5, 0, 0, 30, 5, 0.0]), np.full(7, 100.0)) == 2
    assert lowest_mode_valley(np.array([30, 5, 0, 0, 5, 30.0]), np.full(6, 100.0)) == 2


def test_lowest_bin_is_a_spike_above_noise_with_a_dip_after_it():
    assert lowest_bin_is_a_mode(np.array([100, 75, 80.0]), np.ones(3))  # 25 > 2 sqrt(100)
    assert not lowest_bin_is_a_mode(np.array([100, 85, 90.0]), np.ones(3))  # 15 < 20
    assert not lowest_bin_is_a_mode(np.array([100, 75, 70.0]), np.ones(3))  # no dip
    assert not lowest_bin_is_a_mode(np.array([100, 60, 0, 80.0]), np.ones(4))
    assert not lowest_bin_is_a_mode(np.array([100, 10.0]), np.ones(2))
    # densities: 100 / 0.5 - 40 = 160 > 2 sqrt(100) / 0.5 = 40, but not > 2 sqrt(100) / 0.1
    assert lowest_bin_is_a_mode(np.array([100, 4, 50.0]), np.array([0.5, 0.1, 1.0]))


def _weibull_shares(edges, shape, scale):
    return np.diff(-np.expm1(-((np.asarray(edges) / scale) ** shape)))


def test_binned_weibull_recovers_the_weibull_its_bins_came_from():
    """Counts in exact proportion to a Weibull(1.5, 2)'s bin probabilities: the truncated fit
    of the part below 3 and the open-ended fit (last bin up to infinity) both give (1.5, 2)."""
    edges = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0])
    shares = _weibull_shares(edges, 1.5, 2.0)
    fit = fit_binned_weibull(edges, 1e4 * shares / shares.sum())
    assert fit.shape == pytest.approx(1.5, rel=3e-3) and fit.scale == pytest.approx(2.0, rel=3e-3)
    # n: the sample the fit stands for, the 1e4 counts below 3 over F(3) = 0.875
    assert fit.location == 0.0
    assert fit.n == pytest.approx(1e4 / -np.expm1(-(1.5 ** 1.5)), rel=1e-3)
    open_shares = _weibull_shares(np.r_[edges[:-1], np.inf], 1.5, 2.0)
    fit = fit_binned_weibull(edges, 1e4 * open_shares, truncated=False)
    assert fit.shape == pytest.approx(1.5, rel=3e-3) and fit.scale == pytest.approx(2.0, rel=3e-3)
    assert fit.n == 10000
    # the same counts read as truncated at 3 are a different Weibull
    assert fit_binned_weibull(edges, 1e4 * open_shares).shape != pytest.approx(1.5, rel=0.05)


def test_binned_weibull_of_three_equal_open_bins():
    """F(1) = 1/3, F(2) = 2/3: 2^k = ln 3 / ln 1.5, a = (1 / ln 1.5)^(1/k)."""
    fit = fit_binned_weibull(np.array([0.0, 1, 2, 3]), np.full(3, 10.0), truncated=False)
    k = np.log2(np.log(3) / np.log(1.5))
    assert fit.shape == pytest.approx(k, rel=3e-3)
    assert fit.scale == pytest.approx((1 / np.log(1.5)) ** (1 / k), rel=3e-3)


def test_binned_weibull_needs_three_occupied_bins():
    edges = np.arange(7.0)
    assert fit_binned_weibull(edges, np.array([5, 0, 9, 0, 0, 0.0])) is None
    assert fit_binned_weibull(edges, np.array([5, 0, 9, 0, 1, 0.0])) is not None
    assert fit_binned_weibull(edges, np.array([1, 1, 1, 0, 0, 0.0])) is not None
    ones = fit_binned_weibull(edges, np.array([40, 20, 10, 5, 1, 1.0]))
    assert ones != fit_binned_weibull(edges, np.array([40, 20, 10, 5, 0, 0.0]))


def test_binned_weibull_scale_is_found_beyond_the_first_bin():
    """A first bin 1000 x narrower than the rest does not bound the scale."""
    edges = np.r_[0.0, 0.002, np.linspace(0.5, 3.0, 6)]
    shares = _weibull_shares(edges, 1.5, 2.0)
    fit = fit_binned_weibull(edges, 1e5 * shares / shares.sum())
    assert fit.shape == pytest.approx(1.5, rel=3e-3) and fit.scale == pytest.approx(2.0, rel=3e-3)


# --- the branches of the chain ------------------------------------------------------------------


def test_the_discrete_branch_reports_its_mode_fit_and_grid():
    """The dust scan: the aerosol mode is levels 0-5 (valley at 6, mode edge 6.5), its
    interval-censored Weibull is the rounded Weibull(1.2, 1.2) the aerosol came from, and
    I_th = Q(0.7) = 1.39 moves to the edge of level 1."""
    values, aerosol = _counts()
    gate = intensity_gate(values, reference=float(np.median(values[~aerosol])),
                          no_mode="reference")
    assert (gate.branch, gate.threshold, gate.mode_levels) == ("discrete", 1.5, 6)
    assert gate.grid == (1.0, 0.0) and gate.mode_edge == 6.5 and gate.notes == ()
    assert (gate.fit.shape, gate.fit.scale) == pytest.approx((1.2, 1.2), rel=0.05)
    higher = intensity_gate(values, reference=float(np.median(values[~aerosol])),
                            quantile=0.9)
    assert higher.threshold == 2.5  # Q(0.9) = 2.39


def test_a_spike_is_one_level_on_the_grid():
    rng = np.random.default_rng(2)
    values = np.r_[np.zeros(3000), np.round(rng.gamma(3, 8, 20000))]
    gate = intensity_gate(values)
    assert (gate.branch, gate.mode_levels, gate.grid, gate.fit) == ("spike", 1, (1.0, 0.0), None)


def test_a_scan_of_mostly_exact_zeros_keeps_its_spike():
    """98 % exact zeros and continuous surfaces: median and reference 0, so the cap 0 would
    select nothing above the zeros and is not applied; I_th is the spike bin's upper edge."""
    rng = np.random.default_rng(4)
    values = np.r_[np.zeros(10000), rng.gamma(3, 8, 200)]
    gate = intensity_gate(values)
    edges, _, _, _ = intensity_histogram(values)
    assert gate.branch == "spike" and gate.grid is None
    assert gate.threshold == edges[1] > 0 and "capped" not in gate.notes


def test_a_mode_of_one_level_is_degenerate():
    """1000 zeros, 30 ones, 20 twos, then 1100 threes and the surfaces: the lowest mode is
    level 0 alone (not a spike: no dip right after it), too few bins for a fit; I_th = its upper
    edge, the mode ends at the valley's upper edge."""
    rng = np.random.default_rng(0)
    values = np.r_[np.zeros(1000), np.ones(30), np.full(20, 2.0), np.full(1100, 3.0),
                   np.round(rng.normal(30, 5, 3000))]
    gate = intensity_gate(values)
    assert (gate.branch, gate.threshold, gate.mode_levels, gate.fit) == ("degenerate", 0.5, 1,
                                                                       None)
    assert gate.grid == (1.0, 0.0) and gate.mode_edge == 1.5


def test_a_narrow_continuous_mode_is_degenerate_at_the_valley():
    """Aerosol at 1.00-1.05 in one or two log bins: I_th and the mode's end are the valley
    bin's lower and upper edges in the histogram on the reference's scale."""
    rng = np.random.default_rng(5)
    x = np.r_[rng.uniform(1.0, 1.05, 300), rng.normal(40, 5, 5000)]
    for reference in (None, 60.0):
        gate = intensity_gate(x, reference=reference)
        edges, counts, widths, _ = intensity_histogram(x, scale=reference or np.median(x))
        valley = lowest_mode_valley(counts, widths)
        assert (gate.branch, gate.mode_levels, gate.grid) == ("degenerate", valley, None)
        assert gate.threshold == edges[valley] and gate.mode_edge == edges[valley + 1]
        assert gate.threshold > 1.05


def test_no_mode_on_a_grid_keeps_the_grid():
    rng = np.random.default_rng(6)
    values = np.round(rng.normal(50, 8, 20000))
    gate = intensity_gate(values, reference=50.0, no_mode="reference")
    assert (gate.branch, gate.threshold, gate.mode_levels) == ("reference", 25.5, 0)
    assert gate.grid == (1.0, values.min())
    assert gate.notes == ("no separate low-intensity mode",)


def test_the_paper_branch_on_a_grid_fits_the_binned_whole_histogram():
    """Rounded Weibull(2, 50) counts: the open-ended interval-censored fit of every bin gives
    back (2, 50); I_th = Q(0.1) = 16.2, on the grid 16.5."""
    rng = np.random.default_rng(4)
    values = np.round(stats.weibull_min.rvs(2.0, scale=50, size=20000, random_state=rng))
    gate = intensity_gate(values)
    assert (gate.branch, gate.threshold, gate.mode_levels, gate.grid) == ("paper", 16.5, 0,
                                                                        (1.0, 0.0))
    assert gate.notes == ("no separate low-intensity mode",)
    assert (gate.fit.shape, gate.fit.scale) == pytest.approx((2.0, 50.0), rel=0.02)
    edges, counts, _, _ = intensity_histogram(values, scale=float(np.median(values)))
    assert gate.fit == fit_binned_weibull(edges, counts, truncated=False)
    fit = intensity_gate(values, fallback_quantile=0.15).fit
    shape, scale = fit.shape, fit.scale
    q = scale * (-np.log(0.85)) ** (1 / shape)  # 20.2, below the cap 0.5 x median = 21.5
    assert intensity_gate(values, fallback_quantile=0.15).threshold == np.floor(q) + 0.5


def test_the_paper_branch_off_a_grid_fits_every_value():
    rng = np.random.default_rng(4)
    values = stats.weibull_min.rvs(2.0, scale=50, size=20000, random_state=rng)
    gate = intensity_gate(values)
    fit = fit_weibull(values)
    assert (gate.branch, gate.grid, gate.fit) == ("paper", None, fit)
    assert gate.threshold == pytest.approx(weibull_quantile(fit, 0.1))


def test_two_values_have_no_fit_and_gate_at_the_lower_one():
    gate = intensity_gate(np.array([1.0, 5.0]))
    assert (gate.branch, gate.threshold, gate.mode_levels, gate.fit, gate.grid) == (
        "quantile", 1.0, 0, None, None)
    assert gate.notes == ("no separate low-intensity mode", "Weibull fit undefined")


def test_the_cap_binds_and_is_noted():
    values, _ = _counts()
    gate = intensity_gate(values, reference=2.0)  # cap 1: the mode's I_th 1.5 is above it
    assert gate.threshold == 1.5 and "capped" in gate.notes  # level 1 still taken whole
    gate = intensity_gate(values, reference=1.0)
    assert gate.threshold == 0.5 and gate.notes == ("capped",)


def test_no_intensities_or_no_finite_ones_have_no_threshold():
    assert intensity_gate(np.array([])).branch == "constant"
    assert intensity_gate(np.array([np.nan, np.inf])).branch == "constant"


def test_float32_intensities_give_the_gate_of_their_float64_values():
    values, aerosol = _counts()
    rng = np.random.default_rng(1)
    noisy = (values / 255 + rng.uniform(-2e-4, 2e-4, len(values))).astype(np.float32)
    gate = intensity_gate(noisy)
    assert gate == intensity_gate(noisy.astype(np.float64))


def test_a_bright_tail_above_the_999th_percentile_makes_no_mode_at_the_top():
    """Rounded Weibull(2, 50): one mode. The levels above the 99.9th percentile (up to 180) are
    left out of the histogram, as on a continuous scale; counted into the last bin they made a
    second peak there, and the whole scan the 'lowest mode'."""
    for seed in range(4):
        rng = np.random.default_rng(seed)
        values = np.round(stats.weibull_min.rvs(2.0, scale=50, size=20000, random_state=rng))
        assert intensity_gate(values).branch == "paper"
        assert lowest_mode_split(values) is None
        edges, counts, widths, _ = intensity_histogram(values, scale=50.0)
        assert values.max() > edges[-1]
        assert counts.sum() == np.count_nonzero(values < edges[-1])
        assert counts[-1] == np.count_nonzero((values > edges[-2]) & (values < edges[-1]))


def test_histogram_bins_on_a_fine_grid_hold_several_levels_and_the_tail():
    """Levels 2 k up to k ~ 1000, coarser log bins than levels at the top: each bin ends at the
    level edge nearest to its log edge; the levels above the 99.9th percentile are left out."""
    rng = np.random.default_rng(10)
    x = 2 * np.r_[np.zeros(30), np.round(rng.gamma(3, 100, 20000))]
    scale = float(np.median(x))
    edges, counts, widths, grid = intensity_histogram(x, scale=scale)
    assert grid == (2.0, 0.0) and x.max() > edges[-1]
    top = np.log1p(np.quantile(x, 0.999, method="lower") / scale)
    log_edges = scale * np.expm1(np.linspace(0, top, 97))
    assert np.array_equal(edges[1:], np.unique(1 + 2 * np.clip(np.round((log_edges - 1) / 2),
                                                                  0, None)))
    assert len(counts) <= 97
    assert counts.sum() == np.count_nonzero(x < edges[-1])
    assert counts[-1] == np.count_nonzero((x > edges[-2]) & (x < edges[-1]))
    assert np.array_equal(counts[:-1], np.histogram(x, bins=edges)[0][:-1])


def test_binned_weibull_finds_shapes_below_one():
    """Exact bin shares of Weibull(0.7, 3), as the aerosol of a dust scan can have."""
    edges = np.array([0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0])
    shares = _weibull_shares(edges, 0.7, 3.0)
    fit = fit_binned_weibull(edges, 1e4 * shares / shares.sum())
    assert fit.shape == pytest.approx(0.7, rel=3e-3) and fit.scale == pytest.approx(3.0, rel=3e-3)


def test_lowest_mode_split_is_where_the_lowest_mode_ends():
    """The dust scan's aerosol mode ends at 6.5 (levels 0-5 and the valley level 6); a mode of
    level 0 alone ends at the valley's upper edge 1.5; constant or fewer than 3 values: None."""
    values, _ = _counts()
    assert lowest_mode_split(values) == 6.5
    rng = np.random.default_rng(0)
    single = np.r_[np.zeros(1000), np.ones(30), np.full(20, 2.0), np.full(1100, 3.0),
                   np.round(rng.normal(30, 5, 3000))]
    assert lowest_mode_split(single) == 1.5
    assert lowest_mode_split(np.r_[np.full(50, 3.0), np.nan]) is None
    assert lowest_mode_split(np.array([1.0, 9.0])) is None


def test_geometric_gate_is_the_level_that_best_splits_volumes_from_surfaces_on_any_scale():
    """Volumetric points at 0-3 counts (voxel means: a fine fractional grid with exact zeros),
    surfaces at 2-30: I_th is the KS-optimal level, halfway to the next value, and the same
    level on every monotone rescaling (x 256, / 255, x r^2 of one range)."""
    from smokeclean.filters.intensity_gate import geometric_gate

    rng = np.random.default_rng(4)
    volume = np.round(rng.uniform(0, 3, 3000) * 6) / 6
    volume[:300] = 0.0
    surface = np.round(rng.uniform(2, 30, 20000) * 6) / 6
    values = np.r_[volume, surface]
    volumetric = np.r_[np.ones(3000, bool), np.zeros(20000, bool)]
    gate = geometric_gate(values, volumetric)
    levels = np.unique(values)
    distance = [(values[volumetric] <= t).mean() - (values[~volumetric] <= t).mean()
                for t in levels]
    best = levels[int(np.argmax(distance))]
    assert gate.branch == "geometry" and best < gate.threshold < levels[levels > best][0]
    assert 2.5 < gate.threshold < 3.5
    for scaled in (values * 256, values / 255, values * 7.3**2):
        other = geometric_gate(scaled, volumetric)
        factor = scaled[-1] / values[-1]
        assert other.threshold == pytest.approx(gate.threshold * factor)
    assert geometric_gate(np.full(10, 3.0), np.ones(10, bool)).threshold is None


def test_geometric_gate_is_capped_at_max_ratio_of_the_reference():
    from smokeclean.filters.intensity_gate import geometric_gate

    values = np.r_[np.full(500, 10.0), np.full(500, 40.0)]
    volumetric = np.r_[np.ones(500, bool), np.zeros(500, bool)]
    gate = geometric_gate(values, volumetric, reference=30.0)
    assert gate.threshold == 15.0 and "capped" in gate.notes
