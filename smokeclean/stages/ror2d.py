"""Stage 5, 2D radius outlier removal in the XY plane (paper Sec. III-E)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.filters.radius import ror_keep
from smokeclean.options import Section, band_option, option
from smokeclean.stages.base import ScanView, Stage, StageOutput


@dataclass(frozen=True)
class Ror2dConfig(Section):
    SECTION = "ror2d"
    enabled: bool = option(True, "run 2D radius outlier removal (XY plane)")
    band: str = band_option("long")
    radius_m: float = option(0.15, "search radius r_nn in the XY plane", unit="m", lo=0, hi=10,
                             lo_open=True, eq="Table 1")
    min_neighbors: int = option(6, "K_nn: keep a point with at least this many other points "
                                "within r_nn", unit="points", lo=1, hi=256, eq="Table 1")


def apply(scan: ScanView, index: np.ndarray, cfg: Ror2dConfig, earlier) -> StageOutput:
    return StageOutput(ror_keep(scan.positions[index, :2], radius_m=cfg.radius_m,
                                min_neighbors=cfg.min_neighbors))


STAGE = Stage(11, "Stage 5, 2D radius outlier removal (Sec. III-E)", Ror2dConfig, apply,
              reach=lambda cfg, reach: cfg.radius_m)
