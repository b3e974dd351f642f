"""What is drawn over a rendered picture, worked out from the camera: the outline of where some
points project (the removed points, on the raw panel), a scale bar in metres, and the footprint
of a zoomed view inside the whole view. Pure numpy (and ``scipy.ndimage``); the drawing is
:mod:`smokeclean.render.layout`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from smokeclean.render.camera import Camera

#: The outline runs this share of the picture's width (at least 4 px) outside the points, so
#: neighbouring points merge into one marked area.
OUTLINE_SHARE = 0.012
#: A scale bar is about this share of the picture's width.
SCALE_BAR_SHARE = 0.18
#: Depths of the points in view spread more than this ratio (10th to 90th percentile): the bar
#: holds at their median depth only, and says so.
PERSPECTIVE_SPREAD = 1.25
#: At most this many points (an even stride) are projected to place the bar.
SCALE_SAMPLE = 20000


def projected_mask(camera: Camera, positions: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) bool: the pixels onto which ``positions`` (N, 3) project, in front of the camera."""
    width, height = size
    mask = np.zeros((height, width), dtype=bool)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    positions = positions[np.isfinite(positions).all(axis=1)]
    if len(positions) == 0:
        return mask
    pixels, depth = camera.project(positions, width, height)
    cols, rows = np.rint(pixels[:, 0]), np.rint(pixels[:, 1])
    inside = (depth > 0) & (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    mask[rows[inside].astype(np.int64), cols[inside].astype(np.int64)] = True
    return mask


def outline_mask(camera: Camera, positions: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The :func:`projected_mask` grown by a disk of :data:`OUTLINE_SHARE` of the width (the
    pixels within that distance of a point's pixel): its contour is drawn around the points
    without covering them."""
    from scipy.ndimage import distance_transform_edt

    mask = projected_mask(camera, positions, size)
    if not mask.any():
        return mask
    radius = max(4, int(round(OUTLINE_SHARE * size[0])))
    return distance_transform_edt(~mask) <= radius


def nice_length(value: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``value`` (> 0)."""
    power = 10.0 ** math.floor(math.log10(value))
    return max(step * power for step in (1.0, 2.0, 5.0) if step * power <= value * (1 + 1e-9))


@dataclass(frozen=True)
class ScaleBar:
    """A bar ``length_px`` pixels long standing for ``length_m`` metres, and its label."""

    length_px: float
    length_m: float
    label: str


def _metres(value: float) -> str:
    return f"{value:g} m"


def scale_bar(camera: Camera, positions: np.ndarray, size: tuple[int, int]) -> ScaleBar | None:
    """A scale bar for the picture of ``positions`` taken by ``camera``: metres per pixel at the
    median depth d of the points in view, m/px = d / f with f = (H / 2) / tan(fov / 2) the focal
    length in pixels; about :data:`SCALE_BAR_SHARE` of the width, rounded to 1, 2 or 5 x 10^k m.
    When the depths in view spread (a perspective view) the label says at which depth it holds.
    None when no point is in view."""
    width, height = size
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    positions = positions[:: max(1, len(positions) // SCALE_SAMPLE)]
    positions = positions[np.isfinite(positions).all(axis=1)]
    if len(positions) == 0:
        return None
    pixels, depth = camera.project(positions, width, height)
    inside = (depth > 0) & (pixels[:, 0] >= 0) & (pixels[:, 0] <= width - 1) & \
        (pixels[:, 1] >= 0) & (pixels[:, 1] <= height - 1)
    if not inside.any():
        return None
    near, middle, far = np.percentile(depth[inside], [10.0, 50.0, 90.0])
    focal = camera.intrinsic(width, height)[0, 0]
    metres_per_px = middle / focal
    length_m = nice_length(SCALE_BAR_SHARE * width * metres_per_px)
    label = _metres(length_m)
    if far > PERSPECTIVE_SPREAD * near:
        label += f", at {middle:.0f} m from the camera"
    return ScaleBar(length_m / metres_per_px, length_m, label)


def footprint(main: Camera, whole: Camera, size: tuple[int, int],
              whole_size: tuple[int, int]) -> np.ndarray:
    """(4, 2) pixel corners, in the picture ``whole`` takes (``whole_size``), of what ``main``
    shows (``size``) at the depth of its look-at point: the zoomed area drawn on the inset."""
    width, height = size
    corners = np.array([[-0.5, -0.5], [width - 0.5, -0.5], [width - 0.5, height - 0.5],
                        [-0.5, height - 0.5]])
    depth = float(np.linalg.norm(np.subtract(main.center, main.eye)))
    world = main.unproject(corners, depth, width, height)
    pixels, _ = whole.project(world, *whole_size)
    return pixels
