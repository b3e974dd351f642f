"""Simulated SLAM maps: PCL's VoxelGrid against pcl_voxel_grid and by hand, majority labels
through several grids, keyframe rules, LIO-SAM's features, FAST-LIO's preprocessing, every
kind's files read back and cleaned by `smokeclean map`."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli
from smokeclean.cloud import Cloud
from smokeclean.sim import SENSORS, simulate_session
from smokeclean.sim.maps import KINDS, build_map, write_map
from smokeclean.sim.maps.fastlio import undistorted
from smokeclean.sim.maps.keyframes import (
    dlio_distance_m,
    dlo_distance_m,
    dlo_keyframes,
    liosam_keyframes,
    spaciousness,
)
from smokeclean.sim.maps.liosam import extract_features, range_image
from smokeclean.sim.maps.points import MapPoints, majority
from smokeclean.sim.maps.voxel_grid import voxel_grid, voxel_index
from smokeclean.trajectories import read_trajectory

PCL_VOXEL_GRID = shutil.which("pcl_voxel_grid")
# A VLP-16 with a fifth of its columns: a session of a few scans simulates in about a second.
SMALL_VLP16 = dataclasses.replace(SENSORS["vlp16"], columns=360)


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def pose(x=0.0, y=0.0, z=0.0, yaw=0.0):
    out = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    out[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    out[:3, 3] = x, y, z
    return out


# --- PCL's VoxelGrid ---------------------------------------------------------------------------

def test_voxel_grid_centroids_and_means_by_hand():
    """Voxel boundaries are multiples of the leaf (the min bound only numbers them): 0.99 and
    1.01 m fall into different 1 m voxels although the cloud starts at 0.5 m; every field is the
    voxel's mean, so integer intensities become fractions."""
    xyz = np.array([[0.5, 0.2, 0.2], [0.99, 0.4, 0.4], [1.01, 0.2, 0.2], [1.5, 0.6, 0.6],
                    [1.2, 0.1, 0.9]], np.float32)
    intensity = np.array([1, 2, 3, 4, 6], np.float32)
    centroids, values, voxels = voxel_grid(xyz, {"intensity": intensity}, 1.0)
    assert voxels.count == 2 and list(voxels.inverse) == [0, 0, 1, 1, 1]
    np.testing.assert_allclose(centroids, [[0.745, 0.3, 0.3], [3.71 / 3, 0.3, 1.7 / 3]],
                               rtol=1e-6)
    np.testing.assert_allclose(values["intensity"], [1.5, 13 / 3], rtol=1e-6)


def test_voxel_grid_orders_voxels_as_pcl_and_drops_non_finite_points():
    xyz = np.array([[2.5, 0, 0], [0.5, 1.5, 0], [0.5, 0, 0], [np.nan, 0, 0], [1.5, 0, 0]],
                   np.float32)
    voxels = voxel_index(xyz, 1.0)
    # idx = i + j * 3 + k * 3 * 2 over (i, j, k) from the min bound: (2,0) 2, (0,1) 3, (0,0) 0,
    # (1,0) 1
    assert list(voxels.inverse) == [2, 3, 0, -1, 1] and voxels.count == 4


def test_voxel_grid_leaves_a_cloud_too_large_to_index_unfiltered_as_pcl_does():
    xyz = np.array([[0, 0, 0], [0.001, 0, 0], [3000, 3000, 3000]], np.float32)
    out, values, voxels = voxel_grid(xyz, {"intensity": np.ones(3, np.float32)}, 0.001)
    assert voxels.overflow and np.array_equal(out, xyz) and voxels.count == 3


def _pcl_voxel_grid(cloud: Cloud, leaf_m: float, folder: Path) -> Cloud:
    smokeclean.save(cloud, folder / "in.pcd")
    subprocess.run([PCL_VOXEL_GRID, str(folder / "in.pcd"), str(folder / "out.pcd"), "-leaf",
                    f"{leaf_m},{leaf_m},{leaf_m}"], check=True, capture_output=True)
    return smokeclean.load(folder / "out.pcd")


