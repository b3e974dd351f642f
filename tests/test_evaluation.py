"""Metrics on hand-made masks, pooling, near-field accounting, and the eval command."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.analysis.evaluation import to_json
from smokeclean.analysis.metrics import Counts, count, pooled
from smokeclean.cli.eval_cmd import eval_command
from smokeclean.cloud import Cloud


def test_known_precision_recall_f1():
    # 4 aerosol points, 6 environment points; removed: 3 aerosol + 1 environment
    labels = np.array([1, 1, 1, 1, 0, 0, 0, 0, 0, 0])
    removed = np.array([1, 1, 1, 0, 1, 0, 0, 0, 0, 0], bool)
    c = count(labels, removed)
    assert (c.tp, c.fp, c.fn) == (3, 1, 1)
    assert c.precision == pytest.approx(0.75)
    assert c.recall == pytest.approx(0.75)
    assert c.f1 == pytest.approx(0.75)
    assert c.env_kept == pytest.approx(5 / 6)
    assert math.isnan(c.objects_kept_frac)  # no object points


def test_objects_are_not_environment_and_custom_labels():
    labels = np.array([7, 7, 2, 2, 9, 0])
    removed = np.array([1, 0, 1, 0, 0, 1], bool)
    c = count(labels, removed, aerosol_labels=(7,), object_labels=(2, 9))
    assert (c.aerosol, c.objects, c.environment) == (2, 3, 1)
    assert c.objects_kept == 2 and c.environment_kept == 0
    assert c.precision == pytest.approx(1 / 3)


def test_pooled_sums_counts_not_mean_of_ratios():
    a = count(np.array([1] * 10), np.array([1] * 10, bool))  # recall 1.0 on 10 points
    b = count(np.array([1, 0]), np.array([0, 0], bool))  # recall 0.0 on 1 point
    total = pooled([a, b])
    assert total.recall == pytest.approx(10 / 11)
    assert total.recall != pytest.approx((a.recall + b.recall) / 2)
    assert total == a + b


def test_zero_division_cases():
    nothing_removed = count(np.array([1, 0]), np.zeros(2, bool))
    assert math.isnan(nothing_removed.precision)
    assert nothing_removed.recall == 0.0 and nothing_removed.f1 == 0.0
    no_aerosol = count(np.array([0, 0]), np.array([1, 0], bool))
    assert math.isnan(no_aerosol.recall) and no_aerosol.precision == 0.0 and no_aerosol.f1 == 0.0
    perfect_empty = count(np.array([0, 0]), np.zeros(2, bool))
    assert perfect_empty.f1 == 1.0
    empty = Counts()
    assert math.isnan(empty.env_kept) and math.isnan(empty.env_kept_near)


def test_near_field_accounting():
    positions = np.array([[1.0, 0, 0], [0, 4.99, 0], [0, 0, 5.0], [10.0, 0, 0], [0.5, 0, 0]])
    labels = np.array([0, 0, 0, 0, 1])
    removed = np.array([1, 0, 0, 1, 1], bool)
    c = count(labels, removed, positions, near_m=5.0)
    assert c.environment == 4 and c.environment_near == 2  # |p| = 5.0 is not near
    assert c.environment_near_kept == 1 and c.env_kept_near == pytest.approx(0.5)
    assert c.env_kept == pytest.approx(0.5)
    assert count(labels, removed).environment_near == 0  # no positions: no near field


def test_json_has_no_nan():
    c = count(np.array([1, 0]), np.zeros(2, bool))
    from smokeclean.analysis.evaluation import Evaluation, Score

    ev = Evaluation(["x"], ["f"], [Score("x", "f", c, [1.0])], [Score("x", "pooled", c, [1.0])])
    data = json.loads(to_json(ev))
    assert data["pooled"][0]["precision"] is None


def _labelled(path, seed, smoke=60):
    rng = np.random.default_rng(seed)
    wall = np.column_stack([np.full(400, 3.0), rng.uniform(-2, 2, 400), rng.uniform(-1, 1, 400)])
    fog = rng.normal([1.5, 0, 0], 0.4, (smoke, 3))
    pos = np.vstack([wall, fog]).astype(np.float32)
    fields = {"x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
              "intensity": np.r_[rng.uniform(30, 60, 400), rng.uniform(0, 3, smoke)].astype(
                  np.float32),
              "label": np.r_[np.zeros(400), np.ones(smoke)].astype(np.uint8)}
    smokeclean.save(Cloud(fields), path)
    return path


def _invoke(args):
    return CliRunner().invoke(eval_command, [str(a) for a in args], catch_exceptions=False)


def test_eval_cli_md_csv_json(tmp_path):
    a = _labelled(tmp_path / "a.pcd", 0)
    b = _labelled(tmp_path / "b.pcd", 1, smoke=30)
    out = _invoke([a, b, "--methods", "ror,lior", "--table-format", "json", "--table",
                   tmp_path / "s.json"])
    assert out.exit_code == 0, out.output
    data = json.loads((tmp_path / "s.json").read_text())
    assert data["methods"] == ["ror", "lior"] and len(data["per_file"]) == 4
    for method in ("ror", "lior"):
        rows = [r for r in data["per_file"] if r["method"] == method]
        pool = next(r for r in data["pooled"] if r["method"] == method)
        assert pool["aerosol_points"] == 90 == sum(r["aerosol_points"] for r in rows)
        assert pool["tp_points"] == sum(r["tp_points"] for r in rows)
        assert 0 <= pool["environment_kept_share"] <= 1  # a share, beside counts of points

    out = _invoke([tmp_path, "--methods", "lior", "--table-format", "csv"])  # a folder: both files
    assert out.exit_code == 0, out.output
    rows = list(csv.DictReader(io.StringIO(out.output)))
    assert [r["file"] for r in rows] == [str(a), str(b), "pooled"]
    assert int(rows[2]["points"]) == 460 + 430

    out = _invoke([a, "--methods", "lior,ror"])
    assert out.exit_code == 0
    lines = [line for line in out.output.splitlines() if line.startswith("|")]
    assert len(lines) == 4 and len({len(line) for line in lines}) == 1  # aligned
    assert "F1" in lines[0] and "lior" in lines[2]


def test_eval_cli_missing_label_field(tmp_path):
    a = _labelled(tmp_path / "a.pcd", 0)
    out = CliRunner().invoke(eval_command, [str(a), "--label-field", "truth"])
    assert out.exit_code == 1
    message = out.output.strip().splitlines()
    assert len(message) == 1
    assert "'truth'" in message[0] and "label" in message[0] and "intensity" in message[0]


def test_eval_cli_unknown_method(tmp_path):
    a = _labelled(tmp_path / "a.pcd", 0)
    out = CliRunner().invoke(eval_command, [str(a), "--methods", "nope"])
    assert out.exit_code == 2 and "nope" in out.output
