"""What the ``default`` preset sees in each map of ``bench_map_kinds.py`` (``--analyse``): the
intensity gate as the map run fits it, the intensities of aerosol and surfaces on the map's
scale, and the geometry of aerosol against surfaces. Numbers only; no tuning.

The gate is recomputed exactly as ``clean_map`` fits it (the same sampled points, ranges to the
nearest pose of the trajectory file, the same range-compensation decision and reference), and
checked against the fitted I_th the map run reports.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

K_NN = 16            # the aerosol stage's k_nn: its thickness neighbourhood
RADIUS_M = 0.3       # neighbour counts within this ball


def _percentiles(values: np.ndarray, q=(5, 50, 95)) -> str:
    if not len(values):
        return "-"
    return " / ".join(f"{v:.3g}" for v in np.percentile(values, q))


def _share(mask: np.ndarray) -> str:
    return f"{100 * mask.mean():.1f}" if len(mask) else "-"


def _median(values: np.ndarray, scale: float = 1.0) -> str:
    return f"{scale * np.median(values):.3g}" if len(values) else "-"


def gate_seen(cloud, trajectory_m: np.ndarray) -> dict:
    """What ``default``'s aerosol stage sees with the trajectory, as the map run fits it and
    finds its seeds (``seeds_of`` without a range image, groups resolved over the whole map, as
    the tiled run does): the gate (recomputed from the sampled points on the gate's scale,
    checked against the fitted I_th), their labels, and the funnel of the stage: candidates,
    dense and isolated seeds, the seeds in groups large enough to be removed, and the seeds
    there would be without the dark-context test and without the thickness test."""
    import dataclasses

    from smokeclean.config import preset_config
    from smokeclean.filters.aerosol import resolve_seeds
    from smokeclean.filters.intensity_gate import (
        intensity_gate,
        photon_signal,
        range_compensated,
        reference_intensity,
    )
    from smokeclean.maps.clean import clean_map
    from smokeclean.maps.origins import nearest_origins
    from smokeclean.pipeline import prepare
    from smokeclean.stages import REGISTRY
    from smokeclean.stages.aerosol import seeds_of

    result = clean_map(cloud, preset_config("default"), trajectory_m, jobs=1)
    config = result.config
    cfg = config.aerosol
    nearest, _ = nearest_origins(cloud, trajectory_m)
    prepared = prepare(cloud, config, trajectory_m[nearest])
    stage = next(s for s in REGISTRY if s.name == "aerosol")
    index = np.flatnonzero(prepared.split.bands[prepared.band(stage)])
    sample = result.sample[np.isin(result.sample, index)]
    values = prepared.scan.intensity[sample]
    ranges = prepared.scan.ranges_m[sample]
    compensated = photon_signal(values, ranges) if cfg.range_compensation == "auto" \
        else cfg.range_compensation == "on"
    if compensated:
        values = range_compensated(values, ranges)
    gate = intensity_gate(values, quantile=cfg.quantile,
                          fallback_quantile=cfg.fallback_quantile, max_ratio=cfg.max_ratio,
                          reference=reference_intensity(values, ranges), no_mode=cfg.no_mode)
    funnel = {}
    for name, settings in (("as run", cfg),
                           ("no context", dataclasses.replace(cfg, context_ratio=1e12)),
                           ("no thickness", dataclasses.replace(cfg, thickness=0.0,
                                                                noise_multiple=0.0))):
        seeds, details = seeds_of(prepared.scan, index, settings)
        removed, grouped = resolve_seeds(seeds.candidates, seeds.rows, seeds.neighbours,
                                       len(index), min_component=settings.min_component,
                                       join_share=settings.join_share, k_nn=settings.k_nn) \
            if seeds is not None else (np.zeros(len(index), bool), 0)
        funnel[name] = dataclasses.replace(details, seeds_kept=grouped)
        if name == "as run":
            stage_removed = int(removed.sum())
    every = prepared.scan.intensity[index]
    if compensated:
        every = range_compensated(every, prepared.scan.ranges_m[index])
    sparse_gate = funnel["as run"].sparse_threshold
    candidate = every <= sparse_gate if sparse_gate is not None else np.zeros(len(index), bool)
    return {"gate": gate, "values": values, "labels": cloud.column("label")[sample],
            "compensated": compensated, "fitted": result.fitted.get("aerosol", {}),
            "removed": int(result.smoke_mask.sum()), "stage_removed": stage_removed,
            "funnel": funnel,
            "candidate_aerosol": _share(cloud.column("label")[index][candidate] == 1)}


def _geometry(points: np.ndarray, labels: np.ndarray, ranges: np.ndarray, sample: int = 4000):
    """Nearest-neighbour distance, neighbours within RADIUS_M and local thickness (sqrt of the
    smallest eigenvalue of the K_NN covariance) of up to ``sample`` aerosol and environment
    points each."""
    from smokeclean.filters.aerosol import local_thickness
    from smokeclean.filters.neighbors import kdtree

    tree = kdtree(points)
    out = {}
    for name, code in (("aerosol", 1), ("env", 0)):
        index = np.flatnonzero(labels == code)
        index = index[np.linspace(0, len(index) - 1, min(sample, len(index))).astype(int)] \
            if len(index) else index
        if len(index) == 0 or len(points) <= K_NN:
            out[name] = (np.zeros(0),) * 4
            continue
        distance, neighbours = tree.query(points[index], k=K_NN + 1)
        counts = np.array([len(n) - 1 for n in tree.query_ball_point(points[index], RADIUS_M)])
        out[name] = (distance[:, 1], counts, local_thickness(points, neighbours[:, 1:]),
                     ranges[index])
    return out


def _mixing(cache: Path, spec) -> tuple[str, str, str]:
    """(median returns per map point, aerosol points made of aerosol returns only %,
    environment points with some aerosol return %): the map rebuilt from the cached session
    with its provenance."""
    from bench_map_kinds import load_session

    from smokeclean.sim.maps import build_map
    from smokeclean.sim.maps.points import aerosol_share

    session = load_session(cache, spec.session)
    slam_map = build_map(session, spec.kind, spec.leaf_m)
    label = slam_map.cloud.fields["label"]
    returns_label = np.concatenate([scan.fields["label"] for scan in session.scans])
    share = aerosol_share(slam_map.made_of, returns_label)
    made = np.bincount(slam_map.made_of.point, minlength=len(label))
    return (_median(made), _share(share[label == 1] == 1.0), _share(share[label == 0] > 0))


def _fractions(values: np.ndarray) -> tuple[str, str]:
    """(integer-valued %, k/2, k/3 or k/4 but not integer %): the averaged intensity grid."""
    integer = np.isclose(values, np.round(values))
    small = np.isclose(values * 12, np.round(values * 12)) & ~integer
    return _share(integer), _share(small)


def analyse_map(cache: Path, spec) -> dict:
    """The rows of the analysis tables for the map of ``spec``."""
    from bench_map_kinds import map_folder

    import smokeclean
    from smokeclean.filters.intensity_modes import quantisation_step
    from smokeclean.maps.origins import nearest_origins
    from smokeclean.sim.maps import MANIFEST
    from smokeclean.trajectories import read_trajectory

    folder = map_folder(cache, spec)
    facts = json.loads((folder / MANIFEST).read_text())
    cloud = smokeclean.load(folder / facts["map"])
    trajectory = read_trajectory(folder / facts["trajectory"]).positions_m
    seen = gate_seen(cloud, trajectory)
    gate, values, labels, fit = seen["gate"], seen["values"], seen["labels"], seen["fitted"]
    fitted, removed = fit.get("threshold"), seen["removed"]
    name = folder.name
    threshold = gate.threshold
    dark = values <= threshold if threshold is not None else np.zeros(len(values), bool)
    intensity = cloud.column("intensity").astype(np.float64)
    label = cloud.column("label")
    aerosol, env = intensity[label == 1], intensity[label == 0]
    grid = quantisation_step(intensity)
    gate_row = [name, gate.branch, "-" if threshold is None else f"{threshold:.3g}",
                "-" if fitted is None else f"{fitted:.3g}",
                "yes" if seen["compensated"] else "no",
                str(gate.mode_levels), _share(dark), _share(dark[labels == 1]),
                _share(dark[labels == 0]), f"{100 * removed / len(cloud):.2f}"]
    intensity_row = [name, _percentiles(aerosol), _percentiles(env), _share(aerosol == 0),
                     _share(env == 0), *_fractions(intensity), str(len(np.unique(intensity))),
                     "-" if grid is None else f"{grid[0]:.3g}", *_mixing(cache, spec)]
    _, ranges = nearest_origins(cloud, trajectory)
    geometry = _geometry(cloud.positions, label, ranges)
    a, e = geometry["aerosol"], geometry["env"]
    geometry_row = [name, _median(a[0], 100), _median(e[0], 100), _median(a[1]), _median(e[1]),
                    _median(a[2], 100), _median(e[2], 100),
                    f"{100 * fit.get('min_spacing_m', np.nan):.3g}",
                    f"{100 * fit.get('surface_floor_m', np.nan):.3g}", _median(a[3]),
                    _median(e[3])]
    run, free, flat = (seen["funnel"][k] for k in ("as run", "no context", "no thickness"))
    funnel_row = [name, str(run.candidates), seen["candidate_aerosol"],
                  str(run.seeds_dense), str(run.seeds_sparse),
                  str(run.seeds_kept), str(free.seeds_dense + free.seeds_sparse),
                  str(flat.seeds_dense + flat.seeds_sparse),
                  f"{np.degrees(run.alpha_rad):.3g}" if run.alpha_rad else "-",
                  str(seen["stage_removed"]), str(removed)]
    return {"gate": gate_row, "intensity": intensity_row, "geometry": geometry_row,
            "funnel": funnel_row}


def analyse(cache: Path, specs) -> str:
    from bench_map_kinds import _markdown

    rows = [analyse_map(cache, spec) for spec in specs]
    return "\n".join([
        "**What `default`'s intensity gate saw** (with the trajectory; the sampled points "
        "within r_max, on the gate's scale: I r^2 when range-compensated)\n",
        _markdown(["map", "branch", "I_th", "fitted I_th", "I r^2", "mode levels",
                   "<= I_th all %", "<= I_th aerosol %", "<= I_th env %", "removed %"],
                  [r["gate"] for r in rows]),
        "\n**Intensities on the map's scale** (percentiles p5 / p50 / p95 and exact zeros of "
        "every aerosol and environment point; values on the integer grid and on k/2, k/3, k/4; "
        "the grid step the gate finds; how many returns make a map point, aerosol points made "
        "of aerosol only, environment points with some aerosol in them)\n",
        _markdown(["map", "aerosol I", "env I", "aerosol = 0 %", "env = 0 %", "integer %",
                   "k/2-k/4 %", "distinct values", "grid step", "returns per point",
                   "pure aerosol %", "env with aerosol %"], [r["intensity"] for r in rows]),
        "\n**What `default`'s aerosol stage found** (with the trajectory, the whole map as one "
        "tile: candidates I <= 2 I_th and the aerosol among them; dense seeds (dark, within "
        "10 m, dark context, thick) and isolated seeds (no point within beta alpha r, dark "
        "context); seeds in groups of at least 64 (the others stay); the seeds without the "
        "dark-context test and without the thickness test; alpha; points the stage removes, and "
        "what the tiled map run removed)\n",
        _markdown(["map", "candidates", "aerosol in them %", "dense seeds", "isolated seeds",
                   "seeds in groups >= 64", "seeds, no context", "seeds, no thickness",
                   "alpha deg", "removed", "map run removed"],
                  [r["funnel"] for r in rows]),
        f"\n**Geometry** (medians over up to 4000 points of each class: nearest-neighbour "
        f"distance, neighbours within {RADIUS_M} m, thickness sqrt(lambda_3) of the {K_NN} "
        "nearest; the fitted spacing floor s_min and surface floor; range to the nearest "
        "pose)\n",
        _markdown(["map", "NN aerosol cm", "NN env cm", "nbrs aerosol", "nbrs env",
                   "thick aerosol cm", "thick env cm", "s_min cm", "floor cm",
                   "range aerosol m", "range env m"], [r["geometry"] for r in rows]),
    ])
