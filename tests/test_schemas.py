"""The JSON schemas of reports and summaries: shipped, versioned, and followed by what every
command writes (conftest also validates every report the whole suite wrote)."""

from __future__ import annotations

import csv
import json

import pytest
from click.testing import CliRunner
from jsonschema import ValidationError

from smokeclean.cli import cli
from smokeclean.io import load, save
from smokeclean.outputs.schema import VERSIONS, schema_document
from smokeclean.outputs.session_summary import COLUMNS

from schemas import validate, written_documents


def _run(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A scan cleaned by filter, a session by batch, its map by map and by map --carve."""
    from conftest import box_tunnel_scan

    root = tmp_path_factory.mktemp("schemas")
    session = root / "sess"
    (session / "scans").mkdir(parents=True)
    poses = []
    for k in range(3):
        cloud = box_tunnel_scan(beams=16, columns=256, seed=k)
        save(cloud, session / "scans" / f"{k:06d}.pcd")
        poses.append(f"{0.1 * k} {0.1 * k} 0 0 0 0 0 1")
    (session / "poses.txt").write_text("\n".join(poses) + "\n")
    _run("filter", session / "scans" / "000000.pcd", "-o", root / "f", "--no-figures")
    _run("batch", session, "-o", root / "b")
    _run("map", root / "f" / "000000.clean.pcd", "-o", root / "m", "-j", "1")
    _run("map", "--session", root / "b" / "sess", "--carve", "-o", root / "c")
    return root


def test_every_kind_of_document_is_written_with_its_schema(written):
    names = {}
    for path in written_documents(written):
        document = json.loads(path.read_text())
        validate(document)
        names.setdefault(document["schema"]["name"], []).append(path)
    assert set(names) == set(VERSIONS)  # scan, map and carve reports, the batch summary
    assert all(json.loads(p.read_text())["schema"]["version"] == VERSIONS[name]
               for name, paths in names.items() for p in paths)


def test_the_schemas_refuse_what_they_do_not_describe(written):
    report = json.loads((written / "f" / "000000.report.json").read_text())
    for broken in ({**report, "surprise": 1}, {k: v for k, v in report.items() if k != "totals"},
                   {**report, "schema": {"name": "smokeclean-scan-report", "version": 99}},
                   {k: v for k, v in report.items() if k != "schema"},
                   {**report, "totals": {**report["totals"], "removed_share": 2.0}}):
        with pytest.raises(ValidationError):
            validate(broken)


def test_summary_rows_are_the_csv_columns_and_name_their_units(written):
    schema = schema_document("smokeclean-batch-summary")
    assert list(schema["properties"]["scans"]["items"]["properties"]) == COLUMNS
    rows = list(csv.DictReader(open(written / "b" / "sess" / "summary.csv")))
    assert list(rows[0]) == COLUMNS
    for row in rows:
        points, removed = int(row["points"]), int(row["removed_points"])
        assert float(row["removed_share"]) == pytest.approx(removed / points)
        assert removed == sum(int(row[c]) for c in COLUMNS
                              if c.startswith("removed_") and c.endswith("_points")
                              and c != "removed_points")
        smoke = load(written / "b" / "sess" / "smoke" / "scans" / f"{row['scan']}.pcd")
        assert len(smoke) == removed


def test_scores_name_counts_and_shares(written):
    scores = json.loads((written / "f" / "000000.report.json").read_text())["scores"]
    assert all(key.endswith(("_points", "_share")) or key in ("points", "precision", "recall",
                                                              "f1") for key in scores)
    assert scores["tp_points"] + scores["fn_points"] == scores["aerosol_points"] > 0
    assert scores["environment_kept_share"] == pytest.approx(
        scores["environment_kept_points"] / scores["environment_points"])
