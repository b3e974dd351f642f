"""smokeclean eval on sessions: every labelled scan of a session (and its labelled map), and a
session batch cleaned, scored from its clean/ and smoke/ trees."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli

from conftest import box_tunnel_scan


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _session(tmp_path, scans=3, unlabelled=()):
    session = tmp_path / "sess"
    (session / "scans").mkdir(parents=True)
    for k in range(scans):
        cloud = box_tunnel_scan(beams=16, columns=256, seed=k)
        if k in unlabelled:
            cloud = smokeclean.Cloud({n: v for n, v in cloud.fields.items() if n != "label"})
        smokeclean.save(cloud, session / "scans" / f"{k:06d}.pcd")
    (session / "poses.txt").write_text("".join(f"{0.1 * k:.1f} {0.15 * k:.3f} 0 0 0 0 0 1\n"
                                               for k in range(scans)))
    return session


def _table(*args) -> dict:
    result = invoke("eval", *args, "--table-format", "json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout), result


def test_a_session_is_every_labelled_scan_and_its_map(tmp_path):
    session = _session(tmp_path)
    smokeclean.save(box_tunnel_scan(beams=16, columns=256, seed=7), session / "map.pcd")
    data, _ = _table(session, "--methods", "default,ror")
    files = {row["file"] for row in data["per_file"]}
    assert files == {"sess/000000", "sess/000001", "sess/000002", "sess/map.pcd"}
    for method in ("default", "ror"):
        scans = [r for r in data["per_file"] if r["method"] == method and "map" not in r["file"]]
        pool = next(r for r in data["pooled"] if r["method"] == method and r["file"] == "pooled")
        assert pool["aerosol_points"] == sum(r["aerosol_points"] for r in scans) == 3 * 400
        assert pool["tp_points"] == sum(r["tp_points"] for r in scans)
        maps = next(r for r in data["pooled"] if r["method"] == method
                    and r["file"] == "pooled maps")
        assert maps["aerosol_points"] == 400


def test_eval_of_a_session_equals_eval_of_its_batch_run(tmp_path):
    session = _session(tmp_path)
    raw, _ = _table(session, "--methods", "default")
    # eval plans a session's scans as batch does, each scan alone: batch without the scans
    # judging each other and without the session's one decision
    assert invoke("batch", session, "-o", tmp_path / "out", "-j", "1", "--no-temporal",
                  "--set", "session.decide_once=false").exit_code == 0
    cleaned, _ = _table(tmp_path / "out" / "sess")
    assert cleaned["methods"] == ["default (batch)"]
    counts = ("points", "aerosol_points", "tp_points", "fp_points", "fn_points",
              "environment_kept_points", "objects_kept_points")
    by_file = {r["file"]: r for r in cleaned["per_file"]}
    for row in raw["per_file"]:
        assert {k: row[k] for k in counts} == {k: by_file[row["file"]][k] for k in counts}
    assert raw["pooled"][0]["f1"] == cleaned["pooled"][0]["f1"]
    # the scores agree with the smoke tree: every removed point was counted as removed
    smoke = sum(len(smokeclean.load(p)) for p in (tmp_path / "out/sess/smoke/scans").iterdir())
    assert cleaned["pooled"][0]["tp_points"] + cleaned["pooled"][0]["fp_points"] == smoke


def test_unlabelled_scans_are_left_out_with_a_line(tmp_path):
    session = _session(tmp_path, unlabelled=(1,))
    data, result = _table(session, "--methods", "ror")
    assert {row["file"] for row in data["per_file"]} == {"sess/000000", "sess/000002"}
    assert "1 of 3 scans carry no 'label' field; left out" in result.stderr
    bare = _session(tmp_path / "bare", scans=2, unlabelled=(0, 1))
    refused = invoke("eval", bare, "--methods", "ror")
    assert refused.exit_code == 1 and "no scan carries a 'label' field" in refused.stderr


def test_a_damaged_scan_fails_alone(tmp_path):
    session = _session(tmp_path)
    (session / "scans" / "000001.pcd").write_bytes(b"garbage")
    result = invoke("eval", session, "--methods", "ror", "--table-format", "csv")
    assert result.exit_code == 1
    assert "000001.pcd" in result.stderr and "1 scans could not be read" in result.stderr
    rows = [line.split(",")[0] for line in result.stdout.splitlines()[1:]]
    assert rows == ["sess/000000", "sess/000002", "pooled"]
    assert np.isfinite(float(result.stdout.splitlines()[-1].split(",")[16]))  # F1
