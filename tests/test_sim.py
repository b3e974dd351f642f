"""The LiDAR simulator: determinism, ground truth, intensity models against the real figures,
outdoor scenes, snow and dust, sessions, CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial import cKDTree

import smokeclean
from smokeclean.cloud import Cloud
from smokeclean.errors import ConfigError, OutputError
from smokeclean.sim import (
    AEROSOL_SOURCES,
    ENVIRONMENT_SOURCES,
    INTENSITY_MODELS,
    LABEL_AEROSOL,
    LABEL_ENVIRONMENT,
    LABEL_OBJECT,
    OBJECT_SOURCES,
    SCENES,
    SENSORS,
    SOURCE_DUST,
    SOURCE_HOSE,
    SOURCE_SNOW,
    SOURCE_TYRE,
    codes,
    parse_aerosol,
    simulate_scan,
    simulate_session,
    write_session,
)
from smokeclean.sim.aerosol import AerosolModel
from smokeclean.sim.scene import build_scene
from smokeclean.sim.sensors import VLP32C_ELEVATIONS_DEG
from smokeclean.sim.stats import cloud_stats, intensity_stats

FIELDS = {"x": np.float32, "y": np.float32, "z": np.float32, "intensity": np.float32,
          "ring": np.uint16, "t": np.float32, "label": np.uint8, "source": np.uint8}
REAL_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"

# Objects each scene holds (every one must be seen from the start pose).
SCENE_SOURCES = {
    "tunnel": {codes.SOURCE_ROCK, codes.SOURCE_FLOOR, codes.SOURCE_PERSON, codes.SOURCE_POLE,
               codes.SOURCE_PIPE, codes.SOURCE_CRATE, codes.SOURCE_TYRE, codes.SOURCE_HOSE,
               codes.SOURCE_SIGN},
    "yard": {codes.SOURCE_GROUND, codes.SOURCE_BERM, codes.SOURCE_VEHICLE, codes.SOURCE_TYRE,
             codes.SOURCE_POLE, codes.SOURCE_PERSON},
    "road": {codes.SOURCE_ROAD, codes.SOURCE_KERB, codes.SOURCE_BUILDING, codes.SOURCE_VEHICLE,
             codes.SOURCE_TYRE, codes.SOURCE_POLE, codes.SOURCE_SIGN, codes.SOURCE_PERSON},
}
SCENE_SOURCES["junction"] = SCENE_SOURCES["tunnel"]


@pytest.fixture(scope="module")
def smoky():
    return simulate_scan("vlp16", "tunnel", "smoke+dust", seed=3)


@pytest.fixture(scope="module")
def clear():
    return {scene: simulate_scan("vlp16", scene, "none", seed=3) for scene in SCENES}


@pytest.fixture(scope="module")
def yard_dust():
    """The real mine-dust frames' sensor (a 32-beam Velodyne) in the yard."""
    return simulate_scan("hdl32", "yard", "dust", seed=15)


@pytest.fixture(scope="module")
def road_snow():
    return simulate_scan("vlp32c", "road", "snow", seed=16)


@pytest.fixture(scope="module")
def ouster_yard():
    return simulate_scan("hdl32", "yard", "dust", seed=15, intensity_model="ouster")


@pytest.fixture(scope="module")
def session():
    return simulate_session("vlp16", "tunnel", "smoke", frames=4, speed_mps=1.5, rate_hz=10, seed=1)


def _classes(cloud):
    aerosol = cloud.fields["label"] == LABEL_AEROSOL
    return cloud.fields["intensity"].astype(np.float64), aerosol


# --------------------------------------------------------------------------------------------
# determinism and ground truth


def test_same_seed_same_arrays_other_seed_differs(smoky):
    again = simulate_scan("vlp16", "tunnel", "smoke+dust", seed=3)
    assert list(again.fields) == list(smoky.fields)
    for name in smoky.fields:
        np.testing.assert_array_equal(again.fields[name], smoky.fields[name])
    other = simulate_scan("vlp16", "tunnel", "smoke+dust", seed=4)
    assert len(other) != len(smoky) or not np.array_equal(other.fields["x"], smoky.fields["x"])