@pytest.mark.skipif(PCL_VOXEL_GRID is None, reason="pcl_voxel_grid (Debian pcl-tools) absent")
@pytest.mark.parametrize("leaf_m", [0.05, 0.25, 0.4])
def test_voxel_grid_equals_pcl_voxel_grid(tmp_path, leaf_m):
    """Same points, same centroids and field means as PCL 1.13's tool (float32 fields: its
    PCLPointCloud2 path copies other types byte-wise), points on voxel boundaries included."""
    rng = np.random.default_rng(int(leaf_m * 100))
    xyz = (rng.uniform(-6, 6, (20000, 3)) + [30.0, -4.0, 1.0]).astype(np.float32)
    xyz[:500] = (np.round(xyz[:500] / leaf_m) * leaf_m).astype(np.float32)
    values = {"intensity": rng.integers(0, 256, len(xyz)).astype(np.float32),
              "t": rng.uniform(0, 0.1, len(xyz)).astype(np.float32)}
    theirs = _pcl_voxel_grid(Cloud.from_arrays(xyz, **values), leaf_m, tmp_path)
    ours, means, voxels = voxel_grid(xyz, values, leaf_m)
    assert len(theirs) == voxels.count
    key = np.lexsort(np.floor(theirs.positions / leaf_m).T)
    mine = np.lexsort(np.floor(ours.astype(np.float64) / leaf_m).T)
    np.testing.assert_allclose(theirs.positions[key], ours[mine], rtol=0, atol=1e-5)
    for name in values:
        np.testing.assert_allclose(theirs.fields[name][key], means[name][mine], rtol=1e-6,
                                   atol=1e-6)


@pytest.mark.skipif(PCL_VOXEL_GRID is None, reason="pcl_voxel_grid (Debian pcl-tools) absent")
def test_an_unindexable_leaf_is_left_unfiltered_like_pcl_voxel_grid(tmp_path):
    rng = np.random.default_rng(3)
    xyz = rng.uniform(-300, 300, (500, 3)).astype(np.float32)
    intensity = rng.integers(0, 256, 500).astype(np.float32)
    theirs = _pcl_voxel_grid(Cloud.from_arrays(xyz, intensity=intensity), 0.1, tmp_path)
    ours, _, voxels = voxel_grid(xyz, {"intensity": intensity}, 0.1)
    assert voxels.overflow and len(theirs) == len(ours) == 500
    assert np.array_equal(np.sort(theirs.fields["x"]), np.sort(ours[:, 0]))


# --- majority labels ---------------------------------------------------------------------------

def _points(xyz):
    xyz = np.asarray(xyz, np.float32)
    n = len(xyz)
    return MapPoints(xyz, {"intensity": np.zeros(n, np.float32)}, np.arange(n), np.arange(n))


def test_majority_label_ties_and_source():
    # four voxels: aerosol 2 : env 1 -> aerosol; aerosol 1 : env 1 -> environment;
    # object 1 : env 1 -> object; env (rock, rock, floor) -> rock
    xyz = [[0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0], [1.1, 0, 0], [1.2, 0, 0], [2.1, 0, 0],
           [2.2, 0, 0], [3.1, 0, 0], [3.2, 0, 0], [3.3, 0, 0]]
    label = np.array([1, 1, 0, 1, 0, 2, 0, 0, 0, 0], np.uint8)
    source = np.array([22, 20, 1, 22, 2, 11, 1, 1, 2, 1], np.uint8)
    points, _ = _points(xyz).voxelised(1.0)
    got_label, got_source = majority(points, label, source)
    assert list(got_label) == [1, 0, 2, 0]
    # aerosol voxel: dust and smoke tie -> the lower code (smoke 20); env voxel: rock
    assert list(got_source) == [20, 2, 11, 1]


def test_majority_is_over_the_returns_not_over_intermediate_points():
    """Two grids: three aerosol returns make one fine voxel, two environment returns two others;
    the coarse voxel is two environment points to one aerosol point, but three aerosol returns
    to two: aerosol."""
    xyz = [[0.01, 0.01, 0.01], [0.02, 0.01, 0.01], [0.03, 0.01, 0.01], [0.5, 0.5, 0.5],
           [0.7, 0.7, 0.7]]
    label = np.array([1, 1, 1, 0, 0], np.uint8)
    fine, _ = _points(xyz).voxelised(0.1)
    assert len(fine) == 3
    coarse, _ = fine.voxelised(1.0)
    assert list(majority(coarse, label, np.array([22, 22, 22, 1, 1], np.uint8))[0]) == [1]
    assert np.array_equal(np.sort(coarse.origin), np.arange(5))


# --- keyframes ---------------------------------------------------------------------------------

def test_dlo_and_dlio_adaptive_distances_and_spaciousness():
    assert list(dlo_distance_m([25, 15, 7, 3])) == [10, 5, 1, 0.5]
    assert list(dlio_distance_m([0.2, 3.0, 9.0])) == [0.5, 3.0, 5.0]
    np.testing.assert_allclose(spaciousness(np.array([4.0, 6.0, 6.0])), [4.0, 4.1, 4.195])


