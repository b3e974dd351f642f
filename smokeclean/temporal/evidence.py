"""Per-point evidence of a scan from the scans around it: how many views saw the point's place,
supported it, saw through it or had it hidden.

Rock is seen again from every pose; smoke drifts, dust is thrown up anew every frame and snow
falls through, so the beams of other scans pass where they were. Counting views, not beams (as
free-space carving does, :mod:`smokeclean.maps.carve`): a near surface is crossed by many beams
of every scan and a far one by a few, but one scan is one observation.

* ``transient``: seen through by at least ``min_through`` views and by at least
  ``through_ratio`` of the views that saw through or supported it (carving's rule,
  :func:`smokeclean.stages.carve.transient_mask`);
* ``persistent``: supported within a tight margin (a few times the range noise) by most views
  that saw its place unhidden, seen through by none, and supported by returns that their own
  scans kept: a solid surface that stays where it is, however dark (a tyre, a hose, a mat in
  the smoke), which some scans' cleaning removed and others kept. A smoke front is supported
  too, from nearby poses, but loosely (its returns come from wherever each beam's echo first
  crossed the threshold, centimetres to decimetres apart) and by returns that the other scans
  removed as well.
* ``supported_removed``: the views whose supporting return their own cleaning removed, for a
  vote of the views that see the same surface.

A point no view saw (outside every field of view, or farther than ``max_range_m`` from its own
sensor) is neither.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from smokeclean.stages.carve import transient_mask
from smokeclean.temporal.views import (
    OCCLUDED,
    REMOVED,
    SUPPORTED,
    THROUGH,
    TIGHT,
    UNSEEN,
    VERDICT,
    RangeImage,
    look,
)


@dataclass(frozen=True)
class Evidence:
    """Views per point (int16): ``seen`` (in its field of view and range), ``supported``,
    ``tight`` (supported within the tight margin), ``supported_removed`` (supported by a return
    its own scan removed), ``through`` and ``occluded`` (see :mod:`smokeclean.temporal.views`).
    """

    seen: np.ndarray
    supported: np.ndarray
    tight: np.ndarray
    supported_removed: np.ndarray
    through: np.ndarray
    occluded: np.ndarray

    def transient(self, min_through: int, through_ratio: float) -> np.ndarray:
        """Seen through by at least ``min_through`` views and ``through_ratio`` of those that
        saw through or supported it (:func:`smokeclean.stages.carve.transient_mask`)."""
        return transient_mask(self.through, self.supported, min_free=min_through,
                              min_ratio=through_ratio)

    def persistent(self, min_views: int, share: float, min_kept: int) -> np.ndarray:
        """Supported tightly by at least ``min_views`` views and by ``share`` of the views that
        saw its place without it hidden, seen through by none, and supported by at least
        ``min_kept`` returns that their own scans kept."""
        open_views = self.seen - self.occluded
        return (self.tight >= min_views) & (self.tight >= share * open_views) & \
            (self.through == 0) & (self.supported - self.supported_removed >= min_kept)

    def unsupported(self, min_views: int, max_supported: int) -> np.ndarray:
        """Seen unhidden by at least ``min_views`` views, supported tightly by none and by at
        most ``max_supported``: where a surface would have been seen again."""
        return (self.seen - self.occluded >= min_views) & (self.tight == 0) & \
            (self.supported <= max_supported)


def scan_evidence(world: np.ndarray, ranges_m: np.ndarray, views: Iterable[RangeImage], *,
                  support_m: float, tight_m: float, through_m: float, max_range_m: float,
                  smooth_ratio: float) -> Evidence:
    """The evidence of each of the ``world`` points (N, 3) of one scan from the range images of
    its ``views``; ``ranges_m`` (N,) are the points' ranges from their own sensor (points
    farther than ``max_range_m`` are not tested)."""
    n = len(world)
    tested = np.flatnonzero(np.asarray(ranges_m) <= max_range_m)
    points = np.asarray(world)[tested]
    counts = {name: np.zeros(len(tested), dtype=np.int16) for name in
              ("seen", "supported", "tight", "supported_removed", "through", "occluded")}
    for view in views:
        code = look(view, points, support_m=support_m, through_m=through_m, tight_m=tight_m,
                    smooth_ratio=smooth_ratio)
        verdict = code & VERDICT
        supported = verdict == SUPPORTED
        for name, hit in (("seen", verdict != UNSEEN), ("supported", supported),
                          ("tight", (code & TIGHT) > 0),
                          ("supported_removed", (code & REMOVED) > 0),
                          ("through", verdict == THROUGH), ("occluded", verdict == OCCLUDED)):
            counts[name] += hit
    totals = {}
    for name, count in counts.items():  # each tested point's counts, placed once
        totals[name] = np.zeros(n, dtype=np.int16)
        totals[name][tested] = count
    return Evidence(**totals)
