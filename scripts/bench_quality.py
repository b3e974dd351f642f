#!/usr/bin/env python
"""Quality of every preset on labelled data the default was not tuned on.

The protocol holds out whole variants, not seeds. ``default`` was developed on the tuning
halves of the real frames (falling snow seq13, mine dust 024) and tuned on the TUNING variants
below: the ``legacy`` and ``ouster`` intensity models, VLP-16 / OS1-64 / OS0-128 sensors, tunnels
and junctions, seeds 0 and 1. Every HELD_OUT variant has at least one factor never seen there:
the ``velodyne`` intensity model (the one matched to the real frames), the ``yard`` or ``road``
scene, or the ``hdl32`` or ``vlp32c`` sensor; seeds 20 and 21. HELD_OUT has been looked at
many times since: it is now a seen set. FRESH was declared before the next round of tuning and
is run once per round, when the code is frozen: new sensor x scene x aerosol x intensity model
crossings (in neither TUNING nor HELD_OUT), seeds 40 and 41, dark rubber near the sensor (two
tyres, a mat, a hose) or people walking through the aerosol, and one scan with no aerosol but
both. FRESH has been read since: it is seen too. FRESH2 was declared in the same way before the
round of tuning it measures (seeds 60 and 61): crossings in no other set, dark rubber, walkers,
one scan with no aerosol, and two intensity scales the simulator does not write itself: the
``velodyne`` counts times 256 (``x256``, a 16-bit scale of integer counts) and divided by 255
(``unit``, floats 0-1). Scans with no aerosol at all (CONTROLS) measure what a clean scan loses.

Then the real labelled frames in ../shared/data/ (real-snow, real-dust) when present: every
preset pooled over each set, ``default`` on each set's halves, and the trade-off of its main knob
for that set (KNOBS): F1 against the environment kept within 5 m, written as a PNG.

    python scripts/bench_quality.py --cache /tmp/bq                 # about 10 minutes
    python scripts/bench_quality.py --cache /tmp/bq --plot docs/img/tradeoff.png
    python scripts/bench_quality.py --cache /tmp/bq --fresh        # FRESH only, default only
    python scripts/bench_quality.py --cache /tmp/bq --sets fresh2  # per-variant tables, default
    python scripts/bench_quality.py --near-field                   # real snow within 5 m
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

PRESETS = ("default", "paper", "ror", "sor", "dror", "dsor", "lior", "lidror")
CLASSIC = ("ror", "sor", "dror", "dsor", "lior", "lidror")
TUNING_SEEDS, HELD_OUT_SEEDS, FRESH_SEEDS, FRESH2_SEEDS = (0, 1), (20, 21), (40, 41), (60, 61)
# (sensor, scene, aerosol, intensity model[, extras]); extras "+"-joined: "dark" (dark rubber),
# "walkers", and an intensity scale "x256" or "unit" (the model's values times 256 or / 255)
TUNING = [
    ("vlp16", "tunnel", "smoke", "legacy"), ("os1-64", "junction", "smoke+dust", "legacy"),
    ("os0-128", "tunnel", "haze", "legacy"), ("vlp16", "junction", "dust", "legacy"),
    ("os1-64", "tunnel", "dust", "legacy"), ("os1-64", "tunnel", "smoke", "ouster"),
    ("os0-128", "junction", "smoke+dust", "ouster"), ("vlp16", "tunnel", "smoke+dust", "ouster"),
]
HELD_OUT = [
    ("vlp16", "tunnel", "smoke", "velodyne"), ("os1-64", "tunnel", "smoke+dust", "velodyne"),
    ("vlp16", "junction", "dust", "velodyne"), ("os0-128", "tunnel", "haze", "velodyne"),
    ("hdl32", "yard", "dust", "velodyne"), ("vlp32c", "yard", "smoke+dust", "velodyne"),
    ("vlp32c", "road", "snow", "velodyne"), ("os0-128", "yard", "dust", "velodyne"),
    ("hdl32", "road", "snow", "legacy"), ("vlp32c", "tunnel", "smoke", "legacy"),
    ("hdl32", "yard", "dust", "ouster"), ("os1-64", "road", "snow", "ouster"),
]
FRESH = [
    ("hdl32", "tunnel", "smoke", "ouster", "dark"),
    ("vlp16", "yard", "snow", "velodyne", "walkers"),
    ("vlp32c", "junction", "haze+dust", "ouster"),
    ("os1-64", "yard", "smoke", "velodyne", "dark"),
    ("vlp16", "road", "dust", "legacy"),
    ("os0-128", "junction", "dust", "velodyne", "walkers"),
    ("hdl32", "junction", "smoke+haze", "velodyne", "dark"),
    ("vlp32c", "road", "dust+snow", "velodyne"),
    ("os1-64", "junction", "haze", "legacy", "walkers"),
    ("os0-128", "road", "snow", "velodyne"),
    ("hdl32", "yard", "smoke+dust", "legacy", "walkers"),
    ("vlp16", "junction", "none", "velodyne", "dark+walkers"),
]
FRESH2 = [
    ("vlp16", "road", "snow", "ouster", "dark"),
    ("hdl32", "junction", "dust", "legacy", "walkers"),
    ("vlp32c", "yard", "snow", "velodyne", "dark+x256"),
    ("os1-64", "road", "dust+snow", "velodyne", "walkers"),
    ("os0-128", "tunnel", "smoke+dust", "velodyne", "dark"),
    ("vlp16", "junction", "smoke+haze", "legacy", "walkers"),
    ("hdl32", "road", "smoke+dust", "velodyne", "dark+unit"),
    ("vlp32c", "junction", "smoke", "velodyne", "walkers+x256"),
    ("os1-64", "tunnel", "haze+dust", "ouster", "dark"),
    ("os0-128", "yard", "snow", "legacy"),
    ("vlp32c", "tunnel", "dust", "ouster", "dark+walkers"),
    ("os1-64", "junction", "dust", "velodyne", "dark+unit"),
    ("hdl32", "tunnel", "none", "velodyne", "dark+walkers"),
]
SETS = {"tuning": (TUNING, TUNING_SEEDS), "held-out": (HELD_OUT, HELD_OUT_SEEDS),
        "fresh": (FRESH, FRESH_SEEDS), "fresh2": (FRESH2, FRESH2_SEEDS)}
SCALES = {"x256": 256.0, "unit": 1 / 255}
WALKERS = 3
CONTROLS = [("vlp32c", "road", "none", "velodyne"), ("hdl32", "yard", "none", "velodyne"),
            ("vlp16", "tunnel", "none", "velodyne"), ("os1-64", "tunnel", "none", "ouster")]
REAL_SETS = ("real-snow", "real-dust")
# The default's main knob per real set: how far into the lowest mode's Weibull I_th reaches
# (dust: the dense branch), and the isolated test's radius in beam spacings (snow: the sparse
# branch; its gate is the zero spike, which no quantile moves).
KNOBS = {"real-snow": ("aerosol.beta", (2.0, 2.5, 3.0, 4.0, 5.0)),
         "real-dust": ("aerosol.quantile", (0.3, 0.5, 0.6, 0.7, 0.8, 0.9))}


def variant_name(variant) -> str:
    return "/".join(variant)


def simulated(variant, seed: int, cache: Path | None):
    """One simulated scan of ``variant``, cached as PCD when ``cache`` is given."""
    import smokeclean
    from smokeclean.sim import simulate_scan

    sensor, scene, aerosol, model, *extras = variant
    extras = extras[0].split("+") if extras else []
    stem = "_".join([sensor, scene, aerosol, model, *extras])
    path = cache / f"{stem}_s{seed}.pcd" if cache else None
    if path is not None and path.exists():
        return smokeclean.load(path)
    cloud = simulate_scan(sensor, scene, aerosol, seed=seed, intensity_model=model,
                          walkers=WALKERS if "walkers" in extras else 0,
                          dark_objects="dark" in extras)
    for scale in set(extras) & set(SCALES):
        cloud = cloud.with_field("intensity", cloud.column("intensity") * np.float32(SCALES[scale]))
    if path is not None:
        smokeclean.save(cloud, path)
    return cloud


def scores(clouds, methods):
    """{method: pooled Score} over (name, cloud) pairs."""
    from smokeclean.analysis.evaluation import evaluate

    evaluation = evaluate(clouds, methods)
    return {score.method: score for score in evaluation.pooled}


def _cell(score) -> str:
    f1 = score.counts.f1
    return "n/a" if f1 != f1 else f"{f1:.3f}"


def variant_table(variants, seeds, methods, cache) -> tuple[str, list, dict]:
    """Markdown rows of F1 per preset per variant, the lines saying whether default beats the
    best classic preset, and the pooled scores."""
    from smokeclean.analysis.evaluation import markdown_table

    rows, verdicts, everything = [], [], []
    for variant in variants:
        clouds = [(f"{variant_name(variant)}/s{seed}", simulated(variant, seed, cache))
                  for seed in seeds]
        everything += clouds
        by_method = scores(clouds, methods)
        default = by_method["default"].counts
        best = max(CLASSIC, key=lambda m: by_method[m].counts.f1)
        rows.append([variant_name(variant), *(_cell(by_method[m]) for m in PRESETS),
                     f"{100 * default.env_kept_near:.2f}", f"{100 * default.objects_kept_frac:.2f}"
                     if default.objects else "n/a"])
        beats = default.f1 >= by_method[best].counts.f1
        verdicts.append(f"- {variant_name(variant)}: default {default.f1:.3f} "
                        f"{'>=' if beats else '<'} best classic {best} "
                        f"{by_method[best].counts.f1:.3f}: {'yes' if beats else 'NO'}")
    pooled = scores(everything, methods)
    table = _markdown(["variant", *PRESETS, "default env <5 m kept %", "default objects kept %"],
                      rows)
    return table + "\n\nPooled over these variants:\n\n" + markdown_table(
        [pooled[m] for m in PRESETS]), verdicts, pooled


def fresh_table(variants, seeds, config, cache) -> str:
    """Markdown rows of ``default`` per variant, pooled over ``seeds``: aerosol F1, the
    environment kept (all, within 5 m), the objects kept, the dark rubber and the walkers kept
    (sources tyre/mat/hose and walker), and the share of the scan removed."""
    from smokeclean.analysis.evaluation import NEAR_M
    from smokeclean.pipeline import run
    from smokeclean.sim import codes

    dark = (codes.SOURCE_TYRE, codes.SOURCE_MAT, codes.SOURCE_HOSE)
    rows, totals = [], np.zeros(9)
    for variant in variants:
        n = np.zeros(9)  # tp, fp, fn, env, env kept, near, near kept, objects, objects kept
        groups = {"dark": np.zeros(2), "walkers": np.zeros(2)}
        removed = []
        for seed in seeds:
            cloud = simulated(variant, seed, cache)
            mask = run(cloud, config).smoke_mask
            label, source = cloud.column("label"), cloud.column("source")
            aerosol, env = label == codes.LABEL_AEROSOL, label == codes.LABEL_ENVIRONMENT
            objects = label == codes.LABEL_OBJECT
            near = env & (np.linalg.norm(cloud.positions, axis=1) < NEAR_M)
            n += [np.sum(mask & aerosol), np.sum(mask & ~aerosol), np.sum(~mask & aerosol),
                  env.sum(), np.sum(env & ~mask), near.sum(), np.sum(near & ~mask),
                  objects.sum(), np.sum(objects & ~mask)]
            for group, sources in (("dark", dark), ("walkers", (codes.SOURCE_WALKER,))):
                inside = np.isin(source, sources)
                groups[group] += [inside.sum(), np.sum(inside & ~mask)]
            removed.append(mask.mean())
        totals += n
        rows.append([variant_name(variant), *_fresh_cells(n),
                     *(_share(kept, total) for total, kept in groups.values()),
                     f"{100 * np.mean(removed):.2f}"])
    rows.append(["**pooled**", *_fresh_cells(totals), "", "", ""])
    return _markdown(["variant", "F1", "env kept %", "env <5 m kept %", "objects kept %",
                      "dark rubber kept %", "walkers kept %", "removed %"], rows)


def _fresh_cells(n) -> list[str]:
    tp, fp, fn = n[:3]
    f1 = "n/a" if tp + fn == 0 else f"{2 * tp / max(2 * tp + fp + fn, 1):.3f}"
    return [f1, _share(n[4], n[3]), _share(n[6], n[5]), _share(n[8], n[7])]


def _share(part, whole) -> str:
    return "n/a" if whole == 0 else f"{100 * part / whole:.2f}"


def _markdown(header, rows) -> str:
    from smokeclean.tables import markdown_table

    return markdown_table(header, rows, [False] + [True] * (len(header) - 1))


def controls_table(methods, cache) -> str:
    from smokeclean.pipeline import run

    config = dict(methods)["default"]
    rows = []
    for variant in CONTROLS:
        lost = []
        for seed in HELD_OUT_SEEDS:
            cloud = simulated(variant, seed, cache)
            lost.append(run(cloud, config).smoke_mask.mean())
        rows.append([variant_name(variant), f"{100 * np.mean(lost):.3f}"])
    return _markdown(["clean scan (no aerosol)", "default removes %"], rows)


def real_sets(root: Path, methods):
    """(markdown, {set: [(quantile, F1, env <5 m kept)]}) for the real frames present."""
    import smokeclean
    from smokeclean.analysis.evaluation import markdown_table
    from smokeclean.config import resolve

    parts, curves = [], {}
    for name in REAL_SETS:
        files = sorted((root / name).glob("*.pcd"))
        if not files:
            continue
        clouds = [(f.name, smokeclean.load(f)) for f in files]
        pooled = scores(clouds, methods)
        parts.append(f"**{name}** ({len(files)} frames), pooled:\n\n"
                     + markdown_table([pooled[m] for m in PRESETS]))
        halves = {}
        for half, chosen in _halves(name, clouds).items():
            halves[half] = scores(chosen, [m for m in methods if m[0] == "default"])["default"]
        parts.append("`default` on the halves: " + "; ".join(
            f"{half} F1 {s.counts.f1:.3f}, env <5 m kept {100 * s.counts.env_kept_near:.2f} %"
            for half, s in halves.items()))
        knob, values = KNOBS[name]
        curve = []
        for value in values:
            _, config = resolve("default", overrides={knob: value})
            s = scores(clouds, [("default", config)])["default"].counts
            curve.append((value, s.f1, s.env_kept_near, s.env_kept))
        curves[name] = (knob, curve)
        parts.append(_markdown([knob, "F1", "env <5 m kept %", "env kept %"],
                               [[f"{v:g}", f"{f:.3f}", f"{100 * n:.2f}", f"{100 * e:.2f}"]
                                for v, f, n, e in curve]))
    return "\n\n".join(parts), curves


def near_field_table(root: Path, config, near_m: float = 5.0) -> str:
    """What ``default`` removes within ``near_m`` of the real snow frames, against what it keeps
    there and the snow it removes there: per group, the points, the share at intensity 0, the
    median distance to the nearest other environment-labelled point, and the share with at
    least 4 of their 8 direction neighbours at their own range within 5 % (a surface)."""
    from scipy.spatial import cKDTree

    import smokeclean
    from smokeclean.filters.aerosol import direction_tree, range_coherent
    from smokeclean.pipeline import run

    groups = {"environment removed": [], "environment kept": [], "snow removed": []}
    for path in sorted((root / "real-snow").glob("*.pcd")):
        cloud = smokeclean.load(path)
        removed = run(cloud, config).smoke_mask
        label, intensity = cloud.column("label"), cloud.column("intensity")
        points = cloud.positions.astype(np.float64)
        ranges = np.linalg.norm(points, axis=1)
        near, env = ranges < near_m, label == 0
        tree, directions = cKDTree(points[env]), direction_tree(points, ranges)
        for group, chosen in (("environment removed", env & removed),
                              ("environment kept", env & ~removed),
                              ("snow removed", (label == 1) & removed)):
            rows = np.flatnonzero(near & chosen)
            if not len(rows):
                continue
            dist, _ = tree.query(points[rows], k=2)
            nearest = np.where(env[rows], dist[:, 1], dist[:, 0])  # itself left out
            coherent = range_coherent(points, ranges, rows, k=8, tolerance=0.05, share=0.5,
                                      tree=directions)
            groups[group].append(np.c_[intensity[rows] == 0, nearest, coherent])
    rows = []
    for group, parts in groups.items():
        if parts:
            v = np.concatenate(parts)
            rows.append([group, str(len(v)), f"{100 * v[:, 0].mean():.1f}",
                         f"{np.median(v[:, 1]):.3f}", f"{100 * v[:, 2].mean():.1f}"])
    return _markdown([f"real snow, within {near_m:g} m", "points", "intensity 0 %",
                      "nearest environment point m (median)", "range-coherent %"], rows)


def _halves(name: str, clouds):
    """The tuning half and the held-out half of a real set (by sequence / base scan)."""
    tuning = ("wads_seq13", "mine_dust_024")
    return {"tuning half": [c for c in clouds if c[0].startswith(tuning)],
            "held-out half": [c for c in clouds if not c[0].startswith(tuning)]}


def plot_curves(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from smokeclean.io.atomic import atomic_path

    fig, axes = plt.subplots(1, len(curves), figsize=(5 * len(curves), 4), squeeze=False,
                             constrained_layout=True)
    for ax, (name, (knob, curve)) in zip(axes[0], curves.items()):
        values, f1, near = zip(*[(v, f, 100 * n) for v, f, n, _ in curve])
        ax.plot(near, f1, "o-")
        for v, x, y in zip(values, near, f1):
            ax.annotate(f"{v:g}", (x, y), textcoords="offset points", xytext=(4, 4),
                        fontsize=8)
        ax.set_xlabel("environment kept within 5 m (%)")
        ax.set_ylabel("aerosol F1")
        ax.set_title(f"{name}: default over {knob}")
        ax.grid(alpha=0.3)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cache", type=Path, help="folder caching the simulated scans")
    parser.add_argument("--real", type=Path, default=Path(__file__).resolve().parents[2]
                        / "shared" / "data", help="folder with real-snow/ and real-dust/")
    parser.add_argument("--plot", type=Path, help="write the trade-off curves here (PNG)")
    parser.add_argument("--skip-tuning", action="store_true")
    parser.add_argument("--fresh", action="store_true",
                        help="run only the FRESH variants, with default")
    parser.add_argument("--sets", help="comma-separated sets of per-variant tables, with "
                        f"default: {', '.join(SETS)}")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.OPTION=VALUE",
                        help="with --sets: change an option of default (repeatable), e.g. "
                        "aerosol.dense_ratio=1")
    parser.add_argument("--near-field", action="store_true",
                        help="only what default removes within 5 m of the real snow frames")
    args = parser.parse_args(argv)

    from smokeclean.config import resolve

    if args.cache:
        args.cache.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    if args.near_field:
        print(near_field_table(args.real, resolve("default")[1]))
        return 0
    if args.fresh or args.sets:
        from smokeclean.cli.common import parse_sets

        config = resolve("default", overrides=parse_sets(tuple(args.set)))[1]
        for name in (args.sets or "fresh").split(","):
            if name not in SETS:
                parser.error(f"--sets: unknown set {name!r}; choose from {', '.join(SETS)}")
            variants, seeds = SETS[name]
            print(f"**{name}** ({len(variants)} variants x seeds "
                  f"{', '.join(map(str, seeds))}; default)\n")
            print(fresh_table(variants, seeds, config, args.cache) + "\n")
        print(f"(benchmark took {time.perf_counter() - started:.0f} s)", file=sys.stderr)
        return 0
    methods = [resolve(p) for p in PRESETS]
    table, verdicts, _ = variant_table(HELD_OUT, HELD_OUT_SEEDS, methods, args.cache)
    print(f"**Held-out simulator variants** ({len(HELD_OUT)} variants x seeds "
          f"{', '.join(map(str, HELD_OUT_SEEDS))}; F1 per preset)\n")
    print(table)
    print("\nDoes `default` beat the best classic preset on each held-out variant?\n")
    print("\n".join(verdicts))
    print("\n**Clean control scans** (no aerosol; seeds 20, 21)\n")
    print(controls_table(methods, args.cache))
    if not args.skip_tuning:
        table, _, _ = variant_table(TUNING, TUNING_SEEDS, methods, args.cache)
        print(f"\n**Tuning variants** ({len(TUNING)} x seeds 0, 1; what default was tuned on, "
              "not a result)\n")
        print(table)
    real, curves = real_sets(args.real, methods)
    if real:
        print("\n**Real labelled frames**\n")
        print(real)
        if args.plot and curves:
            plot_curves(curves, args.plot)
            print(f"\n(trade-off curves written to {args.plot})")
    print(f"\n(benchmark took {time.perf_counter() - started:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
