"""`smokeclean batch`: clean whole mapping sessions, velocity-coupled, in parallel, resumable."""

from __future__ import annotations

import re
from contextlib import contextmanager
from pathlib import Path

import click

from smokeclean.cli.common import (
    VERBOSE,
    config_options,
    error_line,
    guarded,
    info_line,
    resolve_config,
    stage_lines,
    verbosity,
    warning_line,
)
from smokeclean.cli.picture_options import (
    figures_option,
    require_rendering,
    screenshots_option,
    whole_view_option,
)
from smokeclean.errors import SmokecleanError
from smokeclean.workers import default_jobs


@contextmanager
def _executor(jobs: int, dask: str | None):
    """The executor the scans run on: a local worker pool for jobs > 1 (its workers die with
    this process), a Dask cluster's executor (``local`` starts a LocalCluster), or None (this
    process). Workers run their neighbour queries on one thread each, so they do not
    oversubscribe the cores."""
    if dask is not None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise SmokecleanError("--dask needs dask.distributed: pip install "
                                  "'smokeclean[dask]'") from None
        from smokeclean.filters.neighbors import set_query_threads

        cluster = None
        if dask == "local":
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            try:
                client = Client(dask, timeout="10s")
            except OSError as error:
                raise SmokecleanError(f"--dask {dask}: cannot reach the scheduler ({error})") \
                    from None
        try:
            client.run(set_query_threads, 1)
            yield client.get_executor()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    elif jobs > 1:
        from smokeclean.workers import worker_pool

        with worker_pool(jobs) as pool:
            yield pool
    else:
        yield None


