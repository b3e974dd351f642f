"""Pipeline invariants: partition, field preservation, determinism, presets against Open3D."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import smokeclean
from smokeclean import pipeline
from smokeclean._open3d import open3d
from smokeclean.cloud import Cloud
from smokeclean.config import PRESETS, resolve
from smokeclean.errors import ConfigError, EmptyCloudError, InputError, MissingFieldError
from smokeclean.pipeline import adaptive_r_min, prepare, run, run_prepared
from smokeclean.stages import BEYOND_R_MAX, BY_NAME, KEPT, STAGE_NAMES
from smokeclean.stages.range_split import RangeConfig, split_ranges

from conftest import LOWEST_MODE, box_tunnel_scan


def _rows(cloud: Cloud) -> np.ndarray:
    """Each point's bytes over every field, as sortable rows (a multiset fingerprint)."""
    columns = [np.ascontiguousarray(v).reshape(len(cloud), -1).view(np.uint8)
               .reshape(len(cloud), -1) for v in cloud.fields.values()]
    rows = np.hstack(columns)
    return rows[np.lexsort(rows.T[::-1])]


def assert_partition(original: Cloud, clean: Cloud, smoke: Cloud) -> None:
    assert len(clean) + len(smoke) == len(original)
    for part in (clean, smoke):
        assert part.field_names == original.field_names
        for name, values in part.fields.items():
            assert values.dtype == original.fields[name].dtype
    merged = Cloud({n: np.concatenate([clean.fields[n], smoke.fields[n]])
                    for n in original.field_names})
    assert np.array_equal(_rows(merged), _rows(original))


@pytest.mark.parametrize("preset", list(PRESETS))
def test_every_preset_partitions_the_input_and_keeps_every_field(tunnel, preset):
    result = smokeclean.clean(tunnel, preset=preset)
    assert result.smoke_mask.dtype == bool and result.smoke_mask.shape == (len(tunnel),)
    assert_partition(tunnel, result.clean, result.smoke)
    # both sides come from the same mask, in input order
    for name, values in tunnel.fields.items():
        assert np.array_equal(result.clean.fields[name], values[~result.smoke_mask])
        assert np.array_equal(result.smoke.fields[name], values[result.smoke_mask])


@pytest.mark.parametrize("preset", ["default", "paper", "lidror"])
def test_runs_are_deterministic(tunnel, preset):
    first = smokeclean.clean(tunnel, preset=preset)
    second = smokeclean.clean(box_tunnel_scan(), preset=preset)
    assert np.array_equal(first.stage, second.stage)


def test_input_is_not_modified(tunnel):
    before = {k: v.copy() for k, v in tunnel.fields.items()}
    smokeclean.clean(tunnel, preset="paper")
    assert all(np.array_equal(before[k], tunnel.fields[k]) for k in before)


def test_stage_record_names_the_stage_that_removed_each_point(tunnel):
    result = smokeclean.clean(tunnel, preset="paper")
    removed = result.removed_by()
    assert sum(removed.values()) == result.smoke_mask.sum()
    for name, count in removed.items():
        if count:
            assert result.report(name).removed == count
            assert (result.stage == result.report(name).code).sum() == count
    assert set(np.unique(result.stage)) <= set(STAGE_NAMES)


def test_default_removes_diffuse_weak_returns_and_keeps_the_walls():
    # Aerosol returns are weak and, for their range, sparse: 300 in a 1.5 m ball at 3 m.
    cloud = box_tunnel_scan(smoke_radius_m=1.5, smoke_points=300)
    result = smokeclean.clean(cloud, preset="default")
    smoke = cloud.fields["label"] == 1
    assert result.smoke_mask[smoke].mean() > 0.9
    assert result.smoke_mask[~smoke].mean() < 0.005


def test_range_split_bands_and_rss_range(tunnel):
    result = smokeclean.clean(tunnel, preset="paper")
    assert result.r_max_m == pytest.approx(31.44)
    split = result.report("range_split").details
    assert split["close_points"] <= 30000
    assert 2.0 <= result.r_min_m <= 10.0
    faster = smokeclean.clean(tunnel, preset="paper", range_velocity_mps=3.0)
    assert faster.r_max_m > result.r_max_m


