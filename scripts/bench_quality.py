#!/usr/bin/env python
"""Quality of every preset on labelled data the default was not tuned on.

The protocol holds out whole variants, not seeds. ``default`` was developed on the tuning
halves of the real frames (falling snow seq13, mine dust 024) and tuned on the TUNING variants
below: the ``legacy`` and ``ouster`` intensity models, VLP-16 / OS1-64 / OS0-128 sensors, tunnels
and junctions, seeds 0 and 1. Every HELD_OUT variant has at least one factor never seen there:
the ``velodyne`` intensity model (the one matched to the real frames), the ``yard`` or ``road``
scene, or the ``hdl32`` or ``vlp32c`` sensor; seeds 20 and 21. Scans with no aerosol at all
(CONTROLS) measure what a clean scan loses.

Then the real labelled frames in ../shared/data/ (real-snow, real-dust) when present: every
preset pooled over each set, ``default`` on each set's halves, and the trade-off of its main knob
for that set (KNOBS): F1 against the environment kept within 5 m, written as a PNG.

    python scripts/bench_quality.py --cache /tmp/bq                 # about 10 minutes
    python scripts/bench_quality.py --cache /tmp/bq --plot docs/img/tradeoff.png
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

PRESETS = ("default", "paper", "ror", "sor", "dror", "dsor", "lior", "lidror")
CLASSIC = ("ror", "sor", "dror", "dsor", "lior", "lidror")
TUNING_SEEDS, HELD_OUT_SEEDS = (0, 1), (20, 21)
# (sensor, scene, aerosol, intensity model)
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

    sensor, scene, aerosol, model = variant
    path = cache / f"{sensor}_{scene}_{aerosol}_{model}_s{seed}.pcd" if cache else None
    if path is not None and path.exists():
        return smokeclean.load(path)
    cloud = simulate_scan(sensor, scene, aerosol, seed=seed, intensity_model=model)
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
    args = parser.parse_args(argv)

    from smokeclean.config import resolve

    if args.cache:
        args.cache.mkdir(parents=True, exist_ok=True)
    methods = [resolve(p) for p in PRESETS]
    started = time.perf_counter()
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
