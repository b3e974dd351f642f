#!/usr/bin/env python
"""Speed of the pipelines against Open3D and PCL outlier removal, side by side in one process.

Per sensor (simulated VLP-16, OS1-64, OS0-128 scans: tunnel, smoke and dust, the velodyne
intensity model, seed 0) it times

* the ``default`` and ``paper`` pipelines through ``smokeclean.pipeline.run`` (config resolved
  beforehand, no I/O),
* Open3D legacy ``remove_radius_outlier(nb_points=6, radius=0.15)`` and
  ``remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)`` on the same points (the
  ``PointCloud`` is built once, outside the timing),
* PCL's ``pcl_outlier_removal -method radius -radius 0.15 -min_pts 6`` on the same scan written
  as PCD: wall time of the subprocess (process start, reading and writing included) and the
  filter time PCL prints itself.

Each is run once to warm up, then ``--repeats`` times; the tables show medians.

    python scripts/bench_speed.py                 # all three sensors, 7 repeats
    python scripts/bench_speed.py --sensors os1-64 --repeats 15
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SENSORS = ("vlp16", "os1-64", "os0-128")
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sensors", default=",".join(SENSORS),
                        help="comma-separated: vlp16, os1-64, os0-128")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--aerosol", default="smoke+dust")
    parser.add_argument("--scene", default="tunnel")
    parser.add_argument("--intensity-model", default="velodyne",
                        help="the simulator's intensity model (velodyne: the real frames' one)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")

    import smokeclean
    from smokeclean._open3d import open3d
    from smokeclean.outputs.tables import markdown_table

    o3d = open3d()
    from smokeclean.sim import simulate_scan

    started_all = time.perf_counter()
    main_rows, stage_blocks, notes = [], [], []
    pcl_available = shutil.which("pcl_outlier_removal") is not None
    if not pcl_available:
        notes.append("PCL skipped: pcl_outlier_removal is not installed (Debian: pcl-tools).")
    with tempfile.TemporaryDirectory(prefix="bench_speed_") as tmp:
        for sensor in [s.strip() for s in args.sensors.split(",") if s.strip()]:
            cloud = simulate_scan(sensor, args.scene, args.aerosol, seed=0,
                                  intensity_model=args.intensity_model)
            n = len(cloud)
            path = Path(tmp) / f"{sensor}.pcd"
            smokeclean.save(cloud, path)
            xyz = cloud.positions
            pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))

            rows = {}
            for preset in ("default", "paper"):
                ms, per_stage, result = bench_pipeline(cloud, preset, args.repeats)
                rows[preset] = (ms, int(result.smoke_mask.sum()))
                if preset == "default":
                    stage_rows = [[stage, band, str(stat.points_in), str(stat.removed),
                                   f"{ms_stage:.1f}", f"{100 * ms_stage / ms:.0f}"]
                                  for stage, band, ms_stage, stat in per_stage]
                    stage_blocks.append((sensor, n, ms, stage_rows))
            ms, (_, kept) = median_ms(
                lambda pcd=pcd: pcd.remove_radius_outlier(nb_points=6, radius=0.15), args.repeats)
            rows["open3d ror(6, 0.15)"] = (ms, n - len(kept))
            ms, (_, kept) = median_ms(
                lambda pcd=pcd: pcd.remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0),
                args.repeats)
            rows["open3d sor(20, 2.0)"] = (ms, n - len(kept))
            if pcl_available:
                pcl = bench_pcl(path, args.repeats)
                if pcl is None or "error" in pcl:
                    notes.append(f"PCL failed on {sensor}: {pcl and pcl['error']}")
                else:
                    rows["pcl radius, wall (process + I/O)"] = (pcl["wall_ms"], None)
                    if pcl["filter_ms"] is not None:
                        rows["pcl radius, own filter timing"] = (pcl["filter_ms"], None)
            ror_ms = rows["open3d ror(6, 0.15)"][0]
            for method, (ms, removed) in rows.items():
                main_rows.append([sensor, str(n), method, f"{ms:.1f}", f"{1e3 / ms:.1f}",
                                  f"{ms / ror_ms:.2f}",
                                  "" if removed is None else str(removed)])

    print(f"Speed, median of {args.repeats} runs after a warm-up "
          f"({args.scene}, {args.aerosol}, seed 0; one process)\n")
    print(markdown_table(["sensor", "points", "method", "ms/scan", "Hz", "ms / open3d ror",
                          "removed"], main_rows, [False, True, False, True, True, True, True]))
    for sensor, n, total, stage_rows in stage_blocks:
        print(f"\n`default` per stage, {sensor} ({n} points, whole run {total:.1f} ms; "
              "medians; the remainder is bookkeeping and the merge)\n")
        print(markdown_table(["stage", "band", "points in", "removed", "ms", "% of run"],
                             stage_rows, [False, False, True, True, True, True]))
    for note in notes:
        print(f"\nNote: {note}")
    print(f"\n(benchmark took {time.perf_counter() - started_all:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
