"""Runs that get killed, interrupted or run side by side: outputs are complete sets or absent,
temporary files do not pile up, signals give their exit codes."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import smokeclean
from smokeclean.io.atomic import atomic_path, atomic_tree, remove_stale_temporaries
from smokeclean.outputs.files import complete_report

from conftest import box_tunnel_scan

SMOKECLEAN = [sys.executable, "-m", "smokeclean"]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> list[Path]:
    folder = tmp_path_factory.mktemp("inputs")
    paths = []
    for seed in range(6):
        path = folder / f"scan{seed:02d}.pcd"
        smokeclean.save(box_tunnel_scan(seed=seed, beams=16, columns=512), path)
        paths.append(path)
    return paths


def _filter(paths, out: Path, *extra) -> subprocess.CompletedProcess:
    return subprocess.run([*SMOKECLEAN, "filter", *map(str, paths), "-o", str(out), *extra],
                          capture_output=True, text=True)


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if ".tmp-" in p.name]


def test_the_report_lists_the_set_and_a_damaged_set_is_incomplete(inputs, tmp_path):
    assert _filter(inputs[:1], tmp_path).returncode == 0
    report_path = tmp_path / "scan00.report.json"
    report = complete_report(report_path)
    assert report is not None
    assert {r["file"] for r in report["outputs"].values()} == {
        "scan00.clean.pcd", "scan00.smoke.pcd", "scan00.weibull.png"}
    clean = tmp_path / "scan00.clean.pcd"
    clean.write_bytes(clean.read_bytes()[:-10])
    assert complete_report(report_path) is None
    assert _filter(inputs[:1], tmp_path).returncode == 0  # a rerun replaces the damaged set
    assert complete_report(report_path) is not None
    report_path.unlink()
    assert complete_report(report_path) is None


def test_stale_temporaries_of_dead_processes_go_and_live_ones_stay(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    with atomic_path(tmp_path / "mine.pcd") as live:  # this process is alive
        live.write_text("x")
        host = live.name.split(".tmp-")[1].rsplit("-", 2)[0]
        stale = tmp_path / f".scan.clean.tmp-{host}-{dead.pid}-abcd1234.pcd"
        stale.write_text("half")
        legacy = tmp_path / ".scan.weibull.tmp-que7kjzf.png"
        legacy.write_text("")
        os.utime(legacy, (time.time() - 3600, time.time() - 3600))
        other = tmp_path / ".notes.txt"
        other.write_text("not ours")
        removed = remove_stale_temporaries(tmp_path)
        assert set(removed) == {stale, legacy}
        assert live.exists() and other.exists()
    assert not _temporaries(tmp_path)


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_stops_filter_with_its_code_and_no_temporary_file(inputs, tmp_path, signum,
                                                                   code):
    copies = []  # 48 scans (a file given twice is cleaned once)
    for k, path in enumerate(inputs * 8):
        copies.append(tmp_path / "in" / f"{k:02d}{path.name}")
        copies[-1].parent.mkdir(exist_ok=True)
        shutil.copyfile(path, copies[-1])
    out = tmp_path / "out"
    process = subprocess.Popen([*SMOKECLEAN, "filter", *map(str, copies), "-o", str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not list(out.glob("*.report.json")) and time.time() < deadline:
        time.sleep(0.05)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == code, stderr
    errors = [line for line in stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and "no partial output" in errors[0] and "Traceback" not in stderr
    assert not _temporaries(out)
    for report in tmp_path.glob("*.report.json"):
        assert complete_report(report) is not None


def test_kill_9_leaves_at_most_debris_that_the_next_run_removes(inputs, tmp_path):
    process = subprocess.Popen([*SMOKECLEAN, "filter", *map(str, inputs), "-o", str(tmp_path)],
                               stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while not list(tmp_path.glob("*.report.json")) and time.time() < deadline:
        time.sleep(0.02)
    process.kill()
    process.wait()
    for report in tmp_path.glob("*.report.json"):  # whatever has a report is complete
        assert complete_report(report) is not None
    assert _filter(inputs, tmp_path).returncode == 0
    assert not _temporaries(tmp_path)
    assert all(complete_report(tmp_path / f"{p.stem}.report.json") for p in inputs)


def test_two_runs_into_one_folder_both_succeed(inputs, tmp_path):
    def start(paths):
        return subprocess.Popen([*SMOKECLEAN, "filter", *map(str, paths), "-o", str(tmp_path)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    # different inputs, and the same input from both runs
    first, second = start(inputs[:3] + inputs[5:]), start(inputs[3:])
    for process in (first, second):
        _, stderr = process.communicate(timeout=120)
        assert process.returncode == 0, stderr
    for path in inputs:
        report = complete_report(tmp_path / f"{path.stem}.report.json")
        assert report is not None
        assert json.loads((tmp_path / f"{path.stem}.report.json").read_text())["input"] == \
            str(path)
    assert not _temporaries(tmp_path)


def _read_only_mounts() -> bool:
    """Whether this process may bind-mount a folder read-only in a mount namespace of its own
    (root with unshare)."""
    import shutil

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    return subprocess.run(["unshare", "-m", "true"], capture_output=True).returncode == 0


@pytest.mark.skipif(not _read_only_mounts(), reason="needs root and unshare -m")
@pytest.mark.parametrize("command", ["filter", "map"])
def test_a_read_only_output_folder_is_one_line_per_input(inputs, tmp_path, command):
    """On a read-only mount (empty, and holding the outputs of an earlier run, whose report a
    rerun replaces first): one error line, exit 1, no traceback."""
    import shlex

    data = Path(__file__).resolve().parents[1] / "data" / "session_vlp16_tunnel_smoke"
    source = inputs[0] if command == "filter" else data / "map.pcd"
    for earlier in (False, True):
        out = tmp_path / f"out{int(earlier)}"
        out.mkdir()
        if earlier:
            assert subprocess.run([*SMOKECLEAN, command, str(source), "-o", str(out)],
                                  capture_output=True).returncode == 0
        before = sorted(p.name for p in out.iterdir())
        run = " ".join(shlex.quote(a) for a in [*SMOKECLEAN, command, str(source), "-o",
                                                 str(out)])
        done = subprocess.run(["unshare", "-m", "sh", "-c",
                               f"mount --bind -o ro {shlex.quote(str(out))} "
                               f"{shlex.quote(str(out))} && exec {run}"],
                              capture_output=True, text=True)
        assert done.returncode == 1, done.stderr
        assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1, done.stderr
        assert "Read-only file system" in done.stderr
        assert sorted(p.name for p in out.iterdir()) == before


def test_a_report_that_cannot_be_removed_is_an_output_error(tmp_path, monkeypatch):
    import errno

    from smokeclean.cloud import Cloud
    from smokeclean.errors import OutputError
    from smokeclean.outputs.files import output_paths, write_set

    def read_only(self, missing_ok=False):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))

    monkeypatch.setattr(Path, "unlink", read_only)
    paths = output_paths(Path("scan.pcd"), tmp_path)
    cloud = Cloud.from_arrays([[1.0, 2.0, 3.0]])
    with pytest.raises(OutputError, match="scan.report.json: cannot be replaced .Read-only"):
        write_set(paths, {"clean": cloud}, {})


def test_atomic_tree_replaces_a_folder_and_a_failure_keeps_the_old_one(tmp_path):
    target = tmp_path / "bag"
    for content in ("old", "new"):
        with atomic_tree(target) as path:
            path.mkdir()
            (path / "data.db3").write_text(content)
    assert (target / "data.db3").read_text() == "new"
    with pytest.raises(RuntimeError), atomic_tree(target) as path:
        path.mkdir()
        (path / "data.db3").write_text("half")
        raise RuntimeError("writer died")
    assert (target / "data.db3").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]


def test_stale_scratch_folders_of_dead_processes_go_and_live_ones_stay(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    with atomic_tree(tmp_path / "mine") as live:
        live.mkdir()
        host = live.parent.name.split(".tmp-")[1].rsplit("-", 2)[0]
        stale = tmp_path / f".run.bag.tmp-{host}-{dead.pid}-abcd1234"
        (stale / "run.bag").mkdir(parents=True)
        (stale / "run.bag" / "run.bag.db3").write_bytes(b"half a bag")
        legacy = tmp_path / "..run.bag.new.bag.tmp-que7kjzf"  # what older versions left
        legacy.mkdir()
        os.utime(legacy, (time.time() - 3600, time.time() - 3600))
        assert set(remove_stale_temporaries(tmp_path)) == {stale, legacy}
        assert live.parent.is_dir()
    assert not _temporaries(tmp_path)


def _bag_session(tmp_path: Path, fmt: str) -> Path:
    import numpy as np

    from test_rosbag import POINTS, T0_NS, Bag

    bag = Bag(fmt)
    for i in range(4):
        cloud = box_tunnel_scan(seed=i, beams=8, columns=256)
        points = np.zeros(len(cloud), [(n, cloud.fields[n].dtype) for n in ("x", "y", "z",
                                                                            "intensity")])
        for name in points.dtype.names:
            points[name] = cloud.fields[name]
        bag.add(POINTS, T0_NS + i * 10**8, bag.cloud(points, T0_NS + i * 10**8))
    return bag.write(tmp_path / "in", name="run")


# Runs batch with the bag writer stopped for good at its third message, after saying so.
_STOPPED_BAG_WRITE = """
import sys, time
from smokeclean.bags import writer
encode, calls = writer.encode, []
def stopped(*args):
    calls.append(1)
    if len(calls) == 3:
        print("writing", flush=True)
        time.sleep(600)
    return encode(*args)
