"""`smokeclean demo`: clean the bundled labelled sample and score the result against its labels."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import click

from smokeclean.cli.common import (
    guarded,
    info_line,
    intensity_field_option,
    intensity_override,
    report_failures,
    stage_lines,
    warning_line,
)

SAMPLE = "demo_hdl32_yard_dust.pcd"


def sample_path() -> Path:
    """The labelled sample that ships inside the package (a simulated HDL-32 scan of an open
    yard with dust thrown up around a vehicle)."""
    return Path(str(resources.files("smokeclean") / "data" / SAMPLE))


@click.command("demo")
@click.option("-o", "--out", "out_dir", type=click.Path(path_type=Path),
              default=Path("smokeclean-demo"), show_default=True, help="Output folder.")
@click.option("--preset", default="default", show_default=True, metavar="NAME",
              help="Preset to run (see `smokeclean presets`).")
@intensity_field_option
@guarded
def demo_command(out_dir: Path, preset: str, intensity_field: str | None):
    """Clean the bundled sample scan and print how well it did against the sample's labels.

    Writes every output of `smokeclean filter` into the output folder (and <stem>.png, the
    raw | cleaned | smoke picture, when headless rendering works).

    \b
    Examples:
      smokeclean demo
      smokeclean demo -o /tmp/demo --preset paper
    """
    from smokeclean.config import resolve
    from smokeclean.io.atomic import remove_stale_temporaries
    from smokeclean.outputs.files import Pictures, check_outputs
    from smokeclean.render import rendering_status
    from smokeclean.sessions.runner import run_each
    from smokeclean.sessions.scan_job import ScanJob, clean_scan_file

    sample = sample_path()
    name, config = resolve(preset, None, intensity_override(intensity_field))
    check_outputs([sample], out_dir)
    remove_stale_temporaries(out_dir)
    can_render, why_not = rendering_status()
    job = ScanJob(sample, out_dir, config, pictures=Pictures(screenshot=can_render))
    outcomes = list(run_each([job], clean_scan_file))
    report_failures(outcomes, 1)
    summary = outcomes[0].value
    scores = summary.scores
    info_line(f"sample: {sample.name}, {summary.points} points, {scores.aerosol} labelled "
               "aerosol")
    for warning in summary.warnings:
        warning_line(warning)
    stage_lines(summary.stages, summary.intensity_threshold, summary.intensity_branch)
    info_line(f"preset {name}: removed {summary.removed} points in "
               f"{summary.milliseconds:.0f} ms")
    info_line(f"aerosol precision {scores.precision:.3f}  recall {scores.recall:.3f}  "
               f"F1 {scores.f1:.3f}")
    info_line(f"environment kept {scores.env_kept:.2%} (within 5 m: "
               f"{scores.env_kept_near:.2%}), small objects kept {scores.objects_kept_frac:.2%}")
    for kind, path in summary.outputs.items():
        info_line(f"  {kind:<10} {path}")
    if not can_render:
        info_line(f"  no picture: {why_not}")


COMMANDS = [demo_command]
