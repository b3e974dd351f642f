"""Stage 3, DoSCOR: statistical cluster outlier removal (paper Sec. III-C, Eq. 5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.errors import ConfigError
from smokeclean.filters.statistical import Moments, doscor_distances, doscor_keep
from smokeclean.options import Section, band_option, fixed_mean_option, fixed_std_option, option
from smokeclean.stages.base import ScanView, Stage, StageFit, StageOutput, fixed_moments


@dataclass(frozen=True)
class DoscorConfig(Section):
    SECTION = "doscor"
    enabled: bool = option(True, "run DoSCOR (statistical cluster outlier removal)")
    band: str = band_option("close")
    radius_m: float = option(0.05, "ball-search radius", unit="m", lo=0, hi=10, lo_open=True)
    radius_per_m: float = option(0.0, "radius grows with range: max(radius_m, radius_per_m x r)"
                                 " (0: fixed ball as in the paper)", unit="m/m", lo=0, hi=1)
    min_neighbors: int = option(6, "points with <= K_nn neighbours in the ball are removed",
                                unit="points", lo=0, hi=256)
    max_neighbors: int = option(32, "neighbours used for the mean distance (nearest first)",
                                unit="points", lo=1, hi=256)
    c_th: float = option(0.4, "s_th = mu + c_th sigma", lo=0, hi=10, eq="Eq. 5")
    r_th: float = option(0.45, "d_th = s_th r r_th (range-scaled threshold)", unit="1/m", lo=0,
                         hi=10, lo_open=True, eq="Eq. 5")
    mean_m: float | None = fixed_mean_option()
    std_m: float | None = fixed_std_option()

    def check(self) -> None:
        if self.max_neighbors <= self.min_neighbors:
            raise ConfigError("doscor.max_neighbors must exceed doscor.min_neighbors; got "
                              f"{self.max_neighbors} <= {self.min_neighbors}")


def _ball(cfg: DoscorConfig) -> dict:
    return dict(radius_m=cfg.radius_m, radius_per_m=cfg.radius_per_m,
                min_neighbors=cfg.min_neighbors, max_neighbors=cfg.max_neighbors)


def apply(scan: ScanView, index: np.ndarray, cfg: DoscorConfig, earlier) -> StageOutput:
    return StageOutput(doscor_keep(scan.positions[index], scan.ranges_m[index], c_th=cfg.c_th,
                                   r_th=cfg.r_th, moments=fixed_moments(cfg), **_ball(cfg)))


def _gather(scan: ScanView, index: np.ndarray, sample: np.ndarray, cfg: DoscorConfig,
            bound_m: float) -> np.ndarray:
    return doscor_distances(scan.positions[index], scan.ranges_m[index], queries=sample,
                            **_ball(cfg))


def _combine(parts: list[np.ndarray], cfg: DoscorConfig) -> dict:
    total = Moments.pooled(parts)
    return {"mean_m": total.mean, "std_m": total.std} if total.count >= 2 else {}


STAGE = Stage(5, "Stage 3, DoSCOR (Sec. III-C)", DoscorConfig, apply, needs=frozenset({"origin"}),
              fit=StageFit(_gather, _combine),
              reach=lambda cfg, reach: max(cfg.radius_m, cfg.radius_per_m * reach.max_range_m))
