"""One decision per session: the intensity scale fitted once over sampled scans (the aerosol
stage's StageFit), fixed for every scan of a `batch` session."""

from __future__ import annotations

import json

import numpy as np
from test_batch import invoke

import smokeclean
from smokeclean.config import preset_config
from smokeclean.pipeline import run
from smokeclean.sessions.session_fit import (
    collapsed_stretches,
    fit_clouds,
    fit_session,
    fixed_config,
    sample_indices,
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
    fitted = fit_clouds([_photon(2), _photon(3), flat], config)
    assert fitted == {"aerosol": {"range_compensation": "on"}}
    fixed = fixed_config(config, fitted)
    assert _compensated(run(flat, fixed)) and _compensated(run(photon, fixed))
    assert fit_clouds([], config) == {}
    assert fit_clouds([flat], preset_config("paper")) == {}  # no aerosol stage: nothing fixed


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
    assert fitted == fit_clouds(clear + dim, config) and len(gates) == 5
    assert all(g is not None and g > 0 for g in gates)
    assert max(gates[3:]) < 0.5 * min(gates[:3])
    stretches = collapsed_stretches(["0", "1", "2", "3", "4"], gates)
    assert [(s["first"], s["last"]) for s in stretches] == [("3", "4")]


def test_batch_says_where_the_gate_collapsed(tmp_path):
    scans = tmp_path / "dim" / "scans"
    scans.mkdir(parents=True)
    for i in range(5):
        cloud = box_tunnel_scan(seed=i, beams=16, columns=512)
        if i >= 3:
            cloud.fields["intensity"] = (cloud.fields["intensity"] / 5).astype(np.float32)
        smokeclean.save(cloud, scans / f"{i:06d}.pcd")
    out = tmp_path / "out"
    result = invoke(scans.parent, "-o", out, "-j", "1")
    assert result.exit_code == 0, result.output
    assert "on sampled scans 000003 to 000004 (the sensor inside the aerosol" in result.output
    decision = json.loads((out / "dim" / "summary.json").read_text())["session_decision"]
    assert [(c["first"], c["last"]) for c in decision["collapsed"]] == [("000003", "000004")]
    ledger = json.loads((out / "dim" / "reports" / "session.json").read_text())
    assert ledger["gates"] == decision["gates"] and set(ledger["gates"]) == {
        f"{i:06d}" for i in range(5)}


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