def test_intensity_model_changes_intensities_and_nothing_in_the_fields(yard_dust, ouster_yard):
    """The model is chosen by the call only: the cloud carries the same fields either way."""
    assert {k: v.dtype for k, v in yard_dust.fields.items()} == \
        {k: v.dtype for k, v in ouster_yard.fields.items()}
    assert not np.array_equal(yard_dust.fields["intensity"][:1000],
                              ouster_yard.fields["intensity"][:1000])
    velodyne = simulate_scan("hdl32", "yard", "dust", seed=15, intensity_model="velodyne")
    np.testing.assert_array_equal(velodyne.fields["intensity"], yard_dust.fields["intensity"])


@pytest.mark.parametrize("sensor", ["vlp16", "hdl32", "vlp32c"])
def test_fields_dtypes_and_rings(sensor, smoky, yard_dust, road_snow):
    cloud = {"vlp16": smoky, "hdl32": yard_dust, "vlp32c": road_snow}[sensor]
    assert {k: v.dtype for k, v in cloud.fields.items()} == \
        {k: np.dtype(v) for k, v in FIELDS.items()}
    ring = cloud.fields["ring"]
    assert ring.min() == 0 and ring.max() == SENSORS[sensor].beams - 1
    assert np.all(np.isfinite(cloud.positions))
    ranges = np.linalg.norm(cloud.positions, axis=1)
    assert ranges.min() >= SENSORS[sensor].min_range_m - 1e-4
    assert ranges.max() <= SENSORS[sensor].max_range_m + 1.0


def test_vlp32c_beams_follow_its_elevation_table(road_snow):
    p = road_snow.positions
    elevation = np.degrees(np.arcsin(p[:, 2] / np.linalg.norm(p, axis=1)))
    ring = road_snow.fields["ring"]
    seen = np.unique(ring)
    per_ring = np.array([np.median(elevation[ring == k]) for k in seen])
    np.testing.assert_allclose(per_ring, np.array(VLP32C_ELEVATIONS_DEG)[seen], atol=0.01)


def test_labels_match_sources(smoky, clear, yard_dust, road_snow):
    for cloud in (smoky, yard_dust, road_snow, *clear.values()):
        label, source = cloud.fields["label"], cloud.fields["source"]
        assert np.array_equal(label == LABEL_AEROSOL, np.isin(source, AEROSOL_SOURCES))
        assert np.array_equal(label == LABEL_OBJECT, np.isin(source, OBJECT_SOURCES))
        assert np.array_equal(label == LABEL_ENVIRONMENT, np.isin(source, ENVIRONMENT_SOURCES))


def test_no_aerosol_gives_no_aerosol_points(clear):
    for cloud in clear.values():
        assert not np.any(cloud.fields["label"] == LABEL_AEROSOL)


@pytest.mark.parametrize("scene", SCENES)
def test_every_object_of_the_scene_is_seen(clear, scene):
    seen = set(np.unique(clear[scene].fields["source"]).tolist())
    assert SCENE_SOURCES[scene] <= seen


def test_outdoor_scenes_have_open_sky(clear):
    """The top beam (+15 degrees) returns on every column in a drift, on few outdoors."""
    def top_ring_share(cloud):
        return np.mean(cloud.fields["ring"] == 15) * len(cloud) / SENSORS["vlp16"].columns

    assert top_ring_share(clear["tunnel"]) > 0.99
    assert top_ring_share(clear["yard"]) < 0.5 and top_ring_share(clear["road"]) < 0.7


