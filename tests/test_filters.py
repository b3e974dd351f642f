"""Known answers for each stage on small crafted inputs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from smokeclean.filters.intensity import intensity_threshold
from smokeclean.filters.intensity_modes import lowest_mode_split
from smokeclean.filters.radius import dror_keep, ror_keep, sparse_candidates
from smokeclean.filters.range import (
    adaptive_min_range_m,
    max_range_m,
    rss_safe_distance_m,
    spherical,
)
from smokeclean.filters.smoothing import rings_from_elevation, savgol_outliers
from smokeclean.filters.statistical import doscor_keep, dsor_keep, sor_keep
from smokeclean.filters.weibull import fit_weibull, weibull_quantile

# --- range split -----------------------------------------------------------------------------

def test_rss_distance_matches_hand_computation():
    # v=1.2, eta=2, a=2, a_min=0.5, v_f=2, a_max=1:
    # 2.4 + 4 + (1.2 + 4)^2 / 1 - 4 / 2 = 2.4 + 4 + 27.04 - 2 = 31.44
    d = rss_safe_distance_m(1.2, response_time_s=2.0, accel_mps2=2.0, min_brake_mps2=0.5,
                            obstacle_max_brake_mps2=1.0, obstacle_velocity_mps=2.0)
    assert d == pytest.approx(31.44)
    assert max_range_m(d) == pytest.approx(31.44)
    assert max_range_m(3.0) == 10.0 and max_range_m(500.0) == 100.0


def test_rss_distance_at_values_where_no_term_is_one():
    """eta = 2, a_min = 0.5, v_f = 2, a_max = 1 make eta^2 = 2 eta, 2 a_min = 1, v_f^2 = 2 v_f
    and 2 a_max = 2 / a_max: other values, so each term is checked. v=10, eta=0.5, a=3,
    a_min=4, v_f=5, a_max=8: 5 + 0.375 + 11.5^2 / 8 - 25 / 16 = 5 + 0.375 + 16.53125 - 1.5625."""
    d = rss_safe_distance_m(10.0, response_time_s=0.5, accel_mps2=3.0, min_brake_mps2=4.0,
                            obstacle_max_brake_mps2=8.0, obstacle_velocity_mps=5.0)
    assert d == pytest.approx(5 + 0.375 + 16.53125 - 1.5625)


def test_spherical_coordinates():
    r, inclination, azimuth = spherical(np.array([[0.0, 2.0, 0.0], [0.0, 0.0, 3.0]]))
    assert r == pytest.approx([2.0, 3.0])
    assert inclination == pytest.approx([np.pi / 2, 0.0])
    assert azimuth[0] == pytest.approx(np.pi / 2)


def test_adaptive_min_range_keeps_at_most_max_points_close():
    ranges = np.linspace(0.5, 20.0, 1000)
    r_min = adaptive_min_range_m(ranges, max_points=300, bounds_m=(2.0, 10.0))
    assert (ranges < r_min).sum() <= 300
    assert (ranges < r_min + 0.05).sum() > 300  # the largest such value
    assert adaptive_min_range_m(ranges, max_points=5000) == 10.0  # few points: upper bound
    assert adaptive_min_range_m(ranges, max_points=10) == 2.0  # crowded: lower bound
    assert adaptive_min_range_m(ranges, max_points=1000) == 10.0  # exactly max_points: all fit
    assert adaptive_min_range_m(ranges, max_points=999) == 10.0  # the 1000th is beyond 10 m


# --- intensity --------------------------------------------------------------------------------

@pytest.mark.parametrize("shape,scale", [(0.8, 5.0), (2.0, 3.0), (3.6, 0.77)])
def test_weibull_fit_recovers_parameters(shape, scale):
    sample = stats.weibull_min.rvs(shape, scale=scale, size=20000, random_state=1)
    fit = fit_weibull(sample)
    assert fit.shape == pytest.approx(shape, rel=0.03)
    assert fit.scale == pytest.approx(scale, rel=0.03)
    reference_shape, _, reference_scale = stats.weibull_min.fit(sample, floc=0)
    assert fit.shape == pytest.approx(reference_shape, rel=1e-3)
    assert fit.scale == pytest.approx(reference_scale, rel=1e-3)


def test_three_parameter_fit_recovers_location():
    sample = stats.weibull_min.rvs(2.0, loc=5.0, scale=3.0, size=20000, random_state=2)
    fit = fit_weibull(sample, three_parameter=True)
    assert fit.location == pytest.approx(5.0, abs=0.1)
    assert fit.shape == pytest.approx(2.0, rel=0.05)
    assert fit.scale == pytest.approx(3.0, rel=0.05)


def test_threshold_is_the_quantile_function():
    fit = fit_weibull(stats.weibull_min.rvs(2.0, scale=3.0, size=5000, random_state=3))
    p = 0.12
    expected = fit.scale * (-np.log(1 - p)) ** (1 / fit.shape)  # Eq. 4b
    assert weibull_quantile(fit, p) == pytest.approx(expected)
    assert stats.weibull_min.cdf(weibull_quantile(fit, p), fit.shape, scale=fit.scale) == \
        pytest.approx(p)


@pytest.mark.parametrize("values", [np.full(100, 7.0), np.zeros(100), np.array([1.0, 2.0]),
                                    np.array([])])
def test_degenerate_intensity_gives_no_fit(values):
    assert fit_weibull(values) is None


def test_fit_survives_zero_intensities():
    sample = np.r_[np.zeros(50), stats.weibull_min.rvs(2.0, scale=3.0, size=5000,
                                                       random_state=4)]
    fit = fit_weibull(sample)
    assert np.isfinite(fit.shape) and fit.shape > 0.5


def test_lowest_mode_split_finds_the_aerosol_mode_on_any_scale():
    rng = np.random.default_rng(5)
    aerosol = stats.weibull_min.rvs(2.0, scale=2.0, size=200, random_state=rng)
    rock = np.clip(rng.normal(40, 8, 20000), 5, None)
    for scale in (1.0, 257.0, 1 / 255):
        split = lowest_mode_split(np.r_[aerosol, rock] * scale)
        assert 4 * scale < split < 20 * scale
    assert lowest_mode_split(rock) is None  # one mode: nothing to split


def test_aerosol_threshold_from_the_truncated_fit_of_the_lowest_mode():
    rng = np.random.default_rng(7)
    aerosol = stats.weibull_min.rvs(2.0, scale=2.0, size=2000, random_state=rng)
    rock = np.clip(rng.normal(40, 8, 20000), 5, None)
    found = intensity_threshold(np.r_[aerosol, rock], model="aerosol", quantile=0.99)
    assert found.fit.shape == pytest.approx(2.0, rel=0.2)
    assert found.fit.scale == pytest.approx(2.0, rel=0.2)
    assert found.threshold == pytest.approx(weibull_quantile(found.fit, 0.99))
    assert found.threshold <= 2 * found.mode_edge
    fallback = intensity_threshold(rock, model="aerosol", fallback_quantile=0.1)
    assert fallback.mode_edge is None and "no separate" in fallback.notes[0]
    assert fallback.threshold == pytest.approx(weibull_quantile(fit_weibull(rock), 0.1))
    assert intensity_threshold(np.full(100, 3.0)).threshold is None


# --- DoSCOR, SOR, DSOR --------------------------------------------------------------------------

def _wall_and_isolated(seed=0):
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(0, 1, 0.01), np.arange(0, 1, 0.01))
    wall = np.c_[np.full(u.size, 4.0), u.ravel() - 0.5, v.ravel()]  # d_th = 1.8 s_th at 4 m
    isolated = np.c_[rng.uniform(2.5, 3.5, 30), rng.uniform(-1, 1, 30), rng.uniform(0, 1, 30)]
    return np.vstack([wall, isolated]), len(wall)


def test_doscor_removes_isolated_points_and_keeps_a_dense_wall():
    points, n_wall = _wall_and_isolated()
    keep = doscor_keep(points, np.linalg.norm(points, axis=1), radius_m=0.05, min_neighbors=6,
                       c_th=0.4, r_th=0.45)
    assert not keep[n_wall:].any()
    assert keep[:n_wall].mean() > 0.99


def test_doscor_range_scaled_threshold_removes_more_close_to_the_sensor():
    points, n_wall = _wall_and_isolated()
    ranges = np.linalg.norm(points, axis=1)
    far = doscor_keep(points, ranges * 3, radius_m=0.05)
    near = doscor_keep(points, ranges / 3, radius_m=0.05)
    assert near[:n_wall].sum() < far[:n_wall].sum()


def test_sor_and_dsor_remove_isolated_points():
    points, n_wall = _wall_and_isolated()
    assert not sor_keep(points, k=8, std_ratio=1.0)[n_wall:].any()
    keep = dsor_keep(points, np.linalg.norm(points, axis=1), k=4, std_mul=0.01, range_mul=1.0)
    assert not keep[n_wall:].any() and keep[:n_wall].mean() > 0.95


# --- radius filters ---------------------------------------------------------------------------

def test_ror2d_keeps_a_thin_vertical_pole_that_3d_ror_drops():
    z = np.arange(0, 2.0, 0.1)  # a 5 cm pole sampled every 10 cm in height at 12 m
    pole = np.c_[np.full(len(z), 12.0), np.zeros(len(z)), z]
    ground = np.c_[np.random.default_rng(0).uniform(5, 25, (400, 2)), np.zeros(400)]
    points = np.vstack([pole, ground])
    keep_2d = ror_keep(points[:, :2], radius_m=0.15, min_neighbors=6)
    keep_3d = ror_keep(points, radius_m=0.15, min_neighbors=6)
    assert keep_2d[:len(z)].all()
    assert not keep_3d[:len(z)].any()


def test_ror_counts_other_points_only():
    points = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [5, 5, 5]], dtype=float)
    assert ror_keep(points, radius_m=0.15, min_neighbors=1).tolist() == [True, True, True, False]
    assert ror_keep(points, radius_m=0.15, min_neighbors=2).tolist() == [False, True, False, False]


def test_duplicates_do_not_count_as_neighbours():
    points = np.repeat([[1.0, 1.0, 1.0]], 10, axis=0)
    keep = doscor_keep(points, np.linalg.norm(points, axis=1), radius_m=0.05)
    assert not keep.any()


def test_dror_radius_grows_with_range():
    # pairs of points 0.3 m apart: close pairs are sparse for DROR's radius, far ones are not
    pairs = [np.array([[r, 0, 0], [r, 0.3, 0]]) for r in (2.0, 30.0)]
    keep = dror_keep(np.vstack(pairs), radius_multiplier=3.0, azimuth_resolution_deg=0.2,
                     min_search_radius_m=0.04, min_neighbors=2)
    assert keep.tolist() == [False, False, True, True]


def test_sparse_candidates_thin_a_cluster_over_passes_but_keep_a_dense_patch():
    # a chain of 5 candidates 0.1 m apart (each end has one neighbour, the middle ones two)
    chain = np.c_[np.arange(5) * 0.1, np.zeros(5), np.zeros(5)]
    patch = np.c_[np.meshgrid(np.arange(5) * 0.05, np.arange(5) * 0.05)[0].ravel() + 5,
                  np.meshgrid(np.arange(5) * 0.05, np.arange(5) * 0.05)[1].ravel(), np.zeros(25)]
    points = np.vstack([chain, patch])
    candidates = np.ones(len(points), dtype=bool)
    radius = np.full(len(points), 0.12)
    one = sparse_candidates(points, candidates, radius, min_neighbors=2, passes=1)
    assert one[:5].tolist() == [True, False, False, False, True] and not one[5:].any()
    many = sparse_candidates(points, candidates, radius, min_neighbors=2, passes=5)
    assert many[:5].all() and not many[5:].any()
    not_tested = sparse_candidates(points, np.zeros(len(points), bool), radius, 2)
    assert not not_tested.any()



def test_ror_tests_only_its_candidates_against_every_point():
    points = np.array([[0, 0, 0], [0.1, 0, 0], [5, 5, 5], [9, 9, 9]], dtype=float)
    candidates = np.array([True, False, True, False])
    keep = ror_keep(points, radius_m=0.15, min_neighbors=1, candidates=candidates)
    assert keep.tolist() == [True, True, False, True]  # 1 and 3 untested; 0 counts 1
    assert ror_keep(points[:1], radius_m=0.15, min_neighbors=1).tolist() == [False]


def test_dror_defaults_are_the_published_ones_and_use_the_horizontal_range():
    """Charron et al.: beta 3, SR_min 0.04 m, k_min 3 (the point and two others). With alpha
    0.2 deg, SR = 3 x 0.00349 x r_xy: 0.209 m at r_xy = 20 m, where r is 54 m (z = 50)."""
    points = np.array([
        [-20, 0, 50], [-20, 0.1, 50], [-20, 0.2, 50],  # others at 0.1 and 0.2 <= SR: kept
        [20, 0, 50], [20, 0.3, 50], [20, 0.6, 50],     # 0.3 > SR: removed (SR from r: 0.56)
        [0, 20, 0], [0.12, 20, 0], [0.24, 20, 0],      # the ends' second at 0.24 > SR (beta 4: in)
        [0, -1, 0], [0.05, -1, 0], [0.1, -1, 0],       # SR_min 0.04 < 0.05: removed
    ], dtype=float)
    keep = dror_keep(points, azimuth_resolution_deg=0.2)
    assert keep.tolist() == [True] * 3 + [False] * 3 + [False, True, False] + [False] * 3
    only_first = np.zeros(len(points), dtype=bool)
    only_first[3:6] = True
    tested = dror_keep(points, azimuth_resolution_deg=0.2, candidates=only_first)
    assert tested.tolist() == [True] * 3 + [False] * 3 + [True] * 6
    # alpha measured (0) rather than given: a ring of points 0.5 deg apart at 10 m
    angles = np.deg2rad(np.arange(0, 360, 0.5))
    ring = np.c_[10 * np.cos(angles), 10 * np.sin(angles), np.zeros(len(angles))]
    assert dror_keep(ring).all()  # SR = 3 x 0.5 deg x 10 m = 0.26 m: both neighbours within
    assert not dror_keep(ring, azimuth_resolution_deg=0.1).any()  # SR = 0.05 m: none
    assert dror_keep(points[:1]).tolist() == [False]  # alone: no neighbour
    # horizontal ranges from another origin (a map's poses): the 0.3 m triple seen from 60 m
    far = np.full(len(points), 60.0)
    assert dror_keep(points, azimuth_resolution_deg=0.2, ranges_xy_m=far).all()
    assert len(dror_keep(points[:0])) == 0


def test_the_lior_gate_counts_ties_and_has_a_value_for_no_points():
    from smokeclean.filters.radius import low_intensity

    dark, threshold = low_intensity(np.array([0.0, 0, 0, 5, 9, 12]), 0.10)
    assert threshold == 0.0 and dark.tolist() == [True, True, True, False, False, False]
    dark, threshold = low_intensity(np.zeros(0), 0.10)
    assert threshold == 0.0 and len(dark) == 0
    dark, threshold = low_intensity(np.arange(1.0, 11.0), 0.10)
    assert threshold == pytest.approx(1.9) and dark.tolist() == [True] + [False] * 9
    dark, threshold = low_intensity(np.array([1.0, 2.0, 3.0]), 0.10, threshold=2.0)
    assert dark.tolist() == [True, True, False]


def test_sparse_candidates_count_neighbours_at_exactly_the_radius_and_pass_once_by_default():
    chain = np.c_[np.arange(5) * 0.125, np.zeros(5), np.zeros(5)]  # exact in binary
    candidates = np.ones(5, dtype=bool)
    exact = sparse_candidates(chain, candidates, np.full(5, 0.125), min_neighbors=2)
    assert exact.tolist() == [True, False, False, False, True]  # one pass, 0.125 m counts
    wide = sparse_candidates(chain, candidates, np.full(5, 0.3), min_neighbors=4)
    assert wide.tolist() == [True, True, False, True, True]  # four within 0.25 m: the middle


def test_neighbor_distances_leave_out_the_point_and_what_is_beyond_the_radius():
    from smokeclean.filters.neighbors import kdtree, neighbor_distances

    points = np.array([[0, 0, 0], [0.125, 0, 0], [0.375, 0, 0], [0.375, 0, 0]])  # exact
    tree = kdtree(points)
    dist = neighbor_distances(tree, points[:2], k=2, radius_m=0.25)
    assert dist[0].tolist() == [0.125, np.inf]
    assert dist[1].tolist() == [0.125, 0.25]  # at the radius: in
    per_query = neighbor_distances(tree, points[:2], k=1, radius_m=np.array([0.0625, 0.5]))
    assert per_query[:, 0].tolist() == [np.inf, 0.125]
    twins = neighbor_distances(tree, points[2:3], k=2, distinct=True)
    assert twins[0, 0] == np.inf and twins[0, 1] == 0.25
    assert neighbor_distances(tree, points[:0], k=3).shape == (0, 3)
    assert neighbor_distances(tree, points[:1], k=6).shape == (1, 6)  # more than the tree holds
    assert np.isinf(neighbor_distances(tree, points[:1], k=6)[0, 3:]).all()


def test_a_tree_built_in_the_background_answers_as_the_tree_and_raises_where_it_is_used():
    from smokeclean.filters.neighbors import (
        TreeInBackground,
        kdtree,
        kdtree_soon,
        set_query_threads,
    )

    points = np.random.default_rng(3).uniform(-5, 5, (2000, 3))
    later = TreeInBackground(points)
    expected = kdtree(points).query(points[:50], k=9)
    got = later.query(points[:50], k=9)
    assert all(np.array_equal(a, b) for a, b in zip(got, expected))
    assert later.n == 2000 and np.array_equal(later.data, points)
    broken = TreeInBackground(np.zeros((3, 3, 3)))  # not (N, 3): cKDTree refuses it
    with pytest.raises(ValueError):
        broken.query(points[:1], k=1)
    try:
        set_query_threads(1)  # a worker process: built at once, no thread
        assert not isinstance(kdtree_soon(points), TreeInBackground)
        set_query_threads(2)
        assert isinstance(kdtree_soon(points), TreeInBackground)
    finally:
        set_query_threads(None)


def test_the_threads_of_an_abandoned_query_and_build_are_waited_for():
    """What an interrupted run leaves: scipy's query threads and a background build going on
    after the main thread stopped waiting for them; the exit waits for both."""
    import threading

    from smokeclean.filters.neighbors import (
        TREE_THREAD,
        TreeInBackground,
        kdtree,
        wait_for_tree_threads,
    )

    points = np.random.default_rng(4).uniform(-50, 50, (400_000, 3))
    tree = kdtree(points)
    query = threading.Thread(target=tree.query, args=(points,), kwargs={"k": 16, "workers": 2})
    query.start()

    def tree_threads():
        return [t.name for t in threading.enumerate()
                if t.name == TREE_THREAD or t.name.endswith("(_thread_func)")]

    seen: list[str] = []
    while query.is_alive() and not seen:
        seen = tree_threads()
    assert any(name.endswith("(_thread_func)") for name in seen), "scipy renamed its threads"
    TreeInBackground(points)
    wait_for_tree_threads(timeout_s=120)
    assert not tree_threads()
    query.join()


def _ring(radius_m: float, step_deg: float) -> np.ndarray:
    angles = np.deg2rad(np.arange(0, 360, step_deg))
    return np.c_[radius_m * np.cos(angles), radius_m * np.sin(angles), np.zeros(len(angles))]


def test_azimuth_ratios_are_nearest_distance_over_range_beyond_one_metre():
    from smokeclean.filters.radius import azimuth_ratios

    ring = _ring(10.0, 0.5)                                  # ratio 2 sin(0.25 deg)
    inner = _ring(1.5, 10.0)                                 # 1 < r <= 2: in
    edge = np.array([[1.0, 0, 0], [0.5, 0, 0]])              # r <= 1 m: out
    twins = np.array([[0, 5.0, 3], [0, 5.0, 3]])             # ratio 0: out
    triple = np.array([[0, -20.0, 7], [0.1, -20.0, 7], [0.4, -20.0, 7]])  # ends: 0.1, 0.3
    alone = np.array([[0, 50.0, 0]])                         # none within the bound: out
    points = np.vstack([ring, inner, edge, twins, triple, alone])
    r_xy = np.hypot(points[:, 0], points[:, 1])
    ratios = azimuth_ratios(points, r_xy, np.arange(len(points)), max_distance_m=2.0)
    expected = np.r_[np.full(len(ring), 2 * np.sin(np.deg2rad(0.25))),
                     np.full(len(inner), 2 * np.sin(np.deg2rad(5.0))),
                     np.array([0.1, 0.1, 0.3]) / r_xy[-4:-1]]
    np.testing.assert_allclose(np.sort(ratios), np.sort(expected), rtol=1e-6)
    assert len(azimuth_ratios(points, r_xy, np.array([len(ring) + len(inner)]))) == 0


def test_azimuth_resolution_falls_back_to_0_2_degrees_with_too_little_to_measure():
    from smokeclean.filters.radius import azimuth_resolution_rad

    nine = _ring(10.0, 40.0)                                  # 9 points beyond 1 m
    assert azimuth_resolution_rad(nine, np.hypot(nine[:, 0], nine[:, 1])) == np.deg2rad(0.2)
    ten = _ring(10.0, 36.0)                                   # 10: measured
    measured = azimuth_resolution_rad(ten, np.hypot(ten[:, 0], ten[:, 1]))
    assert measured == pytest.approx(2 * np.sin(np.deg2rad(18.0)))
    stack = np.repeat(_ring(10.0, 30.0), 2, axis=0)           # only duplicates: no ratio
    assert azimuth_resolution_rad(stack, np.hypot(stack[:, 0], stack[:, 1])) == \
        np.deg2rad(0.2)
    near = np.vstack([_ring(1.5, 1.0), _ring(0.5, 1.0)])      # 1 < r <= 2 counts as far
    assert azimuth_resolution_rad(near, np.hypot(near[:, 0], near[:, 1])) == \
        pytest.approx(2 * np.sin(np.deg2rad(0.5)))


# --- Savitzky-Golay -----------------------------------------------------------------------------

def _smooth_rings(beams=4, columns=720, spike_at=(1, 200), spike_m=0.8, seed=0):
    rng = np.random.default_rng(seed)
    azimuth = np.tile(np.linspace(-np.pi, np.pi, columns, endpoint=False), beams)
    rings = np.repeat(np.arange(beams), columns)
    ranges = 8 + 2 * np.sin(2 * azimuth) + rng.normal(0, 0.01, len(azimuth))
    spike = spike_at[0] * columns + spike_at[1]
    ranges[spike] -= spike_m
    return ranges, rings, azimuth, spike


@pytest.mark.parametrize("isolated_only", [False, True])
def test_sg_removes_a_range_spike_in_a_smooth_ring(isolated_only):
    ranges, rings, azimuth, spike = _smooth_rings()
    order = np.random.default_rng(1).permutation(len(ranges))  # input order must not matter
    outliers, windows = savgol_outliers(
        ranges[order], rings[order], azimuth[order], band_edges_m=[4.0, 20.0],
        polyorder=[2, 2, 2], window=[0, 0, 0], isolated_only=isolated_only)
    flagged = order[outliers]
    assert flagged.tolist() == [spike]
    assert all(w % 2 == 1 and w >= 5 for w in windows[1:2])


def test_sg_spike_only_mode_keeps_a_depth_edge():
    ranges, rings, azimuth, _ = _smooth_rings(spike_m=0)
    ranges[100:300] += 3.0  # a step: a wall behind an opening
    strict, _ = savgol_outliers(ranges, rings, azimuth, band_edges_m=[4.0, 20.0],
                                polyorder=[2, 2, 2], window=[0, 0, 0], isolated_only=True)
    assert not strict.any()


def test_rings_from_elevation_recovers_beams():
    elevation = np.deg2rad(np.linspace(-15, 15, 16))
    el = np.repeat(elevation, 300) + np.random.default_rng(0).normal(0, 1e-4, 4800)
    rings = rings_from_elevation(np.pi / 2 - el)
    assert len(np.unique(rings)) == 16
    assert (rings == np.repeat(np.arange(16), 300)).all()


def test_dsor_and_sor_keep_everything_without_a_statistic():
    """Every point at one spot: no point has k distinct neighbours, so there is no mean
    distance to test against; nothing is removed (and nothing warns)."""
    import warnings

    same = np.ones((50, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for keep in (dsor_keep(same, np.linalg.norm(same, axis=1), k=4), sor_keep(same[:1], k=20)):
            assert keep.dtype == bool and keep.all()


def test_sor_tests_a_cloud_of_exactly_k_points_and_dsor_needs_k_plus_one():
    """SOR counts the point itself, so k points are enough (Open3D); DSOR needs k others."""
    points = np.vstack([np.c_[np.linspace(5, 5.19, 19), np.zeros(19), np.zeros(19)],
                        [[9.0, 3.0, 0.0]]])
    ranges = np.linalg.norm(points, axis=1)
    np.testing.assert_array_equal(sor_keep(points, k=20), np.arange(20) < 19)
    # five points on a line: the ends' mean distance 2.5 d is above T = mu = 2 d (0.2 r = 1)
    line = dict(k=4, std_mul=0.0, range_mul=0.2)
    assert dsor_keep(points[:4], ranges[:4], **line).all()
    np.testing.assert_array_equal(dsor_keep(points[:5], ranges[:5], **line),
                                  [False, True, True, True, False])


def test_doscor_of_one_point_removes_it():
    keep = doscor_keep(np.array([[5.0, 0.0, 0.0]]), np.array([5.0]))
    np.testing.assert_array_equal(keep, [False])


# --- w_opt (Eq. 8), rings, fixed moments: known answers ------------------------------------------

def _w_opt(sigma2: float, nu: float, n: int) -> float:
    from math import factorial

    constant = 2 * (n + 2) * factorial(2 * n + 3) ** 2 / factorial(n + 1) ** 2
    return (constant * sigma2 / nu) ** (1 / (2 * n + 5))


@pytest.mark.parametrize("n", [1, 2, 3])
def test_optimal_window_follows_eq_8(n):
    from math import comb

    from smokeclean.filters.smoothing import optimal_window

    # A polynomial of degree n + 2 has a constant (n+2)-th difference, the nu of Eq. 8; with
    # noise of known variance, w_opt is Eq. 8 of the estimated sigma^2 and nu, made odd.
    x = np.arange(400, dtype=float)
    poly = 1e-7 * x ** (n + 2)
    smallest = n + 2 if (n + 2) % 2 else n + 3
    rng = np.random.default_rng(n)
    noisy = poly + rng.normal(0, 0.01, len(x))
    d2 = np.diff(noisy, 2)
    sigma2 = (1.4826 * np.median(np.abs(d2 - np.median(d2)))) ** 2 / 6
    nu = max(np.median(np.diff(noisy, n + 2) ** 2) - comb(2 * n + 4, n + 2) * sigma2, 1e-12)
    expected = int(np.clip(np.floor(_w_opt(sigma2, nu, n)), smallest, 201))
    expected = expected if expected % 2 else expected - 1
    assert optimal_window([noisy], n, 201) == max(expected, smallest)
    assert optimal_window([noisy], n, smallest + 2) <= smallest + 2  # the bound holds
    assert optimal_window([noisy[:n + 3]], n, 201) == smallest  # too short: the smallest
    assert optimal_window([noisy], n, 201) % 2 == 1


def test_rings_from_elevation_gaps_and_order():
    from smokeclean.filters.smoothing import rings_from_elevation

    elevation = np.deg2rad(np.repeat([-10.0, -5.0, 0.0, 5.0], 50))
    jitter = np.random.default_rng(0).normal(0, np.deg2rad(0.005), len(elevation))
    rings = rings_from_elevation(np.pi / 2 - (elevation + jitter))
    assert np.array_equal(rings, np.repeat([0, 1, 2, 3], 50))  # ring 0 is the lowest beam
    assert rings_from_elevation(np.zeros(0)).shape == (0,)
    one = rings_from_elevation(np.full(10, np.pi / 2))
    assert (one == 0).all()


def test_fixed_moments_decide_like_the_measured_ones():
    from smokeclean.filters.statistical import Moments, sor_distances, sor_keep

    points, _ = _wall_and_isolated()
    measured = Moments.of(sor_distances(points, k=20))
    assert np.array_equal(sor_keep(points, k=20, moments=measured), sor_keep(points, k=20))
    fixed = Moments.fixed(measured.mean, measured.std)
    assert fixed.mean == pytest.approx(measured.mean) and fixed.std == pytest.approx(measured.std)
    strict = Moments.fixed(measured.mean, 0.0)
    assert sor_keep(points, k=20, moments=strict).sum() < sor_keep(points, k=20).sum()
    parts = [np.array([1.0, 2.0]), np.array([3.0])]
    assert Moments.pooled(parts) == Moments.pooled(parts[::-1]) == Moments.of([1.0, 2.0, 3.0])


# --- statistical filters against a brute-force reference ---------------------------------------

def _pairwise(points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)


def _doscor_reference(points, ranges, radius_m, radius_per_m, min_neighbors, max_neighbors,
                      c_th, r_th):
    """Eq. 5 written out: m_i over the distinct ball neighbours, s_th = mu + c_th sigma."""
    d = _pairwise(points)
    radius = np.maximum(radius_m, radius_per_m * ranges) if radius_per_m > 0 else \
        np.full(len(points), radius_m)
    mean = np.full(len(points), np.inf)
    for i in range(len(points)):
        near = np.sort(d[i][(d[i] > 0) & (d[i] <= radius[i])])[:max_neighbors]
        if len(near) > min_neighbors:
            mean[i] = near.mean()
    finite = np.isfinite(mean)
    if finite.sum() < 2:
        return finite
    s_th = mean[finite].mean() + c_th * mean[finite].std(ddof=1)
    return finite & (mean <= s_th * ranges * r_th)


def _clustered_cloud(seed: int, n: int = 300) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-3, 3, (6, 3)) + [6.0, 0.0, 0.0]
    points = centres[rng.integers(0, 6, n)] + rng.normal(0, 0.06, (n, 3))
    points[:20] = rng.uniform(-3, 3, (20, 3)) + [6.0, 0.0, 0.0]  # scattered
    points[20:24] = points[24:28]  # duplicates
    return points


@pytest.mark.parametrize("params", [
    dict(radius_m=0.05, radius_per_m=0.0, min_neighbors=6, max_neighbors=32, c_th=0.4,
         r_th=0.45),
    dict(radius_m=0.08, radius_per_m=0.02, min_neighbors=3, max_neighbors=5, c_th=1.5,
         r_th=0.2),
    dict(radius_m=0.1, radius_per_m=0.0, min_neighbors=2, max_neighbors=8, c_th=-0.5,
         r_th=0.3),
])
def test_doscor_equals_equation_5_written_out(params):
    points = _clustered_cloud(11)
    ranges = np.linalg.norm(points, axis=1)
    keep = doscor_keep(points, ranges, **params)
    expected = _doscor_reference(points, ranges, **params)
    assert 0 < keep.sum() < len(points)
    np.testing.assert_array_equal(keep, expected)


@pytest.mark.parametrize("k, std_ratio, max_distance_m", [(20, 2.0, np.inf), (5, 0.5, 0.1),
                                                           (8, 1.0, 0.3)])
def test_sor_equals_its_definition_written_out(k, std_ratio, max_distance_m):
    """Open3D's SOR: mean distance to the k nearest points, the point itself included, a
    neighbour beyond the bound counting at it; keep m_i <= mu + std_ratio sigma (ddof 1)."""
    points = _clustered_cloud(12)
    d = np.minimum(np.sort(_pairwise(points), axis=1)[:, :k], max_distance_m)
    mean = d.mean(axis=1)
    expected = mean <= mean.mean() + std_ratio * mean.std(ddof=1)
    keep = sor_keep(points, k=k, std_ratio=std_ratio, max_distance_m=max_distance_m)
    assert 0 < keep.sum() < len(points)
    np.testing.assert_array_equal(keep, expected)
    few = points[:k - 1]
    assert sor_keep(few, k=k).all()  # fewer than k points: nothing to compare
    from smokeclean.filters.statistical import Moments

    # three points, k = 5, moments given: the two missing neighbours count at the bound
    three = np.array([[5.0, 0.0, 0.0], [5.1, 0.0, 0.0], [5.0, 0.1, 0.0]])
    padded = sor_keep(three, k=5, max_distance_m=1.0, moments=Moments.fixed(0.5, 0.01))
    d3 = np.minimum(np.sort(_pairwise(three), axis=1), 1.0)
    m3 = np.c_[d3, np.ones((3, 2))].mean(axis=1)  # 0.44 to 0.45
    np.testing.assert_array_equal(padded, m3 <= 0.5 + 2.0 * 0.01)
    assert padded.all()


@pytest.mark.parametrize("k, std_mul, range_mul, max_distance_m", [
    (4, 0.01, 0.05, np.inf), (6, 1.0, 0.08, 0.2), (3, -0.5, 0.3, 0.05)])
def test_dsor_equals_its_definition_written_out(k, std_mul, range_mul, max_distance_m):
    """DSOR: m_i = mean distance to the k nearest others within the bound, duplicates among
    them left out (inf when none is left); T = mu + std_mul sigma (ddof 1) over the finite m_i;
    keep m_i <= T range_mul r_i."""
    points = _clustered_cloud(15)
    ranges = np.linalg.norm(points, axis=1)
    nearest = np.sort(_pairwise(points), axis=1)[:, 1:k + 1]
    nearest[(nearest == 0) | (nearest > max_distance_m)] = np.inf
    counts = np.isfinite(nearest).sum(axis=1)
    mean = np.full(len(points), np.inf)
    mean[counts > 0] = np.where(np.isfinite(nearest), nearest, 0).sum(axis=1)[counts > 0] \
        / counts[counts > 0]
    finite = mean[np.isfinite(mean)]
    threshold = finite.mean() + std_mul * finite.std(ddof=1)
    expected = mean <= threshold * range_mul * ranges
    keep = dsor_keep(points, ranges, k=k, std_mul=std_mul, range_mul=range_mul,
                     max_distance_m=max_distance_m)
    assert 0 < keep.sum() < len(points)
    np.testing.assert_array_equal(keep, expected)


def test_dsor_with_moments_given_tests_even_a_tiny_input():
    """Moments from elsewhere (a map's pooled values) apply to a tile of k points or fewer."""
    from smokeclean.filters.statistical import Moments

    points = np.array([[5.0, 0, 0], [5.1, 0, 0], [5.0, 0.3, 0]])
    ranges = np.linalg.norm(points, axis=1)
    # k = 2: m = 0.2, 0.208, 0.308; T = 5 (given) -> bound 5 * 0.01 * r = about 0.25 m
    keep = dsor_keep(points, ranges, k=2, std_mul=0.0, range_mul=0.01,
                     moments=Moments.fixed(5.0, 0.0))
    m = np.array([0.2, (0.1 + np.hypot(0.1, 0.3)) / 2, (0.3 + np.hypot(0.1, 0.3)) / 2])
    np.testing.assert_array_equal(keep, m <= 5.0 * 0.01 * ranges)
    np.testing.assert_array_equal(keep, [True, True, False])


def test_statistical_filters_on_tiny_inputs_return_bool_masks_and_queries_select():
    from smokeclean.filters.statistical import doscor_distances, dsor_distances, sor_distances

    empty = np.zeros((0, 3))
    for keep in (doscor_keep(empty, np.zeros(0)), sor_keep(empty), dsor_keep(empty, np.zeros(0))):
        assert keep.dtype == bool and keep.shape == (0,)
    few = _clustered_cloud(13)[:5]
    for keep in (sor_keep(few, k=20), dsor_keep(few, np.linalg.norm(few, axis=1), k=8)):
        assert keep.dtype == bool and keep.all()
    points = _clustered_cloud(14)
    ranges = np.linalg.norm(points, axis=1)
    picks = np.array([3, 50, 120, 299])
    np.testing.assert_array_equal(
        doscor_distances(points, ranges, radius_m=0.1, radius_per_m=0.02, queries=picks),
        doscor_distances(points, ranges, radius_m=0.1, radius_per_m=0.02)[picks])
    np.testing.assert_array_equal(sor_distances(points, k=6, queries=picks),
                                  sor_distances(points, k=6)[picks])
    np.testing.assert_array_equal(dsor_distances(points, k=6, queries=picks),
                                  dsor_distances(points, k=6)[picks])


def test_doscor_with_exactly_two_dense_points_applies_the_threshold():
    """Two points 0.01 m apart at 5 m: m = 0.01 for both, sigma 0, s_th = mu = 0.01; with
    r_th 0.1, d_th = 0.01 x 5 x 0.1 = 0.005 < m: both go (two values are enough moments)."""
    points = np.array([[5.0, 0, 0], [5.01, 0, 0]])
    ranges = np.linalg.norm(points, axis=1)
    keep = doscor_keep(points, ranges, radius_m=0.05, min_neighbors=0, c_th=0.0, r_th=0.1)
    assert keep.tolist() == [False, False]
    keep = doscor_keep(points, ranges, radius_m=0.05, min_neighbors=0, c_th=0.0, r_th=1.0)
    assert keep.tolist() == [True, True]  # d_th = 0.05 >= m
