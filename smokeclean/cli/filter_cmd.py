"""`smokeclean filter`: clean scans with a preset or config, write clean/smoke/figure/report."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import click

from smokeclean.cli.common import (
    config_options,
    error_line,
    guarded,
    info_line,
    progress,
    report_failures,
    resolve_config,
    warning_line,
)
from smokeclean.cli.picture_options import (
    figures_option,
    require_rendering,
    screenshots_option,
    whole_view_option,
)

FORMAT_CHOICES = ("pcd", "ply", "bin")


def summary_line(summary) -> str:
    """``name: N points, removed M (p %: stage k, ...) in T ms -> clean file``."""
    by_stage = ", ".join(f"{k} {v}" for k, v in summary.removed_by.items()) or "none"
    share = 100 * summary.removed / summary.points if summary.points else 0.0
    return (f"{summary.name}: {summary.points} points, removed {summary.removed} "
            f"({share:.2f} %: {by_stage}) in {summary.milliseconds:.0f} ms -> "
            f"{summary.outputs['clean']}")


def print_outcome(outcome) -> None:
    """One line per scan (an error line for a failed one), then its notes and warnings."""
    if not outcome.ok:
        error_line(outcome.error)
        return
    summary = outcome.value
    info_line(summary_line(summary))
    for note in summary.notes:
        info_line(f"  note: {note}")
    for warning in summary.warnings:
        warning_line(f"{summary.name}: {warning}")


@click.command("filter")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("-o", "--out", "out_dir", type=click.Path(path_type=Path), default=Path("."),
              show_default=True, help="Output folder (created if missing).")
@config_options
@click.option("--format", "input_format", type=click.Choice(FORMAT_CHOICES),
              help="Read inputs as this format whatever their extension.")
@click.option("--marked", is_flag=True,
              help="Also write <stem>.marked.pcd: every point plus a 'stage' field (0 kept).")
@figures_option(default=True)
@screenshots_option
@whole_view_option
@guarded
def filter_command(inputs, out_dir, preset, config_path, velocity_mps, intensity_field, sets,
                   input_format, marked, figures, screenshots, whole_view):
    """Clean LiDAR scans: remove smoke and dust, keep everything else.

    For each INPUT (PCD, PLY or KITTI .bin) writes into the output folder
    <stem>.clean.pcd (kept points), <stem>.smoke.pcd (removed points; together they
    partition the input, every field kept), <stem>.weibull.png (intensity histogram with
    the fitted Weibull and I_th) and <stem>.report.json (config, per-stage counts and times);
    with --screenshots also <stem>.png (raw | cleaned | smoke, zoomed on the removed points).

    \b
    Examples:
      smokeclean filter scan.pcd -o out/
      smokeclean filter scans/*.pcd -o out/ --preset paper --velocity 2.0
      smokeclean filter scan.bin -o out/ --set doscor.radius_m=0.1 --screenshots
    """
    from smokeclean.io.atomic import check_folder_writable, remove_stale_temporaries
    from smokeclean.outputs.files import Pictures, check_outputs
    from smokeclean.sessions.runner import run_each
    from smokeclean.sessions.scan_job import ScanJob, clean_scan_file

    _, config = resolve_config(preset, config_path, velocity_mps, sets, intensity_field)
    check_outputs(list(inputs), out_dir)
    check_folder_writable(out_dir)
    remove_stale_temporaries(out_dir)
    if screenshots:
        require_rendering("--screenshots")
    job = partial(ScanJob, out_dir=out_dir, config=config, input_format=input_format,
                  marked=marked, pictures=Pictures(figures, screenshots, whole_view))
    outcomes = []
    for outcome in progress(run_each([job(path) for path in inputs], clean_scan_file),
                            unit=" scans", total=len(inputs)):
        print_outcome(outcome)
        outcomes.append(outcome)
    report_failures(outcomes, len(inputs))


COMMANDS = [filter_command]
