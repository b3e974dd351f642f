"""Free-space carving on crafted scenes: a floor (z = 0) and a wall (x = 15 m) seen by a sensor
about 1 m above the floor from nine poses, and a ball of returns in front of the wall in the
first scan only (aerosol that drifted away)."""

from __future__ import annotations

import numpy as np
import pytest

from smokeclean.cloud import Cloud
from smokeclean.errors import ConfigError, InputError
from smokeclean.maps.carve import (
    CarveConfig,
    carve_map,
    free_space_counts,
    transient_mask,
    voxel_keys,
    world_scans,
)

WALL_X_M = 15.0
BALL_CENTRE_M = np.array([6.0, 0.0, 1.0])
BALL_RADIUS_M = 0.4
# A short trajectory: x, y and height vary a little, as a robot's do.
ORIGINS_M = np.column_stack([np.linspace(-1.0, 1.0, 9), 1.6 * np.sin(np.arange(9) * 2.1),
                             1.0 + 0.05 * np.cos(np.arange(9) * 1.3)])


def beam_directions() -> np.ndarray:
    """Unit beams: azimuth -40..40 deg every 0.5 deg, elevation -20..6 deg every 1 deg."""
    azimuth = np.deg2rad(np.arange(-40.0, 40.01, 0.5))
    elevation = np.deg2rad(np.arange(-20.0, 6.01, 1.0))
    az, el = np.meshgrid(azimuth, elevation)
    return np.column_stack([(np.cos(el) * np.cos(az)).ravel(), (np.cos(el) * np.sin(az)).ravel(),
                            np.sin(el).ravel()])


def cast(origin: np.ndarray, ball: bool) -> tuple[np.ndarray, np.ndarray]:
    """World-frame endpoints of every beam from ``origin`` that hits the floor, the wall or (if
    ``ball``) the ball, and whether each one is on the ball."""
    d = beam_directions()
    with np.errstate(divide="ignore"):
        t_wall = np.where(d[:, 0] > 0, (WALL_X_M - origin[0]) / d[:, 0], np.inf)
        t_floor = np.where(d[:, 2] < 0, -origin[2] / d[:, 2], np.inf)
    t_m = np.minimum(t_wall, t_floor)
    on_ball = np.zeros(len(d), dtype=bool)
    if ball:
        to_centre = BALL_CENTRE_M - origin
        b = d @ to_centre
        disc = b ** 2 - (to_centre @ to_centre - BALL_RADIUS_M ** 2)
        t_ball = np.where(disc > 0, b - np.sqrt(np.maximum(disc, 0)), np.inf)
        on_ball = t_ball < t_m
        t_m = np.minimum(t_m, t_ball)
    hit = np.isfinite(t_m)
    return origin + d[hit] * t_m[hit, None], on_ball[hit]


def scene(ball: bool = True):
    """(world scans [(origin, endpoints)], map points, map labels 0 wall, 1 floor, 2 ball):
    the map keeps the first point per 0.1 m voxel, as a SLAM map would."""
    scans, labels = [], []
    for i, origin in enumerate(ORIGINS_M):
        endpoints, on_ball = cast(origin, ball and i == 0)
        scans.append((origin, endpoints))
        labels.append(np.where(on_ball, 2, np.where(endpoints[:, 2] < 1e-6, 1, 0)))
    xyz = np.concatenate([e for _, e in scans])
    _, first = np.unique(voxel_keys(xyz, 0.1), return_index=True)
    first.sort()
    return scans, xyz[first], np.concatenate(labels)[first]


@pytest.fixture(scope="module")
def counted():
    scans, xyz, labels = scene()
    free, hits = free_space_counts(xyz, scans)
    return scans, xyz, labels, free, hits


def test_wall_seen_from_several_poses_is_kept(counted):
    _, _, labels, free, hits = counted
    wall = labels == 0
    assert wall.sum() > 1000
    assert not transient_mask(free[wall], hits[wall]).any()
    assert (hits[wall] >= 1).all()


