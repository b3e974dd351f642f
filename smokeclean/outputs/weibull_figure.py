"""Intensity figures (the paper's Fig. 2, second row): the intensities the threshold stage saw,
what was removed, the fitted Weibull, I_th and the lowest mode's edge.

Counts are on a log axis, so a removed part of a few hundred points shows beside surfaces of
tens of thousands. When the intensities are quantised (integer counts, on any scale) every bin
holds whole levels (:func:`level_edges`), so no bin straddles a level and none is empty between
two levels. A second panel zooms on the low end, where aerosol returns are (a few counts where
rock has twenty). Each figure says how many values it draws, and of how many.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smokeclean.filters.intensity_gate import range_compensated
from smokeclean.filters.intensity_modes import quantisation_step
from smokeclean.filters.weibull import WeibullFit
from smokeclean.io.atomic import atomic_path
from smokeclean.pipeline import Result

#: At most this many bins; on a grid of many levels (0-65535) each bin holds several levels.
MAX_BINS = 128
#: The values above this percentile are left out of the full-range panels (a few bright
#: reflectors would otherwise squeeze every other bin into the left edge).
TOP_PERCENTILE = 99.5
#: The low-end panel reaches ZOOM_THRESHOLDS x I_th (or ZOOM_MODE x the mode's edge, if further),
#: or the ZOOM_PERCENTILE-th percentile without either.
ZOOM_THRESHOLDS = 3.0
ZOOM_MODE = 1.5
ZOOM_PERCENTILE = 20.0
#: ... and at least this many levels of a quantised scale.
ZOOM_MIN_LEVELS = 8

SCALE_LABELS = {False: "intensity", True: "intensity × r² (range-compensated, r in m)"}


@dataclass(frozen=True)
class IntensityPlot:
    """What one row of an intensity figure draws, on one intensity scale.

    ``values``: the intensities the threshold stage saw (or an even sample of them) and
    ``removed``, whether that stage removed each (``removed_label`` names it); they stand for
    ``population`` values, of ``points`` points in all. ``whole`` / ``whole_removed``: every
    point's intensity on the same scale, for a panel of the whole cloud (a scan's figure).
    ``threshold`` is I_th, ``mode_edge`` the upper edge of the lowest intensity mode, ``fit``
    the Weibull behind I_th.
    """

    values: np.ndarray
    removed: np.ndarray
    population: int
    points: int
    threshold: float | None = None
    mode_edge: float | None = None
    fit: WeibullFit | None = None
    whole: np.ndarray | None = None
    whole_removed: np.ndarray | None = None
    xlabel: str = SCALE_LABELS[False]
    label: str = ""
    removed_label: str = "removed"
    threshold_note: str = ""


def mode_edge_of(details) -> float | None:
    """The lowest mode's upper edge from a stage's details (an object or, read back from a
    report, a mapping): ``mode_edge``, else ``lowest_mode_upper`` (what reports of older
    versions hold); None when neither is there."""
    for name in ("mode_edge", "lowest_mode_upper"):
        value = details.get(name) if isinstance(details, dict) else getattr(details, name, None)
        if value is not None:
            return float(value)
    return None


def stage_values(result: Result) -> tuple[np.ndarray, bool] | None:
    """(every point's intensity (the field the run read) on the scale the threshold stage
    worked on, whether that is I r^2), or None when the cloud has no intensity. r is the range
    from the sensor origin."""
    cloud = result.cloud
    if result.intensity_field is None:
        return None
    intensity = cloud.column(result.intensity_field).astype(np.float64)
    stage = result.threshold_stage()
    compensated = bool(getattr(stage.details if stage is not None else None,
                               "range_compensated", False))
    if compensated:
        intensity = range_compensated(intensity, np.linalg.norm(cloud.positions, axis=1))
    return intensity, compensated


def scan_plot(result: Result) -> IntensityPlot | None:
    """The figure's row for one run: what its threshold stage saw (every point when no such
    stage ran), against the whole cloud; None without an intensity field."""
    scaled = stage_values(result)
    if scaled is None:
        return None
    intensity, compensated = scaled
    stage = result.threshold_stage()
    details = stage.details if stage is not None else None
    removed = np.asarray(result.smoke_mask, dtype=bool)
    if stage is None:
        return IntensityPlot(intensity, removed, len(intensity), len(intensity), whole=intensity,
                             whole_removed=removed, label="no threshold stage")
    seen = stage.candidates if len(stage.candidates) else np.arange(len(intensity))
    return IntensityPlot(intensity[seen], result.stage[seen] == stage.code, len(seen),
                         len(intensity), threshold=getattr(details, "threshold", None),
                         mode_edge=mode_edge_of(details), fit=getattr(details, "fit", None),
                         whole=intensity, whole_removed=removed,
                         xlabel=SCALE_LABELS[compensated], label=f"{stage.name} stage",
                         removed_label=f"removed by {stage.name}")


def write_weibull_figure(result: Result, path: str | Path, title: str = "") -> Path:
    """The intensity figure of one run (:func:`scan_plot`) as the PNG ``path``."""
    plot = scan_plot(result)
    return write_figure(path, [plot] if plot is not None else [], title)


def write_map_figure(result, path: str | Path, title: str = "") -> Path:
    """The figure of a map run (:class:`~smokeclean.maps.clean.MapResult`): the intensities of
    the points the fits sampled, with the I_th fitted once for the map."""
    sample = result.sample
    field = result.intensity_field
    values = result.cloud.column(field)[sample].astype(np.float64) if field else None
    return write_intensity_figure(path, values, result.smoke_mask[sample],
                                  threshold=_map_threshold(result.fitted),
                                  title=f"{title} ({len(sample)} sampled points)",
                                  population=len(result.cloud))


def _map_threshold(fitted: dict) -> float | None:
    """The I_th a map's histogram shows: the intensity stage's, else the aerosol stage's when
    it gates I itself (not I r^2)."""
    if fitted.get("intensity", {}).get("threshold") is not None:
        return fitted["intensity"]["threshold"]
    aerosol = fitted.get("aerosol", {})
    return aerosol.get("threshold") if aerosol.get("range_compensation") == "off" else None


def write_intensity_figure(path: str | Path, values: np.ndarray | None, removed: np.ndarray,
                           *, threshold: float | None = None, title: str = "",
                           population: int | None = None) -> Path:
    """The figure of sampled intensities (a map's): ``values`` with ``removed`` per value, drawn
    from ``population`` values (default: just these), and I_th; the PNG ``path``. ``values``
    None: a figure that says there is no intensity field."""
    if values is None or len(values) == 0:
        return write_figure(path, [], title)
    values = np.asarray(values, dtype=np.float64)
    total = len(values) if population is None else int(population)
    return write_figure(path, [IntensityPlot(values, np.asarray(removed, dtype=bool), total,
                                             total, threshold)], title)


def level_edges(low: float, high: float, grid: tuple[float, float] | None,
                max_bins: int = MAX_BINS) -> np.ndarray:
    """Histogram bin edges covering [low, high].

    On a quantisation grid (q, x0) (levels x0 + k q, :func:`quantisation_step`): edges at level
    edges x0 + q (k + 1/2), each bin m whole levels, m the fewest that keep to ``max_bins``
    bins. Without one (continuous intensities, ``grid`` None): ``max_bins`` equal bins.
    """
    if not high > low:
        high = low + 1.0
    if grid is None:
        return np.linspace(low, high, max_bins + 1)
    q, x0 = grid
    first = int(np.floor((low - x0) / q + 0.5))
    last = max(first, int(np.ceil((high - x0) / q - 0.5)))
    per_bin = max(1, int(np.ceil((last - first + 1) / max_bins)))
    bins = int(np.ceil((last - first + 1) / per_bin))
    return x0 + q * (first - 0.5 + per_bin * np.arange(bins + 1))


def _finite(values, removed=None):
    values = np.asarray(values, dtype=np.float64)
    keep = np.isfinite(values)
    if removed is None:
        return values[keep]
    return values[keep], np.asarray(removed, dtype=bool)[keep]


def _low_end(plot: IntensityPlot, values: np.ndarray, top: float,
             grid: tuple[float, float] | None) -> float:
    """Where the low-end panel stops (see :data:`ZOOM_THRESHOLDS`)."""
    reach = [ZOOM_THRESHOLDS * plot.threshold if plot.threshold is not None else None,
             ZOOM_MODE * plot.mode_edge if plot.mode_edge is not None else None]
    reach = [r for r in reach if r is not None and r > values.min()]
    end = max(reach) if reach else float(np.percentile(values, ZOOM_PERCENTILE))
    if grid is not None:
        end = max(end, grid[1] + grid[0] * (ZOOM_MIN_LEVELS - 0.5))
    return float(min(end, top)) if end > values.min() else top


def _lines(ax, plot: IntensityPlot) -> None:
    if plot.threshold is not None:
        ax.axvline(plot.threshold, color="red", ls="--", lw=1.3,
                   label=f"I_th = {plot.threshold:.4g}{plot.threshold_note}")
    if plot.mode_edge is not None:
        ax.axvline(plot.mode_edge, color="tab:blue", ls=":", lw=1.6,
                   label=f"lowest mode ends at {plot.mode_edge:.4g}")


def _pdf(ax, plot: IntensityPlot, edges: np.ndarray) -> None:
    """The Weibull's pdf scaled to counts per bin: n_fit x pdf(x) x bin width."""
    if plot.fit is None:
        return
    fit = plot.fit
    x = np.linspace(edges[0], edges[-1], 600)
    width = float(np.median(np.diff(edges)))
    expected = fit.pdf(x) * fit.n * width
    expected[expected < 0.5] = np.nan  # below one point per bin: off a log axis
    ax.plot(x, expected, color="tab:blue", lw=1.4,
            label=f"Weibull α={fit.scale:.3g} γ={fit.shape:.3g} μ={fit.location:.3g}")


def _finish(ax, plot: IntensityPlot, edges: np.ndarray, title: str) -> None:
    """Log count axis, the bins' range, labels and the legend below the panel."""
    ax.set_yscale("log")
    ax.set_ylim(bottom=0.7)
    ax.set_ylabel("points per bin (log scale)")
    ax.grid(alpha=0.25, which="major")
    ax.set_xlim(edges[0], edges[-1])
    ax.set_xlabel(plot.xlabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), frameon=False)


