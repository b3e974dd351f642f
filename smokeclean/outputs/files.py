"""The output files of one cleaned scan: their names, the checks before any work, the writing.

This is the single place that decides output names: ``<stem>.clean.pcd``, ``<stem>.smoke.pcd``,
``<stem>.weibull.png``, ``<stem>.report.json`` and, when asked, ``<stem>.marked.pcd`` and
``<stem>.png``.
"""

from __future__ import annotations

import hashlib
import json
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


def file_record(path: Path) -> dict:
    """What identifies a written file: its name, size, modification time and SHA-256."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    stat = path.stat()
    return {"file": path.name, "bytes": stat.st_size, "mtime_ns": stat.st_mtime_ns,
            "sha256": digest.hexdigest()}


def complete_report(report_path: Path, checksums: bool = True) -> dict | None:
    """The report at ``report_path`` when its set of outputs is complete: the report exists and
    every file it lists is beside it with the recorded size and checksum (``checksums=False``:
    size and modification time, which is enough to resume a run); else None."""
    try:
        report = json.loads(Path(report_path).read_text())
        for record in report["outputs"].values():
            path = Path(report_path).with_name(record["file"])
            stat = path.stat()
            if stat.st_size != record["bytes"]:
                return None
            if checksums and file_record(path)["sha256"] != record["sha256"]:
                return None
            if not checksums and stat.st_mtime_ns != record["mtime_ns"]:
                return None
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return report


def write_outputs(result: Result, input_path: Path, out_dir: Path, *, marked: bool = False,
                  screenshot: bool = False, figure: bool = True, made_from: dict | None = None,
                  extra: dict | None = None) -> dict[str, Path]:
    """Write every output of one scan atomically, the report last; returns kind -> path.

    The old report goes first, so an interrupted rewrite never leaves a report beside files it
    does not describe; the new report lists every file of the set with its size and checksum
    (:func:`complete_report`), ``made_from`` (what the set was made from, for resuming) and the
    ``extra`` entries. ``figure=False`` leaves out the Weibull figure.
    """
    from smokeclean.io import save
    from smokeclean.outputs.report import write_report
    from smokeclean.outputs.weibull_figure import write_weibull_figure

    paths = output_paths(input_path, out_dir, marked, screenshot)
    if not figure:
        del paths["weibull"]
    paths["report"].unlink(missing_ok=True)
    save(result.clean, paths["clean"])
    save(result.smoke, paths["smoke"])
    if marked:
        save(result.cloud.with_field("stage", result.stage), paths["marked"])
    if figure:
        write_weibull_figure(result, paths["weibull"], title=input_path.name)
    if screenshot:
        from smokeclean.render import render_comparison

        render_comparison(result.cloud.positions, result.stage, STAGE_NAMES,
                          paths["screenshot"])
    records = {kind: file_record(path) for kind, path in paths.items() if kind != "report"}
    write_report(result, paths["report"], input_path, records, made_from, extra)
    return paths