def test_dlo_keyframes_by_distance_and_by_turning_in_place():
    straight = np.stack([pose(0.1 * k) for k in range(20)])
    assert dlo_keyframes(straight, np.full(20, 0.5)) == [0, 6, 12, 18]
    # turning in place: a new keyframe once past 45 degrees of the nearest, while at most one
    # keyframe is near
    turning = np.stack([pose(yaw=np.radians(10 * k)) for k in range(12)])
    assert dlo_keyframes(turning, np.full(12, 0.5)) == [0, 5]


def test_liosam_keyframes_every_metre_or_0_2_rad_of_processed_scans():
    poses = np.stack([pose(0.3 * k) for k in range(12)])
    times = np.arange(12) * 0.1
    # processed every other scan (0.15 s interval at 10 Hz), keyframe at >= 1 m
    assert liosam_keyframes(poses, times) == [0, 4, 8]
    turning = np.stack([pose(yaw=0.12 * k) for k in range(6)])
    assert liosam_keyframes(turning, np.arange(6) * 0.2) == [0, 2, 4]


# --- LIO-SAM's features, FAST-LIO's preprocessing ---------------------------------------------

def test_liosam_range_image_columns_and_features_of_a_corner():
    """One ring looking at a corner of two walls: LIO-SAM's column formula (Horizon_SCAN / 2 at
    azimuth 0, growing to the left) and an edge at the corner (in the middle of its sector, so
    no edge of the sector before suppresses it), surface points elsewhere."""
    columns = 360
    azimuth = np.radians(np.arange(-50, 41, 1.0))
    # walls x = 5 (right of the corner) and y = 5 (left): the corner is at azimuth 45 deg;
    # rotate so the corner sits at azimuth 0
    direction = np.column_stack([np.cos(azimuth + np.pi / 4), np.sin(azimuth + np.pi / 4),
                                 np.zeros_like(azimuth)])
    with np.errstate(divide="ignore"):
        t = np.minimum(5 / np.abs(direction[:, 0]), 5 / np.abs(direction[:, 1]))
    xyz = direction * t[:, None]
    rotation = pose(yaw=-np.pi / 4)[:3, :3]
    xyz = (xyz @ rotation.T).astype(np.float32)
    points = _points(xyz)
    ring = np.zeros(len(xyz), np.int64)
    index, column, range_m = range_image(points, ring, 1, columns)
    assert len(index) == len(xyz)
    assert column[np.argmin(np.abs(np.arctan2(xyz[index, 1], xyz[index, 0])))] == columns // 2
    assert np.all(np.diff(column) == 1)      # columns grow with azimuth (to the left)
    edge, surface = extract_features(range_m, column, ring[index], 1)
    corner = int(np.argmax(range_m))
    assert np.flatnonzero(edge).tolist() == [corner]
    assert not (edge & surface).any() and surface.sum() == len(xyz) - 4 - 6 - 1


def test_fastlio_keeps_one_point_in_four_beyond_2_m_sorted_by_time():
    sensor = dataclasses.replace(SENSORS["vlp16"], beams=2, columns=8)
    column = np.tile(np.arange(8), 2)
    ring = np.repeat([0, 1], 8).astype(np.uint16)
    distance = np.where(column < 2, 1.5, 5.0)
    scan = Cloud.from_arrays(np.column_stack([distance, np.zeros(16), np.zeros(16)]).astype(
        np.float32), intensity=np.arange(16, dtype=np.float32), ring=ring,
        t=(column / (8 * sensor.rate_hz)).astype(np.float32), label=np.zeros(16, np.uint8),
        source=np.ones(16, np.uint8))
    kept = undistorted(scan, 0, sensor)
    # firing order: column by column, ring 0 then 1; every 4th (0, 4, 8, 12 -> columns 0, 2,
    # 4, 6 of ring 0) and beyond 2 m (column 0 is at 1.5 m)
    assert kept.values["intensity"].tolist() == [2, 4, 6]


# --- every kind, end to end --------------------------------------------------------------------

@pytest.fixture(scope="module")
def session():
    return simulate_session(SMALL_VLP16, "tunnel", "dust", frames=4, speed_mps=4.0,
                            rate_hz=5.0, seed=1)


@pytest.fixture(scope="module")
def maps(session, tmp_path_factory):
    out = {}
    for kind in KINDS:
        slam_map = build_map(session, kind, sensor=SMALL_VLP16)
        folder = write_map(slam_map, tmp_path_factory.mktemp(kind))
        out[kind] = (slam_map, folder)
    return out


