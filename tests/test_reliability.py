"""Runs that get killed, interrupted or run side by side: outputs are complete sets or absent,
temporary files do not pile up, signals give their exit codes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import smokeclean
from smokeclean.io.atomic import atomic_path, remove_stale_temporaries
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
    process = subprocess.Popen([*SMOKECLEAN, "filter", *map(str, inputs * 8), "-o",
                                str(tmp_path)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not list(tmp_path.glob("*.report.json")) and time.time() < deadline:
        time.sleep(0.05)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == code, stderr
    errors = [line for line in stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and "no partial output" in errors[0] and "Traceback" not in stderr
    assert not _temporaries(tmp_path)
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
