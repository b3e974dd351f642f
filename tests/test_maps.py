"""`smokeclean map`: tiled == untiled, trajectories, origins, LAS, bad inputs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

import smokeclean
from smokeclean.cli import cli
from smokeclean.cloud import Cloud
from smokeclean.config import preset_config
from smokeclean.errors import InputError
from smokeclean.maps.clean import clean_map
from smokeclean.maps.origins import nearest_origins
from smokeclean.maps.tiles import make_tiles
from smokeclean.trajectories import Trajectory, read_trajectory, write_poses
from smokeclean.trajectories.liosam import rpy_matrices

DATA = Path(__file__).resolve().parents[1] / "data" / "session_vlp16_tunnel_smoke"


def test_tiles_cover_every_point_once_and_halos_reach_far_enough():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 100, (5000, 2))
    tiles = make_tiles(xy[:, 0], xy[:, 1], 20.0, 2.0)
    cores = np.concatenate([t.core for t in tiles])
    assert np.array_equal(np.sort(cores), np.arange(5000))
    for tile in tiles:
        core_xy = xy[tile.core]
        inside = set(tile.points.tolist())
        near = np.flatnonzero((np.abs(xy[:, None, :] - core_xy[None, :, :]).max(axis=2)
                               <= 2.0).any(axis=1))
        assert set(near.tolist()) <= inside


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_tile_halos_hold_exactly_the_points_in_the_widened_box(dtype):
    """A tile's halo is every point of the other cells within halo_m of its core's cell (the
    box [x_lo - h, x_hi + h) x [y_lo - h, y_hi + h)), also the points on the box's edges."""
    rng = np.random.default_rng(1)
    on_grid = rng.integers(0, 201, (3000, 2)) * 0.5  # many points on the cells' and boxes' edges
    xy = np.vstack([on_grid, rng.uniform(0, 100, (3000, 2))]).astype(dtype)
    size, halo = 10.0, 2.0
    tiles = make_tiles(xy[:, 0], xy[:, 1], size, halo)
    x, y = xy[:, 0].astype(np.float64), xy[:, 1].astype(np.float64)
    x0, y0 = x.min(), y.min()
    for tile in tiles:
        i, j = tile.cell
        box = ((x >= x0 + i * size - halo) & (x < x0 + i * size - halo + size + 2 * halo)
               & (y >= y0 + j * size - halo) & (y < y0 + j * size - halo + size + 2 * halo))
        box[tile.core] = False
        assert sorted(tile.points[len(tile.core):].tolist()) == np.flatnonzero(box).tolist()


@pytest.fixture(scope="module")
def session_map() -> tuple[Cloud, np.ndarray]:
    """The bundled session map (15k points, 8 x 9 m) and its trajectory."""
    return (smokeclean.load(DATA / "map.pcd"),
            read_trajectory(DATA / "poses.txt").positions_m)


@pytest.mark.parametrize("preset", ["default", "paper", "ror", "sor", "dror", "dsor", "lior",
                                    "lidror"])
