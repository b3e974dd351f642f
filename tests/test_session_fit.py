"""One decision per session: the intensity scale fitted once over sampled scans (the aerosol
stage's StageFit), fixed for every scan of a `batch` session."""

from __future__ import annotations

import json

import numpy as np
from test_batch import assert_same_outputs, invoke

import smokeclean
from smokeclean.config import preset_config
from smokeclean.pipeline import run
from smokeclean.sessions.session_fit import (
    collapsed_stretches,
    fit_session,
    fixed_config,
    sample_indices,
    stretch_configs,
    stretch_names,
)

from conftest import box_tunnel_scan


def _photon(seed: int):
    """The tunnel scan with a photon signal: intensity ~ reflectivity / r^2."""
    cloud = box_tunnel_scan(seed=seed, beams=16, columns=512)
    ranges = np.linalg.norm(cloud.positions, axis=1)
    cloud.fields["intensity"] = (cloud.fields["intensity"] * 400 / np.maximum(ranges, 1) ** 2
                                 ).astype(np.float32)
    return cloud


def _compensated(result) -> bool:
    return result.report("aerosol").details.range_compensated


def test_samples_spread_over_the_session():
    assert sample_indices(100, 4) == [0, 33, 66, 99]
    assert sample_indices(3, 16) == [0, 1, 2]
    assert sample_indices(0, 16) == []


def test_one_scale_for_a_session_whose_scans_would_each_guess_their_own():
    config = preset_config("default")
    photon, flat = _photon(0), box_tunnel_scan(seed=1, beams=16, columns=512)
    assert _compensated(run(photon, config)) and not _compensated(run(flat, config))
    fitted = fit_session([_photon(2), _photon(3), flat], config)[0]
    assert fitted == {"aerosol": {"range_compensation": "on"}}
    fixed = fixed_config(config, fitted)
    assert _compensated(run(flat, fixed)) and _compensated(run(photon, fixed))
    assert fit_session([], config)[0] == {}
    assert fit_session([flat], preset_config("paper"))[0] == {}  # no aerosol stage: nothing fixed


def test_batch_puts_every_scan_of_a_session_on_one_scale(tmp_path):
    scans = tmp_path / "mixed" / "scans"
    scans.mkdir(parents=True)
    for i in range(5):
        cloud = box_tunnel_scan(seed=i, beams=16, columns=512) if i == 2 else _photon(i)
        smokeclean.save(cloud, scans / f"{i:06d}.pcd")
    out = tmp_path / "out"
    result = invoke(scans.parent, "-o", out, "-j", "1")
    assert result.exit_code == 0, result.output
    assert "one decision per session from 5 scans: intensity scale I r^2" in result.output
    summary = json.loads((out / "mixed" / "summary.json").read_text())
    assert summary["session_decision"]["scale"] == "I r^2"
    assert summary["session_decision"]["fixed"] == {"aerosol": {"range_compensation": "on"}}
    samples = [json.loads(p.read_text())["intensity_sample"]["range_compensated"]
               for p in sorted((out / "mixed" / "reports").glob("*.report.json"))]
    assert samples == [True] * 5
    alone = invoke(scans.parent, "-o", tmp_path / "alone", "-j", "1", "--set",
                   "session.decide_once=false")
    assert alone.exit_code == 0 and "one decision" not in alone.output
    samples = [json.loads(p.read_text())["intensity_sample"]["range_compensated"]
               for p in sorted((tmp_path / "alone" / "mixed" / "reports").glob("*.report.json"))]
    assert samples == [True, True, False, True, True]


def test_the_stretches_whose_gate_collapsed_are_found():
    names = ["a", "b", "c", "d", "e", "f"]
    assert collapsed_stretches(names, [4.0, 4.0, 1.0, None, 1.5, 4.0]) == [
        {"first": "c", "last": "e", "I_th": 1.25, "session_I_th": 4.0}]
    assert collapsed_stretches(names, [4.0, 3.0, 4.0, 2.5, 4.0, 3.5]) == []
    assert collapsed_stretches(names[:2], [4.0, 0.5]) == []  # too few gates to tell


