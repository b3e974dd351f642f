"""The classic filters, as stages of the same machinery so one run can compare them.

ROR and SOR (PCL / Open3D), DROR (Charron et al. 2018), DSOR (Kurup & Bos 2021), LIOR (Park et
al. 2020) and LIDROR (Afzalaghaeinaeini et al. 2022). Their presets run them over the whole
cloud, as published (``range.split: false``, ``range.apply_max_range: false``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.filters.radius import azimuth_ratios, dror_keep, low_intensity, ror_keep
from smokeclean.filters.statistical import (
    Moments,
    dsor_distances,
    dsor_keep,
    sor_distances,
    sor_keep,
)
from smokeclean.options import (
    Section,
    band_option,
    fixed_mean_option,
    fixed_std_option,
    option,
    search_bound_option,
)
from smokeclean.stages.base import Reach, ScanView, Stage, StageFit, StageOutput, fixed_moments


@dataclass(frozen=True)
class RorConfig(Section):
    SECTION = "ror"
    enabled: bool = option(False, "run 3D radius outlier removal (PCL/Open3D ROR)")
    band: str = band_option("all")
    radius_m: float = option(0.15, "search radius", unit="m", lo=0, hi=10, lo_open=True)
    min_neighbors: int = option(6, "keep a point with at least this many other points in the "
                                "radius (Open3D nb_points)", unit="points", lo=1, hi=256)


@dataclass(frozen=True)
class SorConfig(Section):
    SECTION = "sor"
    enabled: bool = option(False, "run statistical outlier removal (Open3D SOR)")
    band: str = band_option("all")
    k: int = option(20, "neighbours, the point itself included (Open3D nb_neighbors)",
                    unit="points", lo=2, hi=256)
    std_ratio: float = option(2.0, "keep mean distance <= mu + std_ratio sigma", lo=0)
    max_distance_m: float | None = search_bound_option()
    mean_m: float | None = fixed_mean_option()
    std_m: float | None = fixed_std_option()


@dataclass(frozen=True)
class DrorConfig(Section):
    SECTION = "dror"
    enabled: bool = option(False, "run dynamic radius outlier removal (Charron 2018)")
    band: str = band_option("all")
    radius_multiplier: float = option(3.0, "beta: search radius = beta alpha r_xy", lo=0,
                                      lo_open=True)
    azimuth_resolution_deg: float = option(0.0, "alpha, horizontal angular resolution (0: "
                                           "measured from the scan)", unit="deg", lo=0, hi=10)
    min_search_radius_m: float = option(0.04, "SR_min", unit="m", lo=0)
    min_neighbors: int = option(3, "k_min, the point itself counted", unit="points", lo=1,
                                hi=256)


@dataclass(frozen=True)
class DsorConfig(Section):
    SECTION = "dsor"
    enabled: bool = option(False, "run dynamic statistical outlier removal (Kurup & Bos 2021)")
    band: str = band_option("all")
    k: int = option(4, "nearest neighbours (the point itself excluded)", unit="points", lo=1,
                    hi=256)
    std_mul: float = option(0.01, "s: global threshold mu + s sigma", lo=0)
    range_mul: float = option(0.05, "threshold scaled per point by range_mul x r", unit="1/m",
                              lo=0, lo_open=True)
    max_distance_m: float | None = search_bound_option()
    mean_m: float | None = fixed_mean_option()
    std_m: float | None = fixed_std_option()


@dataclass(frozen=True)
class LiorConfig(Section):
    SECTION = "lior"
    enabled: bool = option(False, "run low-intensity outlier removal (Park 2020)")
    band: str = band_option("all")
    intensity_quantile: float = option(0.1, "intensity gate: at or below this quantile of the "
                                       "cloud's intensities (ties included; no fixed scale is "
                                       "assumed)", lo=0, hi=1)
    intensity_threshold: float | None = option(None, "fixed gate on the sensor's scale instead "
                                               "of the quantile (maps: fitted once)",
                                               nullable=True)
    radius_m: float = option(0.1, "ROR search radius for the dark points", unit="m", lo=0,
                             lo_open=True)
    min_neighbors: int = option(3, "a dark point with fewer other points in the radius is "
                                "removed", unit="points", lo=1, hi=256)


@dataclass(frozen=True)
class LidrorConfig(DrorConfig):
    """DROR's options, applied to the points at or below an intensity gate."""

    SECTION = "lidror"
    enabled: bool = option(False, "run low-intensity dynamic ROR (Afzalaghaeinaeini 2022)")
    intensity_quantile: float = option(0.1, "intensity gate: at or below this quantile of the "
                                       "cloud's intensities (ties included)", lo=0, hi=1)
    intensity_threshold: float | None = option(None, "fixed gate on the sensor's scale instead "
                                               "of the quantile (maps: fitted once)",
                                               nullable=True)


@dataclass(frozen=True)
class GateDetails:
    """LIOR / LIDROR: the gate on the intensity scale and how many candidates it let through to
    the density test."""

    threshold: float
    dark_points: int


def _bound(cfg) -> float:
    return np.inf if cfg.max_distance_m is None else cfg.max_distance_m


def _ror(scan: ScanView, index: np.ndarray, cfg: RorConfig, earlier) -> StageOutput:
    return StageOutput(ror_keep(scan.positions[index], radius_m=cfg.radius_m,
                                min_neighbors=cfg.min_neighbors))


