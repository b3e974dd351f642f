"""What batch writes is what a user's next tool takes as it is: ``clean/`` and ``smoke/`` trees in
the session's own layout and formats, each a session of its own, and batch run on them again."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean import bags
from smokeclean.cli import cli
from smokeclean.cloud import Cloud
from smokeclean.trajectories import Trajectory, write_poses

from conftest import box_tunnel_scan

SCANS = 4
RATE_HZ = 4.0


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def folder_session(folder: Path) -> Path:
    (folder / "scans").mkdir(parents=True)
    for i in range(SCANS):
        smokeclean.save(box_tunnel_scan(seed=i, beams=16, columns=512),
                        folder / "scans" / f"{i:06d}.pcd")
    times = np.arange(SCANS) / RATE_HZ
    poses = np.tile(np.eye(4), (SCANS, 1, 1))
    poses[:, 0, 3] = 2.0 * times
    write_poses(Trajectory(poses), folder / "poses.txt", "kitti")
    (folder / "times.txt").write_text("# seconds\n" + "".join(f"{t}\n" for t in times))
    return folder


def assert_partition_of(first_clean: Path, again: Path, name: str) -> None:
    """The second pass's kept and removed points are exactly the first pass's kept points."""
    before = smokeclean.load(first_clean / name)
    kept, removed = (smokeclean.load(again / tree / name) for tree in ("clean", "smoke"))
    assert len(kept) + len(removed) == len(before)
    for field, values in before.fields.items():
        merged = np.concatenate([kept.fields[field], removed.fields[field]])
        np.testing.assert_array_equal(np.sort(merged, axis=0), np.sort(values, axis=0))


def test_a_cleaned_folder_session_is_a_session_batch_takes_again(tmp_path):
    """`batch cleaned/sess -o again/` failed: scans/ mixed *.clean.pcd and *.smoke.pcd."""
    source = folder_session(tmp_path / "run1")
    out = tmp_path / "out"
    assert invoke("batch", source, "-o", out, "-j", "1").exit_code == 0
    for tree in ("clean", "smoke"):
        assert listing(out / "run1" / tree) == listing(source)  # the same files, same names
        for name in ("poses.txt", "times.txt"):
            assert (out / "run1" / tree / name).read_bytes() == (source / name).read_bytes()
    result = invoke("batch", out / "run1" / "clean", "-o", tmp_path / "again", "-j", "1")
    assert result.exit_code == 0, result.output
    rows = summary(tmp_path / "again" / "clean")["scans"]
    assert len(rows) == SCANS and all(row["velocity_from"] == "poses" for row in rows)
    np.testing.assert_allclose([row["velocity_mps"] for row in rows], 2.0, atol=1e-6)
    for i in range(SCANS):
        assert_partition_of(out / "run1" / "clean", tmp_path / "again" / "clean",
                            f"scans/{i:06d}.pcd")


def test_a_dropped_scan_leaves_its_lines_out_of_the_trees(tmp_path):
    source = folder_session(tmp_path / "run1")
    (source / "scans" / "000002.pcd").write_bytes(b"# .PCD v0.7\nFIELDS x y z\nbroken")
    out = tmp_path / "out"
    assert invoke("batch", source, "-o", out, "-j", "1", "--drop-failed").exit_code == 1
    poses = (source / "poses.txt").read_text().splitlines(keepends=True)
    times = (source / "times.txt").read_text().splitlines(keepends=True)
    for tree in ("clean", "smoke"):
        folder = out / "run1" / tree
        assert sorted(p.name for p in (folder / "scans").iterdir()) == [
            "000000.pcd", "000001.pcd", "000003.pcd"]
        assert (folder / "poses.txt").read_text() == "".join(poses[:2] + poses[3:])
        assert (folder / "times.txt").read_text() == "".join(times[:3] + times[4:])
    assert invoke("batch", out / "run1" / "clean", "-o", tmp_path / "again", "-j",
                  "1").exit_code == 0
    # the scan fixed, without --drop-failed: the trees hold it again
    smokeclean.save(box_tunnel_scan(seed=2, beams=16, columns=512), source / "scans" /
                    "000002.pcd")
    assert invoke("batch", source, "-o", out, "-j", "1").exit_code == 0
    assert (out / "run1" / "smoke" / "poses.txt").read_bytes() == \
        (source / "poses.txt").read_bytes()
    assert len(list((out / "run1" / "smoke" / "scans").iterdir())) == SCANS


def test_a_scan_gone_from_the_session_goes_from_the_trees(tmp_path):
    source = folder_session(tmp_path / "run1")
    out = tmp_path / "out"
    assert invoke("batch", source, "-o", out, "-j", "1").exit_code == 0
    (source / "scans" / "000003.pcd").unlink()
    for name in ("poses.txt", "times.txt"):
        lines = (source / name).read_text().splitlines(keepends=True)
        (source / name).write_text("".join(lines[:-1]))
    assert invoke("batch", source, "-o", out, "-j", "1").exit_code == 0
    for tree in ("clean", "smoke"):
        assert listing(out / "run1" / tree) == listing(source)


def kitti_sequence(sequence: Path) -> np.ndarray:
    """``velodyne/*.bin`` and ``times.txt`` of a KITTI odometry sequence; returns the times."""
    (sequence / "velodyne").mkdir(parents=True)
    for i in range(SCANS):
        cloud = box_tunnel_scan(seed=i, beams=16, columns=512)
        smokeclean.save(Cloud({n: cloud.fields[n] for n in ("x", "y", "z", "intensity")}),
                        sequence / "velodyne" / f"{i:06d}.bin")
    times = np.arange(SCANS) / RATE_HZ
    (sequence / "times.txt").write_text("".join(f"{t:e}\n" for t in times))
    return times


def test_kitti_velodyne_bin_stays_bin_with_its_times_calib_and_poses(tmp_path):
    sequence = tmp_path / "00"
    kitti_sequence(sequence)
    (sequence / "calib.txt").write_text("Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n")
    poses = np.tile(np.eye(4), (SCANS, 1, 1))
    poses[:, 0, 3] = 2.0 * np.arange(SCANS) / RATE_HZ
    write_poses(Trajectory(poses), tmp_path / "00.txt", "kitti")
    out = tmp_path / "out"
    assert invoke("batch", sequence, "--poses", tmp_path / "00.txt", "-o", out,
                  "-j", "1").exit_code == 0
    for tree in ("clean", "smoke"):
        folder = out / "00" / tree
        assert sorted(p.name for p in (folder / "velodyne").iterdir()) == [
            f"{i:06d}.bin" for i in range(SCANS)]
        for name in ("times.txt", "calib.txt"):
            assert (folder / name).read_bytes() == (sequence / name).read_bytes()
        assert (folder / "poses.txt").read_bytes() == (tmp_path / "00.txt").read_bytes()
    assert summary(out / "00")["layout"] == "kitti"
    result = invoke("batch", out / "00" / "clean", "-o", tmp_path / "again", "-j", "1")
    assert result.exit_code == 0, result.output
    rows = summary(tmp_path / "again" / "clean")["scans"]
    np.testing.assert_allclose([row["velocity_mps"] for row in rows], 2.0, atol=1e-6)
    assert_partition_of(out / "00" / "clean", tmp_path / "again" / "clean",
                        "velodyne/000001.bin")


def test_las_scans_keep_their_header(tmp_path):
    import laspy

    scans = tmp_path / "survey" / "scans"
    scans.mkdir(parents=True)
    for i in range(2):
        cloud = box_tunnel_scan(seed=i, beams=16, columns=512)
        header = laspy.LasHeader(point_format=1, version="1.2")
        header.scales = np.array([0.001, 0.001, 0.001])
        header.offsets = np.array([100.0, 200.0, 0.0])
        header.vlrs.append(laspy.VLR("smokeclean-test", 42, "a custom record", b"\x01\x02"))
        data = laspy.LasData(header)
        data.x, data.y, data.z = (cloud.fields[a].astype(np.float64) for a in "xyz")
        data.intensity = cloud.fields["intensity"].astype(np.uint16)
        data.write(str(scans / f"{i:06d}.laz"))
    out = tmp_path / "out"
    assert invoke("batch", tmp_path / "survey", "-o", out, "-j", "1").exit_code == 0
    for i in range(2):
        source = laspy.read(str(scans / f"{i:06d}.laz"))
        kept = laspy.read(str(out / "survey" / "clean" / "scans" / f"{i:06d}.laz"))
        removed = laspy.read(str(out / "survey" / "smoke" / "scans" / f"{i:06d}.laz"))
        assert kept.header.point_count + removed.header.point_count == len(source.points)
        for written in (kept, removed):
            assert written.header.point_format.id == 1 and written.header.version == "1.2"
            np.testing.assert_array_equal(written.header.scales, source.header.scales)
            np.testing.assert_array_equal(written.header.offsets, source.header.offsets)
            assert [(v.user_id, v.record_id) for v in written.header.vlrs] == [
                ("smokeclean-test", 42)]


@pytest.mark.parametrize("fmt", ["rosbag1", "rosbag2-sqlite3", "rosbag2-mcap"])
def test_a_cleaned_bag_is_a_bag_batch_takes_again_and_map_reads(tmp_path, fmt):
    from test_rosbag import POINTS, T0_NS, Bag

    bag = Bag(fmt)
    for i in range(SCANS):
        stamp = T0_NS + int(i * 1e9 / RATE_HZ)
        cloud = box_tunnel_scan(seed=i, beams=16, columns=512)
        points = np.zeros(len(cloud), [(n, cloud.fields[n].dtype) for n in cloud.fields])
        for name in cloud.fields:
            points[name] = cloud.fields[name]
        bag.add(POINTS, stamp, bag.cloud(points, stamp))
        bag.add("/odom", stamp + 1, bag.odometry(stamp + 1, (2.0 * i / RATE_HZ, 0, 0),
                                                   (0, 0, 0, 1), child="velodyne"))
    src = bag.write(tmp_path / "in", name="mission")
    out = tmp_path / "out"
    assert invoke("batch", src, "-o", out, "-j", "1").exit_code == 0
    cleaned = out / "mission" / "clean" / src.name
    if cleaned.is_dir():  # `cp dir/*` takes every file the metadata names
        assert not [p.name for p in cleaned.iterdir() if p.name.startswith(".")]
    result = invoke("batch", cleaned, "-o", tmp_path / "again", "-j", "1")
    assert result.exit_code == 0, result.output
    again = tmp_path / "again" / "mission"
    rows = summary(again)["scans"]
    np.testing.assert_allclose([row["velocity_mps"] for row in rows], 2.0, atol=1e-3)
    first = [scan.cloud for scan in bags.read_scans(cleaned, POINTS)]
    second = [(k.cloud, r.cloud) for k, r in zip(
        bags.read_scans(again / "clean" / src.name, POINTS),
        bags.read_scans(again / "smoke" / src.name, POINTS))]
    assert [len(k) + len(r) for k, r in second] == [len(c) for c in first]
    maps = invoke("map", "--session", out / "mission", "--voxel", "0.1", "--carve", "-o",
                  tmp_path / "maps")
    assert maps.exit_code == 0, maps.output
    carved = json.loads((tmp_path / "maps" / "mission.map.report.json").read_text())
    assert carved["scans"] == SCANS
    assert carved["points"] == len(smokeclean.load(tmp_path / "maps" / "mission.map.clean.pcd"))\
        + len(smokeclean.load(tmp_path / "maps" / "mission.map.smoke.pcd"))


def test_the_trees_follow_the_sessions_files(tmp_path):
    """A poses.txt edited without changing a pose reaches the trees; nothing is cleaned."""
    source = folder_session(tmp_path / "run1")
    out = tmp_path / "out"
    assert invoke("batch", source, "-o", out, "-j", "1").exit_code == 0
    (source / "poses.txt").write_text("# KITTI poses\n" + (source / "poses.txt").read_text())
    again = invoke("batch", source, "-o", out, "-j", "1")
    assert f"cleaned 0, up to date {SCANS}" in again.output
    for tree in ("clean", "smoke"):
        assert (out / "run1" / tree / "poses.txt").read_bytes() == \
            (source / "poses.txt").read_bytes()
