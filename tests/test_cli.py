"""CLI round trips that read the outputs back, and every bad input: one line, exit 1, no files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli
from smokeclean.cloud import Cloud

from conftest import box_tunnel_scan
from test_pipeline import assert_partition


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture
def scan(tmp_path) -> Path:
    path = tmp_path / "scan.pcd"
    smokeclean.save(box_tunnel_scan(), path)
    return path


def assert_one_line_error(result, *fragments):
    assert result.exit_code != 0
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("smokeclean: error: "), result.stderr
    assert "Traceback" not in result.output
    for fragment in fragments:
        assert fragment in result.stderr, result.stderr


def test_filter_round_trip_writes_a_partition_and_a_report(scan, tmp_path):
    out = tmp_path / "out"
    result = invoke("filter", scan, "-o", out)
    assert result.exit_code == 0, result.output
    assert result.stdout.count("\n") == 1 and result.stdout.startswith("scan.pcd: ")
    original = smokeclean.load(scan)
    clean, smoke = smokeclean.load(out / "scan.clean.pcd"), smokeclean.load(out / "scan.smoke.pcd")
    assert_partition(original, clean, smoke)
    report = json.loads((out / "scan.report.json").read_text())
    assert report["totals"]["points"] == len(original)
    assert report["totals"]["removed"] == len(smoke)
    assert sum(report["removed_by"].values()) == len(smoke)
    assert [s["name"] for s in report["stages"]] == ["range_split", "aerosol"]
    assert all(s["milliseconds"] >= 0 for s in report["stages"])
    assert report["r_max_m"] == pytest.approx(31.44) and report["I_th"] > 0
    assert report["config"]["doscor"]["radius_m"] == 0.05
    paper = invoke("filter", scan, "-o", out / "paper", "--preset", "paper")
    report = json.loads((out / "paper" / "scan.report.json").read_text())
    assert paper.exit_code == 0
    assert [s["name"] for s in report["stages"]] == ["range_split", "intensity", "doscor", "sg",
                                                     "ror2d"]
    png = (out / "scan.weibull.png").read_bytes()
    assert png.startswith(b"\x89PNG")
    assert not list(out.glob(".*tmp*"))  # no temporary files left


def test_marked_output_holds_every_point_with_its_stage(scan, tmp_path):
    result = invoke("filter", scan, "-o", tmp_path / "o", "--marked", "--preset", "paper")
    assert result.exit_code == 0
    marked = smokeclean.load(tmp_path / "o" / "scan.marked.pcd")
    smoke = smokeclean.load(tmp_path / "o" / "scan.smoke.pcd")
    assert len(marked) == len(smokeclean.load(scan))
    assert (marked.fields["stage"] != 0).sum() == len(smoke)


def test_config_printed_is_the_config_read(scan, tmp_path):
    yaml_path = tmp_path / "lior.yaml"
    printed = invoke("config", "--preset", "lior", "--set", "lior.radius_m=0.2")
    yaml_path.write_text(printed.stdout)
    again = invoke("config", "--config", yaml_path)
    assert again.stdout == printed.stdout
    result = invoke("filter", scan, "-o", tmp_path / "o", "--config", yaml_path)
    report = json.loads((tmp_path / "o" / "scan.report.json").read_text())
    assert result.exit_code == 0 and report["preset"] == "lior"
    assert report["config"]["lior"]["radius_m"] == 0.2


def test_presets_lists_every_preset():
    result = invoke("presets")
    names = [line.split()[0] for line in result.stdout.splitlines()]
    assert names == ["default", "paper", "ror", "sor", "dror", "dsor", "lior", "lidror"]


def test_several_inputs_one_bad_the_others_still_run(scan, tmp_path):
    missing = tmp_path / "missing.pcd"
    other = tmp_path / "other.ply"
    smokeclean.save(box_tunnel_scan(seed=3), other)
    result = invoke("filter", scan, missing, other, "-o", tmp_path / "out")
    assert result.exit_code == 1
    assert (tmp_path / "out" / "scan.clean.pcd").exists()
    assert (tmp_path / "out" / "other.clean.ply").exists()  # in the input's own format
    assert not list((tmp_path / "out").glob("missing*"))
    assert "missing.pcd" in result.stderr and "1 of 3 inputs failed" in result.stderr


def test_velocity_changes_r_max(scan, tmp_path):
    invoke("filter", scan, "-o", tmp_path / "o", "--velocity", "3")
    report = json.loads((tmp_path / "o" / "scan.report.json").read_text())
    assert report["config"]["range"]["velocity_mps"] == 3.0 and report["r_max_m"] > 31.44


# --- bad input ---------------------------------------------------------------------------------

def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _pcd_header(points: int, data: str = "binary") -> bytes:
    return (f"VERSION .7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
            f"WIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\n"
            f"DATA {data}\n").encode()


BAD_INPUTS = {
    "missing": (lambda d: d / "nope.pcd", "no such file"),
    "empty": (lambda d: _write(d / "empty.pcd", b""), "empty"),
    "garbage": (lambda d: _write(d / "garbage.pcd", bytes(range(256)) * 20), "PCD"),
    "truncated": (lambda d: _write(d / "trunc.pcd", _pcd_header(1000) + b"\0" * 100), "truncated"),
    "huge header": (lambda d: _write(d / "huge.pcd", _pcd_header(10**12) + b"\0" * 64), "holds"),
    "ply without data": (lambda d: _write(d / "nodata.ply", b"ply\nformat binary_little_endian "
                         b"1.0\nelement vertex 100\nproperty float x\nproperty float y\n"
                         b"property float z\nend_header\n"), "vertex"),
    "unknown extension": (lambda d: _write(d / "scan.xyz", b"1 2 3\n"), ".xyz"),
    "no intensity": (lambda d: smokeclean.save(Cloud.from_arrays(
        box_tunnel_scan().positions.astype(np.float32)), d / "noint.pcd"), "intensity"),
    "nan intensity": (lambda d: smokeclean.save(box_tunnel_scan().with_field(
        "intensity", np.full(len(box_tunnel_scan()), np.nan, np.float32)), d / "nan.pcd"), "NaN"),
    "all nan": (lambda d: smokeclean.save(Cloud.from_arrays(
        np.full((50, 3), np.nan, np.float32), intensity=np.ones(50, np.float32)), d / "an.pcd"),
        "no-return"),
    "zero points": (lambda d: _write(d / "zero.pcd", _pcd_header(0)), "0 points"),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_gets_one_clear_line_and_no_output(tmp_path, case):
    make, fragment = BAD_INPUTS[case]
    path = make(tmp_path)
    out = tmp_path / "out"
    result = invoke("filter", path, "-o", out)
    assert_one_line_error(result, fragment)
    assert not out.exists() or not list(out.iterdir())


@pytest.mark.parametrize("args,fragment", [
    (["--preset", "nosuch"], "unknown preset 'nosuch'"),
    (["--set", "doscor.nosuch=1"], "doscor.nosuch"),
    (["--set", "doscor.radius_m=-1"], "doscor.radius_m must be in"),
    (["--set", "intensity.quantile=2"], "intensity.quantile"),
    (["--set", "noequals"], "section.option=value"),
])
def test_bad_config_values_name_the_field(scan, tmp_path, args, fragment):
    result = invoke("filter", scan, "-o", tmp_path / "out", *args)
    assert_one_line_error(result, fragment)
    assert not (tmp_path / "out").exists()


def test_bad_config_file(scan, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("doscor:\n  radius_m: [1, 2\n")
    assert_one_line_error(invoke("filter", scan, "-o", tmp_path / "o", "--config", bad), "YAML")
    bad.write_text("sg:\n  window: [4, 0, 0]\n")
    assert_one_line_error(invoke("filter", scan, "-o", tmp_path / "o", "--config", bad),
                          "sg.window[0]")
    assert_one_line_error(invoke("filter", scan, "-o", tmp_path / "o", "--config",
                                 tmp_path / "none.yaml"), "does not exist")


def test_output_folder_that_is_a_file(scan, tmp_path):
    blocker = _write(tmp_path / "blocker", b"x")
    assert_one_line_error(invoke("filter", scan, "-o", blocker), "is a file")


def test_never_overwrites_an_input(tmp_path):
    # an input named like an output of another input
    a = tmp_path / "scan.pcd"
    smokeclean.save(box_tunnel_scan(), a)
    b = tmp_path / "scan.clean.pcd"
    smokeclean.save(box_tunnel_scan(seed=2), b)
    before = b.read_bytes()
    result = invoke("filter", a, b, "-o", tmp_path)
    assert_one_line_error(result, "is the input")
    assert b.read_bytes() == before


def test_installed_console_script_prints_no_traceback(tmp_path):
    script = Path(sys.executable).with_name("smokeclean")
    if not script.exists():
        pytest.skip("the smokeclean console script is not installed beside this Python")
    result = subprocess.run([str(script), "filter", str(tmp_path / "missing.pcd"), "-o",
                             str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_demo_writes_the_outputs_and_scores_the_sample(tmp_path):
    result = invoke("demo", "-o", tmp_path / "demo")
    assert result.exit_code == 0, result.output
    assert "F1" in result.stdout
    stem = "demo_hdl32_yard_dust"
    for suffix in (".clean.pcd", ".smoke.pcd", ".weibull.png", ".report.json"):
        assert (tmp_path / "demo" / f"{stem}{suffix}").exists()
    f1 = float(result.stdout.split("F1 ")[1].split()[0])
    assert f1 > 0.7


def test_each_command_imports_only_its_own_module():
    """The group lists every command of its table, each from the module the table names; a
    fresh process running one command imports no other command's module."""
    import importlib

    from smokeclean.cli import COMMAND_MODULES

    for name, module in COMMAND_MODULES.items():
        declared = importlib.import_module(f"smokeclean.cli.{module}").COMMANDS
        assert name in [c.name for c in declared]
    every = {c.name for m in set(COMMAND_MODULES.values())
             for c in importlib.import_module(f"smokeclean.cli.{m}").COMMANDS}
    assert every == set(COMMAND_MODULES)
    code = ("import sys\nfrom smokeclean.cli import cli\n"
            "cli.main(['filter', '--help'], standalone_mode=False)\n"
            "print(' '.join(sorted(m for m in sys.modules if m.endswith('_cmd'))))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.splitlines()[-1] == "smokeclean.cli.filter_cmd"
