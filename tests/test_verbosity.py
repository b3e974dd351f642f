"""-q/--quiet and -v/--verbose: on every command, errors only, or per-stage lines."""

from __future__ import annotations

import json

import pytest

import smokeclean

from conftest import box_tunnel_scan
from test_flags import COMMANDS, invoke


@pytest.mark.parametrize("path,command", list(COMMANDS.items()),
                         ids=lambda v: " ".join(v) if isinstance(v, tuple) else "")
def test_every_command_takes_quiet_and_verbose(path, command):
    names = {opt for param in command.params for opt in param.opts}
    assert {"-q", "--quiet", "-v", "--verbose"} <= names
    help_text = invoke(*path, "--help").stdout
    assert "--quiet" in help_text and "--verbose" in help_text


@pytest.fixture
def scan(tmp_path):
    path = tmp_path / "scan.pcd"
    smokeclean.save(box_tunnel_scan(beams=16, columns=256), path)
    return path


def test_quiet_prints_nothing_on_success_and_the_error_on_failure(scan, tmp_path):
    for args in (("filter", "-q", scan), ("-q", "filter", scan)):
        result = invoke(*args, "-o", tmp_path / "out", "--no-figures")
        assert result.exit_code == 0 and result.stdout == "" and result.stderr == ""
    assert (tmp_path / "out" / "scan.clean.pcd").is_file()
    missing = invoke("filter", "-q", tmp_path / "nope.pcd", "-o", tmp_path / "out2")
    assert missing.exit_code == 1 and missing.stdout == ""
    assert missing.stderr.startswith("smokeclean: error: ") and "nope.pcd" in missing.stderr


def test_quiet_drops_warnings(tmp_path):
    cloud = box_tunnel_scan(beams=16, columns=256)
    fields = {name: values for name, values in cloud.fields.items() if name != "ring"}
    smokeclean.save(smokeclean.Cloud(fields), tmp_path / "noring.pcd")
    args = ("filter", tmp_path / "noring.pcd", "-o", tmp_path / "out", "--preset", "paper",
            "--no-figures")
    loud, quiet = invoke(*args), invoke(*args, "-q")
    assert loud.exit_code == quiet.exit_code == 0
    assert "smokeclean: warning: " in loud.stderr, loud.stderr  # a stage that needs rings
    assert quiet.stderr == "" and quiet.stdout == ""


def test_verbose_says_what_each_stage_saw_and_removed_and_the_gate(scan, tmp_path):
    result = invoke("filter", "-v", scan, "-o", tmp_path / "out", "--no-figures")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "out" / "scan.report.json").read_text())
    lines = result.stdout.splitlines()
    for stage in report["stages"]:
        assert f"  {stage['name']}: saw {stage['points_in']} points, removed " \
               f"{stage['removed']}" in lines
    assert f"  intensity gate: I_th {report['I_th']:.6g} (branch " \
           f"{report['intensity_branch']})" in lines
    normal = invoke("filter", scan, "-o", tmp_path / "out", "--no-figures")
    assert len(normal.stdout.splitlines()) == 1


def test_quiet_and_verbose_exclude_each_other(scan, tmp_path):
    result = invoke("filter", "-q", "-v", scan, "-o", tmp_path / "out")
    assert result.exit_code == 2 and "exclude each other" in result.stderr
    assert not (tmp_path / "out").exists()


def test_batch_verbose_prints_each_scans_stages(tmp_path):
    session = tmp_path / "sess"
    (session / "scans").mkdir(parents=True)
    for k in range(2):
        smokeclean.save(box_tunnel_scan(beams=16, columns=256, seed=k),
                        session / "scans" / f"{k:06d}.pcd")
    result = invoke("batch", "-v", session, "-o", tmp_path / "out", "-j", "1")
    assert result.exit_code == 0, result.output
    for k in range(2):
        report = json.loads((tmp_path / "out" / "sess" / "reports" /
                             f"{k:06d}.report.json").read_text())
        assert f"  {k:06d}: {report['points']} points, removed " \
               f"{report['totals']['removed']}" in result.stdout
    quiet = invoke("batch", "-q", session, "-o", tmp_path / "out2", "-j", "1")
    assert quiet.exit_code == 0 and quiet.stdout == "" and quiet.stderr == ""
