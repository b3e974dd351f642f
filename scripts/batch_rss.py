#!/usr/bin/env python
"""Resident memory of ``smokeclean batch`` over a long session: whether it grows with the
session or stays bounded by the temporal pass's sliding window.

Builds a session of ``--scans`` scans (as ``scripts/bench_batch.py`` does), runs ``smokeclean
batch`` on it (``-j``, temporal evidence unless ``--no-temporal``) and every ``--every`` seconds
reads, from /proc (Linux), the resident set of the command and of each of its worker processes,
and how many scans' reports are written. Prints one row per sample, then the peak (the sum
over processes counts the pages the forked workers share with the command once in each).

    python scripts/batch_rss.py --sensor os1-64 --scans 300
    python scripts/batch_rss.py --sensor vlp16 --scans 1000 --every 10 -j 2
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_batch import build_session


def tree_rss_mb(pid: int) -> list[float]:
    """Resident set (MB) of ``pid`` and of every process below it, largest first."""
    children: dict[int, list[int]] = {}
    for status in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = status.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(status.parent.name))
    found, todo = [], [pid]
    while todo:
        current = todo.pop()
        try:
            for line in Path(f"/proc/{current}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    found.append(int(line.split()[1]) / 1024)
        except OSError:
            continue
        todo.extend(children.get(current, []))
    return sorted(found, reverse=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sensor", default="os1-64")
    parser.add_argument("--scans", type=int, default=300)
    parser.add_argument("--distinct", type=int, default=10)
    parser.add_argument("--aerosol", default="smoke+dust")
    parser.add_argument("-j", "--jobs", default="2")
    parser.add_argument("--every", type=float, default=5.0, help="seconds between samples")
    parser.add_argument("--no-temporal", action="store_true")
    args = parser.parse_args(argv)

    from smokeclean.tables import markdown_table

    with tempfile.TemporaryDirectory() as tmp:
        session = build_session(Path(tmp) / "session", args.sensor, args.scans, args.distinct,
                                args.aerosol)
        out = Path(tmp) / "out"
        command = [sys.executable, "-m", "smokeclean", "batch", str(session), "-o", str(out),
                   "-j", args.jobs, *(["--no-temporal"] if args.no_temporal else [])]
        started = time.perf_counter()
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        rows = []
        while process.poll() is None:
            rss = tree_rss_mb(process.pid)
            done = len(list((out / "session" / "reports").glob("*.report.json")))
            if rss:
                rows.append([f"{time.perf_counter() - started:.0f}", str(done),
                             f"{rss[0]:.0f}", f"{sum(rss):.0f}", str(len(rss))])
            time.sleep(args.every)
        error = process.stderr.read().decode()
        if process.returncode != 0:
            raise SystemExit(f"{' '.join(command)} failed:\n{error[-2000:]}")
    print(f"smokeclean batch -j {args.jobs}{' --no-temporal' if args.no_temporal else ''} on "
          f"{args.scans} {args.sensor} scans ({args.aerosol}), "
          f"{time.perf_counter() - started:.0f} s\n")
    print(markdown_table(["s", "scans written", "largest process MB", "all processes MB",
                          "processes"], rows, [True, True, True, True, True]))
    print(f"\npeak: largest process {max(float(r[2]) for r in rows):.0f} MB, all processes "
          f"{max(float(r[3]) for r in rows):.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
