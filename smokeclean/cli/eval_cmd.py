"""`smokeclean eval`: score filter methods against labelled clouds."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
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
    renamed_option,
    report_failures,
    result_text,
    warning_line,
)
from smokeclean.errors import SmokecleanError

ALL_METHODS = "paper,default,ror,sor,dror,dsor,lior,lidror"
TABLE_FORMATS = ("md", "csv", "json")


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
@click.option("--table-format", "fmt", type=click.Choice(TABLE_FORMATS),
              help="The table's format. [default: md]")
@renamed_option("--format", "--table-format", "fmt", default="md",
                type=click.Choice(TABLE_FORMATS))
@click.option("--table", "out", type=click.Path(dir_okay=False, path_type=Path),
              metavar="FILE", help="Write the table to FILE instead of stdout.")
@renamed_option(("-o", "--out"), "--table", "out",
                type=click.Path(dir_okay=False, path_type=Path))
@click.option("--map", "as_map", is_flag=True,
              help="Score each cloud file as a map (world frame), cleaned as `smokeclean map` "
                   "cleans it; maps are pooled apart from scans.")
@click.option("--trajectory", "trajectory_path", type=click.Path(path_type=Path),
              metavar="FILE", help="With --map: the maps' sensor trajectory (every format "
                                   "`smokeclean map --trajectory` reads). [default: none]")
@guarded
def eval_command(inputs, label_field, aerosol_labels, object_labels, methods, intensity_field,
                 near_m, fmt, out, as_map, trajectory_path):
    """Score filter methods on labelled clouds: aerosol precision, recall and F1, environment
    and small objects kept, time per scan; per file and pooled (counts summed over files).

    \b
    Each LABELLED is
      a cloud file (PCD, PLY, KITTI .bin, LAS, LAZ);
      a folder of them (every cloud file in it);
      a session (a folder with scans/ or velodyne/, or a bag): every labelled scan, each
        cleaned as `smokeclean batch` cleans it (velocity from the poses), and its map.pcd
        when labelled (cleaned as `smokeclean map` does with the session's trajectory;
        maps are pooled apart from scans);
      a session `smokeclean batch` cleaned (OUTDIR/<session>): each scan's clean/ and smoke/
        points against their labels, as the method '<preset> (batch)' (--methods does not
        apply to it).

    Positive = aerosol label; predicted positive = removed. Environment = neither aerosol nor
    object label. Counts are named *_points, shares *_share (docs/reports.md). A file or scan
    that cannot be read is reported and left out; the command then exits 1 after printing the
    table of the others.

    \b
    Examples:
      smokeclean eval data/os1-64_tunnel_smoke.pcd
      smokeclean eval data/session_vlp16_tunnel_smoke --methods default,ror --table-format csv
      smokeclean eval cleaned/session_vlp16_tunnel_smoke          # a batch run's result
      smokeclean eval scans/ --methods default,tuned.yaml --table scores.json --table-format json
      smokeclean eval dlo/dlo_map.pcd --map --trajectory dlo/kitti_traj.txt --methods default,dror
    """
    from smokeclean.analysis.evaluation import FORMATTERS, Evaluation, score_file
    from smokeclean.sessions.bag import is_bag
    from smokeclean.sessions.discovery import expand_inputs
    from smokeclean.sessions.runner import run_each

    if not near_m > 0:
        raise click.BadParameter("must be > 0", param_hint="--near")
    if trajectory_path is not None and not as_map:
        raise click.BadParameter("applies to maps: add --map", param_hint="--trajectory")
    resolved = resolve_methods(methods, intensity_override(intensity_field))
    options = {"label_field": label_field, "aerosol_labels": aerosol_labels,
               "object_labels": object_labels, "near_m": near_m}
    tasks = []
    for path in inputs:
        if (path / "summary.json").is_file() and (path / "clean").is_dir() and \
                (path / "smoke").is_dir():
            tasks.append(_Input(path, partial(_score_cleaned_session, **options)))
        elif is_bag(path) or (path / "scans").is_dir() or (path / "velodyne").is_dir():
            tasks.append(_Input(path, partial(_score_session, methods=resolved, **options)))
        elif as_map:
            tasks += [_Input(file, partial(_score_map, methods=resolved,
                                           trajectory_path=trajectory_path, **options))
                      for file in expand_inputs([path])]
        else:
            tasks += [_Input(file, partial(score_file, methods=resolved, **options))
                      for file in expand_inputs([path])]
    outcomes, scores, failed = [], [], 0
    for outcome in progress(run_each(tasks, _run_task), unit=" inputs", total=len(tasks)):
        outcomes.append(outcome)
        if not outcome.ok:
            error_line(outcome.error)
            continue
        found, errors, notes = outcome.value
        scores.extend(found)
        for line in errors:
            error_line(line)
        for line in notes:
            warning_line(line)
        failed += len(errors)
    if scores:
        raw = any(task.score.func is not _score_cleaned_session for task in tasks)
        evaluation = Evaluation.of([name for name, _ in resolved] if raw else [], scores,
                                   near_m)
        write_or_echo(FORMATTERS[fmt](evaluation), out)
    report_failures(outcomes, len(tasks))
    if failed:
        raise SmokecleanError(f"{failed} scans could not be read; see the lines above")


def _score_session(path: Path, methods, **options):
    """A session's scores: each scan cleaned with the config ``smokeclean batch`` gives it
    (velocity from the poses, r_min chosen once per second), its labelled ``map.pcd`` as
    ``smokeclean map`` cleans it with the session's trajectory."""
    from smokeclean.analysis.evaluation import score_session
    from smokeclean.io import load
    from smokeclean.maps.clean import clean_map
    from smokeclean.sessions.batch import choose_r_min, plan_session
    from smokeclean.sessions.discovery import discover_session

    session = discover_session(path)
    every = list(range(len(session.scans)))
    scan_configs = {name: {plan.ref.name: plan.config for plan in choose_r_min(
        session, plan_session(session, config, config.range.velocity_mps), every)}
        for name, config in methods}
    map_path = session.root / "map.pcd"
    positions = session.trajectory.positions_m if session.trajectory is not None else None
    return score_session(session, scan_configs,
                         map_cloud=load(map_path) if map_path.is_file() else None,
                         map_methods=methods,
                         map_run=partial(clean_map, trajectory_positions_m=positions), **options)


