"""The aerosol stage's range rules, floor by range, no-mode gate and seen-through test: known
answers on crafted clouds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import smokeclean
from smokeclean.analysis.metrics import count
from smokeclean.cloud import Cloud
from smokeclean.filters.aerosol import (
    aerosol_seeds,
    direction_tree,
    floor_by_range,
    in_front,
    isolation_reach_m,
    local_extent,
    local_thickness,
    nearest_others,
    range_coherent,
    resolve_seeds,
    seen_through,
    surface_floor_m,
    volume_ratio,
)
from smokeclean.filters.intensity_gate import (
    intensity_gate,
    photon_signal,
    range_compensated,
    range_falloff,
    reference_intensity,
)
from smokeclean.filters.neighbors import kdtree
from smokeclean.filters.radius import azimuth_resolution_rad
from smokeclean.stages.aerosol import STAGE, AerosolConfig, apply
from smokeclean.stages.base import ScanView

from conftest import box_tunnel_scan, scan_view

# --- the surfaces' reference and the photon signal's fall-off -------------------------------


def test_reference_is_the_surfaces_median_even_when_aerosol_is_most_of_the_scan():
    rng = np.random.default_rng(0)
    dust_r, dust_i = rng.uniform(0.3, 0.8, 6900), rng.uniform(0, 4, 6900)  # 69 % of the scan
    wall_r, wall_i = rng.uniform(2, 20, 3100), rng.normal(25, 3, 3100)
    ranges, values = np.r_[dust_r, wall_r], np.r_[dust_i, wall_i]
    assert np.median(values) < 4  # the cloud's median is the dust's
    reference = reference_intensity(values, ranges)  # within the walls' intensities
    assert np.percentile(wall_i, 10) < reference <= np.median(wall_i)


def test_a_scans_reference_reaches_the_farthest_quarter_when_dust_fills_the_farther_half():
    """Dust is 80 % of the scan, within 0.8 m: 60 % of the farther half (its median is the
    dust's) and 20 % of the farthest quarter (a wall's). The scan's reference with share 0.25
    is the larger of the two; with 0.5, the farther half's; without dust both are the wall's."""
    from smokeclean.stages.aerosol import _reference

    dust_r, dust_i = np.linspace(0.3, 0.8, 800), np.full(800, 2.0)
    wall_r, wall_i = np.linspace(2, 20, 200), np.full(200, 40.0)
    ranges, values = np.r_[dust_r, wall_r], np.r_[dust_i, wall_i]
    assert reference_intensity(values, ranges) == 2.0
    assert reference_intensity(values, ranges, 0.25) == 40.0
    assert _reference(values, ranges, 0.25) == 40.0 and _reference(values, ranges) == 2.0
    far_dark = np.r_[np.full(150, 40.0), np.full(50, 10.0)]  # the farthest quarter darker:
    assert _reference(far_dark, wall_r, 0.25) == 25.0  # the farther half's median (40 and 10)
    assert _reference(np.zeros(0), np.zeros(0), 0.25) == 0.0


def test_falloff_of_a_photon_signal_is_minus_two_and_of_reflectivity_zero():
    rng = np.random.default_rng(1)
    ranges = np.exp(rng.uniform(0, np.log(50), 20000))  # dense near the sensor, as in a scan
    reflectivity = rng.uniform(0.1, 0.3, len(ranges))
    assert range_falloff(5e4 * reflectivity / ranges**2, ranges) == pytest.approx(-2, abs=0.1)
    assert range_falloff(100 * reflectivity, ranges) == pytest.approx(0, abs=0.1)
    assert photon_signal(5e4 * reflectivity / ranges**2, ranges)
    assert not photon_signal(100 * reflectivity, ranges)
    compensated = range_compensated(5e4 * reflectivity / ranges**2, ranges)
    np.testing.assert_allclose(compensated, 5e4 * reflectivity)  # I r^2 ~ reflectivity


def test_falloff_over_a_short_range_span_is_not_measured():
    """Over 20-30 m (a span of 1.5) dark and bright patches mimic any slope: 0, no
    compensation, however steep the fall."""
    rng = np.random.default_rng(2)
    ranges = rng.uniform(20, 30, 5000)
    values = 1e4 / ranges**4
    assert range_falloff(values, ranges) == 0.0
    assert not photon_signal(values, ranges)


def test_near_aerosol_of_a_photon_signal_ranks_dark_after_compensation():
    """Dust at 1 m with reflectivity 0.03 outshines a wall at 4 m with 0.2 in photons; in
    I r^2 it is the darker of the two."""
    dust = 5e4 * 0.03 / 1.0**2
    wall = 5e4 * 0.2 / 4.0**2
    assert dust > wall
    ranges = np.array([1.0, 4.0])
    compensated = range_compensated(np.array([dust, wall]), ranges)
    assert compensated[0] < compensated[1]


def test_gate_without_a_low_mode_falls_back_to_half_the_reference():
    rng = np.random.default_rng(3)
    surfaces = rng.lognormal(np.log(40), 0.3, 20000)  # one mode
    gate = intensity_gate(surfaces, reference=50.0, no_mode="reference")
    assert gate.branch == "reference" and gate.threshold == pytest.approx(25.0)
    assert "no separate low-intensity mode" in gate.notes
    paper = intensity_gate(surfaces, reference=50.0, no_mode="paper")
    assert paper.branch == "paper" and paper.threshold < gate.threshold
    counts = intensity_gate(np.round(surfaces), reference=50.0, no_mode="reference")
    assert counts.threshold == 25.5  # on integers: the upper edge of the last dark level


def test_gate_reference_sets_the_cap():
    rng = np.random.default_rng(4)
    values = np.r_[rng.weibull(2.0, 3000) * 2.0, rng.normal(40, 5, 20000)]
    assert intensity_gate(values, max_ratio=0.01, reference=100.0).threshold == \
        pytest.approx(1.0)  # not 0.01 x the median (0.4)


# --- the surface floor by range ------------------------------------------------------------


def test_floor_by_range_interpolates_and_scales_with_range_below_the_first_knot():
    sample_r = np.repeat([2.0, 4.0, 8.0], 100)
    sample_floor = np.repeat([0.010, 0.015, 0.025], 100)
    floor = floor_by_range(np.array([1.0, 2.0, 3.0, 6.0, 8.0, 20.0]), sample_r, sample_floor,
                           bins=3)
    np.testing.assert_allclose(floor, [0.005, 0.010, 0.0125, 0.020, 0.025, 0.025])


# --- surfaces seen through aerosol ---------------------------------------------------------


def _wall_behind_smoke():
    """A wall 5 m ahead on a 0.5 degree grid of directions; a cloud of returns at 2 m in front
    of its left half (azimuth > 0) takes every other beam there (the rest reach the wall)."""
    az, el = np.meshgrid(np.deg2rad(np.arange(-10, 10, 0.5)), np.deg2rad(np.arange(-5, 5, 0.5)))
    d = np.c_[np.cos(el.ravel()) * np.cos(az.ravel()), np.cos(el.ravel()) * np.sin(az.ravel()),
              np.sin(el.ravel())]
    ranges = np.full(len(d), 5.0)
    left = az.ravel() > 0
    checker = ((np.rint(np.rad2deg(az.ravel()) * 2) + np.rint(np.rad2deg(el.ravel()) * 2))
               % 2).astype(bool)
    smoke = left & checker
    ranges[smoke] = 2.0
    return d * ranges[:, None], ranges, smoke, left


def test_a_wall_seen_through_smoke_is_a_surface_and_the_smoke_is_not():
    points, ranges, smoke, left = _wall_behind_smoke()
    everything = np.arange(len(points))
    behind = seen_through(points, ranges, everything, k=8)
    assert behind[left & ~smoke].all()  # the wall behind the smoke: the farthest, smoke in front
    assert not behind[smoke].any()  # the smoke has the wall behind it
    open_wall = np.arctan2(points[:, 1], points[:, 0]) < np.deg2rad(-2)
    assert not behind[open_wall].any()  # nothing in front of it


def test_a_dense_front_filling_the_view_is_not_seen_through():
    points, ranges, _, _ = _wall_behind_smoke()
    front = points / ranges[:, None] * 1.5  # the whole view returns from 1.5 m
    assert not seen_through(front, np.full(len(front), 1.5), np.arange(len(front)), k=8).any()


# --- the stage on crafted scans -------------------------------------------------------------


def _photon_tunnel(seed: int = 0) -> Cloud:
    """The box tunnel with a ball of smoke 1 m ahead, its intensities turned into a photon
    signal: I = 5e4 rho / r^2 with rho 0.2 (walls, the crafted 40 counts) and 0.01 (the smoke's
    counts of 2). The smoke (about 500 photons at 1 m) outshines the walls beyond 4.5 m."""
    cloud = box_tunnel_scan(seed=seed, smoke_center=(1.0, 0.0, 0.2), smoke_radius_m=0.4)
    r = np.linalg.norm(cloud.positions, axis=1)
    photons = 5e4 * (cloud.fields["intensity"] / 200.0) / r**2
    fields = {n: v for n, v in cloud.fields.items() if n not in ("x", "y", "z", "intensity")}
    return Cloud.from_arrays(cloud.positions.astype(np.float32),
                             intensity=photons.astype(np.float32), **fields)


def test_default_finds_the_smoke_of_a_photon_signal_only_when_it_compensates():
    cloud = _photon_tunnel()
    labels = cloud.fields["label"]
    found = smokeclean.clean(cloud, preset="default")
    details = found.report("aerosol").details
    assert details.range_compensated and "range-compensated: I r^2" in details.notes
    counts = count(labels, found.smoke_mask, cloud.positions)
    assert counts.f1 > 0.9 and counts.env_kept > 0.999
    raw = smokeclean.clean(cloud, preset="default", aerosol_range_compensation="off")
    assert count(labels, raw.smoke_mask, cloud.positions).f1 < 0.5


def test_default_leaves_a_clean_photon_signal_scan_alone():
    cloud = box_tunnel_scan(smoke_points=0)
    r = np.linalg.norm(cloud.positions, axis=1)
    photons = (5e4 * (cloud.fields["intensity"] / 200.0) / r**2).astype(np.float32)
    clean = Cloud.from_arrays(cloud.positions.astype(np.float32), intensity=photons)
    result = smokeclean.clean(clean, preset="default")
    assert result.smoke_mask.sum() == 0


def test_a_return_in_front_of_the_wall_the_beams_beside_it_reach_floats():
    points, ranges, smoke, left = _wall_behind_smoke()
    everything = np.arange(len(points))
    floating = in_front(points, ranges, everything, k=8, ratio=0.5)
    assert floating[smoke].all()  # 2 m, with the wall at 5 m beside it
    assert not floating[~smoke].any()  # the wall has nothing behind it
    tree = direction_tree(points, ranges)
    np.testing.assert_array_equal(in_front(points, ranges, everything, tree=tree), floating)
    assert not in_front(points, ranges, everything, ratio=0.3).any()  # 5 m is not beyond 2/0.3


def test_gate_reports_where_the_lowest_mode_ends():
    rng = np.random.default_rng(5)
    values = np.r_[rng.weibull(2.0, 3000) * 2.0, rng.normal(40, 5, 20000)]
    gate = intensity_gate(values)
    assert gate.branch == "mode" and gate.threshold < gate.mode_edge < 20
    assert intensity_gate(rng.normal(40, 5, 20000), no_mode="reference").mode_edge is None


def test_neighbours_within_the_aerosol_mode_count_as_dark():
    """A ball of dark returns (I 1, every fourth 2.5) with I_th = 1: at 1.5 I_th the brighter
    quarter breaks nearly every context; with the mode ending at 3 every point is a seed."""
    rng = np.random.default_rng(6)
    ball = rng.normal(0, 0.15, (800, 3)) + [2.0, 0.0, 0.0]
    intensity = np.where(np.arange(800) % 4 == 0, 2.5, 1.0)
    ranges = np.linalg.norm(ball, axis=1)
    common = dict(threshold=1.0, sparse_threshold=1.0, alpha_rad=0.003, floor_m=0.001,
                  beta=1e3)  # beta: nothing is isolated, every point takes the volume test
    strict = aerosol_seeds(ball, ranges, intensity, **common)
    mode = aerosol_seeds(ball, ranges, intensity, context_min=3.0, **common)
    assert len(strict.rows) < 100
    assert set(mode.rows.tolist()) == set(np.flatnonzero(intensity <= 1.0).tolist())


def test_a_voxel_maps_dark_surface_is_not_isolated_once_the_spacing_has_a_floor():
    """A dark wall sampled every 0.1 m (a voxel map), 1 m from the trajectory, with the map's
    alpha (0.01 rad: 1 cm at 1 m): without s_min every point's nearest neighbour (0.1 m) is
    farther than beta alpha r (3 cm) and the wall is one big isolated component; with s_min =
    0.1 m it is a surface and nothing is a seed."""
    grid = np.stack(np.meshgrid(np.arange(30) * 0.1, np.arange(30) * 0.1), -1).reshape(-1, 2)
    wall = np.column_stack([np.full(len(grid), 1.0), grid[:, 0] - 1.5, grid[:, 1] - 1.5])
    ranges = np.full(len(wall), 1.0)  # to the nearest trajectory pose
    intensity = np.ones(len(wall))
    common = dict(threshold=2.0, sparse_threshold=4.0, alpha_rad=0.01, floor_m=0.005)
    assert len(aerosol_seeds(wall, ranges, intensity, **common).rows) == len(wall)
    assert len(aerosol_seeds(wall, ranges, intensity, min_spacing_m=0.1, **common).rows) == 0


def test_a_maps_spacing_floor_is_the_nearer_halfs_nearest_neighbour_distance():
    from smokeclean.stages.aerosol import _min_spacing_m

    nearest = np.r_[np.full(50, 0.1), np.full(50, 0.5), np.inf, 0.0]
    ranges = np.r_[np.linspace(0.5, 5, 50), np.linspace(5.5, 40, 50), 1.0, 1.0]
    assert _min_spacing_m(nearest, ranges) == pytest.approx(0.1)
    assert _min_spacing_m(np.full(3, np.inf), np.ones(3)) == 0.0


# --- the stage's options reach the gate and the geometry -------------------------------------


def _tunnel_view(intensity_scale: float = 1.0, **scene) -> tuple[ScanView, np.ndarray]:
    cloud = box_tunnel_scan(**scene)
    return scan_view(cloud.positions, intensity=cloud.fields["intensity"] * intensity_scale)


def test_stage_removes_what_the_geometry_finds_with_the_stages_options():
    """A fixed gate, alpha, spacing floor and surface floor and non-default tests: the stage
    removes what aerosol_seeds and resolve_seeds called with those options find, and reports
    their counts. Intensities x 0.1 (smoke 0-0.5, walls 4 +- 0.8) keep the gates below 1."""
    view, index = _tunnel_view(0.1)
    geometry = dict(k_nn=12, k_context=5, context_ratio=1.2, beta=2.0, thickness=0.6,
                    noise_multiple=2.0, dense_range_m=3.5, max_distance_m=0.3)
    cfg = AerosolConfig(threshold=0.25, sparse_threshold=0.4, beam_spacing_rad=0.015,
                        min_spacing_m=0.02, surface_floor_m=0.004, min_component=20,
                        join_share=0.5, **geometry)
    out = apply(view, index, cfg, {})
    seeds = aerosol_seeds(view.positions, view.ranges_m, view.intensity, threshold=0.25,
                          sparse_threshold=0.4, alpha_rad=0.015, floor_m=0.004,
                          min_spacing_m=0.02, **geometry)
    removed, kept = resolve_seeds(seeds.candidates, seeds.rows, seeds.neighbours, len(index),
                                  min_component=20, join_share=0.5, k_nn=12)
    assert 100 < removed.sum() < 400  # of the 400 smoke returns
    np.testing.assert_array_equal(out.keep, ~removed)
    d = out.details
    assert (d.branch, d.threshold, d.sparse_threshold, d.alpha_rad, d.floor_m, d.fit) == \
        ("fixed", 0.25, 0.4, 0.015, 0.004, None)
    assert (d.candidates, d.seeds_dense, d.seeds_sparse, d.seeds_kept, d.seen_through) == \
        (len(seeds.candidates), seeds.dense, seeds.sparse, kept, 0)
    assert not d.range_compensated and out.notes == ()


def test_a_fixed_threshold_alone_gates_the_isolated_test_at_sparse_ratio_times_it():
    view, index = _tunnel_view()
    details = apply(view, index, AerosolConfig(threshold=3.0, sparse_ratio=1.5), {}).details
    assert (details.branch, details.threshold, details.sparse_threshold) == ("fixed", 3.0, 4.5)
    assert details.candidates == int((view.intensity <= 4.5).sum())


def _brighter_with_range() -> tuple[ScanView, np.ndarray]:
    """The tunnel without smoke, its walls brighter with range (one intensity mode): the
    surfaces' reference, the median of the farther half, is well above the median of all."""
    cloud = box_tunnel_scan(smoke_points=0)
    r = np.linalg.norm(cloud.positions, axis=1)
    return scan_view(cloud.positions, intensity=cloud.fields["intensity"] * (1 + r / 5))


