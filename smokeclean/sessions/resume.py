"""Which scans of a session a rerun can skip: those whose outputs still hold what their report
lists and whose input still holds what the report was made from, both told by content
(:mod:`smokeclean.io.content`: size, then modification time, the SHA-256 where the time moved).

A scan's report records ``made_from``: the smokeclean version, the SHA-256 of its config, whether
it drew its histogram, its input (name, size, modification time and the SHA-256 of what the
worker read; for a bag message also the topic, index and time) and, when r_min is chosen once
per second, the input of the window's first scan as that scan's own report records it. A scan
is up to date when

* its outputs are complete (every file its report lists, by content);
* version, config and histogram choice are those of this run;
* its input holds what it held (same size; same time, or else the same SHA-256);
* the window's first scan is up to date too and is the one its r_min came from;
* with temporal evidence, its window (the scans that judged it, their configs, poses and
  times) is the one planned, and each of those scans' inputs holds what the worker read of it
  (same size; same time, or else the same SHA-256), so their own verdicts are unchanged.

A set found up to date whose files' times moved (a copy of the output folder, another run
rewriting the same bytes) gets its report rewritten with the times as they are now, so the next
rerun is back to reading no file.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from smokeclean.io.content import CHANGED, MOVED, SAME

# The parts of an input's identity that only say where it was when recorded.
_WHEN = ("mtime_ns", "sha256")


def _what(identity: dict | None) -> dict | None:
    return None if identity is None else {k: v for k, v in identity.items() if k not in _WHEN}


def finished_reports(plans: list, reports: Callable[[object], Path],
                     sha256s: Callable[[list], dict]) -> dict[str, dict]:
    """Name -> report of every planned scan that is up to date (see the module docstring).

    ``reports(plan)``: where the scan's report is; ``sha256s(plans)``: the SHA-256 of those
    scans' inputs as they are now (name -> hex), asked only for inputs whose time moved."""
    from smokeclean.outputs.files import complete_report

    candidates: dict[str, tuple] = {}  # name -> (plan, report, outputs moved)
    for plan in plans:
        path = reports(plan)
        report = complete_report(path, checksums=False)
        if report is None:
            continue
        recorded = report.get("made_from") or {}
        planned = plan.made_from
        same = all(recorded.get(key) == value for key, value in planned.items()
                   if key not in ("input", "r_min_chosen_by"))
        if same and _what(recorded.get("input")) == _what(planned["input"]):
            moved = any((path.parent / record["file"]).stat().st_mtime_ns != record["mtime_ns"]
                        for record in report["outputs"].values())  # the content was checked
            candidates[plan.ref.name] = (plan, report, moved)
    by_name = {plan.ref.name: plan for plan in plans}
    check = {plan.ref.name: plan for plan, report, _ in candidates.values()
             if report["made_from"]["input"].get("mtime_ns") != plan.made_from["input"]
             .get("mtime_ns")}
    for _, report, _ in candidates.values():  # the scans that judged it, as they were read
        for read in report["made_from"].get("window_inputs", []):
            plan = by_name.get(read["scan"])
            if plan is not None and read["input"].get("mtime_ns") != \
                    plan.made_from["input"].get("mtime_ns"):
                check[plan.ref.name] = plan
    hashes = sha256s(list(check.values())) if check else {}
    inputs: dict[str, str] = {}
    for name, (plan, report, _) in candidates.items():
        inputs[name] = _input_state(report["made_from"]["input"], plan.made_from["input"],
                                    hashes.get(name))
    finished = {}
    for name, (plan, report, moved) in candidates.items():
        if inputs[name] == CHANGED or not _window_holds(plan, report, plans, candidates, inputs) \
                or not _views_hold(report, by_name, hashes):
            continue
        if moved or inputs[name] == MOVED or \
                report["made_from"].get("r_min_chosen_by") != plan.made_from.get("r_min_chosen_by"):
            report = _refreshed(reports(plan), report, plan)
        finished[name] = report
    return finished


def _input_state(recorded: dict, planned: dict, sha256: str | None) -> str:
    """SAME, MOVED or CHANGED of an input whose name and size are as recorded."""
    if recorded.get("mtime_ns") == planned.get("mtime_ns"):
        return SAME
    if sha256 is not None and sha256 == recorded.get("sha256"):
        return MOVED
    return CHANGED


def _window_holds(plan, report: dict, plans: list, candidates: dict, inputs: dict) -> bool:
    """Whether the scan's r_min came from its window's first scan as that scan is now: the
    first scan's input as the scan's report recorded it is the one the first scan's own report
    records, when that input only moved; else the one it is now."""
    chosen_by = report["made_from"].get("r_min_chosen_by")
    if plan.window_first is None or chosen_by is None:
        return plan.window_first is None and chosen_by is None
    first = plans[plan.window_first].ref.name
    state = inputs.get(first)
    if state == CHANGED:
        return False
    if state == MOVED:
        reference = candidates[first][1]["made_from"]["input"]
    else:
        reference = plan.made_from["r_min_chosen_by"]
    return _without_hash(chosen_by) == _without_hash(reference)


def _views_hold(report: dict, by_name: dict, hashes: dict) -> bool:
    """Whether every scan that judged this one (``window_inputs``: its name, and its input as
    the worker read it) holds what was read: same name and size, and the same time or else
    the same SHA-256. (Their configs and poses are in the planned ``temporal`` record.)"""
    for read in report["made_from"].get("window_inputs", []):
        plan = by_name.get(read["scan"])
        if plan is None or _what(read["input"]) != _what(plan.made_from["input"]) or \
                _input_state(read["input"], plan.made_from["input"],
                             hashes.get(read["scan"])) == CHANGED:
            return False
    return True


def _without_hash(identity: dict) -> dict:
    return {k: v for k, v in identity.items() if k != "sha256"}


def _refreshed(path: Path, report: dict, plan) -> dict:
    """The report rewritten with the times its input and outputs have now."""
    from smokeclean.io.atomic import atomic_path
    from smokeclean.io.content import file_record

    sha256 = report["made_from"]["input"].get("sha256")
    made_from = {**plan.made_from, "input": {**plan.made_from["input"], "sha256": sha256}}
    if "window_inputs" in report["made_from"]:
        made_from["window_inputs"] = report["made_from"]["window_inputs"]
    outputs = {kind: file_record(path.parent / record["file"], record["file"])
               for kind, record in report["outputs"].items()}
    report = {**report, "made_from": made_from, "outputs": outputs}
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(report, indent=2) + "\n")
    return report
