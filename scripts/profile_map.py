#!/usr/bin/env python
"""Where the seconds and the memory of ``smokeclean map`` go, phase by phase.

Builds the map of ``scripts/bench_map.py`` (a voxel-averaged VLP-16 tunnel map with smoke and
dust, copies side by side) of ``--points`` points, then:

* runs the steps of ``smokeclean map`` in this process with one job (read, trajectory check,
  nearest-pose origins, tiling, fit pass, apply pass, map-wide components, outputs, the
  figure among them), twice: once timed (wall and CPU seconds per phase), once traced (the
  peak of the memory numpy and Python allocated in each phase, ``tracemalloc``, above what was
  held when it began; tracing slows Python-heavy phases such as the figure, hence two runs);
* times the whole command (``-j 1`` and ``-j 2``) with GNU time: seconds and peak resident MB
  (the largest of the processes).

    python scripts/profile_map.py --points 3000000
"""

from __future__ import annotations

import argparse
import functools
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from bench_map import _smokeclean_map, big_map, timed  # noqa: E402

ROWS: dict[str, list[str]] = {}  # phase: [wall s, CPU s, peak allocated MB]
_CALLS: dict[str, int] = {}  # calls of each phase in this run
_OPEN: list[list[int]] = []  # the phases running (nested): the highest allocation seen in each


def _phase(name: str, function):
    """``function`` timed and its peak allocation recorded as the phase ``name`` (a phase
    within another counts towards the outer one's peak)."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        _CALLS[name] = _CALLS.get(name, 0) + 1
        row = ROWS.setdefault(name if _CALLS[name] == 1 else f"{name} ({_CALLS[name]})",
                              ["", "", ""])
        if not tracemalloc.is_tracing():
            wall, cpu = time.perf_counter(), time.process_time()
            try:
                return function(*args, **kwargs)
            finally:
                row[:2] = f"{time.perf_counter() - wall:.2f}", f"{time.process_time() - cpu:.2f}"
        held, peak = tracemalloc.get_traced_memory()
        for outer in _OPEN:
            outer[0] = max(outer[0], peak)
        tracemalloc.reset_peak()
        mine = [held]
        _OPEN.append(mine)
        try:
            return function(*args, **kwargs)
        finally:
            _OPEN.pop()
            top = max(mine[0], tracemalloc.get_traced_memory()[1])
            for outer in _OPEN:
                outer[0] = max(outer[0], top)
            row[2] = f"{(top - held) / 2**20:.0f}"
    return wrapper


def in_process(path: Path, trajectory_path: Path, out: Path) -> None:
    """The steps of ``smokeclean map`` with one job, timed, then traced (see the docstring)."""
    import smokeclean.maps.clean as clean
    import smokeclean.outputs.weibull_figure as figure

    for name, attribute in (("origins: nearest pose of every point", "nearest_origins"),
                            ("tiles: cells and halos", "make_tiles"),
                            ("fit pass (the 200k sample)", "_fit_pass"),
                            ("apply pass (every tile, seeds summarised)", "_apply_pass"),
                            ("map-wide components and join", "_resolve_groups")):
        setattr(clean, attribute, _phase(name, getattr(clean, attribute)))
    figure.write_map_figure = _phase("figure (in outputs)", figure.write_map_figure)
    _run(path, trajectory_path, out)
    tracemalloc.start()
    _run(path, trajectory_path, out)
    tracemalloc.stop()


def _run(path: Path, trajectory_path: Path, out: Path) -> None:
    import smokeclean.maps.clean as clean
    from smokeclean.config import preset_config
    from smokeclean.io import load
    from smokeclean.maps.origins import check_trajectory_covers
    from smokeclean.outputs.files import write_map_outputs
    from smokeclean.trajectories import read_trajectory

    _CALLS.clear()
    cloud = _phase("read the map", load)(path)
    trajectory = read_trajectory(trajectory_path)
    _phase("trajectory check (100k sample)", check_trajectory_covers)(
        cloud, trajectory.positions_m, str(trajectory_path))
    result = _phase("clean_map (all of it)", clean.clean_map)(
        cloud, preset_config("default"), trajectory.positions_m, jobs=1)
    _phase("outputs: clouds, report, figure", write_map_outputs)(result, path, out)
    if tracemalloc.is_tracing():
        print(f"removed {int(result.smoke_mask.sum())} of {len(cloud)} points\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, default=3_000_000)
    parser.add_argument("--frames", type=int, default=40)
    args = parser.parse_args(argv)

    from smokeclean.tables import markdown_table

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path, trajectory = big_map(folder, args.points, args.frames)
        size_mb = path.stat().st_size / 2**20
        print(f"{args.points / 1e6:g} M points, {size_mb:.0f} MB binary PCD\n")
        in_process(path, trajectory, folder / "out")
        print(markdown_table(["phase (one job, in process)", "wall s", "CPU s",
                              "peak allocated MB"], [[name, *row] for name, row in ROWS.items()],
                             [False, True, True, True]))
        rows = []
        for jobs in (1, 2):
            seconds, peak_mb = timed(_smokeclean_map(path, folder / f"out-{jobs}", trajectory,
                                                     "-j", str(jobs)))
            rows.append([f"-j {jobs}", f"{seconds:.1f}", f"{args.points / seconds / 1e6:.2f}",
                         f"{peak_mb:.0f}"])
        print("\nWhole process (smokeclean map, default, trajectory)\n")
        print(markdown_table(["jobs", "seconds", "M points/s", "peak MB"], rows,
                             [False, True, True, True]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
