"""The Weibull fit (paper Eqs. 3, 4, 4b) and the intensity-threshold stage built on it."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from scipy import optimize, stats

from smokeclean.filters.intensity import intensity_threshold
from smokeclean.filters.intensity_modes import lowest_mode_split
from smokeclean.filters.radius import azimuth_ratios
from smokeclean.filters.weibull import MAX_FIT_VALUES, WeibullFit, fit_weibull, weibull_quantile
from smokeclean.stages import ScanView
from smokeclean.stages.base import Reach
from smokeclean.stages.intensity import STAGE, IntensityConfig, apply

from conftest import scan_view


def _aerosol_and_rock(seed: int = 7, shape: float = 1.0, scale: float = 2.0) -> np.ndarray:
    """2000 aerosol returns, Weibull(shape, scale), below 20000 rock returns ~ 40 +- 8."""
    rng = np.random.default_rng(seed)
    aerosol = stats.weibull_min.rvs(shape, scale=scale, size=2000, random_state=rng)
    return np.r_[aerosol, np.clip(rng.normal(40, 8, 20000), 5, None)]


def _ring(intensity: np.ndarray, range_m: float = 10.0) -> tuple[ScanView, np.ndarray]:
    """One horizontal ring of len(intensity) evenly spaced returns at ``range_m``."""
    azimuth = np.linspace(-np.pi, np.pi, len(intensity), endpoint=False)
    positions = np.column_stack([range_m * np.cos(azimuth), range_m * np.sin(azimuth),
                                 np.zeros(len(intensity))])
    return scan_view(positions, intensity=intensity)


# --- the fit ---------------------------------------------------------------------------------

@pytest.mark.parametrize("shape", [0.7, 2.0])
def test_pdf_is_the_three_parameter_weibull_density(shape):
    """Zero below the location; where the density is infinite (x = mu with shape < 1) or
    undefined (x = inf) it is 0 too, silently, so a figure can plot it. float32 input gives
    the float64 values."""
    fit = WeibullFit(shape, 3.0, 1.5, 100)
    x = np.r_[np.linspace(-2.0, 12.0, 50), 1.5, np.inf]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = fit.pdf(x)
    expected = stats.weibull_min.pdf(x[:-2], shape, loc=1.5, scale=3.0)
    assert p[:-2] == pytest.approx(expected, rel=1e-12, abs=1e-300)
    assert p[-2] == 0.0 and p[-1] == 0.0
    assert fit.pdf(4.5) == pytest.approx(stats.weibull_min.pdf(4.5, shape, loc=1.5, scale=3.0))
    single = np.linspace(1.6, 12.0, 40, dtype=np.float32)
    assert fit.pdf(single) == pytest.approx(fit.pdf(single.astype(np.float64)), rel=1e-12)


def test_three_values_are_enough_for_a_fit():
    fit = fit_weibull(np.array([1.0, 2.0, 4.0]))
    assert fit is not None and fit.n == 3
    reference_shape, _, reference_scale = stats.weibull_min.fit([1.0, 2.0, 4.0], floc=0)
    assert fit.shape == pytest.approx(reference_shape, rel=1e-4)
    assert fit.scale == pytest.approx(reference_scale, rel=1e-4)


def test_n_counts_the_finite_values():
    sample = np.r_[stats.weibull_min.rvs(2.0, loc=5, scale=3.0, size=500, random_state=1),
                   np.nan, np.inf]
    assert fit_weibull(sample).n == 500
    assert fit_weibull(sample, three_parameter=True).n == 500


def test_fit_does_not_depend_on_the_input_dtype():
    sample = stats.weibull_min.rvs(2.0, scale=30.0, size=3000, random_state=2).astype(np.float32)
    as32, as64 = fit_weibull(sample), fit_weibull(sample.astype(np.float64))
    assert as32.shape == pytest.approx(as64.shape, rel=1e-12)
    assert as32.scale == pytest.approx(as64.scale, rel=1e-12)


def test_negative_values_are_fitted_on_a_shifted_scale():
    """Values below zero are shifted by their minimum; the minimum itself, now 0, then counts
    as half the smallest positive value."""
    sample = stats.weibull_min.rvs(2.0, scale=3.0, size=2000, random_state=3) - 1.0
    shifted = sample - sample.min()
    shifted[np.argmin(shifted)] = np.partition(shifted, 1)[1] / 2
    fit, reference = fit_weibull(sample), fit_weibull(shifted)
    assert fit.shape == pytest.approx(reference.shape, rel=1e-12)
    assert fit.scale == pytest.approx(reference.scale, rel=1e-12)
    # a truncation limit moves with the values
    below = sample[sample < 2.0]
    fit = fit_weibull(below, truncated_above=2.0)
    reference = fit_weibull(below - below.min(), truncated_above=2.0 - below.min())
    assert (fit.shape, fit.scale, fit.n) == pytest.approx((reference.shape, reference.scale,
                                                           reference.n), rel=1e-9)


def test_zeros_count_as_half_the_smallest_positive_value():
    """On a 0-1 scale (smallest positive value 0.05): a zero is fitted as 0.025."""
    sample = np.r_[np.zeros(40), 0.05,
                   stats.weibull_min.rvs(2.0, scale=0.4, size=2000, random_state=4) + 0.06]
    fit = fit_weibull(sample)
    reference = fit_weibull(np.where(sample > 0, sample, 0.025))
    assert fit.shape == pytest.approx(reference.shape, rel=1e-12)
    assert fit.scale == pytest.approx(reference.scale, rel=1e-12)


def _two_parameter_mle(sample: np.ndarray) -> tuple[float, float]:
    """(shape, scale): the root k of sum x^k ln x / sum x^k - 1/k - mean(ln x) = 0, and
    (mean x^k)^(1/k)."""
    u = sample / sample.max()
    log_u = np.log(u)

    def shape_equation(k):
        uk = u**k
        return (uk * log_u).sum() / uk.sum() - 1 / k - log_u.mean()

    k = optimize.brentq(shape_equation, 0.02, 1e4, xtol=1e-14)
    return k, sample.max() * np.mean(u**k) ** (1 / k)


def test_up_to_max_fit_values_distinct_values_are_fitted_exactly():
    """4096 distinct levels with uneven counts: the fit is the MLE of every value (no
    subsampling)."""
    rng = np.random.default_rng(5)
    levels = stats.weibull_min.rvs(2.0, scale=3.0, size=MAX_FIT_VALUES, random_state=rng)
    sample = np.repeat(levels, rng.integers(1, 40, MAX_FIT_VALUES))
    shape, scale = _two_parameter_mle(sample)
    fit = fit_weibull(sample)
    assert fit.shape == pytest.approx(shape, rel=1e-6)
    assert fit.scale == pytest.approx(scale, rel=1e-6)


def test_shape_is_held_within_its_bounds():
    """Nearly constant values (MLE shape in the thousands) get shape 200; values spread
    log-uniformly over 193 nats (MLE shape just below 0.02) get shape 0.02. Either way the
    scale is the MLE for that shape, (mean x^k)^(1/k)."""
    narrow = 1000.0 + np.linspace(0.0, 1.0, 200)
    wide = np.exp(np.linspace(-193.0, 0.0, 400))
    for sample, bound in ((narrow, 200.0), (wide, 0.02)):
        fit = fit_weibull(sample)
        assert fit.shape == bound
        u = sample / sample.max()
        assert fit.scale == pytest.approx(sample.max() * np.mean(u**bound) ** (1 / bound))


def _truncated_reference(sample: np.ndarray, limit: float) -> tuple[float, float]:
    """Right-truncated Weibull MLE with scipy's densities: maximise
    sum log pdf(x) - n log cdf(limit)."""
    def negative_loglik(params):
        k, a = np.exp(params)
        return -(stats.weibull_min.logpdf(sample, k, scale=a).sum()
                 - len(sample) * stats.weibull_min.logcdf(limit, k, scale=a))

    k0, _, a0 = stats.weibull_min.fit(sample, floc=0)
    result = optimize.minimize(negative_loglik, np.log([k0, a0]), method="BFGS", tol=1e-12)
    return tuple(np.exp(result.x))


@pytest.mark.parametrize("shape,scale,limit", [(1.7, 3.0, 3.5), (0.9, 20.0, 12.0)])
def test_truncated_fit_is_the_right_truncated_mle(shape, scale, limit):
    """Only the values below ``limit`` are seen; the fit estimates the whole distribution and
    n = len(seen) / F(limit), the size of the whole sample."""
    full = stats.weibull_min.rvs(shape, scale=scale, size=3000, random_state=6)
    seen = full[full <= limit]
    fit = fit_weibull(seen, truncated_above=limit)
    reference_shape, reference_scale = _truncated_reference(seen, limit)
    assert fit.shape == pytest.approx(reference_shape, rel=5e-6)
    assert fit.scale == pytest.approx(reference_scale, rel=5e-6)
    assert fit.location == 0.0
    cdf = stats.weibull_min.cdf(limit, fit.shape, scale=fit.scale)
    assert fit.n == round(len(seen) / cdf)
    assert fit.n == pytest.approx(len(full), rel=0.2)


def _loglik(sample: np.ndarray, fit: WeibullFit) -> float:
    return float(stats.weibull_min.logpdf(sample, fit.shape, loc=fit.location,
                                          scale=fit.scale).sum())


def test_three_parameter_fit_maximises_the_profile_likelihood():
    """No location on a grid over [0, min x), each with its 2-parameter MLE, has a higher
    log-likelihood than the fit's."""
    sample = stats.weibull_min.rvs(1.8, loc=4.0, scale=3.0, size=2000, random_state=8)
    fit = fit_weibull(sample, three_parameter=True)
    best_on_grid = -np.inf
    for mu in np.linspace(0.0, sample.min(), 60, endpoint=False):
        k, a = _two_parameter_mle(sample - mu)
        if k >= 1:
            best_on_grid = max(best_on_grid, _loglik(sample, WeibullFit(k, a, mu, 0)))
    assert _loglik(sample, fit) >= best_on_grid - 1e-3
    assert fit.location == pytest.approx(4.0, abs=0.2)


