#!/usr/bin/env python
"""Where `default`'s time goes on one scan: CPU time per step of the pipeline, per scan kind.

Each step is a function of the pipeline, timed exclusively (a step's time leaves out the steps
it calls) in CPU seconds of this process, with one thread per k-d tree query so the figures add
up; medians over ``--repeats`` runs after a warm-up. The scans are those of
``scripts/bench_speed.py``: simulated tunnel scans with smoke and dust (velodyne model, seed 0)
and the first real snow and dust frames of ``../shared/data`` when present.

    python scripts/profile_scan.py                      # every kind, 7 repeats
    python scripts/profile_scan.py --kinds vlp16,real-snow --repeats 15
    python scripts/profile_scan.py --instructions   # instructions per run (callgrind)

CPU time is steadier than wall time on a shared machine; ``--instructions`` counts the
instructions of one run per kind under ``valgrind --tool=callgrind``, the same whatever else
the machine runs (about a minute per kind; docs/profile.md).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ["SMOKECLEAN_QUERY_THREADS"] = "1"

import numpy as np  # noqa: E402

REAL = Path(__file__).resolve().parents[2] / "shared" / "data"
SIMULATED = ("vlp16", "os1-64", "os0-128")
# (module, function, step): the functions timed, in the order the steps are listed
STEPS = [
    ("smokeclean.pipeline", "prepare", "prepare: positions, valid points, spherical coordinates"),
    ("smokeclean.stages.aerosol", "_compensates", "gate: photon-signal test (range profile)"),
    ("smokeclean.stages.aerosol", "_reference", "gate: the surfaces' reference intensity"),
    ("smokeclean.stages.aerosol", "_gate", "gate: histogram, modes, Weibull fit"),
    ("smokeclean.filters.neighbors", "kdtree", "k-d tree build"),
    ("smokeclean.filters.aerosol", "direction_tree", "direction tree build"),
    ("smokeclean.filters.radius", "azimuth_ratios", "alpha: 1-nn of 500 sampled points"),
    ("smokeclean.filters.aerosol", "nearest_others",
     "k-nn queries of the candidates (and samples)"),
    ("smokeclean.filters.aerosol", "local_extent", "thickness: eigenvalues of the neighbourhoods"),
    ("smokeclean.filters.aerosol", "_around", "direction queries (in front, seen through)"),
    ("smokeclean.filters.aerosol", "resolve_seeds", "components and join"),
]


class StepClock:
    """Wraps functions so each call adds its exclusive CPU time to its step."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.stack: list[float] = []

    def wrap(self, fn, step: str):
        def timed(*args, **kwargs):
            self.stack.append(0.0)
            started = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent = time.process_time() - started
                inner = self.stack.pop()
                self.seconds[step] = self.seconds.get(step, 0.0) + spent - inner
                if self.stack:
                    self.stack[-1] += spent
        return timed


def install(clock: StepClock) -> list[str]:
    """Wrap every STEPS function wherever a module of the package holds it; the steps found."""
    import importlib

    modules = [importlib.import_module(m) for m in (
        "smokeclean.pipeline", "smokeclean.stages.aerosol", "smokeclean.filters.aerosol",
        "smokeclean.filters.radius", "smokeclean.filters.neighbors")]
    found = []
    for module_name, name, step in STEPS:
        original = getattr(importlib.import_module(module_name), name, None)
        if original is None:
            continue
        wrapped = clock.wrap(original, step)
        for module in modules:
            if getattr(module, name, None) is original:
                setattr(module, name, wrapped)
        found.append(step)
    return found


def scans(kinds: list[str], real: Path):
    import smokeclean
    from smokeclean.sim import simulate_scan

    for kind in kinds:
        if kind in SIMULATED:
            yield kind, simulate_scan(kind, "tunnel", "smoke+dust", seed=0,
                                      intensity_model="velodyne")
        else:
            frames = sorted((real / kind).glob("*.pcd"))
            if frames:
                yield kind, smokeclean.load(frames[0])
            else:
                print(f"{kind}: skipped, {real / kind} holds no frames", file=sys.stderr)