@pytest.mark.parametrize("scene,aerosol,message", [
    ("tunnel", "snow", "snow falls only outdoors"),
    ("yard", "haze", "haze is the thin haze of a mine drift"),
])
def test_unsupported_combinations_are_config_errors(scene, aerosol, message):
    with pytest.raises(ConfigError, match=message):
        simulate_scan("vlp16", scene, aerosol)


def test_bad_values_are_config_errors():
    with pytest.raises(ConfigError, match="sensor"):
        simulate_scan("hdl64", "tunnel", "none")
    with pytest.raises(ConfigError, match="scene"):
        simulate_scan("vlp16", "cave", "none")
    with pytest.raises(ConfigError, match="aerosol 'fog'"):
        parse_aerosol("smoke+fog")
    with pytest.raises(ConfigError, match="seed"):
        simulate_scan("vlp16", "tunnel", "none", seed=-1)
    with pytest.raises(ConfigError, match="intensity model 'kitti'.*velodyne, ouster, legacy"):
        simulate_scan("vlp16", "tunnel", "none", intensity_model="kitti")
    assert parse_aerosol("none") == ()
    assert parse_aerosol("dust+smoke+dust") == ("dust", "smoke")
    assert parse_aerosol("snow") == ("snow",)


# --------------------------------------------------------------------------------------------
# intensity models against the real figures (../shared/FACTS.md, "Real aerosol returns")


def test_stats_of_a_crafted_cloud():
    xyz = np.array([[3.0, 0, 0], [0, 4.0, 0], [30.0, 0, 0], [0, 0, 12.0], [5.0, 0, 0]])
    s = intensity_stats(xyz, np.array([0.0, 2.0, 10.0, 20.0, 1.0]), np.array([1, 1, 0, 2, 0]))
    assert s.points == 5 and s.aerosol_share == 0.4 and s.integer
    assert s.aerosol_p50 == 1.0 and s.aerosol_zero == 0.5
    assert s.env_p50 == 10.0 and s.env_zero == 0.0 and s.env_at_most_2 == pytest.approx(1 / 3)
    assert s.env_at_most_aerosol_p50 == pytest.approx(1 / 3)
    assert s.aerosol_range_p50_m == 3.5 and s.aerosol_within_6_m == 1.0
    assert s.env_p50_by_range[0] == 1.0 and s.env_p50_by_range[1] == 20.0


def test_velodyne_dust_in_the_yard_matches_the_real_mine_dust(yard_dust):
    """Real mine dust (5 frames): aerosol p50 1-2, p90 4, 6-14 % exact zeros; environment p5 4,
    p50 23-27, 3 % at or below 2 counts."""
    s = cloud_stats([yard_dust])
    assert s.integer
    assert 1 <= s.aerosol_p50 <= 3 and 3 <= s.aerosol_p90 <= 6
    assert 0.02 <= s.aerosol_zero <= 0.25
    assert 2 <= s.env_p5 <= 8 and 18 <= s.env_p50 <= 32
    assert 0.001 <= s.env_zero <= 0.02 and 0.01 <= s.env_at_most_2 <= 0.08
    assert 0.02 <= s.aerosol_share <= 0.15


def test_velodyne_snow_on_the_road_matches_the_real_snow(road_snow):
    """Real falling snow (8 frames): >= 90 % of flakes exactly 0; environment p5 1, p50 8-12,
    3-4.5 % exactly 0, 10-18 % at or below 2."""
    s = cloud_stats([road_snow])
    assert s.integer
    assert s.aerosol_p50 == 0 and s.aerosol_zero >= 0.9
    assert s.env_p5 <= 2 and 6 <= s.env_p50 <= 14
    assert 0.01 <= s.env_zero <= 0.08 and 0.08 <= s.env_at_most_2 <= 0.25
    assert 0.03 <= s.aerosol_share <= 0.12


def test_velodyne_intensities_do_not_fall_with_range(road_snow, yard_dust):
    """Calibrated reflectivity: the environment median is about the same near and far."""
    for cloud in (road_snow, yard_dust):
        near, mid, far, _ = cloud_stats([cloud]).env_p50_by_range
        assert 0.5 < far / near < 2.0 and 0.5 < mid / near < 2.0


