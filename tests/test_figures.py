"""Charts: intensity figures (bins on whole levels, log count axes, the low end, sample sizes,
one row per intensity scale in a session) and the APF figure (both curves readable, units)."""

from __future__ import annotations

import numpy as np
import pytest

from smokeclean.config import resolve
from smokeclean.filters.intensity_modes import quantisation_step
from smokeclean.outputs.weibull_figure import (
    MAX_BINS,
    SCALE_LABELS,
    IntensityPlot,
    intensity_figure,
    level_edges,
    mode_edge_of,
    scan_plot,
    write_weibull_figure,
)
from smokeclean.pipeline import run

from conftest import box_tunnel_scan

# --- bins -------------------------------------------------------------------------------------

@pytest.mark.parametrize("q", [1.0, 256.0, 1.0 / 255.0])
def test_bins_hold_whole_levels_on_any_quantised_scale(q):
    rng = np.random.default_rng(0)
    levels = np.r_[rng.integers(0, 6, 3000), rng.integers(10, 90, 20000)]
    x = levels * q + rng.normal(0, 0.01 * q, len(levels))  # float noise on integer counts
    grid = quantisation_step(x)
    assert grid is not None and grid[0] == pytest.approx(q, rel=1e-3)
    edges = level_edges(x.min(), np.percentile(x, 99.5), grid)
    steps = (edges - grid[1]) / grid[0]
    assert np.allclose(steps - np.floor(steps), 0.5, atol=1e-6)  # halfway between levels
    counts, _ = np.histogram(x, edges)
    per_level = np.bincount(levels, minlength=int(steps[-1] + 1))
    first = int(steps[0] + 0.5)
    width = int(round(steps[1] - steps[0]))
    expected = [per_level[first + k * width:first + (k + 1) * width].sum()
                for k in range(len(counts))]
    assert counts.tolist() == expected  # no level split between two bins


def test_a_wide_level_range_groups_whole_levels():
    edges = level_edges(0.0, 65535.0, (1.0, 0.0))
    assert len(edges) - 1 <= MAX_BINS
    widths = np.diff(edges)
    assert np.all(widths == widths[0]) and widths[0] == int(widths[0]) > 1
    assert edges[0] == -0.5 and edges[-1] >= 65535.5


def test_continuous_values_get_even_bins():
    rng = np.random.default_rng(1)
    x = rng.weibull(1.5, 5000) * 30
    assert quantisation_step(x) is None
    edges = level_edges(x.min(), 80.0, None)
    assert len(edges) == MAX_BINS + 1 and np.allclose(np.diff(edges), np.diff(edges)[0])


# --- one scan's figure ------------------------------------------------------------------------

def _quantised_scan():
    cloud = box_tunnel_scan(beams=16, columns=512)
    return cloud.with_field("intensity", np.rint(cloud.column("intensity")).astype(np.float32))


def _bars(ax):
    return [(p.get_x(), p.get_x() + p.get_width()) for p in ax.patches if p.get_width() > 0]


def _vertical_lines(ax):
    return {round(float(line.get_xdata()[0]), 9): line.get_color() for line in ax.lines
            if len(line.get_xdata()) == 2 and line.get_xdata()[0] == line.get_xdata()[1]}


