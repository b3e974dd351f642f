#!/usr/bin/env python
"""Session cleaning on simulated labelled sessions: single-scan (every preset, what `batch` does
today) against temporal evidence (:mod:`smokeclean.temporal`), pooled per session.

THE SPLIT (whole factors held out, each set fixed before the tuning it guards). TUNING uses
only the VLP-16 and HDL-32 sensors, the tunnel and yard scenes, and smoke, dust and snow. SEEN
holds the four earlier held-out sets, each read while the temporal and session-level work was
written, so they are tuning data now and reported only for reference: the first (seeds 200 and
up: the OS1-64 or VLP-32C sensor, the OS1-64's photon signal, the junction or road scene, haze),
the second (seeds 300 and up: the OS0-128, an OS1-64 with calibrated counts, a 20 Hz session, a
robot at 2.5 m/s), the third (seeds 400 and up: a session with no aerosol, a 15 Hz session,
robots at 0.6 and 1.8 m/s, the legacy intensity model on a VLP-32C, the OS0-128 in a smoky
tunnel, the HDL-32 inside smoke and dust from its first scan) and the fourth (seeds 500 and up:
an HDL-32 driving at 2 m/s into junction smoke and a VLP-32C into tunnel smoke, an OS1-64 at
0.6 m/s inside junction smoke and drone dust from its first scan, a VLP-32C junction with no
aerosol, walkers passing the sensor 1.0 and 1.3 m away, a 20 Hz OS1-64 in haze, the OS0-128 on
a snowy road, a 15 Hz HDL-32 in drone dust with dark objects, the OS1-64 with calibrated counts
in yard smoke, the legacy model on a VLP-16 in haze and dust). HELD_OUT is the fifth set,
declared before the work on stretch tests that follow a gate drifting down, walkers and static
objects missed, and smoke the sensor is inside was tuned: new seeds (600 and up) and crossings
of sensor x scene x aerosol in no other split, with movers, rates and speeds crossed anew: a
VLP-32C driving at 2.2 m/s into junction smoke and a VLP-16 at 2.5 m/s into yard smoke (the
gradual drives into smoke), a VLP-16 at 0.8 m/s in tunnel smoke and haze with three walkers
(close walkers in aerosol), an HDL-32 junction in drone dust with dark objects and a car, an
OS0-128 yard with no aerosol, an HDL-32 on a road in smoke and snow reporting the photon signal
(the ``ouster`` intensity model on a Velodyne-type sensor, a model no tuning session uses), a
15 Hz OS1-64 in junction haze and dust, an OS1-64 at 1.8 m/s in yard dust and snow, a VLP-32C
tunnel in smoke and haze with dark objects and a VLP-32C road in smoke and dust with two walkers
and two vehicles; 12 to 30 scans each so that the set runs in about ten minutes. Walkers and
vehicles move through every split; dark objects (tyres, a mat, a hose of reflectivity
0.03-0.035) lie near the start of several sessions of each. Every sensor reports with its own
intensity model unless the variant names one; the robot drives at 1.2 m/s, 10 scans per
second, unless it says otherwise.

Single-scan: ``pipeline.run`` on every scan with its velocity from the poses (central
differences, smoothed over a second) and, for presets with an adaptive r_min, r_min chosen once
per second of sensor time from the first scan of the second, each scan deciding alone (as
`batch --no-temporal --set session.decide_once=false`). ``default-once``: the same with one
decision per session, the intensity scale (:mod:`smokeclean.sessions.session_fit`, as `batch
--no-temporal --set session.stretch_gate=false`). ``default-stretch``: and the session's median
gate on the stretches where the sampled scans' own gates collapsed (the sensor inside the
aerosol), as `batch --no-temporal`. Temporal: ``default-stretch`` on every scan, then
:func:`smokeclean.temporal.clean_session` over a sliding window of the session's scans with
their poses and times (as `batch` runs it); ``temporal-once``: the same on ``default-once``.

Metrics, pooled over the scans of a session (counts summed): P, R, F1 of aerosol (label 1);
environment (label 0) kept within 5 m of the sensor; static objects kept (label 2, not a mover);
walking people kept (source walker); moving vehicles kept (source moving_vehicle, tyres and glass
included). ms/scan: the median per scan of the method's own work (for temporal: the window
module only, preparing the scan for the window and judging it, without the single-scan stage).
``--cost`` times both interleaved, each scan cleaned by ``default`` as the window reads it.

    python scripts/bench_sessions.py --cache /tmp/bs                  # every split, every preset
    python scripts/bench_sessions.py --cache /tmp/bs --split tuning --methods default,temporal
    python scripts/bench_sessions.py --cache /tmp/bs --split tuning --set views=4 --methods temporal
    python scripts/bench_sessions.py --cache /tmp/bs --cost --split held-out   # cost per scan
    python scripts/bench_sessions.py --cache /tmp/bs --split tuning --methods default,default-once \
        --session-fixed range_compensation,threshold,sparse_threshold   # the gate fixed too
    python scripts/bench_sessions.py --cache /tmp/bs --split seen --only s30 \
        --methods default-once,default-stretch,temporal-once,temporal   # with and without the
        # session's gate where the sampled scans' own gates collapsed
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

PRESETS = ("default", "paper", "ror", "sor", "dror", "dsor", "lior", "lidror")
# What `batch` runs on every scan before temporal evidence (session.stretch_gate on).
BATCH_SINGLE = "default-stretch"
RATE_HZ = 10.0
SPEED_MPS = 1.2


class Variant(NamedTuple):
    sensor: str
    scene: str
    aerosol: str
    walkers: int
    vehicles: int
    dark_objects: bool
    frames: int
    seed: int
    rate_hz: float = RATE_HZ
    speed_mps: float = SPEED_MPS
    intensity_model: str | None = None  # None: the sensor's own

    def _extras(self, sep: str) -> str:
        """What differs from the usual drive: the intensity model, rate and speed."""
        parts = [] if self.intensity_model is None else [self.intensity_model]
        parts += [f"{self.rate_hz:g}Hz"] if self.rate_hz != RATE_HZ else []
        parts += [f"{self.speed_mps:g}mps"] if self.speed_mps != SPEED_MPS else []
        return "".join(sep + part for part in parts)

    @property
    def name(self) -> str:
        movers = (f" +{self.walkers}w" if self.walkers else "") + \
            (f" +{self.vehicles}v" if self.vehicles else "")
        return (f"{self.sensor} {self.scene} {self.aerosol}{movers}"
                f"{' +dark' if self.dark_objects else ''}{self._extras(' ')} ({self.frames})")

    @property
    def folder(self) -> str:
        return (f"{self.sensor}_{self.scene}_{self.aerosol}_w{self.walkers}v{self.vehicles}"
                f"{'d' if self.dark_objects else ''}_f{self.frames}_s{self.seed}"
                f"{self._extras('_')}")


TUNING = (
    Variant("vlp16", "tunnel", "smoke", 0, 0, True, 30, 100),
    Variant("vlp16", "tunnel", "smoke+dust", 3, 0, True, 30, 101),
    Variant("vlp16", "tunnel", "dust", 3, 1, False, 30, 102),
    Variant("hdl32", "tunnel", "smoke", 3, 0, True, 30, 103),
    Variant("hdl32", "yard", "dust", 3, 1, False, 30, 104),
    Variant("vlp16", "yard", "snow", 3, 1, False, 30, 105),
    Variant("hdl32", "yard", "smoke+dust", 0, 0, True, 30, 106),
    Variant("hdl32", "yard", "dust+snow", 3, 0, False, 30, 107),
)
SEEN = (
    Variant("vlp16", "junction", "smoke+haze+dust", 0, 0, False, 30, 200),
    Variant("vlp16", "junction", "smoke+haze+dust", 3, 0, False, 30, 201),
    Variant("os1-64", "tunnel", "dust", 0, 0, False, 20, 202),
    Variant("os1-64", "junction", "smoke", 3, 0, True, 30, 203),
    Variant("vlp32c", "road", "snow", 3, 1, False, 30, 204),
    Variant("vlp32c", "tunnel", "smoke+dust", 0, 0, True, 30, 205),
    Variant("hdl32", "road", "smoke", 3, 1, False, 30, 206),
    Variant("os1-64", "yard", "dust", 0, 1, False, 30, 207),
    Variant("vlp16", "road", "dust+snow", 3, 0, False, 30, 208),
    Variant("vlp32c", "junction", "smoke+haze", 3, 0, True, 30, 209),
    # the second held-out set, seen since its results were read
    Variant("vlp16", "junction", "smoke+dust", 3, 0, True, 30, 300),
    Variant("os1-64", "tunnel", "smoke+dust", 0, 0, True, 20, 301),
    Variant("hdl32", "junction", "haze+dust", 3, 0, False, 30, 302),
    Variant("vlp32c", "yard", "smoke+snow", 3, 1, False, 30, 303),
    Variant("os0-128", "junction", "dust", 3, 0, False, 15, 304),
    Variant("vlp16", "tunnel", "haze", 3, 1, False, 30, 305, rate_hz=20.0),
    Variant("os1-64", "road", "smoke+snow", 3, 1, False, 30, 306, intensity_model="velodyne"),
    Variant("hdl32", "tunnel", "smoke+haze", 0, 0, True, 30, 307),
    Variant("vlp32c", "road", "dust", 2, 2, False, 30, 308, speed_mps=2.5),
    Variant("vlp16", "yard", "smoke+dust", 3, 1, True, 30, 309),
    # The tenth session of the second held-out set was declared as smoke+haze in the yard, which the
    # simulator refuses (haze is a mine drift's: tunnel and junction only); it became smoke+dust
    # before any figure of it (or of the set) was read.
    # the third held-out set, seen since its results were read
    Variant("vlp16", "road", "smoke", 3, 1, False, 20, 400),
    Variant("hdl32", "junction", "smoke+dust", 3, 0, True, 20, 401),
    Variant("os1-64", "yard", "snow", 2, 1, False, 20, 402),
    Variant("vlp32c", "tunnel", "dust", 3, 0, False, 20, 403, rate_hz=15.0),
    Variant("os0-128", "tunnel", "smoke", 0, 0, True, 12, 404),
    Variant("vlp16", "junction", "haze", 3, 0, False, 20, 405, speed_mps=1.8),
    Variant("hdl32", "road", "none", 3, 2, False, 20, 406),
    Variant("vlp32c", "yard", "dust+snow", 3, 1, False, 20, 407, intensity_model="legacy"),
    Variant("os1-64", "road", "dust", 3, 1, False, 20, 408),
    Variant("hdl32", "tunnel", "smoke+dust", 3, 1, False, 20, 409, speed_mps=0.6),
    # the fourth held-out set, seen since its results were read
    Variant("hdl32", "junction", "smoke", 3, 0, True, 30, 500, speed_mps=2.0),
    Variant("os1-64", "junction", "smoke+dust", 2, 0, False, 20, 501, speed_mps=0.6),
    Variant("vlp32c", "tunnel", "smoke", 3, 0, False, 30, 502),
    Variant("vlp32c", "junction", "none", 3, 1, False, 20, 503),
    Variant("os1-64", "tunnel", "haze", 3, 1, False, 20, 504, rate_hz=20.0),
    Variant("vlp16", "yard", "dust", 3, 1, False, 20, 505, speed_mps=1.8),
    Variant("os0-128", "road", "snow", 3, 1, False, 12, 506),
    Variant("hdl32", "tunnel", "dust", 3, 1, True, 20, 507, rate_hz=15.0),
    Variant("os1-64", "yard", "smoke", 2, 1, False, 20, 508, intensity_model="velodyne"),
    Variant("vlp16", "junction", "haze+dust", 3, 0, True, 20, 509, intensity_model="legacy"),
)
HELD_OUT = (
    Variant("vlp32c", "junction", "smoke", 3, 0, False, 30, 600, speed_mps=2.2),
    Variant("vlp16", "tunnel", "smoke+haze", 3, 0, False, 20, 601, speed_mps=0.8),
    Variant("hdl32", "junction", "dust", 0, 1, True, 20, 602),
    Variant("os0-128", "yard", "none", 3, 1, False, 12, 603),
    Variant("hdl32", "road", "smoke+snow", 3, 1, False, 20, 604, intensity_model="ouster"),
    Variant("os1-64", "junction", "haze+dust", 3, 0, False, 20, 605, rate_hz=15.0),
    Variant("os1-64", "yard", "dust+snow", 2, 1, False, 20, 606, speed_mps=1.8),
    Variant("vlp32c", "tunnel", "smoke+haze", 0, 0, True, 20, 607),
    Variant("vlp32c", "road", "smoke+dust", 2, 2, False, 20, 608),
    Variant("vlp16", "yard", "smoke", 2, 0, False, 30, 609, speed_mps=2.5),
)


SPLITS = {"held-out": HELD_OUT, "seen": SEEN, "tuning": TUNING}
LABELS = {"held-out": "HELD-OUT (results)",
          "seen": "SEEN (the earlier held-out sets, read while tuning; for reference, not a "
                  "result)",
          "tuning": "TUNING (what the options were chosen on; for reference, not a result)"}


class SimSession(NamedTuple):
    scans: list
    poses: np.ndarray
    times: np.ndarray


def load_session(variant: Variant, cache: Path | None) -> SimSession:
    """The simulated session, from ``cache`` when it holds it (written there otherwise)."""
    from smokeclean.io import load
    from smokeclean.sim import simulate_session, write_session
    from smokeclean.trajectories import read_trajectory

    folder = cache / variant.folder if cache else None
    if folder is not None and (folder / "poses.txt").is_file():
        trajectory = read_trajectory(folder / "poses.txt")
        scans = [load(folder / "scans" / f"{i:06d}.pcd") for i in range(len(trajectory))]
        return SimSession(scans, trajectory.poses, trajectory.times_s)
    session = simulate_session(variant.sensor, variant.scene, variant.aerosol,
                               frames=variant.frames, speed_mps=variant.speed_mps,
                               rate_hz=variant.rate_hz, seed=variant.seed,
                               walkers=variant.walkers, vehicles=variant.vehicles,
                               dark_objects=variant.dark_objects,
                               intensity_model=variant.intensity_model)
    if folder is not None:
        write_session(session, folder, overwrite=True)
    return SimSession(session.scans, session.poses, session.times)


class SessionCounts(NamedTuple):
    """Counts of one method over scans: the aerosol and environment counts, and kept / total
    of the static objects, the walkers and the moving vehicles."""

    counts: object
    static: tuple[int, int]
    walkers: tuple[int, int]
    vehicles: tuple[int, int]

    def __add__(self, other):
        from smokeclean.analysis.metrics import pooled

        def add(a, b):
            return (a[0] + b[0], a[1] + b[1])

        return SessionCounts(pooled([self.counts, other.counts]), add(self.static, other.static),
                             add(self.walkers, other.walkers), add(self.vehicles, other.vehicles))


def score_scan(scan, removed: np.ndarray) -> SessionCounts:
    from smokeclean.analysis.metrics import count
    from smokeclean.sim import LABEL_OBJECT, SOURCE_MOVING_VEHICLE, SOURCE_WALKER
    from smokeclean.sim.codes import MOVING_SOURCES

    labels, source = scan.column("label"), scan.column("source")
    kept = ~removed

    def share(mask):
        return (int((mask & kept).sum()), int(mask.sum()))

    static = (labels == LABEL_OBJECT) & ~np.isin(source, MOVING_SOURCES)
    return SessionCounts(count(labels, removed, scan.positions), share(static),
                         share(source == SOURCE_WALKER), share(source == SOURCE_MOVING_VEHICLE))


def session_decided(session: SimSession, base):
    """(``base`` with what `batch` fixes once per session, {scan index as text: (its own
    config, what its report says)} for the scans of a stretch whose sampled scans' own gates
    collapsed, with ``session.stretch_gate``), as :mod:`smokeclean.sessions.session_fit` fits
    them over the scans it samples."""
    from smokeclean.sessions.session_fit import (
        collapsed_stretches,
        fit_session,
        fixed_config,
        sample_indices,
        stretch_configs,
    )

    picks = sample_indices(len(session.scans), base.session.sample_scans)
    fitted, gates = fit_session([session.scans[i] for i in picks], base)
    decided = fixed_config(base, fitted)
    collapsed = collapsed_stretches([str(i) for i in picks], gates)
    return decided, stretch_configs(decided, [str(i) for i in range(len(session.scans))],
                                    collapsed)


def single_scan(session: SimSession, preset: str, once: bool = False, stretch: bool = False
                ) -> tuple[list[np.ndarray], list[float], list]:
    """(removed mask per scan, ms per scan, results): ``preset`` on every scan with its velocity
    and the once-a-second r_min, as `batch` runs it (``once``: with one decision per session,
    the intensity scale, as `batch --set session.stretch_gate=false`; ``stretch``: and the
    session's median gate on the stretches where the sampled scans' own gates collapsed, as
    `batch`; neither: each scan decides alone, as `batch --set session.decide_once=false`)."""
    import dataclasses

    from smokeclean.config import preset_config
    from smokeclean.pipeline import adaptive_r_min, run
    from smokeclean.sessions.velocity import once_per_second, scan_velocities_mps

    base, own = preset_config(preset), {}
    if once or stretch:
        base = dataclasses.replace(base, session=dataclasses.replace(base.session,
                                                                     stretch_gate=stretch))
        base, own = session_decided(session, base)
    velocities = scan_velocities_mps(session.times, session.poses[:, :3, 3], session.times)
    adaptive = base.range.split and base.range.min_range_m is None
    firsts = once_per_second(session.times) if adaptive else [None] * len(session.scans)
    chosen: dict[int, float | None] = {}
    removed, ms, results = [], [], []
    for i, (scan, velocity, first) in enumerate(zip(session.scans, velocities, firsts)):
        scan_base = own.get(str(i), (base, None))[0]
        config = dataclasses.replace(scan_base, range=dataclasses.replace(
            scan_base.range, velocity_mps=round(float(velocity), 6)))
        if first is not None:
            if first not in chosen:
                chosen[first] = adaptive_r_min(session.scans[first], config)
            config = dataclasses.replace(config, range=dataclasses.replace(
                config.range, min_range_m=chosen[first]))
        started = time.perf_counter()
        result = run(scan, config, empty_ok=True)
        ms.append((time.perf_counter() - started) * 1e3)
        removed.append(result.smoke_mask)
        results.append(result)
    return removed, ms, results


def pooled_counts(session: SimSession, removed: list[np.ndarray]) -> SessionCounts:
    total = None
    for scan, mask in zip(session.scans, removed):
        counts = score_scan(scan, mask)
        total = counts if total is None else total + counts
    return total


def _percent(pair: tuple[int, int]) -> str:
    kept, total = pair
    return f"{100 * kept / total:.2f}" if total else "n/a"


def _ratio(value: float) -> str:
    return "n/a" if value != value else f"{value:.3f}"


ROW_HEADER = ["session", "method", "P", "R", "F1", "env <5 m kept %", "static objects kept %",
              "walkers kept %", "moving vehicles kept %", "ms/scan"]


def row(name: str, method: str, counts: SessionCounts, ms: list[float]) -> list[str]:
    c = counts.counts
    return [name, method, _ratio(c.precision), _ratio(c.recall), _ratio(c.f1),
            "n/a" if not c.environment_near else f"{100 * c.env_kept_near:.2f}",
            _percent(counts.static), _percent(counts.walkers), _percent(counts.vehicles),
            f"{np.median(ms):.1f}" if ms else "n/a"]


def markdown(rows: list[list[str]]) -> str:
    from smokeclean.tables import markdown_table

    return markdown_table(ROW_HEADER, rows, [False, False] + [True] * (len(ROW_HEADER) - 2))


def parse_options(pairs: list[str]) -> dict:
    """``name=value`` pairs as TemporalConfig overrides, each value of the option's type."""
    from dataclasses import fields

    from smokeclean.temporal import TemporalConfig

    kinds = {f.name: type(f.default) for f in fields(TemporalConfig)}
    options = {}
    for pair in pairs:
        name, _, value = pair.partition("=")
        if name not in kinds:
            raise SystemExit(f"unknown temporal option {name!r}; choose from {', '.join(kinds)}")
        kind = kinds[name]
        options[name] = value.lower() in ("1", "true", "yes") if kind is bool else kind(value)
    return options


