"""The APF evaluation's plot: force components over a session, raw against cleaned (the paper's
Figs. 6 and 7).

Aerosol a few decimetres from the sensor makes the raw force hundreds of times the cleaned one
(each point pushes with (1/d - 1/r_F)^2), which flattens the cleaned curve on a linear axis. So
when the raw force goes beyond :data:`SYMLOG_RATIO` times the typical size L of the cleaned and
reference forces, a component is drawn on a symmetric log axis: linear within +-L (where those
are read), logarithmic beyond it (where the raw one goes).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from smokeclean.io.atomic import atomic_path

#: The force's unit per form (:mod:`smokeclean.analysis.apf`): each point adds k (1/d - 1/r_F)^2
#: (inverse), k (1/d - 1/r_F) / d^2 (khatib) or k (1 - d/r_F)^2 (linear), d in metres.
UNITS = {"inverse": "k·m⁻²", "khatib": "k·m⁻³", "linear": "k"}
#: A symmetric log axis when the raw force reaches beyond this many times L.
SYMLOG_RATIO = 3.0
#: L: this many times the median |F| over the scans, cleaned and reference together.
READ_MEDIANS = 2.0


def linear_range(series, component: int) -> float:
    """L of one component: READ_MEDIANS x the median |F| of the cleaned and the reference
    forces over the scans (0 when they are all 0)."""
    curves = [series.clean[:, component]]
    if series.reference is not None:
        curves.append(series.reference[:, component])
    values = np.abs(np.concatenate(curves))
    values = values[np.isfinite(values)]
    return READ_MEDIANS * float(np.median(values)) if len(values) else 0.0


def axis_scale(series, component: int) -> float | None:
    """The linear range L of a symmetric log axis for the component, or None for a linear axis
    (the raw force stays within SYMLOG_RATIO x L)."""
    raw = np.abs(series.raw[:, component])
    raw = raw[np.isfinite(raw)]
    if not len(raw):
        return None
    reach = linear_range(series, component)
    top = float(raw.max())
    if top <= SYMLOG_RATIO * reach:
        return None
    return reach if reach > 0 else top * 1e-3


def symlog_ticks(reach: float, low: float, high: float) -> list[float]:
    """Ticks of a symmetric log axis over [low, high] with linear range +-``reach``: 0, +-L
    rounded to 2 significant digits, and the powers of ten from 2 L on (none nearer 0, where
    they would crowd it)."""
    edge = float(f"{reach:.2g}")
    ticks = [0.0, edge, -edge]
    power = 10.0 ** math.ceil(math.log10(2.0 * reach))
    while power <= max(abs(low), abs(high)):
        ticks += [power, -power]
        power *= 10.0
    return sorted(t for t in ticks if low <= t <= high)


def force_figure(series, preset: str, params: dict):
    """A matplotlib Figure of the force components against time / scan index: raw (grey)
    against cleaned (blue) and the environment-only reference (green, dashed) when known; one
    column per sequence, in the form's unit (:data:`UNITS`), each component on a linear or
    symmetric log axis (:func:`axis_scale`)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    unit = UNITS[params["form"]]
    columns = len(series)
    figure = Figure(figsize=(4 + 4 * columns, 7.8), dpi=100, layout="constrained")
    axes = figure.subplots(3, columns, sharex="col", squeeze=False)
    for c, s in enumerate(series):
        marker = "o" if len(s.scans) < 40 else None
        for i, axis in enumerate("xyz"):
            ax = axes[i][c]
            ax.plot(s.times, s.raw[:, i], color="0.45", marker=marker, ms=3, label="raw")
            ax.plot(s.times, s.clean[:, i], color="tab:blue", marker=marker, ms=3,
                    label=f"cleaned ({preset})")
            if s.reference is not None:
                ax.plot(s.times, s.reference[:, i], color="tab:green", ls="--",
                        label="environment only (ground truth)")
            ax.axhline(0, color="0.8", lw=0.8, zorder=0)
            reach = axis_scale(s, i)
            if reach is not None:
                ax.set_yscale("symlog", linthresh=reach, linscale=1.5)
                ax.set_yticks(symlog_ticks(reach, *ax.get_ylim()))
                ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
                ax.axhspan(-reach, reach, color="0.93", zorder=-1, lw=0)
                ax.text(0.01, 0.97, f"linear within ±{reach:.3g} (shaded), log beyond",
                        transform=ax.transAxes, ha="left", va="top", fontsize=8, color="0.35")
            ax.set_ylabel(f"F_{axis} ({unit})")
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(f"{s.name} ({s.frame} frame)")
        axes[2][c].set_xlabel(s.time_label)
    handles, labels = axes[0][0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncol=len(handles), fontsize=9,
                  frameon=False)
    figure.suptitle(f"APF repulsive force, {params['form']} form, r_F = {params['radius_m']:g} m, "
                    f"k = {params['gain']:g}; force in {unit} (d in metres)")
    return figure


def write_force_plot(series, path: Path, preset: str, params: dict) -> Path:
    """:func:`force_figure` written atomically as the PNG ``path``."""
    figure = force_figure(series, preset, params)
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png")
    return Path(path)
