"""Temporal evidence in a batch run: the scans of a session with poses judge each other
(:mod:`smokeclean.temporal`).

The windows are planned up front from the trajectory (:func:`plan_windows`). The pool gets runs
of consecutive scans with a halo: the scans outside the run that some window of the run holds.
A worker reads run and halo in time order, cleans each scan once with its own plan (the same
config wherever the scan is cleaned, so a halo scan's own verdicts are those of its own run),
prepares it for the windows, judges the run's scans and writes their sets; it holds only the
scans some later window still needs (:func:`smokeclean.temporal.sliding`). Every step is
deterministic and independent of where a run starts, so after a kill the redone scans come out
byte for byte as in a run without the kill.

A scan's made-from record holds its window (the names, and a digest of its own and their poses
and times) and, once a worker has read them, the window scans' inputs with their SHA-256
(``window_inputs``), so a changed neighbour redoes the scans that see it
(:mod:`smokeclean.sessions.resume`).
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass

import numpy as np

from smokeclean.config import Config
from smokeclean.errors import SmokecleanError
from smokeclean.outputs.files import Pictures
from smokeclean.sessions.runner import Outcome
from smokeclean.sessions.source import ScanSource, SessionOutput

# Scans per run at most: the halo (the window's reach on both sides, ~30 scans at 10 Hz and
# 1.5 s) is cleaned once more for each neighbouring run, so runs are long; a worker holds only a
# window, and a run reports its scans (the progress bar) when it ends.
RUN_SCANS = 256


@dataclass(frozen=True)
class Windows:
    """The session's poses (S, 4, 4), times (S,) and each scan's window (indices)."""

    poses: np.ndarray
    times_s: np.ndarray
    windows: list[np.ndarray]

    def record(self, plans: list, index: int) -> dict:
        """What scan ``index``'s outputs are made from beyond its own input (``plans``: every
        scan's plan): each scan of its window with what its own cleaning is made from (its
        config, and the scan that chose its r_min), and a digest of its own and their poses
        and times."""
        picks = [index, *map(int, self.windows[index])]
        digest = hashlib.sha256(np.ascontiguousarray(self.poses[picks]).tobytes()
                                + np.ascontiguousarray(self.times_s[picks]).tobytes())
        return {"window": [{"scan": plans[j].ref.name,
                            **{key: plans[j].made_from[key] for key in
                               ("config_sha256", "r_min_chosen_by") if key in
                               plans[j].made_from}} for j in picks[1:]],
                "poses_sha256": digest.hexdigest()}


def plan_windows(session: ScanSource, config: Config) -> Windows | None:
    """The windows of every scan when temporal evidence is on and the session has a pose and
    a time for every scan; None otherwise (each scan is cleaned alone)."""
    from smokeclean.temporal import session_windows

    cfg = config.temporal
    times = session.scan_times()
    if not cfg.enabled or times is None or len(session.scans) < 2:
        return None
    trajectory = session.scan_poses()
    if trajectory is None or len(trajectory) != len(session.scans):
        return None
    poses = np.asarray(trajectory.poses, dtype=np.float64)
    windows = session_windows(times, poses[:, :3, 3], window_s=cfg.window_s, views=cfg.views,
                              max_distance_m=cfg.max_distance_m)
    return Windows(poses, times, windows)


@dataclass(frozen=True)
class TemporalTask:
    """A run of consecutive scans to judge and write, and the halo their windows read: the
    plans of every scan read (run and halo, ascending), their poses and times, and the windows
    of the run's scans (indices into the session)."""

    source: ScanSource  # as sent to workers (:meth:`ScanSource.for_workers`)
    plans: tuple  # ScanPlan of every scan read, ascending
    run: tuple[int, ...]  # the scans judged and written
    windows: dict[int, tuple[int, ...]]
    poses: dict[int, np.ndarray]
    times_s: dict[int, float]
    out: SessionOutput
    pictures: Pictures

    def __str__(self) -> str:
        first = next(p.ref for p in self.plans if p.ref.index == self.run[0])
        return str(first.path) if first.path is not None else f"{self.source.root} scan " \
            f"{first.index}"