def test_no_mode_reference_gates_at_max_ratio_times_the_surfaces_intensity():
    view, index = _brighter_with_range()
    reference = reference_intensity(view.intensity, view.ranges_m)
    assert reference > 1.2 * np.median(view.intensity)
    d = apply(view, index, AerosolConfig(no_mode="reference", max_ratio=0.3), {}).details
    assert d.branch == "reference" and d.threshold == pytest.approx(0.3 * reference)
    assert d.sparse_threshold == pytest.approx(0.6 * reference)


@pytest.mark.parametrize("options, smoke", [({"fallback_quantile": 0.2, "max_ratio": 0.9}, 0),
                                            ({"quantile": 0.5}, 400)])
def test_stage_gate_is_the_intensity_gate_with_the_stages_quantiles(options, smoke):
    """Without smoke (no low mode) the paper's fallback quantile sets I_th, with the smoke the
    quantile of its mode's Weibull: both as intensity_gate called with the stage's options and
    the surfaces' reference."""
    view, index = _tunnel_view(smoke_points=smoke)
    values, ranges = view.intensity, view.ranges_m
    gate = intensity_gate(values, reference=reference_intensity(values, ranges), **options)
    default = intensity_gate(values, reference=reference_intensity(values, ranges),
                             max_ratio=options.get("max_ratio", 0.5))
    assert gate.threshold != pytest.approx(default.threshold, rel=0.05)
    details = apply(view, index, AerosolConfig(**options), {}).details
    assert details.branch == gate.branch and details.threshold == gate.threshold


def test_reported_fit_and_mode_edge_are_the_gates():
    """The mode's Weibull, with n = the returns in the mode's bins over its cdf at their end:
    about the 400 smoke returns of the tunnel (Weibull(2, 2) intensities); and where the lowest
    mode ends, which the figure draws."""
    view, index = _tunnel_view()
    d = apply(view, index, AerosolConfig(), {}).details
    gate = intensity_gate(view.intensity,
                          reference=reference_intensity(view.intensity, view.ranges_m))
    assert d.fit == gate.fit and d.fit.location == 0.0
    assert d.mode_edge == gate.mode_edge and d.threshold < d.mode_edge
    below = (view.intensity <= d.threshold).sum()
    assert below < 350 < d.fit.n < 450


def test_range_compensation_on_gates_i_r_squared():
    view, index = _tunnel_view()
    compensated = range_compensated(view.intensity, view.ranges_m)
    gate = intensity_gate(compensated, reference=reference_intensity(compensated, view.ranges_m))
    out = apply(view, index, AerosolConfig(range_compensation="on"), {})
    assert out.details.range_compensated and out.details.threshold == gate.threshold
    assert "range-compensated: I r^2" in out.notes


def test_constant_intensity_removes_nothing_unless_geometry_tests_every_point():
    cloud = box_tunnel_scan()
    smoke = cloud.fields["label"] == 1
    flat, index = scan_view(cloud.positions, intensity=np.full(len(smoke), 7.0))
    off = apply(flat, index, AerosolConfig(), {})
    assert off.keep.all() and "aerosol.constant_intensity" in off.skipped
    assert off.details.branch == "constant"
    geometry = apply(flat, index, AerosolConfig(constant_intensity="geometry"), {})
    assert geometry.details.threshold == np.inf
    assert (~geometry.keep)[smoke].mean() > 0.5 and (~geometry.keep)[~smoke].mean() < 0.01
    # with contrast the option changes nothing
    contrast, _ = scan_view(cloud.positions, intensity=cloud.fields["intensity"])
    np.testing.assert_array_equal(
        apply(contrast, index, AerosolConfig(constant_intensity="geometry"), {}).keep,
        apply(contrast, index, AerosolConfig(), {}).keep)


