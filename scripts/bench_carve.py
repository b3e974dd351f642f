#!/usr/bin/env python
"""Free-space carving of SLAM maps on simulated labelled sessions, against and with the
`default` preset run per scan.

Each session is simulated (scans in the sensor frame, poses, labels), and its map built the way
a SLAM system would: every raw scan moved into the world frame by its pose, one point (the
first seen) per 0.1 m voxel, labels kept. Methods:

* carve: :func:`smokeclean.maps.carve.carve_map` on that map with the session's scans;
* default: ``smokeclean.pipeline.run(scan, preset_config("default"))`` on every scan, the map
  accumulated from the kept points;
* default + carve: that map carved with the raw scans' beams (a beam that ended in aerosol
  still saw the free space before it).

Scores are per voxel of the raw map (the unit a map has): a voxel is removed when the method's
map holds no point in it; its truth is the label of the raw map's point. Environment "near" is
within 5 m of the trajectory (the nearest pose). Pooled = counts summed over the sessions of a
split. ms/scan: carving time divided by the scans of the session (median over sessions); for
default the pipeline's median per scan; for the combinations their sum. Peak MB: the largest
traced allocation (tracemalloc) during carving, in a second, untimed run.

TUNING (the options were chosen on it): vlp16 tunnel smoke+dust and hdl32 yard dust, seed 0,
40 frames. HELD-OUT: vlp16 tunnel smoke+dust seed 1 with 60 frames, os1-64 tunnel smoke+dust
seed 1 (a sensor never tuned on), hdl32 yard dust seed 1 (40 frames each).

    python scripts/bench_carve.py                              # both splits
    python scripts/bench_carve.py --split held-out --cache ~/.cache/smokeclean-carve
    python scripts/bench_carve.py --per-session --set min_ratio=0.3 --set voxel_m=0.15
    python scripts/bench_carve.py --session vlp16,tunnel,smoke+dust,2,100 --no-default
"""

from __future__ import annotations

import argparse
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

TUNING = (("vlp16", "tunnel", "smoke+dust", 0, 40), ("hdl32", "yard", "dust", 0, 40))
HELD_OUT = (("vlp16", "tunnel", "smoke+dust", 1, 60), ("os1-64", "tunnel", "smoke+dust", 1, 40),
            ("hdl32", "yard", "dust", 1, 40))
MAP_VOXEL_M = 0.1
FACT_COLUMNS = ("session", "scans", "beams/scan", "map points", "aerosol %", "carve ms/scan",
                "peak MB")


def session_name(sensor, scene, aerosol, seed, frames) -> str:
    return f"{sensor}_{scene}_{aerosol}_s{seed}_f{frames}"


def load_session(item, cache: Path | None):
    """(scans, poses) of a simulated session, from the cache folder when it holds it."""
    from smokeclean.io import load
    from smokeclean.sim import simulate_session
    from smokeclean.sim.session import write_session
    from smokeclean.trajectories import read_trajectory

    sensor, scene, aerosol, seed, frames = item
    folder = cache / session_name(*item) if cache else None
    if folder is not None and (folder / "poses.txt").is_file():
        poses = read_trajectory(folder / "poses.txt").poses
        scans = [load(folder / "scans" / f"{i:06d}.pcd") for i in range(len(poses))]
        return scans, poses
    session = simulate_session(sensor, scene, aerosol, frames=frames, seed=seed)
    if folder is not None:
        write_session(session, folder, overwrite=True)
    return session.scans, session.poses


def occupied(map_xyz: np.ndarray, kept_xyz: np.ndarray) -> np.ndarray:
    """Whether each raw map point's 0.1 m voxel holds a point of the kept map."""
    from smokeclean.maps.carve import voxel_keys

    return np.isin(voxel_keys(map_xyz.astype(np.float64), MAP_VOXEL_M),
                   voxel_keys(kept_xyz.astype(np.float64), MAP_VOXEL_M))


def timed_carve(map_cloud, scans, poses, settings, memory: bool):
    """(transient mask, ms per scan, peak MB or None)."""
    from smokeclean.maps.carve import carve_map

    started = time.perf_counter()
    transient = carve_map(map_cloud, scans, poses, settings).smoke_mask
    ms = (time.perf_counter() - started) * 1e3 / len(scans)
    peak_mb = None
    if memory:
        tracemalloc.start()
        carve_map(map_cloud, scans, poses, settings)
        peak_mb = tracemalloc.get_traced_memory()[1] / 2 ** 20
        tracemalloc.stop()
    return transient, ms, peak_mb


