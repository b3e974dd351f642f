"""Pipeline invariants: partition, field preservation, determinism, presets against Open3D."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import smokeclean
from smokeclean._open3d import open3d
from smokeclean.cloud import Cloud
from smokeclean.config import PRESETS
from smokeclean.errors import EmptyCloudError, InputError, MissingFieldError
from smokeclean.stages import BEYOND_R_MAX, STAGE_NAMES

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
    assert details.lowest_mode_upper is not None and details.threshold > 0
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