def test_three_parameter_fit_is_scale_free():
    """On a 0-1 scale and the same values x 255 (shape 1.5 < 2): the same fit, scaled."""
    sample = stats.weibull_min.rvs(1.5, loc=0.5, scale=0.3, size=3000, random_state=9)
    unit, counts = (fit_weibull(sample, three_parameter=True),
                    fit_weibull(255 * sample, three_parameter=True))
    assert unit.location == pytest.approx(0.5, abs=0.02)
    assert unit.shape == pytest.approx(1.5, rel=0.1)
    assert counts.shape == pytest.approx(unit.shape, rel=1e-9)
    assert counts.scale == pytest.approx(255 * unit.scale, rel=1e-9)
    assert counts.location == pytest.approx(255 * unit.location, rel=1e-9)


def test_three_parameter_fit_holds_the_shape_at_one_or_more():
    """Shape 0.7 with a location: the likelihood is unbounded as mu -> min x, so the location
    stops where the shape reaches 1. Shape 0.7 without a location: no location with shape >= 1
    exists; the fit is the 2-parameter one."""
    located = stats.weibull_min.rvs(0.7, loc=2.0, scale=3.0, size=3000, random_state=2)
    fit = fit_weibull(located, three_parameter=True)
    assert fit.shape == pytest.approx(1.0, abs=1e-3)
    assert 0.5 < fit.location < located.min() - 0.1
    plain = stats.weibull_min.rvs(0.7, scale=3.0, size=3000, random_state=2)
    assert fit_weibull(plain, three_parameter=True) == fit_weibull(plain)


