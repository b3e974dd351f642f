"""Which field is read as intensity: the automatic choice, --intensity-field and the config key,
on every command that cleans, named in the reports, every field written back as it was."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli
from smokeclean.cloud import Cloud
from smokeclean.config import INTENSITY_FIELDS, resolve
from smokeclean.errors import ConfigError, MissingFieldError

from conftest import box_tunnel_scan
from test_pipeline import assert_partition


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def renamed(cloud: Cloud, old: str, new: str, dtype=None) -> Cloud:
    """``cloud`` with field ``old`` called ``new`` (and converted to ``dtype``)."""
    fields = {}
    for name, values in cloud.fields.items():
        if name == old:
            fields[new] = values if dtype is None else values.astype(dtype)
        else:
            fields[name] = values
    return Cloud(fields)


def ouster_like(cloud: Cloud) -> Cloud:
    """An Ouster-style cloud: the intensity as ``reflectivity`` (uint16), beside a
    ``intensity`` field that carries no information (a constant photon count)."""
    ouster = renamed(cloud, "intensity", "reflectivity", np.uint16)
    return ouster.with_field("intensity", np.full(len(cloud), 100.0, np.float32))


def as_counts(cloud: Cloud) -> Cloud:
    """``cloud`` with its intensity as the uint16 counts :func:`ouster_like` stores."""
    return cloud.with_field("intensity", cloud.fields["intensity"].astype(np.uint16))


@pytest.fixture(scope="module")
def tunnel_scan() -> Cloud:
    return box_tunnel_scan(beams=16)


@pytest.mark.parametrize("name", [n for n in INTENSITY_FIELDS if n != "intensity"])
def test_every_automatic_name_is_read_as_the_intensity(tunnel_scan, name):
    """An Ouster ``reflectivity`` (or ``i``, ``Intensity``, ``signal``) used to give "no
    'intensity' field"; read automatically, it gives what ``intensity`` gives."""
    reference = smokeclean.clean(tunnel_scan)
    cloud = renamed(tunnel_scan, "intensity", name)
    result = smokeclean.clean(cloud)
    assert result.intensity_field == name
    assert np.array_equal(result.stage, reference.stage) and result.smoke_mask.any()
    assert_partition(cloud, result.clean, result.smoke)
    assert result.clean.fields[name].dtype == cloud.fields[name].dtype


def test_the_automatic_choice_follows_the_documented_order(tunnel_scan):
    cloud = renamed(tunnel_scan, "intensity", "signal")
    for name in reversed(INTENSITY_FIELDS[:-1]):
        cloud = cloud.with_field(name, cloud.fields["signal"])
        assert smokeclean.clean(cloud, preset="lior").intensity_field == name
    assert INTENSITY_FIELDS == ("reflectivity", "intensity", "i", "Intensity", "signal")


def test_a_named_field_is_read_and_a_missing_one_is_one_clear_error(tunnel_scan):
    ouster = ouster_like(tunnel_scan)
    reference = smokeclean.clean(as_counts(tunnel_scan))
    named = smokeclean.clean(ouster, input_intensity_field="reflectivity")
    assert named.intensity_field == "reflectivity"
    assert np.array_equal(named.stage, reference.stage)
    assert np.array_equal(smokeclean.clean(ouster).stage, named.stage)  # auto: reflectivity
    # the constant photon count has no low mode: read by name, it finds no aerosol
    photons = smokeclean.clean(ouster, input_intensity_field="intensity")
    assert photons.intensity_field == "intensity" and not photons.smoke_mask.any()
    with pytest.raises(MissingFieldError, match=r"no 'ambient' field \(the cloud has: x, y, "
                       r"z, reflectivity, ring, label, intensity\); .*--intensity-field NAME"):
        smokeclean.clean(ouster, input_intensity_field="ambient")
    with pytest.raises(MissingFieldError, match="ambient"):  # also when no stage reads it
        smokeclean.clean(ouster, preset="ror", input_intensity_field="ambient")
    bare = Cloud({k: v for k, v in tunnel_scan.fields.items() if k != "intensity"})
    with pytest.raises(MissingFieldError, match="none of reflectivity, intensity, i, Intensity, "
                       "signal is there: name the cloud's intensity field with --intensity-field"):
        smokeclean.clean(bare)
    assert smokeclean.clean(bare, preset="ror").intensity_field is None


@pytest.mark.parametrize("value, fragment", [
    ("", "non-empty string"), ("my field", "without spaces"), ("z", "other than x, y, z"),
    (3, "non-empty string"), (None, "must not be null"),
])
def test_the_config_key_is_validated(value, fragment):
    with pytest.raises(ConfigError, match=f"input.intensity_field.*{fragment}"):
        resolve("default", {"input": {"intensity_field": value}})


