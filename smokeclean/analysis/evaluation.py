"""Scoring filter methods on labelled clouds: per file and pooled (counts summed over files),
and the tables of the result (markdown, CSV, JSON)."""

from __future__ import annotations

import csv
import io
import json
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smokeclean import tables
from smokeclean.analysis.metrics import NEAR_M, Counts, count, pooled


@dataclass
class Score:
    """One method on one file (``file``) or pooled over files (``file`` = "pooled"; "pooled
    maps" for the maps among them, ``kind`` ``map``)."""

    method: str
    file: str
    counts: Counts
    milliseconds: list[float]
    kind: str = "scan"

    @property
    def ms_median(self) -> float:
        return float(np.median(self.milliseconds)) if self.milliseconds else math.nan

    def row(self) -> dict:
        out = {"file": self.file, "method": self.method, "scans": len(self.milliseconds)}
        out.update(self.counts.record())
        out["ms_per_scan"] = self.ms_median
        return out


@dataclass
class Evaluation:
    methods: list[str]
    files: list[str]
    per_file: list[Score]
    pooled: list[Score]
    near_m: float = NEAR_M

    @classmethod
    def of(cls, methods: Sequence[str], per_file: list[Score],
           near_m: float = NEAR_M) -> Evaluation:
        """Pool per-file scores: counts summed per method, the times kept; scans and maps
        apart (a map's points are not a scan's)."""
        files = list(dict.fromkeys(s.file for s in per_file))
        methods = list(dict.fromkeys([*methods, *(s.method for s in per_file)]))
        totals = []
        for kind, name in (("scan", "pooled"), ("map", "pooled maps")):
            for m in methods:
                group = [s for s in per_file if s.method == m and s.kind == kind]
                if group or (kind == "scan" and not any(s.method == m for s in per_file)):
                    totals.append(Score(m, name, pooled(s.counts for s in group),
                                        [ms for s in group for ms in s.milliseconds], kind))
        return cls(methods, files, per_file, totals, near_m)


def score_cloud(file_name: str, cloud, methods: Sequence[tuple[str, object]], *,
                label_field: str = "label", aerosol_labels: Sequence[int] = (1,),
                object_labels: Sequence[int] = (2,), near_m: float = NEAR_M,
                run: Callable | None = None, kind: str = "scan") -> list[Score]:
    """Every method's Score on one cloud. ``methods`` are (name, Config) pairs (resolve presets
    first, so the timing excludes config resolution); ``run(cloud, config) -> Result`` defaults
    to :func:`smokeclean.pipeline.run`; ``kind`` is ``scan`` or ``map`` (pooled apart). Each
    run is timed with ``time.perf_counter``; I/O and the one-off imports of the filters'
    dependencies are not part of it."""
    from smokeclean.pipeline import preload

    if run is None:
        from smokeclean.pipeline import run
    preload()
    labels = cloud.column(label_field, "pass --label-field with the name of the ground-truth "
                          "field")
    if len(cloud) == 0:  # an empty cloud counts nothing and removes nothing
        return [Score(name, file_name, Counts(), [], kind) for name, _ in methods]
    positions = cloud.positions
    scores = []
    for name, config in methods:
        started = time.perf_counter()
        result = run(cloud, config)
        ms = (time.perf_counter() - started) * 1e3
        counts = count(labels, result.smoke_mask, positions, aerosol_labels=aerosol_labels,
                       object_labels=object_labels, near_m=near_m)
        scores.append(Score(name, file_name, counts, [ms], kind))
    return scores


def load_labelled(path, label_field: str = "label"):
    """The cloud file ``path``, refused when it has no ``label_field``."""
    from smokeclean.errors import MissingFieldError
    from smokeclean.io import load

    cloud = load(path)
    if not cloud.has(label_field):
        raise MissingFieldError(label_field, cloud.field_names,
                                f"{path} carries no ground truth; pass --label-field NAME")
    return cloud


def score_file(path, methods: Sequence[tuple[str, object]], *, label_field: str = "label",
               **options) -> list[Score]:
    """:func:`score_cloud` on the labelled cloud file ``path`` (a task for the runner)."""
    return score_cloud(str(path), load_labelled(path, label_field), methods,
                       label_field=label_field, **options)


