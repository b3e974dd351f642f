"""The classic filters, as stages of the same machinery so one run can compare them.

ROR and SOR (PCL / Open3D), DROR (Charron et al. 2018), DSOR (Kurup & Bos 2021), LIOR (Park et
al. 2020) and LIDROR (Afzalaghaeinaeini et al. 2022). Their presets run them over the whole
cloud, as published (``range.split: false``, ``range.apply_max_range: false``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.filters.radius import dror_keep, low_intensity, ror_keep
from smokeclean.filters.statistical import dsor_keep, sor_keep
from smokeclean.options import Section, band_option, option
from smokeclean.stages.base import ScanView, Stage, StageOutput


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


@dataclass(frozen=True)
class LiorConfig(Section):
    SECTION = "lior"
    enabled: bool = option(False, "run low-intensity outlier removal (Park 2020)")
    band: str = band_option("all")
    intensity_quantile: float = option(0.1, "intensity gate: at or below this quantile of the "
                                       "cloud's intensities (ties included; no fixed scale is "
                                       "assumed)", lo=0, hi=1)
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


@dataclass(frozen=True)
class GateDetails:
    """LIOR / LIDROR: how many candidates the intensity gate let through to the density test."""

    dark_points: int


def _ror(scan: ScanView, index: np.ndarray, cfg: RorConfig, earlier) -> StageOutput:
    return StageOutput(ror_keep(scan.positions[index], radius_m=cfg.radius_m,
                                min_neighbors=cfg.min_neighbors))


def _sor(scan: ScanView, index: np.ndarray, cfg: SorConfig, earlier) -> StageOutput:
    return StageOutput(sor_keep(scan.positions[index], k=cfg.k, std_ratio=cfg.std_ratio))


def _dsor(scan: ScanView, index: np.ndarray, cfg: DsorConfig, earlier) -> StageOutput:
    return StageOutput(dsor_keep(scan.positions[index], scan.ranges_m[index], k=cfg.k,
                                 std_mul=cfg.std_mul, range_mul=cfg.range_mul))


def _dror_mask(scan: ScanView, index: np.ndarray, cfg: DrorConfig,
               candidates: np.ndarray | None = None) -> np.ndarray:
    return dror_keep(scan.positions[index], radius_multiplier=cfg.radius_multiplier,
                     azimuth_resolution_deg=cfg.azimuth_resolution_deg,
                     min_search_radius_m=cfg.min_search_radius_m,
                     min_neighbors=cfg.min_neighbors, candidates=candidates)


def _dror(scan: ScanView, index: np.ndarray, cfg: DrorConfig, earlier) -> StageOutput:
    return StageOutput(_dror_mask(scan, index, cfg))


def _lior(scan: ScanView, index: np.ndarray, cfg: LiorConfig, earlier) -> StageOutput:
    dark = low_intensity(scan.intensity[index], cfg.intensity_quantile)
    return StageOutput(ror_keep(scan.positions[index], radius_m=cfg.radius_m,
                                min_neighbors=cfg.min_neighbors, candidates=dark),
                       GateDetails(int(dark.sum())))


def _lidror(scan: ScanView, index: np.ndarray, cfg: LidrorConfig, earlier) -> StageOutput:
    dark = low_intensity(scan.intensity[index], cfg.intensity_quantile)
    return StageOutput(_dror_mask(scan, index, cfg, candidates=dark),
                       GateDetails(int(dark.sum())))


ROR = Stage(8, "Classic: ROR", RorConfig, _ror)
SOR = Stage(6, "Classic: SOR", SorConfig, _sor)
DROR = Stage(9, "Classic: DROR", DrorConfig, _dror, needs=frozenset({"origin"}))
DSOR = Stage(7, "Classic: DSOR", DsorConfig, _dsor, needs=frozenset({"origin"}))
LIOR = Stage(3, "Classic: LIOR", LiorConfig, _lior, needs=frozenset({"intensity"}))
LIDROR = Stage(4, "Classic: LIDROR", LidrorConfig, _lidror,
               needs=frozenset({"intensity", "origin"}))