def test_config_prints_and_reads_back_the_key(tmp_path):
    printed = invoke("config", "--intensity-field", "reflectivity")
    assert printed.exit_code == 0
    data = yaml.safe_load(printed.stdout)
    assert list(data)[:3] == ["preset", "input", "range"]
    assert data["input"] == {"intensity_field": "reflectivity"}
    path = tmp_path / "c.yaml"
    path.write_text(printed.stdout)
    assert resolve(None, path)[1].input.intensity_field == "reflectivity"
    assert yaml.safe_load(invoke("config").stdout)["input"] == {"intensity_field": "auto"}


@pytest.mark.parametrize("command", ["filter", "batch", "map", "eval", "apf", "demo", "config"])
def test_every_command_that_cleans_takes_the_option(command):
    assert "--intensity-field NAME" in invoke(command, "--help").stdout


def test_filter_reads_reflectivity_reports_it_and_writes_every_field_back(tmp_path,
                                                                         tunnel_scan):
    scan = tmp_path / "os.pcd"
    original = ouster_like(tunnel_scan)
    smokeclean.save(original, scan)
    result = invoke("filter", scan, "-o", tmp_path / "out")  # auto: reflectivity
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "out" / "os.report.json").read_text())
    assert report["intensity_field"] == "reflectivity"
    assert report["config"]["input"] == {"intensity_field": "auto"}
    clean = smokeclean.load(tmp_path / "out" / "os.clean.pcd")
    smoke = smokeclean.load(tmp_path / "out" / "os.smoke.pcd")
    assert_partition(original, clean, smoke)
    assert report["totals"]["removed"] == len(smoke) == \
        smokeclean.clean(as_counts(tunnel_scan)).smoke_mask.sum()
    missing = invoke("filter", scan, "-o", tmp_path / "bad", "--intensity-field", "ambient")
    assert missing.exit_code == 1 and "no 'ambient' field" in missing.stderr
    assert not (tmp_path / "bad").exists() or not list((tmp_path / "bad").iterdir())


def test_batch_names_the_field_in_every_report_and_the_summary(tmp_path, tunnel_scan):
    scans = tmp_path / "run" / "scans"
    scans.mkdir(parents=True)
    for i in range(2):
        smokeclean.save(renamed(box_tunnel_scan(beams=16, seed=i), "intensity", "reflectivity"),
                        scans / f"{i:06d}.pcd")
    result = invoke("batch", tmp_path / "run", "-o", tmp_path / "out", "-j", "1", "--rate", 10)
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader(open(tmp_path / "out" / "run" / "summary.csv")))
    assert [r["intensity_field"] for r in rows] == ["reflectivity"] * 2
    assert all(int(r["removed_points"]) > 0 for r in rows)
    for i in range(2):
        report = json.loads((tmp_path / "out" / "run" / "reports" / f"{i:06d}.report.json")
                            .read_text())
        assert report["intensity_field"] == "reflectivity"


def test_eval_and_map_read_the_named_field(tmp_path, tunnel_scan):
    scan = tmp_path / "os.pcd"
    smokeclean.save(ouster_like(tunnel_scan), scan)
    auto = json.loads(invoke("eval", scan, "--methods", "default", "--table-format", "json").stdout)
    named = invoke("eval", scan, "--methods", "default", "--table-format", "json",
                   "--intensity-field", "intensity")
    assert named.exit_code == 0, named.output
    named = json.loads(named.stdout)
    pooled_f1 = [next(v for k, v in _walk(d) if k == "f1") for d in (auto, named)]
    assert pooled_f1[0] > 0.9 and not pooled_f1[1]  # the constant photon count finds nothing
    removed = {}
    for field in ("intensity", "reflectivity"):
        result = invoke("map", scan, "-o", tmp_path / field, "--preset", "lior",
                        "--intensity-field", field)
        assert result.exit_code == 0, result.output
        report = json.loads((tmp_path / field / "os.report.json").read_text())
        assert report["intensity_field"] == field
        removed[field] = report["totals"]["removed"]
    lior = smokeclean.clean(as_counts(tunnel_scan), preset="lior")
    assert removed["reflectivity"] == lior.smoke_mask.sum() != removed["intensity"]


def _walk(data):
    """Every (key, value) of nested mappings and lists, depth first."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield key, value
            yield from _walk(value)
    elif isinstance(data, list):
        for item in data:
            yield from _walk(item)
