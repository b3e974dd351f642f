"""The stage registry: every filter stage, declared once, in run order.

To add a stage: write ``smokeclean/filters/<name>.py`` (the pure mask function), then a module
here with its options (a :class:`~smokeclean.options.Section` dataclass), its ``apply`` and a
:class:`~smokeclean.stages.base.Stage` with a new code (the next unused number; codes are never
reused), and put it in :data:`REGISTRY` where it should run. The config section, the report,
the ``.marked`` codes and the README's tables follow from that entry.
"""

from __future__ import annotations

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.stages import aerosol, classic, doscor, intensity, ror2d, savgol
from smokeclean.stages.base import NEEDS, ScanView, Stage, StageOutput
from smokeclean.stages.range_split import BEYOND_R_MAX, RangeConfig

# Run order within a band. Intensity-gated stages first, density and statistics next,
# scan-line smoothing and the XY-plane radius filter last (paper Fig. 1).
REGISTRY: tuple[Stage, ...] = (
    aerosol.STAGE, intensity.STAGE, classic.LIOR, classic.LIDROR, doscor.STAGE, classic.SOR,
    classic.DSOR, classic.ROR, classic.DROR, savgol.STAGE, ror2d.STAGE,
)
BY_NAME: dict[str, Stage] = {stage.name: stage for stage in REGISTRY}

KEPT = 0
# Free-space carving of a map from its session's scans (smokeclean.maps.carve): not a stage of
# a single cloud, but a way a map point leaves the cleaned map.
CARVE = 13
# Temporal evidence of a session's scans (smokeclean.temporal): aerosol that the scans around a
# scan saw through, and, only when asked for (map building), moving people and vehicles.
TEMPORAL = 14
MOVING = 15
# Stage code -> name, as written into .marked clouds: 0 kept, 1 beyond r_max, then the stages.
STAGE_NAMES: dict[int, str] = {KEPT: "kept", BEYOND_R_MAX: "beyond_r_max",
                               **{stage.code: stage.name for stage in REGISTRY}, CARVE: "carve",
                               TEMPORAL: "temporal", MOVING: "moving"}


class Partition:
    """A stage code per point of ``cloud`` (``stage``): the kept points, the removed ones and
    which stage removed them. Mixed into the results of a scan, a map and a carved map."""

    cloud: Cloud
    stage: np.ndarray

    @property
    def smoke_mask(self) -> np.ndarray:
        """One bool per input point: True where a stage removed it."""
        return self.stage != KEPT

    @property
    def clean(self) -> Cloud:
        return self.cloud.select(~self.smoke_mask)

    @property
    def smoke(self) -> Cloud:
        return self.cloud.select(self.smoke_mask)

    def removed_by(self) -> dict[str, int]:
        """Stage name -> points it removed, for every stage code (zeros included)."""
        counts = np.bincount(self.stage, minlength=max(STAGE_NAMES) + 1)
        return {name: int(counts[code]) for code, name in STAGE_NAMES.items() if code != KEPT}


def _check_codes() -> None:
    codes = [KEPT, BEYOND_R_MAX, CARVE, TEMPORAL, MOVING, *(stage.code for stage in REGISTRY)]
    if len(set(codes)) != len(codes) or len(BY_NAME) != len(REGISTRY):
        raise ValueError(f"stage codes or names repeat: {codes}, {list(BY_NAME)}")


_check_codes()

__all__ = ["BEYOND_R_MAX", "BY_NAME", "CARVE", "KEPT", "MOVING", "NEEDS", "REGISTRY",
           "STAGE_NAMES", "TEMPORAL", "Partition", "RangeConfig", "ScanView", "Stage",
           "StageOutput"]
