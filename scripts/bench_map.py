#!/usr/bin/env python
"""Map cleaning: throughput and peak memory of ``smokeclean map`` on a large map, whole process
(start, reading, cleaning, writing), against Open3D and PCL on the same file; and quality on a
labelled simulated session map against every classic preset.

The large map: a simulated VLP-16 session (tunnel, smoke and dust, realistic intensities)
built as PCL's VoxelGrid builds a map (every scan in the world frame, the centroid and mean
intensity of each 0.1 m voxel: :func:`smokeclean.sim.maps.build_map` ``pcl``, on which
``default`` removes aerosol), repeated side by side (each copy 40 m apart, with its own copy of
the trajectory) until it holds ``--points`` points. Binary PCD, x y z intensity (float32) and
label (uint8). Runs: ``default`` with the trajectory and without one, ``ror``, Open3D's read +
``remove_radius_outlier(6, 0.15)`` + write and PCL's radius filter; each row says how many
points the run removed, and its speed against Open3D's in the same run. ``--curve`` times
``default`` with the trajectory on maps of each size (millions of points): the cost per point
should stay flat. The quality table uses session maps of another seed (first point per voxel)
with their labels.

    python scripts/bench_map.py                        # 10 million points
    python scripts/bench_map.py --points 2000000 --frames 20
    python scripts/bench_map.py --skip-quality --skip-speed --curve 1,3,10,30,100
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

PEER_OPEN3D = """
import sys
from smokeclean._open3d import open3d
o3d = open3d()
cloud = o3d.t.io.read_point_cloud(sys.argv[1])
_, kept = cloud.to_legacy().remove_radius_outlier(nb_points=6, radius=0.15)
o3d.t.io.write_point_cloud(sys.argv[2], cloud.select_by_index(kept))
"""
CLASSIC = ("ror", "sor", "dror", "dsor", "lior", "lidror")
# photon-count intensities (OS1-64), integer 0-255 (VLP-16), an outdoor scene (HDL-32)
QUALITY_MAPS = (("os1-64", "tunnel"), ("vlp16", "tunnel"), ("hdl32", "yard"))
VOXEL_M = 0.1


def session_map(frames: int, seed: int = 0, voxel_m: float = VOXEL_M, sensor: str = "os1-64",
                scene: str = "tunnel"):
    """(labelled map Cloud, trajectory positions (S, 3)) of one simulated session: every raw
    scan in the world frame, the first point of each ``voxel_m`` voxel kept (as a DLO map)."""
    from smokeclean.cloud import Cloud
    from smokeclean.maps.accumulate import first_per_voxel, to_world
    from smokeclean.sim import simulate_session

    session = simulate_session(sensor, scene, "smoke+dust", frames=frames, seed=seed)
    world = np.concatenate([to_world(scan, pose) for scan, pose in zip(session.scans,
                                                                       session.poses)])
    keep = first_per_voxel(world, voxel_m)
    fields = {name: np.concatenate([s.fields[name] for s in session.scans])[keep]
              for name in ("intensity", "label")}
    cloud = Cloud.from_arrays(world[keep].astype(np.float32), **fields)
    return cloud, session.poses[:, :3, 3]


def averaged_map(frames: int, seed: int = 0, voxel_m: float = VOXEL_M):
    """(labelled map Cloud, trajectory positions (S, 3)) of a VLP-16 tunnel session with smoke
    and dust, voxel-averaged as PCL's VoxelGrid does (centroids, mean intensities)."""
    from smokeclean.cloud import Cloud
    from smokeclean.sim import simulate_session
    from smokeclean.sim.maps import build_map

    session = simulate_session("vlp16", "tunnel", "smoke+dust", frames=frames, speed_mps=1.2,
                               rate_hz=2.5, seed=seed)
    slam_map = build_map(session, "pcl", voxel_m)
    cloud = slam_map.cloud
    return (Cloud({name: cloud.fields[name] for name in ("x", "y", "z", "intensity", "label")}),
            slam_map.scan_positions_m)


