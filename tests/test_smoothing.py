"""Savitzky-Golay range smoothing (Stage 4), ring recovery, and the SG and 2D-ROR stages."""

from __future__ import annotations

import dataclasses
import inspect
import warnings

import numpy as np
import pytest
from scipy.signal import savgol_filter

from smokeclean.errors import ConfigError
from smokeclean.filters.radius import ror_keep
from smokeclean.filters.range import spherical
from smokeclean.filters.smoothing import (
    _residuals,
    optimal_window,
    rings_from_elevation,
    savgol_outliers,
    scan_line_order,
)
from smokeclean.stages import ScanView, ror2d, savgol
from smokeclean.stages.intensity import IntensityDetails

from conftest import scan_view

BANDS = {"band_edges_m": [4.0, 20.0], "polyorder": [2, 2, 2]}


def _rings_scan(ranges: np.ndarray, beams: int, intensity: np.ndarray | None = None,
                ring_field: str | None = "ring") -> tuple[ScanView, np.ndarray]:
    """``ranges`` of ``beams`` rings (ring-major, equal columns) at elevations 2 deg apart."""
    columns = len(ranges) // beams
    azimuth = np.tile(np.linspace(-np.pi, np.pi, columns, endpoint=False), beams)
    elevation = np.repeat(np.deg2rad(2.0 * np.arange(beams) - 1.0), columns)
    positions = ranges[:, None] * np.column_stack([np.cos(elevation) * np.cos(azimuth),
                                                   np.cos(elevation) * np.sin(azimuth),
                                                   np.sin(elevation)])
    fields = {"intensity": np.full(len(ranges), 40.0) if intensity is None else intensity}
    if ring_field:
        fields[ring_field] = np.repeat(np.arange(beams), columns).astype(np.uint16)
    return scan_view(positions, **fields)


def _wavy_rings(beams=2, columns=720, seed=0) -> np.ndarray:
    """Ranges of rings around a wavy wall, 8 +- 2 m, with 1 cm noise (all in the middle band)."""
    azimuth = np.tile(np.linspace(-np.pi, np.pi, columns, endpoint=False), beams)
    return 8 + 2 * np.sin(2 * azimuth) + np.random.default_rng(seed).normal(0, 0.01, len(azimuth))


# --- ring recovery --------------------------------------------------------------------------------

def test_rings_from_elevation_separates_beams_a_third_of_a_degree_apart():
    """Beams 0.33 deg apart (a 64-beam sensor): the gaps exceed the 0.08 deg floor."""
    elevation = np.repeat(np.deg2rad(0.33 * np.arange(8)), 100)
    jitter = np.random.default_rng(0).normal(0, np.deg2rad(0.002), len(elevation))
    rings = rings_from_elevation(np.pi / 2 - (elevation + jitter))
    np.testing.assert_array_equal(rings, np.repeat(np.arange(8), 100))
    assert rings.dtype == np.int64
    assert rings_from_elevation(np.zeros(0)).dtype == np.int64


def test_rings_from_elevation_scales_the_gap_with_the_spread_of_a_beam():
    """Beams whose points spread 0.1 deg apart: a gap counts above 5 x 0.1 = 0.5 deg (not the
    0.08 deg floor). Beam A 0..0.4 deg, B 0.95..1.35 (gap 0.55), C 3..3.4 (gap 1.65)."""
    spread = 0.1 * np.arange(5)
    elevation = np.deg2rad(np.concatenate([spread, 0.95 + spread, 3.0 + spread]))
    rings = rings_from_elevation(np.pi / 2 - elevation[::-1])
    np.testing.assert_array_equal(rings, np.repeat([2, 1, 0], 5))


