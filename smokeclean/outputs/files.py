"""The output files of one cleaned scan: their names, the checks before any work, the writing.

This is the single place that decides output names: ``<stem>.clean.pcd``, ``<stem>.smoke.pcd``,
``<stem>.weibull.png``, ``<stem>.report.json`` and, when asked, ``<stem>.marked.pcd`` and
``<stem>.png``.
"""

from __future__ import annotations

from pathlib import Path

from smokeclean.errors import OutputError
from smokeclean.pipeline import Result
from smokeclean.stages import STAGE_NAMES

SUFFIXES = {"clean": ".clean.pcd", "smoke": ".smoke.pcd", "weibull": ".weibull.png",
            "report": ".report.json", "marked": ".marked.pcd", "screenshot": ".png"}


def output_paths(input_path: Path, out_dir: Path, marked: bool = False,
                 screenshot: bool = False) -> dict[str, Path]:
    stem = input_path.name.rsplit(".", 1)[0] if "." in input_path.name else input_path.name
    wanted = {k: v for k, v in SUFFIXES.items()
              if (k != "marked" or marked) and (k != "screenshot" or screenshot)}
    return {kind: out_dir / f"{stem}{suffix}" for kind, suffix in wanted.items()}


def check_outputs(inputs: list[Path], out_dir: Path) -> None:
    """Refuse before any work: an output folder that is a file, outputs that would overwrite an
    input, and two inputs that would write the same outputs."""
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"output folder {out_dir} is a file; pass a folder with -o")
    resolved_inputs = {p.resolve() for p in inputs}
    seen: dict[Path, Path] = {}
    for path in inputs:
        for target in output_paths(path, out_dir, True, True).values():
            target = target.resolve()
            if target in resolved_inputs:
                raise OutputError(f"{path}: output {target} would overwrite an input; choose "
                                  "another -o folder")
            if target in seen and seen[target] != path.resolve():
                raise OutputError(f"{seen[target]} and {path} would both write {target.name}; "
                                  "clean them into different folders")
            seen[target] = path.resolve()


def write_outputs(result: Result, input_path: Path, out_dir: Path, *, marked: bool = False,
                  screenshot: bool = False) -> dict[str, Path]:
    """Write every output of one scan atomically; returns kind -> path."""
    from smokeclean.io import save
    from smokeclean.outputs.report import write_report
    from smokeclean.outputs.weibull_figure import write_weibull_figure

    paths = output_paths(input_path, out_dir, marked, screenshot)
    save(result.clean, paths["clean"])
    save(result.smoke, paths["smoke"])
    if marked:
        save(result.cloud.with_field("stage", result.stage), paths["marked"])
    write_weibull_figure(result, paths["weibull"], title=input_path.name)
    if screenshot:
        from smokeclean.render import render_comparison

        render_comparison(result.cloud.positions, result.stage, STAGE_NAMES,
                          paths["screenshot"])
    write_report(result, paths["report"], input_path,
                 {kind: str(path) for kind, path in paths.items()})
    return paths
