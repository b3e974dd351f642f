"""The aerosol stage (``default``): an intensity gate from the lowest intensity mode, then the
geometry of the dark points: isolated for their range (snow, haze) or a volume near the sensor
(dust, thick smoke), with dark neighbours, in large connected groups.

It follows the paper's reading of aerosol (weak returns, Sec. III-B; sparse or scattered in
depth, Sec. III-C) and was measured on real snow and mine-dust frames (docs/quality.md): the
gate is :mod:`smokeclean.filters.intensity_gate`, the geometry :mod:`smokeclean.filters.aerosol`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from smokeclean.filters.aerosol import Seeds, aerosol_seeds, resolve_seeds, surface_floor_m
from smokeclean.filters.intensity import WeibullFit
from smokeclean.filters.intensity_gate import (Gate, intensity_gate, range_compensated,
                                               reference_intensity)
from smokeclean.filters.neighbors import kdtree
from smokeclean.filters.radius import azimuth_ratios, azimuth_resolution_rad
from smokeclean.options import Section, band_option, option
from smokeclean.stages.base import GroupTest, ScanView, Stage, StageFit, StageOutput


@dataclass(frozen=True)
class AerosolConfig(Section):
    SECTION = "aerosol"
    enabled: bool = option(False, "run the aerosol stage (the default preset's)")
    band: str = band_option("all")
    quantile: float = option(0.7, "I_th = Q(p) of the Weibull fitted to the lowest intensity "
                             "mode (interval-censored, right-truncated)", lo=0, hi=1,
                             lo_open=True, hi_open=True, eq="Eq. 4b")
    fallback_quantile: float = option(0.10, "no separate low mode: the paper's Weibull of every "
                                      "value, I_th = Q(p)", lo=0, hi=1, lo_open=True,
                                      hi_open=True, eq="Eq. 4b")
    max_ratio: float = option(0.5, "I_th is at most this times the median intensity", lo=0,
                              lo_open=True)
    sparse_ratio: float = option(2.0, "the isolated test looks at I <= sparse_ratio x I_th",
                                 lo=1)
    k_nn: int = option(16, "neighbours per candidate: thickness, graph and join",
                       unit="points", lo=3, hi=64)
    k_context: int = option(8, "dark context: these nearest neighbours ...", unit="points",
                            lo=1, hi=64)
    context_ratio: float = option(1.5, "... all darker than context_ratio x the branch's gate",
                                  lo=0, lo_open=True)
    beta: float = option(3.0, "isolated: no other point within beta alpha r (DROR's beta)",
                         lo=0, lo_open=True)
    thickness: float = option(0.8, "volume: sqrt(lambda_3) of the k_nn neighbourhood > "
                              "thickness alpha r ...", lo=0)
    noise_multiple: float = option(3.0, "... and > noise_multiple x the scan's surface floor",
                                   lo=0)
    dense_range_m: float = option(10.0, "the volume test runs within this range (paper: r_min "
                                  "<= 10 m)", unit="m", lo=0)
    min_component: int = option(64, "seeds in k-nn graph components smaller than this are "
                                "kept", unit="points", lo=1)
    join_share: float = option(0.375, "a candidate joins when this share of k_nn kept seeds "
                               "list it among their nearest", lo=0, hi=1)
    range_compensation: str = option("auto", "auto: I r^2 when the median intensity falls "
                                     "with range as a photon signal does; off", 
                                     choices=("auto", "off"))
    reference: str = option("range", "surfaces' intensity: range (brightest range bin's median) "
                            "or median", choices=("range", "median"))
    constant_intensity: str = option("off", "one intensity value: off (remove nothing, with a "
                                     "warning) or geometry (every point a candidate)",
                                     choices=("off", "geometry"))
    threshold: float | None = option(None, "fixed I_th on the sensor's scale (null: fitted per "
                                     "run; maps: fitted once)", nullable=True)
    sparse_threshold: float | None = option(None, "fixed gate of the isolated test (with "
                                            "threshold)", nullable=True)
    beam_spacing_rad: float = option(0.0, "alpha (0: measured from the cloud; maps: fitted "
                                     "once)", unit="rad", lo=0, hi=0.2)
    surface_floor_m: float | None = option(None, "fixed surface floor (null: measured; maps: "
                                           "fitted once)", unit="m", lo=0, nullable=True)
    max_distance_m: float | None = option(None, "neighbours searched within this distance "
                                          "(null: unbounded; maps: the tile halo)", unit="m",
                                          lo=0, lo_open=True, nullable=True)

    def check(self) -> None:
        from smokeclean.errors import ConfigError

        if self.k_context > self.k_nn:
            raise ConfigError(f"aerosol.k_context must be at most aerosol.k_nn; got "
                              f"{self.k_context} > {self.k_nn}")


@dataclass(frozen=True)
class AerosolDetails:
    """What the stage found: the gate's branch and I_th (``sparse_threshold`` for the isolated
    test), alpha, the surface floor, and the candidates and seeds at each step."""

    branch: str
    threshold: float | None = None
    sparse_threshold: float | None = None
    fit: WeibullFit | None = None
    alpha_rad: float | None = None
    floor_m: float | None = None
    candidates: int = 0
    seeds_dense: int = 0
    seeds_sparse: int = 0
    seeds_kept: int = 0
    notes: tuple[str, ...] = ()


def _gate(values: np.ndarray, cfg: AerosolConfig, reference: float | None = None
          ) -> tuple[float | None, float | None, Gate]:
    """(I_th, the isolated test's gate, the gate) from ``values`` unless fixed."""
    if cfg.threshold is not None:
        sparse = cfg.sparse_threshold if cfg.sparse_threshold is not None \
            else cfg.sparse_ratio * cfg.threshold
        return cfg.threshold, sparse, Gate(cfg.threshold, "fixed")
    gate = intensity_gate(values, quantile=cfg.quantile, fallback_quantile=cfg.fallback_quantile,
                          max_ratio=cfg.max_ratio, reference=reference)
    if gate.threshold is None:
        return None, None, gate
    return gate.threshold, gate.scaled(cfg.sparse_ratio), gate


def _fit_of(gate: Gate, values: np.ndarray, threshold: float) -> WeibullFit | None:
    """The gate's Weibull as a WeibullFit standing for the points it models: those at or below
    I_th over the fit's cdf there."""
    if gate.fit is None or not np.isfinite(threshold):
        return None
    shape, scale = gate.fit
    seen = -np.expm1(-((threshold / scale) ** shape))
    return WeibullFit(shape, scale, 0.0, int((values <= threshold).sum() / max(seen, 1e-9)))


def _bound(cfg: AerosolConfig) -> float:
    return np.inf if cfg.max_distance_m is None else cfg.max_distance_m


def seeds_of(scan: ScanView, index: np.ndarray, cfg: AerosolConfig, queries=None):
    """(Seeds with indices into ``index``, details) of the candidates among ``queries``
    (positions within ``index``; default all), or (None, details) when nothing is tested."""
    values = scan.intensity[index]
    ranges = scan.ranges_m[index]
    compensated = False
    if cfg.range_compensation == "auto":
        values, compensated = range_compensated(values, ranges)
    reference = reference_intensity(values, ranges) if cfg.reference == "range" \
        else float(np.median(values))
    threshold, sparse_threshold, gate = _gate(values, cfg, reference)
    geometry = threshold is None and cfg.constant_intensity == "geometry"
    if threshold is None and not geometry:
        return None, AerosolDetails(gate.branch)
    if geometry:
        threshold = sparse_threshold = np.inf
    points = scan.positions[index]
    tree = kdtree(points)
    alpha = cfg.beam_spacing_rad or azimuth_resolution_rad(points, scan.ranges_xy_m[index],
                                                           sample=500, tree=tree)
    floor = cfg.surface_floor_m
    if floor is None:
        near = ranges <= np.percentile(ranges[values <= sparse_threshold], 90) \
            if (values <= sparse_threshold).any() else np.zeros(len(index), bool)
        floors = surface_floor_m(points, (values > reference) & near, cfg.k_nn,
                                 max_distance_m=_bound(cfg), tree=tree)
        floor = float(np.median(floors)) if len(floors) else 0.0
    seeds = aerosol_seeds(points, ranges, values, threshold=threshold,
                          sparse_threshold=sparse_threshold, alpha_rad=alpha, floor_m=floor,
                          k_nn=cfg.k_nn, k_context=cfg.k_context,
                          context_ratio=cfg.context_ratio, beta=cfg.beta,
                          thickness=cfg.thickness, noise_multiple=cfg.noise_multiple,
                          dense_range_m=cfg.dense_range_m, geometry_only=geometry,
                          max_distance_m=_bound(cfg), queries=queries, tree=tree)
    details = AerosolDetails(gate.branch, threshold, sparse_threshold,
                             _fit_of(gate, values, threshold), alpha, floor,
                             len(seeds.candidates), seeds.dense, seeds.sparse,
                             notes=tuple(gate.notes))
    return seeds, details


def apply(scan: ScanView, index: np.ndarray, cfg: AerosolConfig, earlier) -> StageOutput:
    seeds, details = seeds_of(scan, index, cfg)
    if seeds is None:
        return StageOutput.keep_all(len(index), "intensity holds one value, so there is no "
                                    "dark return to test (aerosol.constant_intensity: "
                                    "geometry tests every point)", details)
    removed, kept = _resolve(seeds, len(index), cfg)
    return StageOutput(~removed, replace(details, seeds_kept=kept), details.notes)


def _resolve(seeds: Seeds, n_points: int, cfg: AerosolConfig) -> tuple[np.ndarray, int]:
    return resolve_seeds(seeds.candidates, seeds.rows, seeds.neighbours, n_points,
                         min_component=cfg.min_component, join_share=cfg.join_share,
                         k_nn=cfg.k_nn)


# --- maps: fit once, seeds per tile, components over the whole map ----------------------------

def _gather(scan: ScanView, index: np.ndarray, sample: np.ndarray, cfg: AerosolConfig,
            bound_m: float) -> tuple[np.ndarray, ...]:
    """The sampled points' intensities, beam-spacing ratios, and the thickness of their
    neighbourhoods within the volume test's range (with their intensities)."""
    values = scan.intensity[index]
    points = scan.positions[index]
    ratios = azimuth_ratios(points, scan.ranges_xy_m[index], sample, max_distance_m=bound_m)
    near = sample[scan.ranges_m[index][sample] <= cfg.dense_range_m]
    mask = np.zeros(len(index), dtype=bool)
    mask[near] = True
    floors = surface_floor_m(points, mask, cfg.k_nn, sample=len(near), max_distance_m=bound_m)
    return values[sample], ratios, floors, values[near] if len(floors) else np.zeros(0)


def _combine(parts: list, cfg: AerosolConfig) -> dict:
    """I_th of the pooled sample, alpha (median ratio) and the surface floor (median thickness
    of the sampled points brighter than the sample's median)."""
    values, ratios, floors, floor_values = (
        np.concatenate([p[i] for p in parts]) if parts else np.zeros(0) for i in range(4))
    bright = floor_values > np.median(values) if len(values) else np.zeros(0, dtype=bool)
    out = {"beam_spacing_rad": float(np.median(ratios)) if len(ratios) else np.deg2rad(0.2),
           "surface_floor_m": float(np.median(floors[bright])) if bright.any() else 0.0}
    threshold, sparse, _ = _gate(values, cfg) if len(values) else (None, None, None)
    if threshold is not None:
        out.update(threshold=threshold, sparse_threshold=sparse)
    return out


def _tile_seeds(scan: ScanView, index: np.ndarray, queries: np.ndarray,
                cfg: AerosolConfig) -> Seeds | None:
    return seeds_of(scan, index, cfg, queries)[0]


STAGE = Stage(12, "The aerosol stage (default)", AerosolConfig, apply,
              needs=frozenset({"intensity", "origin"}), fit=StageFit(_gather, _combine),
              reach=lambda cfg, reach: _bound(cfg),
              groups=GroupTest(_tile_seeds, lambda seeds, n, cfg: _resolve(seeds, n, cfg)[0]))