def _legend(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_scan_figure_on_quantised_intensities():
    # a slow robot: r_max = 10 m, so the stage sees the points within 10 m only
    result = run(_quantised_scan(), resolve("default", None, {"range.velocity_mps": 0.1})[1])
    plot = scan_plot(result)
    stage = result.threshold_stage()
    assert plot.population == len(stage.candidates) < plot.points == len(result.cloud)
    assert np.array_equal(plot.removed, result.stage[stage.candidates] == stage.code)
    assert plot.threshold == stage.details.threshold and plot.xlabel == SCALE_LABELS[False]
    figure = intensity_figure([plot])
    seen, low_end, whole = figure.axes
    for ax in (seen, low_end, whole):
        assert ax.get_yscale() == "log"
        for left, right in _bars(ax):  # every bar from level edge to level edge
            assert left - np.floor(left) == pytest.approx(0.5)
            assert right - np.floor(right) == pytest.approx(0.5)
        assert _vertical_lines(ax)[round(plot.threshold, 9)] == "red"
    assert low_end.get_xlim()[1] < 0.5 * seen.get_xlim()[1]  # the low end, zoomed
    assert all(right - left == pytest.approx(1.0) for left, right in _bars(low_end))
    assert f"seen: {plot.population:,} of {plot.points:,} points" in _legend(seen)
    removed = int(plot.removed.sum())
    assert f"removed by {stage.name}: {removed:,}" in _legend(seen)
    assert f"removed by any stage: {int(result.smoke_mask.sum()):,}" in _legend(whole)


def test_scan_figure_on_continuous_intensities():
    result = run(box_tunnel_scan(beams=16, columns=512), resolve("paper")[1])
    plot = scan_plot(result)
    assert plot.fit is not None and plot.label == "intensity stage"
    figure = intensity_figure([plot])
    seen = figure.axes[0]
    lefts = sorted({round(left, 9) for left, _ in _bars(seen)})
    assert np.allclose(np.diff(lefts), np.diff(lefts)[0])  # even bins
    assert seen.get_yscale() == "log"
    pdf = [line for line in seen.lines if len(line.get_xdata()) > 2]
    assert len(pdf) == 1 and np.nanmax(pdf[0].get_ydata()) > 1


def test_the_lowest_mode_edge_is_drawn_from_the_stage_details(tmp_path):
    class Details:
        mode_edge = 2.5

    class Older:
        lowest_mode_upper = 3.5

    assert mode_edge_of(Details()) == 2.5 and mode_edge_of(Older()) == 3.5
    assert mode_edge_of({"mode_edge": 1.5}) == 1.5 and mode_edge_of({}) is None
    assert mode_edge_of(None) is None
    rng = np.random.default_rng(2)
    values = np.r_[rng.integers(0, 3, 500), rng.integers(8, 60, 5000)].astype(np.float64)
    plot = IntensityPlot(values, values <= 1.5, len(values), len(values), threshold=1.5,
                         mode_edge=2.5)
    figure = intensity_figure([plot])
    assert len(figure.axes) == 2  # no whole-cloud panel without the whole cloud
    for ax in figure.axes:
        lines = _vertical_lines(ax)
        assert lines[1.5] == "red" and lines[2.5] == "tab:blue"


def test_a_range_compensated_run_is_drawn_on_its_scale(tmp_path):
    cloud = box_tunnel_scan(beams=16, columns=512)
    ranges = np.linalg.norm(cloud.positions, axis=1)
    photons = (cloud.column("intensity") * 400.0 / np.maximum(ranges, 0.5) ** 2)
    result = run(cloud.with_field("intensity", photons.astype(np.float32)),
                 resolve("default")[1])
    assert result.threshold_stage().details.range_compensated
    plot = scan_plot(result)
    assert plot.xlabel == SCALE_LABELS[True]
    seen = result.threshold_stage().candidates
    assert np.allclose(plot.values, photons[seen] * ranges[seen] ** 2, rtol=1e-5)
    path = write_weibull_figure(result, tmp_path / "scan.weibull.png", title="scan")
    assert path.stat().st_size > 10000


def test_no_intensity_field_gives_a_figure_that_says_so(tmp_path):
    from smokeclean import Cloud

    cloud = box_tunnel_scan(beams=8, columns=256)
    result = run(Cloud.from_arrays(cloud.positions), resolve("ror")[1])
    assert scan_plot(result) is None
    assert write_weibull_figure(result, tmp_path / "x.png").stat().st_size > 1000


# --- a session's figure: one row per intensity scale --------------------------------------------

def _report(values, removed, *, threshold, compensated, of, points=None, old=False, edge=None):
    sample = {"values": list(values), "removed": list(removed)}
    if not old:
        sample.update(of=of, range_compensated=compensated, stage="aerosol")
    details = {"threshold": threshold, "range_compensated": compensated}
    if edge is not None:
        details["mode_edge"] = edge
    return {"points": points or of, "I_th": threshold, "intensity_sample": sample,
            "stages": [{"name": "range_split"}, {"name": "aerosol", "details": details}]}


def test_session_figure_has_a_row_per_intensity_scale(tmp_path):
    from smokeclean.outputs.session_summary import session_plots, write_session_histogram

    rng = np.random.default_rng(3)
    counts = [rng.integers(0, 60, 256).astype(float) for _ in range(3)]
    photons = [rng.uniform(0, 9000, 256) for _ in range(2)]
    reports = [_report(v, v <= t, threshold=t, compensated=False, of=5000, points=6000, edge=e)
               for v, t, e in zip(counts, (3.5, 4.5, 5.5), (6.5, 7.5, None))]
    reports += [_report(v, v <= t, threshold=t, compensated=True, of=4000)
                for v, t in zip(photons, (2000.0, 3000.0))]
    # written before samples named their scale: raw I; its I_th (on I r^2) does not count
    reports.append(_report(counts[0], counts[0] < 3, threshold=2500.0, compensated=True,
                           of=5000, old=True))
    plots = session_plots(reports)
    assert [p.xlabel for p in plots] == [SCALE_LABELS[False], SCALE_LABELS[True]]
    on_i, on_ir2 = plots
    assert on_i.threshold == 4.5 and on_ir2.threshold == 2500.0
    assert on_i.mode_edge == 7.0 and on_ir2.mode_edge is None
    assert len(on_i.values) == 4 * 256 and on_i.population == 3 * 5000 + 256
    assert on_i.points == 3 * 6000 + 5000 and on_ir2.population == 8000
    assert "median of 3 scans, 3.5 to 5.5" in on_i.threshold_note
    figure = intensity_figure(plots)
    axes = figure.axes
    assert len(axes) == 4 and all(ax.get_yscale() == "log" for ax in axes)
    for row, plot in ((axes[:2], on_i), (axes[2:], on_ir2)):
        for ax in row:
            assert _vertical_lines(ax)[round(plot.threshold, 9)] == "red"
            assert ax.get_xlabel() == plot.xlabel
    assert "seen: a sample of 1,024 of 15,256 values (of 23,000 points)" in _legend(axes[0])
    path = write_session_histogram(tmp_path / "weibull.png", reports, "session")
    assert path.stat().st_size > 20000


def test_batch_samples_each_scan_on_the_scale_its_threshold_used(tmp_path):
    import json

    from click.testing import CliRunner

    import smokeclean
    from smokeclean.cli import cli
    from smokeclean.outputs.session_summary import SAMPLE_SIZE, session_plots

    scans = tmp_path / "mixed" / "scans"
    scans.mkdir(parents=True)
    for i in range(4):
        cloud = box_tunnel_scan(beams=16, columns=512, seed=i)
        if i >= 2:  # a photon signal: falls as r^-2
            ranges = np.linalg.norm(cloud.positions, axis=1)
            photons = cloud.column("intensity") * 400.0 / np.maximum(ranges, 0.5) ** 2
            cloud = cloud.with_field("intensity", photons.astype(np.float32))
        smokeclean.save(cloud, scans / f"{i:06d}.pcd")
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["batch", str(tmp_path / "mixed"), "-o", str(out), "-j",
                                      "1", "--rate", "10", "--set", "session.decide_once=false"],
                                catch_exceptions=False)  # each scan on the scale it chose
    assert result.exit_code == 0, result.output
    reports = [json.loads((out / "mixed" / "reports" / f"{i:06d}.report.json").read_text())
               for i in range(4)]
    for i, report in enumerate(reports):
        sample = report["intensity_sample"]
        assert sample["range_compensated"] == (i >= 2) and len(sample["values"]) == SAMPLE_SIZE
        assert sample["of"] == report["stages"][1]["points_in"]
        assert max(sample["values"]) > (1000 if i >= 2 else 0) and sample["stage"] == "aerosol"
    plots = session_plots(reports)
    assert [len(p.values) for p in plots] == [2 * SAMPLE_SIZE, 2 * SAMPLE_SIZE]
    assert plots[0].threshold < 20 < 100 < plots[1].threshold
    assert (out / "mixed" / "weibull.png").stat().st_size > 10000


