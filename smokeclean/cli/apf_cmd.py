"""`smokeclean apf`: potential-field forces from raw and cleaned scans (the paper's Figs. 6-7)."""

from __future__ import annotations

from pathlib import Path

import click

from smokeclean.cli.common import (
    config_options,
    error_line,
    guarded,
    info_line,
    progress,
    renamed_option,
    report_failures,
    resolve_config,
)
from smokeclean.cli.eval_cmd import write_or_echo
from smokeclean.cli.picture_options import figure_option


@click.command("apf")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@config_options
@click.option("--radius", "radius_m", type=float, default=2.5, show_default=True,
              help="Influence radius r_F (m): points closer than this push the robot.")
@click.option("--gain", type=float, default=1.0, show_default=True, help="Gain k.")
@click.option("--form", type=click.Choice(("inverse", "khatib", "linear")), default="inverse",
              show_default=True,
              help="inverse: k(1/d-1/r_F)^2; khatib: k(1/d-1/r_F)/d^2; linear: k(1-d/r_F)^2.")
@click.option("--min-range", "min_range_m", type=float, default=0.0, show_default=True,
              help="Ignore points closer than this (m), e.g. the robot's own body.")
@click.option("--frame", type=click.Choice(("sensor", "world")), default="sensor",
              show_default=True, help="world: rotate forces by the session's poses.")
@click.option("--label-field", default="label", show_default=True,
              help="Ground truth: if present, also the force of the non-aerosol points.")
@click.option("--aerosol-label", "aerosol_labels", type=int, multiple=True, default=(1,),
              show_default=True)
@figure_option
@click.option("--table-format", "fmt", type=click.Choice(("md", "json")),
              help="The table's format. [default: md]")
@renamed_option("--format", "--table-format", "fmt", default="md",
                type=click.Choice(("md", "json")))
@click.option("--table", "out", type=click.Path(dir_okay=False, path_type=Path),
              metavar="FILE", help="Write the table (or JSON) to FILE instead of stdout.")
@renamed_option(("-o", "--out"), "--table", "out",
                type=click.Path(dir_okay=False, path_type=Path))
@click.option("--poses", "poses_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Trajectory of a single session (TUM, KITTI with the session's times.txt, "
                   "LIO-SAM transformations.pcd, KISS-ICP _poses.npy).")
@guarded
def apf_command(inputs, preset, config_path, velocity_mps, intensity_field, sets, radius_m,
                gain, form, min_range_m, frame, label_field, aerosol_labels, figure_path, fmt,
                out, poses_path):
    """Repulsive potential-field force per scan from the raw and the cleaned cloud (the paper's
    APF evaluation, Figs. 6-7): per-scan components, their mean and variance, and, for labelled
    clouds, the error against the force of the aerosol-free points.

    INPUTS: scan files (one sequence), folders of scans, sessions (a folder with scans/ and an
    optional poses.txt, TUM or KITTI; TUM times become the figure's time axis) or bags. A scan
    that cannot be read is reported and left out of its sequence (with its pose). --figure
    draws the force components over the scans in the form's unit, on a symmetric log axis where
    the raw force would flatten the cleaned one.

    \b
    Examples:
      smokeclean apf data/session_vlp16_tunnel_smoke --figure apf.png
      smokeclean apf data/os1-64_tunnel_smoke.pcd --radius 1.5 --form khatib
      smokeclean apf session/ --preset paper --table-format json --table apf.json
    """
    from smokeclean.analysis.apf import ApfParams, force_series
    from smokeclean.analysis.apf_text import apf_json, apf_markdown
    from smokeclean.errors import InputError
    from smokeclean.sessions.discovery import find_sessions

    params = ApfParams(radius_m, gain, form, min_range_m)
    preset, config = resolve_config(preset, config_path, velocity_mps, sets, intensity_field)
    series, outcomes = [], []
    sessions = find_sessions(inputs, poses=poses_path)
    if poses_path is not None and len(sessions) > 1:
        raise InputError("--poses names the poses of one session; give one session")
    for session in sessions:
        trajectory = session.scan_poses()
        if frame == "world" and trajectory is None:
            raise InputError(f"{session.name}: --frame world needs a session with poses "
                             "(poses.txt, or --poses FILE)")
        done = {}
        scans = progress(session.read(session.scans), unit=" scans", total=len(session.scans))
        for ref, cloud, _ in scans:
            outcome = _forces(ref, cloud, config, params, label_field, aerosol_labels)
            outcomes.append(outcome)
            if outcome.ok:
                done[ref.index] = outcome.value
            else:
                error_line(outcome.error)
        ok = sorted(done)
        if not ok:
            continue
        times = trajectory.times_s[ok] if trajectory is not None and \
            trajectory.times_s is not None else None
        rotations = trajectory.rotations[ok] if frame == "world" else None
        names = [str(session.scans[i].path or f"{session.root} scan {i}") for i in ok]
        series.append(force_series(session.name, [(name, done[i]) for name, i in zip(names, ok)],
                                   times=times, rotations=rotations))
    if series:
        text = (apf_markdown if fmt == "md" else apf_json)(series, preset, params.as_dict())
        write_or_echo(text, out)
        if figure_path is not None:
            from smokeclean.analysis.apf_plot import write_force_plot

            write_force_plot(series, figure_path, preset, params.as_dict())
            info_line(f"wrote {figure_path}", err=True)
    report_failures(outcomes, len(outcomes), "scans")


def _forces(ref, cloud, config, params, label_field, aerosol_labels):
    """The scan's forces as an Outcome, or its error (reading or cleaning it)."""
    from smokeclean.analysis.apf import scan_forces
    from smokeclean.errors import SmokecleanError
    from smokeclean.sessions.runner import Outcome

    name = str(ref.path) if ref.path is not None else ref.name
    if isinstance(cloud, SmokecleanError):
        return Outcome(name, error=str(cloud))
    try:
        return Outcome(name, scan_forces(cloud, config, params, label_field=label_field,
                                         aerosol_labels=aerosol_labels))
    except SmokecleanError as error:
        return Outcome(name, error=str(error) if name in str(error) else f"{name}: {error}")


COMMANDS = [apf_command]
