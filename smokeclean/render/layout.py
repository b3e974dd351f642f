"""The page of a picture: rendered panels side by side, pixel for pixel, with their titles, the
outline of the removed points, a scale bar, the whole view as an inset, a legend and a note.
matplotlib only (the Agg canvas, no pyplot state)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.render.colors import SMOKE
from smokeclean.render.overlays import ScaleBar

Legend = list[tuple[str, tuple[float, float, float]]]

GAP_PX = 8
TITLE_PX = 44
FOOTER_PX = 40
#: The inset is this share of its panel's width, in the upper-left corner.
INSET_SHARE = 0.26
INSET_MARGIN_PX = 8
#: The zoomed area's frame on the inset; one smaller than MIN_FOOTPRINT_PX across is ringed.
FOOTPRINT = (0.10, 0.45, 0.85)
MIN_FOOTPRINT_PX = 10.0
#: Inside the outline of the removed points the picture is shaded this far toward red.
OUTLINE_TINT = 0.12


@dataclass(frozen=True)
class Panel:
    """One rendered picture and what is drawn over it: ``outline`` (an (H, W) bool mask whose
    contour is drawn in the smoke colour, its inside lightly shaded), a scale bar, and an
    ``inset`` image (the whole view) with ``inset_frame``, the (k, 2) pixel polygon of the zoomed
    area in it."""

    image: np.ndarray
    title: str | None = None
    outline: np.ndarray | None = None
    scale: ScaleBar | None = None
    inset: np.ndarray | None = None
    inset_frame: np.ndarray | None = None


def inset_size(size: tuple[int, int]) -> tuple[int, int]:
    """The inset's (width, height) in pixels for a panel of ``size``, same aspect ratio."""
    width, height = size
    inset_width = max(16, int(round(INSET_SHARE * width)))
    return inset_width, max(16, int(round(inset_width * height / width)))


def _tinted(image: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """``image`` with the pixels of ``mask`` shaded OUTLINE_TINT of the way to the smoke red."""
    if mask is None or not mask.any():
        return image
    out = image.astype(np.float64)
    out[mask] += OUTLINE_TINT * (255.0 * np.asarray(SMOKE) - out[mask])
    return np.rint(out).astype(np.uint8)


def _draw_outline(axes, mask: np.ndarray) -> None:
    if mask.any():
        axes.contour(mask.astype(np.float64), levels=[0.5], colors=[SMOKE], linewidths=1.4)


def _draw_scale(axes, bar: ScaleBar, height: int) -> None:
    from matplotlib.patches import Rectangle

    left, bottom = 16.0, height - 18.0
    axes.add_patch(Rectangle((left, bottom - 5.0), bar.length_px, 5.0, facecolor="black",
                             edgecolor="white", linewidth=0.6))
    axes.text(left, bottom - 9.0, bar.label, ha="left", va="bottom", fontsize=10,
              color="black", bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7,
                                   "pad": 1.0})


def _draw_inset(figure, panel: Panel, left: float, bottom: float, total_w: float,
                total_h: float) -> None:
    from matplotlib.patches import Circle, Polygon

    image = panel.inset
    height, width = image.shape[:2]
    panel_h = panel.image.shape[0]
    x = left + INSET_MARGIN_PX
    y = bottom + panel_h - INSET_MARGIN_PX - height
    axes = figure.add_axes([x / total_w, y / total_h, width / total_w, height / total_h])
    axes.imshow(image, interpolation="none")
    axes.set_xticks([])
    axes.set_yticks([])
    for spine in axes.spines.values():
        spine.set_edgecolor("0.45")
    frame = panel.inset_frame
    if frame is not None:
        axes.add_patch(Polygon(frame, closed=True, fill=False, edgecolor=FOOTPRINT,
                               linewidth=1.6))
        if np.ptp(frame, axis=0).max() < MIN_FOOTPRINT_PX:
            axes.add_patch(Circle(frame.mean(axis=0), MIN_FOOTPRINT_PX, fill=False,
                                  edgecolor=FOOTPRINT, linewidth=1.6))
    axes.set_xlim(-0.5, width - 0.5)
    axes.set_ylim(height - 0.5, -0.5)


def compose(panels: list[Panel], legend: Legend | None = None, note: str | None = None):
    """A matplotlib Figure with the panels side by side, each image pixel for pixel."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    dpi = 100.0
    height, width = panels[0].image.shape[:2]
    titled = any(p.title for p in panels)
    top = TITLE_PX if titled else 0
    bottom = FOOTER_PX if (legend or note) else 0
    total_w = len(panels) * width + (len(panels) - 1) * GAP_PX
    total_h = height + top + bottom
    figure = Figure(figsize=(total_w / dpi, total_h / dpi), dpi=dpi, facecolor="white")
    for k, panel in enumerate(panels):
        left = k * (width + GAP_PX)
        axes = figure.add_axes([left / total_w, bottom / total_h, width / total_w,
                                height / total_h])
        axes.imshow(_tinted(panel.image, panel.outline), interpolation="none")
        axes.set_axis_off()
        if panel.outline is not None:
            _draw_outline(axes, panel.outline)
        if panel.scale is not None:
            _draw_scale(axes, panel.scale, height)
        axes.set_xlim(-0.5, width - 0.5)
        axes.set_ylim(height - 0.5, -0.5)
        if panel.inset is not None:
            _draw_inset(figure, panel, left, bottom, total_w, total_h)
        if panel.title:
            figure.text((left + width / 2) / total_w, 1 - (top / 2) / total_h, panel.title,
                        ha="center", va="center", fontsize=15, color="black")
    if legend:
        handles = [Line2D([], [], linestyle="none", marker="o", markersize=9,
                          markerfacecolor=color, markeredgecolor=color, label=name)
                   for name, color in legend]
        figure.legend(handles=handles, loc="lower center", ncol=min(len(handles), 8),
                      frameon=False, fontsize=12, bbox_to_anchor=(0.5, 0.0))
    if note:
        figure.text(0.995, 4 / total_h, note, ha="right", va="bottom", fontsize=9, color="0.4")
    return figure
