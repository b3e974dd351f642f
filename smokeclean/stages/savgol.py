"""Stage 4, Savitzky-Golay range outlier removal along scan lines (paper Sec. III-D, Eqs. 6-8)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.errors import ConfigError
from smokeclean.filters.smoothing import rings_from_elevation, savgol_outliers
from smokeclean.options import Section, band_option, option
from smokeclean.stages.base import ScanView, Stage, StageOutput


@dataclass(frozen=True)
class SavgolConfig(Section):
    SECTION = "sg"
    enabled: bool = option(True, "run Savitzky-Golay range outlier removal along scan lines")
    band: str = band_option("all")
    band_edges_m: list = option([4.0, 20.0], "r_d: edges of the range bands that get their own "
                                "window and order", unit="m", lo=0, eq="Table 1")
    polyorder: list = option([2, 2, 2], "polynomial order n per range band", lo=0, hi=6)
    window: list = option([0, 0, 0], "window w per range band (odd; 0: w_opt from Eq. 8)",
                          unit="samples", lo=0, hi=201, eq="Eq. 8")
    max_window: int = option(31, "upper bound on w_opt", unit="samples", lo=3, hi=201)
    outlier_sigma: float = option(4.0, "a point is an outlier when |r - r_smooth| > "
                                  "outlier_sigma x robust noise (1.4826 MAD)", lo=0, lo_open=True)
    min_residual_m: float = option(0.05, "and the residual exceeds this", unit="m", lo=0)
    isolated_only: bool = option(False, "only remove spikes: points whose range departs from "
                                 "both scan-line neighbours (keeps depth edges)")
    dark_only: bool = option(False, "only remove points darker than the intensity stage's I_th "
                             "(bright spikes are thin objects: poles, edges)")
    ring_field: str = option("ring", "field with the beam index; when absent rings come from "
                             "clustering the elevation angle")

    def check(self) -> None:
        if list(self.band_edges_m) != sorted(self.band_edges_m):
            raise ConfigError(f"sg.band_edges_m must be increasing; got {self.band_edges_m}")
        for i, (w, n) in enumerate(zip(self.window, self.polyorder)):
            if w and (w % 2 == 0 or w <= n):
                raise ConfigError(f"sg.window[{i}] must be odd and larger than sg.polyorder[{i}]"
                                  f" = {n}; got {w}")


@dataclass(frozen=True)
class SavgolDetails:
    """The window used in each range band and where the rings came from."""

    windows: tuple[int, ...]
    rings_from: str


def scan_rings(scan: ScanView, ring_field: str) -> tuple[np.ndarray, str]:
    """(ring index per point, where it came from): the ring field, else elevation clustering."""
    if scan.cloud.has(ring_field):
        return scan.cloud.column(ring_field).astype(np.int64), f"field '{ring_field}'"
    return rings_from_elevation(scan.inclination_rad), "elevation clustering"


def apply(scan: ScanView, index: np.ndarray, cfg: SavgolConfig, earlier) -> StageOutput:
    threshold = getattr(earlier.get("intensity"), "threshold", None)
    if cfg.dark_only and threshold is None:
        return StageOutput.keep_all(len(index), "sg.dark_only needs the intensity stage's I_th, "
                                    "which this run did not find")
    rings, rings_from = scan_rings(scan, cfg.ring_field)
    outliers, windows = savgol_outliers(
        scan.ranges_m[index], rings[index], scan.azimuth_rad[index],
        band_edges_m=cfg.band_edges_m, polyorder=cfg.polyorder, window=cfg.window,
        max_window=cfg.max_window, outlier_sigma=cfg.outlier_sigma,
        min_residual_m=cfg.min_residual_m, isolated_only=cfg.isolated_only)
    if cfg.dark_only:
        outliers &= scan.intensity[index] < threshold
    return StageOutput(~outliers, SavgolDetails(tuple(windows), rings_from))


STAGE = Stage(10, "Stage 4, Savitzky-Golay along scan lines (Sec. III-D)", SavgolConfig, apply,
              needs=frozenset({"origin", "scan_lines"}), reads=("intensity",),
              imports=("scipy.signal", "scipy.ndimage"))
