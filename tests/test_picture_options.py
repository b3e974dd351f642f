"""One name per picture option across the commands, the earlier names still taken, and what
each option writes (read back from the outputs and reports)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli

from conftest import box_tunnel_scan


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.mark.parametrize("command, shown, hidden", [
    ("filter", ["--screenshots", "--whole-view", "--figures / --no-figures"], []),
    ("batch", ["--screenshots", "--whole-view", "--figures"], ["--histograms"]),
    ("view", ["--screenshot PNG", "--whole-view"], []),
    ("apf", ["--figure PNG"], ["--plot"]),
])
def test_help_shows_the_current_names_only(command, shown, hidden):
    text = invoke(command, "--help").output
    for name in shown:
        assert name in text
    for name in hidden:
        assert name not in text


def _session(folder: Path, scans: int = 3) -> Path:
    (folder / "scans").mkdir(parents=True)
    for i in range(scans):
        smokeclean.save(box_tunnel_scan(seed=i, beams=16, columns=512),
                        folder / "scans" / f"{i:06d}.pcd")
    return folder


def _outputs(report_path: Path) -> set[str]:
    return set(json.loads(report_path.read_text())["outputs"])


def test_batch_histograms_is_figures(tmp_path):
    session = _session(tmp_path / "run")
    for flag in ("--figures", "--histograms"):
        out = tmp_path / flag.strip("-")
        assert invoke("batch", session, "-o", out, "-j", "1", "--rate", "10", flag).exit_code == 0
        assert sorted(p.name for p in (out / "run" / "reports").glob("*.weibull.png")) == [
            "000000.weibull.png", "000001.weibull.png", "000002.weibull.png"]
        assert "weibull" in _outputs(out / "run" / "reports" / "000000.report.json")
    figures = (tmp_path / "figures" / "run" / "reports" / "000001.weibull.png").read_bytes()
    assert figures == (tmp_path / "histograms" / "run" / "reports" / "000001.weibull.png"
                       ).read_bytes()


def test_apf_plot_is_figure(tmp_path):
    session = _session(tmp_path / "run", scans=2)
    for flag in ("--figure", "--plot"):
        result = invoke("apf", session, "--preset", "ror", flag, tmp_path / f"{flag[2:]}.png")
        assert result.exit_code == 0, result.output
    assert (tmp_path / "figure.png").read_bytes() == (tmp_path / "plot.png").read_bytes()


def test_filter_no_figures_leaves_the_figure_out(tmp_path):
    path = tmp_path / "scan.pcd"
    smokeclean.save(box_tunnel_scan(beams=16, columns=512), path)
    assert invoke("filter", path, "-o", tmp_path / "out", "--no-figures").exit_code == 0
    assert not (tmp_path / "out" / "scan.weibull.png").exists()
    assert _outputs(tmp_path / "out" / "scan.report.json") == {"clean", "smoke"}


def test_filter_screenshots_zoomed_or_whole(renderer, tmp_path):
    path = tmp_path / "scan.pcd"
    smokeclean.save(box_tunnel_scan(beams=16, columns=512), path)
    sizes = {}
    for args in ([], ["--whole-view"]):
        out = tmp_path / f"out{len(args)}"
        result = invoke("filter", path, "-o", out, "--screenshots", *args)
        assert result.exit_code == 0, result.output
        assert "screenshot" in _outputs(out / "scan.report.json")
        sizes[bool(args)] = (out / "scan.png").read_bytes()
    assert sizes[False] != sizes[True]


def test_batch_screenshots_per_scan_and_a_change_of_framing_redoes_them(renderer, tmp_path):
    session = _session(tmp_path / "run", scans=2)
    out = tmp_path / "out"
    common = ("batch", session, "-o", out, "-j", "1", "--rate", "10", "--screenshots")
    first = invoke(*common)
    assert first.exit_code == 0, first.output
    scans = out / "run" / "reports"
    assert sorted(p.name for p in scans.glob("*.png")) == ["000000.png", "000001.png"]
    report = json.loads((scans / "000000.report.json").read_text())
    assert "screenshot" in report["outputs"] and "weibull" not in report["outputs"]
    assert report["made_from"]["pictures"] == {"figure": False, "screenshot": True,
                                               "whole_view": False}
    assert "up to date 2" in invoke(*common).output
    again = invoke(*common, "--whole-view")
    assert "cleaned 2, up to date 0" in again.output
    assert json.loads((scans / "000000.report.json").read_text())["made_from"]["pictures"][
        "whole_view"] is True
