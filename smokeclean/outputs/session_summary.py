"""What a batch run writes per session: ``summary.json`` and ``summary.csv`` (a row per scan)
and ``weibull.png`` (the intensity histogram pooled over the session's scans, one row per
intensity scale: range-compensated scans, I r^2, are on another scale than the rest).

The rows come from the scans' reports, so a resumed run writes the same summary as an
uninterrupted one, and a rerun that changes nothing rewrites nothing (:func:`write_if_changed`).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from smokeclean import __version__
from smokeclean.io.atomic import atomic_path
from smokeclean.outputs.schema import BATCH_SUMMARY, schema_tag
from smokeclean.stages import KEPT, STAGE_NAMES
from smokeclean.tables import json_safe

# Each column names its unit: counts of points end in _points, shares (0 to 1) in _share.
REMOVED_COLUMNS = {f"removed_{name}_points": name for code, name in sorted(STAGE_NAMES.items())
                   if code != KEPT}
COLUMNS = ["scan", "index", "time_s", "status", "points", "removed_points", "removed_share",
           "velocity_mps",
           "velocity_from", "r_min_m", "r_max_m", "intensity_field", "I_th", "intensity_branch",
           "milliseconds", *REMOVED_COLUMNS, "temporal_views", "temporal_kept_points",
           "temporal_removed_points", "temporal_moving_points", "temporal_aerosol_seen",
           "warnings"]


def summary_row(name: str, index: int, time_s: float | None, report: dict | None,
                error: str | None) -> dict:
    """One scan's row: from its report, or its error when it failed."""
    row = dict.fromkeys(COLUMNS)
    row.update(scan=name, index=index, time_s=time_s)
    if report is None:
        row["status"] = f"failed: {error}"
        return row
    totals = report["totals"]
    removed_by = report.get("removed_by", {})
    row.update(status="ok", points=totals["points"], removed_points=totals["removed"],
               removed_share=totals["removed"] / totals["points"] if totals["points"] else 0.0,
               velocity_mps=report["config"]["range"]["velocity_mps"],
               velocity_from=report.get("velocity_from"), r_min_m=report["r_min_m"],
               r_max_m=report["r_max_m"], intensity_field=report.get("intensity_field"),
               I_th=report["I_th"],
               intensity_branch=report.get("intensity_branch"),
               milliseconds=totals["milliseconds"],
               warnings="; ".join(report.get("warnings", [])))
    for column, stage in REMOVED_COLUMNS.items():
        row[column] = removed_by.get(stage, 0)
    temporal = report.get("temporal")
    if temporal is not None:  # what the scans around it changed (kept, removed, moving)
        row.update(temporal_views=temporal["views"],
                   temporal_kept_points=temporal["kept_points"],
                   temporal_removed_points=temporal["removed_points"],
                   temporal_moving_points=temporal["moving_points"],
                   temporal_aerosol_seen=temporal["aerosol_seen"])
    return row


def write_if_changed(path: Path, text: str) -> bool:
    """Write ``text`` atomically unless the file already holds exactly it; True if written."""
    try:
        if path.read_text() == text:
            return False
    except (OSError, UnicodeDecodeError):
        pass
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return True


def summary_texts(header: dict, rows: list[dict]) -> tuple[str, str]:
    """(summary.json, summary.csv) contents; the JSON follows schema
    :data:`~smokeclean.outputs.schema.BATCH_SUMMARY`."""
    ok = [r for r in rows if r["status"] == "ok"]
    totals = {"scans": len(rows), "ok": len(ok), "failed": len(rows) - len(ok),
              "points": sum(r["points"] for r in ok),
              "removed_points": sum(r["removed_points"] for r in ok)}
    judged = [r for r in ok if r["temporal_views"] is not None]
    if judged:
        totals["temporal"] = {"scans": len(judged), **{
            f"{name}_points": sum(r[f"temporal_{name}_points"] for r in judged)
            for name in ("kept", "removed", "moving")},
            "no_aerosol_scans": sum(not r["temporal_aerosol_seen"] for r in judged)}
    data = json_safe({"schema": schema_tag(BATCH_SUMMARY), "smokeclean_version": __version__,
                      **header, "totals": totals, "scans": rows})
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return _one_scan_per_line(data) + "\n", buffer.getvalue()