# --- the APF figure -----------------------------------------------------------------------------

def _forces(raw_factor: float):
    from smokeclean.analysis.apf import ForceSeries

    t = np.arange(10) * 0.1
    reference = np.column_stack([-0.5 - t, -7.0 + 3 * t * t, 0.55 - 0.3 * t])
    clean = reference + 0.01
    raw = reference.copy()
    raw[:, 0] -= raw_factor * np.sin(7 * t) ** 2  # aerosol at a few decimetres: x only
    return ForceSeries("s", [f"{i}" for i in range(10)], t, "time (s)", raw, clean, reference,
                       [100] * 10, [90] * 10, [90] * 10)


def test_apf_axis_is_linear_unless_the_raw_force_would_flatten_the_cleaned_one():
    from smokeclean.analysis.apf_plot import axis_scale, linear_range

    calm, dusty = _forces(0.3), _forces(800.0)
    assert [axis_scale(calm, i) for i in range(3)] == [None, None, None]
    assert axis_scale(dusty, 1) is None and axis_scale(dusty, 2) is None
    assert axis_scale(dusty, 0) == linear_range(dusty, 0) == pytest.approx(
        2 * np.median(np.abs(np.r_[dusty.clean[:, 0], dusty.reference[:, 0]])))


@pytest.mark.parametrize("form, unit", [("inverse", "k·m⁻²"), ("khatib", "k·m⁻³"),
                                        ("linear", "k")])