def test_context_mode_counts_neighbours_within_the_mode_as_dark():
    """context_min = the end of the lowest mode, at most max_ratio x the surfaces' intensity;
    0 (context_ratio alone) without context_mode."""
    view, index = _tunnel_view(0.1)
    values, ranges, points = view.intensity, view.ranges_m, view.positions
    reference = reference_intensity(values, ranges)
    gate = intensity_gate(values, reference=reference, max_ratio=0.15)
    assert 0.15 * reference < gate.mode_edge  # the cap binds
    for mode, context_min in ((False, 0.0), (True, 0.15 * reference)):
        cfg = AerosolConfig(context_mode=mode, max_ratio=0.15, surface_floor_m=0.004,
                            min_component=1)
        out = apply(view, index, cfg, {})
        seeds = aerosol_seeds(points, ranges, values, threshold=out.details.threshold,
                              sparse_threshold=out.details.sparse_threshold,
                              alpha_rad=out.details.alpha_rad, floor_m=0.004,
                              context_min=context_min)
        removed, _ = resolve_seeds(seeds.candidates, seeds.rows, seeds.neighbours,
                                   len(index), min_component=1)
        np.testing.assert_array_equal(out.keep, ~removed)


def test_measured_alpha_is_the_azimuth_resolution_of_500_points():
    view, index = _tunnel_view()
    d = apply(view, index, AerosolConfig(), {}).details
    assert d.alpha_rad == azimuth_resolution_rad(view.positions, view.ranges_xy_m, sample=500)
    assert d.alpha_rad == pytest.approx(2 * np.pi / 512, rel=0.2)  # 512 columns


@pytest.mark.parametrize("bins, bound", [(0, np.inf), (5, 0.05), (3, 0.05)])
def test_measured_floor_is_the_thickness_of_the_bright_surfaces_near_the_candidates(bins,
                                                                                  bound):
    """The k_nn neighbourhoods of the points brighter than the surfaces' reference within the
    candidates' 90th-percentile range: their median thickness (one floor), or the floor by
    range, reported as its median over the candidates."""
    view, index = _tunnel_view()
    values, ranges, points = view.intensity, view.ranges_m, view.positions
    cfg = AerosolConfig(floor_bins=bins, max_distance_m=None if bins == 0 else bound,
                        k_nn=12, k_context=4)
    d = apply(view, index, cfg, {}).details
    dark = values <= d.sparse_threshold
    near = ranges <= np.percentile(ranges[dark], 90)
    bright = values > reference_intensity(values, ranges)
    picks, floors = surface_floor_m(points, bright & near, 12, max_distance_m=bound)
    assert len(picks) == 500
    if bins:
        by_range = floor_by_range(ranges, ranges[picks], floors, bins)
        expected = np.median(by_range[dark])
        assert expected != pytest.approx(np.median(by_range), rel=0.01)  # not over all points
        unbounded = surface_floor_m(points, bright & near, 12)[1]
        assert np.median(floors) != pytest.approx(np.median(unbounded), rel=0.01)
    else:
        expected = np.median(floors)
        assert 0.003 < expected < 0.02  # the walls' 1 cm range noise
    assert d.floor_m == pytest.approx(expected, rel=1e-12)


def test_smoke_with_no_surface_near_it_is_found_by_its_thickness_alone():
    """A ball of smoke 1 m ahead: no wall point within the candidates' ranges, so no surface
    floor (0) and the volume test is thickness alone."""
    view, index = _tunnel_view(smoke_center=(1.0, 0.0, 0.2), smoke_radius_m=0.4)
    out = apply(view, index, AerosolConfig(), {})
    assert out.details.floor_m == 0.0
    assert (~out.keep)[-400:].mean() > 0.8 and out.keep[:-400].all()


def test_a_gate_below_every_intensity_tests_nothing():
    view, index = _tunnel_view()
    out = apply(view, index, AerosolConfig(threshold=0.0), {})
    assert out.keep.all() and out.details.candidates == 0 and out.details.floor_m == 0.0


