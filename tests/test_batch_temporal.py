"""`smokeclean batch` with temporal evidence: on by default with poses, the library's decision,
runs with halos, resume after a changed neighbour and after kill -9."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_batch import assert_same_outputs, invoke

import smokeclean
from smokeclean.config import preset_config
from smokeclean.pipeline import run
from smokeclean.sessions import temporal_pass
from smokeclean.sim import simulate_session
from smokeclean.sim.session import write_session
from smokeclean.stages import KEPT, TEMPORAL
from smokeclean.temporal import clean_session, session_windows

FRAMES = 8


@pytest.fixture(scope="module")
def simulated():
    """A VLP-16 tunnel in smoke, people walking through it, 8 scans at 10 Hz."""
    return simulate_session("vlp16", "tunnel", "smoke", frames=FRAMES, seed=3, walkers=2)


@pytest.fixture
def folder(tmp_path, simulated) -> Path:
    return write_session(simulated, tmp_path / "tunnel")


def _stage_codes(out: Path, name: str) -> tuple[int, int]:
    """(kept, removed) points of one scan as the trees hold them."""
    clean = smokeclean.load(out / "clean" / "scans" / f"{name}.pcd")
    smoke = smokeclean.load(out / "smoke" / "scans" / f"{name}.pcd")
    return len(clean), len(smoke)


def test_temporal_evidence_is_on_with_poses_and_is_the_library_decision(tmp_path, folder,
                                                                        simulated):
    out = tmp_path / "out"
    result = invoke(folder, "-o", out, "-j", "1")
    assert result.exit_code == 0, result.output
    assert "temporal evidence over 8 scans" in result.output
    session_out = out / folder.name
    summary = json.loads((session_out / "summary.json").read_text())
    config = preset_config("default")
    own = [run(scan, _with_velocity(config, row["velocity_mps"]))
           for scan, row in zip(simulated.scans, summary["scans"])]
    expected = list(clean_session(zip(simulated.scans, own), simulated.poses, simulated.times))
    totals = {"kept": 0, "removed": 0, "moving": 0}
    for row, want in zip(summary["scans"], expected):
        report = json.loads((session_out / "reports" / f"{row['scan']}.report.json")
                            .read_text())
        changes = want.changes()
        assert report["temporal"]["removed_points"] == changes["removed"] == \
            row["temporal_removed_points"]
        assert report["temporal"]["kept_points"] == changes["kept"] == \
            row["temporal_kept_points"]
        assert report["removed_by"]["temporal"] == int((want.stage == TEMPORAL).sum())
        kept, removed = _stage_codes(session_out, row["scan"])
        assert kept == int((want.stage == KEPT).sum()) and kept + removed == row["points"]
        assert report["temporal"]["aerosol_seen"] == want.aerosol_seen == \
            row["temporal_aerosol_seen"]
        for name in totals:
            totals[name] += changes[name]
    assert summary["totals"]["temporal"] == {"scans": FRAMES, **{
        f"{name}_points": count for name, count in totals.items()},
        "no_aerosol_scans": sum(not want.aerosol_seen for want in expected)}
    assert totals["removed"] + totals["kept"] > 0  # the evidence changed something here
    assert len(json.loads((session_out / "reports" / "000003.report.json").read_text())
               ["made_from"]["window_inputs"]) == 6


def _with_velocity(config, velocity_mps):
    import dataclasses

    return dataclasses.replace(config, range=dataclasses.replace(config.range,
                                                                 velocity_mps=velocity_mps))


def test_no_temporal_and_no_poses_clean_each_scan_alone(tmp_path, folder):
    alone = invoke(folder, "-o", tmp_path / "alone", "-j", "1", "--no-temporal")
    assert alone.exit_code == 0 and "temporal evidence" not in alone.output
    reports = list((tmp_path / "alone").rglob("*.report.json"))
    assert reports and not any("temporal" in json.loads(p.read_text()) for p in reports)
    (folder / "poses.txt").unlink()
    (folder / "times.txt").unlink(missing_ok=True)
    bare = invoke(folder, "-o", tmp_path / "bare", "-j", "1", "--rate", "10")
    assert bare.exit_code == 0, bare.output
    assert "temporal evidence off: the session has no pose" in bare.output
    for report in (tmp_path / "bare").rglob("*.report.json"):
        assert "temporal" not in json.loads(report.read_text())


def test_runs_with_halos_and_the_pool_give_one_run_over_the_session(tmp_path, folder,
                                                                     monkeypatch):
    assert invoke(folder, "-o", tmp_path / "whole", "-j", "1").exit_code == 0
    with monkeypatch.context() as patch:
        patch.setattr(temporal_pass, "RUN_SCANS", 3)  # runs of 3, 3, 2 with halos
        assert invoke(folder, "-o", tmp_path / "runs", "-j", "1").exit_code == 0
    assert_same_outputs(tmp_path / "whole", tmp_path / "runs")
    assert invoke(folder, "-o", tmp_path / "pool", "-j", "2").exit_code == 0
    assert_same_outputs(tmp_path / "whole", tmp_path / "pool")


def test_a_changed_neighbour_redoes_the_scans_that_see_it(tmp_path, folder, simulated):
    out = tmp_path / "out"
    assert invoke(folder, "-o", out, "-j", "1").exit_code == 0
    windows = session_windows(simulated.times, simulated.poses[:, :3, 3], window_s=1.5,
                              views=3, max_distance_m=20.0)
    changed = 2  # seen by scans 1, 3 and 5
    seeing = {i for i, window in enumerate(windows) if changed in window}
    assert seeing == {1, 3, 5}
    scan = folder / "scans" / f"{changed:06d}.pcd"
    cloud = smokeclean.load(scan)
    cloud.fields["x"][:500] += 0.5
    smokeclean.save(cloud, scan)
    again = invoke(folder, "-o", out, "-j", "1")
    redo = len(seeing | {changed})
    assert f"cleaned {redo}, up to date {FRAMES - redo}" in again.output
    fresh = invoke(folder, "-o", tmp_path / "fresh", "-j", "1")
    assert fresh.exit_code == 0
    assert_same_outputs(out, tmp_path / "fresh")
    assert "cleaned 0" in invoke(folder, "-o", out, "-j", "1").output


def test_kill_9_mid_run_then_resume_equals_an_uninterrupted_run(tmp_path, folder):
    assert invoke(folder, "-o", tmp_path / "whole", "-j", "1").exit_code == 0
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "smokeclean", "batch", str(folder), "-o", str(out), "-j",
               "1"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    reports = out / folder.name / "reports"
    deadline = time.time() + 120
    while not list(reports.glob("*.report.json")) and time.time() < deadline:
        time.sleep(0.01)
    running = process.poll() is None
    process.kill()
    process.wait()
    written = len(list(reports.glob("*.report.json")))
    assert running and 0 < written < FRAMES  # killed mid-run
    resumed = subprocess.run(command, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert f"up to date {written}" in resumed.stdout + resumed.stderr
    assert_same_outputs(tmp_path / "whole", out)
    assert not [p for p in out.rglob("*") if ".tmp-" in p.name]


def test_windows_are_planned_from_the_poses(folder):
    from smokeclean.sessions.batch import plan_session
    from smokeclean.sessions.discovery import discover_session

    session = discover_session([folder])
    windows = temporal_pass.plan_windows(session, preset_config("default"))
    assert windows is not None and len(windows.windows) == FRAMES
    np.testing.assert_array_equal(windows.windows[0], [1, 4, 7])  # 3 views spread over 0.7 s
    plans = plan_session(session, preset_config("default"), velocity_mps=1.0)
    record = plans[0].made_from["temporal"]
    assert [view["scan"] for view in record["window"]] == ["000001", "000004", "000007"]
    assert record["window"][0]["config_sha256"] == plans[1].made_from["config_sha256"]


@pytest.mark.parametrize("scans, workers, runs", [(100, 1, [100]), (100, 2, [50, 50]),
                                                  (600, 2, [150] * 4), (513, 1, [171] * 3)])
def test_temporal_runs_are_a_multiple_of_the_workers_of_equal_lengths(tmp_path, scans, workers,
                                                                      runs):
    from smokeclean.sessions.folder import FolderSource
    from smokeclean.sessions.source import ScanRef, SessionOutput

    refs = [ScanRef(i, f"{i:06d}", i / 10, tmp_path / f"{i:06d}.pcd") for i in range(scans)]
    session = FolderSource("s", tmp_path, refs)
    windows = temporal_pass.Windows(np.tile(np.eye(4), (scans, 1, 1)), np.arange(scans) / 10,
                                    [np.asarray([j for j in (i - 15, i + 15) if 0 <= j < scans])
                                     for i in range(scans)])
    plans = [None] * scans
    tasks = temporal_pass.temporal_tasks(session, plans, list(range(scans)), windows,
                                         SessionOutput(tmp_path / "out"), None, workers=workers)
    assert [len(task.run) for task in tasks] == runs
    assert [i for task in tasks for i in task.run] == list(range(scans))
    last = tasks[-1]  # its halo: the 15 scans before it, which its first scans' windows hold
    assert len(last.plans) == len(last.run) + (15 if len(tasks) > 1 else 0)