@dataclass
class SessionScores:
    """What scoring one session gave: the scores (a row per scan and method, and the map's),
    the scans that could not be read (one line each) and notes (what was left out)."""

    scores: list[Score]
    errors: list[str]
    notes: list[str]


def score_session(session, scan_configs: dict[str, dict], *, label_field: str = "label",
                  map_cloud=None, map_methods: Sequence[tuple[str, object]] = (),
                  map_run: Callable | None = None, **options) -> SessionScores:
    """Every method on every labelled scan of ``session`` (a
    :class:`~smokeclean.sessions.source.ScanSource`), each scan with its own config
    (``scan_configs``: method -> scan name -> Config, as ``smokeclean batch`` plans them), and
    ``map_methods`` on ``map_cloud`` when it is labelled, cleaned by ``map_run(cloud, config)``
    (kind ``map``).
    Unlabelled scans are left out with a note; none labelled is an InputError."""
    from smokeclean.errors import InputError, SmokecleanError

    scores, errors, unlabelled = [], [], 0
    for ref, cloud, _ in session.read(session.scans):
        if isinstance(cloud, SmokecleanError):
            errors.append(str(cloud))
            continue
        if not cloud.has(label_field):
            unlabelled += 1
            continue
        for name, configs in scan_configs.items():
            scores += score_cloud(f"{session.name}/{ref.name}", cloud, [(name, configs[ref.name])],
                                  label_field=label_field, **options)
    notes = [f"{session.name}: {unlabelled} of {len(session.scans)} scans carry no "
             f"'{label_field}' field; left out"] if unlabelled else []
    if unlabelled == len(session.scans) and not errors:
        raise InputError(f"{session.root}: no scan carries a '{label_field}' field; pass "
                         "--label-field NAME")
    if map_cloud is not None and len(map_cloud) and map_cloud.has(label_field):
        scores += score_cloud(f"{session.name}/map.pcd", map_cloud, map_methods,
                              label_field=label_field, run=map_run, kind="map", **options)
    return SessionScores(scores, errors, notes)


def score_cleaned_session(name: str, method: str, kept_session, removed_session,
                          reports_dir: Path, *, label_field: str = "label", aerosol_labels=(1,),
                          object_labels=(2,), near_m: float = NEAR_M) -> SessionScores:
    """The scores of a session ``smokeclean batch`` cleaned: each scan's kept points (in
    ``kept_session``, its ``clean/`` tree) and removed points (``removed_session``, ``smoke/``)
    against their labels, under ``method``, with each scan's run time from its report in
    ``reports_dir``. A scan missing from ``smoke/`` (it failed in the run) is left out with a
    note."""
    from smokeclean.cloud import Cloud
    from smokeclean.errors import InputError, SmokecleanError

    removed_by_name = {ref.name: ref for ref in removed_session.scans}
    scores, errors, left_out = [], [], []
    for ref, kept, _ in kept_session.read(kept_session.scans):
        if ref.name not in removed_by_name:
            left_out.append(ref.name)
            continue
        try:
            if isinstance(kept, SmokecleanError):
                raise kept
            removed = removed_session.read_one(removed_by_name[ref.name])
            for part in (kept, removed):
                part.column(label_field, "pass --label-field with the name of the ground-truth "
                                         "field")
            if kept.field_names != removed.field_names:
                raise InputError(f"{name}: scan {ref.name} has other fields in clean/ than in "
                                 "smoke/")
        except SmokecleanError as error:
            errors.append(str(error))
            continue
        both = Cloud({n: np.concatenate([kept.fields[n], removed.fields[n]])
                      for n in kept.field_names})
        mask = np.r_[np.zeros(len(kept), bool), np.ones(len(removed), bool)]
        counts = count(both.column(label_field), mask, both.positions,
                       aerosol_labels=aerosol_labels, object_labels=object_labels,
                       near_m=near_m)
        scores.append(Score(method, f"{name}/{ref.name}", counts,
                            _report_milliseconds(reports_dir / f"{ref.name}.report.json")))
    notes = [f"{name}: {len(left_out)} scans failed in the batch run and were not cleaned "
             f"(first {left_out[0]}); left out"] if left_out else []
    return SessionScores(scores, errors, notes)