def test_points_beyond_r_max_pass_through_unless_asked(tunnel):
    kept = smokeclean.clean(tunnel, preset="default", range_max_range_m=10.0)
    ranges = np.linalg.norm(tunnel.positions, axis=1)
    assert not kept.smoke_mask[ranges > 10.0].any()
    dropped = smokeclean.clean(tunnel, preset="default", range_max_range_m=10.0,
                               range_beyond_max_range="remove")
    assert (dropped.stage[ranges > 10.0] == BEYOND_R_MAX).all()


def test_no_return_points_pass_through(tunnel):
    positions = tunnel.positions.astype(np.float32)
    positions[:100] = np.nan
    positions[100:200] = 0.0
    cloud = Cloud({**tunnel.fields, **{a: positions[:, i] for i, a in enumerate("xyz")}})
    result = smokeclean.clean(cloud)
    assert result.no_return_points == 200
    assert not result.smoke_mask[:200].any()
    assert_partition(cloud, result.clean, result.smoke)


@pytest.mark.parametrize("intensity", ["constant", "zeros"])
def test_degenerate_intensity_is_reported_not_fatal(tunnel, intensity):
    n = len(tunnel)
    values = {"constant": np.full(n, 17.0, np.float32), "zeros": np.zeros(n, np.float32)}
    cloud = tunnel.with_field("intensity", values[intensity])
    result = smokeclean.clean(cloud, preset="paper")
    stage = result.report("intensity")
    assert stage.details.threshold is None and stage.details.branch == "no fit"
    assert stage.removed == 0 and stage.points_in > 0
    assert any(w.startswith("intensity:") for w in result.warnings)


def test_a_stage_with_an_empty_band_says_so(tunnel):
    few = tunnel.select(np.linalg.norm(tunnel.positions, axis=1) > 12)
    result = smokeclean.clean(few, preset="paper", range_min_range_m=0.5)
    stage = result.report("intensity")
    assert stage.points_in == 0 and stage.details is None
    assert any("intensity: no points left in the close band" in w for w in result.warnings)


def test_intensity_min_points_guard(tunnel):
    # a close band of 40 points is below intensity.min_points (50): no fit, a warning
    close = np.argsort(np.linalg.norm(tunnel.positions, axis=1))
    cloud = tunnel.select(np.isin(np.arange(len(tunnel)), close[:40]) |
                          (np.linalg.norm(tunnel.positions, axis=1) > 12))
    result = smokeclean.clean(cloud, preset="paper", range_min_range_m=4.0)
    stage = result.report("intensity")
    assert stage.points_in == 40 and stage.removed == 0
    assert "min_points" in stage.skipped
    lowered = smokeclean.clean(cloud, preset="paper", range_min_range_m=4.0,
                               intensity_min_points=10)
    assert lowered.report("intensity").skipped is None


def test_missing_intensity_is_a_clear_error_for_intensity_presets(tunnel):
    cloud = Cloud({k: v for k, v in tunnel.fields.items() if k != "intensity"})
    with pytest.raises(MissingFieldError, match="intensity"):
        smokeclean.clean(cloud, preset="default")
    assert len(smokeclean.clean(cloud, preset="ror").stage) == len(cloud)  # geometry only: fine


def test_nan_intensity_on_a_valid_point_is_an_error(tunnel):
    values = tunnel.fields["intensity"].copy()
    values[5] = np.nan
    with pytest.raises(InputError, match="NaN"):
        smokeclean.clean(tunnel.with_field("intensity", values))


def test_empty_and_all_invalid_clouds_are_errors():
    with pytest.raises(EmptyCloudError):
        smokeclean.clean(Cloud.from_arrays(np.zeros((0, 3), np.float32)))
    with pytest.raises(EmptyCloudError, match="no-return"):
        smokeclean.clean(Cloud.from_arrays(np.full((10, 3), np.nan, np.float32),
                                           intensity=np.ones(10)))


def test_stage_that_would_remove_everything_passes_through():
    rng = np.random.default_rng(0)
    sparse = Cloud.from_arrays(rng.uniform(-20, 20, (300, 3)), intensity=rng.uniform(0, 50, 300))
    result = smokeclean.clean(sparse, preset="ror")
    assert not result.smoke_mask.any()
    assert any("would remove all" in w for w in result.warnings)


# --- agreement with Open3D ----------------------------------------------------------------------

def _o3d_cloud(cloud: Cloud):
    o3d = open3d()
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.positions))


