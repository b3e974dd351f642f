#!/usr/bin/env python
"""Throughput of ``smokeclean batch`` on whole sessions, whole process (start, reading, cleaning,
writing), against a peer doing the same job in the same run.

A session of ``--scans`` scans is built per sensor: ``--distinct`` simulated scans of a drift
with ``--aerosol`` (realistic intensities), repeated under new names, with TUM poses at 10 Hz
and 1.2 m/s.
Then, each timed as a subprocess:

* ``smokeclean batch --no-temporal`` (default preset, each scan alone, ``-j`` all cores);
* ``smokeclean batch`` (default preset with temporal evidence, as it runs on a session with
  poses): scans per second (the session repeats a few scans under new names along a straight
  drive, so the temporal decision sees an odd world; what is timed is its cost);
* the same command again: the rerun of a finished session, as a fraction of the first run;
* ``smokeclean batch --dask local``: scans per second on a local Dask cluster;
* each of ``--jobs`` (e.g. ``1,2``) in turn for the first three;
* the peer: one Python process that reads each scan with Open3D, runs
  ``remove_radius_outlier(6, 0.15)`` and writes the kept and removed points as PCD.

    python scripts/bench_batch.py                       # vlp16 and os1-64, 300 scans each
    python scripts/bench_batch.py --sensors vlp16 --scans 600
    python scripts/bench_batch.py --sensors vlp16 --scans 1000 --no-dask --no-peer
    python scripts/bench_batch.py --scans 200 --jobs 1,2 --no-peer

Wall seconds and scans per second, and the CPU time of the command and its workers per scan
(steadier than wall time on a shared machine).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PEER = """
import sys, pathlib
from smokeclean._open3d import open3d
o3d = open3d()
out = pathlib.Path(sys.argv[2]); out.mkdir(parents=True, exist_ok=True)
for path in sorted(pathlib.Path(sys.argv[1]).glob("*.pcd")):
    cloud = o3d.t.io.read_point_cloud(str(path))
    legacy = cloud.to_legacy()
    _, kept = legacy.remove_radius_outlier(nb_points=6, radius=0.15)
    o3d.t.io.write_point_cloud(str(out / (path.stem + ".clean.pcd")), cloud.select_by_index(kept))
    o3d.t.io.write_point_cloud(str(out / (path.stem + ".smoke.pcd")),
                               cloud.select_by_index(kept, invert=True))
"""


def build_session(folder: Path, sensor: str, scans: int, distinct: int,
                  aerosol: str = "smoke+dust") -> Path:
    import smokeclean
    from smokeclean.sim import simulate_scan
    from smokeclean.trajectories import Trajectory, write_poses

    (folder / "scans").mkdir(parents=True)
    sources = []
    for seed in range(distinct):
        path = folder / f"source{seed}.pcd"
        smokeclean.save(simulate_scan(sensor, "tunnel", aerosol, seed=seed), path)
        sources.append(path)
    for i in range(scans):
        shutil.copyfile(sources[i % distinct], folder / "scans" / f"{i:06d}.pcd")
    for path in sources:
        path.unlink()
    times = np.arange(scans) / 10.0
    poses = np.tile(np.eye(4), (scans, 1, 1))
    poses[:, 0, 3] = 1.2 * times
    write_poses(Trajectory(poses, times), folder / "poses.txt", "tum")
    return folder


def timed(command: list[str]) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the process and its workers) of one subprocess."""
    before = os.times()
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    after = os.times()
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr[-2000:]}")
    return seconds, (after.children_user - before.children_user + after.children_system
                     - before.children_system)


def peak_rss_mb() -> float:
    """The largest resident set of any one process this script has waited for so far (the
    batch processes and, through them, their workers), in MB."""
    import resource

    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sensors", default="vlp16,os1-64")
    parser.add_argument("--scans", type=int, default=300)
    parser.add_argument("--distinct", type=int, default=10)
    parser.add_argument("--aerosol", default="smoke+dust",
                        help="the sessions' aerosol (smoke+dust: the drone's dust around the "
                             "sensor, the heaviest case)")
    parser.add_argument("--jobs", default="",
                        help="comma-separated -j values to time (default: the command's own, "
                             "every core)")
    parser.add_argument("--no-dask", action="store_true")
    parser.add_argument("--no-peer", action="store_true",
                        help="leave out the peer (the slowest run by far)")
    args = parser.parse_args(argv)

    from smokeclean.tables import markdown_table

    smokeclean = [sys.executable, "-m", "smokeclean"]
    jobs = [j.strip() for j in args.jobs.split(",") if j.strip()] or [None]
    rows = []

    def row(sensor: str, run: str, wall_cpu: tuple[float, float], note: str = "",
            rate: bool = True) -> None:
        wall, cpu = wall_cpu
        rows.append([sensor, run, f"{args.scans / wall:.1f}" if rate else "", f"{wall:.2f}",
                     f"{1e3 * cpu / args.scans:.0f}", note])
        print(" | ".join(rows[-1]), file=sys.stderr, flush=True)  # as it comes, on a long run

    with tempfile.TemporaryDirectory() as tmp:
        for sensor in args.sensors.split(","):
            session = build_session(Path(tmp) / sensor / "session", sensor, args.scans,
                                    args.distinct, args.aerosol)
            for j in jobs:
                flag, name = (["-j", j], f"-j {j}") if j else ([], "all cores")
                out = Path(tmp) / sensor / f"out-j{j}"
                alone = timed([*smokeclean, "batch", str(session), "-o", str(out) + "-alone",
                               "--no-temporal", *flag])
                row(sensor, f"smokeclean batch --no-temporal (each scan alone, {name})", alone)
                first = timed([*smokeclean, "batch", str(session), "-o", str(out), *flag])
                rerun = timed([*smokeclean, "batch", str(session), "-o", str(out), *flag])
                row(sensor, f"smokeclean batch (default, temporal evidence, {name})", first,
                    f"{first[0] / alone[0]:.2f} x the time of --no-temporal; peak RSS of one "
                    f"process so far {peak_rss_mb():.0f} MB")
                row(sensor, "smokeclean batch, rerun of the finished session", rerun,
                    f"{100 * rerun[0] / first[0]:.1f} % of the first run", rate=False)
            if not args.no_dask:
                dask = timed([*smokeclean, "batch", str(session), "-o",
                              str(Path(tmp) / sensor / "out-dask"), "--dask", "local"])
                row(sensor, "smokeclean batch --dask local", dask)
            if args.no_peer:
                continue
            peer = timed([sys.executable, "-c", PEER, str(session / "scans"),
                          str(Path(tmp) / sensor / "peer")])
            row(sensor, "peer: Open3D read + ROR(6, 0.15) + write, one process", peer)
    print(f"Batch throughput, {args.scans}-scan sessions (tunnel, {args.aerosol}), whole process "
          "(start, read, clean, write)\n")
    print(markdown_table(["sensor", "run", "scans/s", "wall s", "CPU ms/scan", "note"], rows,
                         [False, False, True, True, True, False]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
