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
    renamed_option,
    report_failures,
    resolve_config,
    scan_pool,
    stage_lines,
    warning_line,
)
from smokeclean.cli.picture_options import (
    figures_option,
    require_rendering,
    screenshots_option,
    whole_view_option,
)

FORMAT_CHOICES = ("pcd", "ply", "bin", "las", "laz")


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
    stage_lines(summary.stages, summary.intensity_threshold, summary.intensity_branch)
    for note in summary.notes:
        info_line(f"  note: {note}")
    for warning in summary.warnings:
        warning_line(f"{summary.name}: {warning}")


@click.command("filter")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("-o", "--out", "out_dir", type=click.Path(path_type=Path), default=Path("."),
              show_default=True, help="Output folder (created if missing).")
@click.option("-j", "--jobs", type=click.IntRange(1, 512), default=1, show_default=True,
              help="Worker processes, one scan each (they stop with this command).")
@config_options
@click.option("--input-format", "input_format", type=click.Choice(FORMAT_CHOICES),
              help="Read inputs as this format whatever their extension.")
@click.option("--output-format", "output_format", type=click.Choice(FORMAT_CHOICES),
              help="Write the cleaned, smoke and marked clouds in this format. [default: each "
                   "input's own]")
@click.option("--marked", is_flag=True,
              help="Also write <stem>.marked.<ext>: every point plus a 'stage' field (0 kept); "
                   "as LAS/LAZ removed points get Classification 7 (low noise); a KITTI .bin "
                   "input's is PCD.")
@figures_option(default=True)
@screenshots_option
@whole_view_option
@renamed_option("--format", "--input-format", "input_format", type=click.Choice(FORMAT_CHOICES))
@guarded
def filter_command(inputs, out_dir, jobs, preset, config_path, velocity_mps, intensity_field,
                   sets, input_format, output_format, marked, figures, screenshots,
                   whole_view):
    """Clean LiDAR scans: remove smoke and dust, keep everything else.

    Each INPUT is a scan file (PCD, PLY, KITTI .bin, LAS or LAZ) or a folder of them (a session
    folder: its scans/ or velodyne/); a file given twice is cleaned once. For each scan writes
    into the output folder, in the scan's own format (--output-format: another),
    <stem>.clean.<ext> (kept points) and <stem>.smoke.<ext> (removed points; together they
    partition the input, every field kept, a LAS header as it was), <stem>.weibull.png
    (intensity histogram with the fitted Weibull and I_th) and <stem>.report.json (config,
    per-stage counts and times; see docs/reports.md); with --screenshots also <stem>.png
    (raw | cleaned | smoke, zoomed on the removed points).

    \b
    Examples:
      smokeclean filter scan.pcd -o out/
      smokeclean filter scans/ -o out/ -j 2 --preset paper --velocity 2.0
      smokeclean filter 000042.bin -o out/ --set doscor.radius_m=0.1 --screenshots
      smokeclean filter survey.laz -o out/ --marked
    """
    from smokeclean.io import guess_format
    from smokeclean.io.atomic import check_folder_writable, remove_stale_temporaries
    from smokeclean.outputs.files import Pictures, check_outputs
    from smokeclean.sessions.discovery import scan_files
    from smokeclean.sessions.runner import run_each
    from smokeclean.sessions.scan_job import ScanJob, clean_scan_file

    _, config = resolve_config(preset, config_path, velocity_mps, sets, intensity_field)
    files = scan_files(inputs, input_format)
    check_outputs(files, out_dir, ext_of=lambda path: output_format or guess_format(
        path, input_format))
    check_folder_writable(out_dir)
    remove_stale_temporaries(out_dir)
    if screenshots:
        require_rendering("--screenshots")
    job = partial(ScanJob, out_dir=out_dir, config=config, input_format=input_format,
                  output_format=output_format, marked=marked,
                  pictures=Pictures(figures, screenshots, whole_view))
    outcomes = []
    with scan_pool(min(jobs, len(files))) as pool:
        for outcome in progress(run_each([job(path) for path in files], clean_scan_file,
                                         executor=pool), unit=" scans", total=len(files)):
            print_outcome(outcome)
            outcomes.append(outcome)
    report_failures(outcomes, len(files))


COMMANDS = [filter_command]