def test_ror_preset_agrees_with_open3d_remove_radius_outlier(tunnel):
    # Same semantics: keep a point with at least nb_points OTHER points within the radius.
    _, kept = _o3d_cloud(tunnel).remove_radius_outlier(nb_points=6, radius=0.15)
    expected = np.ones(len(tunnel), dtype=bool)
    expected[kept] = False
    result = smokeclean.clean(tunnel, preset="ror")
    assert result.smoke_mask.sum() > 100
    assert np.array_equal(result.smoke_mask, expected)


def test_sor_preset_agrees_with_open3d_remove_statistical_outlier(tunnel):
    # Open3D counts the point itself among its nb_neighbors; so does the sor preset's k.
    _, kept = _o3d_cloud(tunnel).remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)
    expected = np.ones(len(tunnel), dtype=bool)
    expected[kept] = False
    result = smokeclean.clean(tunnel, preset="sor")
    assert result.smoke_mask.sum() > 100
    disagree = (result.smoke_mask != expected).sum()
    assert disagree <= 2  # float32 sums in Open3D vs float64 here, at the threshold only


def test_lowest_mode_model_without_an_aerosol_mode_falls_back_to_the_papers_fit():
    cloud = box_tunnel_scan(smoke_points=0)
    result = smokeclean.clean(cloud, preset="paper", config=LOWEST_MODE)
    assert any("no separate low-intensity mode" in note for note in result.notes)
    details = result.report("intensity").details
    assert details.threshold is not None and details.branch == "whole-band fit"
    assert result.smoke_mask.mean() < 0.005  # dark wall points are dense: kept


def test_truncated_fit_of_the_aerosol_mode_reaches_past_the_valley():
    cloud = box_tunnel_scan(smoke_radius_m=1.5, smoke_points=300)
    result = smokeclean.clean(cloud, preset="paper", config=LOWEST_MODE)
    details = result.report("intensity").details
    assert details.mode_edge is not None and details.threshold > 0
    assert details.branch == "aerosol mode"
    assert details.fit.scale == pytest.approx(2.0, rel=0.35)  # the smoke's Weibull(2, 2)


OUTDOOR = [Path(__file__).resolve().parents[1] / "data" / "vlp32c_road_snow.pcd",
           Path(__file__).resolve().parents[2] / "shared" / "data" / "real-snow" /
           "wads_seq13_039707.pcd"]


@pytest.mark.parametrize("path", OUTDOOR, ids=["simulated road", "real snow frame"])
def test_classic_presets_agree_with_open3d_over_the_whole_outdoor_cloud(path):
    if not path.exists():
        pytest.skip(f"{path} is not here")
    cloud = smokeclean.load(path)
    ranges = np.linalg.norm(cloud.positions, axis=1)
    assert (ranges > 31.44).sum() > 1000  # points beyond the default r_max are inspected too
    _, kept = _o3d_cloud(cloud).remove_radius_outlier(nb_points=6, radius=0.15)
    expected = np.ones(len(cloud), dtype=bool)
    expected[kept] = False
    assert np.array_equal(smokeclean.clean(cloud, preset="ror").smoke_mask, expected)
    _, kept = _o3d_cloud(cloud).remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)
    expected = np.ones(len(cloud), dtype=bool)
    expected[kept] = False
    assert (smokeclean.clean(cloud, preset="sor").smoke_mask != expected).sum() <= 5


# --- the range split, the report of every stage, origins, timing ---------------------------------

def _config(preset: str = "paper", **overrides):
    return resolve(preset, None, overrides)[1]