def test_each_sampled_scan_keeps_its_own_gate_on_the_sessions_scale():
    """Scans whose intensities are a fifth of the others' (the sensor inside the smoke: every
    return attenuated) fit a gate below half the session's: a collapsed stretch."""
    config = preset_config("default")
    clear = [box_tunnel_scan(seed=i, beams=16, columns=512) for i in range(3)]
    dim = []
    for i in range(3, 5):
        cloud = box_tunnel_scan(seed=i, beams=16, columns=512)
        cloud.fields["intensity"] = (cloud.fields["intensity"] / 5).astype(np.float32)
        dim.append(cloud)
    fitted, gates = fit_session(clear + dim, config)
    assert fitted == fit_session(clear + dim, config)[0] and len(gates) == 5
    assert all(g is not None and g > 0 for g in gates)
    assert max(gates[3:]) < 0.5 * min(gates[:3])
    stretches = collapsed_stretches(["0", "1", "2", "3", "4"], gates)
    assert [(s["first"], s["last"]) for s in stretches] == [("3", "4")]


def test_a_collapsed_stretch_gets_the_sessions_gate_from_its_first_sampled_scan_to_its_last():
    names = [f"{i:02d}" for i in range(10)]
    stretch = {"first": "03", "last": "06", "I_th": 1.0, "session_I_th": 4.0}
    assert stretch_names(names, stretch) == ["03", "04", "05", "06"]
    config = preset_config("default")
    gated = stretch_configs(config, names, [stretch])
    assert sorted(gated) == ["03", "04", "05", "06"]
    own, said = gated["05"]
    assert own.aerosol.threshold == 4.0
    assert own.aerosol.sparse_threshold == config.aerosol.sparse_ratio * 4.0
    assert said == stretch and own.range == config.range
    off = fixed_config(config, {"session": {"stretch_gate": False}})
    assert stretch_configs(off, names, [stretch]) == {}


def _dim_session(folder):
    """Five tunnel scans, the last two with a fifth of the intensities (the sensor inside the
    smoke: every return attenuated)."""
    scans = folder / "scans"
    scans.mkdir(parents=True)
    for i in range(5):
        cloud = box_tunnel_scan(seed=i, beams=16, columns=512)
        if i >= 3:
            cloud.fields["intensity"] = (cloud.fields["intensity"] / 5).astype(np.float32)
        smokeclean.save(cloud, scans / f"{i:06d}.pcd")
    return folder


def _reports(out):
    return {p.name.split(".")[0]: json.loads(p.read_text())
            for p in sorted(out.glob("*.report.json"))}


def test_batch_says_where_the_gate_collapsed(tmp_path):
    session = _dim_session(tmp_path / "dim")
    out = tmp_path / "out"
    result = invoke(session, "-o", out, "-j", "1")
    assert result.exit_code == 0, result.output
    assert "on sampled scans 000003 to 000004 (the sensor inside the aerosol: its 2 scans use " \
        "the session's gate)" in result.output
    decision = json.loads((out / "dim" / "summary.json").read_text())["session_decision"]
    assert [(c["first"], c["last"], c["scans"], c["applied"]) for c in decision["collapsed"]] \
        == [("000003", "000004", 2, True)]
    ledger = json.loads((out / "dim" / "reports" / "session.json").read_text())
    assert ledger["gates"] == decision["gates"] and set(ledger["gates"]) == {
        f"{i:06d}" for i in range(5)}
    assert ledger["collapsed"] == decision["collapsed"]