def test_apf_figure_reads_both_curves_and_names_the_unit(form, unit):
    from smokeclean.analysis.apf_plot import force_figure

    series = _forces(800.0)
    figure = force_figure([series], "default", {"form": form, "radius_m": 2.5, "gain": 1.0})
    x_axis, y_axis, z_axis = figure.axes
    assert x_axis.get_yscale() == "symlog" and y_axis.get_yscale() == "linear"
    assert all(ax.get_ylabel().endswith(f"({unit})") for ax in figure.axes)
    assert f"force in {unit}" in figure.get_suptitle()
    # the cleaned curve takes a readable share of the height, the raw one still fits
    low, high = x_axis.get_ylim()
    to_axes = x_axis.transAxes.inverted()
    heights = {}
    for name, values in (("clean", series.clean[:, 0]), ("raw", series.raw[:, 0])):
        points = np.column_stack([series.times, values])
        fraction = to_axes.transform(x_axis.transData.transform(points))[:, 1]
        heights[name] = np.ptp(fraction)
        assert low <= values.min() and values.max() <= high
    linear_share = np.ptp(series.clean[:, 0]) / np.ptp(series.raw[:, 0])
    assert linear_share < 0.002 and heights["clean"] > 0.1


def test_symlog_ticks_skip_the_crowded_middle():
    from smokeclean.analysis.apf_plot import symlog_ticks

    assert symlog_ticks(62.8, -5e4, 5e4) == [-1e4, -1e3, -63.0, 0.0, 63.0, 1e3, 1e4]
    assert symlog_ticks(0.5, -0.2, 30.0) == [0.0, 0.5, 1.0, 10.0]


def test_a_sampled_figure_says_of_how_many(tmp_path):
    from smokeclean.outputs.weibull_figure import write_intensity_figure

    rng = np.random.default_rng(4)
    values = rng.integers(0, 40, 2000).astype(np.float64)
    plot_path = write_intensity_figure(tmp_path / "map.weibull.png", values, values < 3,
                                       threshold=2.5, population=150000)
    assert plot_path.stat().st_size > 10000
    figure = intensity_figure([IntensityPlot(values, values < 3, 150000, 150000)])
    assert "seen: a sample of 2,000 of 150,000 values" in _legend(figure.axes[0])
