#!/usr/bin/env python
"""Speed of the pipelines against Open3D and PCL outlier removal, side by side in one process.

Per kind of scan (simulated VLP-16, OS1-64, OS0-128 scans: tunnel, smoke and dust, the velodyne
intensity model, seed 0; the real WADS snow and mine-dust frames of ``../shared/data`` when
present, every frame of each set, their mean per frame) it times

* the ``default`` and ``paper`` pipelines through ``smokeclean.pipeline.run`` (config resolved
  beforehand, no I/O),
* Open3D legacy ``remove_radius_outlier(nb_points=6, radius=0.15)`` and
  ``remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)`` on the same points (the
  ``PointCloud`` is built once, outside the timing),
* PCL's ``pcl_outlier_removal -method radius -radius 0.15 -min_pts 6`` on the same scan written
  as PCD: wall time of the subprocess (process start, reading and writing included) and the
  filter time PCL prints itself (simulated scans only).

Each is run once to warm up, then ``--repeats`` times; the tables show medians. Then
``smokeclean filter`` on one scan as a whole process, where its time goes: the interpreter's
start, the imports, reading, cleaning, writing the clouds and report, the figure (medians of
``--process-repeats`` fresh processes; wall and CPU seconds).

    python scripts/bench_speed.py                 # every kind, 7 repeats
    python scripts/bench_speed.py --sensors os1-64 --repeats 15 --real none
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SENSORS = ("vlp16", "os1-64", "os0-128")
REAL = Path(__file__).resolve().parents[2] / "shared" / "data"
REAL_SETS = ("real-snow", "real-dust")
PCL_TIMING = re.compile(r"Computing filtered cloud.*?\[done,\s*([0-9.]+)\s*ms", re.S)


def median_ms(fn, repeats: int) -> tuple[float, object]:
    result = fn()  # warm-up
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        result = fn()
        times.append((time.perf_counter() - started) * 1e3)
    return float(np.median(times)), result


def bench_pipeline(cloud, preset: str, repeats: int):
    from smokeclean.config import resolve
    from smokeclean.pipeline import run

    _, config = resolve(preset)
    run(cloud, config)  # warm-up
    totals, stages = [], {}
    result = None
    for _ in range(repeats):
        started = time.perf_counter()
        result = run(cloud, config)
        totals.append((time.perf_counter() - started) * 1e3)
        for stat in result.stages:
            stages.setdefault((stat.name, stat.band), []).append(stat.milliseconds)
    per_stage = [(stage, band, float(np.median(ms)),
                  next(s for s in result.stages if (s.name, s.band) == (stage, band)))
                 for (stage, band), ms in stages.items()]
    return float(np.median(totals)), per_stage, result


def bench_pcl(path: Path, repeats: int):
    exe = shutil.which("pcl_outlier_removal")
    if exe is None:
        return None
    out = path.with_name(path.stem + ".pcl_out.pcd")
    command = [exe, str(path), str(out), "-method", "radius", "-radius", "0.15", "-min_pts", "6"]
    walls, own = [], []
    for i in range(repeats + 1):
        started = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True)
        wall = (time.perf_counter() - started) * 1e3
        if done.returncode != 0:
            return {"error": (done.stderr or done.stdout).strip().splitlines()[-1:]}
        if i == 0:
            continue
        walls.append(wall)
        match = PCL_TIMING.search(done.stdout + done.stderr)
        if match:
            own.append(float(match.group(1)))
    return {"wall_ms": float(np.median(walls)),
            "filter_ms": float(np.median(own)) if own else None}


def bench_cloud(cloud, o3d, repeats: int) -> tuple[dict, list]:
    """{method: (median ms, points removed)} and the default's per-stage medians on one cloud."""
    rows = {}
    per_stage = []
    for preset in ("default", "paper"):
        ms, stages, result = bench_pipeline(cloud, preset, repeats)
        rows[preset] = (ms, int(result.smoke_mask.sum()))
        if preset == "default":
            per_stage = stages
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.positions))
    ms, (_, kept) = median_ms(
        lambda: pcd.remove_radius_outlier(nb_points=6, radius=0.15), repeats)
    rows["open3d ror(6, 0.15)"] = (ms, len(cloud) - len(kept))
    ms, (_, kept) = median_ms(
        lambda: pcd.remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0), repeats)
    rows["open3d sor(20, 2.0)"] = (ms, len(cloud) - len(kept))
    return rows, per_stage


