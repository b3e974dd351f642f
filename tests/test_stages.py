"""The stage registry, the stage adapters' options, and the config checks around them."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

import smokeclean
import smokeclean.stages as stages_module
from smokeclean.config import PRESETS, SECTIONS, Config, preset_config, resolve
from smokeclean.errors import ConfigError
from smokeclean.filters.radius import azimuth_ratios, dror_keep, ror_keep
from smokeclean.filters.statistical import (
    Moments,
    doscor_distances,
    doscor_keep,
    dsor_distances,
    dsor_keep,
    sor_distances,
    sor_keep,
)
from smokeclean.options import Section
from smokeclean.pipeline import prepare, run
from smokeclean.stages import (
    BY_NAME,
    NEEDS,
    REGISTRY,
    STAGE_NAMES,
    ScanView,
    Stage,
    StageOutput,
    classic,
    doscor,
    savgol,
)
from smokeclean.stages.base import Reach
from smokeclean.stages.intensity import IntensityDetails

from conftest import LOWEST_MODE, box_tunnel_scan, scan_view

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
    assert list(SECTIONS) == ["input", "range", *(s.name for s in REGISTRY), "carve", "temporal",
                              "session"]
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
    return scan_view(positions, intensity=intensity, ring=np.zeros(720, np.uint16))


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


# --- the stages hand their options to the filters --------------------------------------------

_ORIGIN = np.array([0.5, -0.3, 0.2])  # every point's sensor origin, off (0, 0, 0)
_ONLY_DOSCOR = {"range": {"split": False, "apply_max_range": False},
                "intensity": {"enabled": False}, "sg": {"enabled": False},
                "ror2d": {"enabled": False}}


def _shifted_run(cloud, preset, overrides, config=None):
    """``preset`` (+ ``config``, ``overrides``) run on ``cloud`` seen from _ORIGIN."""
    resolved = resolve(preset, config, overrides)[1]
    return run(cloud, resolved, origins=np.broadcast_to(_ORIGIN, cloud.positions.shape))


def _filter_inputs(cloud):
    """Positions, ranges, horizontal ranges and intensities around _ORIGIN."""
    relative = cloud.positions - _ORIGIN
    return (cloud.positions, np.linalg.norm(relative, axis=1),
            np.hypot(relative[:, 0], relative[:, 1]), cloud.column("intensity").astype(float))


def _dark(intensity, quantile):
    return intensity <= np.quantile(intensity, quantile)


# preset -> (non-default options, the filter called directly with them: keep mask)
CLASSIC_OPTIONS = {
    "ror": ({"radius_m": 0.3, "min_neighbors": 9},
            lambda p, r, rxy, i: ror_keep(p, radius_m=0.3, min_neighbors=9)),
    "sor": ({"k": 8, "std_ratio": 0.5, "max_distance_m": 0.3},
            lambda p, r, rxy, i: sor_keep(p, k=8, std_ratio=0.5, max_distance_m=0.3)),
    "dsor": ({"k": 8, "std_mul": 1.0, "range_mul": 0.1, "max_distance_m": 0.3},
             lambda p, r, rxy, i: dsor_keep(p, r, k=8, std_mul=1.0, range_mul=0.1,
                                            max_distance_m=0.3)),
    "dror": ({"radius_multiplier": 2.0, "min_search_radius_m": 0.1, "min_neighbors": 5,
              "azimuth_resolution_deg": 0.5},
             lambda p, r, rxy, i: dror_keep(p, radius_multiplier=2.0, min_search_radius_m=0.1,
                                            min_neighbors=5, azimuth_resolution_deg=0.5,
                                            ranges_xy_m=rxy)),
    "lior": ({"intensity_quantile": 0.3, "radius_m": 0.3, "min_neighbors": 5},
             lambda p, r, rxy, i: ror_keep(p, radius_m=0.3, min_neighbors=5,
                                           candidates=_dark(i, 0.3))),
    "lidror": ({"intensity_quantile": 0.3, "radius_multiplier": 2.0,
                "min_search_radius_m": 0.1, "min_neighbors": 5},
               lambda p, r, rxy, i: dror_keep(p, radius_multiplier=2.0, min_search_radius_m=0.1,
                                              min_neighbors=5, candidates=_dark(i, 0.3),
                                              ranges_xy_m=rxy)),
}


@pytest.mark.parametrize("name", list(CLASSIC_OPTIONS))
def test_classic_stages_run_their_filter_with_the_configured_options(tunnel, name):
    """A classic preset with non-default options removes what its filter, called directly with
    those options (ranges taken from each point's own sensor origin), removes."""
    options, reference = CLASSIC_OPTIONS[name]
    result = _shifted_run(tunnel, name, {f"{name}_{k}": v for k, v in options.items()})
    keep = reference(*_filter_inputs(tunnel))
    np.testing.assert_array_equal(result.smoke_mask, ~keep)
    assert not np.array_equal(result.smoke_mask, _shifted_run(tunnel, name, {}).smoke_mask)


@pytest.mark.parametrize("name", ["lior", "lidror"])
def test_intensity_gated_stages_report_their_gate(tunnel, name):
    intensity = _filter_inputs(tunnel)[3]
    details = _shifted_run(tunnel, name, {f"{name}_intensity_quantile": 0.3}).report(name).details
    assert details == classic.GateDetails(float(np.quantile(intensity, 0.3)),
                                          int(_dark(intensity, 0.3).sum()))


@pytest.mark.parametrize("name", ["lior", "lidror"])
def test_a_fixed_gate_threshold_replaces_the_quantile(tunnel, name):
    intensity = _filter_inputs(tunnel)[3]
    fixed = float(np.quantile(intensity, 0.5))
    details = _shifted_run(tunnel, name, {f"{name}_intensity_threshold": fixed}).report(name)
    assert details.details == classic.GateDetails(fixed, int((intensity <= fixed).sum()))


def test_lidror_tests_only_the_dark_points(tunnel):
    """LIDROR is DROR on the points at or below the gate: every bright point stays, and DROR
    over the same cloud would remove bright ones."""
    result = _shifted_run(tunnel, "lidror", {"lidror_min_neighbors": 5})
    bright = ~_dark(_filter_inputs(tunnel)[3], 0.1)
    assert result.smoke_mask.any() and not result.smoke_mask[bright].any()
    assert _shifted_run(tunnel, "dror", {"dror_min_neighbors": 5}).smoke_mask[bright].any()


def test_doscor_runs_its_filter_with_the_configured_options(tunnel):
    options = {"radius_m": 0.2, "radius_per_m": 0.02, "min_neighbors": 3, "max_neighbors": 10,
               "c_th": 1.0, "r_th": 0.3}
    result = _shifted_run(tunnel, "paper", {f"doscor_{k}": v for k, v in options.items()},
                          _ONLY_DOSCOR)
    assert result.config.enabled_stages() == ["doscor"]
    positions, ranges, _, _ = _filter_inputs(tunnel)
    keep = doscor_keep(positions, ranges, **options)
    np.testing.assert_array_equal(result.smoke_mask, ~keep)
    assert not np.array_equal(result.smoke_mask,
                              _shifted_run(tunnel, "paper", {}, _ONLY_DOSCOR).smoke_mask)


# name -> (preset, its config, fixed mean and std, the filter with moments given: keep mask)
FIXED_MOMENTS = {
    "sor": ("sor", None, (0.3, 0.05), lambda p, r, moments: sor_keep(p, moments=moments)),
    "dsor": ("dsor", None, (0.5, 0.05), lambda p, r, moments: dsor_keep(p, r, moments=moments)),
    "doscor": ("paper", _ONLY_DOSCOR, (0.05, 0.001),
               lambda p, r, moments: doscor_keep(p, r, moments=moments)),
}


@pytest.mark.parametrize("name", list(FIXED_MOMENTS))
def test_fixed_moments_replace_the_clouds_own_and_need_both_values(tunnel, name):
    """mean_m and std_m together fix the statistic's moments (what a map fits once); only one
    of them is a config error, not a silent fallback to the cloud's own moments."""
    preset, config, (mean, std), reference = FIXED_MOMENTS[name]
    positions, ranges, _, _ = _filter_inputs(tunnel)
    own = _shifted_run(tunnel, preset, {}, config).smoke_mask
    fixed = _shifted_run(tunnel, preset, {f"{name}_mean_m": mean, f"{name}_std_m": std},
                         config).smoke_mask
    np.testing.assert_array_equal(fixed, ~reference(positions, ranges, Moments.fixed(mean, std)))
    assert not np.array_equal(fixed, own)
    for option, value in (("mean_m", mean), ("std_m", std)):
        with pytest.raises(ConfigError, match=f"{name}.mean_m and {name}.std_m are set together"):
            _shifted_run(tunnel, preset, {f"{name}_{option}": value}, config)


# --- what a tiled map fits once, and how far each test looks ---------------------------------

def _tile(cloud, preset):
    """A prepared cloud, every other point as a tile's candidates and every 7th of those as
    its sample."""
    scan = prepare(cloud, preset_config(preset)).scan
    index = np.arange(0, len(cloud), 2)
    return scan, index, np.arange(0, len(index), 7)


@pytest.mark.parametrize("distances, settings", [(sor_distances, classic.SorConfig),
                                                 (dsor_distances, classic.DsorConfig)])
def test_statistic_fits_gather_the_samples_bounded_distances(tunnel, distances, settings):
    """A map's SOR / DSOR fit: each tile gives the mean distances of its sampled points, each
    search bounded by max_distance_m or by the tile's halo, whichever is nearer."""
    scan, index, sample = _tile(tunnel, "sor")
    fit = classic._statistic_fit(distances)
    for max_distance_m, halo_m, bound_m in ((None, 0.2, 0.2), (0.1, 5.0, 0.1)):
        cfg = settings(k=6, max_distance_m=max_distance_m)
        part = fit.gather(scan, index, sample, cfg, halo_m)
        expected = distances(scan.positions[index], k=6, max_distance_m=bound_m, queries=sample)
        np.testing.assert_array_equal(part, expected)
        assert not np.array_equal(part, distances(scan.positions[index], k=6, queries=sample))


# name -> (the stage's fit of a statistic's moments, built when called; its options)
MOMENT_FITS = {
    "sor": lambda: (classic._statistic_fit(sor_distances), classic.SorConfig()),
    "dsor": lambda: (classic._statistic_fit(dsor_distances), classic.DsorConfig()),
    "doscor": lambda: (doscor.STAGE.fit, doscor.DoscorConfig()),
}


@pytest.mark.parametrize("name", list(MOMENT_FITS))
def test_moment_fits_pool_every_tiles_finite_values(name):
    """mu and sigma (ddof 1) of the finite values of all tiles; fewer than two fix nothing."""
    fit, cfg = MOMENT_FITS[name]()
    combine = fit.combine
    assert combine([np.array([1.0, np.inf]), np.array([3.0])], cfg) == {
        "mean_m": 2.0, "std_m": pytest.approx(np.sqrt(2.0))}
    assert combine([np.array([1.0, 2.0]), np.array([6.0])], cfg) == {
        "mean_m": 3.0, "std_m": pytest.approx(np.sqrt(7.0))}
    assert combine([np.array([1.0, np.inf])], cfg) == {}
    assert combine([], cfg) == {}


def test_doscor_fit_gathers_the_samples_ball_statistic(tunnel):
    scan, index, sample = _tile(tunnel, "paper")
    ball = {"radius_m": 0.2, "radius_per_m": 0.02, "min_neighbors": 3, "max_neighbors": 10}
    part = doscor.STAGE.fit.gather(scan, index, sample, doscor.DoscorConfig(**ball), 1.0)
    expected = doscor_distances(scan.positions[index], scan.ranges_m[index], queries=sample,
                                **ball)
    np.testing.assert_array_equal(part, expected)
    assert np.isfinite(part).any()


def test_intensity_gate_fit_is_the_quantile_of_every_tiles_sample(tunnel):
    scan, index, sample = _tile(tunnel, "lior")
    cfg = classic.LiorConfig(intensity_quantile=0.3)
    part = classic.LIOR.fit.gather(scan, index, sample, cfg, 1.0)
    np.testing.assert_array_equal(part, scan.intensity[index][sample])
    combine = classic.LIOR.fit.combine
    assert combine([np.array([4.0, 1.0]), np.array([3.0, 2.0, 5.0])], cfg) == {
        "intensity_threshold": pytest.approx(2.2)}
    assert combine([], cfg) == combine([np.zeros(0)], cfg) == {"intensity_threshold": None}


def test_azimuth_ratio_fit_is_the_median_of_every_tiles_ratios(tunnel):
    """Ratios come from neighbours within the halo only; no ratio at all: 0.2 deg."""
    scan, index, sample = _tile(tunnel, "dror")
    part = classic.DROR.fit.gather(scan, index, sample, classic.DrorConfig(), 0.1)
    positions, ranges_xy = scan.positions[index], scan.ranges_xy_m[index]
    np.testing.assert_array_equal(part, azimuth_ratios(positions, ranges_xy, sample,
                                                       max_distance_m=0.1))
    assert len(part) < len(azimuth_ratios(positions, ranges_xy, sample))
    combine = classic.DROR.fit.combine
    cfg = classic.DrorConfig()
    assert combine([np.deg2rad([0.1, 0.4]), np.deg2rad([0.3])], cfg) == {
        "azimuth_resolution_deg": pytest.approx(0.3)}
    assert combine([], cfg) == combine([np.zeros(0)], cfg) == {"azimuth_resolution_deg": 0.2}


def test_lidror_fit_gathers_and_combines_the_gate_and_the_ratios(tunnel):
    scan, index, sample = _tile(tunnel, "lidror")
    fit = classic._both(classic._GATE, classic._RATIOS)
    cfg = classic.LidrorConfig(intensity_quantile=0.3)
    gate, ratios = fit.gather(scan, index, sample, cfg, 0.1)
    np.testing.assert_array_equal(gate, classic._GATE.gather(scan, index, sample, cfg, 0.1))
    np.testing.assert_array_equal(ratios, classic._RATIOS.gather(scan, index, sample, cfg, 0.1))
    parts = [(np.array([1.0, 2.0]), np.deg2rad([0.1])),
             (np.array([3.0, 4.0, 5.0]), np.deg2rad([0.3, 0.4]))]
    assert fit.combine(parts, cfg) == {"intensity_threshold": pytest.approx(2.2),
                                       "azimuth_resolution_deg": pytest.approx(0.3)}


def test_a_band_reaches_to_r_min_in_the_close_band_only():
    assert Reach(50.0, 0.01, r_min_m=8.0).band_range_m("close") == 8.0
    assert Reach(50.0, 0.01, r_min_m=8.0).band_range_m("long") == 50.0
    assert Reach(50.0, 0.01, r_min_m=8.0).band_range_m("all") == 50.0
    assert Reach(5.0, 0.01, r_min_m=8.0).band_range_m("close") == 5.0
    assert Reach(50.0, 0.01).band_range_m("close") == 50.0


def test_dror_reach_is_its_search_radius_at_the_farthest_range():
    """max(beta alpha r_max, SR_min), alpha the configured resolution or else the beam
    spacing."""
    reach = Reach(50.0, 0.01)
    assert classic.DROR.reach(classic.DrorConfig(), reach) == pytest.approx(3 * 0.01 * 50)
    assert classic.LIDROR.reach(classic.LidrorConfig(radius_multiplier=2.0,
                                                     azimuth_resolution_deg=0.1), reach) == \
        pytest.approx(2 * np.deg2rad(0.1) * 50)
    assert classic.DROR.reach(classic.DrorConfig(min_search_radius_m=2.0), reach) == 2.0


# --- the declarations are checked ------------------------------------------------------------

class _Probe(Section):
    SECTION = "probe"


class _Unnamed(Section):
    pass


def _keep_all(scan, index, cfg, earlier):
    return StageOutput.keep_all(len(index), "probe")


def test_a_stage_needs_known_inputs_and_a_section_name():
    assert Stage(99, "Probe", _Probe, _keep_all, needs=frozenset(NEEDS)).name == "probe"
    with pytest.raises(ValueError, match=re.escape("_Probe: unknown needs {'lidar_time'}")):
        Stage(99, "Probe", _Probe, _keep_all, needs=frozenset({"lidar_time", "origin"}))
    with pytest.raises(ValueError, match="_Unnamed: .* or no SECTION name"):
        Stage(99, "Unnamed", _Unnamed, _keep_all)


def test_the_registry_check_rejects_a_repeated_code_or_name(monkeypatch):
    stages_module._check_codes()
    repeated_code = Stage(REGISTRY[1].code, "Probe", _Probe, _keep_all)
    repeated_name = dataclasses.replace(REGISTRY[0], code=99)
    for extra in (repeated_code, repeated_name):
        registry = (*REGISTRY, extra)
        monkeypatch.setattr(stages_module, "REGISTRY", registry)
        monkeypatch.setattr(stages_module, "BY_NAME", {s.name: s for s in registry})
        with pytest.raises(ValueError, match="stage codes or names repeat"):
            stages_module._check_codes()
