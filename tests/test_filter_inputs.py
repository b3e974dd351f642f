"""smokeclean filter on folders, with -j, each file once, its outputs in the input's format."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli

from conftest import box_tunnel_scan
from test_pipeline import assert_partition


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _kitti_scan(path, seed=0):
    cloud = box_tunnel_scan(beams=16, columns=256, seed=seed)
    kitti = smokeclean.Cloud.from_arrays(cloud.positions.astype(np.float32),
                                         intensity=cloud.column("intensity") / 255)
    smokeclean.save(kitti, path)
    return path


def _las_scan(path):
    """A LAS scan with integer intensity, offsets, scales and a custom VLR (written by laspy)."""
    import laspy

    cloud = box_tunnel_scan(beams=16, columns=256)
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([0.5, -0.25, 0.125])
    header.vlrs.append(laspy.VLR("smokeclean-test", 7, "a custom record", b"\x05\x06"))
    data = laspy.LasData(header)
    data.x, data.y, data.z = (cloud.positions[:, k].astype(np.float64)
                              for k in range(3))
    data.intensity = np.round(cloud.column("intensity")).astype(np.uint16)
    data.classification = np.full(len(cloud), 2, np.uint8)
    data.write(str(path))
    return path


def test_a_kitti_bin_comes_back_as_bin(tmp_path):
    scan = _kitti_scan(tmp_path / "000000.bin")
    result = invoke("filter", scan, "-o", tmp_path / "out", "--marked")
    assert result.exit_code == 0, result.output
    out = tmp_path / "out"
    clean, smoke = smokeclean.load(out / "000000.clean.bin"), smokeclean.load(
        out / "000000.smoke.bin")
    assert_partition(smokeclean.load(scan), clean, smoke)
    assert len(smoke) > 0
    marked = smokeclean.load(out / "000000.marked.pcd")  # .bin holds no stage field
    assert int((marked.column("stage") != 0).sum()) == len(smoke)
    assert not list(out.glob("*.clean.pcd"))


def test_output_format_chooses_another(tmp_path):
    scan = _kitti_scan(tmp_path / "000000.bin")
    result = invoke("filter", scan, "-o", tmp_path / "out", "--output-format", "ply")
    assert result.exit_code == 0, result.output
    assert_partition(smokeclean.load(scan), smokeclean.load(tmp_path / "out/000000.clean.ply"),
                     smokeclean.load(tmp_path / "out/000000.smoke.ply"))


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_a_las_scan_keeps_its_header_and_marks_removed_points_class_7(tmp_path, ext):
    import laspy

    scan = _las_scan(tmp_path / f"scan.{ext}")
    result = invoke("filter", scan, "-o", tmp_path / "out", "--marked")
    assert result.exit_code == 0, result.output
    out = tmp_path / "out"
    original = laspy.read(str(scan))
    clean, smoke = (laspy.read(str(out / f"scan.{kind}.{ext}")) for kind in ("clean", "smoke"))
    assert clean.header.are_points_compressed == (ext == "laz")
    assert len(clean.points) + len(smoke.points) == len(original.points) and len(smoke.points)
    for part in (clean, smoke):
        assert part.header.point_format.id == 1
        np.testing.assert_array_equal(part.header.offsets, original.header.offsets)
        np.testing.assert_array_equal(part.header.scales, original.header.scales)
        assert any(v.user_id == "smokeclean-test" and v.record_data == b"\x05\x06"
                   for v in part.header.vlrs)
    assert_partition(smokeclean.load(scan), smokeclean.load(out / f"scan.clean.{ext}"),
                     smokeclean.load(out / f"scan.smoke.{ext}"))
    marked = laspy.read(str(out / f"scan.marked.{ext}"))
    removed = np.asarray(marked["stage"]) != 0
    assert removed.sum() == len(smoke.points)
    assert (np.asarray(marked.classification)[removed] == 7).all()
    assert (np.asarray(marked.classification)[~removed] == 2).all()


def _session(tmp_path, scans=3):
    session = tmp_path / "sess"
    (session / "scans").mkdir(parents=True)
    for k in range(scans):
        smokeclean.save(box_tunnel_scan(beams=16, columns=256, seed=k),
                        session / "scans" / f"{k:06d}.pcd")
    return session


def test_filter_takes_a_session_folder_and_jobs(tmp_path):
    session = _session(tmp_path)
    one = invoke("filter", session, "-o", tmp_path / "one", "--no-figures")
    two = invoke("filter", session / "scans", "-o", tmp_path / "two", "-j", "2", "--no-figures")
    assert one.exit_code == 0 and two.exit_code == 0, one.output + two.output
    assert sorted(line.split(":")[0] for line in two.stdout.splitlines()) == \
        ["000000.pcd", "000001.pcd", "000002.pcd"]
    for k in range(3):
        for kind in ("clean", "smoke"):
            name = f"{k:06d}.{kind}.pcd"
            assert _digest(tmp_path / "one" / name) == _digest(tmp_path / "two" / name)


def test_a_file_given_twice_is_cleaned_once(tmp_path):
    session = _session(tmp_path, scans=2)
    first = session / "scans" / "000000.pcd"
    result = invoke("filter", first, session / "scans", first, "-o", tmp_path / "out",
                    "--no-figures")
    assert result.exit_code == 0, result.output
    assert [line.split(":")[0] for line in result.stdout.splitlines()] == \
        ["000000.pcd", "000001.pcd"]


def test_unknown_extension_names_the_option_not_an_argument(tmp_path):
    path = tmp_path / "scan"
    smokeclean.save(box_tunnel_scan(beams=8, columns=64), tmp_path / "scan.pcd")
    (tmp_path / "scan.pcd").rename(path)
    result = invoke("filter", path, "-o", tmp_path / "out")
    assert result.exit_code == 1 and "format=" not in result.stderr
    assert "'(none)'" in result.stderr and "--input-format" in result.stderr
    assert not (tmp_path / "out").exists()
    again = invoke("filter", path, "-o", tmp_path / "out", "--input-format", "pcd",
                   "--no-figures")
    assert again.exit_code == 0, again.output
    assert (tmp_path / "out" / "scan.clean.pcd").is_file()


def test_the_former_format_option_still_reads_with_a_warning(tmp_path):
    path = tmp_path / "scan.dat"
    smokeclean.save(box_tunnel_scan(beams=8, columns=64), tmp_path / "scan.pcd")
    (tmp_path / "scan.pcd").rename(path)
    result = invoke("filter", path, "-o", tmp_path / "out", "--format", "pcd", "--no-figures")
    assert result.exit_code == 0, result.output
    assert "--format is deprecated; use --input-format" in result.stderr


@pytest.mark.parametrize("fmt", ["bin", "las"])
def test_output_format_refused_before_work_when_it_cannot_hold_the_cloud(tmp_path, fmt):
    # float32 intensity (LAS holds integers), ring and label fields (.bin holds x y z i)
    smokeclean.save(box_tunnel_scan(beams=8, columns=64), tmp_path / "scan.pcd")
    result = invoke("filter", tmp_path / "scan.pcd", "-o", tmp_path / "out", "--output-format",
                    fmt)
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_batch_marked_writes_each_scans_marked_cloud_in_its_format(tmp_path):
    import laspy

    session = tmp_path / "sess"
    (session / "scans").mkdir(parents=True)
    for k in range(2):
        _las_scan(session / "scans" / f"{k:06d}.las")
    result = invoke("batch", session, "-o", tmp_path / "out", "-j", "1", "--marked")
    assert result.exit_code == 0, result.output
    out = tmp_path / "out" / "sess"
    for k in range(2):
        smoke = smokeclean.load(out / "smoke" / "scans" / f"{k:06d}.las")
        marked = laspy.read(str(out / "reports" / f"{k:06d}.marked.las"))
        removed = np.asarray(marked["stage"]) != 0
        assert removed.sum() == len(smoke) > 0
        assert (np.asarray(marked.classification)[removed] == 7).all()
        assert (np.asarray(marked.classification)[~removed] == 2).all()


@pytest.mark.parametrize("args", [["eval"], ["apf"], ["map", "-o", "OUT"], ["sim", "stats"],
                                  ["view", "--screenshot", "OUT.png"]])
def test_no_command_names_a_python_argument_for_an_unknown_extension(tmp_path, args):
    path = tmp_path / "scan.xyz"
    smokeclean.save(box_tunnel_scan(beams=8, columns=64), tmp_path / "scan.pcd")
    (tmp_path / "scan.pcd").rename(path)
    args = [str(tmp_path / "out") + a[3:] if a.startswith("OUT") else a for a in args]
    result = invoke(*args, path)
    assert result.exit_code == 1, result.output
    assert "unknown extension '.xyz'" in result.stderr and "format=" not in result.stderr
    assert "Traceback" not in result.output


def test_jobs_run_the_scans_on_the_worker_pool(tmp_path, monkeypatch):
    import smokeclean.workers

    session = _session(tmp_path, scans=2)
    started = []
    real = smokeclean.workers.worker_pool

    def recording(jobs, *args, **kwargs):
        started.append(jobs)
        return real(jobs, *args, **kwargs)

    monkeypatch.setattr(smokeclean.workers, "worker_pool", recording)
    assert invoke("filter", session, "-o", tmp_path / "a", "--no-figures").exit_code == 0
    assert started == []  # -j 1: in this process
    assert invoke("filter", session, "-o", tmp_path / "b", "-j", "4",
                  "--no-figures").exit_code == 0
    assert started == [2]  # no more workers than scans