def _score_map(path: Path, methods, trajectory_path: Path | None, label_field: str,
               **options):
    """A labelled map's scores, each method run as ``smokeclean map`` runs it (with the
    trajectory, when given, after the same check that it is in the map's frame)."""
    from smokeclean.analysis.evaluation import load_labelled, score_cloud
    from smokeclean.maps.clean import clean_map
    from smokeclean.maps.origins import check_trajectory_covers
    from smokeclean.trajectories import read_trajectory

    cloud = load_labelled(path, label_field)
    positions = None
    if trajectory_path is not None:
        positions = read_trajectory(trajectory_path).positions_m
        check_trajectory_covers(cloud, positions, str(trajectory_path))
    return score_cloud(str(path), cloud, methods, label_field=label_field, kind="map",
                       run=partial(clean_map, trajectory_positions_m=positions), **options)


def _score_cleaned_session(path: Path, **options):
    """The scores of OUTDIR/<session> that ``smokeclean batch`` wrote, from its trees."""
    import json

    from smokeclean.analysis.evaluation import score_cleaned_session
    from smokeclean.sessions.discovery import discover_session

    summary = json.loads((path / "summary.json").read_text())
    trees = summary.get("trees", {"clean": "clean", "smoke": "smoke"})
    return score_cleaned_session(summary.get("session", path.name),
                                 f"{summary.get('preset', 'unknown')} (batch)",
                                 discover_session(path / trees["clean"]),
                                 discover_session(path / trees["smoke"]), path / "reports",
                                 **options)


@dataclass(frozen=True)
class _Input:
    """One input of eval and how it is scored (``score(path)``)."""

    path: Path
    score: Callable

    def __str__(self) -> str:
        return str(self.path)


def _run_task(task: _Input):
    """(scores, errors, notes) of one input: a file's scores, or a session's."""
    from smokeclean.analysis.evaluation import SessionScores

    value = task.score(task.path)
    if isinstance(value, SessionScores):
        return value.scores, value.errors, value.notes
    return value, [], []


COMMANDS = [eval_command]