def test_three_parameter_fit_keeps_mu_zero_when_no_location_is_better():
    """A sample cut off below its own origin (location -0.5): the profile likelihood falls from
    mu = 0, so the fit is the 2-parameter one."""
    sample = stats.weibull_min.rvs(1.5, loc=-0.5, scale=3.0, size=3000, random_state=2)
    sample = sample[sample > 0]
    assert fit_weibull(sample, three_parameter=True) == fit_weibull(sample)


def test_three_parameter_fit_of_a_near_zero_minimum_has_no_location():
    """A minimum below 1e-9 of the span leaves no room for a location: mu = 0."""
    sample = np.r_[1e-6, stats.weibull_min.rvs(2.0, loc=200.0, scale=1e4, size=500,
                                               random_state=3)]
    assert fit_weibull(sample, three_parameter=True) == fit_weibull(sample)


# --- the threshold -----------------------------------------------------------------------------

def test_threshold_defaults_are_the_papers():
    """Default: 2-parameter fit of every value, I_th = Q(0.10); the aerosol model without a low
    mode also falls back to Q(0.10), and caps I_th at 2 x the valley."""
    values = _aerosol_and_rock()
    found = intensity_threshold(values)
    assert found.branch == "whole-band fit" and found.notes == ()
    assert found.mode_edge is None and found.fit == fit_weibull(values)
    assert found.threshold == pytest.approx(weibull_quantile(found.fit, 0.10))
    rock = values[2000:]
    fallback = intensity_threshold(rock, model="aerosol")
    assert fallback.threshold == pytest.approx(weibull_quantile(fit_weibull(rock), 0.10))
    capped = intensity_threshold(values, model="aerosol", quantile=0.9999999)
    split = lowest_mode_split(values)
    assert 2 * split < weibull_quantile(capped.fit, 0.9999999) < 3 * split
    assert capped.threshold == pytest.approx(2 * split)
    assert capped.branch == "aerosol mode" and capped.notes == ()