def test_velodyne_smoke_in_the_tunnel_sits_on_the_low_tail(smoky, clear):
    intensity, aerosol = _classes(smoky)
    assert np.all(intensity == np.round(intensity)) and intensity.max() <= 255
    assert np.median(intensity[aerosol]) <= 3 and np.mean(intensity[aerosol] == 0) > 0.05
    assert 8 <= np.median(intensity[~aerosol]) <= 30
    # Aerosol returns overlap dark rubber: one intensity threshold cannot separate them.
    source = clear["tunnel"].fields["source"]
    rubber = clear["tunnel"].fields["intensity"][np.isin(source, (SOURCE_TYRE, SOURCE_HOSE))]
    assert np.median(rubber) <= 3
    assert np.mean(intensity[aerosol] <= np.percentile(rubber, 90)) > 0.5


def test_ouster_reports_photon_counts_that_fall_with_range(ouster_yard):
    intensity, aerosol = _classes(ouster_yard)
    assert np.all(intensity == np.round(intensity)) and intensity.max() <= 65535
    assert intensity.max() > 1000  # 16-bit scale, not 0-255
    s = cloud_stats([ouster_yard])
    near, mid, far, farthest = s.env_p50_by_range
    assert near > mid > far > farthest and near > 4 * far
    assert s.env_zero > 0.002  # far and grazing ground
    # The aerosol is dim for its range: below the surfaces in the same band.
    ranges = np.linalg.norm(ouster_yard.positions, axis=1)
    band = (ranges > 2) & (ranges < 6)
    assert np.median(intensity[aerosol]) < 0.5 * np.median(intensity[band & ~aerosol])


def test_ouster_snow_is_mostly_zero_photons():
    cloud = simulate_scan("os1-64", "road", "snow", seed=2)
    intensity, aerosol = _classes(cloud)
    assert np.all(intensity == np.round(intensity))
    assert np.mean(intensity[aerosol] == 0) > 0.3 and np.median(intensity[aerosol]) <= 2
    assert np.mean(intensity[~aerosol] == 0) > 0.005


def test_legacy_model_is_continuous_and_scaled_by_the_sensor():
    ouster = simulate_scan("os1-64", "tunnel", "none", seed=0, intensity_model="legacy")
    assert ouster.fields["ring"].max() == 63
    intensity = ouster.fields["intensity"]
    assert np.median(intensity) > 60  # 0..~4000 scale, not 0..255
    assert not np.all(intensity == np.round(intensity)) and intensity.min() > 0
    assert len(ouster) > 0.95 * SENSORS["os1-64"].n_beams
    assert set(INTENSITY_MODELS) == {"velodyne", "ouster", "legacy"}


@pytest.mark.skipif(not REAL_DATA.is_dir(), reason="the real labelled frames are not here")
@pytest.mark.parametrize("folder,fixture", [("real-dust", "yard_dust"), ("real-snow", "road_snow")])
def test_simulated_figures_are_near_the_real_frames(folder, fixture, request):
    real = cloud_stats(smokeclean.load(p) for p in sorted((REAL_DATA / folder).glob("*.pcd")))
    sim = cloud_stats([request.getfixturevalue(fixture)])
    assert abs(sim.aerosol_p50 - real.aerosol_p50) <= 1
    assert abs(sim.aerosol_p90 - real.aerosol_p90) <= 2
    assert abs(sim.aerosol_zero - real.aerosol_zero) <= 0.1
    assert abs(sim.env_p5 - real.env_p5) <= 2
    assert abs(sim.env_p50 - real.env_p50) <= max(3.0, 0.3 * real.env_p50)
    assert abs(sim.env_zero - real.env_zero) <= 0.02
    assert abs(sim.env_at_most_2 - real.env_at_most_2) <= 0.06
    assert abs(sim.aerosol_range_p50_m - real.aerosol_range_p50_m) <= 0.6
    assert abs(sim.aerosol_within_11_m - real.aerosol_within_11_m) <= 0.05


