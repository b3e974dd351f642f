#!/usr/bin/env python
"""Mutation testing of the filters, the stages, the pipeline and the config, slice by slice.

Each slice pairs modules with the test files that exercise them directly, so a run of every
slice finishes in about an hour on two cores (one mutmut run over all modules against all
those tests takes many hours: every surviving mutant runs every test that touches it). A slice
is run with mutmut 3 in a scratch copy of the working tree (tracked and new files, uncommitted
changes included), so the checkout is never touched. For each slice it prints the mutants
killed, survived and not covered, the functions with survivors, and writes every survivor's
diff to ``OUT/<slice>.txt`` for review.

    pip install mutmut
    python scripts/mutation_test.py                      # every slice
    python scripts/mutation_test.py statistical gate     # some slices
    python scripts/mutation_test.py --list               # the slices and their files
"""

from __future__ import annotations

import argparse
import collections
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SLICES = {
    "range": (["filters/range.py", "filters/radius.py", "filters/neighbors.py"],
              ["test_filters.py", "test_pipeline.py", "test_stages.py"]),
    "statistical": (["filters/statistical.py"], ["test_filters.py", "test_stages.py"]),
    "intensity": (["filters/weibull.py", "filters/intensity.py", "stages/intensity.py"],
                  ["test_weibull.py", "test_filters.py", "test_pipeline.py", "test_stages.py",
                   "test_intensity_gate.py"]),
    "gate": (["filters/intensity_modes.py", "filters/intensity_gate.py", "filters/peaks.py"],
             ["test_intensity_gate.py", "test_peaks.py", "test_aerosol.py", "test_weibull.py"]),
    "aerosol": (["filters/aerosol.py", "stages/aerosol.py"],
                ["test_aerosol.py", "test_filters.py"]),
    "smoothing": (["filters/smoothing.py", "stages/savgol.py", "stages/ror2d.py"],
                  ["test_smoothing.py", "test_filters.py", "test_stages.py"]),
    "stages": (["stages/classic.py", "stages/doscor.py", "stages/base.py", "stages/__init__.py",
                "stages/range_split.py"], ["test_stages.py", "test_pipeline.py"]),
    "pipeline": (["pipeline.py"], ["test_pipeline.py", "test_stages.py", "test_empty.py"]),
    "config": (["config.py", "options.py"], ["test_config.py", "test_cli.py", "test_pipeline.py",
                                            "test_stages.py"]),
}
STATUS = re.compile(r"^\s*(\S+): (.+)$")
KILLED = ("killed", "timeout", "segfault")  # the statuses of a mutant some test noticed


def _toml_list(values: list[str]) -> str:
    return "[" + ", ".join(f'"{v}"' for v in values) + "]"


def scratch_copy(target: Path) -> None:
    """The working tree's tracked and untracked (not ignored) files, copied into ``target``."""
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                            check=True, capture_output=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        source = ROOT / name
        if source.is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)


def configure(target: Path, modules: list[str], tests: list[str]) -> None:
    """Point the copy's ``[tool.mutmut]`` section at one slice."""
    pyproject = target / "pyproject.toml"
    text = pyproject.read_text().split("[tool.mutmut]")[0]
    pyproject.write_text(text + "[tool.mutmut]\n"
                         'source_paths = ["smokeclean/"]\n'
                         'also_copy = ["data/"]\n'
                         f"only_mutate = {_toml_list(['smokeclean/' + m for m in modules])}\n"
                         "pytest_add_cli_args_test_selection = "
                         f"{_toml_list(['tests/' + t for t in tests])}\n")


def run_slice(name: str, out: Path) -> tuple[collections.Counter, collections.Counter]:
    """Run one slice; write its survivors' diffs to ``out/<name>.txt``; return the count of
    each status and the number of survivors of each function."""
    modules, tests = SLICES[name]
    with tempfile.TemporaryDirectory(prefix=f"smokeclean-mutants-{name}-") as scratch:
        target = Path(scratch)
        scratch_copy(target)
        configure(target, modules, tests)
        mutmut = [sys.executable, "-m", "mutmut"]
        with open(out / f"{name}.log", "w") as log:
            subprocess.run(mutmut + ["run"], cwd=target, stdout=log, stderr=subprocess.STDOUT,
                           check=True)
        listing = subprocess.run(mutmut + ["results", "--all", "true"], cwd=target, check=True,
                                 capture_output=True, text=True).stdout
        statuses = dict(m.groups() for m in map(STATUS.match, listing.splitlines()) if m)
        alive = [mutant for mutant, status in statuses.items() if status not in KILLED]
        with open(out / f"{name}.txt", "w") as report:
            for mutant in alive:
                diff = subprocess.run(mutmut + ["show", mutant], cwd=target,
                                      capture_output=True, text=True).stdout
                report.write(f"# {mutant}: {statuses[mutant]}\n{diff}\n")
    return (collections.Counter(statuses.values()),
            collections.Counter(re.sub(r"__mutmut_\d+$", "", m) for m in alive))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("slices", nargs="*", metavar="SLICE",
                        help=f"slices to run (default: all): {', '.join(SLICES)}")
    parser.add_argument("--out", type=Path, default=Path("mutation-results"),
                        help="folder for the survivors' diffs and mutmut's logs")
    parser.add_argument("--list", action="store_true", help="print the slices and exit")
    args = parser.parse_args()
    if args.list:
        for name, (modules, tests) in SLICES.items():
            print(f"{name:12s} {' '.join(modules)}  <-  {' '.join(tests)}")
        return 0
    unknown = sorted(set(args.slices) - set(SLICES))
    if unknown:
        parser.error(f"unknown slice {', '.join(unknown)}; choose from {', '.join(SLICES)}")
    args.out.mkdir(parents=True, exist_ok=True)
    survivors = collections.Counter()
    print("| slice | mutants | killed | survived | no tests | minutes |\n|---|---|---|---|---|---|")
    for name in args.slices or SLICES:
        start = time.monotonic()
        counts, functions = run_slice(name, args.out)
        survivors.update(functions)
        print(f"| {name} | {sum(counts.values())} | {sum(counts[s] for s in KILLED)} | "
              f"{counts['survived']} | {counts['no tests']} | "
              f"{(time.monotonic() - start) / 60:.1f} |", flush=True)
    print("\nsurvivors per function:")
    for function, count in survivors.most_common():
        print(f"  {count:4d}  {function}")
    print(f"diffs of every survivor: {args.out}/<slice>.txt")
    return 0


if __name__ == "__main__":
    sys.exit(main())