FIELDS = {
    "pcl": ("x y z intensity", "ffff"),
    "dlo": ("x y z intensity", "ffff"),
    "dlio": ("x y z intensity t time timestamp", "ffffIfd"),
    "liosam": ("x y z intensity", "ffff"),
    "fastlio": ("x y z intensity normal_x normal_y normal_z curvature", "ffffffff"),
    "first": ("x y z intensity ring t", "ffffHf"),
}


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_reads_back_with_its_system_fields_and_labels(maps, kind):
    slam_map, folder = maps[kind]
    cloud = smokeclean.load(folder / slam_map.map_file)
    names, codes = FIELDS[kind]
    assert cloud.field_names == names.split() + ["label", "source"]
    assert [cloud.fields[n].dtype.char for n in names.split()] == list(codes)
    assert cloud.fields["label"].dtype == np.uint8 and set(np.unique(cloud.fields["label"])) \
        <= {0, 1, 2}
    assert (cloud.fields["label"] == 1).any() and (cloud.fields["label"] == 0).any()
    manifest = json.loads((folder / "simulation.json").read_text())
    assert manifest["points"] == len(cloud) and manifest["kind"] == kind
    assert (folder / slam_map.trajectory_file).is_file()


def test_voxel_maps_average_intensities_onto_a_fractional_grid(maps):
    pcl = maps["pcl"][0].cloud.fields["intensity"]
    first = maps["first"][0].cloud.fields["intensity"]
    assert np.all(first == np.round(first)) and not np.all(pcl == np.round(pcl))


def test_system_specific_fields(maps):
    dlio = maps["dlio"][0].cloud.fields
    assert not dlio["t"].any() and not dlio["time"].any() and not dlio["timestamp"].any()
    fastlio = maps["fastlio"][0].cloud.fields
    assert all(not fastlio[n].any() for n in ("normal_x", "normal_y", "normal_z", "curvature"))
    liosam = maps["liosam"][0]
    assert len(liosam.files["GlobalMap.pcd"]) == (len(liosam.files["CornerMap.pcd"])
                                                  + len(liosam.files["SurfMap.pcd"]))
    transformations = liosam.files["transformations.pcd"]
    assert transformations.field_names == ["x", "y", "z", "intensity", "roll", "pitch", "yaw",
                                           "time"]
    assert transformations.fields["time"].dtype == np.float64
    assert liosam.files["trajectory.pcd"].field_names == ["x", "y", "z", "intensity"]


def test_transformations_pcd_reads_back_as_the_key_poses(maps, session):
    slam_map, folder = maps["liosam"]
    trajectory = read_trajectory(folder / "transformations.pcd")
    odom = np.linalg.inv(session.poses[0]) @ session.poses[slam_map.keyframes]
    np.testing.assert_allclose(trajectory.poses, odom, atol=1e-5)
    np.testing.assert_allclose(trajectory.times_s, session.times[slam_map.keyframes])


def test_dlo_kitti_trajectory_holds_every_scan_after_the_first(maps, session):
    slam_map, folder = maps["dlo"]
    trajectory = read_trajectory(folder / "kitti_traj.txt")
    assert len(trajectory) == len(session.scans) - 1
    np.testing.assert_allclose(trajectory.positions_m[-1], slam_map.scan_positions_m[-1])


def _clean_with_cli(path: Path, out: Path, *extra) -> Cloud:
    """`smokeclean map` on ``path``: the outputs partition it, every field kept."""
    source = smokeclean.load(path)
    result = invoke("map", path, *extra, "-o", out, "-j", "1")
    assert result.exit_code == 0, result.output
    clean = smokeclean.load(out / f"{path.stem}.clean.pcd")
    smoke = smokeclean.load(out / f"{path.stem}.smoke.pcd")
    assert len(clean) + len(smoke) == len(source)
    assert clean.field_names == smoke.field_names == source.field_names
    return json.loads((out / f"{path.stem}.report.json").read_text())


@pytest.mark.parametrize("kind", KINDS)
def test_smokeclean_map_cleans_every_kind_with_its_trajectory(maps, kind, tmp_path):
    slam_map, folder = maps[kind]
    report = _clean_with_cli(folder / slam_map.map_file, tmp_path,
                             "--trajectory", folder / slam_map.trajectory_file)
    assert report["trajectory"]["path"].endswith(slam_map.trajectory_file)