def _sor(scan: ScanView, index: np.ndarray, cfg: SorConfig, earlier) -> StageOutput:
    return StageOutput(sor_keep(scan.positions[index], k=cfg.k, std_ratio=cfg.std_ratio,
                                max_distance_m=_bound(cfg), moments=fixed_moments(cfg)))


def _dsor(scan: ScanView, index: np.ndarray, cfg: DsorConfig, earlier) -> StageOutput:
    return StageOutput(dsor_keep(scan.positions[index], scan.ranges_m[index], k=cfg.k,
                                 std_mul=cfg.std_mul, range_mul=cfg.range_mul,
                                 max_distance_m=_bound(cfg), moments=fixed_moments(cfg)))


def _dror_mask(scan: ScanView, index: np.ndarray, cfg: DrorConfig,
               candidates: np.ndarray | None = None) -> np.ndarray:
    return dror_keep(scan.positions[index], radius_multiplier=cfg.radius_multiplier,
                     azimuth_resolution_deg=cfg.azimuth_resolution_deg,
                     min_search_radius_m=cfg.min_search_radius_m,
                     min_neighbors=cfg.min_neighbors, candidates=candidates,
                     ranges_xy_m=scan.ranges_xy_m[index])


def _dror(scan: ScanView, index: np.ndarray, cfg: DrorConfig, earlier) -> StageOutput:
    return StageOutput(_dror_mask(scan, index, cfg))


def _gate(scan: ScanView, index: np.ndarray, cfg) -> tuple[np.ndarray, GateDetails]:
    values = scan.intensity[index]
    dark, threshold = low_intensity(values, cfg.intensity_quantile, cfg.intensity_threshold)
    return dark, GateDetails(threshold, int(dark.sum()))


def _lior(scan: ScanView, index: np.ndarray, cfg: LiorConfig, earlier) -> StageOutput:
    dark, details = _gate(scan, index, cfg)
    return StageOutput(ror_keep(scan.positions[index], radius_m=cfg.radius_m,
                                min_neighbors=cfg.min_neighbors, candidates=dark), details)


def _lidror(scan: ScanView, index: np.ndarray, cfg: LidrorConfig, earlier) -> StageOutput:
    dark, details = _gate(scan, index, cfg)
    return StageOutput(_dror_mask(scan, index, cfg, candidates=dark), details)


# --- fits and reaches for tiled maps ---------------------------------------------------------

def _statistic_fit(distances) -> StageFit:
    """mu and sigma of a mean-distance statistic over the sampled points of every tile."""
    def gather(scan, index, sample, cfg, bound_m):
        return distances(scan.positions[index], k=cfg.k,
                         max_distance_m=min(_bound(cfg), bound_m), queries=sample)

    def combine(parts, cfg):
        total = Moments.pooled(parts)
        return {"mean_m": total.mean, "std_m": total.std} if total.count >= 2 else {}

    return StageFit(gather, combine)


def _gather_intensity(scan, index, sample, cfg, bound_m):
    return scan.intensity[index][sample]


def _gate_combine(parts, cfg):
    values = np.concatenate(parts) if parts else np.zeros(0)
    return {"intensity_threshold": float(np.quantile(values, cfg.intensity_quantile))
            if len(values) else None}


def _gather_ratios(scan, index, sample, cfg, bound_m):
    return azimuth_ratios(scan.positions[index], scan.ranges_xy_m[index], sample,
                          max_distance_m=bound_m)


def _ratio_combine(parts, cfg):
    ratios = np.concatenate(parts) if parts else np.zeros(0)
    return {"azimuth_resolution_deg": float(np.rad2deg(np.median(ratios))) if len(ratios)
            else 0.2}


def _both(*fits: StageFit) -> StageFit:
    """Several fits as one: gather a tuple of parts, combine each."""
    return StageFit(lambda *args: tuple(f.gather(*args) for f in fits),
                    lambda parts, cfg: {key: value for i, f in enumerate(fits)
                                        for key, value in f.combine([p[i] for p in parts],
                                                                    cfg).items()})


def _dror_reach(cfg, reach: Reach) -> float:
    alpha = np.deg2rad(cfg.azimuth_resolution_deg) or reach.beam_spacing_rad
    return max(cfg.radius_multiplier * alpha * reach.max_range_m, cfg.min_search_radius_m)


_GATE = StageFit(_gather_intensity, _gate_combine)
_RATIOS = StageFit(_gather_ratios, _ratio_combine)

ROR = Stage(8, "Classic: ROR", RorConfig, _ror, reach=lambda cfg, reach: cfg.radius_m)
SOR = Stage(6, "Classic: SOR", SorConfig, _sor, fit=_statistic_fit(sor_distances),
            reach=lambda cfg, reach: _bound(cfg))
DROR = Stage(9, "Classic: DROR", DrorConfig, _dror, needs=frozenset({"origin"}), fit=_RATIOS,
             reach=_dror_reach)
DSOR = Stage(7, "Classic: DSOR", DsorConfig, _dsor, needs=frozenset({"origin"}),
             fit=_statistic_fit(dsor_distances), reach=lambda cfg, reach: _bound(cfg))
LIOR = Stage(3, "Classic: LIOR", LiorConfig, _lior, needs=frozenset({"intensity"}), fit=_GATE,
             reach=lambda cfg, reach: cfg.radius_m)
LIDROR = Stage(4, "Classic: LIDROR", LidrorConfig, _lidror,
               needs=frozenset({"intensity", "origin"}), fit=_both(_GATE, _RATIOS),
               reach=_dror_reach)