def run_variant(variant: Variant, cache: Path | None, methods: list[str],
                options: dict) -> dict[str, tuple[SessionCounts, list[float]]]:
    """{method: (pooled counts, ms per scan)} of one session."""
    session = load_session(variant, cache)
    out = {}
    own = {}  # the single-scan results temporal evidence starts from
    for method in methods:
        if method.startswith("temporal"):
            continue
        preset = method.removesuffix("-stretch").removesuffix("-once")
        removed, ms, results = single_scan(session, preset, once=method.endswith(
            ("-once", "-stretch")), stretch=method.endswith("-stretch"))
        if method in ("default-once", "default-stretch"):
            own[method] = results
        out[method] = (pooled_counts(session, removed), ms)
    for method in [m for m in methods if m.startswith("temporal")]:
        from smokeclean.temporal import clean_session

        start = "default-once" if method == "temporal-once" else BATCH_SINGLE
        if start not in own:
            own[start] = single_scan(session, "default", once=True,
                                     stretch=start == "default-stretch")[2]
        temporal = list(clean_session(zip(session.scans, own[start]), session.poses,
                                      session.times, **options))
        out[method] = (pooled_counts(session, [r.smoke_mask for r in temporal]),
                       [r.milliseconds for r in temporal])
    return out


COST_HEADER = ["session", "points/scan", "default ms/scan", "temporal ms/scan",
               "temporal / default"]