def test_the_decision_fitted_on_the_pool_is_the_one_of_one_process(tmp_path):
    """The sampled scans read and gathered by the workers, combined in the parent: the same
    ledger (the fitted scale and every sampled scan's gate) as without workers."""
    scans = tmp_path / "dim" / "scans"
    scans.mkdir(parents=True)
    for i in range(5):
        cloud = box_tunnel_scan(seed=i, beams=16, columns=512) if i == 2 else _photon(i)
        if i >= 3:
            cloud.fields["intensity"] = (cloud.fields["intensity"] / 5).astype(np.float32)
        smokeclean.save(cloud, scans / f"{i:06d}.pcd")
    (scans / "000001.pcd").write_text("not a cloud\n")  # a sampled scan that cannot be read
    ledgers = []
    for jobs in ("1", "2"):
        out = tmp_path / f"out{jobs}"
        result = invoke(scans.parent, "-o", out, "-j", jobs, "--no-temporal")
        assert result.exit_code == 1, result.output  # the unreadable scan fails alone
        ledgers.append((out / "dim" / "reports" / "session.json").read_text())
    assert ledgers[0] == ledgers[1]
    ledger = json.loads(ledgers[0])
    assert ledger["fitted"] == {"aerosol": {"range_compensation": "on"}}
    assert sorted(ledger["gates"]) == ["000000", "000002", "000003", "000004"]


def test_the_scans_of_a_collapsed_stretch_run_with_the_sessions_gate(tmp_path):
    """The two dim scans run with the session's median gate fixed, each report says so, the
    others fit their own; a rerun redoes nothing and changes no byte; off, every scan fits its
    own gate."""
    session = _dim_session(tmp_path / "dim")
    out = tmp_path / "out"
    result = invoke(session, "-o", out, "-j", "1")
    assert result.exit_code == 0
    assert "(each scan fits its own gate on it, but the collapsed stretches)" in result.output
    assert "its 2 scans use the session's gate" in result.output
    decision = json.loads((out / "dim" / "summary.json").read_text())["session_decision"]
    session_gate = decision["collapsed"][0]["session_I_th"]
    reports = _reports(out / "dim" / "reports")
    for name, report in reports.items():
        aerosol = report["config"]["aerosol"]
        if name in ("000003", "000004"):
            assert report["session_gate"] == {key: decision["collapsed"][0][key] for key in
                                              ("first", "last", "I_th", "session_I_th")}
            assert aerosol["threshold"] == session_gate and report["I_th"] == session_gate
        else:
            assert "session_gate" not in report and aerosol["threshold"] is None
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    again = invoke(session, "-o", out, "-j", "1")
    assert again.exit_code == 0 and "up to date 5" in again.output, again.output
    assert {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()} == before
    off = tmp_path / "off"
    result = invoke(session, "-o", off, "-j", "1", "--set", "session.stretch_gate=false")
    assert result.exit_code == 0
    assert "(each scan fits its own gate on it)" in result.output
    alone = _reports(off / "dim" / "reports")
    assert all("session_gate" not in r and r["config"]["aerosol"]["threshold"] is None
               for r in alone.values())
    assert alone["000003"]["I_th"] < 0.5 * session_gate
    collapsed = json.loads((off / "dim" / "summary.json").read_text())["session_decision"][
        "collapsed"]
    assert [(c["scans"], c["applied"]) for c in collapsed] == [(2, False)]


def test_a_stretch_scan_redone_after_a_kill_comes_out_as_before(tmp_path):
    """A scan of the collapsed stretch whose report is missing (the run was killed before it)
    is redone with the same per-scan gate: the same clouds, the same report but for timings."""
    import shutil

    session = _dim_session(tmp_path / "dim")
    out = tmp_path / "out"
    assert invoke(session, "-o", out, "-j", "1").exit_code == 0
    shutil.copytree(out, tmp_path / "whole")
    (out / "dim" / "reports" / "000004.report.json").unlink()
    again = invoke(session, "-o", out, "-j", "1")
    assert again.exit_code == 0 and "up to date 4" in again.output, again.output
    assert_same_outputs(tmp_path / "whole", out)
