"""Stage 2, the Weibull intensity threshold (paper Sec. III-B, Eqs. 3, 4, 4b).

A point darker than I_th = Q(p; alpha, gamma) of a Weibull fitted to the band's intensities is
aerosol; with ``confirm_density`` it must also be sparse for its range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.filters.intensity import (
    MODE_CAP,
    MODEL,
    PAPER_QUANTILE,
    IntensityThreshold,
    intensity_threshold,
)
from smokeclean.filters.neighbors import kdtree
from smokeclean.filters.radius import azimuth_ratios, azimuth_resolution_rad, sparse_candidates
from smokeclean.filters.weibull import WeibullFit
from smokeclean.options import Section, band_option, option
from smokeclean.stages.base import Reach, ScanView, Stage, StageFit, StageOutput


@dataclass(frozen=True)
class IntensityConfig(Section):
    SECTION = "intensity"
    enabled: bool = option(True, "run the Weibull intensity threshold")
    band: str = band_option("close")
    model: str = option(MODEL, "what the Weibull is fitted to: weibull2 / weibull3 (all "
                        "intensities of the band, 2- or 3-parameter MLE), aerosol (the lowest "
                        "intensity mode only, 2-parameter)",
                        choices=("weibull2", "weibull3", "aerosol"), eq="Eq. 3, 4")
    quantile: float = option(PAPER_QUANTILE, "p of the quantile I_th = Q(p; alpha, gamma)",
                             lo=0, hi=1, lo_open=True, hi_open=True, eq="Eq. 4b")
    mode_cap: float = option(MODE_CAP, "model aerosol: I_th is at most mode_cap x the upper "
                             "edge of the lowest mode", lo=0, lo_open=True)
    fallback_quantile: float = option(PAPER_QUANTILE, "model aerosol without a separate low "
                                      "mode: I_th = Q(p) of a fit to every intensity, as in the "
                                      "paper", lo=0, hi=1, lo_open=True, hi_open=True,
                                      eq="Eq. 4b")
    min_points: int = option(50, "fewer intensities than this: no fit, stage skipped",
                             unit="points", lo=3)
    confirm_density: bool = option(False, "remove a low-intensity point only if it is also "
                                   "sparse (its neighbour count in a range-scaled ball < "
                                   "confirm_neighbors)")
    confirm_neighbors: int = option(4, "with confirm_density: neighbours a dark surface point "
                                    "has", unit="points", lo=1, hi=64)
    confirm_passes: int = option(1, "with confirm_density: passes; each recounts the remaining "
                                 "dark points among the points still kept", lo=1, hi=10)
    confirm_radius_scale: float = option(3.0, "with confirm_density: ball radius = scale x "
                                         "range x beam spacing", lo=0.1, hi=50, lo_open=True)
    threshold: float | None = option(None, "fixed I_th on the sensor's scale (null: fitted per "
                                     "run; maps: fitted once)", nullable=True)
    beam_spacing_rad: float = option(0.0, "with confirm_density: the beam spacing alpha (0: "
                                     "measured from the cloud; maps: fitted once)", unit="rad",
                                     lo=0, hi=0.2)


@dataclass(frozen=True)
class IntensityDetails:
    """How I_th was found on this scan and what it did.

    ``branch``: "aerosol mode", "whole-band fit", "no fit" or "fixed" (see
    :func:`~smokeclean.filters.intensity.intensity_threshold`); ``mode_edge``: where the lowest
    intensity mode ends (model ``aerosol``); ``dark``: candidates below I_th; ``kept_as_dense``:
    dark points kept because they are dense for their range.
    """

    branch: str
    threshold: float | None = None
    fit: WeibullFit | None = None
    mode_edge: float | None = None
    dark: int = 0
    kept_as_dense: int = 0


def _threshold(values: np.ndarray, cfg: IntensityConfig) -> IntensityThreshold:
    if cfg.threshold is not None:
        return IntensityThreshold(cfg.threshold, "fixed")
    return intensity_threshold(values, model=cfg.model, quantile=cfg.quantile,
                               fallback_quantile=cfg.fallback_quantile, mode_cap=cfg.mode_cap)


def apply(scan: ScanView, index: np.ndarray, cfg: IntensityConfig, earlier) -> StageOutput:
    values = scan.intensity[index]
    if len(values) < cfg.min_points and cfg.threshold is None:
        return StageOutput.keep_all(len(index), f"{len(values)} points < min_points "
                                    f"{cfg.min_points}; no fit", IntensityDetails("no fit"))
    found = _threshold(values, cfg)
    if found.threshold is None:
        return StageOutput.keep_all(len(index), "; ".join(found.notes),
                                    IntensityDetails("no fit", mode_edge=found.mode_edge))
    dark = values < found.threshold
    dark_count = int(dark.sum())
    if cfg.confirm_density and dark_count:
        dark = _sparse_dark(scan, index, dark, cfg)
    details = IntensityDetails(found.branch, found.threshold, found.fit, found.mode_edge,
                               dark_count, dark_count - int(dark.sum()))
    return StageOutput(~dark, details, found.notes)


def _sparse_dark(scan: ScanView, index: np.ndarray, dark: np.ndarray,
                 cfg: IntensityConfig) -> np.ndarray:
    """The dark points that are sparse for their range: fewer than ``confirm_neighbors`` other
    points within confirm_radius_scale x r x alpha, alpha the scan's measured resolution."""
    points = scan.positions[index]
    tree = kdtree(points)
    alpha = cfg.beam_spacing_rad or azimuth_resolution_rad(points, scan.ranges_xy_m[index],
                                                           tree=tree)
    radius_m = cfg.confirm_radius_scale * alpha * scan.ranges_m[index][dark]
    return sparse_candidates(points, dark, radius_m, cfg.confirm_neighbors, cfg.confirm_passes,
                             tree)


def _gather(scan: ScanView, index: np.ndarray, sample: np.ndarray, cfg: IntensityConfig,
            bound_m: float) -> tuple[np.ndarray, np.ndarray]:
    ratios = (azimuth_ratios(scan.positions[index], scan.ranges_xy_m[index], sample,
                             max_distance_m=bound_m) if cfg.confirm_density else np.zeros(0))
    return scan.intensity[index][sample], ratios


def _combine(parts: list, cfg: IntensityConfig) -> dict:
    values = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0)
    ratios = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0)
    found = _threshold(values, cfg) if len(values) >= cfg.min_points else None
    out = {} if found is None or found.threshold is None else {"threshold": found.threshold}
    if cfg.confirm_density:
        out["beam_spacing_rad"] = float(np.median(ratios)) if len(ratios) else np.deg2rad(0.2)
    return out


def _reach(cfg: IntensityConfig, reach: Reach) -> float:
    if not cfg.confirm_density:
        return 0.0
    alpha = cfg.beam_spacing_rad or reach.beam_spacing_rad
    return cfg.confirm_passes * cfg.confirm_radius_scale * alpha * reach.band_range_m(cfg.band)


STAGE = Stage(2, "Stage 2, Weibull intensity threshold (Sec. III-B)", IntensityConfig, apply,
              needs=frozenset({"intensity", "origin"}), fit=StageFit(_gather, _combine),
              reach=_reach, imports=("scipy.spatial", "scipy.optimize"))