# --------------------------------------------------------------------------------------------
# aerosols


def test_snow_is_isolated_flakes_two_to_twenty_metres_out(road_snow):
    snow = road_snow.fields["source"] == SOURCE_SNOW
    ranges = np.linalg.norm(road_snow.positions[snow], axis=1)
    assert snow.sum() > 1000
    assert ranges.min() >= 2.0 - 0.1 and ranges.max() <= 20.0 + 0.1
    assert np.mean(ranges <= 11.0) >= 0.85 and 5.5 < np.median(ranges) < 7.5
    # Point-like: a flake's nearest other point is far compared with the beam spacing there.
    distance, _ = cKDTree(road_snow.positions).query(road_snow.positions[snow], k=2)
    assert np.median(distance[:, 1]) > 0.15


def test_yard_dust_is_dense_and_two_to_six_metres_from_the_sensor(yard_dust):
    dust = yard_dust.fields["source"] == SOURCE_DUST
    ranges = np.linalg.norm(yard_dust.positions[dust], axis=1)
    assert dust.sum() > 1000
    assert np.mean((ranges >= 2.0) & (ranges <= 6.5)) > 0.97
    assert 3.0 < np.median(ranges) < 5.0
    # Dense: most dust points have another return within a few centimetres.
    distance, _ = cKDTree(yard_dust.positions).query(yard_dust.positions[dust], k=2)
    assert np.median(distance[:, 1]) < 0.05


def test_drone_dust_stays_near_the_sensor(smoky):
    dust = smoky.fields["source"] == SOURCE_DUST
    ranges = np.linalg.norm(smoky.positions[dust], axis=1)
    assert dust.sum() > 100
    assert np.median(ranges) < 3.0


@pytest.mark.parametrize("model,lo,hi", [("velodyne", 0.005, 0.4), ("legacy", 0.01, 0.4)])
def test_smoke_alone(model, lo, hi):
    cloud = simulate_scan("vlp16", "tunnel", "smoke", seed=0, intensity_model=model)
    label = cloud.fields["label"]
    assert lo < np.mean(label == LABEL_AEROSOL) < hi
    assert set(np.unique(cloud.fields["source"][label == LABEL_AEROSOL]).tolist()) == \
        {codes.SOURCE_SMOKE}


def test_thin_haze_returns_only_in_the_legacy_model():
    """Haze of a few thousandths per metre backscatters too little for a realistic echo."""
    legacy = simulate_scan("vlp16", "tunnel", "haze", seed=0, intensity_model="legacy")
    assert 0.002 < np.mean(legacy.fields["label"] == LABEL_AEROSOL) < 0.1
    velodyne = simulate_scan("vlp16", "tunnel", "haze", seed=0)
    assert not np.any(velodyne.fields["label"] == LABEL_AEROSOL)


def _field(fields, source):
    return next(f for f in fields if f.source == source)