def mean_rows(per_frame: list[dict]) -> dict:
    """Per method: the mean over the frames of (ms, removed)."""
    return {method: (float(np.mean([f[method][0] for f in per_frame])),
                     None if per_frame[0][method][1] is None
                     else int(round(np.mean([f[method][1] for f in per_frame]))))
            for method in per_frame[0]}


PROCESS_PHASES = """
import json, sys, time
clock = [time.perf_counter(), time.process_time()]
spent = {}
def phase(name):
    now = [time.perf_counter(), time.process_time()]
    spent[name] = [1e3 * (now[0] - clock[0]), 1e3 * (now[1] - clock[1])]
    clock[:] = now
import smokeclean.cli
phase("imports: the CLI")
from pathlib import Path
from smokeclean.config import resolve
from smokeclean.io import load
from smokeclean.outputs.files import Pictures, write_outputs
from smokeclean.pipeline import preload, run
path, out = Path(sys.argv[1]), Path(sys.argv[2])
config = resolve("default")[1]
phase("imports: reading, cleaning, writing")
preload(config)
phase("imports: the stages' (scipy)")
cloud = load(path)
phase("read")
result = run(cloud, config)
phase("clean")
write_outputs(result, path, out, pictures=Pictures(figure=False))
phase("write the clouds and report")
from smokeclean.outputs.weibull_figure import write_weibull_figure
import matplotlib.pyplot
phase("imports: the figure (matplotlib)")
write_weibull_figure(result, out / "figure.png", title=path.name)
phase("figure")
print(json.dumps(spent))
"""


def child_seconds(command: list[str]) -> tuple[float, float, str]:
    """(wall ms, CPU ms of the child, its stdout) of one subprocess."""
    before = os.times()
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    wall = (time.perf_counter() - started) * 1e3
    after = os.times()
    cpu = (after.children_user - before.children_user + after.children_system
           - before.children_system) * 1e3
    return wall, cpu, done.stdout


