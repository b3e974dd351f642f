"""The output files of one cleaned scan or map: their names, the checks before any work, the
writing of a set.

This is the single place that decides output names: ``<stem>.clean.<ext>``,
``<stem>.smoke.<ext>``, ``<stem>.weibull.png``, ``<stem>.report.json`` and, when asked,
``<stem>.marked.<ext>`` and ``<stem>.png`` (``ext``: the output format, by default the input's;
the marked cloud of a KITTI ``.bin``, which holds no other field, is PCD).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from smokeclean.errors import OutputError
from smokeclean.pipeline import Result
from smokeclean.stages import STAGE_NAMES

SUFFIXES = {"clean": ".clean.{ext}", "smoke": ".smoke.{ext}", "weibull": ".weibull.png",
            "report": ".report.json", "marked": ".marked.{ext}", "screenshot": ".png"}


@dataclass(frozen=True)
class Pictures:
    """The files of a scan's set beside its clouds and report: ``figure`` the intensity figure
    (``<stem>.weibull.png``), ``screenshot`` the rendered raw | cleaned | smoke picture
    (``<stem>.png``), zoomed on the removed points unless ``whole_view``; ``marked`` (batch)
    the marked cloud (``<stem>.marked.<ext>``, :func:`marked_writer`)."""

    figure: bool = True
    screenshot: bool = False
    whole_view: bool = False
    marked: bool = False

    def record(self) -> dict:
        """As a report's ``made_from`` keeps it (``marked`` only when asked for, so the sets of
        runs before it had the option are still up to date)."""
        record = asdict(self)
        if not self.marked:
            del record["marked"]
        return record


def marked_format(ext: str) -> str:
    """The format of the marked cloud of a set written as ``ext``: the same, but PCD for a KITTI
    ``.bin`` (x, y, z and intensity only: no room for the ``stage`` field)."""
    return "pcd" if ext == "bin" else ext


def output_paths(input_path: Path, out_dir: Path, marked: bool = False,
                 screenshot: bool = False, ext: str = "pcd") -> dict[str, Path]:
    stem = input_path.name.rsplit(".", 1)[0] if "." in input_path.name else input_path.name
    wanted = {k: v for k, v in SUFFIXES.items()
              if (k != "marked" or marked) and (k != "screenshot" or screenshot)}
    exts = {kind: marked_format(ext) if kind == "marked" else ext for kind in wanted}
    return {kind: out_dir / f"{stem}{suffix.format(ext=exts[kind])}"
            for kind, suffix in wanted.items()}


def check_outputs(inputs: list[Path], out_dir: Path, also_read: list[Path] = (),
                  ext_of=lambda path: "pcd") -> None:
    """Refuse before any work: an output folder that is a file, outputs that would overwrite an
    input (or ``also_read``, e.g. a trajectory), and two inputs that would write the same
    outputs; ``ext_of(input)`` is the format its clouds are written in."""
    from smokeclean.outputs.overlap import check_apart

    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"output folder {out_dir} is a file; pass a folder with -o")
    seen: dict[Path, Path] = {}
    targets = []
    for path in inputs:
        for target in output_paths(path, out_dir, True, True, ext_of(path)).values():
            targets.append(("output", target))
            target = target.resolve()
            if target in seen and seen[target] != path.resolve():
                raise OutputError(f"{seen[target]} and {path} would both write {target.name}; "
                                  "clean them into different folders")
            seen[target] = path.resolve()
    check_apart([("the input", Path(p)) for p in [*inputs, *also_read]], output_files=targets)


def complete_report(report_path: Path, checksums: bool = True) -> dict | None:
    """The report at ``report_path`` when its set of outputs is complete: the report exists and
    every file it lists (named relative to the report's folder) is there with the recorded
    size and checksum (``checksums=False``:
    the recorded size, then modification time, the checksum read only where the time moved:
    :func:`smokeclean.io.content.compare`, enough to resume a run); else None."""
    from smokeclean.io.content import CHANGED, compare, sha256_file

    try:
        report = json.loads(Path(report_path).read_text())
        for record in report["outputs"].values():
            path = Path(report_path).parent / record["file"]
            if checksums:
                if path.stat().st_size != record["bytes"] or \
                        sha256_file(path) != record["sha256"]:
                    return None
            elif compare(record, path) == CHANGED:
                return None
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return report


def write_set(paths: dict[str, Path], clouds: dict, report: dict, *,
              files: dict | None = None) -> dict[str, Path]:
    """Write one set of outputs atomically, the report last.

    ``clouds``: kind -> Cloud; ``files``: kind -> a function writing that file (a picture, a
    mask) to a path, atomically. The old report goes first, so an interrupted rewrite never
    leaves a report beside files it does not describe; ``report`` gets ``outputs``, every file
    of the set with its size and checksum, named relative to the report's folder
    (:func:`complete_report`).
    """
    from smokeclean.io import save
    from smokeclean.io.atomic import atomic_path
    from smokeclean.io.content import file_record
    from smokeclean.tables import json_safe

    try:
        paths["report"].unlink(missing_ok=True)
    except OSError as error:
        raise OutputError(f"{paths['report']}: cannot be replaced ({error.strerror or error}); "
                          "check the folder's permissions, or choose another -o folder") from None
    for kind, cloud in clouds.items():
        save(cloud, paths[kind])
    for kind, write in (files or {}).items():
        write(paths[kind])
    folder = paths["report"].parent
    report = {**report, "outputs": {kind: file_record(paths[kind],
                                                      os.path.relpath(paths[kind], folder))
                                    for kind in [*clouds, *(files or {})]}}
    with atomic_path(paths["report"]) as tmp:
        tmp.write_text(json.dumps(json_safe(report), indent=2) + "\n")
    return paths


def partition_clouds(result, *, ext: str = "pcd", marked: bool = False) -> dict:
    """The clouds of a result's set: ``clean`` and ``smoke`` (one mask, every field), and with
    ``marked`` every point with its ``stage`` field; as LAS/LAZ its removed points also get
    Classification 7 (low noise), as PDAL and CloudCompare users expect (``ext``: the set's
    format)."""
    clouds = {"clean": result.clean, "smoke": result.smoke}
    if marked:
        clouds["marked"] = _marked(result.cloud, result.stage, ext)
    return clouds


def _marked(cloud, stage, ext: str):
    marked = cloud.with_field("stage", stage)
    if marked_format(ext) in ("las", "laz"):
        from smokeclean.io.las import mark_low_noise

        marked = mark_low_noise(marked, stage != 0)
    return marked


def marked_writer(result, ext: str):
    """``(file extension, writer)`` of the marked cloud of ``result`` written for a set of
    ``ext`` clouds (:func:`marked_format`; LAS/LAZ with Classification 7)."""
    from smokeclean.io import save

    fmt = marked_format(ext)
    return fmt, lambda path: save(_marked(result.cloud, result.stage, fmt), path)


def check_partition_writable(cloud, input_path: Path, out_dir: Path, *, ext: str = "pcd",
                             marked: bool = False) -> None:
    """Refuse before any work a set of ``cloud`` that ``ext`` cannot hold (a float intensity
    as LAS, a field name PLY refuses): the error writing it would raise at the end."""
    import numpy as np

    from smokeclean.io import check_writable

    paths = output_paths(input_path, out_dir, marked, ext=ext)
    check_writable(cloud, paths["clean"])
    if marked:
        check_writable(_marked(cloud, np.zeros(len(cloud), np.uint8), ext), paths["marked"])


def write_outputs(result: Result, input_path: Path, out_dir: Path, *, ext: str = "pcd",
                  marked: bool = False, pictures: Pictures = Pictures()) -> dict[str, Path]:
    """Write every output of one scan (:func:`write_set`) as ``ext`` clouds
    (:func:`partition_clouds`) with the ``pictures`` asked for; returns kind -> path."""
    from smokeclean.outputs.report import scan_report
    from smokeclean.outputs.weibull_figure import write_weibull_figure

    paths = output_paths(input_path, out_dir, marked, pictures.screenshot, ext)
    if not pictures.figure:
        del paths["weibull"]
    drawn = {}
    if pictures.figure:
        drawn["weibull"] = lambda path: write_weibull_figure(result, path, title=input_path.name)
    if pictures.screenshot:
        from smokeclean.render import render_comparison

        drawn["screenshot"] = lambda path: render_comparison(
            result.cloud.positions, result.stage, STAGE_NAMES, path,
            zoom=not pictures.whole_view)
    return write_set(paths, partition_clouds(result, ext=ext, marked=marked),
                     scan_report(result, input_path), files=drawn)


def write_map_outputs(result, input_path: Path, out_dir: Path, *, ext: str = "pcd",
                      marked: bool = False, trajectory: dict | None = None) -> dict[str, Path]:
    """Write a map run's outputs (:func:`write_set`) as ``ext`` clouds
    (:func:`partition_clouds`), with the intensity figure of the fit sample."""
    from smokeclean.outputs.report import map_report
    from smokeclean.outputs.weibull_figure import write_map_figure

    paths = output_paths(input_path, out_dir, marked, ext=ext)
    pictures = {"weibull": lambda path: write_map_figure(result, path, title=input_path.name)}
    return write_set(paths, partition_clouds(result, ext=ext, marked=marked),
                     map_report(result, input_path, trajectory), files=pictures)


def write_carve_outputs(result, input_path: Path, out_dir: Path, *, ext: str = "pcd",
                        marked: bool = False, source: str = "") -> dict[str, Path]:
    """Write a carved session map (:class:`smokeclean.maps.carve.CarveResult`) as a set: the
    kept and the carved points (:func:`partition_clouds`) and the report."""
    from smokeclean.outputs.report import carve_report

    paths = output_paths(input_path, out_dir, marked, ext=ext)
    del paths["weibull"]
    return write_set(paths, partition_clouds(result, ext=ext, marked=marked),
                     carve_report(result, source))