def test_smoke_drifts_and_dust_is_drawn_anew_every_frame():
    scene = build_scene("tunnel", np.random.default_rng(0))
    seeds = np.random.SeedSequence(2)
    model = AerosolModel(("smoke", "dust"), scene, np.random.default_rng(1), seeds)
    pose = scene.pose(0.0)
    first, later = model.fields(0.0, pose, frame=0), model.fields(2.0, pose, frame=1)
    centres = []
    for fields in (first, later):
        grid = _field(fields, codes.SOURCE_SMOKE)
        idx = np.column_stack(np.nonzero(grid.values))
        weight = grid.values[tuple(idx.T)]
        centres.append(((grid.origin + (idx + 0.5) * grid.voxel) * weight[:, None]).sum(0)
                       / weight.sum())
    drift = centres[1] - centres[0]
    assert 0.15 < drift[0] < 1.2 and abs(drift[2]) < 0.2    # the draught runs along the drift
    # Dust: the same ring around the sensor, but other puffs: the fields hardly correlate.
    probe = np.random.default_rng(0).uniform(pose[:3, 3] - 3, pose[:3, 3] + 3, (100000, 3))
    dust0 = _field(first, SOURCE_DUST).sample(probe)
    dust1 = _field(later, SOURCE_DUST).sample(probe)
    inside = (dust0 > 0) | (dust1 > 0)
    assert np.corrcoef(dust0[inside], dust1[inside])[0, 1] < 0.6
    # A frame's dust depends on the frame only, not on which frames were drawn before.
    fresh = AerosolModel(("smoke", "dust"), scene, np.random.default_rng(1), seeds)
    again = _field(fresh.fields(2.0, pose, frame=1), SOURCE_DUST).sample(probe)
    np.testing.assert_array_equal(again, dust1)


def test_session_dust_moves_with_the_sensor_and_changes_every_frame():
    run = simulate_session("hdl32", "yard", "dust", frames=3, speed_mps=0.0, rate_hz=10, seed=4)
    dust = [s.positions[s.fields["source"] == SOURCE_DUST] for s in run.scans]
    env = [s.positions[s.fields["label"] != LABEL_AEROSOL] for s in run.scans]
    assert all(len(d) > 500 for d in dust)
    near_dust, _ = cKDTree(dust[0]).query(dust[1])
    near_env, _ = cKDTree(env[0]).query(env[1])
    assert np.mean(near_dust < 0.05) < 0.5 and np.mean(near_env < 0.1) > 0.8
    assert {LABEL_AEROSOL, LABEL_ENVIRONMENT} <= set(np.unique(run.map.fields["label"]).tolist())


# --------------------------------------------------------------------------------------------
# sessions and files


def test_session_poses_advance_at_speed(session):
    assert len(session.scans) == len(session.poses) == len(session.times) == 4
    np.testing.assert_allclose(np.diff(session.times), 0.1)
    steps = np.linalg.norm(np.diff(session.poses[:, :3, 3], axis=0), axis=1)
    np.testing.assert_allclose(steps, 1.5 / 10, rtol=0.03)


def test_outdoor_session_follows_the_road():
    run = simulate_session("vlp16", "road", "snow", frames=2, speed_mps=10.0, rate_hz=10, seed=0)
    step = run.poses[1, :3, 3] - run.poses[0, :3, 3]
    assert step[0] == pytest.approx(1.0, abs=0.01) and abs(step[1]) < 1e-9
    assert run.poses[0, 2, 3] == pytest.approx(1.9, abs=0.1)   # on a car's roof
    assert all(np.any(s.fields["source"] == SOURCE_SNOW) for s in run.scans)


def test_scans_transformed_by_poses_land_on_the_map(session):
    tree = cKDTree(session.map.positions)
    for scan, pose in zip(session.scans, session.poses):
        world = scan.positions @ pose[:3, :3].T + pose[:3, 3]
        distance, _ = tree.query(world)
        assert np.quantile(distance, 0.99) < 0.1 * np.sqrt(3) + 1e-3
    assert set(session.map.fields) >= {"x", "y", "z", "intensity", "label", "source"}
    labels = np.concatenate([s.fields["label"] for s in session.scans])
    assert set(np.unique(session.map.fields["label"]).tolist()) == set(np.unique(labels).tolist())