def test_smokeclean_map_cleans_a_dlo_map_without_a_trajectory(maps, tmp_path):
    slam_map, folder = maps["dlo"]
    report = _clean_with_cli(folder / slam_map.map_file, tmp_path)
    assert any("no trajectory: ran origin-free" in n for n in report["notes"])
    aerosol = next(s for s in report["stages"] if s["name"] == "aerosol")
    assert aerosol["points_in"] == report["points"]
    assert report["config"]["aerosol"]["isolated"] is False


def test_sim_map_command_writes_a_labelled_dlio_map(tmp_path):
    out = tmp_path / "dlio"
    result = invoke("sim", "map", "--kind", "dlio", "--leaf", "0.3", "--sensor", "vlp16",
                    "--aerosol", "dust", "--frames", "2", "--speed", "3", "--rate", "5",
                    "--walkers", "1", "-o", out)
    assert result.exit_code == 0, result.output
    assert "dlio_map.pcd" in result.output and "% aerosol" in result.output
    cloud = smokeclean.load(out / "dlio_map.pcd")
    assert cloud.field_names[-2:] == ["label", "source"]
    manifest = json.loads((out / "simulation.json").read_text())
    assert manifest["leaf_m"] == 0.3 and manifest["walkers"] == 1
    again = invoke("sim", "map", "--kind", "dlio", "-o", out, "--frames", "1")
    assert again.exit_code == 1 and "not empty" in again.output


@pytest.mark.parametrize("args,fragment", [
    (["--kind", "fastlio", "--leaf", "0.1"], "not voxel-filtered"),
    (["--kind", "pcl", "--leaf", "0"], "leaf must be within"),
    (["--kind", "nope"], "nope"),
])
def test_sim_map_bad_options_are_one_line(tmp_path, args, fragment):
    result = invoke("sim", "map", *args, "-o", tmp_path / "x")
    assert result.exit_code == 2 and fragment in result.output
    assert "Traceback" not in result.output and not (tmp_path / "x").exists()


@pytest.mark.parametrize("with_trajectory", [True, False])
def test_eval_of_a_map_scores_what_smokeclean_map_removes(maps, tmp_path, with_trajectory):
    slam_map, folder = maps["pcl"]
    path = folder / slam_map.map_file
    extra = ("--trajectory", folder / slam_map.trajectory_file) if with_trajectory else ()
    _clean_with_cli(path, tmp_path / "out", *extra)
    smoke = smokeclean.load(tmp_path / "out" / f"{path.stem}.smoke.pcd")
    result = invoke("eval", path, "--map", *extra, "--methods", "default", "--table-format",
                    "json", "--table", tmp_path / "scores.json")
    assert result.exit_code == 0, result.output
    scores = json.loads((tmp_path / "scores.json").read_text())
    (row,) = [r for r in scores["per_file"] if r["method"] == "default"]
    labels = smoke.column("label")
    assert row["tp_points"] == int((labels == 1).sum()) > 0
    assert row["fp_points"] == int((labels != 1).sum())
    assert [r["file"] for r in scores["pooled"]] == ["pooled maps"]


def test_eval_takes_a_trajectory_for_maps_only(maps):
    slam_map, folder = maps["pcl"]
    result = CliRunner().invoke(cli, ["eval", str(folder / slam_map.map_file), "--trajectory",
                                      str(folder / slam_map.trajectory_file)])
    assert result.exit_code == 2 and "add --map" in result.output


def test_map_without_a_trajectory_says_on_the_terminal_that_it_ran_origin_free(maps, tmp_path):
    slam_map, folder = maps["dlo"]
    result = invoke("map", folder / slam_map.map_file, "-o", tmp_path, "-j", "1")
    assert result.exit_code == 0, result.output
    assert any("no trajectory: ran origin-free" in line and slam_map.map_file in line
               for line in result.output.splitlines())


@pytest.mark.parametrize("command", ["map", "eval"])
def test_a_trajectory_from_another_frame_is_one_line_and_no_output(maps, tmp_path, command):
    slam_map, folder = maps["pcl"]
    poses = (folder / slam_map.trajectory_file).read_text().splitlines()
    shifted = tmp_path / "far.txt"  # TUM: time x y z qx qy qz qw, moved 5 km along x
    shifted.write_text("".join(
        " ".join([f[0], str(float(f[1]) + 5000.0), *f[2:]]) + "\n"
        for f in (line.split() for line in poses if line and not line.startswith("#"))))
    args = ["-o", tmp_path / "out"] if command == "map" else ["--map"]
    result = CliRunner().invoke(cli, [str(a) for a in [command, folder / slam_map.map_file,
                                                       "--trajectory", shifted, *args]])
    assert result.exit_code == 1
    assert "in the map's frame?" in result.output and "far.txt" in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