def run_session(item, cache, options, with_default: bool, memory: bool):
    """Per method: (Counts, [ms per scan]); and the session's cells of the timing table
    (:data:`FACT_COLUMNS` after the name)."""
    from smokeclean.analysis.metrics import count
    from smokeclean.config import preset_config
    from smokeclean.maps.origins import nearest_origins
    from smokeclean.pipeline import run
    from smokeclean.sim.session import accumulate_map

    scans, poses = load_session(item, cache)
    raw = accumulate_map(scans, poses, MAP_VOXEL_M)
    xyz = raw.positions
    labels = raw.column("label")
    to_trajectory = xyz - nearest_origins(xyz, poses[:, :3, 3])
    transient, carve_ms, peak_mb = timed_carve(raw, scans, poses, options, memory)
    results = {"carve": (count(labels, transient, to_trajectory), [carve_ms])}
    if with_default:
        config = preset_config("default")
        kept_scans, default_ms = [], []
        for scan in scans:
            started = time.perf_counter()
            result = run(scan, config)
            default_ms.append((time.perf_counter() - started) * 1e3)
            kept_scans.append(scan.select(~result.smoke_mask))
        cleaned = accumulate_map(kept_scans, poses, MAP_VOXEL_M)
        median_ms = float(np.median(default_ms))
        results["default"] = (count(labels, ~occupied(xyz, cleaned.positions), to_trajectory),
                              [median_ms])
        gone, ms, _ = timed_carve(cleaned, scans, poses, options, memory=False)
        results["default + carve"] = (
            count(labels, ~occupied(xyz, cleaned.positions[~gone]), to_trajectory),
            [median_ms + ms])
    facts = [len(scans), int(np.median([len(s) for s in scans])), len(raw),
             100 * float(np.mean(labels == 1)), carve_ms, peak_mb]
    return results, ["n/a" if v is None else f"{v:.1f}" if isinstance(v, float) else str(v)
                     for v in facts]


def parse_options(pairs: list[str]):
    """The carving options (:class:`~smokeclean.maps.carve.CarveConfig`), checked as the
    config checks them, from ``name=value`` pairs (YAML values)."""
    import yaml

    from smokeclean.config import resolve

    overrides = {}
    for pair in pairs:
        name, _, value = pair.partition("=")
        overrides[f"carve.{name}"] = yaml.safe_load(value)
    return resolve(None, None, overrides)[1].carve


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", choices=("tuning", "held-out", "both"), default="both")
    parser.add_argument("--session", action="append", default=[],
                        help="sensor,scene,aerosol,seed,frames instead of the splits "
                             "(repeatable)")
    parser.add_argument("--cache", type=Path, help="folder caching the simulated sessions")
    parser.add_argument("--set", action="append", default=[], metavar="OPTION=VALUE",
                        help="a carve option, e.g. min_ratio=0.3 (repeatable)")
    parser.add_argument("--per-session", action="store_true", help="also a table per session")
    parser.add_argument("--no-default", action="store_true", help="carving alone")
    parser.add_argument("--no-memory", action="store_true", help="skip the peak-memory run")
    args = parser.parse_args(argv)

    from smokeclean import tables
    from smokeclean.analysis.evaluation import Score, markdown_table
    from smokeclean.analysis.metrics import pooled

    print("command: python scripts/bench_carve.py " + " ".join(sys.argv[1:] if argv is None
                                                                else argv) + "\n")
    options = parse_options(args.set)
    if args.session:
        splits = [("sessions", [tuple(s.split(",")[:3]) + tuple(int(v) for v in
                                                                s.split(",")[3:5])
                                for s in args.session])]
    else:
        splits = [(name, items) for name, items in (("tuning", TUNING), ("held-out", HELD_OUT))
                  if args.split in (name, "both")]
    if args.cache:
        args.cache.mkdir(parents=True, exist_ok=True)
    facts_rows = []
    for split, items in splits:
        per_session = []
        for item in items:
            results, facts = run_session(item, args.cache, options, not args.no_default,
                                         not args.no_memory)
            per_session.append((session_name(*item), results))
            facts_rows.append([session_name(*item)] + facts)
        methods = list(per_session[0][1])
        rows = [Score(m, "pooled", pooled(r[m][0] for _, r in per_session),
                      [ms for _, r in per_session for ms in r[m][1]]) for m in methods]
        print(f"## {split}: {', '.join(name for name, _ in per_session)}\n")
        print(markdown_table(rows) + "\n")
        if args.per_session:
            for name, results in per_session:
                print(f"{name}\n")
                print(markdown_table([Score(m, name, c, ms) for m, (c, ms) in results.items()])
                      + "\n")
    print("## carving time and memory\n")
    print(tables.markdown_table(list(FACT_COLUMNS), facts_rows,
                                [False] + [True] * (len(FACT_COLUMNS) - 1)))
    return 0


if __name__ == "__main__":
    from smokeclean.errors import SmokecleanError

    try:
        sys.exit(main())
    except SmokecleanError as error:
        print(f"bench_carve: {error}", file=sys.stderr)
        sys.exit(1)