def test_write_session_layout_and_refusal(session, tmp_path):
    folder = tmp_path / "run"
    write_session(session, folder)
    scans = sorted((folder / "scans").glob("*.pcd"))
    assert [p.name for p in scans] == [f"{i:06d}.pcd" for i in range(4)]
    lines = (folder / "poses.txt").read_text().splitlines()
    assert len(lines) == len(scans)
    tum = np.array([[float(v) for v in line.split()] for line in lines])
    assert tum.shape == (4, 8)
    np.testing.assert_allclose(tum[:, 1:4], session.poses[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(tum[:, 4:], axis=1), 1.0, atol=1e-6)
    back = smokeclean.load(scans[2])
    for name, values in session.scans[2].fields.items():
        np.testing.assert_array_equal(back.fields[name], values)
    assert len(smokeclean.load(folder / "map.pcd")) == len(session.map)
    with pytest.raises(OutputError, match="not empty"):
        write_session(session, folder)
    write_session(session, folder, overwrite=True)


def test_session_poses_file_holds_the_poses(session, tmp_path):
    from smokeclean.trajectories.text import read_poses

    back = read_poses(write_session(session, tmp_path / "s") / "poses.txt")
    np.testing.assert_allclose(back.poses, session.poses, atol=1e-9)
    np.testing.assert_allclose(back.times_s, session.times)


# --------------------------------------------------------------------------------------------
# CLI


def test_cli_names_match_the_library():
    from smokeclean.cli import sim_cmd

    assert sim_cmd.SENSOR_NAMES == tuple(SENSORS)
    assert sim_cmd.SCENE_NAMES == SCENES
    assert sim_cmd.INTENSITY_MODEL_NAMES == tuple(INTENSITY_MODELS)


def test_cli_scan_session_and_stats(tmp_path):
    from smokeclean.cli.sim_cmd import sim

    runner = CliRunner()
    out = tmp_path / "scan.pcd"
    result = runner.invoke(sim, ["scan", "--sensor", "hdl32", "--scene", "yard", "--aerosol",
                                 "dust", "--intensity-model", "ouster", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "points" in result.output and "% aerosol" in result.output
    back = smokeclean.load(out)
    assert len(back) > 10000 and back.fields["intensity"].max() > 255
    result = runner.invoke(sim, ["stats", str(out)])
    assert result.exit_code == 0, result.output
    table = cloud_stats([back])
    row = next(line for line in result.output.splitlines() if "aerosol_p50" in line)
    assert row.split("|")[2].strip() == f"{table.aerosol_p50:.4g}"
    result = runner.invoke(sim, ["scan", "--sensor", "hdl64", "-o", str(out)])
    assert result.exit_code == 2 and "vlp32c" in result.output
    result = runner.invoke(sim, ["scan", "--aerosol", "fog", "-o", str(out)])
    assert result.exit_code == 2 and "snow" in result.output
    result = runner.invoke(sim, ["scan", "--intensity-model", "kitti", "-o", str(out)])
    assert result.exit_code == 2 and "velodyne" in result.output
    result = runner.invoke(sim, ["scan", "--aerosol", "snow", "-o", str(tmp_path / "x.pcd")])
    assert result.exit_code == 1 and "snow falls only outdoors" in result.output
    assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "x.pcd").exists()
    folder = tmp_path / "s"
    args = ["session", "--frames", "2", "--aerosol", "none", "-o", str(folder)]
    assert runner.invoke(sim, args).exit_code == 0
    result = runner.invoke(sim, args)
    assert result.exit_code == 1 and "--overwrite" in result.output
    assert runner.invoke(sim, args + ["--overwrite"]).exit_code == 0


def test_cli_stats_needs_labels(tmp_path):
    from smokeclean.cli.sim_cmd import sim

    path = smokeclean.save(Cloud.from_arrays(np.ones((3, 3), np.float32),
                                             intensity=np.ones(3, np.float32)),
                           tmp_path / "unlabelled.pcd")
    result = CliRunner().invoke(sim, ["stats", str(path)])
    assert result.exit_code == 1 and "no 'label' field" in result.output


def test_beams_without_aerosol_samples_at_the_end_of_a_chunk():
    """Regression: a chunk ending in beams with no aerosol samples indexed past the samples."""
    cloud = simulate_scan("os0-128", "tunnel", "smoke", seed=11)
    assert len(cloud) > 100000
