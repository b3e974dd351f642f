"""The APF repulsive force on crafted point sets, and the apf command."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.analysis.apf import component_stats, force_error, repulsive_force
from smokeclean.cli.apf_cmd import apf_command
from smokeclean.cloud import Cloud
from smokeclean.errors import ConfigError


def test_single_point_known_force():
    f = repulsive_force(np.array([[0.0, 1.0, 0.0]]), radius_m=2.0, gain=2.0)
    # k (1/d - 1/r)^2 = 2 * (1 - 0.5)^2 = 0.5, pointing away from the point (-y)
    np.testing.assert_allclose(f, [0.0, -0.5, 0.0])
    p = np.array([[0.6, 0.0, 0.8]])  # |p| = 1
    np.testing.assert_allclose(repulsive_force(p, radius_m=2.0), -0.25 * p[0])


def test_forms():
    p = np.array([[0.5, 0.0, 0.0]])
    k = repulsive_force(p, radius_m=1.0, form="khatib")
    np.testing.assert_allclose(k, [-(2.0 - 1.0) / 0.25, 0, 0])
    lin = repulsive_force(p, radius_m=1.0, form="linear", gain=3.0)
    np.testing.assert_allclose(lin, [-3.0 * 0.25, 0, 0])


def test_beyond_radius_and_invalid_points_give_zero():
    p = np.array([[2.0, 0, 0], [0, 3.0, 0], [0, 0, 0], [np.nan, 0, 0]])
    np.testing.assert_array_equal(repulsive_force(p, radius_m=2.0), np.zeros(3))
    np.testing.assert_array_equal(repulsive_force(np.empty((0, 3))), np.zeros(3))
    near = np.array([[0.1, 0, 0]])
    np.testing.assert_array_equal(repulsive_force(near, min_range_m=0.2), np.zeros(3))


def test_symmetric_ring_cancels():
    angles = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    ring = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(36)]) * 1.2
    f = repulsive_force(ring, radius_m=2.0)
    assert np.linalg.norm(f) < 1e-12
    # one extra point breaks the symmetry and the net force points away from it
    g = repulsive_force(np.vstack([ring, [[0.0, 0.5, 0.0]]]), radius_m=2.0)
    assert g[1] < 0 and abs(g[0]) < 1e-9


def test_bad_params():
    with pytest.raises(ConfigError, match="radius"):
        repulsive_force(np.zeros((1, 3)), radius_m=0)
    with pytest.raises(ConfigError, match="form"):
        repulsive_force(np.zeros((1, 3)), form="coulomb")


def test_stats_and_error():
    forces = np.array([[1.0, 0, 0], [3.0, 0, 0]])
    stats = component_stats(forces)
    assert stats["x"] == {"mean": 2.0, "var": 1.0}
    err = force_error(forces, np.zeros_like(forces))
    assert err["rmse_x"] == pytest.approx(np.sqrt(5)) and err["rmse_y"] == 0


def _scan(path, seed):
    rng = np.random.default_rng(seed)
    wall = np.column_stack([rng.uniform(-3, 3, 500), np.full(500, 1.5), rng.uniform(-1, 1, 500)])
    fog = rng.normal([1.0, 0, 0], 0.2, (50, 3))
    pos = np.vstack([wall, fog]).astype(np.float32)
    fields = {"x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
              "intensity": np.r_[rng.uniform(30, 60, 500), rng.uniform(0, 2, 50)].astype(
                  np.float32),
              "label": np.r_[np.zeros(500), np.ones(50)].astype(np.uint8)}
    smokeclean.save(Cloud(fields), path)


def test_apf_cli_session(tmp_path):
    session = tmp_path / "session"
    (session / "scans").mkdir(parents=True)
    for i in range(3):
        _scan(session / "scans" / f"{i:06d}.pcd", i)
    (session / "poses.txt").write_text("".join(f"{0.1 * i} 0 0 0 0 0 0 1\n" for i in range(3)))
    out = CliRunner().invoke(apf_command, [str(session), "--preset", "lior", "--table-format",
                                           "json", "--table", str(tmp_path / "apf.json"),
                                           "--figure", str(tmp_path / "apf.png")],
                             catch_exceptions=False)
    assert out.exit_code == 0, out.output
    data = json.loads((tmp_path / "apf.json").read_text())
    seq = data["sequences"][0]
    assert len(seq["scans"]) == 3 and seq["time_label"] == "time (s)"
    first = seq["scans"][0]
    assert first["raw_points"] > first["reference_points"]
    # the fog ahead pushes the robot back (-x); the environment-only force does not
    assert first["raw"][0] < first["reference"][0]
    assert (tmp_path / "apf.png").stat().st_size > 1000
    md = CliRunner().invoke(apf_command, [str(session), "--preset", "lior"])
    assert md.exit_code == 0 and "RMSE raw-ref" in md.output


def test_apf_cli_pose_count_mismatch(tmp_path):
    session = tmp_path / "s"
    (session / "scans").mkdir(parents=True)
    _scan(session / "scans" / "000000.pcd", 0)
    (session / "poses.txt").write_text("0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 1\n")
    out = CliRunner().invoke(apf_command, [str(session)])
    assert out.exit_code == 1 and "2 poses for 1 scans" in out.output


def test_apf_reads_a_bag_like_the_same_scans_in_a_folder(tmp_path):
    """apf refused bags ("apf reads scan files"); it reads any session its scans are in."""
    from test_rosbag import POINTS, T0_NS, Bag

    bag = Bag("rosbag2-mcap")
    session = tmp_path / "session"
    (session / "scans").mkdir(parents=True)
    for i in range(3):
        _scan(session / "scans" / f"{i:06d}.pcd", i)
        cloud = smokeclean.load(session / "scans" / f"{i:06d}.pcd")
        points = np.zeros(len(cloud), [(n, cloud.fields[n].dtype) for n in cloud.fields])
        for name in cloud.fields:
            points[name] = cloud.fields[name]
        bag.add(POINTS, T0_NS + i * 10**8, bag.cloud(points, T0_NS + i * 10**8))
    path = bag.write(tmp_path / "bag")
    outputs = {}
    for name, given in (("folder", session), ("bag", path)):
        out = CliRunner().invoke(apf_command, [str(given), "--preset", "lior", "--table-format",
                                               "json", "--table", str(tmp_path / f"{name}.json")],
                                 catch_exceptions=False)
        assert out.exit_code == 0, out.output
        outputs[name] = json.loads((tmp_path / f"{name}.json").read_text())["sequences"][0]
    for folder_scan, bag_scan in zip(outputs["folder"]["scans"], outputs["bag"]["scans"]):
        assert folder_scan["raw"] == bag_scan["raw"] and folder_scan["clean"] == bag_scan["clean"]
