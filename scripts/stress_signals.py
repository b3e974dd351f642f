#!/usr/bin/env python
"""SIGTERM (or SIGINT) at random moments of a ``smokeclean filter`` run: how often the run exits
with its code (143 / 130) and one line, and how often otherwise (a crash shows as -11).

The run cleans ``--copies`` copies of the bundled sample scans; each trial sends the signal after
a delay drawn uniformly from ``--delay`` seconds (exit 0: the run had finished). Exits that are
not the signal's code print their stderr's lines but the warnings (with faulthandler's traceback
of a crash).

    python scripts/stress_signals.py --trials 50               # about 3 minutes
    python scripts/stress_signals.py --trials 50 --signal INT
"""

from __future__ import annotations

import argparse
import collections
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CODES = {"TERM": 143, "INT": 130}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--copies", type=int, default=12, help="copies of each sample scan")
    parser.add_argument("--delay", type=float, nargs=2, default=(1.5, 6.0),
                        metavar=("MIN_S", "MAX_S"))
    parser.add_argument("--signal", choices=tuple(CODES), default="TERM")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    samples = sorted((ROOT / "data").glob("*.pcd"))
    rng = random.Random(args.seed)
    exits: collections.Counter = collections.Counter()
    with tempfile.TemporaryDirectory(prefix="smokeclean-signals-") as folder:
        inputs = []
        for copy in range(args.copies):
            for sample in samples:
                inputs.append(Path(folder, "in", f"{copy:02d}_{sample.name}"))
                inputs[-1].parent.mkdir(exist_ok=True)
                shutil.copyfile(sample, inputs[-1])
        out = Path(folder, "out")
        command = [sys.executable, "-m", "smokeclean", "filter", *map(str, inputs), "-o",
                   str(out), "--no-figures"]
        for trial in range(args.trials):
            shutil.rmtree(out, ignore_errors=True)
            process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                       text=True, env={**os.environ, "PYTHONFAULTHANDLER": "1"})
            time.sleep(rng.uniform(*args.delay))
            process.send_signal(getattr(signal, f"SIG{args.signal}"))
            _, stderr = process.communicate(timeout=300)
            exits[process.returncode] += 1
            if process.returncode != CODES[args.signal]:
                errors = [line for line in stderr.splitlines() if "warning:" not in line]
                print(f"trial {trial}: exit {process.returncode}\n" + "\n".join(errors)[-2000:])
    print("exit code: trials  " + ", ".join(f"{code}: {n}" for code, n in sorted(exits.items())))


if __name__ == "__main__":
    main()
