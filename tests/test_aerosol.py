"""The aerosol stage's range rules, floor by range, no-mode gate and seen-through test: known
answers on crafted clouds."""

from __future__ import annotations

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
    seen_through,
)
from smokeclean.filters.intensity_gate import (
    intensity_gate,
    photon_signal,
    range_compensated,
    range_falloff,
    reference_intensity,
)

from conftest import box_tunnel_scan

# --- the surfaces' reference and the photon signal's fall-off -------------------------------


def test_reference_is_the_surfaces_median_even_when_aerosol_is_most_of_the_scan():
    rng = np.random.default_rng(0)
    dust_r, dust_i = rng.uniform(0.3, 0.8, 6900), rng.uniform(0, 4, 6900)  # 69 % of the scan
    wall_r, wall_i = rng.uniform(2, 20, 3100), rng.normal(25, 3, 3100)
    ranges, values = np.r_[dust_r, wall_r], np.r_[dust_i, wall_i]
    assert np.median(values) < 4  # the cloud's median is the dust's
    reference = reference_intensity(values, ranges)  # within the walls' intensities
    assert np.percentile(wall_i, 10) < reference <= np.median(wall_i)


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