def instrumented_run(kind: str, real: Path, preset: str) -> None:
    """Under callgrind (started with instrumentation off): one warm-up run, then one run with
    the instrumentation switched on (``callgrind_control -i``), so the count leaves out the
    start, the imports and the reading."""
    import subprocess

    from smokeclean.config import resolve
    from smokeclean.pipeline import preload, run

    _, config = resolve(preset)
    preload()
    [(_, cloud)] = list(scans([kind], real))
    run(cloud, config)
    subprocess.run(["callgrind_control", "-i", "on", str(os.getpid())], capture_output=True)
    time.sleep(0.5)  # callgrind reads the command between basic blocks
    run(cloud, config)
    subprocess.run(["callgrind_control", "-i", "off", str(os.getpid())], capture_output=True)


def _millions(annotated: str, pattern: str) -> float:
    """The instructions [millions] of the ``callgrind_annotate`` lines matching ``pattern``."""
    import re

    return sum(int(m.group(1).replace(",", "")) for m in re.finditer(
        r"^\s*([\d,]+) \([^)]*\)\s+\S*" + pattern, annotated, re.M)) / 1e6


def instructions(kinds: list[str], real: Path, preset: str) -> list[list[str]]:
    """Rows (kind, M instructions per run, of which in k-d tree queries and builds) of one run
    per kind under ``valgrind --tool=callgrind``."""
    import subprocess
    import tempfile

    rows = []
    for kind in kinds:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "callgrind.out"
            subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no",
                            f"--callgrind-out-file={out}", sys.executable, __file__,
                            "--instrumented-run", kind, "--real", str(real), "--preset",
                            preset], check=True, capture_output=True)
            text = subprocess.run(["callgrind_annotate", str(out)], check=True,
                                  capture_output=True, text=True).stdout

        totals = [_millions(text, pattern) for pattern in
                  ("PROGRAM TOTALS", r".*query_single_point", r".*build\(ckdtree")]
        rows.append([kind, *(f"{t:.0f}" for t in totals)])
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kinds", default="vlp16,os1-64,os0-128,real-snow,real-dust")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--preset", default="default")
    parser.add_argument("--real", type=Path, default=REAL,
                        help="folder with real-snow/ and real-dust/ (default ../shared/data)")
    parser.add_argument("--instructions", action="store_true",
                        help="count instructions per run with valgrind's callgrind instead")
    parser.add_argument("--instrumented-run", metavar="KIND", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    if args.instrumented_run:
        instrumented_run(args.instrumented_run, args.real, args.preset)
        return 0

    from smokeclean.tables import markdown_table

    if args.instructions:
        print(f"`{args.preset}`, millions of instructions per run (callgrind), one query "
              "thread\n")
        print(markdown_table(["scan", "whole run", "k-d tree queries", "k-d tree builds"],
                             instructions(kinds, args.real, args.preset),
                             [False, True, True, True]))
        return 0

    from smokeclean.config import resolve
    from smokeclean.pipeline import preload, run
    from smokeclean.tables import markdown_table

    _, config = resolve(args.preset)
    preload()
    clock = StepClock()
    steps = install(clock)
    kinds, columns, totals = [], [], []
    for kind, cloud in scans(kinds, args.real):
        run(cloud, config)
        per_run, whole = [], []
        for _ in range(args.repeats):
            clock.seconds = {}
            started = time.process_time()
            run(cloud, config)
            whole.append(time.process_time() - started)
            per_run.append(dict(clock.seconds))
        total = float(np.median(whole)) * 1e3
        medians = [float(np.median([r.get(s, 0.0) for r in per_run])) * 1e3 for s in steps]
        kinds.append(f"{kind} ({len(cloud) // 1000}k)")
        columns.append(medians + [max(total - sum(medians), 0.0), total])
        totals.append(total)
    rows = [[step, *(f"{c[i]:.1f}" for c in columns)]
            for i, step in enumerate([*steps, "everything else", "whole run"])]
    print(f"`{args.preset}`, CPU ms per step (exclusive), one query thread, median of "
          f"{args.repeats} runs\n")
    print(markdown_table(["step", *kinds], rows, [False, *([True] * len(kinds))]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