def _smoke_before_wall(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A single-return scan of a wall 6 m ahead (a 0.4 degree grid of directions) with smoke at
    1.5-4 m before it: every beam of one patch returns from the smoke (a front filling the
    view), every other beam of the patch beside it; nine dark returns at 5 m, 2 degrees apart,
    in the dense patch. (points, intensity, the nine.)"""
    rng = np.random.default_rng(seed)
    az, el = np.meshgrid(np.arange(-30, 30, 0.4), np.arange(-10, 10, 0.4))
    az, el = az.ravel(), el.ravel()
    d = np.c_[np.cos(np.deg2rad(el)) * np.cos(np.deg2rad(az)),
              np.cos(np.deg2rad(el)) * np.sin(np.deg2rad(az)), np.sin(np.deg2rad(el))]
    ranges = 6.0 / d[:, 0] + rng.normal(0, 0.01, len(d))
    intensity = rng.normal(40, 8, len(d))
    band = np.abs(el) < 5
    smoke = band & (((az > 2) & (az < 12)) | ((az >= 12) & (az < 20) & (rng.random(len(d)) < 0.5)))
    ranges[smoke] = rng.uniform(1.5, 4.0, smoke.sum())
    intensity[smoke] = 2 * rng.weibull(2.0, smoke.sum())
    far = np.flatnonzero(np.isin(np.rint(az / 0.4), [12, 17, 22])
                         & np.isin(np.rint(el / 0.4), [-5, 0, 5]))
    ranges[far] = 5.0
    return d * ranges[:, None], intensity, far


def test_front_and_seen_through_options_reach_the_scan_tests():
    """front_ratio rescues dense candidates that fail a strict volume test, the seen-through
    test keeps the farthest removed returns with smoke well in front: both with the stage's
    direction_k and ratios, as the filter functions called directly find. The nine returns at
    5 m are isolated seeds and are removed, though nothing lies behind them."""
    points, intensity, far = _smoke_before_wall()
    view, index = scan_view(points, intensity=intensity)
    fixed = dict(threshold=2.2, sparse_threshold=4.4, beam_spacing_rad=0.007,
                 surface_floor_m=0.003)
    cfg = AerosolConfig(thickness=4.0, front_ratio=0.6, direction_k=6, through_front=0.6,
                        through_back=0.9, min_component=20, **fixed)
    out = apply(view, index, cfg, {})
    ranges = view.ranges_m
    directions = direction_tree(points, ranges)
    common = dict(threshold=2.2, sparse_threshold=4.4, alpha_rad=0.007, floor_m=0.003,
                  thickness=4.0)
    strict = aerosol_seeds(points, ranges, intensity, **common)
    seeds = aerosol_seeds(points, ranges, intensity, front_ratio=0.6, front_k=6,
                          directions=directions, **common)
    assert seeds.dense > strict.dense + 50
    removed, kept = resolve_seeds(seeds.candidates, seeds.rows, seeds.neighbours, len(index),
                                  min_component=20)
    tested = removed.copy()
    tested[seeds.rows[seeds.isolated]] = False
    rows = np.flatnonzero(tested)
    surface = rows[seen_through(points, ranges, rows, k=6, back_ratio=0.9, front_ratio=0.6,
                                tree=directions)]
    removed[surface] = False
    assert 20 < len(surface) < removed.sum()
    np.testing.assert_array_equal(out.keep, ~removed)
    assert (out.details.seeds_kept, out.details.seen_through) == (kept, len(surface))
    assert removed[far].all()
    assert seen_through(points, ranges, far, k=6, back_ratio=0.9, front_ratio=0.6).all()
    # front_ratio alone: no seen-through test
    front_only = apply(view, index, replace(cfg, through_front=0.0), {})
    removed, _ = resolve_seeds(seeds.candidates, seeds.rows, seeds.neighbours, len(index),
                               min_component=20)
    np.testing.assert_array_equal(front_only.keep, ~removed)


def test_tile_seeds_test_only_the_tiles_core():
    view, index = _tunnel_view()
    core = np.arange(0, len(index), 2)
    seeds = STAGE.groups.seeds(view, index, core, AerosolConfig())
    whole = STAGE.groups.seeds(view, index, index, AerosolConfig())
    assert np.isin(seeds.candidates, core).all() and np.isin(seeds.rows, core).all()
    np.testing.assert_array_equal(seeds.candidates, whole.candidates[whole.candidates % 2 == 0])


# --- maps: the fit over a sample, pooled over the tiles --------------------------------------


def test_a_maps_spacing_floor_leaves_duplicate_points_out():
    from smokeclean.stages.aerosol import _min_spacing_m

    nearest = np.r_[np.zeros(30), np.full(20, 0.05), np.full(50, 0.5)]  # 30 duplicates
    ranges = np.r_[np.linspace(0.5, 5, 50), np.linspace(5.5, 40, 50)]
    assert _min_spacing_m(nearest, ranges) == pytest.approx(0.05)


def _gathered(bound_m: float, sample: np.ndarray | None = None, n: int = 600):
    """A tile of a map: n points scattered over a floor 1-15 m from the trajectory (2 cm
    bumps), every third sampled; the volume test within 8 m, k_nn 8."""
    from smokeclean.stages.aerosol import _gather

    rng = np.random.default_rng(7)
    points = np.c_[rng.uniform(1, 15, n), rng.uniform(-2, 2, n), rng.normal(-1, 0.02, n)]
    view, index = scan_view(points, intensity=rng.normal(40, 8, n))
    sample = np.arange(0, n, 3) if sample is None else sample
    cfg = AerosolConfig(dense_range_m=8.0, k_nn=8)
    return view, sample, cfg, _gather(view, index, sample, cfg, bound_m)


def test_a_maps_sample_is_gathered_within_the_tiles_halo():
    """Nearest-neighbour distances, beam-spacing ratios and the floor's neighbourhoods all
    stop at the halo (0.3 m: beyond it, no neighbour); the floor samples the sampled points
    within the volume test's range."""
    from smokeclean.filters.radius import azimuth_ratios

    view, sample, cfg, part = _gathered(0.3)
    values, ranges, ratios, nearest, floors, floor_values, floor_ranges, shape = part
    assert not shape.any()  # the geometry gate is off: no shape is measured
    points = view.positions
    np.testing.assert_array_equal(values, view.intensity[sample])
    np.testing.assert_array_equal(ranges, view.ranges_m[sample])
    np.testing.assert_array_equal(
        ratios, azimuth_ratios(points, view.ranges_xy_m, sample, max_distance_m=0.3))
    exact = np.sort(np.linalg.norm(points[sample][:, None] - points[None], axis=2), 1)[:, 1]
    np.testing.assert_allclose(nearest, np.where(exact <= 0.3, exact, np.inf))
    assert np.isinf(nearest).any() and np.isfinite(nearest).any()
    mask = np.zeros(len(points), dtype=bool)
    mask[sample[view.ranges_m[sample] <= 8.0]] = True
    picks, expected = surface_floor_m(points, mask, 8, sample=mask.sum(), max_distance_m=0.3)
    assert len(picks) == mask.sum() > 50
    np.testing.assert_array_equal(floors, expected)
    np.testing.assert_array_equal(floor_values, view.intensity[picks])
    np.testing.assert_array_equal(floor_ranges, view.ranges_m[picks])


def test_a_maps_floor_needs_three_k_neighbourhoods_pooled_not_per_tile():
    """Small tiles hold fewer than 3 k_nn sampled points within the volume test's range each:
    every tile still gives its neighbourhoods, and the minimum is the pooled sample's (what
    an untiled run sees)."""
    from smokeclean.stages.aerosol import _combine

    _, sample, cfg, part = _gathered(np.inf, n=60)
    floors = part[4]
    assert 0 < len(floors) < 3 * cfg.k_nn  # too few for one tile alone
    three = _combine([part] * 3, cfg)
    assert three["surface_floor_m"] == pytest.approx(np.median(np.tile(floors, 3)[
        np.tile(part[5], 3) > reference_intensity(np.tile(part[0], 3), np.tile(part[1], 3))]))
    assert three["surface_floor_m"] > 0
    assert _combine([part], cfg)["surface_floor_m"] == 0.0


def test_a_tile_with_two_points_or_no_sample_adds_what_it_has():
    from smokeclean.stages.aerosol import _combine, _gather

    pair, index = scan_view(np.array([[2.0, 0.0, 0.0], [2.0, 0.3, 0.0]]),
                            intensity=np.array([1.0, 5.0]))
    nearest = _gather(pair, index, index, AerosolConfig(), np.inf)[3]
    np.testing.assert_allclose(nearest, [0.3, 0.3])
    _, _, cfg, part = _gathered(np.inf)
    _, _, _, empty = _gathered(np.inf, sample=np.zeros(0, dtype=np.int64))
    assert [len(a) for a in empty] == [0] * 8
    assert _combine([empty, part], cfg) == _combine([part], cfg)


def _parts(rng) -> list:
    """Two tiles' samples: surfaces brighter with range (one mode), beam-spacing ratios, nearest
    distances (some beyond the halo), and floor neighbourhoods half bright, half dark."""
    parts = []
    for _ in range(2):
        ranges = rng.uniform(1, 20, 1000)
        values = rng.normal(40, 8, 1000) * (1 + ranges / 5)
        nearest = np.where(rng.random(1000) < 0.1, np.inf, rng.uniform(0.02, 0.2, 1000))
        floor_ranges = rng.uniform(1, 8, 100)
        floor_values = np.where(np.arange(100) % 2 == 0, 5000.0, 5.0)
        parts.append((values, ranges, rng.uniform(0.01, 0.02, 300), nearest,
                      rng.uniform(0.005, 0.03, 100), floor_values, floor_ranges,
                      np.zeros(1000)))
    return parts


def test_a_maps_fit_pools_the_tiles_samples():
    from smokeclean.stages.aerosol import _combine, _min_spacing_m

    parts = _parts(np.random.default_rng(8))
    values, ranges, ratios, nearest, floors, floor_values, _ = (
        np.concatenate([p[i] for p in parts]) for i in range(7))
    reference = reference_intensity(values, ranges)
    fitted = _combine(parts, AerosolConfig(no_mode="reference", sparse_ratio=3.0))
    assert fitted == pytest.approx({
        "beam_spacing_rad": np.median(ratios), "min_spacing_m": _min_spacing_m(nearest, ranges),
        "surface_floor_m": np.median(floors[floor_values > reference]),
        "range_compensation": "off", "threshold": 0.5 * reference,
        "sparse_threshold": 1.5 * reference, "volume_ratio": 0.0, "context_share": 1.0,
        "volume_min_thickness": 0.0, "flat_ratio": 0.0, "wide_ratio": 0.0})
    assert _combine([], AerosolConfig()) == {
        "beam_spacing_rad": np.deg2rad(0.2), "min_spacing_m": 0.0, "surface_floor_m": 0.0,
        "range_compensation": "off", "volume_ratio": 0.0, "context_share": 1.0,
        "volume_min_thickness": 0.0, "flat_ratio": 0.0, "wide_ratio": 0.0}
    bounded = _combine(parts, AerosolConfig(max_distance_m=1.0, map_context_share=0.5,
                                            map_volume_min_thickness=0.5, map_flat_ratio=0.2))
    assert bounded["max_distance_m"] == max(1.0, 4 * _min_spacing_m(nearest, ranges))
    assert bounded["context_share"] == 0.5 and bounded["volume_min_thickness"] == 0.5
    assert bounded["flat_ratio"] == 0.2


def test_a_maps_fit_with_range_compensation_gates_and_floors_i_r_squared():
    """I r^2 for the gate and for which floor neighbourhoods are brighter than the surfaces:
    the bright floor samples (5000 at 1-8 m) compensated to 5e3-3e5 against the walls' I r^2."""
    from smokeclean.stages.aerosol import _combine

    parts = _parts(np.random.default_rng(9))
    values, ranges, _, _, floors, floor_values, floor_ranges = (
        np.concatenate([p[i] for p in parts]) for i in range(7))
    compensated = range_compensated(values, ranges)
    reference = reference_intensity(compensated, ranges)
    bright = range_compensated(floor_values, floor_ranges) > reference
    assert 0 < bright.sum() < (floor_values > 100).sum()  # compensation changes which
    fitted = _combine(parts, AerosolConfig(no_mode="reference", range_compensation="on"))
    assert fitted["range_compensation"] == "on"
    assert fitted["threshold"] == pytest.approx(0.5 * reference)
    assert fitted["surface_floor_m"] == pytest.approx(np.median(floors[bright]))


# --- the direction tests on a fan of beams --------------------------------------------------


def _fan(ranges: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """Beams in one plane at azimuths 0, 1, 1.9, 2.7, 3.4, 4 degrees (gaps shrinking by 0.1):
    every beam's nearest beams in direction are unambiguous (for beam 3: 4, 2, 5, 1, 0)."""
    az = np.deg2rad([0.0, 1.0, 1.9, 2.7, 3.4, 4.0])
    ranges = np.asarray(ranges, dtype=np.float64)
    return np.c_[np.cos(az), np.sin(az), np.zeros(6)] * ranges[:, None], ranges


def test_seen_through_compares_with_the_k_returns_nearest_in_direction():
    """Beam 3 at 5 m: its two nearest beams are 4 (2 m, well in front) and 2 (5.1 m, about as
    far): a surface seen through aerosol. Its third nearest, 5, reaches 8 m: with k = 3 it is
    not the farthest."""
    points, ranges = _fan([1.0, 1.0, 5.1, 5.0, 2.0, 8.0])
    three = np.array([3])
    assert seen_through(points, ranges, three, k=2).tolist() == [True]
    assert seen_through(points, ranges, three, k=3).tolist() == [False]
    assert in_front(points, ranges, three, k=3, ratio=0.7).tolist() == [True]  # 5 < 0.7 x 8
    assert in_front(points, ranges, three, k=2, ratio=0.7).tolist() == [False]


def test_range_coherent_counts_the_returns_nearest_in_direction_at_its_own_range():
    """Beam 3 at 5 m: of its two nearest beams, 2 (5.1 m) lies within 5 % of its range and 4
    (2 m) does not; 1 of 2 is half of them, not all, and 0.1 m is beyond 1 % of 5 m."""
    points, ranges = _fan([1.0, 1.0, 5.1, 5.0, 2.0, 8.0])
    three = np.array([3])
    assert range_coherent(points, ranges, three, k=2, tolerance=0.05, share=0.5).tolist() == [True]
    assert range_coherent(points, ranges, three, k=2, tolerance=0.05, share=1.0).tolist() == [False]
    assert range_coherent(points, ranges, three, k=2, tolerance=0.01, share=0.5).tolist() == [False]
    assert range_coherent(points, ranges, np.arange(6), k=6).tolist() == [False] * 6


def _sparse_dark_wall() -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """A dark wall 15 m ahead sampled every 0.5 m (7 x 7 returns, isolated at beta alpha r =
    0.23 m) and 5 dark flakes 11 m ahead in front of it, 1 m apart; gates 2 and 4."""
    y, z = np.meshgrid(np.arange(-3, 4) * 0.5, np.arange(-3, 4) * 0.5)
    wall = np.c_[np.full(49, 15.0), y.ravel(), z.ravel()]
    flakes = np.c_[np.full(5, 11.0), np.arange(-2, 3) * 1.0 + 0.25, np.full(5, 0.25)]
    points = np.r_[wall, flakes]
    options = dict(threshold=2.0, sparse_threshold=4.0, alpha_rad=0.005, floor_m=0.0,
                   dense_range_m=10.0)
    return points, np.linalg.norm(points, axis=1), np.ones(len(points)), options


def test_a_dark_surface_beyond_the_dense_range_is_range_coherent_and_no_seed():
    """Every return of the wall and every flake is isolated; with the coherence test only the
    flakes (their direction neighbours are the wall, 4 m behind) stay seeds. Within the dense
    range the test does not run."""
    points, ranges, intensity, options = _sparse_dark_wall()
    directions = direction_tree(points, ranges)
    before = aerosol_seeds(points, ranges, intensity, **options)
    assert before.rows.tolist() == list(range(54)) and before.sparse == 54
    after = aerosol_seeds(points, ranges, intensity, coherent_tolerance=0.05,
                          directions=directions, **options)
    assert after.rows.tolist() == list(range(49, 54))
    near = aerosol_seeds(points, ranges, intensity, coherent_tolerance=0.05,
                         directions=directions, **{**options, "dense_range_m": 20.0})
    assert near.rows.tolist() == list(range(54))


def test_the_stages_coherence_test_runs_on_scans_only():
    """The stage keeps the wall with coherent_tolerance and removes it without; a map's tile
    (no sensor origin, no range image) never runs the test."""
    points, _, intensity, _ = _sparse_dark_wall()
    view, index = scan_view(points, intensity=intensity)
    cfg = AerosolConfig(threshold=2.0, sparse_threshold=4.0, beam_spacing_rad=0.005,
                        surface_floor_m=0.0, min_component=1, coherent_tolerance=0.05)
    assert np.flatnonzero(~apply(view, index, cfg, {}).keep).tolist() == list(range(49, 54))
    off = replace(cfg, coherent_tolerance=0.0)
    assert (~apply(view, index, off, {}).keep).sum() == 54
    tile = STAGE.groups.seeds(view, index, index, cfg)
    assert tile.rows.tolist() == list(range(54))


def _dark_volume(wall_m: float, share: float):
    """A 20 x 10 degree view on a 0.5 degree grid: ``share`` of the beams (every beam: 1)
    return from a dark volume 1.5-2.5 m out (intensity 1), the rest from a wall at ``wall_m``
    (intensity 40)."""
    rng = np.random.default_rng(3)
    az, el = np.meshgrid(np.deg2rad(np.arange(-10, 10, 0.5)), np.deg2rad(np.arange(-5, 5, 0.5)))
    d = np.c_[np.cos(el.ravel()) * np.cos(az.ravel()), np.cos(el.ravel()) * np.sin(az.ravel()),
              np.sin(el.ravel())]
    volume = rng.random(len(d)) < share
    ranges = np.where(volume, rng.uniform(1.5, 2.5, len(d)), wall_m)
    return d * ranges[:, None], np.where(volume, 1.0, 40.0), volume


def test_a_dark_volume_that_no_beam_sees_past_is_kept_with_front_share():
    """Scattered dark returns with beams beside them reaching a wall at 8 m go; the same
    volume filling the view, a wall 3 m out (nothing twice as far), is a surface for
    front_share (and goes without it)."""
    cfg = AerosolConfig(threshold=2.0, sparse_threshold=4.0, beam_spacing_rad=0.0087,
                        surface_floor_m=0.003, front_ratio=0.5, front_share=0.005)
    points, intensity, volume = _dark_volume(8.0, 0.7)
    view, index = scan_view(points, intensity=intensity)
    removed = ~apply(view, index, cfg, {}).keep
    assert removed[volume].mean() > 0.9 and not removed[~volume].any()
    points, intensity, volume = _dark_volume(3.0, 1.0)
    view, index = scan_view(points, intensity=intensity)
    assert apply(view, index, cfg, {}).keep.all()
    assert (~apply(view, index, replace(cfg, front_share=0.0), {}).keep).mean() > 0.9


def test_a_component_of_seeds_on_one_smooth_surface_is_kept_with_surface_share():
    """Every dark return is a seed (no thickness bound). Scattered returns 1.5-2.5 m out go
    with surface_share; the same view filled by one dark wall 3 m out (every return at its
    direction neighbours' range within 1 %) is a surface for it, and goes without it."""
    cfg = AerosolConfig(threshold=2.0, sparse_threshold=4.0, beam_spacing_rad=0.0087,
                        surface_floor_m=0.0, thickness=0.0, surface_share=0.8,
                        surface_tolerance=0.01)
    points, intensity, volume = _dark_volume(8.0, 1.0)
    view, index = scan_view(points, intensity=intensity)
    assert (~apply(view, index, cfg, {}).keep).mean() > 0.9
    wall = points / np.linalg.norm(points, axis=1)[:, None] * 3.0
    view, index = scan_view(wall, intensity=intensity)
    assert apply(view, index, cfg, {}).keep.all()
    assert (~apply(view, index, replace(cfg, surface_share=0.0), {}).keep).mean() > 0.9
    tile = STAGE.groups.seeds(view, index, index, cfg)  # a map's tile: no range image
    assert len(tile.rows) > 0.9 * len(index)


def test_the_volume_test_reaches_dense_ratio_times_the_gate_on_scans_only():
    """The dark volume at intensity 1 with I_th 0.8: above the gate, so only the isolated test
    looks at it (with beta 50 none of it is isolated: nothing goes); with dense_ratio 1.5
    (1 <= 1.2) it is tested for volume, its context still at 1.5 x 0.8, and goes. A map's tile
    keeps the gate."""
    cfg = AerosolConfig(threshold=0.8, sparse_threshold=1.6, beam_spacing_rad=0.0087,
                        surface_floor_m=0.003, beta=50.0)
    points, intensity, volume = _dark_volume(8.0, 0.7)
    view, index = scan_view(points, intensity=intensity)
    assert apply(view, index, cfg, {}).keep.all()
    removed = ~apply(view, index, replace(cfg, dense_ratio=1.5), {}).keep
    assert removed[volume].mean() > 0.9 and not removed[~volume].any()
    tile = STAGE.groups.seeds(view, index, index, replace(cfg, dense_ratio=1.5))
    assert len(tile.rows) == 0


def test_direction_tests_judge_each_query_by_its_own_neighbours():
    """Beams 3 and 4 at once: 4 (2 m) floats in front of beams 3 and 5; 3 does not, and is the
    farthest of beams 4 and 2 whatever 5 (8 m, not among its two nearest) reaches."""
    points, ranges = _fan([1.0, 1.0, 5.1, 5.0, 2.0, 8.0])
    both = np.array([3, 4])
    assert in_front(points, ranges, both, k=2, ratio=0.7).tolist() == [False, True]
    assert seen_through(points, ranges, both, k=2).tolist() == [True, False]


def test_direction_tests_need_more_returns_than_they_compare_with():
    points, ranges = _fan([1.0, 1.0, 5.1, 5.0, 2.0, 8.0])
    for k in (6, 7):  # 5 other returns at most
        for test in (in_front, seen_through):
            found = test(points, ranges, np.arange(6), k=k)
            assert found.dtype == bool and not found.any()
    assert in_front(points, ranges, np.arange(6), k=5, ratio=0.7).any()


def test_returns_nearer_than_a_metre_have_directions_too():
    """The smoke of the wall scene at 0.5 m instead of 2 m (dust around a drone): it still
    floats in front of the wall that the beams beside it reach."""
    points, ranges, smoke, _ = _wall_behind_smoke()
    ranges = np.where(smoke, 0.5, ranges)
    points = points / np.linalg.norm(points, axis=1)[:, None] * ranges[:, None]
    floating = in_front(points, ranges, np.arange(len(points)), k=8, ratio=0.5)
    np.testing.assert_array_equal(floating, smoke)


def test_floor_by_range_below_a_first_knot_nearer_than_a_metre():
    sample_r = np.repeat([0.5, 2.0], 100)
    sample_floor = np.repeat([0.004, 0.010], 100)
    floor = floor_by_range(np.array([0.25, 0.5, 1.25, 3.0]), sample_r, sample_floor, bins=2)
    np.testing.assert_allclose(floor, [0.002, 0.004, 0.007, 0.010])


def test_surface_floor_needs_three_k_bright_points_and_then_samples_each():
    rng = np.random.default_rng(10)
    points = np.c_[rng.uniform(0, 2, (200, 2)), rng.normal(0, 0.01, 200)]
    bright = np.arange(200) < 48  # 3 x 16
    picks, floors = surface_floor_m(points, bright, 16)
    np.testing.assert_array_equal(picks, np.arange(48))
    assert len(floors) == 48 and (floors < 0.02).all()
    bright[0] = False
    picks, floors = surface_floor_m(points, bright, 16)
    assert len(picks) == len(floors) == 0


def test_seeds_resolve_into_components_and_join_the_listed_candidates():
    """Ten points, k_nn 2. Seeds 0, 1, 2 (1 lists 0 and candidate 3; 2 lists 1 and 3; 0 lists
    nothing), seeds 5, 6 (6 lists 5 and candidate 9) and seed 8 alone: components of 3, 2 and
    1. A candidate joins when one kept seed lists it (join_share 0.5 x 2)."""
    rows = np.array([0, 1, 2, 5, 6, 8])
    neighbours = np.array([[-1, -1], [0, 3], [1, 3], [6, -1], [5, 9], [-1, -1]])
    candidates = np.array([3, 4, 9])

    def resolve(min_component, rows=rows, neighbours=neighbours):
        removed, kept = resolve_seeds(candidates, rows, neighbours, 10,
                                      min_component=min_component, join_share=0.5, k_nn=2)
        return np.flatnonzero(removed).tolist(), kept

    assert resolve(3) == ([0, 1, 2, 3], 3)
    assert resolve(2) == ([0, 1, 2, 3, 5, 6, 9], 5)
    assert resolve(1) == ([0, 1, 2, 3, 5, 6, 8, 9], 6)
    assert resolve(1, rows[-1:], neighbours[-1:]) == ([8], 1)
    assert resolve(1, rows[:0], neighbours[:0]) == ([], 0)


def _resolve_six(**options):
    """(removed, kept seeds) of the seeds of the test above with min_component 1 (components
    {0, 1, 2}, {5, 6} and {8}; candidates 3, 4 and 9), with the component options given."""
    rows = np.array([0, 1, 2, 5, 6, 8])
    neighbours = np.array([[-1, -1], [0, 3], [1, 3], [6, -1], [5, 9], [-1, -1]])
    removed, kept = resolve_seeds(np.array([3, 4, 9]), rows, neighbours, 10, min_component=1,
                                  join_share=0.5, k_nn=2, **options)
    return np.flatnonzero(removed).tolist(), kept


def test_a_component_that_no_beam_sees_past_is_kept_with_front_share():
    """The components of the test above with min_component 1: {0, 1, 2} has one seed of three
    floating in front of a surface, {5, 6} none, {8} its one seed. front_share 0.5 keeps {0, 1,
    2} (1/3 < 0.5) and {5, 6}; 1/3 keeps {5, 6} only; without ``floating`` nothing changes."""
    floating = np.array([False, True, False, False, False, True])
    assert _resolve_six(floating=floating, front_share=0.5) == ([8], 1)
    assert _resolve_six(floating=floating, front_share=1 / 3) == ([0, 1, 2, 3, 8], 4)
    assert _resolve_six(floating=floating, front_share=0.0) == _resolve_six(
        front_share=0.5) == ([0, 1, 2, 3, 5, 6, 8, 9], 6)


def test_a_component_mostly_range_coherent_is_kept_with_surface_share():
    """The components of the test above with min_component 1: {0, 1, 2} has two coherent seeds
    of three, {5, 6} both, {8} none. surface_share 0.6 keeps {0, 1, 2} and {5, 6}; 1 keeps
    {5, 6} only; without ``surface`` nothing changes."""
    surface = np.array([True, True, False, True, True, False])
    assert _resolve_six(surface=surface, surface_share=0.6) == ([8], 1)
    assert _resolve_six(surface=surface, surface_share=1.0) == ([0, 1, 2, 3, 8], 4)
    assert _resolve_six(surface=surface, surface_share=0.0) == _resolve_six(
        surface_share=0.6) == ([0, 1, 2, 3, 5, 6, 8, 9], 6)


def test_a_coherent_dense_seed_among_isolated_ones_is_kept_with_snowfall_share():
    """The components above, min_component 1: in {0, 1, 2} seeds 0 and 2 are isolated (2/3),
    1 is dense and range-coherent; in {5, 6} 5 is isolated, 6 dense and coherent (1/2).
    snowfall_share 0.6 keeps seed 1 only (and its join, candidate 3, listed by seed 2 alone,
    stays: one of two lists); 0.5 keeps 1 and 6; a dense seed off the surface always goes."""
    isolated = np.array([True, False, True, True, False, True])
    surface = np.array([False, True, False, False, True, False])

    def resolve(share, surface=surface):
        return _resolve_six(surface=surface, isolated=isolated, snowfall_share=share)

    assert resolve(0.6) == ([0, 2, 3, 5, 6, 8, 9], 5)
    assert resolve(0.5) == ([0, 2, 3, 5, 8], 4)
    assert resolve(0.5, surface & False) == resolve(0.0) == ([0, 1, 2, 3, 5, 6, 8, 9], 6)


# --- the geometry on tiny crafted clouds ------------------------------------------------------


def test_local_thickness_is_the_smallest_eigenvalue_of_each_neighbourhoods_covariance():
    """Sheared, rotated Gaussian blobs (every covariance entry nonzero), many at once: the
    closed form agrees with numpy's eigenvalues row by row."""
    rng = np.random.default_rng(11)
    blobs = rng.normal(size=(40, 12, 3)) * [1.0, 0.3, 0.05] @ rng.normal(size=(40, 3, 3))
    points = (blobs + rng.uniform(-5, 5, (40, 1, 3))).reshape(-1, 3)
    neighbours = np.arange(len(points)).reshape(40, 12)
    centred = blobs - blobs.mean(axis=1, keepdims=True)
    covariance = np.einsum("mki,mkj->mij", centred, centred) / 12
    expected = np.sqrt(np.linalg.eigvalsh(covariance)[:, 0])
    np.testing.assert_allclose(local_thickness(points, neighbours), expected, rtol=1e-6)
    largest, smallest = local_extent(points, neighbours)
    np.testing.assert_allclose(largest, np.sqrt(np.linalg.eigvalsh(covariance)[:, 2]), rtol=1e-6)
    np.testing.assert_array_equal(smallest, local_thickness(points, neighbours))


def test_a_square_grid_patch_has_no_thickness_in_any_orientation():
    """A 4 x 4 grid (a voxel map's surface): two equal eigenvalues and a zero one, where the
    closed form's arccos argument is -1 and rounding can take it past."""
    from scipy.spatial.transform import Rotation

    grid = np.c_[np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1).reshape(-1, 2),
                 np.zeros(16)]
    rotations = Rotation.random(50, random_state=0).as_matrix()
    points = (np.einsum("rij,nj->rni", rotations, 0.1 * grid) + 3.0).reshape(-1, 3)
    thickness = local_thickness(points, np.arange(len(points)).reshape(50, 16))
    assert np.isfinite(thickness).all() and thickness.max() < 1e-6


def _tiny_scene() -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Nine points, sensor at the origin, gates 10 (dense) and 20 (isolated), alpha 0.005,
    k_context 2, thickness 0: 0-3 a dark volume 2 m ahead (nearest 1.5-3 cm < beta alpha r =
    3 cm: dense seeds); 4 dark and 5 in the isolated band, 0.5 m apart 5 m to the left, with
    6 (I 30 = context_ratio x the isolated gate, still dark context) beside them: isolated
    seeds; 7 dark and isolated but beside 8 (bright): tested, no seed."""
    points = np.array([[2.0, 0.0, 0.0], [2.015, 0.0, 0.0], [2.0, 0.02, 0.0], [2.0, 0.0, 0.025],
                       [0.0, 5.0, 0.0], [0.0, 5.5, 0.0], [0.0, 6.2, 0.0],
                       [0.0, -5.0, 0.0], [0.0, -5.5, 0.0]])
    intensity = np.array([5.0, 5, 5, 5, 5, 15, 30, 5, 100])
    options = dict(threshold=10.0, sparse_threshold=20.0, alpha_rad=0.005, floor_m=0.0,
                   k_context=2, thickness=0.0)
    return points, np.linalg.norm(points, axis=1), intensity, options


@pytest.mark.parametrize("k_nn", [9, 16])
def test_seeds_of_a_cloud_smaller_than_k_nn_list_every_other_point(k_nn):
    """With at most k_nn other points, each seed lists all of them, nearest first, and -1 for
    the rest; the counts and the isolated flags follow the branches (see _tiny_scene)."""
    points, ranges, intensity, options = _tiny_scene()
    seeds = aerosol_seeds(points, ranges, intensity, k_nn=k_nn, **options)
    np.testing.assert_array_equal(seeds.candidates, [0, 1, 2, 3, 4, 5, 7])
    np.testing.assert_array_equal(seeds.rows, [0, 1, 2, 3, 4, 5])
    assert (seeds.dense, seeds.sparse) == (4, 2)
    np.testing.assert_array_equal(seeds.isolated, [False] * 4 + [True] * 2)
    distance = np.linalg.norm(points[:, None] - points[None], axis=2)
    nearest = np.argsort(distance, axis=1, kind="stable")[:, 1:]
    expected = np.hstack([nearest[seeds.rows], np.full((6, k_nn - 8), -1)])
    np.testing.assert_array_equal(seeds.neighbours, expected)


def test_lone_dark_returns_are_isolated_seeds_when_there_is_another_point():
    """Two dark returns 10 m apart, k_context and k_nn above the one other point."""
    points = np.array([[0.0, 5.0, 0.0], [0.0, -5.0, 0.0]])
    ranges, dark = np.full(2, 5.0), np.full(2, 1.0)
    options = dict(threshold=2.0, sparse_threshold=4.0, alpha_rad=0.005, floor_m=0.0, k_nn=3,
                   k_context=2)
    both = aerosol_seeds(points, ranges, dark, **options)
    assert both.rows.tolist() == [0, 1] and both.sparse == 2
    one = aerosol_seeds(points, ranges, dark, queries=np.array([1]), **options)
    assert one.rows.tolist() == [1] and one.candidates.tolist() == [1]
    alone = aerosol_seeds(points[:1], ranges[:1], dark[:1], **options)
    assert alone.candidates.tolist() == [0] and len(alone.rows) == 0


def test_a_cloud_without_candidates_adds_nothing_to_another_clouds_seeds():
    """As a map pools its tiles' seeds: a tile with no dark point gives empty integer rows and
    (0, k_nn) neighbours, which concatenate with another tile's to the same components."""
    from smokeclean.filters.aerosol import Seeds

    points, ranges, intensity, options = _tiny_scene()
    found = aerosol_seeds(points, ranges, intensity, k_nn=9, **options)
    bright = aerosol_seeds(points, ranges, np.full(9, 50.0), k_nn=9, **options)
    assert bright.rows.dtype.kind == bright.neighbours.dtype.kind == "i"
    assert bright.neighbours.shape == (0, 9) and len(bright.candidates) == 0
    merged = Seeds(np.r_[bright.candidates, found.candidates], np.r_[bright.rows, found.rows],
                   np.vstack([bright.neighbours, found.neighbours]))
    for seeds in (merged, found):  # every seed lists every other point: one component
        removed, kept = resolve_seeds(seeds.candidates, seeds.rows, seeds.neighbours, 9,
                                      min_component=6, join_share=0.375, k_nn=9)
        assert np.flatnonzero(removed).tolist() == [0, 1, 2, 3, 4, 5, 7] and kept == 6


def test_a_flat_candidate_floats_when_one_of_its_front_k_beams_reaches_past_it():
    """The fan: beam 3 (5 m; beam 2 0.12 m away, within beta alpha r = 0.3 m) fails the
    volume test (the fan is flat); beam 5, its third nearest in direction, reaches 8 m >
    5 m / 0.7, its two nearest do not."""
    points, ranges = _fan([1.0, 1.0, 5.1, 5.0, 2.0, 8.0])
    options = dict(threshold=2.0, sparse_threshold=4.0, alpha_rad=0.02, floor_m=0.0,
                   k_nn=5, k_context=2, thickness=1.0, queries=np.array([3]), front_ratio=0.7)
    dark = np.ones(6)
    assert len(aerosol_seeds(points, ranges, dark, **{**options, "front_ratio": 0.0}).rows) == 0
    assert aerosol_seeds(points, ranges, dark, front_k=3, **options).rows.tolist() == [3]
    assert len(aerosol_seeds(points, ranges, dark, front_k=2, **options).rows) == 0


def test_a_candidate_joins_when_join_share_of_k_nn_kept_seeds_list_it():
    """k_nn 4, join_share 0.5: two listings needed. Candidate 0 is listed by seeds 1 and 2,
    candidate 5 by seed 1 alone, candidate 4 by none."""
    rows = np.array([1, 2, 3])
    neighbours = np.array([[2, 3, 0, 5], [1, 3, 0, -1], [1, 2, -1, -1]])
    candidates = np.array([0, 4, 5])

    def removed(join_share):
        found, _ = resolve_seeds(candidates, rows, neighbours, 6, min_component=3,
                                 join_share=join_share, k_nn=4)
        return np.flatnonzero(found).tolist()

    assert removed(0.5) == [0, 1, 2, 3]
    assert removed(0.25) == [0, 1, 2, 3, 5]
    assert removed(0.75) == [1, 2, 3]


# --- the stage's options reach the filters (each one changing the answer) ---------------------


@pytest.mark.parametrize("option", [{"min_spacing_m": 0.1}, {"noise_multiple": 15.0},
                                    {"min_component": 300}])
def test_a_geometry_option_of_the_stage_reaches_the_filters(option):
    """The fixed-gate tunnel of the stage test, one option changed: the stage removes what
    the filters find with it, which is not what they find with the option's default."""
    view, index = _tunnel_view(0.1)
    geometry = dict(k_nn=12, k_context=5, context_ratio=1.2, beta=2.0, thickness=0.6,
                    noise_multiple=2.0, dense_range_m=3.5, max_distance_m=0.3,
                    min_spacing_m=0.02)
    components = dict(min_component=20, join_share=0.5)
    geometry.update((k, v) for k, v in option.items() if k in geometry)
    components.update((k, v) for k, v in option.items() if k in components)
    cfg = AerosolConfig(threshold=0.25, sparse_threshold=0.4, beam_spacing_rad=0.015,
                        surface_floor_m=0.004, **geometry, **components)
    seeds = aerosol_seeds(view.positions, view.ranges_m, view.intensity, threshold=0.25,
                          sparse_threshold=0.4, alpha_rad=0.015, floor_m=0.004, **geometry)
    removed, _ = resolve_seeds(seeds.candidates, seeds.rows, seeds.neighbours, len(index),
                               k_nn=12, **components)
    out = apply(view, index, cfg, {})
    np.testing.assert_array_equal(out.keep, ~removed)
    (name, _), = option.items()
    default = apply(view, index, replace(cfg, **{name: getattr(AerosolConfig(), name)}), {})
    assert (default.keep != out.keep).any()


def test_a_maps_tile_has_no_direction_test_whatever_front_ratio_says():
    """A tile of a map has no sensor origin: its seeds are those of the strict volume test
    alone, while the scan's front_ratio rescues more (see the front test above)."""
    points, intensity, _ = _smoke_before_wall()
    view, index = scan_view(points, intensity=intensity)
    cfg = AerosolConfig(threshold=2.2, sparse_threshold=4.4, beam_spacing_rad=0.007,
                        surface_floor_m=0.003, thickness=4.0, front_ratio=0.6, direction_k=6)
    tile = STAGE.groups.seeds(view, index, index, cfg)
    strict = aerosol_seeds(points, view.ranges_m, intensity, threshold=2.2,
                           sparse_threshold=4.4, alpha_rad=0.007, floor_m=0.003, thickness=4.0)
    np.testing.assert_array_equal(tile.rows, strict.rows)
    scan = apply(view, index, replace(cfg, min_component=1), {})
    assert (~scan.keep).sum() > len(strict.rows) + 50


def test_a_maps_floor_uses_every_sampled_point_within_the_volume_tests_range():
    """More than 500 sampled points within 8 m: the floor's neighbourhoods are all of them."""
    view, sample, _, part = _gathered(np.inf, sample=np.arange(1500), n=1500)
    near = np.flatnonzero(view.ranges_m <= 8.0)
    assert len(near) > 600
    np.testing.assert_array_equal(part[6], view.ranges_m[near])
    assert len(part[4]) == len(near)


def test_a_maps_fit_decides_auto_range_compensation_on_the_pooled_sample():
    """auto: a photon signal (I ~ reflectivity / r^2) over the pooled tiles is compensated and
    gated on I r^2, a reflectivity is not."""
    from smokeclean.stages.aerosol import _combine

    rng = np.random.default_rng(12)
    parts = []
    for _ in range(2):
        ranges = np.exp(rng.uniform(0, np.log(50), 2000))
        values = 5e4 * rng.uniform(0.1, 0.3, 2000) / ranges**2
        parts.append((values, ranges, np.full(10, 0.01), np.full(2000, 0.05), np.full(10, 0.01),
                      np.full(10, 1e6), np.full(10, 2.0), np.zeros(2000)))
    cfg = AerosolConfig(no_mode="reference", range_compensation="auto")
    fitted = _combine(parts, cfg)
    values, ranges = (np.concatenate([p[i] for p in parts]) for i in range(2))
    reference = reference_intensity(range_compensated(values, ranges), ranges)
    assert fitted["range_compensation"] == "on"
    assert fitted["threshold"] == pytest.approx(0.5 * reference)
    flat = [(np.full(2000, 40.0) + rng.normal(0, 1, 2000),) + p[1:] for p in parts]
    assert _combine(flat, cfg)["range_compensation"] == "off"


def test_k_context_above_k_nn_is_rejected_naming_both():
    from smokeclean.errors import ConfigError

    with pytest.raises(ConfigError, match=r"k_context must be at most aerosol.k_nn; got 20 > 16"):
        AerosolConfig(k_context=20).check()


@pytest.mark.parametrize("preset, overrides", [("default", {}),
                                               ("paper", {"intensity_model": "aerosol"})])
def test_the_weibull_figure_draws_the_lowest_modes_edge(tmp_path, monkeypatch, preset,
                                                        overrides):
    """For the default's aerosol gate as for the intensity stage's aerosol model: I_th and the
    edge of the lowest mode, each a vertical line."""
    import matplotlib.axes

    from smokeclean.outputs.weibull_figure import write_weibull_figure

    lines = []
    draw = matplotlib.axes.Axes.axvline
    monkeypatch.setattr(matplotlib.axes.Axes, "axvline",
                        lambda self, x=0, *a, **k: lines.append((x, k.get("label", "")))
                        or draw(self, x, *a, **k))
    view, _ = _tunnel_view()
    result = smokeclean.clean(view.cloud, preset, **overrides)
    details = result.threshold_stage().details
    assert details.mode_edge is not None
    write_weibull_figure(result, tmp_path / "figure.png")
    assert (tmp_path / "figure.png").stat().st_size > 0
    assert (details.threshold, f"I_th = {details.threshold:.4g}") in lines
    assert (details.mode_edge, f"lowest mode ends at {details.mode_edge:.4g}") in lines


def test_a_clean_scan_says_what_the_gate_saw():
    """Almost nothing removed: one warning with the gate's branch, I_th, the points at or below
    it and the lowest mode's share, all read back from the details; a smoky scan has none."""
    clean = box_tunnel_scan(smoke_points=0)
    result = smokeclean.clean(clean, preset="default")
    seen = result.report("aerosol").details.gate_seen
    values = clean.fields["intensity"]
    assert seen["points"] == len(values)
    assert seen["at_or_below_I_th"] == int((values <= seen["I_th"]).sum())
    quiet = [w for w in result.warnings if w.startswith("aerosol: removed")]
    assert len(quiet) == 1
    assert f"{seen['branch']} branch" in quiet[0] and f"{seen['at_or_below_I_th']} of" in quiet[0]
    smoky = smokeclean.clean(box_tunnel_scan(), preset="default")
    assert smoky.smoke_mask.sum() > 0.001 * len(smoky.cloud)
    assert not [w for w in smoky.warnings if w.startswith("aerosol: removed")]


def test_quiet_warning_counts_and_shares():
    from smokeclean.filters.intensity import IntensityThreshold
    from smokeclean.stages.aerosol import gate_seen, quiet_warning

    values = np.r_[np.zeros(10), np.full(90, 20.0)]
    seen = gate_seen(values, 0.5, IntensityThreshold(0.5, "spike"))
    assert seen["at_or_below_I_th"] == 10 and seen["lowest_mode_share"] == 0.1
    line = quiet_warning(seen, 0, 100)
    assert "spike branch, I_th 0.5; 10 of 100 points (10.0 %)" in line
    assert "lowest intensity mode holds 10.0 %" in line
    assert quiet_warning(seen, 1, 100) is None  # 1 % removed: not quiet
    assert "sampled" in quiet_warning(seen, 0, 1000)
    none = gate_seen(values, 10.0, IntensityThreshold(10.0, "reference"))
    assert none["lowest_mode_share"] is None
    assert "no separate low mode" in quiet_warning(none, 0, 100)


def test_a_maps_sample_shape_is_the_volume_ratio_of_its_nearest_points():
    from smokeclean.stages.aerosol import _gather

    view, sample, cfg, _ = _gathered(np.inf)
    cfg = replace(cfg, map_gate="geometry")
    shape = _gather(view, np.arange(len(view.positions)), sample, cfg, np.inf)[-1]
    points = view.positions
    order = np.argsort(np.linalg.norm(points[sample][:, None] - points[None], axis=2), 1)
    np.testing.assert_allclose(shape, volume_ratio(points, order[:, 1:9], cfg.k_context),
                               rtol=1e-9)
    assert np.median(shape) < 0.2  # a floor with 2 cm bumps is a surface


def test_volume_ratio_is_free_of_the_spacing_and_small_objects_are_surfaces_inside():
    """A scattered volume scores near 1 at any scale, a plane near 0; a small box's whole
    extent looks like a volume, but not its nearest points (inner_k)."""
    rng = np.random.default_rng(3)
    for scale in (0.05, 1.0, 20.0):
        volume = rng.uniform(0, scale, (400, 3))
        plane = np.c_[rng.uniform(0, scale, (400, 2)), np.zeros(400)]
        tree_v, tree_p = kdtree(volume), kdtree(plane)
        v = volume_ratio(volume, tree_v.query(volume, 17)[1][:, 1:])
        p = volume_ratio(plane, tree_p.query(plane, 17)[1][:, 1:])
        assert np.median(v) > 0.5 and np.all(p < 1e-6)
    # a box of 6 faces, each a 5 x 5 grid (2.5 cm apart): 16 nearest span faces, 4 nearest one
    g = np.linspace(0, 0.1, 5)
    u, w = (a.ravel() for a in np.meshgrid(g, g))
    box = np.unique(np.vstack([np.c_[u, w, np.full(25, c)] for c in (0, 0.1)]
                              + [np.c_[u, np.full(25, c), w] for c in (0, 0.1)]
                              + [np.c_[np.full(25, c), u, w] for c in (0, 0.1)]), axis=0)
    box += rng.normal(0, 1e-4, box.shape)
    nbr = kdtree(box).query(box, 17)[1][:, 1:]
    assert np.median(volume_ratio(box, nbr)) > np.median(volume_ratio(box, nbr, inner_k=4))


def _surface_and_volume_seeds(surface: np.ndarray, min_spacing_m: float, rng, **term):
    """(seeds among ``surface``, seeds among a scattered dark volume beside it) without and
    with the map term ``term``: every point dark, the volume ratio's bound 0.45 (maps)."""
    volume = rng.normal(0, 0.3, (800, 3)) + [-3.0, 0.0, 0.0]
    points = np.r_[surface, volume]
    ranges = np.linalg.norm(points, axis=1)
    common = dict(threshold=1.0, sparse_threshold=1.0, alpha_rad=1e-6, floor_m=0.001,
                  min_spacing_m=min_spacing_m, beta=1e3, min_volume_ratio=0.45)
    out = []
    for extra in ({}, term):
        rows = aerosol_seeds(points, ranges, np.ones(len(points)), **common, **extra).rows
        out.append(((rows < len(surface)).sum(), (rows >= len(surface)).sum()))
    return out


def test_the_volume_ratio_needs_a_neighbourhood_thicker_than_half_the_spacing_floor():
    """Dark returns repeated at the same spots of a surface (an accumulated map: 20 returns
    within 1 cm of each of 30 spots 0.2 m apart) are round at their own scale, so the volume
    ratio alone makes them seeds; thinner than half the 5 cm spacing floor they are not. A
    scattered dark volume is thick enough either way."""
    rng = np.random.default_rng(8)
    spots = np.c_[np.repeat(np.arange(6) * 0.2, 5), np.tile(np.arange(5) * 0.2, 6),
                  np.zeros(30)] + [3.0, -0.4, -1.0]
    repeats = np.repeat(spots, 20, axis=0) + rng.normal(0, 0.005, (600, 3))
    (surface, volume), (surface_after, volume_after) = _surface_and_volume_seeds(
        repeats, 0.05, rng, volume_min_thickness=0.5)
    assert surface > 0.2 * 600 and surface_after == 0
    assert volume_after == volume > 0.9 * 800


def test_a_flat_neighbourhood_is_a_surface_however_thick_in_metres():
    """A dark floor 10 cm apart with 1.2 cm of noise is thicker than the metric bound (0.8 x
    the 1 cm spacing floor) but flat (sqrt(lambda_3 / lambda_1) about 0.1): with flat_ratio 0.2
    it gives no seed; a scattered dark volume keeps nearly every seed it had."""
    rng = np.random.default_rng(9)
    g = np.arange(0, 3, 0.1)
    fx, fy = (a.ravel() for a in np.meshgrid(g, g))
    floor = np.c_[fx + 2.0, fy - 1.5, rng.normal(-1.0, 0.012, fx.size)]
    (surface, volume), (surface_after, volume_after) = _surface_and_volume_seeds(
        floor, 0.01, rng, flat_ratio=0.2)
    assert surface > 0.8 * len(floor) and surface_after == 0


def test_a_neighbourhood_flat_over_its_64_nearest_points_is_a_surface():
    """Dark returns clumped in 3 cm balls of 16, the balls 0.3 m apart on a floor (an
    accumulated map's dark object seen from many scans) are round over their 8 and 16 nearest
    points, so the volume ratio makes them seeds; over their 64 nearest (four balls) they are
    flat, and with wide_ratio 0.4 they give no seed. A scattered dark volume is a volume at
    every scale and keeps nearly every seed it had."""
    rng = np.random.default_rng(10)
    g = np.arange(0, 3, 0.3)
    fx, fy = (a.ravel() for a in np.meshgrid(g, g))
    spots = np.c_[fx + 2.0, fy - 1.5, np.full(fx.size, -1.0)]
    clumps = np.repeat(spots, 16, axis=0) + rng.normal(0, 0.015, (16 * len(spots), 3))
    (surface, volume), (surface_after, volume_after) = _surface_and_volume_seeds(
        clumps, 0.01, rng, wide_ratio=0.4)
    assert surface > 0.8 * len(clumps) and surface_after < 0.02 * len(clumps)
    assert volume_after > 0.95 * volume and volume > 0.9 * 800
    assert volume_after > 0.95 * volume and volume > 0.9 * 800


# --- maps: the dark context's share and the search bound of a coarse map ---------------------


def test_dark_context_level_is_the_m_th_darkest_neighbour():
    from smokeclean.filters.aerosol import dark_context_level

    around = np.array([[1.0, 9.0, 2.0, 3.0], [5.0, 4.0, 7.0, 6.0]])
    assert dark_context_level(around).tolist() == [9.0, 7.0]
    assert dark_context_level(around, 0.75).tolist() == [3.0, 6.0]
    assert dark_context_level(around, 0.5).tolist() == [2.0, 5.0]
    assert dark_context_level(around, 0.01).tolist() == [1.0, 4.0]


def test_a_context_share_below_one_lets_bright_neighbours_into_the_context():
    """The ball of the mode test, every fourth return at 2.5 with I_th = 1: needing every one of
    the 8 nearest dark breaks nearly every context; needing half of them dark does not."""
    rng = np.random.default_rng(6)
    ball = rng.normal(0, 0.15, (800, 3)) + [2.0, 0.0, 0.0]
    intensity = np.where(np.arange(800) % 4 == 0, 2.5, 1.0)
    ranges = np.linalg.norm(ball, axis=1)
    common = dict(threshold=1.0, sparse_threshold=1.0, alpha_rad=0.003, floor_m=0.001,
                  beta=1e3)
    assert len(aerosol_seeds(ball, ranges, intensity, **common).rows) < 100
    half = aerosol_seeds(ball, ranges, intensity, context_share=0.5, **common)
    assert len(half.rows) > 0.9 * (intensity <= 1.0).sum()


def _coarse_voxel_map(seed: int = 0) -> tuple[Cloud, np.ndarray, np.ndarray]:
    """A 0.5 m voxel map: a bright floor and two walls on the voxel grid, and a dark snowfall in
    15 % of the voxels of an 8 x 8 x 3 m box above the floor (232 points, 16 nearest within
    about 1.5 m); the trajectory runs through it 1.5 m above the floor."""
    rng = np.random.default_rng(seed)
    g = np.arange(-10, 10.01, 0.5)
    fx, fy = np.meshgrid(g, g)
    wx, wz = np.meshgrid(g, np.arange(0.5, 4.01, 0.5))
    surfaces = np.r_[np.c_[fx.ravel(), fy.ravel(), np.zeros(fx.size)],
                     np.c_[wx.ravel(), np.full(wx.size, -10.0), wz.ravel()],
                     np.c_[wx.ravel(), np.full(wx.size, 10.0), wz.ravel()]]
    centres = np.arange(-4, 4, 0.5) + 0.25
    cells = np.stack(np.meshgrid(centres, centres, np.arange(0.5, 3.5, 0.5) + 0.25),
                     -1).reshape(-1, 3)
    snow = cells[rng.random(len(cells)) < 0.15]
    intensity = np.r_[rng.uniform(20, 60, len(surfaces)), rng.uniform(0, 2, len(snow))]
    label = np.r_[np.zeros(len(surfaces)), np.ones(len(snow))].astype(np.uint8)
    cloud = Cloud.from_arrays(np.r_[surfaces, snow].astype(np.float32),
                              intensity=intensity.astype(np.float32), label=label)
    trajectory = np.c_[np.linspace(-8, 8, 17), np.zeros(17), np.full(17, 1.5)]
    return cloud, trajectory, label


def test_a_coarse_maps_neighbour_search_reaches_four_spacing_floors(monkeypatch):
    """The 0.5 m voxel map's 16 nearest snow points lie beyond the tile halo's 1 m: searched
    within 4 s_min = 2 m the snowfall is a volume and goes, the surfaces stay; cut at 1 m (as
    before the bound followed the spacing) nothing is removed."""
    import smokeclean.stages.aerosol as stage
    from smokeclean.config import resolve
    from smokeclean.maps.clean import clean_map

    cloud, trajectory, label = _coarse_voxel_map()
    _, config = resolve("default", overrides={"aerosol.threshold": 5.0})
    result = clean_map(cloud, config, trajectory)
    assert result.fitted["aerosol"]["min_spacing_m"] == pytest.approx(0.5)
    assert result.fitted["aerosol"]["max_distance_m"] == pytest.approx(2.0)
    removed = result.smoke_mask
    assert (removed & (label == 1)).sum() > 0.7 * (label == 1).sum()
    assert not (removed & (label == 0)).any()
    monkeypatch.setattr(stage, "SEARCH_SPACINGS", 0.0)
    assert not clean_map(cloud, config, trajectory).smoke_mask.any()


@pytest.mark.parametrize("max_distance_m", [np.inf, 0.3])
def test_isolation_reach_gives_the_unbounded_isolated_test(max_distance_m):
    """A 1-nn search within isolation_reach_m tells each query's nearest point beyond its
    radius exactly as a search without it does, duplicates (distance 0) and radius 0
    included."""
    rng = np.random.default_rng(5)
    points = rng.uniform(0, 4, (3000, 3))
    points[100:150] = points[150:200]  # duplicates
    queries = np.arange(0, 3000, 3)
    radius = rng.uniform(0, 0.2, len(queries))
    radius[:40] = 0.0
    tree = kdtree(points)
    near, _ = nearest_others(tree, points, queries, 1, max_distance_m)
    bounded, _ = nearest_others(tree, points, queries, 1,
                                isolation_reach_m(radius, max_distance_m))
    expected = near[:, 0] > radius
    assert 0 < expected.sum() < len(queries)
    np.testing.assert_array_equal(bounded[:, 0] > radius, expected)
    assert isolation_reach_m(np.zeros(0), max_distance_m) == max_distance_m
