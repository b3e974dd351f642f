"""Cleaning whole sessions: plan each scan (velocity, r_min), skip what is up to date, run the
rest in chunks on a process pool or a Dask cluster, collect what each scan's report says, and
complete the session's ``clean/`` and ``smoke/`` trees.

Each scan's outputs are a set written as a whole, the report last: its kept and removed points
in the trees (:meth:`ScanSource.scan_parts`; for a bag message, which points it lost),
``reports/<stem>.report.json`` and, when asked, ``reports/<stem>.weibull.png`` and
``reports/<stem>.png``. The report records what the set was made from (:func:`made_from`): the
input's identity, the scan's config, its pictures and the scan that chose its r_min. A scan is
up to date when its set is complete and was made from the same things
(:mod:`smokeclean.sessions.resume`), so a rerun redoes exactly the scans whose input, config or
pictures changed, and a run killed at any moment resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smokeclean import __version__
from smokeclean.config import Config
from smokeclean.errors import SmokecleanError
from smokeclean.outputs.files import Pictures
from smokeclean.sessions.runner import Outcome
from smokeclean.sessions.scan_output import write_scan
from smokeclean.sessions.source import TREES, ScanRef, ScanSource, SessionOutput
from smokeclean.sessions.velocity import once_per_second, scan_velocities_mps

# A session's scans get no picture unless asked (the session has its own figure).
NO_FIGURE = Pictures(figure=False)
# Scans per task: enough to amortise dispatch, few enough to keep every worker busy.
CHUNK_SCANS = 8


@dataclass(frozen=True)
class ScanPlan:
    """How one scan is cleaned: its config (velocity set; r_min fixed when it was chosen for the
    scan's one-second window) and what its outputs must have been made from."""

    ref: ScanRef
    velocity_mps: float
    velocity_from: str
    window_first: int | None  # the scan whose ranges choose r_min, None when not adaptive
    config: Config
    made_from: dict
    session_gate: dict | None = None  # the collapsed stretch whose gate the scan runs with


@dataclass(frozen=True)
class ScanTask:
    """Consecutive scans of one session for one worker; ``str()`` names the first."""

    source: ScanSource  # as sent to workers (:meth:`ScanSource.for_workers`)
    plans: tuple[ScanPlan, ...]
    out: SessionOutput
    pictures: Pictures

    def __str__(self) -> str:
        first = self.plans[0].ref
        return str(first.path) if first.path is not None else f"{self.source.root} scan " \
            f"{first.index}"


@dataclass
class SessionRun:
    """What a batch run did to one session."""

    session: ScanSource
    out: SessionOutput
    plans: list[ScanPlan]
    done: list[str] = field(default_factory=list)
    up_to_date: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    warnings: dict[str, list[str]] = field(default_factory=dict)  # scan -> its report's
    reports: dict[str, dict] = field(default_factory=dict)  # scan -> its report, when it has one
    drop_failed: bool = False  # leave failed scans out of clean/
    temporal: bool = False  # the scans were judged by the scans around them
    decision: dict | None = None  # what was fixed once for the session (session_fit)
    error: str | None = None  # why the session's summary or trees could not be written


def config_digest(config: Config | dict) -> str:
    """SHA-256 of the config's options (a Config, or its ``to_dict()``)."""
    options = config if isinstance(config, dict) else config.to_dict()
    text = json.dumps(options, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def made_from(session: ScanSource, ref: ScanRef, options: dict, window_first: ScanRef | None,
              pictures: Pictures) -> dict:
    """The record a scan's report keeps of its inputs (see the module docstring); ``options``
    is the scan's ``config.to_dict()``."""
    record = {"smokeclean_version": __version__, "input": session.identity(ref),
              "config_sha256": config_digest(options), "pictures": pictures.record()}
    if window_first is not None:
        record["r_min_chosen_by"] = session.identity(window_first)
    return record


def plan_session(session: ScanSource, config: Config, velocity_mps: float,
                 pictures: Pictures = NO_FIGURE,
                 own: dict[str, tuple[Config, dict]] | None = None) -> list[ScanPlan]:
    """Per scan: velocity from the trajectory (or ``velocity_mps``), the scan that chooses its
    r_min (once per second of sensor time, when r_min is adaptive) and its made-from record
    (with temporal evidence, its window: :mod:`smokeclean.sessions.temporal_pass`). ``own``:
    scan name -> (the config that scan runs instead of ``config``, what its report says of it):
    the session's gate on a collapsed stretch (:func:`~smokeclean.sessions.session_fit.
    stretch_configs`).

    ``config`` here has no velocity or r_min of the scan yet; r_min is filled in by
    :func:`choose_r_min` for the scans that will run."""
    from smokeclean.sessions.temporal_pass import plan_windows

    refs = session.scans
    times = session.scan_times()
    windows = plan_windows(session, config)
    if session.trajectory is not None and times is not None:
        velocities = scan_velocities_mps(session.trajectory.times_s,
                                         session.trajectory.positions_m, times)
        source = "poses"
    else:
        velocities, source = np.full(len(refs), velocity_mps), "--velocity"
    adaptive = config.range.split and config.range.min_range_m is None and times is not None
    firsts = once_per_second(times) if adaptive else [None] * len(refs)
    own = own or {}
    options = {id(config): config.to_dict()} | {id(c): c.to_dict() for c, _ in own.values()}
    plans = []
    for ref, velocity, first in zip(refs, velocities, firsts):
        velocity = round(float(velocity), 6)
        base, gate = own.get(ref.name, (config, None))
        scan_config = dataclasses.replace(
            base, range=dataclasses.replace(base.range, velocity_mps=velocity))
        options[id(base)]["range"]["velocity_mps"] = velocity
        window_first = refs[first] if first is not None else None
        plans.append(ScanPlan(ref, velocity, source, None if first is None else int(first),
                              scan_config,
                              made_from(session, ref, options[id(base)], window_first,
                                        pictures),
                              gate))
    if windows is not None:  # what the scans that judge each scan are made from
        for plan in plans:
            plan.made_from["temporal"] = windows.record(plans, plan.ref.index)
    return plans


def choose_r_min(session: ScanSource, plans: list[ScanPlan],
                 wanted: list[int]) -> list[ScanPlan]:
    """Fix r_min for the ``wanted`` scans: the adaptive r_min of their window's first scan,
    read once per window (paper Sec. III-A: re-chosen once per second). When that scan cannot
    be read, the scans of its window choose their own r_min."""
    from smokeclean.pipeline import adaptive_r_min

    chosen: dict[int, float | None] = {}
    out = list(plans)
    for i in wanted:
        first = plans[i].window_first
        if first is None:
            continue
        if first not in chosen:
            try:
                cloud = session.read_one(session.scans[first])
                chosen[first] = adaptive_r_min(cloud, plans[first].config)
            except SmokecleanError:
                chosen[first] = None
        cfg = plans[i].config
        out[i] = dataclasses.replace(plans[i], config=dataclasses.replace(
            cfg, range=dataclasses.replace(cfg.range, min_range_m=chosen[first])))
    return out


def tasks_for(session: ScanSource, plans: list[ScanPlan], wanted: list[int],
              out: SessionOutput, pictures: Pictures,
              chunk: int = CHUNK_SCANS) -> list[ScanTask]:
    """Runs of at most ``chunk`` consecutive wanted scans, one task each."""
    reader = session.for_workers()
    return [ScanTask(reader, tuple(plans[i] for i in run), out, pictures)
            for run in session.chunks(wanted, chunk)]


def run_task(task: ScanTask) -> list[Outcome]:
    """Clean and write every scan of the task; one outcome per scan (a bad scan fails alone)."""
    from smokeclean.pipeline import run

    outcomes = []
    plans = {plan.ref.index: plan for plan in task.plans}
    for ref, cloud, sha256 in task.source.read([plan.ref for plan in task.plans]):
        plan = plans[ref.index]
        if isinstance(cloud, SmokecleanError):
            outcomes.append(Outcome(ref.name, error=str(cloud)))
            continue
        try:
            result = run(cloud, plan.config, empty_ok=True)
            write_scan(task.source, ref, plan, result, sha256, task.out, task.pictures)
        except SmokecleanError as error:
            outcomes.append(Outcome(ref.name, error=str(error)))
            continue
        outcomes.append(Outcome(ref.name, ref.name))
    return outcomes


def _folders(tree: Path) -> list[Path]:
    """``tree`` and the folders in it, but the scratch folders of writes in progress."""
    if not tree.is_dir():
        return []
    return [tree, *(path for path in tree.rglob("*") if path.is_dir() and ".tmp-" not in
                    str(path.relative_to(tree)))]


def _read_report(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def clean_session(session: ScanSource, config: Config, out_root: Path, *, velocity_mps: float,
                  pictures: Pictures = NO_FIGURE, force: bool = False, drop_failed: bool = False,
                  executor=None, workers: int = 1,
                  advance=lambda count: None) -> SessionRun:
    """Clean every scan of ``session`` that is not up to date into ``out_root/<name>/``, then
    write its summary, histogram and (for a bag) the cleaned bag, in which a scan that failed
    is passed through unchanged (left out with ``drop_failed``). ``advance(n)`` is called as
    scans finish (for a progress bar); ``workers`` is how many processes ``executor`` runs
    tasks on (the temporal runs are cut in a multiple of it). A scan that fails is in
    ``run.failed``; when the session's own files cannot be written, ``run.error`` says why."""
    from smokeclean.io.atomic import remove_stale_temporaries
    from smokeclean.sessions.resume import finished_reports
    from smokeclean.sessions.runner import run_each
    from smokeclean.sessions.session_fit import session_decision
    from smokeclean.sessions.temporal_pass import (
        plan_windows,
        run_temporal_task,
        temporal_tasks,
    )

    out = SessionOutput(out_root / session.name)
    for folder in (out.root, out.reports, *(folder for kind in TREES
                                           for folder in _folders(out.tree(kind)))):
        remove_stale_temporaries(folder)
    given = config
    config, decision, own = session_decision(session, config, out.reports / "session.json",
                                             config_digest(config), executor,
                                             lambda: _preload(given))
    plans = plan_session(session, config, velocity_mps, pictures, own)
    run = SessionRun(session, out, plans, drop_failed=drop_failed, decision=decision)
    finished = {} if force else finished_reports(
        plans, lambda plan: out.report(plan.ref),
        lambda stale: session.sha256s([plan.ref for plan in stale]))
    wanted = [i for i, p in enumerate(plans) if p.ref.name not in finished]
    run.up_to_date = list(finished)
    advance(len(run.up_to_date))
    windows = plan_windows(session, config)
    if windows is not None and wanted:
        halo = sorted({int(j) for i in wanted for j in windows.windows[i]} - set(wanted))
        plans = choose_r_min(session, plans, sorted({*wanted, *halo}))
        tasks = temporal_tasks(session, plans, wanted, windows, out, pictures,
                               workers=workers if executor is not None else 1)
        work = run_temporal_task
    else:
        plans = choose_r_min(session, plans, wanted)
        tasks, work = tasks_for(session, plans, wanted, out, pictures), run_task
    run.temporal = windows is not None
    if wanted and executor is not None:
        _preload(config)
    for outcome in run_each(tasks, work, executor=executor):
        task = outcome.item
        names = [plan.ref.name for plan in task.plans] if windows is None else \
            [session.scans[i].name for i in task.run]
        scans = outcome.value if outcome.ok else [Outcome(name, error=outcome.error)
                                                  for name in names]
        for scan in scans:
            if scan.ok:
                run.done.append(scan.item)
            else:
                run.failed[scan.item] = scan.error
        advance(len(names))
    try:
        _write_summary(run, given, finished)
        _write_cleaned(run)
    except SmokecleanError as error:
        run.error = str(error)
    return run


def _preload(config: Config) -> None:
    """Import what cleaning and writing need (the stages ``config`` enables) before the worker
    processes fork, so each does not pay the imports."""
    import smokeclean.outputs.files  # noqa: F401
    import smokeclean.outputs.report  # noqa: F401
    import smokeclean.outputs.session_summary  # noqa: F401
    import smokeclean.sessions.scan_output  # noqa: F401
    from smokeclean.pipeline import preload

    if config.temporal.enabled:
        import smokeclean.temporal  # noqa: F401
    preload(config)


def _write_summary(run: SessionRun, config: Config, finished: dict[str, dict]) -> None:
    """summary.json, summary.csv and the session histogram; ``finished``: the reports of the
    scans found up to date (the others are read back from disk, all kept in ``run.reports``)."""
    from smokeclean.outputs.session_summary import (
        summary_row,
        summary_texts,
        write_if_changed,
        write_session_histogram,
    )

    session, out = run.session, run.out
    reports, rows = [], []
    for plan in run.plans:
        ref = plan.ref
        report = None if ref.name in run.failed else finished.get(ref.name) or \
            _read_report(out.report(ref))
        if report is not None:
            reports.append(report)
            run.reports[ref.name] = report
            if report.get("warnings"):
                run.warnings[ref.name] = list(report["warnings"])
        rows.append(summary_row(ref.name, ref.index, ref.time_s, report,
                                run.failed.get(ref.name, "no report")))
    trees = {kind: str(session.tree_root(out.tree(kind)).relative_to(out.root))
             for kind in TREES}
    header = {"session": session.name, **session.describe(), "trees": trees,
              "preset": config.base, "config_sha256": config_digest(config),
              "notes": list(session.notes),
              "failed_scans": "dropped" if run.drop_failed else "passed through",
              "temporal_evidence": run.temporal, "session_decision": run.decision}
    json_text, csv_text = summary_texts(header, rows)
    changed = write_if_changed(out.root / "summary.json", json_text)
    changed |= write_if_changed(out.root / "summary.csv", csv_text)
    figure = out.root / "weibull.png"
    if changed or not figure.exists():
        write_session_histogram(figure, reports, session.name)


def _write_cleaned(run: SessionRun) -> None:
    """Complete the ``clean/`` and ``smoke/`` trees (:meth:`ScanSource.write_cleaned`), again
    only when the input or a scan's outputs changed; a failed scan is passed through unchanged
    into ``clean/`` (or left out)."""
    from smokeclean.outputs.session_summary import write_if_changed

    session, out = run.session, run.out
    reports = [run.reports.get(p.ref.name) for p in run.plans]
    files = [path for role, path in session.inputs() if role != "the scan" and path.is_file()]
    made = {"input": [session.identity(ref) for ref in session.scans[:1]],
            "files": [[path.name, path.stat().st_size, path.stat().st_mtime_ns]
                      for path in files],
            "scans": [None if r is None else {kind: record["sha256"] for kind, record in
                                              r["outputs"].items()} for r in reports],
            "failed_scans": "dropped" if run.drop_failed else "passed through"}
    ledger = out.reports / "trees.json"
    if all(path.exists() for path in session.cleaned_paths(out)) and \
            _read_report(ledger) == made:
        return
    session.write_cleaned(out, set(run.failed), run.drop_failed)
    write_if_changed(ledger, json.dumps(made, indent=2) + "\n")