def bench_process(path: Path, tmp: Path, repeats: int) -> list[list[str]]:
    """Rows (what, wall ms, CPU ms) of ``smokeclean filter`` on ``path`` as a whole process, and
    of its phases in one fresh process; medians of ``repeats`` runs."""
    exe = shutil.which("smokeclean") or str(Path(sys.executable).with_name("smokeclean"))
    out = tmp / "process_out"

    def median(command):
        runs = []
        for _ in range(repeats):
            shutil.rmtree(out, ignore_errors=True)
            out.mkdir()
            runs.append(child_seconds(command))
        return (float(np.median([r[0] for r in runs])), float(np.median([r[1] for r in runs])),
                runs)

    rows = []
    wall, cpu, _ = median([sys.executable, "-c", "pass"])
    rows.append(["python start-up (`python -c pass`)", wall, cpu])
    _, _, runs = median([sys.executable, "-c", PROCESS_PHASES, str(path), str(out)])
    phases = [json.loads(r[2]) for r in runs]
    for name in phases[0]:
        rows.append([f"  {name}", float(np.median([p[name][0] for p in phases])),
                     float(np.median([p[name][1] for p in phases]))])
    for label, extra in (("`smokeclean filter` (figure on, the default)", []),
                         ("`smokeclean filter --no-figures`", ["--no-figures"])):
        wall, cpu, _ = median([exe, "filter", str(path), "-o", str(out), *extra])
        rows.append([f"whole process: {label}", wall, cpu])
    return [[what, f"{wall:.0f}", f"{cpu:.0f}"] for what, wall, cpu in rows]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sensors", default=",".join(SENSORS),
                        help="comma-separated: vlp16, os1-64, os0-128 (none: no simulated scan)")
    parser.add_argument("--real", default=str(REAL),
                        help="folder with real-snow/ and real-dust/ (default ../shared/data; "
                             "none: skip the real frames)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--process-repeats", type=int, default=5,
                        help="fresh processes per whole-process figure (0: skip that part)")
    parser.add_argument("--aerosol", default="smoke+dust")
    parser.add_argument("--scene", default="tunnel")
    parser.add_argument("--intensity-model", default="velodyne",
                        help="the simulator's intensity model (velodyne: the real frames' one)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")

    import smokeclean
    from smokeclean._open3d import open3d
    from smokeclean.tables import markdown_table

    o3d = open3d()
    from smokeclean.sim import simulate_scan

    started_all = time.perf_counter()
    main_rows, stage_blocks, notes, process_rows = [], [], [], []
    pcl_available = shutil.which("pcl_outlier_removal") is not None
    if not pcl_available:
        notes.append("PCL skipped: pcl_outlier_removal is not installed (Debian: pcl-tools).")
    kinds = []  # (name, clouds, path of the first for PCL or None)
    sensors = [] if args.sensors == "none" else [s.strip() for s in args.sensors.split(",")
                                                  if s.strip()]
    with tempfile.TemporaryDirectory(prefix="bench_speed_") as tmp:
        for sensor in sensors:
            cloud = simulate_scan(sensor, args.scene, args.aerosol, seed=0,
                                  intensity_model=args.intensity_model)
            path = Path(tmp) / f"{sensor}.pcd"
            smokeclean.save(cloud, path)
            kinds.append((sensor, [cloud], path))
        for name in ([] if args.real == "none" else REAL_SETS):
            frames = sorted((Path(args.real) / name).glob("*.pcd"))
            if not frames:
                notes.append(f"{name} skipped: no frames in {Path(args.real) / name}.")
                continue
            kinds.append((f"{name} ({len(frames)} frames)",
                          [smokeclean.load(f) for f in frames], None))
        for name, clouds, path in kinds:
            per_frame, stage_runs = [], []
            for cloud in clouds:
                rows, per_stage = bench_cloud(cloud, o3d, args.repeats)
                per_frame.append(rows)
                stage_runs.append(per_stage)
            rows = mean_rows(per_frame)
            n = int(round(np.mean([len(c) for c in clouds])))
            if path is not None and pcl_available:
                pcl = bench_pcl(path, args.repeats)
                if pcl is None or "error" in pcl:
                    notes.append(f"PCL failed on {name}: {pcl and pcl['error']}")
                else:
                    rows["pcl radius, wall (process + I/O)"] = (pcl["wall_ms"], None)
                    if pcl["filter_ms"] is not None:
                        rows["pcl radius, own filter timing"] = (pcl["filter_ms"], None)
            ror_ms = rows["open3d ror(6, 0.15)"][0]
            for method, (ms, removed) in rows.items():
                main_rows.append([name, str(n), method, f"{ms:.1f}", f"{1e3 / ms:.1f}",
                                  f"{ms / ror_ms:.2f}",
                                  "" if removed is None else str(removed)])
            total = rows["default"][0]
            stage_rows = []
            for i, (stage, band, _, stat) in enumerate(stage_runs[0]):
                ms_stage = float(np.mean([runs[i][2] for runs in stage_runs]))
                stage_rows.append([stage, band, str(stat.points_in), str(stat.removed),
                                   f"{ms_stage:.1f}", f"{100 * ms_stage / total:.0f}"])
            stage_blocks.append((name, n, total, stage_rows))
        if args.process_repeats > 0 and kinds:
            first = kinds[0][2] or next(Path(args.real, s).glob("*.pcd") for s in REAL_SETS)
            process_rows = (first.name, bench_process(first, Path(tmp), args.process_repeats))

    print(f"Speed, median of {args.repeats} runs after a warm-up "
          f"({args.scene}, {args.aerosol}, seed 0; real frames: the mean per frame; "
          "one process)\n")
    print(markdown_table(["scan", "points", "method", "ms/scan", "Hz", "ms / open3d ror",
                          "removed"], main_rows, [False, True, False, True, True, True, True]))
    for name, n, total, stage_rows in stage_blocks:
        print(f"\n`default` per stage, {name} ({n} points, whole run {total:.1f} ms; "
              "medians; the remainder is bookkeeping and the merge)\n")
        print(markdown_table(["stage", "band", "points in", "removed", "ms", "% of run"],
                             stage_rows, [False, False, True, True, True, True]))
    if process_rows:
        name, rows = process_rows
        print(f"\n`smokeclean filter` on {name} as a whole process (medians of "
              f"{args.process_repeats} fresh processes; the phases in one process)\n")
        print(markdown_table(["what", "wall ms", "CPU ms"], rows, [False, True, True]))
    for note in notes:
        print(f"\nNote: {note}")
    print(f"\n(benchmark took {time.perf_counter() - started_all:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
