"""A cloud of 0 points is a valid cloud: every command reads it; only filter refuses it."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli
from smokeclean.cloud import Cloud

from conftest import box_tunnel_scan

FORMATS = ["pcd", "ply", "bin", "las", "laz"]


def _empty(path):
    fields = {"intensity": np.zeros(0, np.float32), "label": np.zeros(0, np.uint8)}
    if path.suffix == ".bin":
        fields = {"intensity": np.zeros(0, np.float32)}
    smokeclean.save(Cloud.from_arrays(np.zeros((0, 3), np.float32), **fields), path)
    return path


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.mark.parametrize("fmt", FORMATS)
def test_an_empty_file_of_every_format_reads_back_empty(tmp_path, fmt):
    cloud = smokeclean.load(_empty(tmp_path / f"e.{fmt}"))
    assert len(cloud) == 0 and {"x", "y", "z", "intensity"} <= set(cloud.fields)


@pytest.mark.parametrize("fmt", FORMATS)
def test_filter_refuses_an_empty_input_with_one_line(tmp_path, fmt):
    result = invoke("filter", _empty(tmp_path / f"e.{fmt}"), "-o", tmp_path / "out")
    assert result.exit_code == 1
    assert result.stderr.count("\n") == 1 and "0 points" in result.stderr
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_view_draws_the_others_and_names_the_empty_one(tmp_path):
    scan = tmp_path / "scan.clean.pcd"
    smokeclean.save(box_tunnel_scan(beams=8, columns=256), scan)
    empty = _empty(tmp_path / "scan.smoke.pcd")
    png = tmp_path / "v.png"
    result = invoke("view", scan, empty, "--screenshot", png)
    if result.exit_code == 1 and "render" in result.stderr.lower():
        pytest.skip(result.stderr)
    assert result.exit_code == 0 and png.stat().st_size > 1000
    assert f"{empty} is empty (0 points)" in result.stderr
    only = invoke("view", empty, "--screenshot", png)
    assert only.exit_code == 1 and "every cloud is empty" in only.stderr


def test_eval_counts_an_empty_file_as_nothing(tmp_path):
    empty = _empty(tmp_path / "e.pcd")
    full = tmp_path / "full.pcd"
    smokeclean.save(box_tunnel_scan(beams=8, columns=256), full)
    both = invoke("eval", empty, full, "--methods", "ror", "--table-format", "csv")
    alone = invoke("eval", full, "--methods", "ror", "--table-format", "csv")
    assert both.exit_code == 0 and alone.exit_code == 0
    assert both.stdout.splitlines()[-1].split(",")[3:-1] == \
        alone.stdout.splitlines()[-1].split(",")[3:-1]


def test_apf_and_batch_accept_an_empty_scan(tmp_path):
    session = tmp_path / "s"
    (session / "scans").mkdir(parents=True)
    for i in range(3):
        smokeclean.save(box_tunnel_scan(seed=i, beams=8, columns=256),
                        session / "scans" / f"{i:06d}.pcd")
    empty = Cloud({name: values[:0] for name, values in
                   smokeclean.load(session / "scans" / "000000.pcd").fields.items()})
    smokeclean.save(empty, session / "scans" / "000001.pcd")
    assert invoke("apf", session).exit_code == 0
    result = invoke("batch", session, "-o", tmp_path / "out", "-j", "1")
    assert result.exit_code == 0, result.output
    clean = smokeclean.load(tmp_path / "out" / "s" / "clean" / "scans" / "000001.pcd")
    assert len(clean) == 0 and list(clean.fields) == list(empty.fields)