@click.command("batch")
@click.argument("sessions", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("-o", "--out", "out_dir", type=click.Path(path_type=Path), required=True,
              help="Output folder; each session gets OUTDIR/<session>/ (clean/, smoke/, "
                   "reports/, summaries).")
@click.option("-j", "--jobs", type=click.IntRange(1, 512), default=None,
              help="Worker processes [default: all cores].")
@config_options
@click.option("--topic", help="PointCloud2 topic of a bag [default: its only one].")
@click.option("--poses", "poses_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Trajectory of a single session (TUM, KITTI with its times.txt, LIO-SAM "
                   "transformations.pcd, KISS-ICP _poses.npy), e.g. the KITTI odometry poses of "
                   "a velodyne/ folder, or a bag's poses (TUM).")
@click.option("--rate", "rate_hz", type=click.FloatRange(0, 1000, min_open=True),
              help="Scan rate (Hz) for sessions whose scans carry no times.")
@click.option("--force", is_flag=True, help="Redo every scan, even those up to date.")
@click.option("--drop-failed", is_flag=True,
              help="Leave a scan that failed out of clean/ [default: passed through "
                   "unchanged].")
@click.option("--no-temporal", is_flag=True,
              help="Clean each scan alone, as filter does [default: with poses, the scans "
                   "around each scan judge it too (temporal.enabled)].")
@click.option("--dask", metavar="ADDRESS|local",
              help="Run the scans on a Dask cluster (scheduler address, or 'local').")
@click.option("--marked", is_flag=True,
              help="Also write reports/<scan>.marked.<ext>: every point of the scan plus a "
                   "'stage' field (0 kept), in the scan's format (a bag's and a KITTI .bin's: "
                   "PCD); as LAS/LAZ removed points get Classification 7 (low noise).")
@figures_option(default=False)
@screenshots_option
@whole_view_option
@guarded
def batch_command(sessions, out_dir, jobs, preset, config_path, velocity_mps, intensity_field,
                  sets, topic, poses_path, rate_hz, force, drop_failed, no_temporal, dask,
                  marked, figures, screenshots, whole_view):
    """Clean whole mapping sessions: folders of scans (with poses.txt / times.txt), the KITTI
    odometry layout, or ROS bags (.bag, ROS2 folder, .mcap, the split files of one ROS1
    recording).

    Each scan's velocity comes from the session's poses (or --velocity) and sets its r_max
    (RSS distance, paper Eq. 2); an adaptive r_min is re-chosen once per second of sensor time.
    With poses and times, the scans around each scan judge it (temporal evidence: points other
    views see through are aerosol, code 14 temporal; moving people and vehicles are kept, or
    removed as code 15 moving with --set temporal.moving=remove); --no-temporal cleans each
    scan alone.
    Writes OUTDIR/<session>/clean/ and smoke/: the kept and the removed points in the session's
    own layout and formats (scans/000000.pcd with poses.txt and times.txt, velodyne/*.bin, the
    bag), each a session of its own; beside them reports/ (a report per scan, with --figures
    its .weibull.png, with --screenshots its .png) and summary.json, summary.csv, weibull.png
    (the scans' intensities, one row per intensity scale). A rerun skips scans that are up to
    date; a killed run resumes. A failed scan is reported and passed through unchanged into
    clean/ (left out with --drop-failed); the command then exits 1. Nothing is written inside
    or over an input.

    \b
    Examples:
      smokeclean batch data/session_vlp16_tunnel_smoke -o cleaned/
      smokeclean batch run1/ run2/ -o cleaned/ -j 2 --preset paper --screenshots
      smokeclean batch mission.bag -o cleaned/ --topic /os_cloud_node/points
      smokeclean batch kitti/sequences/00 --poses kitti/poses/00.txt -o cleaned/
      smokeclean batch run1/ -o /shared/cleaned --dask tcp://scheduler:8786
    """
    from smokeclean.cli.common import progress
    from smokeclean.io.atomic import check_folder_writable
    from smokeclean.outputs.files import Pictures
    from smokeclean.outputs.overlap import check_apart
    from smokeclean.sessions.batch import clean_session
    from smokeclean.sessions.discovery import discover_session, session_groups

    if no_temporal:
        sets = (*sets, "temporal.enabled=false")
    _, config = resolve_config(preset, config_path, None, sets, intensity_field)
    if screenshots:
        require_rendering("--screenshots")
    pictures = Pictures(figures, screenshots, whole_view, marked)
    groups = session_groups(sessions)
    if poses_path is not None and len(groups) > 1:
        raise SmokecleanError("--poses names the poses of one session; give one session")
    found, failed = [], []
    for group in groups:  # a session that cannot be read fails alone
        try:
            found.append(discover_session(group, poses=poses_path, topic=topic,
                                          rate_hz=rate_hz))
        except SmokecleanError as error:
            error_line(_naming(str(error), group[0]))
            failed.append(group[0])
    names = [s.name for s in found]
    if len(set(names)) != len(names):
        raise SmokecleanError(f"two sessions share a name ({', '.join(names)}); they would "
                              "write the same OUTDIR/<session>; clean them into separate folders")
    check_apart([place for session in found for place in session.inputs()],
                [("output folder", out_dir / session.name) for session in found])
    if found:
        check_folder_writable(out_dir)
    velocity = velocity_mps if velocity_mps is not None else config.range.velocity_mps
    failed_scans = 0
    jobs = jobs or default_jobs()
    with _executor(jobs, dask) as executor:
        for session in progress(found, unit=" sessions", total=len(found)):
            for note in session.notes:
                warning_line(f"{session.name}: {note}")
            try:
                with progress(range(len(session.scans)), unit=" scans",
                              total=len(session.scans), position=1) as bar:
                    run = clean_session(session, config, out_dir, velocity_mps=velocity,
                                        pictures=pictures, force=force,
                                        drop_failed=drop_failed, executor=executor,
                                        workers=jobs, advance=bar.update)
            except SmokecleanError as error:
                error_line(_naming(str(error), session.name))
                failed.append(session.root)
                continue
            for line in _grouped(session.name, _each(run.warnings)):
                warning_line(line)
            for line in _grouped(session.name, run.failed):
                error_line(line)
            failed_scans += len(run.failed)
            if run.error is not None:
                error_line(_naming(run.error, session.name))
                failed.append(session.root)
            _stage_lines(run)
            passed = (" (left out of clean/)" if drop_failed else
                      " (passed through into clean/)") if run.failed else ""
            info_line(f"{session.name}: {len(session.scans)} scans, cleaned {len(run.done)}, "
                      f"up to date {len(run.up_to_date)}, failed {len(run.failed)}{passed} -> "
                      f"{run.out.root}")
            if run.decision is not None:
                info_line(f"{session.name}: {_decision_line(run.decision)}")
            if config.temporal.enabled:
                info_line(f"{session.name}: {_temporal_line(run)}")
    _fail_with_counts(len(failed), len(groups), failed_scans)


def _stage_lines(run) -> None:
    """With -v: each scan cleaned in this run, what each of its stages saw and removed, and its
    intensity gate (from the scan's report)."""
    if verbosity() < VERBOSE:
        return
    for name in run.done:
        report = run.reports.get(name)
        if report is not None:
            info_line(f"  {name}: {report['points']} points, removed "
                      f"{report['totals']['removed']}")
            stage_lines(report["stages"], report.get("I_th"), report.get("intensity_branch"),
                        indent="    ")


def _decision_line(decision: dict) -> str:
    """What the session fixed once for all its scans."""
    sampled = len(decision["sampled_scans"])
    fixed = decision["fixed"].get("aerosol")
    if not fixed:
        return f"one decision per session: nothing fitted from {sampled} sampled scans " \
            "(no intensity, or no aerosol stage); each scan decides alone"
    applied = any(c["applied"] for c in decision.get("collapsed", []))
    gate = f", I_th {fixed['threshold']:.4g}" if "threshold" in fixed else \
        " (each scan fits its own gate on it" + (", but the collapsed stretches" if applied
                                                 else "") + ")"
    return (f"one decision per session from {sampled} scans: intensity scale "
            f"{decision['scale']}{gate}" + "".join(
                f"; the gate fell from I_th {c['session_I_th']:.4g} to {c['I_th']:.4g} on "
                f"sampled scans {c['first']} to {c['last']} (the sensor inside the aerosol: "
                + (f"its {c['scans']} scans use the session's gate)" if c["applied"] else
                   "low recall there)") for c in decision.get("collapsed", [])))


def _temporal_line(run) -> str:
    """What temporal evidence changed over the session's scans, or why it did not run."""
    if not run.temporal:
        return "temporal evidence off: the session has no pose and time for every scan " \
            "(each scan cleaned alone)"
    counts = [report["temporal"] for report in run.reports.values() if "temporal" in report]
    kept, removed, moving = (sum(c[f"{name}_points"] for c in counts)
                             for name in ("kept", "removed", "moving"))
    quiet = sum(not c["aerosol_seen"] for c in counts)
    return (f"temporal evidence over {len(counts)} scans: kept {kept} points their own "
            f"cleaning removed, removed {removed} it kept (code 14 temporal), {moving} points "
            "of moving bodies" + (" removed (code 15 moving)" if run.plans and
                                  run.plans[0].config.temporal.moving == "remove" else " kept")
            + (f"; {quiet} scans whose window's own cleaning removed nothing: no aerosol seen, "
               "none removed as aerosol there" if quiet else ""))


def _each(warnings: dict[str, list[str]]) -> list[tuple[str, str]]:
    return [(name, text) for name, texts in warnings.items() for text in texts]


def _grouped(session: str, messages) -> list[str]:
    """One line per kind of message, ``messages`` being (scan, text) pairs or a mapping scan ->
    text: ``session/scan: text`` when one scan has it, else ``session: N scans: text (first
    scan)``; texts that differ only in their numbers are one kind."""
    pairs = sorted(messages.items() if isinstance(messages, dict) else messages)
    kinds: dict[str, list[tuple[str, str]]] = {}
    for name, text in pairs:
        kinds.setdefault(re.sub(r"\d+", "#", text.replace(name, "{scan}")), []).append(
            (name, text))
    lines = []
    for group in kinds.values():
        name, text = group[0]
        lines.append(f"{session}/{name}: {text}" if len(group) == 1 else
                     f"{session}: {len(group)} scans: {text} (first {name})")
    return lines


def _naming(message: str, session) -> str:
    """``message``, prefixed with the session unless it names it already."""
    return message if str(session) in message else f"{session}: {message}"


def _fail_with_counts(failed_sessions: int, sessions: int, failed_scans: int) -> None:
    """Exit 1 with one line counting what failed (the failures' own lines are above)."""
    parts = []
    if failed_sessions:
        parts.append(f"{failed_sessions} of {sessions} sessions failed")
    if failed_scans:
        parts.append(f"{failed_scans} scans failed")
    if parts:
        raise SmokecleanError(f"{', '.join(parts)}; see the lines above and summary.csv")


COMMANDS = [batch_command]