def test_three_parameter_model_fits_a_location():
    sample = stats.weibull_min.rvs(2.0, loc=5.0, scale=3.0, size=3000, random_state=10)
    found = intensity_threshold(sample, model="weibull3", quantile=0.2)
    assert found.fit == fit_weibull(sample, three_parameter=True) and found.fit.location > 4
    assert found.threshold == pytest.approx(weibull_quantile(found.fit, 0.2))


def test_aerosol_model_fits_the_mode_below_the_valley_truncated():
    values = _aerosol_and_rock()
    split = lowest_mode_split(values)
    found = intensity_threshold(values, model="aerosol", quantile=0.5)
    assert found.mode_edge == split
    assert found.fit == fit_weibull(values[values <= split], truncated_above=split)
    assert found.fit.n > (values <= split).sum()


def test_a_constant_lowest_mode_gives_no_fit_but_reports_its_valley():
    """300 returns of exactly 1.0 below rock ~ 40: the lowest mode is found, but a constant
    sample has no Weibull fit."""
    values = np.r_[np.full(300, 1.0), np.clip(np.random.default_rng(3).normal(40, 8, 5000), 5,
                                              None)]
    found = intensity_threshold(values, model="aerosol")
    split = lowest_mode_split(values)
    assert split is not None and 1.0 < split < 10.0
    assert found.threshold is None and found.fit is None
    assert found.mode_edge == split and found.branch == "no fit"
    view, index = _ring(values)
    out = apply(view, index, IntensityConfig(model="aerosol"), {})
    assert out.keep.all() and (out.skipped,) == found.notes
    assert out.details.branch == "no fit" and out.details.mode_edge == split


# --- the stage ---------------------------------------------------------------------------------

def test_fixed_threshold_removes_what_is_strictly_darker():
    """I_th = 3 on integer intensities: 0, 1, 2 go, 3 stays."""
    values = np.tile(np.arange(10.0), 20)
    view, index = _ring(values)
    out = apply(view, index, IntensityConfig(threshold=3.0), {})
    assert np.array_equal(~out.keep, values < 3)
    assert out.details.branch == "fixed" and out.details.threshold == 3.0
    assert out.details.fit is None and out.details.dark == 60 and out.details.kept_as_dense == 0
    assert out.notes == () and out.skipped is None


@pytest.mark.parametrize("options", [
    {"quantile": 0.3},
    {"model": "weibull3", "quantile": 0.05},
    {"model": "aerosol", "quantile": 0.9999, "mode_cap": 1.2},
    {"model": "aerosol", "fallback_quantile": 0.25},
])
def test_stage_options_reach_the_threshold(options):
    """The stage's I_th is the filter's, called with the same options; the aerosol cases are
    a capped one (1.2 x the valley < Q(0.9999)) and a fallback without a low mode."""
    values = _aerosol_and_rock()
    if "fallback_quantile" in options:
        values = values[2000:]
    cfg = IntensityConfig(**options)
    view, index = _ring(values)
    out = apply(view, index, cfg, {})
    found = intensity_threshold(values, **options)
    assert out.details.threshold == found.threshold and out.details.branch == found.branch
    assert out.details.dark == (values < found.threshold).sum() == (~out.keep).sum()
    assert out.notes == found.notes
    default = intensity_threshold(values, model=cfg.model)
    assert found.threshold != pytest.approx(default.threshold)


