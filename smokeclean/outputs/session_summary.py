"""What a batch run writes per session: ``summary.json`` and ``summary.csv`` (a row per scan)
and ``weibull.png`` (the intensity histogram pooled over the session's scans).

The rows come from the scans' reports, so a resumed run writes the same summary as an
uninterrupted one, and a rerun that changes nothing rewrites nothing (:func:`write_if_changed`).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from smokeclean.io.atomic import atomic_path
from smokeclean.outputs.tables import json_safe
from smokeclean.stages import KEPT, STAGE_NAMES

REMOVED_COLUMNS = [f"removed_{name}" for code, name in sorted(STAGE_NAMES.items()) if code != KEPT]
COLUMNS = ["scan", "index", "time_s", "status", "points", "removed", "velocity_mps",
           "velocity_from", "r_min_m", "r_max_m", "I_th", "intensity_branch", "milliseconds",
           *REMOVED_COLUMNS, "warnings"]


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
    row.update(status="ok", points=totals["points"], removed=totals["removed"],
               velocity_mps=report["config"]["range"]["velocity_mps"],
               velocity_from=report.get("velocity_from"), r_min_m=report["r_min_m"],
               r_max_m=report["r_max_m"], I_th=report["I_th"],
               intensity_branch=report.get("intensity_branch"),
               milliseconds=totals["milliseconds"],
               warnings="; ".join(report.get("warnings", [])))
    for column in REMOVED_COLUMNS:
        row[column] = removed_by.get(column[len("removed_"):], 0)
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
    """(summary.json, summary.csv) contents."""
    ok = [r for r in rows if r["status"] == "ok"]
    totals = {"scans": len(rows), "ok": len(ok), "failed": len(rows) - len(ok),
              "points": sum(r["points"] for r in ok), "removed": sum(r["removed"] for r in ok)}
    data = json_safe({**header, "totals": totals, "scans": rows})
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


def write_session_histogram(path: Path, reports: list[dict], title: str) -> Path:
    """The pooled intensity samples of the scans (each report's ``intensity_sample``), kept and
    removed, with the median I_th over the scans."""
    from smokeclean.outputs.weibull_figure import write_intensity_figure

    values, removed, thresholds = [], [], []
    for report in reports:
        sample = report.get("intensity_sample")
        if sample:
            values += sample["values"]
            removed += sample["removed"]
        if report.get("I_th") is not None:
            thresholds.append(report["I_th"])
    values_a = np.asarray(values, dtype=np.float64)
    threshold = float(np.median(thresholds)) if thresholds else None
    return write_intensity_figure(path, values_a if len(values_a) else None, values_a,
                                  np.asarray(removed, dtype=bool), threshold=threshold,
                                  title=f"{title}: {len(reports)} scans, median I_th")
