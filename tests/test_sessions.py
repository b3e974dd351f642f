"""Poses (TUM / KITTI, full SE(3)), finding scans and sessions, and the one runner."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from functools import partial

import numpy as np
import pytest

from smokeclean.errors import InputError
from smokeclean.sessions.discovery import expand_inputs, find_sessions
from smokeclean.sessions.runner import run_each
from smokeclean.trajectories import Trajectory, read_trajectory, write_poses
from smokeclean.trajectories.text import parse_poses, read_poses
from smokeclean.trajectories.trajectory import matrix_quaternion, quaternion_matrix


def test_tum_poses_keep_rotation_and_translation():
    trajectory = parse_poses("# t x y z qx qy qz qw\n0.0 1 2 3 0 0 0 1\n"
                             "0.1 4 5 6 0 0 0.7071068 0.7071068\n")
    np.testing.assert_allclose(trajectory.times_s, [0.0, 0.1])
    np.testing.assert_allclose(trajectory.positions_m, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_allclose(trajectory.rotations[1] @ [1, 0, 0], [0, 1, 0], atol=1e-6)
    # a sensor-frame point 1 m ahead lands 1 m along +y of the second position
    np.testing.assert_allclose(trajectory.poses[1] @ [1, 0, 0, 1], [4, 6, 6, 1], atol=1e-6)


def test_kitti_poses_and_times(tmp_path):
    (tmp_path / "poses.txt").write_text("1 0 0 5 0 1 0 6 0 0 1 7\n0 -1 0 1 1 0 0 2 0 0 1 3\n")
    (tmp_path / "times.txt").write_text("0.0\n0.1\n")
    trajectory = read_poses(tmp_path / "poses.txt")
    assert trajectory.times_s is None and trajectory.poses.shape == (2, 4, 4)
    np.testing.assert_allclose(trajectory.positions_m[0], [5, 6, 7])
    timed = read_trajectory(tmp_path / "poses.txt", tmp_path / "times.txt")
    np.testing.assert_allclose(timed.times_s, [0.0, 0.1])


@pytest.mark.parametrize("fmt", ["tum", "kitti"])
def test_poses_round_trip(tmp_path, fmt):
    rng = np.random.default_rng(3)
    poses = np.tile(np.eye(4), (5, 1, 1))
    for pose in poses:
        q = rng.normal(size=4)
        pose[:3, :3] = quaternion_matrix(*q)
        pose[:3, 3] = rng.uniform(-50, 50, 3)
    trajectory = Trajectory(poses, np.arange(5) * 0.1 + 1e9)
    back = read_poses(write_poses(trajectory, tmp_path / f"p.{fmt}.txt", fmt))
    np.testing.assert_allclose(back.poses, poses, atol=1e-6)
    if fmt == "tum":
        np.testing.assert_allclose(back.times_s, trajectory.times_s)


def test_quaternion_round_trip_near_180_degrees():
    for q in ([1, 0, 0, 0], [0, 1, 0, 1e-9], [0.5, 0.5, 0.5, 0.5], [0, 0, 0.9999, 0.01]):
        rotation = quaternion_matrix(*q)
        np.testing.assert_allclose(quaternion_matrix(*matrix_quaternion(rotation)), rotation,
                                   atol=1e-9)


@pytest.mark.parametrize("text, fragment", [
    ("0 1 2 3 0 0 0 1\n0 1 2 3 0 0 0 1\n", "times must increase"),
    ("0 nan 2 3 0 0 0 1\n", "NaN"),
    ("0 1 2 3 0 0 0 0\n", "quaternion"),
    ("1 2 3\n", "TUM"),
    ("0 1 2 x 0 0 0 1\n", "line 1"),
    ("\n# nothing\n", "no poses"),
])
def test_bad_pose_files_are_one_line_errors(text, fragment):
    with pytest.raises(InputError, match=fragment):
        parse_poses(text)


def _touch(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"")
    return path


def test_find_sequences_sessions_folders_and_loose_files(tmp_path):
    _touch(tmp_path / "s1" / "scans" / "000001.pcd")
    _touch(tmp_path / "s1" / "scans" / "000000.pcd")
    _touch(tmp_path / "loose" / "b.bin")
    _touch(tmp_path / "loose" / "a.ply")
    _touch(tmp_path / "loose" / "notes.txt")
    single = _touch(tmp_path / "x.pcd")
    (tmp_path / "s1" / "poses.txt").write_text("0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n")
    found = find_sessions([tmp_path / "s1", tmp_path / "loose", single])
    assert [s.name for s in found] == ["s1", "loose", "x"]
    assert [r.path.name for r in found[0].scans] == ["000000.pcd", "000001.pcd"]
    assert [r.time_s for r in found[0].scans] == [0.0, 0.1]
    np.testing.assert_allclose(found[0].trajectory.positions_m[1], [1, 0, 0])
    assert [r.path.name for r in found[1].scans] == ["a.ply", "b.bin"]
    assert found[1].trajectory is None and found[1].notes
    with pytest.raises(InputError, match="does not exist"):
        expand_inputs([tmp_path / "missing.pcd"])
    with pytest.raises(InputError, match="holds no"):
        expand_inputs([_touch(tmp_path / "empty" / "x.txt").parent])


def _task(item: int) -> int:
    if item == 3:
        raise InputError("three is a bad item")
    return item * item


def test_runner_isolates_a_failing_item_and_goes_on():
    outcomes = list(run_each(range(6), _task))
    assert [o.item for o in outcomes] == list(range(6))
    assert [o.value for o in outcomes if o.ok] == [0, 1, 4, 16, 25]
    failed = [o for o in outcomes if not o.ok]
    assert len(failed) == 1 and failed[0].error == "3: three is a bad item"


def _bug(item: int) -> int:
    raise ZeroDivisionError("a bug is not a bad input")


def test_runner_lets_bugs_through():
    with pytest.raises(ZeroDivisionError):
        list(run_each([1], _bug))


def test_runner_on_a_process_pool_gives_the_same_outcomes():
    with ProcessPoolExecutor(2) as pool:
        pooled = sorted(run_each(range(6), partial(_task), executor=pool), key=lambda o: o.item)
    assert [(o.item, o.value, o.error) for o in pooled] == \
        [(o.item, o.value, o.error) for o in run_each(range(6), _task)]


def test_trajectory_interpolates_translation_and_rotation():
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[1, :3, 3] = [2, 0, 0]
    poses[1, :3, :3] = quaternion_matrix(0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4))  # 90 deg
    middle = Trajectory(poses, np.array([0.0, 1.0])).at(np.array([0.5, 2.0]))
    np.testing.assert_allclose(middle.positions_m, [[1, 0, 0], [2, 0, 0]])
    np.testing.assert_allclose(middle.rotations[0] @ [1, 0, 0],
                               [np.cos(np.pi / 4), np.sin(np.pi / 4), 0], atol=1e-9)