def big_map(folder: Path, points: int, frames: int, base=None) -> tuple[Path, Path]:
    """The large map of ``points`` points (copies of ``base``, default :func:`averaged_map`)
    and its trajectory file."""
    import smokeclean
    from smokeclean.cloud import Cloud
    from smokeclean.trajectories import Trajectory, write_poses

    cloud, trajectory = base if base is not None else averaged_map(frames)
    copies = int(np.ceil(points / len(cloud)))
    positions, traj = [], []
    for k in range(copies):
        shift = np.array([0.0, 40.0 * k, 0.0])
        positions.append(cloud.positions + shift)
        traj.append(trajectory + shift)
    positions = np.concatenate(positions)[:points].astype(np.float32)
    fields = {name: np.tile(cloud.fields[name], copies)[:points] for name in ("intensity",
                                                                             "label")}
    path = folder / "big_map.pcd"
    smokeclean.save(Cloud.from_arrays(positions, **fields), path)
    traj = np.concatenate(traj)
    poses = np.tile(np.eye(4), (len(traj), 1, 1))
    poses[:, :3, 3] = traj
    trajectory_path = folder / "trajectory.txt"
    write_poses(Trajectory(poses, np.arange(len(traj)) * 0.1), trajectory_path, "tum")
    return path, trajectory_path


def timed(command: list[str]) -> tuple[float, float]:
    """(seconds, peak resident MB) of a subprocess, from GNU time when present."""
    gnu_time = shutil.which("time") or "/usr/bin/time"
    wrapped = [gnu_time, "-v", *command] if Path(gnu_time).exists() else command
    started = time.perf_counter()
    done = subprocess.run(wrapped, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr[-2000:]}")
    peak = re.search(r"Maximum resident set size \(kbytes\): (\d+)", done.stderr)
    return seconds, int(peak.group(1)) / 1024 if peak else float("nan")


def quality(frames: int) -> list[list[str]]:
    """Pooled scores of every preset on a labelled session map of each sensor (tiles of 20 m)."""
    from smokeclean.analysis.metrics import count
    from smokeclean.config import preset_config
    from smokeclean.maps.clean import clean_map
    from smokeclean.maps.origins import nearest_origins

    rows = []
    for sensor, scene in QUALITY_MAPS:
        cloud, trajectory = session_map(frames, seed=7, sensor=sensor, scene=scene)
        labels = cloud.column("label")
        near = (labels != 1) & (nearest_origins(cloud.positions, trajectory)[1] < 5.0)
        for preset in ("default", "paper", *CLASSIC):
            started = time.perf_counter()
            result = clean_map(cloud, preset_config(preset), trajectory, tile_size_m=20.0,
                               jobs=2)
            seconds = time.perf_counter() - started
            c = count(labels, result.smoke_mask, None)
            rows.append([f"{sensor} {scene}", preset, f"{c.precision:.3f}", f"{c.recall:.3f}",
                         f"{c.f1:.3f}",
                         f"{100 * c.env_kept:.2f}",
                         f"{100 * (~result.smoke_mask[near]).mean():.2f}",
                         f"{100 * c.objects_kept_frac:.2f}", f"{seconds:.1f}"])
    return rows


def _smokeclean_map(path: Path, out: Path, trajectory: Path | None, *extra) -> list[str]:
    return [sys.executable, "-m", "smokeclean", "map", str(path), "-o", str(out),
            *(["--trajectory", str(trajectory)] if trajectory is not None else []), *extra]


def _removed(out: Path, stem: str) -> str:
    """The points a smokeclean run removed, from its report."""
    import json

    report = out / f"{stem}.report.json"
    return str(json.loads(report.read_text())["totals"]["removed"]) if report.exists() else "?"


