"""Pictures of clouds, headless: one view, or raw / cleaned / smoke side by side.

In the paper's style (its Figs. 4 and 5): the environment dark on a white page, smoke red. Each
panel is rendered by Open3D in a child process (see :mod:`smokeclean.render.backend`), then the
panels, titles and legend are laid out with matplotlib and written atomically as one PNG.

>>> from smokeclean.render import rendering_status, render_comparison
>>> ok, message = rendering_status()                    # doctest: +SKIP
>>> render_comparison(xyz, stage, ["kept", "intensity", "doscor"], "scan.png")  # doctest: +SKIP
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from smokeclean.errors import ConfigError, InputError, OutputError, RenderUnavailableError
from smokeclean.render.backend import (
    close_renderer,
    render_frames,
    rendering_backend,
    rendering_status,
)
from smokeclean.render.camera import (
    PRESETS,
    Camera,
    Views,
    frame_camera,
    frame_views,
    load_view,
    main_axis,
    preset_camera,
    resolve_camera,
    save_view,
)
from smokeclean.render.colors import (
    BACKGROUND,
    ENVIRONMENT,
    LABEL_COLORS,
    SMOKE,
    STAGE_COLORS,
    environment_colors,
    intensity_colors,
    label_colors,
    normalise_intensity,
    smoke_colors,
    stage_colors,
    stage_legend,
    stage_palette,
    uniform_colors,
)
from smokeclean.render.layout import Legend, Panel, compose, inset_size
from smokeclean.render.overlays import footprint, outline_mask, scale_bar

__all__ = [
    "BACKGROUND", "ENVIRONMENT", "LABEL_COLORS", "PRESETS", "SMOKE", "STAGE_COLORS", "Camera",
    "Views", "close_renderer", "environment_colors", "frame_camera", "frame_views",
    "intensity_colors", "label_colors",
    "load_view", "main_axis", "normalise_intensity", "preset_camera", "render_cloud",
    "render_comparison", "render_images", "rendering_backend", "rendering_status",
    "resolve_camera", "save_view", "show_interactive", "smoke_colors", "stage_colors",
    "stage_legend", "stage_palette", "uniform_colors",
]


def _check_size(size) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ConfigError(f"picture size must be (width, height) in pixels, got {size!r}") from None
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise ConfigError(f"picture size must be 16 to 8192 pixels a side, got {width}x{height}")
    return width, height


def _points(positions, colors) -> tuple[np.ndarray, np.ndarray]:
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise InputError(f"positions must be an (N, 3) array, got shape {positions.shape}")
    colors = np.asarray(colors, dtype=np.float64)
    if colors.shape != positions.shape:
        raise InputError(f"colors must be (N, 3) like the positions {positions.shape}, "
                         f"got {colors.shape}")
    finite = np.isfinite(positions).all(axis=1)
    return positions[finite], np.clip(np.nan_to_num(colors[finite]), 0.0, 1.0)


def _auto_point_size(n: int) -> float:
    return 2.0 if n <= 300_000 else 1.0


def render_images(layers: list[tuple[np.ndarray, np.ndarray]], camera: Camera,
                  size: tuple[int, int], *, point_size: float | None = None,
                  background=BACKGROUND) -> list[np.ndarray]:
    """Render each (positions, colors) layer with ``camera``; (H, W, 3) uint8 images.

    Raises RenderUnavailableError (with what to install) when no backend works here.
    """
    width, height = _check_size(size)
    images: list[np.ndarray | None] = [None] * len(layers)
    with tempfile.TemporaryDirectory(prefix="smokeclean-render-") as folder:
        frames, slots = [], []
        for index, (positions, colors) in enumerate(layers):
            positions, colors = _points(positions, colors)
            if len(positions) == 0:
                continue
            near, far = camera.clip_range(positions)
            base = os.path.join(folder, f"layer{index}")
            np.save(base + ".xyz.npy", positions.astype(np.float32))
            np.save(base + ".rgb.npy", colors.astype(np.float32))
            frames.append({
                "positions": base + ".xyz.npy", "colors": base + ".rgb.npy",
                "out": base + ".png.npy", "width": width, "height": height,
                "point_size": float(point_size or _auto_point_size(len(positions))),
                "near": near, "far": far,
                "camera": {**camera.to_dict(),
                           "intrinsic": camera.intrinsic(width, height).tolist(),
                           "extrinsic": camera.extrinsic().tolist()},
            })
            slots.append(index)
        if frames:
            points = sum(np.load(f["positions"], mmap_mode="r").shape[0] for f in frames)
            render_frames(frames, background, timeout=120.0 + points / 20_000.0)
            for index, frame in zip(slots, frames):
                images[index] = np.load(frame["out"])
    blank = np.empty((height, width, 3), dtype=np.uint8)
    blank[:] = np.rint(np.asarray(background) * 255).astype(np.uint8)
    return [image if image is not None else blank.copy() for image in images]


def _write_png(figure, path) -> Path:
    """Save a matplotlib Figure as the PNG ``path``, atomically."""
    from smokeclean.io.atomic import atomic_path

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise OutputError(f"{path}: pictures are written as PNG; give a .png path")
    try:
        with atomic_path(path) as tmp:
            figure.savefig(tmp, format="png")
    except OSError as error:
        raise OutputError(f"cannot write {path}: {error.strerror or error}") from None
    return path


def _panel_overlays(views: Views, layers: list[tuple[np.ndarray, np.ndarray]],
                    size: tuple[int, int], point_size: float | None,
                    positions: np.ndarray, background=BACKGROUND) -> dict:
    """What the panels of a picture of ``positions`` draw over their images: the scale bar
    and, when the main view zooms, the whole view rendered small (the layers in order, the last
    on top) with the zoomed area framed on it."""
    overlays = {"scale": scale_bar(views.main, positions, size)}
    if views.whole is not None:
        small = inset_size(size)
        overlays["inset"] = _flatten(render_images(layers, views.whole, small,
                                                   point_size=min(point_size or 1.0, 1.0),
                                                   background=background), background)
        overlays["inset_frame"] = footprint(views.main, views.whole, size, small)
    return overlays


def _flatten(images: list[np.ndarray], background=BACKGROUND) -> np.ndarray:
    """One image of layers rendered apart, each layer's pixels over the earlier ones' (a pixel
    is a layer's where it is not the background), so the last layer is never hidden."""
    out = images[0].copy()
    blank = np.rint(np.asarray(background) * 255).astype(np.uint8)
    for image in images[1:]:
        drawn = np.any(image != blank, axis=-1)
        out[drawn] = image[drawn]
    return out


def render_cloud(positions: np.ndarray, colors: np.ndarray, path: str | os.PathLike,
                 camera="bev", size: tuple[int, int] = (1280, 720), *, title: str | None = None,
                 legend: Legend | None = None, point_size: float | None = None,
                 background=BACKGROUND, focus: np.ndarray | None = None,
                 scale: bool = True) -> Camera:
    """Render one cloud to the PNG ``path`` and return the camera used.

    ``camera`` is a preset name (``bev``, ``sensor``, ``orbit``), a view-file path (``.json``) or
    a :class:`Camera`; presets are framed from ``positions``. ``colors`` is (N, 3) RGB in [0, 1].
    ``focus`` (a bool mask, e.g. the smoke points) zooms a ``bev`` or ``orbit`` view on those
    points, with the whole view as an inset (:func:`~smokeclean.render.camera.frame_views`).
    ``scale`` draws a scale bar in metres. The PNG is the frame, ``size`` pixels, and with
    ``title`` or ``legend`` (a list of (name, colour)) or an inset a caption band. The file is
    written atomically.
    """
    size = _check_size(size)
    positions = np.asarray(positions, dtype=np.float64)
    views = frame_views(camera, positions, size, focus)
    image = render_images([(positions, colors)], views.main, size, point_size=point_size,
                          background=background)[0]
    overlays = _panel_overlays(views, [(positions, colors)], size, point_size, positions,
                               background)
    if not scale:
        overlays["scale"] = None
    note = "inset: the whole view, the zoomed area framed in blue" if views.whole else None
    _write_png(compose([Panel(image, title, **overlays)], legend, note), path)
    return views.main


def render_comparison(positions: np.ndarray, stage: np.ndarray, stage_names,
                      path: str | os.PathLike, *, camera="bev",
                      size: tuple[int, int] = (960, 720), intensity: np.ndarray | None = None,
                      color: str = "smoke", titles: tuple[str, str, str] | None = None,
                      point_size: float | None = None, note: str | None = None,
                      zoom: bool = True) -> Camera:
    """One PNG with three panels: raw (all points), cleaned (kept), smoke (removed).

    ``stage`` is the pipeline's per-point code (0 kept, k >= 1 removed by ``stage_names[k]``).
    Raw and cleaned points are dark (grey by ``intensity`` when given, percentile-normalised);
    removed points are red (``color="smoke"``) or coloured by stage with a legend
    (``color="stage"``). On the raw panel a red outline marks where the removed points are.
    All three panels share one camera (a preset name, view file or :class:`Camera`), returned:
    with ``zoom`` a ``bev`` or ``orbit`` preset is framed on the removed points and their
    surroundings, the whole view an inset of the raw panel with the zoomed area framed in blue;
    it frames every point when the removed points are most of the view, or with ``zoom=False``.
    Every panel has a scale bar in metres. ``size`` is one panel's size in pixels.
    """
    size = _check_size(size)
    positions = np.asarray(positions, dtype=np.float64)
    stage = np.asarray(stage).reshape(-1)
    if stage.shape[0] != positions.shape[0]:
        raise InputError(f"stage has {stage.shape[0]} codes for {positions.shape[0]} points")
    if color not in ("smoke", "stage"):
        raise ConfigError(f"comparison color must be 'smoke' or 'stage', got {color!r}")
    kept = stage == 0
    n = len(positions)
    if intensity is not None:
        intensity = np.asarray(intensity).reshape(-1)
        if intensity.shape[0] != n:
            raise InputError(f"intensity has {intensity.shape[0]} values for {n} points")
    env = environment_colors(n, intensity)
    if color == "stage":
        removed_colors = stage_colors(stage[~kept], stage_names)
        legend = stage_legend(stage[~kept], stage_names)
    else:
        removed_colors = smoke_colors(np.count_nonzero(~kept))
        legend = None
    views = frame_views(camera, positions, size, ~kept if zoom and not kept.all() else None)
    images = render_images([(positions, env), (positions[kept], env[kept]),
                            (positions[~kept], removed_colors)], views.main, size,
                           point_size=point_size)
    overlays = _panel_overlays(views, [(positions[kept], env[kept]),
                                       (positions[~kept], removed_colors)],
                               size, point_size, positions)
    removed = n - int(np.count_nonzero(kept))
    share = f" ({100.0 * removed / n:.1f} %)" if n else ""
    titles = list(titles) if titles else [f"raw: {n:,} points", f"cleaned: {n - removed:,} kept",
                                          f"smoke: {removed:,} removed{share}"]
    outline = outline_mask(views.main, positions[~kept], size)
    panels = [Panel(images[0], titles[0], outline=outline, **overlays),
              Panel(images[1], titles[1], scale=overlays["scale"]),
              Panel(images[2], titles[2], scale=overlays["scale"])]
    if views.whole is not None:
        note = "; ".join(filter(None, [note, "zoomed on the removed points; inset: the whole "
                                             "view, the zoomed area framed in blue"]))
    _write_png(compose(panels, legend, note), path)
    return views.main


def show_interactive(layers: list[tuple[np.ndarray, np.ndarray]], title: str = "smokeclean",
                     camera: Camera | None = None, size: tuple[int, int] = (1280, 720)) -> None:
    """Open Open3D's viewer window on the layers (needs a display); returns when it is closed."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            or os.name == "nt" or os.uname().sysname == "Darwin"):
        raise RenderUnavailableError("no display for the viewer; pass --screenshot FILE.png "
                                     "to render a picture instead")
    from smokeclean._open3d import open3d

    o3d = open3d()
    geometries = []
    for positions, colors in layers:
        positions, colors = _points(positions, colors)
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(positions))
        cloud.colors = o3d.utility.Vector3dVector(colors)
        geometries.append(cloud)
    kwargs = {}
    if camera is not None:
        right, up, forward = camera.axes()
        kwargs = {"lookat": np.asarray(camera.center), "front": -forward, "up": up, "zoom": 0.7}
    o3d.visualization.draw_geometries(geometries, window_name=title, width=size[0],
                                      height=size[1], **kwargs)
