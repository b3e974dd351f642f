"""``smokeclean view``: look at clouds, in a window or as a PNG rendered headless."""

from __future__ import annotations

import os
import re
from pathlib import Path

import click

from smokeclean.cli.common import (
    guarded,
    info_line,
    intensity_column,
    intensity_field_option,
    warning_line,
)
from smokeclean.cli.picture_options import whole_view_option
from smokeclean.errors import ConfigError, InputError

COLOR_MODES = ("stage", "label", "intensity")


def parse_size(text: str) -> tuple[int, int]:
    """``"1280x720"`` -> (1280, 720); ConfigError on anything else."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text or "")
    if not match:
        raise ConfigError(f"--size must be WIDTHxHEIGHT in pixels (e.g. 1280x720), got {text!r}")
    width, height = int(match.group(1)), int(match.group(2))
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise ConfigError(f"--size must be 16 to 8192 pixels a side, got {width}x{height}")
    return width, height


def is_smoke_file(path: Path) -> bool:
    """True for the smoke output of ``smokeclean filter`` (``<stem>.smoke.<ext>``)."""
    return ".smoke." in path.name


def _stage_names(names: str | None, stage) -> dict[int, str]:
    """Code -> name: the pipeline's stable codes, or ``--stage-names`` for codes 0, 1, ...;
    codes present in the cloud but not named are called "stage k"."""
    import numpy as np

    from smokeclean.stages import STAGE_NAMES

    if names:
        listed = [n.strip() for n in names.split(",")]
        if listed[0] != "kept":
            listed = ["kept", *listed]
        named = dict(enumerate(listed))
    else:
        named = dict(STAGE_NAMES)
    for code in np.unique(np.asarray(stage).astype(np.int64)):
        named.setdefault(int(code), f"stage {int(code)}")
    return named


def _layers(clouds, smoke_clouds, color: str | None, stage_names: str | None,
            intensity_field: str | None = None):
    """(positions, colours) layers, the legend, and what a zoom frames: per point, whether it
    is smoke (a smoke cloud's, removed by a stage, or labelled aerosol); ``--color intensity``
    reads the field cleaning would (``intensity_field``: --intensity-field, None for auto)."""
    import numpy as np

    from smokeclean.render import colors as palette

    layers, legend, focus = [], {}, []
    for path, cloud in clouds:
        mode = color
        if mode is None and not smoke_clouds:
            mode = "stage" if cloud.has("stage") else "label" if cloud.has("label") else None
        if mode == "stage":
            stage = np.asarray(cloud.field("stage", f"{path} cannot be coloured by stage; "
                                           "use a cloud written with its stage codes"))
            names = _stage_names(stage_names, stage)
            colours = palette.stage_colors(stage, names)
            entries = palette.stage_legend(stage, names)
            smoke = np.asarray(stage).reshape(-1) != 0
        elif mode == "label":
            label = cloud.field("label", f"{path} cannot be coloured by label")
            colours, entries = palette.label_colors(label)
            smoke = np.asarray(label).reshape(-1) == 1
        elif mode == "intensity":
            name, intensity = intensity_column(cloud, intensity_field,
                                               f"{path} cannot be coloured by intensity")
            colours = palette.intensity_colors(intensity)
            entries = [(f"environment (dark = strong {name})", palette.ENVIRONMENT)]
            smoke = np.zeros(len(cloud), dtype=bool)
        else:
            colours = palette.uniform_colors(len(cloud), palette.ENVIRONMENT)
            entries = [("environment", palette.ENVIRONMENT)] if smoke_clouds else []
            smoke = np.zeros(len(cloud), dtype=bool)
        layers.append((cloud.positions, colours))
        legend.update(dict(entries))
        focus.append(smoke)
    for _, cloud in smoke_clouds:
        layers.append((cloud.positions, palette.smoke_colors(len(cloud))))
        legend["smoke"] = palette.SMOKE
        focus.append(np.ones(len(cloud), dtype=bool))
    return layers, list(legend.items()), np.concatenate(focus)


@click.command("view")
@click.argument("clouds", nargs=-1, type=click.Path(path_type=Path))
@click.option("--screenshot", type=click.Path(path_type=Path), metavar="PNG",
              help="Render headless to this PNG instead of opening a window.")
@click.option("--camera", default="bev", show_default=True, metavar="bev|sensor|orbit|FILE.json",
              help="Camera preset framed from the clouds, or a view file from --save-view.")
@click.option("--color", "color", type=click.Choice(COLOR_MODES), default=None,
              help="Colour by the 'stage' or 'label' field, or the environment by 'intensity' "
                   "(the field --intensity-field names, or that cleaning reads). [default: from "
                   "a stage/label field if the cloud has one, else dark]")
@intensity_field_option
@click.option("--size", default="1280x720", show_default=True, metavar="WxH",
              help="Picture size in pixels.")
@click.option("--smoke", "smoke", multiple=True, type=click.Path(path_type=Path), metavar="FILE",
              help="A cloud to draw as smoke (red); files named *.smoke.* are smoke anyway.")
@click.option("--save-view", type=click.Path(path_type=Path), metavar="FILE.json",
              help="Write the camera used to a view file, to reuse with --camera.")
@click.option("--stage-names", default=None, metavar="A,B,...",
              help="Names of the stage codes 0, 1, ... for the legend "
                   "[default: the codes `smokeclean filter --marked` writes].")
@click.option("--point-size", type=click.FloatRange(0.5, 20.0), default=None,
              help="Point size in pixels [default: 2, or 1 above 300k points].")
@whole_view_option
@guarded
def view(clouds, screenshot, camera, color, intensity_field, size, smoke, save_view,
         stage_names, point_size, whole_view):
    """Show clouds: environment dark, smoke red, as in the paper's figures.

    A cloud named *.smoke.* (or given with --smoke) is drawn red over the others. A single cloud
    with a 'stage' field (written by `smokeclean filter`) or a 'label' field is coloured from it,
    with a legend. Without a display, pass --screenshot: the picture has a scale bar, and a bev
    or orbit camera zooms on the smoke (points removed by a stage, or labelled aerosol) with the
    whole view as an inset, unless --whole-view.

    \b
    Examples:
      smokeclean view scan.clean.pcd scan.smoke.pcd --screenshot scan.png
      smokeclean view scan.marked.pcd --color stage --camera orbit --screenshot stages.png
      smokeclean view map.pcd --color intensity --camera sensor --save-view map.view.json
      smokeclean view other.pcd --camera map.view.json --screenshot other.png --size 1920x1080
    """
    import numpy as np

    import smokeclean
    from smokeclean import render

    picture_size = parse_size(size)
    if screenshot is not None and screenshot.suffix.lower() != ".png":
        raise ConfigError(f"--screenshot must name a .png file, got {screenshot}")
    smoke_paths = [Path(p) for p in smoke]
    paths = [Path(p) for p in clouds]
    if not paths and not smoke_paths:
        raise InputError("give at least one cloud file to view")
    headless = screenshot is None and not (os.environ.get("DISPLAY")
                                           or os.environ.get("WAYLAND_DISPLAY"))
    if headless and save_view is None:
        raise InputError("no display to open a viewer on; pass --screenshot FILE.png to render "
                         "a picture headless")
    environment, smoke_clouds = [], []
    for path in paths:
        target = smoke_clouds if is_smoke_file(path) else environment
        target.append((path, smokeclean.load(path)))
    for path in smoke_paths:
        smoke_clouds.append((path, smokeclean.load(path)))
    empty = [str(p) for p, c in environment + smoke_clouds if len(c) == 0]
    if len(empty) == len(environment) + len(smoke_clouds):
        raise InputError(f"every cloud is empty (0 points): {', '.join(empty)}; nothing to draw")
    for name in empty:
        warning_line(f"{name} is empty (0 points); drawing the others")
    environment = [(p, c) for p, c in environment if len(c)]
    smoke_clouds = [(p, c) for p, c in smoke_clouds if len(c)]
    layers, legend, focus = _layers(environment, smoke_clouds, color, stage_names,
                                    intensity_field)
    positions = np.vstack([p for p, _ in layers])
    colours = np.vstack([c for _, c in layers])
    focus = None if whole_view or not focus.any() else focus
    chosen = render.frame_views(camera, positions, picture_size, focus).main
    if save_view is not None:
        render.save_view(chosen, save_view)
    if screenshot is None:
        if headless:
            info_line(f"wrote {save_view}", err=True)
            return
        render.show_interactive(layers, title=" + ".join(p.name for p in paths + smoke_paths),
                                camera=chosen, size=picture_size)
        return
    render.render_cloud(positions, colours, screenshot, camera=camera, size=picture_size,
                        legend=legend or None, point_size=point_size, focus=focus)
    info_line(f"wrote {screenshot}", err=True)


COMMANDS = [view]