def _seen_label(plot: IntensityPlot, drawn: int) -> str:
    """How many values a panel draws, and of how many: ``seen: 60,691 of 65,518 points`` or
    ``seen: a sample of 2,560 of 142,497 values (of 153,000 points)``."""
    if drawn < plot.population:
        text = f"seen: a sample of {drawn:,} of {plot.population:,} values"
        return text + (f" (of {plot.points:,} points)" if plot.points > plot.population else "")
    return f"seen: {drawn:,} of {plot.points:,} points" if drawn < plot.points else \
        f"seen: all {drawn:,} points"


def _seen_panel(ax, plot: IntensityPlot, edges: np.ndarray, title: str) -> None:
    values, removed = _finite(plot.values, plot.removed)
    ax.hist(values, bins=edges, color="0.62", label=_seen_label(plot, len(values)))
    if removed.any():
        ax.hist(values[removed], bins=edges, color="red", alpha=0.8,
                label=f"{plot.removed_label}: {int(removed.sum()):,}")
    _pdf(ax, plot, edges)
    _lines(ax, plot)
    _finish(ax, plot, edges, title)


def _whole_panel(ax, plot: IntensityPlot, edges: np.ndarray) -> None:
    whole, removed = _finite(plot.whole, plot.whole_removed)
    ax.hist(whole[~removed], bins=edges, color="0.45", label=f"kept: {int((~removed).sum()):,}")
    if removed.any():
        ax.hist(whole[removed], bins=edges, color="red", alpha=0.8,
                label=f"removed by any stage: {int(removed.sum()):,}")
    _lines(ax, plot)
    _finish(ax, plot, edges, f"whole cloud: {len(whole):,} points")