def _one_scan_per_line(data: dict) -> str:
    """The summary as JSON, indented, with each scan's row on one line (json's indenting
    encoder is pure Python: a thousand rows of nested fields took a third of a second)."""
    head = json.dumps({k: v for k, v in data.items() if k != "scans"}, indent=2)
    rows = ",\n".join("    " + json.dumps(row) for row in data["scans"])
    return head[:-2] + (',\n  "scans": [\n' + rows + "\n  ]\n}" if rows else
                        ',\n  "scans": []\n}')


# Values of each scan's intensity sample kept in its report, for the session figure.
SAMPLE_SIZE = 256


def intensity_sample(result) -> dict | None:
    """What the session figure pools from one scan: up to SAMPLE_SIZE evenly spaced values of
    those its threshold stage saw, on that stage's scale (I, or I r^2 when it range-compensated:
    ``range_compensated``), whether the stage removed each, how many it saw (``of``) and its
    name; None when no threshold stage saw a point."""
    from smokeclean.outputs.weibull_figure import stage_values

    stage = result.threshold_stage()
    scaled = stage_values(result)
    if stage is None or not len(stage.candidates) or scaled is None:
        return None
    values, compensated = scaled
    candidates = stage.candidates
    picks = candidates[np.linspace(0, len(candidates) - 1,
                                   min(SAMPLE_SIZE, len(candidates))).astype(int)]
    return {"values": [float(v) for v in values[picks]],
            "removed": [bool(v) for v in result.stage[picks] == stage.code],
            "of": len(candidates), "range_compensated": compensated, "stage": stage.name}


def _threshold_details(report: dict) -> dict:
    """The details of the report's threshold stage (``aerosol`` or ``intensity``), or {}."""
    from smokeclean.pipeline import THRESHOLD_STAGES

    for entry in report.get("stages", []):
        if entry.get("name") in THRESHOLD_STAGES:
            return entry.get("details") or {}
    return {}


def session_plots(reports: list[dict]) -> list:
    """One :class:`~smokeclean.outputs.weibull_figure.IntensityPlot` per intensity scale of the
    scans (I, then I r^2): their pooled samples, the median of their I_th and of their lowest
    modes' edges. A sample written before samples named their scale holds I; its scan's I_th
    counts only when that scan's threshold was on I too."""
    from smokeclean.outputs.weibull_figure import SCALE_LABELS, IntensityPlot, mode_edge_of

    groups: dict[bool, dict] = {}
    for report in reports:
        sample = report.get("intensity_sample")
        if not sample:
            continue
        details = _threshold_details(report)
        compensated = bool(sample.get("range_compensated", False))
        group = groups.setdefault(compensated, {"values": [], "removed": [], "of": 0,
                                                "points": 0, "scans": 0, "thresholds": [],
                                                "edges": [], "stages": set()})
        group["values"] += sample["values"]
        group["removed"] += sample["removed"]
        group["of"] += int(sample.get("of", len(sample["values"])))
        group["points"] += int(report.get("points", 0))
        group["scans"] += 1
        group["stages"].add(sample.get("stage", "threshold"))
        if bool(details.get("range_compensated", False)) == compensated:
            if report.get("I_th") is not None:
                group["thresholds"].append(float(report["I_th"]))
            if mode_edge_of(details) is not None:
                group["edges"].append(mode_edge_of(details))
    plots = []
    for compensated in sorted(groups):
        group = groups[compensated]
        thresholds = group["thresholds"]
        spread = f", {min(thresholds):.4g} to {max(thresholds):.4g}" \
            if len(thresholds) > 1 and min(thresholds) < max(thresholds) else ""
        scale = "I r²" if compensated else "I"
        plots.append(IntensityPlot(
            np.asarray(group["values"], dtype=np.float64),
            np.asarray(group["removed"], dtype=bool), group["of"], group["points"],
            threshold=float(np.median(thresholds)) if thresholds else None,
            mode_edge=float(np.median(group["edges"])) if group["edges"] else None,
            xlabel=SCALE_LABELS[compensated], label=f"{group['scans']} scans on {scale}",
            removed_label=f"removed by {'/'.join(sorted(group['stages']))}",
            threshold_note=f" (median of {len(thresholds)} scans{spread})"))
    return plots


def write_session_histogram(path: Path, reports: list[dict], title: str) -> Path:
    """The session figure (``weibull.png``): a row per intensity scale (:func:`session_plots`),
    each with its own I_th, saying how many values it draws of how many."""
    from smokeclean.outputs.weibull_figure import write_figure

    plots = session_plots(reports)
    note = (f"each scan's report keeps up to {SAMPLE_SIZE} evenly spaced values of those its "
            "threshold stage saw" if plots else "")
    return write_figure(path, plots, f"{title}: {len(reports)} scans", note)