def cost_row(variant: Variant, cache: Path | None, options: dict) -> list[str]:
    """Medians per scan of ``default`` and of temporal evidence (preparing a scan for the
    window and judging it), interleaved: each scan is cleaned as the window reads it."""
    from smokeclean.config import preset_config
    from smokeclean.pipeline import run
    from smokeclean.temporal import clean_session

    session = load_session(variant, cache)
    config = preset_config("default")
    default_ms = []

    def cleaned():
        for scan in session.scans:
            started = time.perf_counter()
            result = run(scan, config, empty_ok=True)
            default_ms.append((time.perf_counter() - started) * 1e3)
            yield scan, result

    temporal_ms = [r.milliseconds for r in clean_session(cleaned(), session.poses,
                                                          session.times, **options)]
    default, temporal = float(np.median(default_ms)), float(np.median(temporal_ms))
    return [variant.name, str(int(np.median([len(s) for s in session.scans]))),
            f"{default:.1f}", f"{temporal:.1f}", f"{temporal / default:.2f}"]


def cost_table(rows: list[list[str]]) -> str:
    from smokeclean.tables import markdown_table

    return markdown_table(COST_HEADER, rows, [False] + [True] * (len(COST_HEADER) - 1))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", choices=tuple(SPLITS) + ("all",), default="all",
                        help="which sessions: held-out (the results), seen, tuning or all")
    parser.add_argument("--cache", type=Path, help="folder caching the simulated sessions")
    parser.add_argument("--methods", default=",".join(PRESETS + ("default-once", "temporal")),
                        help="comma-separated presets (PRESET-once: with one decision per "
                        "session; PRESET-stretch: and the session's gate on the stretches where "
                        "the scans' own gates collapsed), and/or temporal (on default-stretch, "
                        "as batch) and temporal-once (on default-once)")
    parser.add_argument("--session-fixed", metavar="OPTION,...",
                        help="the aerosol options one decision per session fixes [default: "
                        "smokeclean.sessions.session_fit.FIXED]")
    parser.add_argument("--only", default="", help="run only the sessions whose folder name "
                        "contains one of these comma-separated texts")
    parser.add_argument("--set", action="append", default=[], metavar="OPTION=VALUE",
                        help="a temporal option (repeatable)")
    parser.add_argument("--cost", action="store_true",
                        help="only the cost table: default and temporal per scan, interleaved")
    args = parser.parse_args(argv)

    from smokeclean.pipeline import preload

    preload()
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    options = parse_options(args.set)
    if args.session_fixed:
        from smokeclean.sessions import session_fit

        session_fit.FIXED = {"aerosol": tuple(args.session_fixed.split(","))}
    if args.cache:
        args.cache.mkdir(parents=True, exist_ok=True)
    print("command: python scripts/bench_sessions.py " + " ".join(
        sys.argv[1:] if argv is None else argv) + "\n")
    splits = [(name, items) for name, items in SPLITS.items() if args.split in (name, "all")]
    only = [text for text in args.only.split(",") if text]

    def chosen(variant: Variant) -> bool:
        return not only or any(text in variant.folder for text in only)

    started = time.perf_counter()
    if args.cost:
        rows = [cost_row(v, args.cache, options) for _, items in splits for v in items
                if chosen(v)]
        print(cost_table(rows))
        return 0
    for split, variants in splits:
        rows, totals = [], {}
        for variant in variants:
            if not chosen(variant):
                continue
            results = run_variant(variant, args.cache, methods, options)
            for method, (counts, ms) in results.items():
                rows.append(row(variant.name, method, counts, ms))
                before = totals.get(method)
                totals[method] = (counts if before is None else before[0] + counts,
                                  (before[1] if before else []) + ms)
            print(f"  {variant.name}: done ({time.perf_counter() - started:.0f} s)",
                  file=sys.stderr)
        label = LABELS[split]
        print(f"## {label}\n")
        print(markdown(rows) + "\n")
        print("Pooled over the split:\n")
        print(markdown([row("all", m, c, ms) for m, (c, ms) in totals.items()]) + "\n")
    print(f"(benchmark took {time.perf_counter() - started:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    from smokeclean.errors import SmokecleanError

    try:
        sys.exit(main())
    except SmokecleanError as error:
        print(f"bench_sessions: {error}", file=sys.stderr)
        sys.exit(1)