writer.encode = stopped
from smokeclean.cli import main
sys.argv = ["smokeclean", "batch", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize(("fmt", "kills"), [("rosbag1", 1), ("rosbag2-sqlite3", 2)])
def test_kill_9_of_a_bag_write_leaves_nothing_that_piles_up(tmp_path, fmt, kills):
    from smokeclean import bags

    src = _bag_session(tmp_path, fmt)
    out = tmp_path / "out"
    args = [str(src), "-o", str(out), "-j", "1"]
    for _ in range(kills):  # killed runs, each mid-write; each removes what the last left
        process = subprocess.Popen([sys.executable, "-c", _STOPPED_BAG_WRITE, *args],
                                   stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        try:
            assert process.stdout.readline().strip() == "writing"
            scratch = [p for p in (out / "run" / "clean").iterdir() if ".tmp-" in p.name]
            assert process.poll() is None and len(scratch) == 1 and scratch[0].is_dir()
            process.send_signal(signal.SIGKILL)
            process.wait()
        finally:
            process.kill()
        assert scratch[0].is_dir()  # what a killed write leaves, until the next run
    done = subprocess.run([*SMOKECLEAN, "batch", *args], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert not [p for p in out.rglob("*") if ".tmp-" in p.name]
    for tree in ("clean", "smoke"):
        cleaned = out / "run" / tree / src.name
        assert len(list(bags.read_scans(cleaned, "/points"))) == 4
        if fmt != "rosbag1":  # the metadata names the storage file the folder holds
            info = yaml.safe_load((cleaned / "metadata.yaml").read_text())
            assert info["rosbag2_bagfile_information"]["relative_file_paths"] == ["run.db3"]
            assert sorted(p.name for p in cleaned.iterdir()) == ["metadata.yaml", "run.db3"]