def test_rings_from_elevation_keeps_beams_at_exactly_repeated_elevations_apart():
    """A cloud built from exact beam directions (float64, no jitter): most gaps are 0 and the
    others are the beam spacing; each beam is still a ring."""
    elevation = np.deg2rad(np.linspace(-15, 15, 16))
    azimuth = np.linspace(-np.pi, np.pi, 200, endpoint=False)
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    positions = 10.0 * np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)],
                                -1).reshape(-1, 3)
    _, inclination, _ = spherical(positions)
    np.testing.assert_array_equal(rings_from_elevation(inclination), np.repeat(np.arange(16), 200))
    two = rings_from_elevation(np.pi / 2 - np.deg2rad(np.repeat([-1.0, 1.0], 50)))
    np.testing.assert_array_equal(two, np.repeat([0, 1], 50))


def test_rings_from_elevation_of_one_point_or_one_elevation_is_ring_0_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert rings_from_elevation(np.array([1.2])).tolist() == [0]
        assert rings_from_elevation(np.full(5, 1.2)).tolist() == [0] * 5


# --- w_opt (Eq. 8) --------------------------------------------------------------------------------

def _noise_only_window(signal: np.ndarray, n: int) -> float:
    """Eq. 8 when the curvature term nu is below the noise (nu at its floor 1e-12): sigma^2 from
    the MAD of the second differences, var(D^2 eps) = 6 sigma^2."""
    from math import factorial

    d2 = np.diff(signal, 2)
    sigma2 = (1.4826 * np.median(np.abs(d2 - np.median(d2)))) ** 2 / 6
    constant = 2 * (n + 2) * factorial(2 * n + 3) ** 2 / factorial(n + 1) ** 2
    return (constant * sigma2 / 1e-12) ** (1 / (2 * n + 5))


def test_optimal_window_of_order_0_narrows_to_the_smallest_on_a_strong_curvature():
    """n = 0: nu is the median of the squared second differences less their noise part 6 sigma^2.
    On a parabola c x^2 / 2 (second difference c) with 1 cm noise: c = 0.01 is below the noise
    (nu at its floor, w from sigma^2 alone, 144 sigma^2 / 1e-12 to the 1/5); c = 0.03 or 0.05
    gives nu > 0 and w_opt = (144 sigma^2 / nu)^(1/5) < 3, so the smallest window, 3."""
    x = np.arange(400.0)
    noise = np.random.default_rng(0).normal(0, 0.01, len(x))
    flat = 10 + noise
    wide = int(np.floor(_noise_only_window(flat, 0)))
    wide = wide if wide % 2 else wide - 1
    assert 31 < wide < 201
    assert optimal_window([flat], 0, 201) == wide
    assert optimal_window([flat + 0.01 * x ** 2 / 2], 0, 201) == wide
    for c in (0.03, 0.05):
        assert optimal_window([flat + c * x ** 2 / 2], 0, 201) == 3


def test_optimal_window_is_odd_and_within_max_window_from_either_side():
    """Pure noise: w_opt far above the bound, so w is the bound made odd (downwards)."""
    noise = np.random.default_rng(3).normal(0, 0.05, 300)
    assert [optimal_window([noise], 2, m) for m in (6, 7, 10, 11, 31)] == [5, 7, 9, 11, 31]
    assert [optimal_window([noise], 1, m) for m in (4, 5)] == [3, 5]
    # an even bound below the smallest window (5 for n = 2, 9 for n = 6) gives way to it
    assert [optimal_window([noise], 2, 4), optimal_window([noise], 6, 8)] == [5, 9]


def test_optimal_window_is_never_below_the_smallest_valid_window():
    """An odd max_window below the smallest window gives way to it too, so the SG filter stays
    defined (window > order: sg.polyorder 6 with sg.max_window 5 must not fail) and an order 2
    fit is not the identity (w = 3)."""
    noise = np.random.default_rng(3).normal(0, 0.05, 300)
    assert [optimal_window([noise], 2, m) for m in (3, 4, 5)] == [5, 5, 5]
    assert [optimal_window([noise], 6, m) for m in (3, 5, 7, 9)] == [9, 9, 9, 9]
    ranges = _wavy_rings()
    ranges[100] -= 0.5
    rings = np.repeat([0, 1], 720)
    azimuth = np.tile(np.linspace(-np.pi, np.pi, 720, endpoint=False), 2)
    outliers, windows = savgol_outliers(ranges, rings, azimuth, band_edges_m=[4.0, 20.0],
                                        polyorder=[6, 6, 6], window=[0, 0, 0], max_window=5)
    assert windows == [9, 9, 9] and outliers[100]


