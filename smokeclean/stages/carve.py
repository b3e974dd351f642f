"""The options of free-space carving (:mod:`smokeclean.maps.carve`), stage code
:data:`~smokeclean.stages.CARVE`: not a stage of one cloud but a way a point leaves a session's
map, with its own config section ``carve``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.errors import InputError
from smokeclean.options import Section, option

VOXEL_M = 0.2
END_MARGIN_M = 0.3
MAX_RANGE_M = 30.0
PASS_RADIUS_M = 0.1
SURFACE_MARGIN_M = 0.2
DILATION_VOXELS = 1
MIN_FREE = 4
MIN_RATIO = 0.2


@dataclass(frozen=True)
class CarveConfig(Section):
    """The options of free-space carving (``smokeclean map --session ... --carve``)."""

    SECTION = "carve"
    voxel_m: float = option(VOXEL_M, "voxel edge: a scan hits a point when a beam ends in its "
                            "voxel; beams are sampled every voxel_m", unit="m", lo=0,
                            lo_open=True)
    end_margin_m: float = option(END_MARGIN_M, "a beam's free part ends this far short of its "
                                 "endpoint", unit="m", lo=0)
    max_range_m: float | None = option(MAX_RANGE_M, "the free part ends at most this far from "
                                       "the origin (null: no limit; hits count at any range)",
                                       unit="m", lo=0, lo_open=True, nullable=True)
    pass_radius_m: float = option(PASS_RADIUS_M, "a beam passes through a point when it passes "
                                  "within this distance of it", unit="m", lo=0, lo_open=True)
    surface_margin_m: float = option(SURFACE_MARGIN_M, "where the map around a point is flat, "
                                     "the beam must end at least this far beyond its plane",
                                     unit="m", lo=0)
    dilation_voxels: int = option(DILATION_VOXELS, "a scan passes through no voxel within this "
                                  "Chebyshev distance of a voxel it hits", unit="voxels", lo=0,
                                  hi=3)
    min_free: int = option(MIN_FREE, "transient: at least this many scans passed through the "
                           "point ...", unit="scans", lo=1)
    min_ratio: float = option(MIN_RATIO, "... and they are at least this share of the scans that "
                              "passed through or hit it", lo=0, hi=1)


def transient_mask(free: np.ndarray, hits: np.ndarray, *, min_free: int = MIN_FREE,
                   min_ratio: float = MIN_RATIO) -> np.ndarray:
    """True where a point is transient: ``free >= min_free`` and
    ``free >= min_ratio * (free + hits)``. A point never passed through is kept."""
    CarveConfig(min_free=min_free, min_ratio=min_ratio)
    free, hits = np.asarray(free), np.asarray(hits)
    if free.shape != hits.shape:
        raise InputError(f"free counts have shape {free.shape}, hits {hits.shape}")
    return (free >= min_free) & (free >= min_ratio * (free + hits))
