#!/usr/bin/env python
"""What the ``import open3d`` start-up hook (smokeclean-libusb.pth) costs other programs.

Compares a Python environment where smokeclean was installed with ``pip install .`` against a
twin without the hook: a throw-away venv of the same interpreter whose site-packages links to
the first one's packages and runs every other ``.pth`` file of it, all but smokeclean's. Each
command runs in both; with valgrind, the instructions executed (callgrind, the same every run),
else the median wall time of ``--runs`` runs.

    python3 -m venv /tmp/v && /tmp/v/bin/pip install .
    python scripts/bench_startup.py --python /tmp/v/bin/python       # about 5 minutes
    python scripts/bench_startup.py --python /tmp/v/bin/python --wall
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = ["pass", "import numpy", "import numpy, scipy.spatial, yaml, click",
            "import smokeclean"]
HOOK = "smokeclean-libusb.pth"
ENV = {**os.environ, "PYTHONHASHSEED": "0"}  # set hashes, the same instructions every run


def site_packages(python: str) -> Path:
    out = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                         check=True, capture_output=True, text=True).stdout
    return Path(out.strip())


def twin_without_hook(python: str, folder: Path) -> str:
    """A venv of ``python``'s interpreter that sees its packages and .pth files but the hook."""
    base = subprocess.run([python, "-c", "import sys; print(sys._base_executable)"],
                          check=True, capture_output=True, text=True).stdout.strip()
    subprocess.run([base, "-m", "venv", "--without-pip", str(folder)], check=True)
    twin = str(folder / "bin" / "python")
    packages, twin_packages = site_packages(python), site_packages(twin)
    (twin_packages / "00-link.pth").write_text(f"{packages}\n")
    for pth in packages.glob("*.pth"):
        if pth.name != HOOK:
            shutil.copy(pth, twin_packages / pth.name)
    return twin


def instructions(python: str, command: str, repeat: int) -> int:
    counts = []
    for _ in range(repeat):
        done = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                               python, "-c", command], capture_output=True, text=True,
                              check=True, env=ENV)
        counts.append(int(re.search(r"refs:\s+([\d,]+)", done.stderr).group(1).replace(",", "")))
    return int(statistics.median(counts))


def seconds(python: str, command: str, runs: int) -> float:
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        subprocess.run([python, "-c", command], check=True, env=ENV)
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--python", required=True,
                        help="python of an environment smokeclean was pip-installed into")
    parser.add_argument("--repeat", type=int, default=5, help="callgrind runs per command")
    parser.add_argument("--wall", action="store_true", help="wall times, even with valgrind")
    parser.add_argument("--runs", type=int, default=21, help="runs per command for wall times")
    args = parser.parse_args()
    if not (site_packages(args.python) / HOOK).exists():
        sys.exit(f"{args.python}: no {HOOK} in its site-packages; install with `pip install .`")
    counting = shutil.which("valgrind") is not None and not args.wall
    unit = "instructions" if counting else "seconds (median)"
    with tempfile.TemporaryDirectory() as folder:
        twin = twin_without_hook(args.python, Path(folder) / "twin")
        print(f"| command | with the hook ({unit}) | without | difference |")
        print("|---|---|---|---|")
        for command in COMMANDS:
            if counting:
                with_hook = instructions(args.python, command, args.repeat)
                without = instructions(twin, command, args.repeat)
                cells = f"{with_hook:,} | {without:,} | {with_hook - without:+,}"
            else:
                with_hook = seconds(args.python, command, args.runs)
                without = seconds(twin, command, args.runs)
                cells = f"{with_hook:.4f} | {without:.4f} | {with_hook - without:+.4f}"
            print(f"| `{command}` | {cells} ({100 * (with_hook / without - 1):+.2f} %) |",
                  flush=True)


if __name__ == "__main__":
    main()
