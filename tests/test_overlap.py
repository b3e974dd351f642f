"""No command writes inside its inputs or over them: checked before anything is written, one
line naming the output and the input."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli
from smokeclean.errors import OutputError
from smokeclean.outputs.overlap import check_apart
from smokeclean.trajectories import Trajectory, write_poses

from conftest import box_tunnel_scan

SCANS = 3


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def session(folder: Path, flat: bool = False) -> Path:
    scans = folder if flat else folder / "scans"
    scans.mkdir(parents=True)
    for i in range(SCANS):
        smokeclean.save(box_tunnel_scan(seed=i, beams=8, columns=128), scans / f"{i:06d}.pcd")
    if not flat:
        poses = np.tile(np.eye(4), (SCANS, 1, 1))
        poses[:, 0, 3] = np.arange(SCANS) * 0.2
        write_poses(Trajectory(poses, np.arange(SCANS) * 0.1), folder / "poses.txt")
    return folder


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` with its md5."""
    return {str(p.relative_to(folder)): hashlib.md5(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def assert_refused(result, *fragments):
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.exit_code == 1 and len(lines) == 1, result.output
    assert lines[0].startswith("smokeclean: error: ") and "choose another -o" in lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_batch_into_the_folder_that_holds_the_session_is_refused(tmp_path):
    """``batch runs/S -o runs/`` wrote its outputs into S/scans and rewrote S/poses.txt."""
    runs = tmp_path / "runs"
    source = session(runs / "S")
    before = snapshot(runs)
    assert_refused(invoke("batch", source, "-o", runs), f"output folder {runs / 'S'} is the "
                   f"session folder {source}")
    assert snapshot(runs) == before


def test_batch_of_a_flat_folder_into_its_parent_is_refused(tmp_path):
    """A flat folder F with -o its parent: the rerun took the outputs for scans."""
    flat = session(tmp_path / "F", flat=True)
    before = snapshot(tmp_path)
    assert_refused(invoke("batch", flat, "-o", tmp_path), str(flat))
    assert_refused(invoke("batch", flat, "-o", flat), "would be written inside")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("where", ["session", "scans", "poses"])
def test_batch_outputs_inside_an_input_or_holding_one_are_refused(tmp_path, where):
    source = session(tmp_path / "S")
    if where == "poses":  # the poses file lies where the outputs would go
        out = tmp_path / "out"
        poses = out / "S" / "poses.txt"
        poses.parent.mkdir(parents=True)
        poses.write_bytes((source / "poses.txt").read_bytes())
        before = snapshot(tmp_path)
        assert_refused(invoke("batch", source, "--poses", poses, "-o", out),
                       f"output folder {out / 'S'} holds the poses file {poses}")
    else:
        before = snapshot(tmp_path)
        out = source if where == "session" else source / "scans"
        assert_refused(invoke("batch", source, "-o", out), "would be written inside the "
                       f"{where} folder {out}")
    assert snapshot(tmp_path) == before


def test_a_session_inside_another_sessions_output_is_refused(tmp_path):
    first = session(tmp_path / "S")
    second = session(tmp_path / "out" / "T")
    before = snapshot(tmp_path)
    assert_refused(invoke("batch", first, second, "-o", tmp_path / "out"),
                   f"output folder {tmp_path / 'out' / 'T'} is the session folder {second}")
    assert snapshot(tmp_path) == before


def test_map_of_a_session_into_its_scans_is_refused(tmp_path):
    """``map --session R -o R/scans`` wrote R.map.pcd among the input scans."""
    raw = session(tmp_path / "R")
    before = snapshot(tmp_path)
    assert_refused(invoke("map", "--session", raw, "-o", raw / "scans"),
                   f"would be written inside the scans folder {raw / 'scans'}")
    assert_refused(invoke("map", "--session", raw, "-o", raw, "--carve"),
                   f"session folder {raw}")
    assert snapshot(tmp_path) == before


def test_map_never_writes_over_its_trajectory(tmp_path):
    cloud = box_tunnel_scan(beams=8, columns=128)
    smokeclean.save(cloud, tmp_path / "m.pcd")
    trajectory = tmp_path / "m.clean.pcd"  # a trajectory named like the map's output
    smokeclean.save(cloud, trajectory)
    before = snapshot(tmp_path)
    assert_refused(invoke("map", tmp_path / "m.pcd", "--trajectory", trajectory, "-o", tmp_path),
                   f"is the input {trajectory}")
    assert snapshot(tmp_path) == before


def test_check_apart_follows_links_and_names_the_innermost_input(tmp_path):
    scans = tmp_path / "S" / "scans"
    scans.mkdir(parents=True)
    link = tmp_path / "link"
    link.symlink_to(scans, target_is_directory=True)
    inputs = [("the session folder", tmp_path / "S"), ("the scans folder", scans)]
    with pytest.raises(OutputError, match="link is the scans folder"):
        check_apart(inputs, [("output", link)])
    with pytest.raises(OutputError, match="inside the scans folder"):
        check_apart(inputs, output_files=[("output", link / "x.pcd")])
    check_apart(inputs, [("output", tmp_path / "elsewhere")],
                [("output", tmp_path / "S.map.pcd")])  # beside the inputs is fine