def test_split_ranges_bands_at_fixed_ranges_include_both_bounds_and_skip_no_returns():
    """r_min = 3 and r_max = 10: close is r < 3, long is 3 <= r <= 10, beyond is r > 10; the
    two invalid points (ranges 0 and 20) are in no band and not beyond."""
    ranges = np.array([1.0, 3.0, 5.0, 10.0, 10.5, 0.0, 20.0])
    valid = np.array([True, True, True, True, True, False, False])
    split = split_ranges(ranges, valid, RangeConfig(max_range_m=10.0, min_range_m=3.0))
    np.testing.assert_array_equal(split.bands["close"], [1, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(split.bands["long"], [0, 1, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(split.bands["all"], [1, 1, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(split.beyond, [0, 0, 0, 0, 1, 0, 0])
    assert split.details() == {"r_max_m": 10.0, "d_lon_m": pytest.approx(31.44, abs=0.01),
                               "r_min_m": 3.0, "close_points": 1, "long_points": 3,
                               "beyond_r_max_points": 1}


def test_split_ranges_options_reach_the_bands():
    """Ranges 1..20 m: at most 5 close points puts r_min at the 6th range (6 m) when the bounds
    allow it, at the upper bound (4 m) when not; r_max is d_lon = 31.44 m clamped to its bounds;
    without a split one band holds every point up to r_max, without r_max every point."""
    ranges = np.arange(1.0, 21.0)
    valid = np.ones(20, dtype=bool)
    adaptive = split_ranges(ranges, valid, RangeConfig(close_max_points=5))
    assert adaptive.r_min_m == 6.0 and adaptive.bands["close"].sum() == 5
    assert adaptive.r_max_m == pytest.approx(31.44, abs=0.01)
    bounded = split_ranges(ranges, valid, RangeConfig(close_max_points=5,
                                                      min_range_bounds_m=[1.0, 4.0],
                                                      max_range_bounds_m=[10.0, 15.0]))
    assert bounded.r_min_m == 4.0 and bounded.r_max_m == 15.0
    assert bounded.details()["long_points"] == 12 and bounded.beyond.sum() == 5
    one_band = split_ranges(ranges, valid, RangeConfig(split=False, max_range_m=12.0))
    assert one_band.r_min_m is None and one_band.r_max_m == 12.0
    for band in ("close", "long", "all"):
        np.testing.assert_array_equal(one_band.bands[band], ranges <= 12.0)
    assert one_band.details() == {"r_max_m": 12.0, "d_lon_m": pytest.approx(31.44, abs=0.01),
                                  "r_min_m": None, "close_points": None, "long_points": None,
                                  "beyond_r_max_points": 8}
    everything = split_ranges(ranges, valid, RangeConfig(apply_max_range=False, min_range_m=5.0))
    assert everything.r_max_m is None and not everything.beyond.any()
    assert everything.bands["long"].sum() == 16


def test_equal_range_bounds_fix_the_range_and_reversed_bounds_are_rejected(tunnel):
    result = smokeclean.clean(tunnel, preset="paper", range_max_range_bounds_m=[20.0, 20.0],
                              range_min_range_bounds_m=[3.0, 3.0])
    assert result.r_max_m == 20.0 and result.r_min_m == 3.0
    for option in ("range_max_range_bounds_m", "range_min_range_bounds_m"):
        with pytest.raises(ConfigError, match="increasing"):
            smokeclean.clean(tunnel, preset="paper", **{option: [20.0, 3.0]})


def test_adaptive_r_min_is_the_r_min_a_run_chooses(tunnel):
    """The close band may hold 2000 points: r_min is the 2001st smallest valid range."""
    positions = tunnel.positions.astype(np.float32)
    positions[:50] = np.nan
    positions[50:100] = 0.0
    cloud = Cloud({**tunnel.fields, **{a: positions[:, i] for i, a in enumerate("xyz")}})
    config = _config(range_close_max_points=2000)
    ranges = np.linalg.norm(positions[100:].astype(np.float64), axis=1)
    expected = np.sort(ranges)[2000]
    assert 2.0 < expected < 10.0
    assert adaptive_r_min(cloud, config) == pytest.approx(expected, rel=1e-12)
    assert adaptive_r_min(cloud, config) == pytest.approx(run(cloud, config).r_min_m, rel=1e-12)
    assert adaptive_r_min(cloud, _config(range_split=False)) is None


def test_range_split_report_counts_the_points_beyond_r_max_it_removed(tunnel):
    positions = tunnel.positions.astype(np.float32)
    positions[:30] = np.nan
    cloud = Cloud({**tunnel.fields, **{a: positions[:, i] for i, a in enumerate("xyz")}})
    ranges = np.linalg.norm(cloud.positions, axis=1)
    beyond = ranges > 10.0  # False at NaN
    for choice, removed in (("keep", 0), ("remove", int(beyond.sum()))):
        result = smokeclean.clean(cloud, preset="paper", range_max_range_m=10.0,
                                  range_min_range_m=4.0, range_beyond_max_range=choice)
        split = result.report("range_split")
        assert (split.name, split.code, split.band) == ("range_split", BEYOND_R_MAX, "all")
        assert split.points_in == len(cloud) - 30 and split.removed == removed
        assert split.details == {"r_max_m": 10.0, "d_lon_m": pytest.approx(31.44, abs=0.01),
                                 "r_min_m": 4.0, "close_points": int((ranges < 4.0).sum()),
                                 "long_points": int(((ranges >= 4.0) & ~beyond).sum()),
                                 "beyond_r_max_points": int(beyond.sum())}
        np.testing.assert_array_equal(result.stage == BEYOND_R_MAX, beyond & (choice == "remove"))


def test_each_stage_sees_the_points_of_its_band_that_earlier_stages_kept(tunnel):
    result = smokeclean.clean(tunnel, preset="paper")
    ran = result.stages[1:]
    assert [(r.name, r.band) for r in ran] == [("intensity", "close"), ("doscor", "close"),
                                               ("sg", "all"), ("ror2d", "long")]
    for i, report in enumerate(ran):
        assert report.skipped is None and report.removed > 0
        not_earlier = np.isin(result.stage, [KEPT] + [r.code for r in ran[i:]])
        np.testing.assert_array_equal(
            report.candidates, np.flatnonzero(result.split.bands[report.band] & not_earlier))
        assert report.points_in == len(report.candidates)
        assert report.removed == (result.stage[report.candidates] == report.code).sum()


def test_a_later_stage_reads_the_details_of_the_stage_it_declares(tunnel):
    """sg.dark_only needs the intensity stage's I_th: it gets it, and removes only points
    darker than it."""
    result = smokeclean.clean(tunnel, preset="paper", sg_dark_only=True)
    threshold = result.report("intensity").details.threshold
    sg = result.report("sg")
    assert threshold is not None and sg.skipped is None and sg.removed > 0
    removed = result.stage == sg.code
    assert (tunnel.fields["intensity"][removed] < threshold).all()


def test_stages_skipped_for_an_empty_band_report_nothing_done(tunnel):
    few = tunnel.select(np.linalg.norm(tunnel.positions, axis=1) > 12)
    result = smokeclean.clean(few, preset="paper", range_min_range_m=0.5)
    for name, code in (("intensity", 2), ("doscor", 5)):
        report = result.report(name)
        assert (report.code, report.band, report.points_in, report.removed) == \
            (code, "close", 0, 0)
        assert report.milliseconds == 0.0 and report.details is None
        assert report.candidates.dtype == np.int64 and len(report.candidates) == 0
        assert report.skipped == "no points left in the close band"
    assert result.warnings == [f"{n}: no points left in the close band"
                               for n in ("intensity", "doscor")]


# intensity, lior, doscor, sor, sg, ror2d: what each needs beyond the positions
_NEEDS = {"intensity": {"intensity", "origin"}, "lior": {"intensity"}, "doscor": {"origin"},
          "sor": set(), "sg": {"origin", "scan_lines"}, "ror2d": set()}


@pytest.mark.parametrize("kind, have", [("sensor", {"intensity", "origin", "scan_lines"}),
                                        ("unknown", {"intensity"}),
                                        ("array", {"intensity", "origin"})],
                         ids=["sensor", "unknown", "array"])
def test_origins_decide_which_stages_can_run(tunnel, kind, have):
    origins = np.zeros((len(tunnel), 3)) if kind == "array" else kind
    config = _config(lior_enabled=True, sor_enabled=True)
    result = run(tunnel, config, origins=origins)
    assert [r.name for r in result.stages[1:]] == list(_NEEDS)
    not_run = [name for name, needs in _NEEDS.items() if needs - have]
    assert [w.split(":")[0] for w in result.warnings if "not run" in w] == not_run
    for name in not_run:
        report = result.report(name)
        missing = sorted(_NEEDS[name] - have)
        assert report.skipped.startswith("not run: needs ")
        assert all(need in report.skipped for need in missing)
        assert (report.removed, report.milliseconds, report.details) == (0, 0.0, None)
        assert report.code == BY_NAME[name].code
        assert report.band == ("all" if kind == "unknown" else getattr(config, name).band)
        assert report.points_in == len(report.candidates) > 0
        assert not (result.stage == report.code).any()
    if kind == "unknown":  # no ranges to split by: one band of every point, no r_min or r_max
        assert {r.band for r in result.stages} == {"all"}
        assert result.r_min_m is None and result.r_max_m is None
        assert result.report("lior").points_in == len(tunnel)
        for band in ("close", "long", "all"):
            assert result.split.bands[band].all()
        assert result.split.beyond.shape == (len(tunnel),) and not result.split.beyond.any()
        assert np.isnan(result.report("range_split").details["d_lon_m"])
    else:
        assert result.r_min_m is not None and result.report("intensity").band == "close"


def test_unknown_origins_remove_nothing_beyond_a_range():
    rng = np.random.default_rng(1)
    cloud = Cloud.from_arrays(rng.uniform(-30, 30, (400, 3)), intensity=rng.uniform(0, 50, 400))
    result = run(cloud, _config("ror", range_max_range_m=10.0, range_beyond_max_range="remove"),
                 origins="unknown")
    assert not (result.stage == BEYOND_R_MAX).any()
    assert result.report("range_split").details["beyond_r_max_points"] == 0


def test_ranges_are_measured_from_the_given_origins(tunnel):
    offset = np.array([4.0, -2.0, 1.0])
    moved = Cloud.from_arrays(tunnel.positions + offset, intensity=tunnel.fields["intensity"])
    config = _config(range_min_range_m=4.0, range_max_range_m=15.0)
    result = run(moved, config, origins=np.tile(offset, (len(moved), 1)).tolist())
    ranges = np.linalg.norm(moved.positions - offset, axis=1)
    assert result.report("range_split").details["beyond_r_max_points"] == (ranges > 15).sum()
    np.testing.assert_array_equal(result.split.bands["close"], ranges < 4.0)
    np.testing.assert_array_equal(result.split.bands["long"], (ranges >= 4.0) & (ranges <= 15))
    with pytest.raises(InputError, match="shape"):
        run(moved, config, origins=np.zeros((len(moved) - 1, 3)))
    with pytest.raises(ValueError, match="origins"):
        run(moved, config, origins="trajectory")


def test_guard_all_off_lets_a_stage_remove_every_point():
    rng = np.random.default_rng(0)
    sparse = Cloud.from_arrays(rng.uniform(-20, 20, (300, 3)), intensity=rng.uniform(0, 50, 300))
    config = _config("ror")
    unguarded = run(sparse, config, guard_all=False)
    assert (unguarded.stage == BY_NAME["ror"].code).all() and unguarded.warnings == []
    assert unguarded.report("ror").removed == 300
    for guarded in (run(sparse, config), run_prepared(prepare(sparse, config))):
        assert not guarded.smoke_mask.any() and guarded.report("ror").removed == 0
        assert guarded.warnings == ["ror: would remove all 300 points of the all band; passed "
                                    "through (try a larger radius or fewer neighbours)"]


def test_run_prepared_runs_the_given_stages_on_the_points_the_given_codes_keep(tunnel):
    prepared = prepare(tunnel, _config())
    codes = np.zeros(len(tunnel), np.uint8)
    codes[::3] = BY_NAME["sor"].code
    before = codes.copy()
    result = run_prepared(prepared, stages=[BY_NAME["ror2d"]], codes=codes)
    np.testing.assert_array_equal(codes, before)
    assert [r.name for r in result.stages] == ["range_split", "ror2d"]
    assert (result.stage[::3] == BY_NAME["sor"].code).all()
    ror2d = result.report("ror2d")
    assert ror2d.removed > 0 and not np.isin(ror2d.candidates, np.arange(0, len(tunnel), 3)).any()
    np.testing.assert_array_equal(
        ror2d.candidates, np.flatnonzero(result.split.bands["long"] & (before == KEPT)))
    assert result.milliseconds >= ror2d.milliseconds >= 0


class _Clock:
    """A perf_counter that advances one second at every reading."""

    def __init__(self):
        self.readings: list[float] = []

    def perf_counter(self) -> float:
        self.readings.append(100.0 + len(self.readings))
        return self.readings[-1]


def test_milliseconds_cover_the_whole_run_and_each_stage(tunnel, monkeypatch):
    """With a clock ticking one second per reading and preparing the input taking one tick: the
    range split's time runs from the start to after the preparation (2 s), each of the four
    stages reads the clock before and after (1 s), the run's time spans every reading (11 s)."""
    clock = _Clock()
    monkeypatch.setattr(pipeline, "time", clock)
    real_prepare = pipeline.prepare

    def slow_prepare(*args):
        clock.perf_counter()
        return real_prepare(*args)

    monkeypatch.setattr(pipeline, "prepare", slow_prepare)
    result = run(tunnel, _config())
    assert len(clock.readings) == 1 + 1 + 1 + 2 * 4 + 1
    assert result.milliseconds == 11_000.0
    assert [r.milliseconds for r in result.stages] == [2000.0] + [1000.0] * 4


def test_one_point_is_a_cloud_and_zero_points_an_empty_result_when_asked():
    one = smokeclean.clean(Cloud.from_arrays(np.array([[3.0, 1.0, 0.5]]), intensity=[5.0]),
                           preset="ror")
    assert one.stage.tolist() == [KEPT] and "would remove all 1 points" in one.warnings[0]
    empty = Cloud.from_arrays(np.zeros((0, 3), np.float32), intensity=np.zeros(0, np.float32))
    with pytest.raises(EmptyCloudError, match="0 points"):
        run(empty, _config())
    result = run(empty, _config(), empty_ok=True)
    assert result.stage.dtype == np.uint8 and result.stage.shape == (0,)
    assert len(result.clean) == len(result.smoke) == 0 and result.stages == []
    assert result.notes == [] and len(result.warnings) == 1 and result.no_return_points == 0
    assert result.r_min_m is None and result.r_max_m is None
    for mask in (*result.split.bands.values(), result.split.beyond):
        assert mask.dtype == bool and mask.shape == (0,)
    assert sorted(result.split.bands) == ["all", "close", "long"]
    details = result.split.details()
    assert np.isnan(details.pop("d_lon_m"))
    assert details == {"r_max_m": None, "r_min_m": None, "close_points": None,
                       "long_points": None, "beyond_r_max_points": 0}


def test_report_and_threshold_stage_of_a_run(tunnel):
    default = smokeclean.clean(tunnel)
    assert default.report("sor") is None and default.threshold_stage().name == "aerosol"
    assert smokeclean.clean(tunnel, preset="paper").threshold_stage().name == "intensity"
    assert smokeclean.clean(tunnel, preset="ror").threshold_stage() is None


@pytest.mark.parametrize("preset", ["default", "paper", "lidror"])
def test_preload_imports_what_the_run_imports(preset):
    """A fresh process that preloads a preset's stages imports no further scipy module while
    running them (run() preloads before its clock starts: its time is the stages', not the
    imports'); ``default`` imports neither scipy.signal nor scipy.optimize."""
    import subprocess
    import sys

    script = f"""
import sys
import smokeclean
from smokeclean.config import resolve
from smokeclean.pipeline import preload, run
config = resolve({preset!r})[1]
cloud = smokeclean.load({str(Path(__file__).resolve().parents[1] / "data" /
                             "vlp16_junction_dust.pcd")!r})
preload(config)
before = set(sys.modules)
run(cloud, config)
print(" ".join(sorted(m for m in set(sys.modules) - before if m.startswith("scipy"))))
print(" ".join(sorted(m for m in sys.modules if m in ("scipy.signal", "scipy.optimize"))))
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          check=True)
    late, heavy = (done.stdout.splitlines() + ["", ""])[:2]
    assert late == ""
    if preset == "default":
        assert heavy == ""


@pytest.mark.parametrize("per_point", [False, True])
def test_scan_view_spherical_coordinates_around_the_origins(per_point):
    """The view's range, inclination and (computed on first use) azimuth are those of
    ``spherical`` around each point's origin, to the last bit."""
    from smokeclean.filters.range import spherical

    rng = np.random.default_rng(3)
    positions = rng.normal(0, 5, (500, 3))
    origins = rng.normal(0, 1, (500, 3)) if per_point else "sensor"
    cloud = Cloud.from_arrays(positions, intensity=rng.uniform(0, 100, 500))
    scan = prepare(cloud, resolve("default")[1], origins).scan
    expected = spherical(positions - origins if per_point else positions)
    assert "azimuth_rad" not in vars(scan)
    for got, want in zip((scan.ranges_m, scan.inclination_rad, scan.azimuth_rad), expected):
        np.testing.assert_array_equal(got, want)