@pytest.mark.parametrize("jobs", [1, 2])
def test_small_tiles_on_any_number_of_processes_equal_untiled(session_map, preset, jobs):
    """3 m tiles, so most points lie in some tile's halo: a tile reads the codes of its halo as
    they were before the pass, whichever tiles ran before it (with one job they all do)."""
    cloud, trajectory = session_map
    whole = clean_map(cloud, preset_config(preset), trajectory, tile_size_m=10_000.0)
    tiled = clean_map(cloud, preset_config(preset), trajectory, tile_size_m=3.0, jobs=jobs)
    assert tiled.tiles >= 9 and whole.tiles == 1
    assert np.array_equal(tiled.stage, whole.stage)
    assert tiled.fitted == whole.fitted
    assert tiled.warnings == whole.warnings and tiled.notes == whole.notes


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_tile_tasks_carry_what_they_read_under_fork_and_spawn(tmp_path, session_map,
                                                                start_method):
    """Spawned workers inherit nothing: the same codes as one process. In the process that ran
    the map, the environment and the neighbour-query threads are left as they were and the
    shared arrays' scratch file is gone. (Run in a process of its own: a spawn pool leaves
    multiprocessing's resource tracker running beside the process until it exits.)"""
    import subprocess
    import sys

    script = f"""
import json, os, sys
import numpy as np
import smokeclean
from smokeclean.config import preset_config
from smokeclean.filters.neighbors import query_workers
from smokeclean.maps.clean import clean_map
from smokeclean.trajectories import read_trajectory
from smokeclean.shared_arrays import MEMORY_FOLDER

cloud = smokeclean.load({str(DATA / "map.pcd")!r})
trajectory = read_trajectory({str(DATA / "poses.txt")!r}).positions_m
environment, threads = dict(os.environ), query_workers()
result = clean_map(cloud, preset_config("default"), trajectory, tile_size_m=3.0, jobs=2,
                   start_method={start_method!r})
np.save({str(tmp_path / "stage.npy")!r}, result.stage)
scratch = MEMORY_FOLDER.glob(f".shared-arrays.tmp-*-{{os.getpid()}}-*")
json.dump({{"fitted": result.fitted, "warnings": result.warnings,
           "environment": dict(os.environ) == environment,
           "threads": query_workers() == threads, "scratch": [str(p) for p in scratch]}},
          open({str(tmp_path / "out.json")!r}, "w"))
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    out = json.loads((tmp_path / "out.json").read_text())
    cloud, trajectory = session_map
    one = clean_map(cloud, preset_config("default"), trajectory, tile_size_m=3.0)
    assert np.array_equal(np.load(tmp_path / "stage.npy"), one.stage) and one.smoke_mask.any()
    assert out["fitted"] == json.loads(json.dumps(one.fitted)) and out["warnings"] == one.warnings
    assert out["environment"] and out["threads"] and out["scratch"] == []


def test_kill_9_of_map_leaves_no_worker_and_the_next_run_removes_its_scratch_file(tmp_path):
    import signal
    import socket
    import subprocess
    import sys
    import tempfile

    from test_workers import alive, children, wait_until

    from smokeclean.shared_arrays import MEMORY_FOLDER

    cloud = smokeclean.load(DATA / "map.pcd")
    trajectory = read_trajectory(DATA / "poses.txt")
    shifts = [np.array([30.0 * i, 30.0 * j, 0.0]) for i in range(3) for j in range(3)]
    positions = np.concatenate([cloud.positions + s for s in shifts]).astype(np.float32)
    fields = {n: np.tile(v, len(shifts)) for n, v in cloud.fields.items() if n not in "xyz"}
    smokeclean.save(Cloud.from_arrays(positions, **fields), tmp_path / "big.pcd")
    poses = np.concatenate([trajectory.poses] * len(shifts))
    poses[:, :3, 3] = np.concatenate([trajectory.positions_m + s for s in shifts])
    write_poses(Trajectory(poses), tmp_path / "poses.txt", "kitti")
    command = [sys.executable, "-m", "smokeclean", "map", "--trajectory",
               str(tmp_path / "poses.txt"), "-j", "2", "--tile-size", "3"]
    process = subprocess.Popen([*command, str(tmp_path / "big.pcd"), "-o", str(tmp_path / "a")],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    host = socket.gethostname()
    pattern = f".shared-arrays.tmp-{host}-{process.pid}-*"
    scratch = lambda: [p for folder in (MEMORY_FOLDER, Path(tempfile.gettempdir()))  # noqa
                       for p in folder.glob(pattern)]
    try:
        assert wait_until(lambda: scratch() and len(children(process.pid)) >= 2, 120)
        workers = children(process.pid)
        assert process.poll() is None and all(alive(w) for w in workers)  # killed mid-run
        assert not (tmp_path / "a" / "big.report.json").exists()
        process.send_signal(signal.SIGKILL)
        process.wait()
        assert wait_until(lambda: not any(alive(w) for w in workers), 10)
        left = scratch()
        assert left  # a killed run cannot remove it; the next one does
        rerun = subprocess.run([*command, str(DATA / "map.pcd"), "-o", str(tmp_path / "b")],
                               capture_output=True, text=True)
        assert rerun.returncode == 0, rerun.stderr
        assert not any(path.exists() for path in left)
    finally:
        process.kill()


def test_nearest_pose_origins_match_a_hand_computation():
    trajectory = np.array([[0.0, 0, 0], [10, 0, 0], [20, 0, 0]])
    points = np.array([[4.9, 1, 0], [5.1, -1, 0], [30, 0, 0], [np.nan, 0, 0]])
    index, distance = nearest_origins(points, trajectory)
    assert index[:3].tolist() == [0, 1, 2]
    np.testing.assert_allclose(distance[:3], [np.hypot(4.9, 1), np.hypot(4.9, 1), 10.0],
                               rtol=1e-6)
    assert np.isinf(distance[3])


def _poses(n=4):
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = np.arange(n) * 1.5
    poses[:, :3, :3] = rpy_matrices(np.zeros(n), np.zeros(n), np.linspace(0, 1, n))
    return poses


def write_trajectory(folder: Path, fmt: str, poses: np.ndarray, times: np.ndarray) -> Path:
    """``poses`` in one of the formats SLAM systems save (KITTI and .npy without times)."""
    if fmt == "liosam":
        path = folder / "transformations.pcd"
        roll, pitch, yaw = Rotation.from_matrix(poses[:, :3, :3]).as_euler("xyz").T
        smokeclean.save(Cloud.from_arrays(poses[:, :3, 3].astype(np.float32),
                                          intensity=np.arange(len(poses), dtype=np.float32),
                                          roll=roll.astype(np.float32),
                                          pitch=pitch.astype(np.float32),
                                          yaw=yaw.astype(np.float32), time=times), path)
    elif fmt == "kiss-icp":
        path = folder / "00_poses.npy"
        np.save(path, poses)
    else:
        path = folder / f"traj.{fmt}.txt"
        write_poses(Trajectory(poses, times), path, fmt)
    return path


@pytest.mark.parametrize("fmt", ["tum", "kitti", "liosam", "kiss-icp"])
def test_every_trajectory_format(tmp_path, fmt):
    poses = _poses()
    path = write_trajectory(tmp_path, fmt, poses, np.arange(4) * 0.1)
    trajectory = read_trajectory(path)
    np.testing.assert_allclose(trajectory.poses, poses, atol=1e-6)
    if fmt in ("kitti", "kiss-icp"):
        assert trajectory.times_s is None
        (tmp_path / "times.txt").write_text("".join(f"{t}\n" for t in np.arange(4) * 0.1))
        trajectory = read_trajectory(path, tmp_path / "times.txt")
    np.testing.assert_allclose(trajectory.times_s, np.arange(4) * 0.1)


@pytest.mark.parametrize(("content", "fragment"), [
    (np.zeros((3, 4)), r"shape \(3, 4\)"),
    (np.full((2, 4, 4), np.nan), "pose 0 is not finite"),
])
def test_bad_npy_trajectories(tmp_path, content, fragment):
    np.save(tmp_path / "p.npy", content)
    with pytest.raises(InputError, match=fragment):
        read_trajectory(tmp_path / "p.npy")
    (tmp_path / "t.txt").write_text("0\n")
    np.save(tmp_path / "q.npy", _poses())
    with pytest.raises(InputError, match=r"t.txt: 1 times for the 4 poses of .*q.npy"):
        read_trajectory(tmp_path / "q.npy", tmp_path / "t.txt")


def test_trajectories_maps_and_simulation_need_no_sessions():
    """maps/ and sim/ imported sessions for Trajectory; the readers live on their own."""
    import subprocess
    import sys

    script = ("import sys, smokeclean.trajectories, smokeclean.maps.clean, smokeclean.sim; "
              "print(sorted(m for m in sys.modules if m.startswith('smokeclean.sessions')))")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stderr


def invoke(*args):
    return CliRunner().invoke(cli, ["map", *map(str, args)], catch_exceptions=False)


def test_map_without_a_trajectory_skips_what_needs_an_origin(tmp_path):
    result = invoke(DATA / "map.pcd", "-o", tmp_path, "--preset", "lidror")
    assert result.exit_code == 0
    assert "no trajectory: lidror not run" in result.stderr
    report = json.loads((tmp_path / "map.report.json").read_text())
    assert report["totals"]["removed"] == 0 and report["trajectory"] is None
    assert any("no trajectory" in w for w in report["warnings"])
    ror = invoke(DATA / "map.pcd", "-o", tmp_path / "ror", "--preset", "ror")
    assert ror.exit_code == 0 and "warning" not in ror.stderr


def test_a_map_with_almost_nothing_removed_says_what_the_gate_saw(tmp_path):
    """The bundled map without its aerosol, through ``default`` with its trajectory, loses
    (almost) nothing: the terminal line and the report say the gate's branch, I_th and the dark
    share, as fitted; the map with its aerosol has no such line."""
    cloud = smokeclean.load(DATA / "map.pcd")
    smokeclean.save(cloud.take(cloud.fields["label"] != 1), tmp_path / "clean_map.pcd")
    result = invoke(tmp_path / "clean_map.pcd", "--trajectory", DATA / "poses.txt", "-o",
                    tmp_path, "--preset", "default", "-j", "1")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "clean_map.report.json").read_text())
    seen = report["fit_seen"]["aerosol"]
    assert seen["I_th"] == report["fitted"]["aerosol"]["threshold"]
    quiet = [w for w in report["warnings"] if w.startswith("aerosol: removed")]
    assert report["totals"]["removed"] <= 0.001 * report["points"] and len(quiet) == 1
    assert f"{seen['branch']} branch" in quiet[0] and quiet[0] in result.stderr
    assert f"{seen['at_or_below_I_th']} of {seen['points']} points" in quiet[0]
    smoky = invoke(DATA / "map.pcd", "--trajectory", DATA / "poses.txt", "-o", tmp_path / "s",
                   "--preset", "default", "-j", "1")
    assert smoky.exit_code == 0 and "aerosol: removed" not in smoky.stderr


def _voxel_map_with_a_dark_cloud(seed: int = 0) -> tuple[Cloud, np.ndarray]:
    """A 0.1 m voxel-like map: a 20 x 20 m floor and a 6 m wall (intensities 5-40, 5 % of the
    floor dark at 0-3), and a 2 x 2 x 1.5 m cloud of dark returns (0-3 counts, voxel means)
    above the floor; label 1 for the cloud."""
    rng = np.random.default_rng(seed)
    g = np.arange(-10, 10, 0.1)
    fx, fy = (a.ravel() for a in np.meshgrid(g, g))
    floor = np.c_[fx, fy, rng.normal(0, 0.005, len(fx))]
    wz = np.arange(0, 6, 0.1)
    wx, wzz = (a.ravel() for a in np.meshgrid(g, wz))
    wall = np.c_[wx, np.full(len(wx), 10.0) + rng.normal(0, 0.005, len(wx)), wzz]
    surface = np.vstack([floor, wall])
    bright = rng.uniform(5, 40, len(surface))
    bright[rng.random(len(surface)) < 0.05] = rng.uniform(0, 3)
    cloud_pts = np.c_[rng.uniform(2, 4, 1500), rng.uniform(2, 4, 1500), rng.uniform(0.3, 1.8, 1500)]
    dark = np.round(rng.uniform(0, 3, 1500) * 4) / 4
    points = np.vstack([surface, cloud_pts]).astype(np.float32)
    labels = np.r_[np.zeros(len(surface)), np.ones(1500)].astype(np.uint8)
    cloud = Cloud.from_arrays(points, intensity=np.r_[bright, dark].astype(np.float32),
                              label=labels)
    return cloud, np.array([[0.0, 0.0, 1.0], [5.0, 0.0, 1.0]])


def test_a_map_without_a_trajectory_is_cleaned_origin_free():
    """No trajectory: the aerosol stage runs origin-free (noted) and removes the dark volume,
    not the floor or the wall nor their dark patches; with the trajectory no worse."""
    cloud, trajectory = _voxel_map_with_a_dark_cloud()
    labels = cloud.fields["label"] == 1
    config = preset_config("default")
    free = clean_map(cloud, config, None)
    assert any("ran origin-free" in n for n in free.notes)
    assert not any("aerosol not run" in w for w in free.warnings)
    assert free.config.aerosol.isolated is False and free.fitted["aerosol"]["threshold"] < 5
    assert free.smoke_mask[labels].mean() > 0.8 and not free.smoke_mask[~labels].any()
    given = clean_map(cloud, config, trajectory)
    assert given.smoke_mask[labels].mean() > 0.8 and not given.smoke_mask[~labels].any()
    tiled = clean_map(cloud, config, None, tile_size_m=3.0, jobs=2)
    np.testing.assert_array_equal(tiled.stage, free.stage)


def test_map_round_trip_with_labels_and_las_classification(tmp_path):
    result = invoke(DATA / "map.pcd", "--trajectory", DATA / "poses.txt", "-o", tmp_path,
                    "--preset", "dror", "--output-format", "laz", "--marked")
    assert result.exit_code == 0, result.output
    original = smokeclean.load(DATA / "map.pcd")
    clean = smokeclean.load(tmp_path / "map.clean.laz")
    smoke = smokeclean.load(tmp_path / "map.smoke.laz")
    marked = smokeclean.load(tmp_path / "map.marked.laz")
    assert len(clean) + len(smoke) == len(original) == len(marked)
    for name in original.fields:
        assert name in clean.fields and name in marked.fields
    removed = marked.fields["stage"] != 0
    assert removed.sum() == len(smoke)
    assert (marked.fields["classification"][removed] == 7).all()
    assert (marked.fields["classification"][~removed] != 7).all()
    report = json.loads((tmp_path / "map.report.json").read_text())
    assert report["scores"]["f1"] is not None and report["origin_ranges"]["points"]


@pytest.mark.parametrize("text, fragment", [
    ("0 0 0 0 0 0 0 1\n0.1 nan 0 0 0 0 0 1\n", "NaN"),
    ("0.2 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n", "times must increase"),
    ("0 5000 5000 0 0 0 0 1\n", "median"),
])
def test_bad_trajectories_are_one_line_and_leave_no_output(tmp_path, text, fragment):
    trajectory = tmp_path / "bad.txt"
    trajectory.write_text(text)
    result = invoke(DATA / "map.pcd", "--trajectory", trajectory, "-o", tmp_path / "out")
    assert result.exit_code == 1 and fragment in result.stderr
    assert result.stderr.count("\n") == 1
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


@pytest.mark.parametrize("kind, fragment", [
    ("empty", "holds 0 points"), ("all NaN", "all 20 points are NaN"),
    ("no intensity", "no 'intensity' field"), ("NaN intensity", "intensity is NaN"),
])
@pytest.mark.parametrize("with_trajectory", [False, True])
def test_a_map_with_nothing_to_clean_is_one_line_naming_it(tmp_path, kind, fragment,
                                                           with_trajectory):
    """Refused before any work, with the map's path, also with a trajectory (an all-NaN map
    crashed in the nearest-pose search)."""
    xyz = np.random.default_rng(0).uniform(0, 5, (20, 3)).astype(np.float32)
    intensity = np.full(20, 10.0, np.float32)
    fields = {"intensity": intensity}
    if kind == "empty":
        xyz, fields = xyz[:0], {"intensity": intensity[:0]}
    elif kind == "all NaN":
        xyz[:] = np.nan
    elif kind == "no intensity":
        fields = {}
    else:
        intensity[3] = np.nan
    path = tmp_path / "bad_map.pcd"
    smokeclean.save(Cloud.from_arrays(xyz, **fields), path)
    trajectory = ["--trajectory", DATA / "poses.txt"] if with_trajectory else []
    result = invoke(path, *trajectory, "-o", tmp_path / "out")
    assert result.exit_code == 1
    assert fragment in result.stderr and str(path) in result.stderr
    assert result.stderr.count("\n") == 1
    assert not (tmp_path / "out").exists()
    with pytest.raises(InputError):
        read_trajectory(tmp_path / "missing.txt")


def test_map_as_las_refuses_a_float_intensity_before_cleaning(tmp_path, monkeypatch):
    """LAS intensity is a uint16: a map whose intensities are fractions (a voxel filter's
    means) is refused before the cleaning, not after it."""
    import smokeclean.maps.clean

    cloud = smokeclean.load(DATA / "map.pcd")
    fractional = cloud.with_field("intensity", cloud.column("intensity") + np.float32(0.25))
    smokeclean.save(fractional, tmp_path / "voxel_map.pcd")

    def never(*args, **kwargs):
        raise AssertionError("cleaned before the output format was checked")

    monkeypatch.setattr(smokeclean.maps.clean, "clean_map", never)
    for extra in ([], ["--marked"]):
        result = invoke(tmp_path / "voxel_map.pcd", "--output-format", "las", "-o",
                        tmp_path / "out", *extra)
        assert result.exit_code == 1 and "intensity" in result.stderr
        assert result.stderr.count("\n") == 1 and not (tmp_path / "out").exists()


def test_a_voxel_map_leaves_no_return_points_out_without_warnings():
    import warnings

    from smokeclean.maps.accumulate import first_per_voxel

    positions = np.array([[0.01, 0, 0], [np.nan, 0, 0], [0.02, 0, 0], [0.5, np.inf, 0],
                          [0.31, 0, 0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert first_per_voxel(positions, 0.2).tolist() == [0, 4]


def test_a_session_map_from_batch_outputs(tmp_path):
    runner = CliRunner()
    out = tmp_path / "cleaned"
    assert runner.invoke(cli, ["batch", str(DATA), "-o", str(out), "-j", "1"]).exit_code == 0
    result = invoke("--session", out / DATA.name, "--voxel", "0.1", "-o", tmp_path / "maps")
    assert result.exit_code == 0, result.output
    built = smokeclean.load(tmp_path / "maps" / f"{DATA.name}.map.pcd")
    assert set(smokeclean.load(DATA / "map.pcd").fields) <= set(built.fields)
    labels = built.fields["label"]
    reference = smokeclean.load(DATA / "map.pcd").fields["label"]
    assert (labels == 1).mean() < (reference == 1).mean()  # the cleaned scans hold less aerosol


def test_a_carved_session_map_partitions_the_map(tmp_path):
    """The smoke of the bundled session drifts: later scans see through where it was."""
    from smokeclean.sim import simulate_session, write_session

    session = write_session(simulate_session("vlp16", "tunnel", "smoke", frames=12, seed=3,
                                             speed_mps=2.0), tmp_path / "s")
    result = invoke("--session", session, "--voxel", "0.2", "--carve", "--marked", "-o",
                    tmp_path / "maps", "--set", "carve.min_free=3")
    assert result.exit_code == 0, result.output
    stem = tmp_path / "maps" / "s.map"
    clean, smoke = (smokeclean.load(f"{stem}.{k}.pcd") for k in ("clean", "smoke"))
    marked = smokeclean.load(f"{stem}.marked.pcd")
    assert len(clean) + len(smoke) == len(marked)
    assert ((marked.fields["stage"] == 13) == (marked.fields["stage"] != 0)).all()
    report = json.loads((tmp_path / "maps" / "s.map.report.json").read_text())
    assert report["totals"]["removed"] == len(smoke) and report["scans"] == 12
    assert report["scores"]["tp_points"] > 0  # some of what carving removed is the drifted smoke
    assert report["config"]["carve"]["min_free"] == 3
    bad = invoke("--session", session, "--carve", "-o", tmp_path / "bad", "--set",
                 "carve.min_ratio=2")
    assert bad.exit_code == 1 and "carve.min_ratio must be in [0, 1]" in bad.stderr
    assert not (tmp_path / "bad").exists()
    no_session = invoke(DATA / "map.pcd", "--carve", "-o", tmp_path / "x")
    assert no_session.exit_code == 1 and "--session" in no_session.stderr


def test_default_cleans_the_bundled_session_map_best_and_keeps_the_environment():
    """The bundled labelled map (first point per voxel, VLP-16 integer intensities): the
    aerosol stage, with the map's spacing floor fitted, beats DROR and keeps >= 99 % of the
    environment."""
    from smokeclean.analysis.metrics import count

    cloud = smokeclean.load(DATA / "map.pcd")
    trajectory = read_trajectory(DATA / "poses.txt").positions_m
    labels = cloud.column("label")
    scores = {}
    for preset in ("default", "dror"):
        result = clean_map(cloud, preset_config(preset), trajectory, tile_size_m=20.0)
        scores[preset] = count(labels, result.smoke_mask, None)
        if preset == "default":
            assert 0.03 < result.fitted["aerosol"]["min_spacing_m"] < 0.2
    assert scores["default"].f1 > 0.9 > scores["dror"].f1
    assert scores["default"].env_kept >= 0.99


def test_a_dark_panel_in_a_voxel_map_is_a_surface():
    """A 0.1 m voxel map of a room (bright walls 6 m either side of the trajectory, alpha
    fitted ~0.017 rad) with a dark 2 x 2 m panel 1 m from it: the panel's points are 0.1 m
    apart, farther than beta alpha r (5 cm); only the map's spacing floor (s_min ~0.1 m) keeps
    them from being one isolated component."""
    def grid(width_m, height_m):
        a, b = np.meshgrid(np.arange(0, width_m, 0.1), np.arange(0, height_m, 0.1))
        return a.ravel(), b.ravel()

    a, b = grid(20, 6)
    walls = np.vstack([np.column_stack([a, np.full_like(a, 6.0), b - 1]),
                       np.column_stack([a, np.full_like(a, -6.0), b - 1]),
                       np.column_stack([a, b * 2 - 6, np.full_like(a, -3.0)])])
    a, b = grid(2, 2)
    panel = np.column_stack([a + 9, np.full_like(a, 1.0), b - 1])
    rng = np.random.default_rng(0)
    intensity = np.r_[rng.integers(60, 140, len(walls)), rng.integers(1, 4, len(panel))]
    cloud = Cloud.from_arrays(np.vstack([walls, panel]).astype(np.float32),
                              intensity=intensity.astype(np.float32))
    trajectory = np.column_stack([np.arange(0, 20, 0.5), np.zeros(40), np.zeros(40)])
    result = clean_map(cloud, preset_config("default"), trajectory, tile_size_m=20.0)
    assert result.fitted["aerosol"]["min_spacing_m"] == pytest.approx(0.1, abs=1e-3)
    assert not result.smoke_mask.any()


def test_scan_map_and_carve_reports_share_one_core(session_map):
    """One builder per result type, the same core in each: totals that add up, what each stage
    removed, the scores from the labels, notes and warnings."""
    from smokeclean.maps.carve import CarveConfig, carve_map
    from smokeclean.outputs.report import carve_report, map_report, scan_report
    from smokeclean.pipeline import run

    cloud, trajectory = session_map
    scan = smokeclean.load(DATA.parent / "vlp16_junction_dust.pcd")
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[:, :3, 3] = trajectory[:2]
    reports = [scan_report(run(scan, preset_config("default")), "scan.pcd"),
               map_report(clean_map(cloud, preset_config("dror"), trajectory), "map.pcd", None),
               carve_report(carve_map(cloud, [cloud, cloud], poses, CarveConfig(min_free=1)),
                            "session")]
    core = {"smokeclean_version", "input", "points", "fields", "stages", "removed_by", "totals",
            "scores", "notes", "warnings", "config"}
    for report, source in zip(reports, (scan, cloud, cloud)):
        assert core <= set(report)
        totals = report["totals"]
        assert totals["kept"] + totals["removed"] == totals["points"] == len(source)
        assert sum(report["removed_by"].values()) == totals["removed"] > 0
        labels = source.column("label")
        assert report["scores"]["aerosol_points"] == int((labels == 1).sum())
        assert report["scores"]["tp_points"] + report["scores"]["fp_points"] == \
            totals["removed"]
        assert json.loads(json.dumps(report)) == report
    assert reports[2]["config"] == {"carve": dataclasses.asdict(CarveConfig(min_free=1))}


def test_tiles_read_the_field_the_run_reads_as_intensity(session_map):
    """A map whose intensity is named otherwise (an Ouster map's reflectivity) cleans tiled on
    two processes as the same map with the field named intensity; an explicit field the map
    lacks is refused before any work, naming the map."""
    from smokeclean.config import resolve
    from smokeclean.errors import MissingFieldError
    from smokeclean.maps.clean import check_map

    cloud, trajectory = session_map
    fields = {("reflectivity" if n == "intensity" else n): v for n, v in cloud.fields.items()}
    renamed = Cloud(fields)
    plain = clean_map(cloud, preset_config("default"), trajectory, tile_size_m=3.0)
    tiled = clean_map(renamed, preset_config("default"), trajectory, tile_size_m=3.0, jobs=2)
    assert np.array_equal(plain.stage, tiled.stage) and plain.smoke_mask.any()
    assert (plain.intensity_field, tiled.intensity_field) == ("intensity", "reflectivity")
    config = resolve("default", None, {"input_intensity_field": "signal"})[1]
    with pytest.raises(MissingFieldError, match="in map.pcd: name the map's intensity field"):
        check_map(cloud, config, "map.pcd")