def test_min_points_is_the_fewest_intensities_fitted():
    values = stats.weibull_min.rvs(2.0, scale=3.0, size=50, random_state=11)
    view, index = _ring(values)
    enough = apply(view, index, IntensityConfig(min_points=50), {})
    assert enough.skipped is None and enough.details.threshold is not None
    few = apply(view, index, IntensityConfig(min_points=51), {})
    assert few.keep.all() and "min_points" in few.skipped
    assert few.details.branch == "no fit" and few.details.threshold is None


def test_map_fit_gathers_the_intensities_and_the_beam_spacing():
    """A ring of 720 returns at 10 m: each neighbour 2 pi / 720 rad away. A bound shorter than
    that spacing leaves no ratio, and the beam spacing falls back to 0.2 deg."""
    values = _aerosol_and_rock()[::20]
    view, index = _ring(values[:720])
    sample = np.arange(0, 720, 3)
    cfg = IntensityConfig(confirm_density=True, min_points=50)
    part = STAGE.fit.gather(view, index, sample, cfg, 1.0)
    assert np.array_equal(part[0], values[:720][sample])
    assert np.array_equal(part[1], azimuth_ratios(view.positions, view.ranges_xy_m, sample))
    assert part[1] == pytest.approx(np.full(len(sample), 2 * np.pi / 720), rel=1e-3)
    fitted = STAGE.fit.combine([part, part], cfg)
    expected = intensity_threshold(np.r_[part[0], part[0]]).threshold
    assert fitted["threshold"] == expected
    assert fitted["beam_spacing_rad"] == pytest.approx(2 * np.pi / 720, rel=1e-3)
    too_short = STAGE.fit.gather(view, index, sample, cfg, 0.05)
    assert len(too_short[1]) == 0
    assert STAGE.fit.combine([too_short], cfg)["beam_spacing_rad"] == np.deg2rad(0.2)
    plain = dataclasses.replace(cfg, confirm_density=False)
    assert STAGE.fit.combine([STAGE.fit.gather(view, index, sample, plain, 1.0)], plain) == \
        {"threshold": expected}


def test_map_fit_without_enough_intensities_fixes_nothing():
    cfg = IntensityConfig(min_points=50)
    confirming = dataclasses.replace(cfg, confirm_density=True)
    assert STAGE.fit.combine([], cfg) == {}
    assert STAGE.fit.combine([], confirming) == {"beam_spacing_rad": np.deg2rad(0.2)}
    values = stats.weibull_min.rvs(2.0, scale=3.0, size=50, random_state=12)
    part = (values, np.full(50, 0.01))
    assert STAGE.fit.combine([part], cfg) == {"threshold": intensity_threshold(values).threshold}
    assert STAGE.fit.combine([(values[:49], part[1])], cfg) == {}
    assert STAGE.fit.combine([(np.full(60, 7.0), part[1])], cfg) == {}


def test_reach_is_the_density_balls_at_the_bands_far_end():
    """passes x radius scale x beam spacing x the band's largest range (the close band ends
    at r_min = 8 m); 0 without the density confirmation."""
    reach = Reach(max_range_m=30.0, beam_spacing_rad=0.004, r_min_m=8.0)
    cfg = IntensityConfig(confirm_density=True, confirm_passes=2, confirm_radius_scale=3.0)
    assert STAGE.reach(cfg, reach) == pytest.approx(2 * 3.0 * 0.004 * 8.0)
    fixed = dataclasses.replace(cfg, beam_spacing_rad=0.01)
    assert STAGE.reach(fixed, reach) == pytest.approx(2 * 3.0 * 0.01 * 8.0)
    assert STAGE.reach(dataclasses.replace(cfg, confirm_density=False), reach) == 0.0
