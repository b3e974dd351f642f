"""Everything the user should know reaches the terminal: every warning a scan gets, a full or
read-only disk as one line, messages that name their file and line, nothing dropped silently."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli
from smokeclean.cloud import Cloud
from smokeclean.errors import InputError
from smokeclean.trajectories import Trajectory, write_poses
from smokeclean.trajectories.text import read_poses

from conftest import box_tunnel_scan
from test_rosbag import POINTS, T0_NS, Bag, rich_points

SCANS = 4


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def lines(result, kind: str) -> list[str]:
    return [line for line in result.stderr.splitlines() if line.startswith(f"smokeclean: {kind}")]


def session(folder: Path, shift_m: float = 0.0, poses: bool = True) -> Path:
    scans = folder / "scans"
    scans.mkdir(parents=True)
    for i in range(SCANS):
        cloud = box_tunnel_scan(seed=i, beams=16, columns=256)
        if shift_m:  # a scan in the world frame, far from its sensor origin
            cloud = Cloud({**cloud.fields, "x": cloud.fields["x"] + np.float32(shift_m)})
        smokeclean.save(cloud, scans / f"{i:06d}.pcd")
    if poses:
        positions = np.tile(np.eye(4), (SCANS, 1, 1))
        positions[:, 0, 3] = np.arange(SCANS) * 0.2
        write_poses(Trajectory(positions, np.arange(SCANS) * 0.1), folder / "poses.txt")
    return folder


def test_every_warning_of_a_scan_is_printed_once_counted(tmp_path):
    """World-frame scans (nothing removed) said so only in summary.csv."""
    world = session(tmp_path / "world", shift_m=500.0)
    smokeclean.save(box_tunnel_scan(seed=9, beams=16, columns=256), world / "scans" /
                    "000004.pcd")  # one scan in its sensor frame
    (world / "poses.txt").unlink()
    result = invoke("batch", world, "-o", tmp_path / "out", "-j", "1", "--rate", "10")
    assert result.exit_code == 0, result.output
    warnings = lines(result, "warning")
    assert warnings == [f"smokeclean: warning: world: {SCANS} scans: aerosol: no points left in "
                        "the all band (first 000000)"]
    rows = json.loads((tmp_path / "out" / "world" / "summary.json").read_text())["scans"]
    assert [row["removed_points"] for row in rows[:SCANS]] == [0] * SCANS


def test_a_dangling_link_among_the_scans_is_an_error_line(tmp_path):
    """A broken symlink was skipped: "29 scans", exit 0."""
    folder = session(tmp_path / "run", poses=False)
    (folder / "scans" / "000009.pcd").symlink_to(tmp_path / "gone.pcd")
    result = invoke("batch", folder, "-o", tmp_path / "out", "-j", "1")
    assert result.exit_code == 1
    errors = lines(result, "error")
    assert errors[0] == (f"smokeclean: error: run/000009: {folder / 'scans' / '000009.pcd'}: a "
                         f"broken symbolic link (to {tmp_path / 'gone.pcd'}); restore what it "
                         "points to or remove it")
    assert f"{SCANS + 1} scans, cleaned {SCANS}" in result.stdout


@pytest.mark.parametrize(("text", "fragment"), [
    ("# t x y z qx qy qz qw\n0 0 0 0 0 0 0 1\n\n0.1 0 0 0 0 0 0 0\n",
     "poses.txt: line 4: a pose quaternion is all zeros"),
    ("0 0 0 0 0 0 0 1\n# comment\n0.2 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 1\n",
     r"poses.txt: line 4: times must increase; 0.1 is not later than 0.2 \(line 3\)"),
    ("0 0 0 0 0 0 0 1\n0.1 0 nan 0 0 0 0 1\n", "poses.txt: line 2: a pose holds NaN"),
    ("0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 1\n", "poses.txt: line 2: expected 8 numbers per line"),
])
def test_pose_messages_name_their_file_and_line(tmp_path, text, fragment):
    (tmp_path / "poses.txt").write_text(text)
    with pytest.raises(InputError, match=fragment) as error:
        read_poses(tmp_path / "poses.txt")
    assert str(error.value).startswith(str(tmp_path / "poses.txt"))


def test_times_messages_name_their_file_and_line(tmp_path):
    (tmp_path / "times.txt").write_text("0.0\n0.1\n0.1\n")
    folder = session(tmp_path / "run", poses=False)
    shutil.move(tmp_path / "times.txt", folder / "times.txt")
    result = invoke("batch", folder, "-o", tmp_path / "out")
    assert lines(result, "error")[0].startswith(
        f"smokeclean: error: {folder / 'times.txt'}: line 3: times must increase")


def test_an_empty_map_is_refused_naming_the_map(tmp_path):
    empty = tmp_path / "empty.pcd"
    smokeclean.save(box_tunnel_scan(beams=4, columns=8).select(np.zeros(32 + 400, bool)), empty)
    result = invoke("map", empty, "-o", tmp_path / "out")
    assert lines(result, "error") == [f"smokeclean: error: {empty} holds 0 points; there is "
                                      "nothing to clean"]


def _bag(tmp_path: Path, topics=(POINTS,), tf: bool = False, empty_topic: str | None = None):
    bag = Bag("rosbag2-sqlite3")
    for i in range(3):
        for topic in topics:
            bag.add(topic, T0_NS + i * 10**8, bag.cloud(rich_points(50, i), T0_NS + i * 10**8))
        if tf:
            bag.add("/tf", T0_NS + i * 10**8, bag.tf((T0_NS + i * 10**8, "map", "velodyne",
                                                      (i * 0.1, 0, 0), (0, 0, 0, 1))))
    path = bag.write(tmp_path / "in")
    if empty_topic is not None:  # declare a topic that holds no message
        from rosbags.rosbag2 import Writer

        other = tmp_path / "declared"
        with Writer(other, version=9) as writer:
            connection = writer.add_connection(empty_topic, "sensor_msgs/msg/PointCloud2",
                                               typestore=bag.types)
            writer.add_connection(POINTS, "sensor_msgs/msg/PointCloud2", typestore=bag.types)
            for topic, msgtype, log_time, message in bag.messages:
                writer.write(next(c for c in writer.connections if c.topic == topic), log_time,
                             bag.types.serialize_cdr(message, msgtype))
        assert connection
        return other
    return path


def test_topic_mistakes_are_errors(tmp_path):
    """--topic naming a topic with 0 messages gave "0 scans", exit 0; --topic on a folder was
    ignored."""
    bag = _bag(tmp_path, empty_topic="/lidar_rear")
    result = invoke("batch", bag, "--topic", "/lidar_rear", "-o", tmp_path / "out")
    assert result.exit_code == 1
    assert f"{bag}: its topic /lidar_rear holds no messages; its PointCloud2 topics with " \
           f"messages are {POINTS} (3 messages)" in lines(result, "error")[0]
    folder = session(tmp_path / "run")
    result = invoke("batch", folder, "--topic", POINTS, "-o", tmp_path / "out")
    assert result.exit_code == 1 and "--topic /points names a topic of a bag" in result.stderr
    assert not (tmp_path / "out").exists()


def test_two_cloud_topics_with_tf_only_and_a_topic_given(tmp_path):
    """The pose lookup asked for the cloud topic again: "choose one with --topic"."""
    bag = _bag(tmp_path, topics=(POINTS, "/rear"), tf=True)
    result = invoke("batch", bag, "--topic", POINTS, "-o", tmp_path / "out", "-j", "1")
    assert result.exit_code == 0, result.output
    assert "choose one" not in result.stderr
    poses = read_poses(tmp_path / "out" / "session" / "poses.txt")
    np.testing.assert_allclose(poses.positions_m[:, 0], [0.0, 0.1, 0.2], atol=1e-5)


def test_a_bag_without_poses_says_how_to_give_them(tmp_path):
    bag = _bag(tmp_path)
    result = invoke("batch", bag, "-o", tmp_path / "out", "-j", "1")
    # the bag's scans are clean: besides the poses' line, the aerosol stage says what it saw
    warnings = [w for w in lines(result, "warning") if "aerosol: removed" not in w]
    assert result.exit_code == 0 and len(warnings) == 1
    assert "has no nav_msgs/Odometry topic and no TF" in warnings[0]
    assert "--poses FILE" in warnings[0]
    assert not (tmp_path / "out" / "session" / "poses.txt").exists()
    poses = tmp_path / "poses.txt"
    poses.write_text("".join(f"{(T0_NS + i * 10**8) / 1e9!r} {i} 0 0 0 0 0 1\n" for i in range(3)))
    result = invoke("batch", bag, "--poses", poses, "-o", tmp_path / "out", "-j", "1")
    assert result.exit_code == 0
    assert not [w for w in lines(result, "warning") if "aerosol: removed" not in w]
    written = read_poses(tmp_path / "out" / "session" / "poses.txt")
    np.testing.assert_allclose(written.positions_m[:, 0], [0, 1, 2], atol=1e-5)


def test_map_of_a_session_with_failed_scans_names_them_and_refuses(tmp_path):
    """The failed scans were left out of the map without a word."""
    folder = session(tmp_path / "run")
    (folder / "scans" / "000002.pcd").write_bytes(b"# .PCD v0.7\nFIELDS x y z\nbroken")
    out = tmp_path / "out"
    assert invoke("batch", folder, "-o", out, "-j", "1").exit_code == 1
    refused = invoke("map", "--session", out / "run", "-o", tmp_path / "maps")
    assert refused.exit_code == 1
    assert "1 of 4 scans failed (000002; see its summary.csv)" in lines(refused, "error")[0]
    assert "--force" in refused.stderr and not (tmp_path / "maps").exists()
    forced = invoke("map", "--session", out / "run", "-o", tmp_path / "maps", "--force")
    assert forced.exit_code == 0
    assert lines(forced, "warning") == [f"smokeclean: warning: {out / 'run'}: the map leaves out "
                                        "the 1 scans that failed: 000002"]
    assert (tmp_path / "maps" / "run.map.pcd").is_file()


def _in_tmpfs(mount: Path, options: str, command: list[str]) -> subprocess.CompletedProcess:
    """``command`` run with a fresh tmpfs (``options``: size=..., ro) mounted at ``mount``, in
    a mount namespace of its own (needs root)."""
    mount.mkdir()
    script = f"mount -t tmpfs -o {options} tmpfs {mount} && exec \"$@\""
    return subprocess.run(["unshare", "-m", "sh", "-c", script, "sh", *command],
                          capture_output=True, text=True)


def _tmpfs_works(tmp_path: Path) -> bool:
    if shutil.which("unshare") is None:
        return False
    return _in_tmpfs(tmp_path / "probe", "size=64k", ["true"]).returncode == 0


SMOKECLEAN = [sys.executable, "-m", "smokeclean"]


def test_a_read_only_output_disk_is_one_line(tmp_path):
    """batch: a traceback from mkdir; map and filter: from the report's unlink."""
    if not _tmpfs_works(tmp_path):
        pytest.skip("needs root and unshare to mount a tmpfs")
    folder = session(tmp_path / "run")
    scan = folder / "scans" / "000000.pcd"
    for command in (["batch", str(folder)], ["filter", str(scan)], ["map", str(scan)]):
        mount = tmp_path / f"ro-{command[0]}"
        done = _in_tmpfs(mount, "size=1m,ro", [*SMOKECLEAN, *command, "-o", str(mount / "o")])
        assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
        errors = [line for line in done.stderr.splitlines() if line.strip()]
        assert errors == [f"smokeclean: error: {mount / 'o'}: cannot be written (Read-only file "
                          "system); check the folder's permissions and free space"]


def test_a_full_output_disk_is_one_line_and_the_scan_errors_stay_visible(tmp_path):
    """batch: ENOSPC from the session figure as a traceback, the scans' errors hidden."""
    if not _tmpfs_works(tmp_path):
        pytest.skip("needs root and unshare to mount a tmpfs")
    folder = session(tmp_path / "run")
    mount = tmp_path / "full"
    done = _in_tmpfs(mount, "size=160k", [*SMOKECLEAN, "batch", str(folder), "-o",
                                          str(mount / "o"), "-j", "1"])
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    errors = [line for line in done.stderr.splitlines() if "error:" in line]
    scans = [line for line in errors if line.startswith("smokeclean: error: run: ")]
    assert len(scans) == 1 and " scans: " in scans[0] and "(first 00000" in scans[0]
    assert all("No space left on device" in line for line in errors[:-1])
    assert " scans failed; see the lines above" in errors[-1]