def test_ground_seen_at_grazing_angles_is_kept(counted):
    _, xyz, labels, free, hits = counted
    floor = labels == 1
    grazing = floor & (xyz[:, 0] > 8.0)  # seen at 7 degrees or less
    assert grazing.sum() > 200
    assert not transient_mask(free[floor], hits[floor]).any()


def test_ball_that_later_scans_see_through_is_removed(counted):
    _, _, labels, free, hits = counted
    ball = labels == 2
    assert ball.sum() > 40
    assert transient_mask(free[ball], hits[ball]).all()
    assert (hits[ball] == 1).all() and (free[ball] >= 3).all()


def test_point_behind_the_wall_is_kept(counted):
    scans, xyz = counted[:2]
    behind = np.array([[WALL_X_M + 1.0, 0.0, 1.0], [WALL_X_M + 0.5, 2.0, 2.0]])
    free, hits = free_space_counts(np.vstack([xyz, behind]), scans)
    assert (free[-2:] == 0).all() and (hits[-2:] == 0).all()
    assert not transient_mask(free[-2:], hits[-2:]).any()


def test_without_the_scans_that_see_through_the_ball_stays():
    scans, xyz, labels = scene()
    free, hits = free_space_counts(xyz, scans[:1])
    ball = labels == 2
    assert (free[ball] == 0).all() and (hits[ball] == 1).all()
    assert not transient_mask(free, hits).any()


def test_a_scan_never_passes_through_its_own_returns():
    scans, _, _ = scene()
    for origin, endpoints in scans:
        free, hits = free_space_counts(endpoints, [(origin, endpoints)])
        assert (free == 0).all() and (hits == 1).all()


def test_chunking_does_not_change_the_result(counted):
    scans, xyz, _, free, hits = counted
    small_free, small_hits = free_space_counts(xyz, iter(scans), chunk_samples=997)
    assert np.array_equal(small_free, free) and np.array_equal(small_hits, hits)


def test_map_order_and_non_finite_points(counted):
    scans, xyz, _, free, hits = counted
    order = np.random.default_rng(0).permutation(len(xyz))
    with_nan = np.vstack([xyz[order], [[np.nan, 0.0, 0.0]]])
    shuffled_free, shuffled_hits = free_space_counts(with_nan, scans)
    assert np.array_equal(shuffled_free[:-1], free[order])
    assert np.array_equal(shuffled_hits[:-1], hits[order])
    assert shuffled_free[-1] == 0 and shuffled_hits[-1] == 0


def test_no_return_endpoints_are_left_out(counted):
    scans, xyz, _, free, hits = counted
    padded = [(o, np.vstack([e, [[np.nan] * 3, o, [np.inf, 0.0, 0.0]]])) for o, e in scans]
    padded_free, padded_hits = free_space_counts(xyz, padded)
    assert np.array_equal(padded_free, free) and np.array_equal(padded_hits, hits)


def test_empty_inputs():
    scans, xyz, _ = scene()
    free, hits = free_space_counts(np.zeros((0, 3)), scans)
    assert free.shape == hits.shape == (0,) and free.dtype == np.int64
    free, hits = free_space_counts(xyz, [])
    assert not free.any() and not hits.any() and free.shape == (len(xyz),)
    free, hits = free_space_counts(xyz, [(ORIGINS_M[0], np.zeros((0, 3)))])
    assert not free.any() and not hits.any()
    assert transient_mask(np.zeros(0, int), np.zeros(0, int)).shape == (0,)


def test_transient_rule_known_answers():
    free = np.array([0, 2, 3, 3, 10, 5])
    hits = np.array([0, 0, 0, 12, 40, 30])
    assert transient_mask(free, hits, min_free=3, min_ratio=0.2).tolist() == \
        [False, False, True, True, True, False]
    assert transient_mask(free, hits, min_free=2, min_ratio=0.5).tolist() == \
        [False, True, True, False, False, False]


