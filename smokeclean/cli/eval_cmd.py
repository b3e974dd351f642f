"""`smokeclean eval`: score filter methods against labelled clouds."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import click

from smokeclean.cli.common import (
    error_line,
    guarded,
    info_line,
    intensity_field_option,
    intensity_override,
    progress,
    report_failures,
    result_text,
)

ALL_METHODS = "paper,default,ror,sor,dror,dsor,lior,lidror"


def resolve_methods(text: str, overrides: dict | None = None) -> list[tuple[str, object]]:
    """"paper,default,my.yaml" -> [(name, Config)]; a YAML path is named after its stem;
    ``overrides`` apply to every method."""
    from smokeclean.config import PRESETS, resolve

    methods = []
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        if item in PRESETS:
            methods.append(resolve(item, None, overrides))
        elif item.endswith((".yaml", ".yml")):
            _, config = resolve(None, item, overrides)
            methods.append((Path(item).stem, config))
        else:
            raise click.BadParameter(f"unknown method '{item}'; choose from {', '.join(PRESETS)} "
                                     "or give a YAML config path", param_hint="--methods")
    if not methods:
        raise click.BadParameter("no method given", param_hint="--methods")
    return methods


def write_or_echo(text: str, out: Path | None) -> None:
    """``text`` to stdout, or atomically to ``out`` with a line saying so on stderr."""
    if out is None:
        result_text(text, nl=False)
        return
    from smokeclean.io.atomic import atomic_path

    with atomic_path(out) as tmp:
        tmp.write_text(text)
    info_line(f"wrote {out}", err=True)


@click.command("eval")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--label-field", default="label", show_default=True,
              help="Per-point ground-truth field.")
@click.option("--aerosol-label", "aerosol_labels", type=int, multiple=True, default=(1,),
              show_default=True, help="Label value of aerosol points (repeatable).")
@click.option("--object-label", "object_labels", type=int, multiple=True, default=(2,),
              show_default=True, help="Label value of small-object points (repeatable).")
@click.option("--methods", default=ALL_METHODS, show_default=True,
              help="Comma-separated presets, or YAML config paths.")
@intensity_field_option
@click.option("--near", "near_m", type=float, default=5.0, show_default=True,
              help="Near-field radius (m) for 'env kept within'.")
@click.option("--format", "fmt", type=click.Choice(("md", "csv", "json")), default="md",
              show_default=True)
@click.option("-o", "--out", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the table here instead of stdout.")
@guarded
def eval_command(inputs, label_field, aerosol_labels, object_labels, methods, intensity_field,
                 near_m, fmt, out):
    """Score filter methods on labelled clouds: aerosol precision, recall and F1, environment
    and small objects kept, time per scan; per file and pooled (counts summed over files).

    A folder means every .pcd/.ply/.bin in it. Positive = aerosol label; predicted positive =
    removed. Environment = neither aerosol nor object label. A file that cannot be read is
    reported and left out; the command then exits 1 after printing the table of the others.

    \b
    Examples:
      smokeclean eval data/os1-64_tunnel_smoke.pcd
      smokeclean eval data/session_vlp16_tunnel_smoke/scans --methods default,ror --format csv
      smokeclean eval scans/ --methods default,tuned.yaml -o scores.json --format json
    """
    from smokeclean.analysis.evaluation import FORMATTERS, Evaluation, score_file
    from smokeclean.sessions.discovery import expand_inputs
    from smokeclean.sessions.runner import run_each

    if not near_m > 0:
        raise click.BadParameter("must be > 0", param_hint="--near")
    resolved = resolve_methods(methods, intensity_override(intensity_field))
    files = expand_inputs(inputs)
    task = partial(score_file, methods=resolved, label_field=label_field,
                   aerosol_labels=aerosol_labels, object_labels=object_labels, near_m=near_m)
    outcomes, scores = [], []
    for outcome in progress(run_each(files, task), unit=" files", total=len(files)):
        outcomes.append(outcome)
        if outcome.ok:
            scores.extend(outcome.value)
        else:
            error_line(outcome.error)
    if scores:
        evaluation = Evaluation.of([name for name, _ in resolved], scores, near_m)
        write_or_echo(FORMATTERS[fmt](evaluation), out)
    report_failures(outcomes, len(files), "files")


COMMANDS = [eval_command]
