"""`smokeclean batch` on folder sessions: poses, velocity, r_min windows, failures, resume."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean import bags
from smokeclean.cli import cli
from smokeclean.config import preset_config
from smokeclean.sessions.batch import plan_session
from smokeclean.sessions.discovery import discover_session
from smokeclean.sessions.velocity import once_per_second, scan_velocities_mps
from smokeclean.trajectories import Trajectory, write_poses
from smokeclean.trajectories.text import read_poses

from conftest import box_tunnel_scan

SCANS = 6
RATE_HZ = 4.0  # 0.25 s apart: windows of one second hold four scans


def _session(folder: Path, poses: str | None = "tum", speed_mps: float = 2.0) -> Path:
    scans = folder / "scans"
    scans.mkdir(parents=True)
    for i in range(SCANS):
        smokeclean.save(box_tunnel_scan(seed=i, beams=16, columns=512), scans / f"{i:06d}.pcd")
    times = np.arange(SCANS) / RATE_HZ
    poses_array = np.tile(np.eye(4), (SCANS, 1, 1))
    poses_array[:, 0, 3] = speed_mps * times
    if poses == "tum":
        write_poses(Trajectory(poses_array, times), folder / "poses.txt", "tum")
    elif poses == "kitti":
        write_poses(Trajectory(poses_array), folder / "poses.txt", "kitti")
        (folder / "times.txt").write_text("".join(f"{t}\n" for t in times))
    return folder


def invoke(*args):
    return CliRunner().invoke(cli, ["batch", *map(str, args)], catch_exceptions=False)


def _outputs(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file()}


def _without_timings(text: bytes) -> object:
    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in ("milliseconds", "mtime_ns")}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value
    return strip(json.loads(text))


def assert_same_outputs(a: Path, b: Path) -> None:
    """Clouds and figures byte for byte; reports and summaries equal but for timings."""
    first, second = _outputs(a), _outputs(b)
    assert first.keys() == second.keys()
    for name, data in first.items():
        if name.endswith(".json"):
            assert _without_timings(data) == _without_timings(second[name]), name
        elif not name.endswith(".csv"):
            assert data == second[name], name


def test_velocity_from_poses_matches_a_hand_computation():
    times = np.array([0.0, 0.1, 0.2, 0.3])
    positions = np.array([[0, 0, 0], [0.1, 0, 0], [0.3, 0, 0], [0.6, 0, 0]], float)
    # central differences: 1, 1.5, 2.5 m/s inside, one-sided 1 and 3 m/s at the ends
    raw = scan_velocities_mps(times, positions, times, window_s=1e-9)
    np.testing.assert_allclose(raw, [1.0, 1.5, 2.5, 3.0])
    # smoothed over +-0.125 s: 0.1 s -> mean(1, 1.5, 2.5), 0.2 s -> mean(1.5, 2.5, 3); 0.15 s
    # lies halfway between them
    smooth = scan_velocities_mps(times, positions, np.array([0.1, 0.15, 0.2]), window_s=0.25)
    np.testing.assert_allclose(smooth, [5 / 3, 2.0, 7 / 3])


def test_r_min_windows_open_once_per_second():
    times = np.arange(10) * 0.3  # 0, 0.3, ..., 2.7
    np.testing.assert_array_equal(once_per_second(times), [0, 0, 0, 0, 4, 4, 4, 4, 8, 8])


@pytest.mark.parametrize("poses", ["tum", "kitti", None])
def test_plans_take_velocity_from_poses_or_the_option(tmp_path, poses):
    folder = _session(tmp_path / "s", poses, speed_mps=2.0)
    config = preset_config("paper")
    plans = plan_session(discover_session(folder, rate_hz=RATE_HZ), config, velocity_mps=1.2)
    velocities = [p.velocity_mps for p in plans]
    if poses is None:
        assert velocities == [1.2] * SCANS and plans[0].velocity_from == "--velocity"
    else:
        np.testing.assert_allclose(velocities, 2.0, atol=1e-6)
    assert [p.window_first for p in plans] == [0, 0, 0, 0, 4, 4]


def test_batch_writes_the_session_and_a_rerun_changes_nothing(tmp_path):
    folder = _session(tmp_path / "run1")
    out = tmp_path / "out"
    first = invoke(folder, "-o", out, "-j", "1", "--preset", "paper")
    assert first.exit_code == 0, first.output
    session_out = out / "run1"
    summary = json.loads((session_out / "summary.json").read_text())
    assert summary["totals"] == {**summary["totals"], "scans": SCANS, "ok": SCANS, "failed": 0}
    rows = summary["scans"]
    np.testing.assert_allclose([r["velocity_mps"] for r in rows], 2.0, atol=1e-6)
    assert all(r["velocity_from"] == "poses" for r in rows)
    # r_min is chosen by the first scan of each one-second window
    r_mins = [r["r_min_m"] for r in rows]
    assert r_mins[1:4] == [r_mins[0]] * 3 and r_mins[5] == r_mins[4]
    for row in rows:
        clean = smokeclean.load(session_out / "clean" / "scans" / f"{row['scan']}.pcd")
        smoke = smokeclean.load(session_out / "smoke" / "scans" / f"{row['scan']}.pcd")
        assert len(clean) + len(smoke) == row["points"] and len(smoke) == row["removed_points"]
    assert (session_out / "weibull.png").exists() and (session_out / "summary.csv").exists()
    for tree in ("clean", "smoke"):  # each tree is a session: the poses copied as they are
        assert (session_out / tree / "poses.txt").read_bytes() == \
            (folder / "poses.txt").read_bytes()
    assert summary["trees"] == {"clean": "clean", "smoke": "smoke"}
    assert sorted(p.name for p in session_out.iterdir()) == [
        "clean", "reports", "smoke", "summary.csv", "summary.json", "weibull.png"]
    assert not list((session_out / "reports").glob("*.weibull.png"))
    before = {p: p.stat().st_mtime_ns for p in session_out.rglob("*")}
    again = invoke(folder, "-o", out, "-j", "1", "--preset", "paper")
    assert again.exit_code == 0 and f"cleaned 0, up to date {SCANS}" in again.output
    assert {p: p.stat().st_mtime_ns for p in session_out.rglob("*")} == before


def test_changing_an_option_or_an_input_redoes_what_it_affects(tmp_path):
    folder = _session(tmp_path / "run1", None)
    out = tmp_path / "out"
    sample = ("--set", "session.sample_scans=2")  # the session's decision from scans 0 and 5
    assert invoke(folder, "-o", out, "-j", "1", *sample).exit_code == 0
    changed = invoke(folder, "-o", out, "-j", "1", *sample, "--set", "intensity.quantile=0.98")
    assert f"cleaned {SCANS}, up to date 0" in changed.output
    smokeclean.save(box_tunnel_scan(seed=99, beams=16, columns=512),
                    folder / "scans" / "000002.pcd")
    one = invoke(folder, "-o", out, "-j", "1", *sample, "--set", "intensity.quantile=0.98")
    assert f"cleaned 1, up to date {SCANS - 1}" in one.output
    ledger = out / "run1" / "reports" / "session.json"
    fitted = json.loads(ledger.read_text())
    smokeclean.save(box_tunnel_scan(seed=98, beams=16, columns=512),
                    folder / "scans" / "000005.pcd")  # a scan the decision sampled: refitted,
    same = invoke(folder, "-o", out, "-j", "1", *sample, "--set", "intensity.quantile=0.98")
    assert f"cleaned 1, up to date {SCANS - 1}" in same.output  # to the same scale
    refitted = json.loads(ledger.read_text())
    assert refitted["made_from"] != fitted["made_from"] and \
        refitted["fitted"] == fitted["fitted"] == {"aerosol": {"range_compensation": "off"}}
    forced = invoke(folder, "-o", out, "-j", "1", *sample, "--set", "intensity.quantile=0.98",
                    "--force")
    assert f"cleaned {SCANS}, up to date 0" in forced.output


def test_a_bad_scan_is_isolated_and_the_batch_exits_1(tmp_path):
    folder = _session(tmp_path / "run1", None)
    (folder / "scans" / "000003.pcd").write_bytes(b"# .PCD v0.7\nFIELDS x y z\nbroken")
    out = tmp_path / "out"
    result = invoke(folder, "-o", out, "-j", "1")
    assert result.exit_code == 1 and "1 scans failed" in result.output
    assert "run1/000003" in result.output
    rows = json.loads((out / "run1" / "summary.json").read_text())["scans"]
    assert [r["status"] == "ok" for r in rows] == [True, True, True, False, True, True]
    assert rows[3]["status"].startswith("failed: ")
    assert (out / "run1" / "reports" / "000004.report.json").exists()
    # the failed scan passed through into clean/ as it is, and left out of smoke/
    assert (out / "run1" / "clean" / "scans" / "000003.pcd").read_bytes() == \
        (folder / "scans" / "000003.pcd").read_bytes()
    assert not (out / "run1" / "smoke" / "scans" / "000003.pcd").exists()


def test_the_process_pool_gives_the_in_process_result(tmp_path):
    folder = _session(tmp_path / "run1")
    assert invoke(folder, "-o", tmp_path / "serial", "-j", "1").exit_code == 0
    assert invoke(folder, "-o", tmp_path / "pool", "-j", "2").exit_code == 0
    assert_same_outputs(tmp_path / "serial", tmp_path / "pool")


def test_kill_9_then_resume_equals_an_uninterrupted_run(tmp_path):
    folder = _session(tmp_path / "run1")
    assert invoke(folder, "-o", tmp_path / "clean", "-j", "1", "--figures").exit_code == 0
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "smokeclean", "batch", str(folder), "-o", str(out), "-j",
               "1", "--figures"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while not list(out.glob("run1/reports/*.report.json")) and time.time() < deadline:
        time.sleep(0.02)
    process.kill()
    process.wait()
    resumed = subprocess.run(command, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert_same_outputs(tmp_path / "clean", out)
    assert not [p for p in out.rglob("*") if ".tmp-" in p.name]


def test_dask_local_cluster_gives_the_pool_result(tmp_path):
    pytest.importorskip("dask.distributed")
    folder = _session(tmp_path / "run1")
    assert invoke(folder, "-o", tmp_path / "pool", "-j", "2").exit_code == 0
    result = invoke(folder, "-o", tmp_path / "dask", "-j", "2", "--dask", "local")
    assert result.exit_code == 0, result.output
    assert_same_outputs(tmp_path / "pool", tmp_path / "dask")


def test_kitti_poses_without_times_need_a_rate(tmp_path):
    folder = _session(tmp_path / "run1", "kitti")
    (folder / "times.txt").unlink()
    result = invoke(folder, "-o", tmp_path / "out")
    assert result.exit_code == 1 and "times.txt" in result.output and "--rate" in result.output
    assert invoke(folder, "-o", tmp_path / "out", "--rate", "4", "-j", "1").exit_code == 0


# --- bags ----------------------------------------------------------------------------------------

def _structured(cloud) -> np.ndarray:
    dtype = np.dtype([(name, cloud.fields[name].dtype) for name in cloud.fields])
    points = np.zeros(len(cloud), dtype)
    for name in cloud.fields:
        points[name] = cloud.fields[name]
    return points


@pytest.mark.parametrize("fmt", ["rosbag1", "rosbag2-sqlite3", "rosbag2-mcap"])
def test_a_bag_round_trips_through_batch(tmp_path, fmt):
    from test_rosbag import POINTS, T0_NS, Bag, raw_messages

    bag = Bag(fmt)
    scans = []
    for i in range(SCANS):
        stamp = T0_NS + int(i * 1e9 / RATE_HZ)
        points = _structured(box_tunnel_scan(seed=i, beams=16, columns=512))
        scans.append(points)
        bag.add(POINTS, stamp, bag.cloud(points, stamp - 5))
        bag.add("/odom", stamp + 1, bag.odometry(stamp + 1, (2.0 * i / RATE_HZ, 0, 0),
                                                   (0, 0, 0, 1), child="velodyne"))
        bag.add("/chatter", stamp + 2, bag.string(f"scan {i}"))
    src = bag.write(tmp_path / "in")
    out = tmp_path / "out"
    result = invoke(src, "-o", out, "-j", "1", "--marked")
    assert result.exit_code == 0, result.output
    session_out = out / "session"
    rows = json.loads((session_out / "summary.json").read_text())["scans"]
    np.testing.assert_allclose([r["velocity_mps"] for r in rows], 2.0, atol=1e-3)
    dst, removed_bag = session_out / "clean" / src.name, session_out / "smoke" / src.name
    assert bags.bag_format(dst) == bags.bag_format(removed_bag) == fmt
    before = list(bags.read_scans(src, POINTS))
    clean = list(bags.read_scans(dst, POINTS))
    smoke = list(bags.read_scans(removed_bag, POINTS))
    for original, kept, removed, row in zip(before, clean, smoke, rows):
        for part in (kept, removed):
            assert (part.log_time_ns, part.header_stamp_ns, part.frame_id) == (
                original.log_time_ns, original.header_stamp_ns, original.frame_id)
        assert len(kept.cloud) + len(removed.cloud) == len(original.cloud) == row["points"]
        assert len(removed.cloud) == row["removed_points"]
        marked = smokeclean.load(session_out / "reports" / f"{row['scan']}.marked.pcd")
        assert int((marked.column("stage") != 0).sum()) == len(removed.cloud)
        for name, values in original.cloud.fields.items():
            merged = np.concatenate([kept.cloud.fields[name], removed.cloud.fields[name]])
            np.testing.assert_array_equal(np.sort(merged), np.sort(values))
    others = {"/odom", "/chatter"}
    assert raw_messages(dst, others) == raw_messages(removed_bag, others) == \
        raw_messages(src, others)
    assert json.loads((session_out / "summary.json").read_text())["trees"] == {
        "clean": f"clean/{src.name}", "smoke": f"smoke/{src.name}"}
    poses = read_poses(session_out / "poses.txt")  # the odometry at each scan's stamp
    np.testing.assert_allclose(poses.positions_m[:, 0], 2.0 * np.arange(SCANS) / RATE_HZ,
                               atol=1e-6)
    mtimes = {p: p.stat().st_mtime_ns for p in session_out.rglob("*")}
    again = invoke(src, "-o", out, "-j", "1", "--marked")
    assert again.exit_code == 0 and f"up to date {SCANS}" in again.output
    assert {p: p.stat().st_mtime_ns for p in session_out.rglob("*")} == mtimes
    copy = tmp_path / "copy" / src.name  # the same bag, copied: its messages hold the same
    copy.parent.mkdir()
    _copy_tree(src, copy) if src.is_dir() else shutil.copyfile(src, copy)
    copied = invoke(copy, "-o", out, "-j", "1", "--marked")
    assert copied.exit_code == 0 and f"cleaned 0, up to date {SCANS}" in copied.output


def test_a_session_that_cannot_be_read_fails_alone(tmp_path):
    good = _session(tmp_path / "good", None)
    bad_poses = _session(tmp_path / "bad_poses")
    (bad_poses / "poses.txt").write_text("0 1 2\n")
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    out = tmp_path / "out"
    result = invoke(bad_poses, broken, good, "-o", out, "-j", "1")
    assert result.exit_code == 1
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert len(errors) == 3 and "Traceback" not in result.output
    assert f"{bad_poses / 'poses.txt'}: line 1: expected 8 numbers" in errors[0]
    assert str(broken) in errors[1]
    assert errors[2].endswith("2 of 3 sessions failed; see the lines above and summary.csv")
    summary = json.loads((out / "good" / "summary.json").read_text())
    assert summary["totals"]["ok"] == SCANS
    assert not (out / "bad_poses").exists() and not (out / "broken").exists()


def test_a_session_that_fails_while_cleaning_fails_alone(tmp_path, monkeypatch):
    from smokeclean.errors import OutputError
    from smokeclean.sessions import batch

    first, second = _session(tmp_path / "first", None), _session(tmp_path / "second", None)
    write_summary = batch._write_summary

    def failing(run, *args):
        if run.session.name == "first":
            raise OutputError(f"{run.out.root / 'summary.json'}: cannot be written (disk full)")
        return write_summary(run, *args)

    monkeypatch.setattr(batch, "_write_summary", failing)
    result = invoke(first, second, "-o", tmp_path / "out", "-j", "1")
    assert result.exit_code == 1
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert "first/summary.json: cannot be written (disk full)" in errors[0]
    assert "1 of 2 sessions failed" in errors[-1]
    assert (tmp_path / "out" / "second" / "summary.json").is_file()


@pytest.mark.parametrize("drop_failed", [False, True])
def test_a_damaged_message_fails_alone_and_the_cleaned_bag_keeps_its_length(tmp_path,
                                                                           drop_failed):
    """A truncated data field in message 5 failed messages 0-7 (all blamed on 5), and no
    cleaned bag was written while any scan failed."""
    from test_rosbag import POINTS, T0_NS, Bag, raw_messages

    bag = Bag("rosbag2-sqlite3")
    for i in range(8):
        stamp = T0_NS + int(i * 1e9 / RATE_HZ)
        message = bag.cloud(_structured(box_tunnel_scan(seed=i, beams=8, columns=256)), stamp)
        if i == 5:
            message.data = message.data[:-10]
        bag.add(POINTS, stamp, message)
    src = bag.write(tmp_path / "in")
    out = tmp_path / "out"
    result = invoke(src, "-o", out, "-j", "1", *(["--drop-failed"] if drop_failed else []))
    assert result.exit_code == 1
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert len(errors) == 2 and "session/000005: " in errors[0] and "message 5:" in errors[0]
    assert "truncated" in errors[0] and "1 scans failed" in errors[1]
    summary = json.loads((out / "session" / "summary.json").read_text())
    assert [row["status"] == "ok" for row in summary["scans"]] == [i != 5 for i in range(8)]
    assert summary["failed_scans"] == ("dropped" if drop_failed else "passed through")
    cleaned = out / "session" / "clean" / src.name
    source = [m for m in raw_messages(src) if m[0] == POINTS]
    written = [m for m in raw_messages(cleaned) if m[0] == POINTS]
    assert len(written) == 7 if drop_failed else len(written) == 8 and written[5] == source[5]
    assert len(list(bags.read_scans(out / "session" / "smoke" / src.name, POINTS))) == 7


def _copy_tree(src: Path, dst: Path) -> None:
    """``cp -r``: the bytes, not the times."""
    shutil.copytree(src, dst, copy_function=shutil.copyfile)


def _no_hashing(monkeypatch) -> None:
    from smokeclean.io import content

    monkeypatch.setattr(content, "sha256_file", lambda path: pytest.fail(f"read {path}"))


def test_a_copied_output_folder_is_up_to_date_by_content(tmp_path, monkeypatch):
    """cp -r of an output folder redid every scan (their times had moved)."""
    folder = _session(tmp_path / "run1")
    assert invoke(folder, "-o", tmp_path / "out", "-j", "1", "--preset", "paper").exit_code == 0
    _copy_tree(tmp_path / "out", tmp_path / "copy")
    clouds = {p: p.read_bytes() for p in (tmp_path / "copy").rglob("*.pcd")}
    again = invoke(folder, "-o", tmp_path / "copy", "-j", "1", "--preset", "paper")
    assert again.exit_code == 0 and f"cleaned 0, up to date {SCANS}" in again.output
    assert {p: p.read_bytes() for p in clouds} == clouds
    with monkeypatch.context() as patch:  # the reports now hold the copies' times
        _no_hashing(patch)
        third = invoke(folder, "-o", tmp_path / "copy", "-j", "1", "--preset", "paper")
    assert f"cleaned 0, up to date {SCANS}" in third.output


def test_a_copied_session_is_up_to_date_and_a_changed_scan_is_redone(tmp_path):
    folder = _session(tmp_path / "a" / "run1")
    out = tmp_path / "out"
    alone = ("--no-temporal",)  # each scan alone: only its r_min window ties scans together
    assert invoke(folder, "-o", out, "-j", "1", "--preset", "paper", *alone).exit_code == 0
    copy = tmp_path / "b" / "run1"
    _copy_tree(folder, copy)
    again = invoke(copy, "-o", out, "-j", "1", "--preset", "paper", *alone)
    assert f"cleaned 0, up to date {SCANS}" in again.output
    # other bytes of the same size, a new time: found by content; scan 4 opens the second
    # one-second window, so both scans of that window are redone
    scan = copy / "scans" / "000004.pcd"
    data = bytearray(scan.read_bytes())
    data[-4:] = bytes(4)
    scan.write_bytes(bytes(data))
    changed = invoke(copy, "-o", out, "-j", "1", "--preset", "paper", *alone)
    assert f"cleaned 2, up to date {SCANS - 2}" in changed.output
    data = bytearray((copy / "scans" / "000001.pcd").read_bytes())
    data[-4:] = bytes(4)
    (copy / "scans" / "000001.pcd").write_bytes(bytes(data))
    inside = invoke(copy, "-o", out, "-j", "1", "--preset", "paper", *alone)
    assert f"cleaned 1, up to date {SCANS - 1}" in inside.output


def test_outputs_rewritten_with_the_same_bytes_are_up_to_date(tmp_path):
    """Two runs into one folder: a set whose files the other run rewrote (same bytes, later
    times) was redone by the next rerun."""
    folder = _session(tmp_path / "run1")
    out = tmp_path / "out"
    assert invoke(folder, "-o", out, "-j", "1", "--figures").exit_code == 0
    later = time.time() + 5
    for path in (out / "run1").rglob("*"):
        if path.is_file() and not path.name.endswith(".report.json"):
            os.utime(path, (later, later))
    again = invoke(folder, "-o", out, "-j", "1", "--figures")
    assert f"cleaned 0, up to date {SCANS}" in again.output


def test_two_concurrent_runs_leave_a_session_that_is_up_to_date(tmp_path):
    """The race itself (the test above makes its outcome happen every time)."""
    folder = _session(tmp_path / "run1", None)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "smokeclean", "batch", str(folder), "-o", str(out), "-j",
               "1"]
    runs = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for _ in range(2)]
    for run in runs:
        _, stderr = run.communicate(timeout=300)
        assert run.returncode == 0, stderr
    again = invoke(folder, "-o", out, "-j", "1")
    assert f"cleaned 0, up to date {SCANS}" in again.output


def _split_recording(folder: Path, files: int = 3, per_file: int = 2, overlap: bool = False):
    """One ROS1 recording split into ``files`` bags (``rec_<n>.bag``), with odometry."""
    from test_rosbag import POINTS, T0_NS, Bag

    paths = []
    for k in range(files):
        bag = Bag("rosbag1")
        for j in range(per_file):
            i = j * files + k if overlap else k * per_file + j  # overlap: interleaved in time
            stamp = T0_NS + int(i * 1e9 / RATE_HZ)
            bag.add(POINTS, stamp, bag.cloud(_structured(box_tunnel_scan(
                seed=i, beams=8, columns=256)), stamp))
            bag.add("/odom", stamp + 1, bag.odometry(stamp + 1, (2.0 * i / RATE_HZ, 0, 0),
                                                       (0, 0, 0, 1), child="velodyne"))
        paths.append(bag.write(folder, name=f"rec_{k}"))
    return paths


def test_split_ros1_bags_are_one_session(tmp_path):
    """Split ROS1 bags were not read as one session."""
    from test_rosbag import POINTS

    paths = _split_recording(tmp_path / "in")
    for given, out in ((paths[::-1], tmp_path / "out"), ([tmp_path / "in"], tmp_path / "dir")):
        result = invoke(*given, "-o", out, "-j", "1")
        assert result.exit_code == 0, result.output
        assert "rec: 6 scans, cleaned 6" in result.stdout
        rows = json.loads((out / "rec" / "summary.json").read_text())["scans"]
        np.testing.assert_allclose([r["velocity_mps"] for r in rows], 2.0, atol=1e-3)
        for path in paths:  # each file cleaned into its own files
            for tree in ("clean", "smoke"):
                cleaned = [scan.log_time_ns for scan in bags.read_scans(
                    out / "rec" / tree / path.name, POINTS)]
                assert cleaned == [scan.log_time_ns for scan in bags.read_scans(path, POINTS)]
                assert len(cleaned) == 2
    overlapping = _split_recording(tmp_path / "overlap", overlap=True)
    result = invoke(*overlapping, "-o", tmp_path / "x", "-j", "1")
    assert result.exit_code == 1 and "overlap in time" in result.stderr


@pytest.mark.parametrize("fmt", ["kiss-icp", "liosam", "kitti"])
def test_kitti_layout_with_poses_of_any_trajectory_format(tmp_path, fmt):
    """batch --poses read TUM and KITTI only; it reads what map --trajectory reads."""
    from test_maps import write_trajectory
    from test_session_outputs import kitti_sequence

    folder = tmp_path / "00"
    times = kitti_sequence(folder)
    poses = np.tile(np.eye(4), (len(times), 1, 1))
    poses[:, 0, 3] = 2.0 * times
    trajectory = write_trajectory(tmp_path, fmt, poses, times)
    result = invoke(folder, "--poses", trajectory, "-o", tmp_path / "out", "-j", "1")
    assert result.exit_code == 0, result.output
    rows = json.loads((tmp_path / "out" / "00" / "summary.json").read_text())["scans"]
    np.testing.assert_allclose([r["velocity_mps"] for r in rows], 2.0, atol=1e-3)