def _rotation_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_carve_map_transforms_sensor_frame_scans(counted):
    scans, xyz, labels, free, hits = counted
    poses = np.tile(np.eye(4), (len(scans), 1, 1))
    clouds = []
    for i, (origin, endpoints) in enumerate(scans):
        poses[i, :3, :3] = _rotation_z(0.3 * i - 0.5)
        poses[i, :3, 3] = origin
        local = (endpoints - origin) @ poses[i, :3, :3]
        clouds.append(Cloud.from_arrays(local.astype(np.float32)))
    result = carve_map(Cloud.from_arrays(xyz), clouds, poses)
    transient = result.smoke_mask
    assert transient.dtype == bool and transient.shape == (len(xyz),)
    assert result.scans == len(scans) and not result.warnings
    assert transient[labels == 2].all() and not transient[labels != 2].any()
    assert np.array_equal(transient, transient_mask(free, hits))


def test_world_scans_round_trip():
    pose = np.eye(4)
    pose[:3, :3] = _rotation_z(1.0)
    pose[:3, 3] = [1.0, 2.0, 3.0]
    local = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, -1.0]])
    (origin, world), = world_scans([Cloud.from_arrays(local)], pose[None])
    assert np.allclose(origin, [1.0, 2.0, 3.0])
    assert np.allclose((world - origin) @ pose[:3, :3], local)


@pytest.mark.parametrize("options, match", [
    ({"voxel_m": 0.0}, "voxel_m"), ({"voxel_m": np.nan}, "voxel_m"),
    ({"end_margin_m": -1.0}, "end_margin_m"), ({"max_range_m": 0.0}, "max_range_m"),
    ({"pass_radius_m": np.inf}, "pass_radius_m"), ({"surface_margin_m": "1"}, "surface_margin"),
    ({"dilation_voxels": 4}, "dilation_voxels"), ({"dilation_voxels": 1.5}, "dilation_voxels"),
    ({"chunk_samples": 0}, "chunk_samples"),
])
def test_bad_options_are_config_errors(options, match):
    with pytest.raises(ConfigError, match=match):
        free_space_counts(np.zeros((1, 3)), [], **options)


def test_bad_rule_and_unknown_options():
    with pytest.raises(ConfigError, match="min_free"):
        transient_mask(np.zeros(1), np.zeros(1), min_free=0)
    with pytest.raises(ConfigError, match="min_ratio"):
        transient_mask(np.zeros(1), np.zeros(1), min_ratio=1.5)
    from smokeclean.config import resolve

    with pytest.raises(ConfigError, match="unknown option 'carve.voxel'"):
        resolve(None, {"carve": {"voxel": 0.2}})
    with pytest.raises(ConfigError, match="carve.min_ratio"):
        resolve(None, None, {"carve.min_ratio": -1})
    assert resolve(None, None, {"carve.min_free": 2})[1].carve == CarveConfig(min_free=2)


def test_bad_inputs_are_input_errors():
    cloud = Cloud.from_arrays(np.zeros((1, 3)))
    with pytest.raises(InputError, match="map points"):
        free_space_counts(np.zeros((4, 2)), [])
    with pytest.raises(InputError, match="origin"):
        free_space_counts(np.zeros((1, 3)), [(np.array([0.0, np.nan, 0.0]), np.zeros((1, 3)))])
    with pytest.raises(InputError, match="endpoints"):
        free_space_counts(np.zeros((1, 3)), [(np.zeros(3), np.zeros(3))])
    with pytest.raises(InputError, match="poses of shape"):
        carve_map(cloud, [cloud, cloud], np.eye(4)[None])
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[1, 0, 3] = np.nan
    with pytest.raises(InputError, match="pose 1 .of 2. holds NaN"):
        carve_map(cloud, [cloud, cloud], poses)
    with pytest.raises(InputError, match="km from the origin"):
        free_space_counts(np.array([[1e6, 0.0, 0.0]]), [])
    with pytest.raises(InputError, match="free counts"):
        transient_mask(np.zeros(2), np.zeros(3))