def _draw_row(axes, plot: IntensityPlot) -> None:
    values = _finite(plot.values)
    if len(values) == 0:
        for ax in axes:
            ax.text(0.5, 0.5, "no finite intensity", ha="center", va="center")
            ax.set_axis_off()
        return
    grid = quantisation_step(values)
    low, top = float(values.min()), float(np.percentile(values, TOP_PERCENTILE))
    full = level_edges(low, top, grid)
    what = f"{plot.label}: " if plot.label else ""
    _seen_panel(axes[0], plot, full, f"{what}what the threshold saw" +
                (" and its Weibull (Eqs. 3, 4b)" if plot.fit is not None else ""))
    end = _low_end(plot, values, top, grid)
    _seen_panel(axes[1], plot, level_edges(low, end, grid, max_bins=60),
                f"low end, up to {end:.4g}: where aerosol returns are")
    if plot.whole is not None:
        _whole_panel(axes[2], plot, full)


def intensity_figure(plots: list[IntensityPlot], title: str = "", note: str = ""):
    """A matplotlib Figure: a row per plot (two panels, three with the whole cloud)."""
    from matplotlib.figure import Figure

    columns = 3 if any(p.whole is not None for p in plots) else 2
    rows = max(1, len(plots))
    figure = Figure(figsize=(5.6 * columns, 4.6 * rows + 0.5), dpi=100, layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False)
    if not plots:
        for ax in axes[0]:
            ax.text(0.5, 0.5, "no intensity field", ha="center", va="center")
            ax.set_axis_off()
    for row, plot in zip(axes, plots):
        _draw_row(row, plot)
        if plot.whole is None and columns > 2:
            row[2].set_axis_off()
    if title or note:
        figure.suptitle("\n".join(filter(None, [title, note])), fontsize=11)
    return figure


def write_figure(path: str | Path, plots: list[IntensityPlot], title: str = "",
                 note: str = "") -> Path:
    """:func:`intensity_figure` written atomically as the PNG ``path``."""
    figure = intensity_figure(plots, title, note)
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png")
    return Path(path)
