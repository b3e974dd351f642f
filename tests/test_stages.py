"""The stage registry, the stage adapters' options, and the config checks around them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import smokeclean
from smokeclean.config import PRESETS, SECTIONS, Config, preset_config, resolve
from smokeclean.errors import ConfigError
from smokeclean.filters.range import spherical
from smokeclean.pipeline import run
from smokeclean.stages import BY_NAME, NEEDS, REGISTRY, STAGE_NAMES, ScanView, savgol
from smokeclean.stages.intensity import IntensityDetails

from conftest import LOWEST_MODE, box_tunnel_scan

# Codes are written into .marked clouds: a code once given never changes.
PUBLISHED_CODES = {"kept": 0, "beyond_r_max": 1, "intensity": 2, "lior": 3, "lidror": 4,
                   "doscor": 5, "sor": 6, "dsor": 7, "ror": 8, "dror": 9, "sg": 10, "ror2d": 11,
                   "aerosol": 12, "carve": 13}


def test_stage_codes_are_stable_and_unique():
    by_name = {name: code for code, name in STAGE_NAMES.items()}
    for name, code in PUBLISHED_CODES.items():
        assert by_name[name] == code
    assert len(set(STAGE_NAMES)) == len(STAGE_NAMES)


def test_every_stage_is_a_config_section_with_enabled_and_band():
    assert list(SECTIONS) == ["range", *(s.name for s in REGISTRY)]
    config = Config()
    for stage in REGISTRY:
        section = getattr(config, stage.name)
        assert isinstance(section, stage.settings)
        assert {"enabled", "band"} <= {f.name for f in dataclasses.fields(section)}
        assert set(stage.needs) <= set(NEEDS)
        assert all(r in BY_NAME for r in stage.reads)


def test_enabled_stages_follow_the_registry_order():
    config = preset_config("paper")
    assert config.enabled_stages() == ["intensity", "doscor", "sg", "ror2d"]
    result = run(box_tunnel_scan(), config)
    assert [r.name for r in result.stages] == ["range_split", *config.enabled_stages()]


def test_preset_label_is_the_base_and_says_when_changed(tunnel):
    assert smokeclean.clean(tunnel, config=Config()).preset == "paper"
    assert not preset_config("ror").modified()
    changed = smokeclean.clean(tunnel, preset="ror", ror_radius_m=0.3)
    assert changed.preset == "ror" and changed.config.modified()
    with pytest.raises(ConfigError, match="differ"):
        smokeclean.clean(tunnel, preset="ror", config=Config())


@pytest.mark.parametrize("name", [n for n in PRESETS if n not in ("default", "paper")])
def test_classic_presets_see_the_whole_cloud(name):
    config = preset_config(name)
    assert config.enabled_stages() == [name]
    assert not config.range.split and not config.range.apply_max_range


def test_doscor_neighbour_counts_are_checked():
    with pytest.raises(ConfigError, match="doscor.max_neighbors must exceed"):
        resolve("paper", overrides={"doscor_max_neighbors": 6, "doscor_min_neighbors": 6})
    assert resolve("paper", overrides={"doscor_max_neighbors": 7})[1].doscor.max_neighbors == 7


def test_a_yaml_based_on_another_preset_conflicts(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("preset: paper\ndoscor:\n  radius_m: 0.1\n")
    with pytest.raises(ConfigError, match="based on preset 'paper'"):
        resolve("ror", path)
    assert resolve("paper", path)[1].doscor.radius_m == 0.1
    assert resolve(None, path)[0] == "paper"


def _ring_scan(spikes: dict[int, float]) -> tuple[ScanView, np.ndarray]:
    """One ring of a wall 10 m away, 720 points, intensity 40; ``spikes`` index -> intensity
    of a point moved 1 m closer."""
    azimuth = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    ranges = 10.0 + np.random.default_rng(0).normal(0, 0.01, 720)
    intensity = np.full(720, 40.0)
    for index, value in spikes.items():
        ranges[index] -= 1.0
        intensity[index] = value
    positions = np.column_stack([ranges * np.cos(azimuth), ranges * np.sin(azimuth),
                                 np.zeros(720)])
    cloud = smokeclean.Cloud.from_arrays(positions, intensity=intensity,
                                         ring=np.zeros(720, np.uint16))
    r, inclination, az = spherical(positions)
    return ScanView(cloud, positions, r, inclination, az, intensity), np.arange(720)


def test_sg_dark_only_keeps_bright_spikes_and_needs_a_threshold():
    scan, index = _ring_scan({100: 2.0, 400: 40.0})
    cfg = savgol.SavgolConfig(window=[11, 11, 11])
    everything = savgol.apply(scan, index, cfg, {})
    assert set(np.flatnonzero(~everything.keep)) == {100, 400}
    dark = savgol.apply(scan, index, dataclasses.replace(cfg, dark_only=True),
                        {"intensity": IntensityDetails("aerosol mode", threshold=5.0)})
    assert set(np.flatnonzero(~dark.keep)) == {100}
    without = savgol.apply(scan, index, dataclasses.replace(cfg, dark_only=True), {})
    assert without.keep.all() and "I_th" in without.skipped


def test_confirm_passes_thin_a_dark_cluster_further():
    cloud = box_tunnel_scan(smoke_radius_m=0.8, smoke_points=400)
    one = smokeclean.clean(cloud, preset="paper", config=LOWEST_MODE,
                           intensity_confirm_passes=1)
    two = smokeclean.clean(cloud, preset="paper", config=LOWEST_MODE)
    assert two.config.intensity.confirm_passes == 2
    assert two.report("intensity").removed > one.report("intensity").removed
    assert two.report("intensity").details.kept_as_dense < \
        one.report("intensity").details.kept_as_dense