def speed(points: int, frames: int) -> None:
    """Throughput and peak memory of each run on one large map (see the module docstring)."""
    from smokeclean.tables import markdown_table

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path, trajectory = big_map(folder, points, frames)
        size_mb = path.stat().st_size / 2**20
        runs = [("smokeclean map (default, trajectory, all cores)", folder / "out",
                 _smokeclean_map(path, folder / "out", trajectory)),
                ("smokeclean map (default, no trajectory, all cores)", folder / "out-free",
                 _smokeclean_map(path, folder / "out-free", None)),
                ("smokeclean map --preset ror", folder / "out-ror",
                 _smokeclean_map(path, folder / "out-ror", trajectory, "--preset", "ror")),
                ("Open3D read + remove_radius_outlier(6, 0.15) + write", None,
                 [sys.executable, "-c", PEER_OPEN3D, str(path), str(folder / "o3d.pcd")])]
        if shutil.which("pcl_outlier_removal"):
            runs.append(("PCL pcl_outlier_removal -method radius -radius 0.15 -min_pts 6", None,
                         ["pcl_outlier_removal", str(path), str(folder / "pcl.pcd"),
                          "-method", "radius", "-radius", "0.15", "-min_pts", "6"]))
        measured = [(name, *timed(command), _removed(out, path.stem) if out else "-")
                    for name, out, command in runs]
    open3d_s = measured[3][1]
    rows = [[name, removed, f"{points / seconds / 1e6:.2f}", f"{seconds:.1f}",
             f"{open3d_s / seconds:.2f}", f"{peak_mb:.0f}", f"{peak_mb / size_mb:.1f}"]
            for name, seconds, peak_mb, removed in measured]
    print(f"Map cleaning, {points / 1e6:.1f} million points ({size_mb:.0f} MB binary PCD),"
          f" whole process; memory target 3 x file + 400 MB = {3 * size_mb + 400:.0f} MB\n")
    print(markdown_table(["run", "removed", "M points/s", "seconds", "speed-up over Open3D",
                          "peak MB", "peak / file size"], rows, [False] + [True] * 6))


def curve(sizes_m: list[float], frames: int) -> None:
    """``default`` with the trajectory, whole process, on maps of each size (millions)."""
    from smokeclean.tables import markdown_table

    base = averaged_map(frames)
    rows = []
    for size in sizes_m:
        points = int(size * 1e6)
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            path, trajectory = big_map(folder, points, frames, base)
            seconds, peak_mb = timed(_smokeclean_map(path, folder / "out", trajectory))
            rows.append([f"{size:g}", _removed(folder / "out", path.stem), f"{seconds:.1f}",
                         f"{points / seconds / 1e6:.2f}", f"{1e9 * seconds / points:.0f}",
                         f"{peak_mb:.0f}"])
    print("\nCost curve: smokeclean map (default, trajectory, all cores), whole process\n")
    print(markdown_table(["M points", "removed", "seconds", "M points/s", "ns per point",
                          "peak MB"], rows, [True] * 6))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, default=10_000_000)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--skip-quality", action="store_true")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--curve", default="",
                        help="map sizes in millions of points for the cost curve, e.g. "
                             "1,3,10,30,100 (default: none)")
    args = parser.parse_args(argv)

    from smokeclean.tables import markdown_table

    if not args.skip_speed:
        speed(args.points, args.frames)
    if args.curve:
        curve([float(v) for v in args.curve.split(",")], args.frames)
    if not args.skip_quality:
        print(f"\nQuality on labelled simulated session maps ({args.frames} frames, "
              "smoke and dust, first point per 0.1 m voxel, tiles of 20 m)\n")
        print(markdown_table(["map", "preset", "P", "R", "F1", "env kept %", "env <5 m kept %",
                              "objects kept %", "seconds"], quality(args.frames),
                             [False, False] + [True] * 7))
    return 0


if __name__ == "__main__":
    sys.exit(main())
