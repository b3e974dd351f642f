"""view --color intensity and sim stats read the field cleaning reads as intensity."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli
from smokeclean.cli.view_cmd import _layers
from smokeclean.errors import MissingFieldError
from smokeclean.render.colors import intensity_colors
from smokeclean.sim.stats import cloud_stats, stats_table

from conftest import box_tunnel_scan


def _ouster_like():
    """A cloud whose intensity is only in 'reflectivity', with a noise field 'signal'."""
    cloud = box_tunnel_scan(beams=16, columns=256)
    fields = {n: v for n, v in cloud.fields.items() if n != "intensity"}
    fields["reflectivity"] = cloud.column("intensity")
    fields["signal"] = np.random.default_rng(0).random(len(cloud)).astype(np.float32)
    return smokeclean.Cloud(fields)


def test_view_colours_by_the_field_cleaning_reads():
    cloud = _ouster_like()
    layers, legend, _ = _layers([(Path("o.pcd"), cloud)], [], "intensity", None)
    np.testing.assert_array_equal(layers[0][1], intensity_colors(cloud.column("reflectivity")))
    assert "reflectivity" in legend[0][0]
    named, _, _ = _layers([(Path("o.pcd"), cloud)], [], "intensity", None, "signal")
    np.testing.assert_array_equal(named[0][1], intensity_colors(cloud.column("signal")))
    bare = smokeclean.Cloud({n: v for n, v in cloud.fields.items()
                             if n not in ("reflectivity", "signal")})
    with pytest.raises(MissingFieldError, match="--intensity-field"):
        _layers([(Path("b.pcd"), bare)], [], "intensity", None)


def test_sim_stats_reads_the_field_cleaning_reads(tmp_path):
    cloud = _ouster_like()
    smokeclean.save(cloud, tmp_path / "o.pcd")
    result = CliRunner().invoke(cli, ["sim", "stats", str(tmp_path / "o.pcd")],
                                catch_exceptions=False)
    assert result.exit_code == 0, result.output
    loaded = smokeclean.load(tmp_path / "o.pcd")
    assert result.stdout == stats_table([("o", cloud_stats([loaded], ["reflectivity"]))]) + "\n"
    other = CliRunner().invoke(cli, ["sim", "stats", str(tmp_path / "o.pcd"),
                                     "--intensity-field", "signal"], catch_exceptions=False)
    assert other.exit_code == 0 and other.stdout != result.stdout