def temporal_tasks(session: ScanSource, plans: list, wanted: list[int], windows: Windows,
                   out: SessionOutput, pictures: Pictures, run_scans: int | None = None,
                   workers: int = 1) -> list[TemporalTask]:
    """Runs of consecutive wanted scans, each with its halo: as few runs of at most
    ``run_scans`` (default :data:`RUN_SCANS`) as will do, a multiple of ``workers`` of them,
    of equal lengths (200 scans on two workers: two of 100, so both start at once and finish
    together; 600: four of 150, not 256, 256 and 88)."""
    reader = session.for_workers()
    tasks = []
    most = run_scans or RUN_SCANS
    workers = max(1, workers)
    runs = workers * -(-len(wanted) // (workers * most))
    size = max(1, -(-len(wanted) // max(1, runs)))
    for run in session.chunks(wanted, size):
        read = sorted({*run, *(int(j) for i in run for j in windows.windows[i])})
        tasks.append(TemporalTask(
            reader, tuple(plans[j] for j in read), tuple(run),
            {i: tuple(int(j) for j in windows.windows[i]) for i in run},
            {j: windows.poses[j] for j in read}, {j: float(windows.times_s[j]) for j in read},
            out, pictures))
    return tasks


def run_temporal_task(task: TemporalTask) -> list[Outcome]:
    """Clean run and halo, judge the run's scans from their windows, write their sets; one
    outcome per scan of the run (a scan that cannot be read or cleaned fails alone, and is
    left out of the windows that hold it)."""
    from smokeclean.pipeline import run
    from smokeclean.sessions.scan_output import write_scan
    from smokeclean.temporal import judge, prepare, sliding

    cfg = task.plans[0].config.temporal
    read = [plan.ref.index for plan in task.plans]
    position = {j: k for k, j in enumerate(read)}
    plans = dict(zip(read, task.plans))
    judged = set(task.run)
    local = [np.asarray([position[j] for j in task.windows[i]], dtype=np.int64)
             if i in judged else np.zeros(0, dtype=np.int64) for i in read]

    def enter(k: int, item):
        ref, cloud, sha256 = item
        if isinstance(cloud, SmokecleanError):
            return ref, cloud, sha256
        try:
            result = run(cloud, plans[ref.index].config, empty_ok=True)
            return ref, (result, prepare(cloud, task.poses[ref.index],
                                         task.times_s[ref.index], result, cfg)), sha256
        except SmokecleanError as error:
            return ref, error, sha256

    outcomes = []
    items = task.source.read([plan.ref for plan in task.plans])
    for _, (ref, held, sha256), views in sliding(items, local, enter):
        if ref.index not in judged:
            continue
        if isinstance(held, SmokecleanError):
            outcomes.append(Outcome(ref.name, error=str(held)))
            continue
        result, prepared = held
        usable = {read[j]: view[1][1] for j, view in views.items()
                  if isinstance(view[1], tuple)}
        temporal = judge(prepared, usable, cfg)
        window_inputs = [_read_identity(plans[read[j]], view[2]) for j, view in views.items()]
        extra = {"temporal": {**{f"{name}_points": count for name, count in
                                 temporal.changes().items()}, "views": len(usable),
                              "aerosol_seen": temporal.aerosol_seen,
                              "milliseconds": round(temporal.milliseconds, 3)}}
        made = {"window_inputs": window_inputs}
        try:
            write_scan(task.source, ref, plans[ref.index], dataclasses.replace(
                result, stage=temporal.stage), sha256, task.out, task.pictures, extra, made)
        except SmokecleanError as error:
            outcomes.append(Outcome(ref.name, error=str(error)))
            continue
        outcomes.append(Outcome(ref.name, ref.name))
    return outcomes


def _read_identity(plan, sha256: str | None) -> dict:
    """A window scan's name and input (its plan's identity with the SHA-256 of what the
    worker read)."""
    return {"scan": plan.ref.name, "input": {**plan.made_from["input"], "sha256": sha256}}
