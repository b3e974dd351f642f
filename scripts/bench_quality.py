#!/usr/bin/env python
"""Quality of every method on a simulated, labelled benchmark set, split into tuning and held-out.

TUNING: seeds 0-2 on six sensor / scene / aerosol combinations. HELD-OUT: seeds 10-11 on the
same combinations (new aerosol clouds, new scene variation) plus three combinations never in
tuning (VLP-16 in tunnel haze, OS1-64 and OS0-128 in a junction with smoke+dust). Tune on the
first, report the second.

Per split it prints one markdown table, method rows: pooled aerosol P/R/F1 (counts summed over
scans), environment kept overall and within 5 m, small objects kept, median ms per scan (over all
scans of the split, so all sensors mixed; see bench_speed.py for per-sensor timing). The held-out
split also gets a table of the never-tuned combinations alone.

    python scripts/bench_quality.py                          # both splits
    python scripts/bench_quality.py --split tuning --quick   # one seed per combination
    python scripts/bench_quality.py --cache ~/.cache/smokeclean-bench --per-combo
    python scripts/bench_quality.py --methods default,dror,tuned.yaml
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

TUNING_COMBOS = (("vlp16", "tunnel", "smoke"), ("vlp16", "junction", "dust"),
                 ("os1-64", "tunnel", "smoke"), ("os1-64", "junction", "dust"),
                 ("os1-64", "tunnel", "haze"), ("os0-128", "tunnel", "smoke"))
UNSEEN_COMBOS = (("vlp16", "tunnel", "haze"), ("os1-64", "junction", "smoke+dust"),
                 ("os0-128", "junction", "smoke+dust"))
TUNING_SEEDS = (0, 1, 2)
HELD_OUT_SEEDS = (10, 11)
METHODS = "paper,default,ror,sor,dror,dsor,lior,lidror"


def split_items(split: str, quick: bool) -> list[tuple[str, str, str, int]]:
    if split == "tuning":
        seeds = TUNING_SEEDS[:1] if quick else TUNING_SEEDS
        return [(*combo, seed) for combo in TUNING_COMBOS for seed in seeds]
    seeds = HELD_OUT_SEEDS[:1] if quick else HELD_OUT_SEEDS
    return [(*combo, seed) for combo in TUNING_COMBOS + UNSEEN_COMBOS for seed in seeds]


def item_name(sensor, scene, aerosol, seed) -> str:
    return f"{sensor}_{scene}_{aerosol}_s{seed}"


def scans(items, cache: Path | None, skipped: list[str]):
    """(name, Cloud) per item, from the cache when it holds the scan, else simulated (and then
    cached). A scan the simulator fails on is left out and named in ``skipped``."""
    import smokeclean
    from smokeclean.sim import simulate_scan

    for sensor, scene, aerosol, seed in items:
        name = item_name(sensor, scene, aerosol, seed)
        path = cache / f"{name}.pcd" if cache else None
        if path is not None and path.is_file():
            cloud = smokeclean.load(path)
        else:
            try:
                cloud = simulate_scan(sensor, scene, aerosol, seed=seed)
            except Exception as error:  # a simulator failure must not end the benchmark
                skipped.append(f"{name} ({type(error).__name__}: {error})")
                continue
            if path is not None:
                smokeclean.save(cloud, path)
        yield name, cloud


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", choices=("tuning", "held-out", "both"), default="both")
    parser.add_argument("--quick", action="store_true", help="one seed per combination")
    parser.add_argument("--cache", type=Path, help="folder caching the generated scans as PCD")
    parser.add_argument("--methods", default=METHODS,
                        help="comma-separated presets or YAML config paths")
    parser.add_argument("--per-combo", action="store_true",
                        help="also one table per sensor/scene/aerosol combination")
    args = parser.parse_args(argv)

    from smokeclean.analysis.evaluation import Score, markdown_table
    from smokeclean.analysis.metrics import pooled
    from smokeclean.cli.eval_cmd import resolve_methods

    methods = resolve_methods(args.methods)
    if args.cache:
        args.cache.mkdir(parents=True, exist_ok=True)
    splits = ("tuning", "held-out") if args.split == "both" else (args.split,)
    started_all = time.perf_counter()
    from smokeclean.analysis.evaluation import evaluate

    for split in splits:
        started = time.perf_counter()
        items = split_items(split, args.quick)
        skipped: list[str] = []
        ev = evaluate(scans(items, args.cache, skipped), methods)
        combos = sorted({(s, sc, a) for s, sc, a, _ in items}, key=str)
        seeds = sorted({seed for *_, seed in items})
        print(f"## {split.upper()} split: {len(ev.files)} scans "
              f"({len(combos)} sensor/scene/aerosol combinations, seeds "
              f"{', '.join(map(str, seeds))}; {time.perf_counter() - started:.0f} s)\n")
        for note in skipped:
            print(f"Skipped, the simulator failed: {note}\n")
        print(markdown_table(ev.pooled))
        groups = []
        if split == "held-out":
            groups.append(("never in tuning: " + ", ".join("/".join(c) for c in UNSEEN_COMBOS),
                           [item_name(*c, s) for c in UNSEEN_COMBOS for s in seeds]))
        if args.per_combo:
            groups += [("/".join(c), [item_name(*c, s) for s in seeds]) for c in combos]
        for title, names in groups:
            rows = []
            for method, _ in methods:
                chosen = [s for s in ev.per_file if s.method == method and s.file in names]
                rows.append(Score(method, title, pooled(s.counts for s in chosen),
                                  [ms for s in chosen for ms in s.milliseconds]))
            print(f"\n{split}, {title}\n")
            print(markdown_table(rows))
        print()
    print(f"(benchmark took {time.perf_counter() - started_all:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