def test_optimal_window_uses_scan_line_pieces_longer_than_n_plus_4():
    """A piece of n + 4 samples is ignored (smallest window); one of n + 5 counts (noise only:
    nu at its floor, so w is the bound)."""
    noise = np.random.default_rng(0).normal(0, 0.05, 20)
    for n in (1, 2):
        smallest = n + 2 if (n + 2) % 2 else n + 3
        assert optimal_window([noise[:n + 4]], n, 201) == smallest
        assert optimal_window([noise[:n + 5]], n, 201) > smallest
        assert optimal_window([noise[:n + 4], noise[:n + 5]], n, 201) > smallest


# --- residuals and outliers -----------------------------------------------------------------------

def _reference_residuals(signal, starts, band, polyorder, windows):
    """Each line on its own through scipy's savgol_filter with the (w, n) of each point's band;
    0 within w // 2 of either end of the line (and on lines shorter than w)."""
    expected = np.zeros(len(signal))
    for lo, hi in zip(starts[:-1], starts[1:]):
        for b, (n, w) in enumerate(zip(polyorder, windows)):
            if hi - lo < w:
                continue
            fit = savgol_filter(signal[lo:hi], w, n)
            for i in range(lo + w // 2, hi - w // 2):
                if band[i] == b:
                    expected[i] = signal[i] - fit[i - lo]
    return expected


def test_residuals_are_the_sg_fit_of_each_points_own_band_along_its_own_line():
    """Three lines (40, 25 and 60 points) crossing the 4 m band edge; band 0 fits (w, n) = (5, 1),
    band 1 (9, 3). A line of exactly 9 points has one tested point, its middle one."""
    rng = np.random.default_rng(2)
    lengths = [40, 25, 60]
    rings = np.repeat(np.arange(3), lengths)
    azimuth = np.concatenate([np.linspace(-3, 3, k) for k in lengths])
    ranges = 4 + 1.5 * np.sin(3 * azimuth + rings) + rng.normal(0, 0.05, len(rings))
    order, starts = scan_line_order(rings, azimuth)
    signal = ranges[order]
    band = np.searchsorted([4.0], signal, side="right")
    assert 0 < band.sum() < len(band)
    residual = _residuals(signal, starts, band, [1, 3], [5, 9])
    expected = _reference_residuals(signal, starts, band, [1, 3], [5, 9])
    assert np.count_nonzero(expected) > 80
    np.testing.assert_allclose(residual, expected, atol=1e-12)

    nine = 8 + np.array([0.0, 0.1, -0.1, 0.2, 0.5, 0.0, -0.2, 0.1, 0.0])
    residual = _residuals(nine, np.array([0, 9]), np.zeros(9, int), [3], [9])
    assert np.flatnonzero(residual).tolist() == [4]
    assert residual[4] == pytest.approx(nine[4] - savgol_filter(nine, 9, 3)[4])


def test_savgol_outliers_of_no_points_and_of_one_point():
    outliers, windows = savgol_outliers(np.zeros(0), np.zeros(0, int), np.zeros(0), **BANDS,
                                        window=[0, 0, 0])
    assert outliers.dtype == bool and outliers.shape == (0,) and windows == []
    outliers, _ = savgol_outliers(np.array([8.0]), np.zeros(1, int), np.zeros(1), **BANDS,
                                  window=[0, 0, 0])
    assert outliers.dtype == bool and outliers.tolist() == [False]


def test_savgol_outliers_defaults_are_the_sg_stage_defaults():
    parameters = inspect.signature(savgol_outliers).parameters
    cfg = savgol.SavgolConfig()
    for name in ("max_window", "outlier_sigma", "min_residual_m", "isolated_only"):
        assert parameters[name].default == getattr(cfg, name), name


def test_sg_windows_come_from_each_bands_own_points_on_every_scan_line():
    """Three rings of a flat wall at 8 m (band 1) and, on a stretch of each, 25 m (band 2); the
    noise differs per ring (1, 30, 2 mm at 8 m; 20, 5, 2 mm at 25 m). No point is in band 0."""
    rng = np.random.default_rng(4)
    columns = 360
    rings = np.repeat(np.arange(3), columns)
    azimuth = np.tile(np.linspace(-np.pi, np.pi, columns, endpoint=False), 3)
    far = np.tile(np.arange(columns) >= 240, 3)
    noise = np.where(far, np.repeat([0.02, 0.005, 0.002], columns),
                     np.repeat([0.001, 0.03, 0.002], columns))
    ranges = np.where(far, 25.0, 8.0) + rng.normal(0, 1, len(rings)) * noise
    order = rng.permutation(len(rings))
    _, windows = savgol_outliers(ranges[order], rings[order], azimuth[order], **BANDS,
                                 window=[0, 0, 0], max_window=201)
    expected = [5] + [optimal_window([ranges[(rings == r) & (far == f)] for r in range(3)], 2, 201)
                      for f in (False, True)]
    assert windows == expected
    assert optimal_window([ranges[(rings == 0) & ~far]], 2, 201) != expected[1]  # lines differ
    _, bounded = savgol_outliers(ranges, rings, azimuth, **BANDS, window=[0, 0, 0], max_window=7)
    assert min(expected[1:]) > 7 and bounded == [5, 7, 7]
    _, given = savgol_outliers(ranges, rings, azimuth, **BANDS, window=[7, 9, 0], max_window=7)
    assert given == [7, 9, 7]


def test_sg_bound_of_each_band_comes_from_its_own_residuals():
    """Ring 0 at 3 m (band 0) with 5 cm noise, ring 1 at 8 m (band 1) with 5 mm noise and a
    10 cm spike: band 1's bound is the 5 cm floor, band 0's about 4 x 5 cm."""
    rng = np.random.default_rng(6)
    columns = 360
    rings = np.repeat([0, 1], columns)
    azimuth = np.tile(np.linspace(-np.pi, np.pi, columns, endpoint=False), 2)
    ranges = np.repeat([3.0, 8.0], columns) + rng.normal(0, 1, 2 * columns) * \
        np.repeat([0.05, 0.005], columns)
    spike = columns + 100
    ranges[spike] -= 0.1
    outliers, _ = savgol_outliers(ranges, rings, azimuth, **BANDS, window=[11, 11, 11])
    assert np.flatnonzero(outliers).tolist() == [spike]


def test_sg_tests_a_band_of_only_three_points():
    """A line of three points at 3, 2 and 3 m (band 0, w = 3, n = 1): the middle one departs by
    2 / 3 m from the line through its neighbours' mean; with three residuals 0, -2/3, 0 the MAD
    is 0, so the bound is the 5 cm floor."""
    rng = np.random.default_rng(7)
    ranges = np.r_[10 + rng.normal(0, 0.01, 100), 3.0, 2.0, 3.0]
    rings = np.repeat([0, 1], [100, 3])
    azimuth = np.r_[np.linspace(-3, 3, 100), -1.0, 0.0, 1.0]
    outliers, _ = savgol_outliers(ranges, rings, azimuth, band_edges_m=[4.0, 20.0],
                                  polyorder=[1, 2, 2], window=[3, 11, 11])
    assert np.flatnonzero(outliers).tolist() == [101]


def test_sg_noise_bound_is_1_4826_mad_of_the_residuals_around_their_median():
    """w = 5, n = 1: the fit at a point is the mean of its five samples.
    A range alternating 10 +- 1 cm has residuals +-8 mm, median 0, MAD 8 mm: the bound is
    4 x 1.4826 x 8 mm = 4.7 cm (no floor), so an 8 cm dip (residual 6.4 +- 0.8 cm) is out.
    A parabola 0.01 i^2 has every residual -2 cm (its median), MAD 0: the bound is the 5 cm
    floor, so a 15 cm dip (residual -14 cm) is out."""
    i = np.arange(101)
    one_band = {"band_edges_m": [100.0], "polyorder": [1, 1], "window": [5, 5]}
    alternating = 10 + 0.01 * (-1.0) ** i
    alternating[50] -= 0.08
    outliers, _ = savgol_outliers(alternating, np.zeros(101, int), i / 101, **one_band,
                                  min_residual_m=0.0)
    assert np.flatnonzero(outliers).tolist() == [50]
    parabola = 10 + 0.01 * (i[:41] - 20.0) ** 2
    parabola[25] -= 0.15
    outliers, _ = savgol_outliers(parabola, np.zeros(41, int), i[:41] / 41, **one_band)
    assert np.flatnonzero(outliers).tolist() == [25]


def test_sg_spike_only_mode_keeps_a_depth_edge_next_to_a_line_end():
    """w = 3, n = 1: the last two points of a line stand 3 m behind the others. The second to
    last departs by 1 m from the mean of its window, but its next neighbour is at its range,
    so it is an edge, not a spike; in the middle of the line a lone point 3 m back is one."""
    ranges = np.full(40, 10.0)
    ranges[-2:] += 3.0
    ranges[20] += 3.0
    azimuth = np.linspace(-1, 1, 40)
    line = {"band_edges_m": [4.0, 20.0], "polyorder": [1, 1, 1], "window": [3, 3, 3]}
    outliers, _ = savgol_outliers(ranges, np.zeros(40, int), azimuth, **line, isolated_only=True)
    assert np.flatnonzero(outliers).tolist() == [20]
    everything, _ = savgol_outliers(ranges, np.zeros(40, int), azimuth, **line)
    assert {20, 37, 38} <= set(np.flatnonzero(everything))


# --- the SG stage ---------------------------------------------------------------------------------

def _sg_test_scan() -> tuple[ScanView, np.ndarray]:
    """Two rings of a wavy wall with dips of 6, 12, 30 and 100 cm and a 2 m step (a depth edge)
    over 40 columns of ring 1."""
    ranges = _wavy_rings()
    for column, dip in zip((100, 200, 300, 400), (0.06, 0.12, 0.3, 1.0)):
        ranges[column] -= dip
    ranges[720 + 500:720 + 540] += 2.0
    return _rings_scan(ranges, beams=2)


@pytest.mark.parametrize("option, value", [("max_window", 9), ("outlier_sigma", 40.0),
                                           ("min_residual_m", 0.2), ("isolated_only", True),
                                           ("window", [0, 13, 0]), ("polyorder", [2, 4, 2]),
                                           ("band_edges_m", [4.0, 9.0])])
def test_sg_stage_options_reach_the_filter(option, value):
    scan, index = _sg_test_scan()
    cfg = dataclasses.replace(savgol.SavgolConfig(), **{option: value})
    out = savgol.apply(scan, index, cfg, {})
    rings = scan.cloud.column("ring").astype(np.int64)
    outliers, windows = savgol_outliers(
        scan.ranges_m, rings, scan.azimuth_rad, band_edges_m=cfg.band_edges_m,
        polyorder=cfg.polyorder, window=cfg.window, max_window=cfg.max_window,
        outlier_sigma=cfg.outlier_sigma, min_residual_m=cfg.min_residual_m,
        isolated_only=cfg.isolated_only)
    np.testing.assert_array_equal(out.keep, ~outliers)
    assert out.details.windows == tuple(windows)
    default = savgol.apply(scan, index, savgol.SavgolConfig(), {})
    assert not np.array_equal(out.keep, default.keep) or out.details != default.details


def test_sg_stage_reports_its_windows_and_where_the_rings_came_from():
    scan, index = _sg_test_scan()
    out = savgol.apply(scan, index, savgol.SavgolConfig(window=[0, 11, 0]), {})
    assert out.details.rings_from == "field 'ring'"
    assert out.details.windows[1] == 11 and len(out.details.windows) == 3
    assert {200, 300, 400} <= set(np.flatnonzero(~out.keep))

    beam, _ = _rings_scan(scan.ranges_m, beams=2, ring_field="beam")
    by_beam = savgol.apply(beam, index, savgol.SavgolConfig(ring_field="beam"), {})
    assert by_beam.details.rings_from == "field 'beam'"
    np.testing.assert_array_equal(by_beam.keep, savgol.apply(scan, index, savgol.SavgolConfig(),
                                                             {}).keep)
    without, _ = _rings_scan(scan.ranges_m, beams=2, ring_field=None)
    clustered = savgol.apply(without, index, savgol.SavgolConfig(), {})
    assert clustered.details.rings_from == "elevation clustering"
    np.testing.assert_array_equal(clustered.keep, by_beam.keep)  # the same two rings
    assert savgol.apply(beam, index, savgol.SavgolConfig(), {}).details.rings_from == \
        "elevation clustering"


def test_sg_dark_only_removes_outliers_darker_than_i_th_only():
    """I_th = 5: the dip at column 100 is dark (2) and goes; the one at 200 sits exactly at I_th,
    which is not darker, and stays; so does a dark point on the smooth wall."""
    intensity = np.full(1440, 40.0)
    intensity[[100, 200, 600]] = [2.0, 5.0, 2.0]
    ranges = _wavy_rings()
    ranges[[100, 200]] -= 0.5
    scan, index = _rings_scan(ranges, beams=2, intensity=intensity)
    cfg = savgol.SavgolConfig(dark_only=True)
    earlier = {"intensity": IntensityDetails("fixed", threshold=5.0)}
    assert np.flatnonzero(~savgol.apply(scan, index, cfg, earlier).keep).tolist() == [100]
    assert set(np.flatnonzero(~savgol.apply(scan, index, savgol.SavgolConfig(), {}).keep)) == \
        {100, 200}


@pytest.mark.parametrize("changes, message", [
    ({"band_edges_m": [20.0, 4.0]}, r"sg.band_edges_m must be increasing; got \[20.0, 4.0\]"),
    ({"window": [0, 10, 0]}, r"sg.window\[1\] must be odd and larger than sg.polyorder\[1\] = 2; "
                             r"got 10"),
    ({"window": [4, 0, 0]}, r"sg.window\[0\] must be odd"),
    ({"window": [3, 0, 0], "polyorder": [3, 2, 2]}, r"sg.window\[0\] must be odd and larger than "
                                                    r"sg.polyorder\[0\] = 3; got 3")])
def test_sg_config_rejects_even_windows_and_windows_not_above_the_order(changes, message):
    with pytest.raises(ConfigError, match=message):
        savgol.SavgolConfig(**changes)


def test_sg_config_accepts_odd_windows_above_the_order():
    cfg = savgol.SavgolConfig(window=[9, 15, 3], polyorder=[2, 6, 2])
    assert cfg.window == [9, 15, 3]
    assert savgol.SavgolConfig(window=[5, 0, 201], polyorder=[4, 6, 0]).window[2] == 201


# --- the 2D ROR stage -----------------------------------------------------------------------------

def test_ror2d_stage_counts_neighbours_in_the_xy_plane_with_its_radius():
    """A 5 cm pole sampled every 10 cm in height at 12 m over a sparse floor: in the XY plane
    every pole point has the 19 others at distance 0; in 3D only two within 15 cm."""
    z = np.arange(0, 2.0, 0.1)
    pole = np.c_[np.full(len(z), 12.0), np.zeros(len(z)), z]
    ground = np.c_[np.random.default_rng(0).uniform(5, 25, (400, 2)), np.zeros(400)]
    scan, index = scan_view(np.vstack([pole, ground]))
    out = ror2d.apply(scan, index, ror2d.Ror2dConfig(), {})
    assert out.keep[:len(z)].all()
    np.testing.assert_array_equal(out.keep, ror_keep(scan.positions[:, :2], radius_m=0.15,
                                                     min_neighbors=6))
    wide = ror2d.apply(scan, index, ror2d.Ror2dConfig(radius_m=2.0, min_neighbors=12), {})
    expected = ror_keep(scan.positions[:, :2], radius_m=2.0, min_neighbors=12)
    np.testing.assert_array_equal(wide.keep, expected)
    assert 0 < expected[len(z):].sum() < 400