def _report_milliseconds(report_path: Path) -> list[float]:
    try:
        return [float(json.loads(report_path.read_text())["totals"]["milliseconds"])]
    except (OSError, ValueError, KeyError, TypeError):
        return []


def evaluate(clouds: Iterable[tuple[str, object]], methods: Sequence[tuple[str, object]], *,
             near_m: float = NEAR_M, **options) -> Evaluation:
    """Score every method on every (name, Cloud), one cloud at a time (a generator keeps memory
    to one cloud); ``options`` go to :func:`score_cloud`."""
    methods = list(methods)
    per_file = [score for name, cloud in clouds
                for score in score_cloud(name, cloud, methods, near_m=near_m, **options)]
    return Evaluation.of([name for name, _ in methods], per_file, near_m)


# ---- formatting (strings only; the CLI writes them) -------------------------------------------

def _fmt(value: float, kind: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if kind == "pct":
        return f"{100 * value:.2f}"
    if kind == "ms":
        return f"{value:.1f}"
    return f"{value:.3f}"


MD_COLUMNS = (("method", "method", "text"), ("aerosol pts", "aerosol_points", "int"),
              ("P", "precision", "ratio"), ("R", "recall", "ratio"), ("F1", "f1", "ratio"),
              ("env kept %", "environment_kept_share", "pct"),
              ("env <{near} m kept %", "environment_near_kept_share", "pct"),
              ("objects kept %", "objects_kept_share", "pct"), ("ms/scan", "ms_per_scan", "ms"))


def markdown_table(scores: Sequence[Score], near_m: float = NEAR_M, with_file: bool = False) -> str:
    """An aligned markdown table, one row per score."""
    columns = ([("file", "file", "text")] if with_file else []) + list(MD_COLUMNS)
    header = [title.format(near=f"{near_m:g}") for title, _, _ in columns]
    rows = []
    for score in scores:
        row = score.row()
        cells = []
        for _, key, kind in columns:
            value = row[key]
            cells.append(str(value) if kind in ("text", "int") else _fmt(value, kind))
        rows.append(cells)
    return tables.markdown_table(header, rows, [kind != "text" for _, _, kind in columns])


def to_markdown(ev: Evaluation) -> str:
    parts = []
    if len(ev.files) > 1:
        parts.append(f"Per file ({len(ev.files)} files)\n")
        parts.append(markdown_table(ev.per_file, ev.near_m, with_file=True))
        parts.append("")
    maps = any(s.kind == "map" for s in ev.pooled)
    parts.append(f"Pooled over {len(ev.files)} file{'s' if len(ev.files) != 1 else ''} "
                 "(counts summed; ms/scan is the median" +
                 ("; maps pooled apart from scans)\n" if maps else ")\n"))
    parts.append(markdown_table(ev.pooled, ev.near_m, with_file=maps))
    return "\n".join(parts) + "\n"


def _rows(ev: Evaluation) -> list[dict]:
    return [s.row() for s in ev.per_file] + [s.row() for s in ev.pooled]


def to_csv(ev: Evaluation) -> str:
    rows = _rows(ev)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]) if rows else ["file", "method"],
                            lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v)
                         for k, v in row.items()})
    return buffer.getvalue()


def to_json(ev: Evaluation) -> str:
    data = {
        "files": ev.files,
        "methods": ev.methods,
        "near_m": ev.near_m,
        "per_file": [s.row() for s in ev.per_file],
        "pooled": [s.row() for s in ev.pooled],
        "definitions": {
            "precision": "TP / (TP + FP), null when nothing is removed",
            "recall": "TP / (TP + FN), null when there is no aerosol",
            "f1": "2 TP / (2 TP + FP + FN), 1.0 when there is no aerosol and nothing is removed",
            "environment_kept_share": "kept environment points / environment points",
            "environment_near_kept_share": f"the same within {ev.near_m:g} m of the sensor",
            "objects_kept_share": "kept small-object points / small-object points",
            "*_points": "a count of points",
            "pooled": "counts summed over files, ratios taken once",
            "ms_per_scan": "median wall time of the pipeline run, I/O excluded",
        },
    }
    return json.dumps(tables.json_safe(data), indent=2) + "\n"


FORMATTERS = {"md": to_markdown, "csv": to_csv, "json": to_json}
