"""A cloud on its way into a SLAM map, and which simulated returns each of its points is made of.

Every step a SLAM system takes (crop, transform, ``VoxelGrid``, concatenation) is an operation
on :class:`MapPoints`; the provenance (``origin``, ``point``) follows along, so each map point's
ground truth is the majority of the returns that made it (:func:`majority`), however many
voxel grids it went through.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.sim import codes
from smokeclean.sim.maps.voxel_grid import voxel_grid

# Ties between labels go to the first of this order: a point is aerosol only when most of what
# made it was aerosol, and half an object is an object.
LABEL_TIE_ORDER = (codes.LABEL_OBJECT, codes.LABEL_ENVIRONMENT, codes.LABEL_AEROSOL)


@dataclass(frozen=True)
class MapPoints:
    """Positions (N, 3) float32, the fields a ``VoxelGrid`` averages ({name: (N,) float32}),
    and the provenance: return ``origin[i]`` (an id over the whole session) is part of point
    ``point[i]``."""

    xyz: np.ndarray
    values: dict[str, np.ndarray]
    origin: np.ndarray
    point: np.ndarray

    @classmethod
    def of_scan(cls, scan: Cloud, first_id: int, names: tuple[str, ...] = ("intensity",)
                ) -> MapPoints:
        """The points of ``scan``, their returns numbered from ``first_id``."""
        n = len(scan)
        xyz = np.column_stack([scan.fields[a] for a in "xyz"]).astype(np.float32)
        values = {name: scan.fields[name].astype(np.float32) for name in names}
        return cls(xyz, values, first_id + np.arange(n, dtype=np.int64),
                   np.arange(n, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.xyz)

    def take(self, index: np.ndarray) -> MapPoints:
        """The points at ``index`` (distinct positions), in that order; the returns of the
        others leave the map."""
        index = np.asarray(index, dtype=np.int64)
        renumber = np.full(len(self), -1, np.int64)
        renumber[index] = np.arange(len(index))
        point = renumber[self.point]
        alive = point >= 0
        return MapPoints(self.xyz[index], {k: v[index] for k, v in self.values.items()},
                         self.origin[alive], point[alive])

    def select(self, keep: np.ndarray) -> MapPoints:
        """The points where ``keep`` is True, in order."""
        return self.take(np.flatnonzero(keep))

    def moved(self, pose: np.ndarray) -> MapPoints:
        """R p + t (pose 4x4), in float64, stored as float32."""
        xyz = self.xyz.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]
        return MapPoints(xyz.astype(np.float32), self.values, self.origin, self.point)

    def voxelised(self, leaf_m: float) -> tuple[MapPoints, bool]:
        """PCL's ``VoxelGrid`` at ``leaf_m`` (centroids, field means) and whether PCL's index
        overflow left the points unfiltered."""
        xyz, values, voxels = voxel_grid(self.xyz, self.values, leaf_m)
        inverse = voxels.inverse[self.point]
        alive = inverse >= 0
        return MapPoints(xyz, values, self.origin[alive], inverse[alive]), voxels.overflow

    @staticmethod
    def joined(parts: list[MapPoints]) -> MapPoints:
        """One cloud of ``parts`` in order (PCL's ``+=``)."""
        if not parts:
            return MapPoints(np.zeros((0, 3), np.float32), {}, np.zeros(0, np.int64),
                             np.zeros(0, np.int64))
        offsets = np.cumsum([0] + [len(p) for p in parts[:-1]])
        return MapPoints(np.concatenate([p.xyz for p in parts]),
                         {name: np.concatenate([p.values[name] for p in parts])
                          for name in parts[0].values},
                         np.concatenate([p.origin for p in parts]),
                         np.concatenate([p.point + off for p, off in zip(parts, offsets)]))


def majority(points: MapPoints, label: np.ndarray, source: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """(label, source) of every point: the most frequent label of the returns that made it
    (ties in :data:`LABEL_TIE_ORDER`), and the most frequent source among those returns of that
    label (ties: the lowest code). ``label`` and ``source`` are indexed by return id."""
    n = len(points)
    return_label = np.asarray(label)[points.origin].astype(np.int64)
    counts = np.zeros((n, 3), np.int64)
    np.add.at(counts, (points.point, return_label), 1)
    order = np.array(LABEL_TIE_ORDER)
    point_label = order[np.argmax(counts[:, order], axis=1)].astype(np.uint8)
    agree = return_label == point_label[points.point]
    key = points.point[agree] * 256 + np.asarray(source)[points.origin[agree]].astype(np.int64)
    pairs, votes = np.unique(key, return_counts=True)
    owner, code = pairs // 256, pairs % 256
    # Most votes first, then the lowest code: the first row of each owner wins.
    best = np.lexsort((code, -votes, owner))
    first = best[np.r_[True, owner[best][1:] != owner[best][:-1]]]
    point_source = np.zeros(n, np.uint8)
    point_source[owner[first]] = code[first]
    return point_label, point_source


def aerosol_share(points: MapPoints, label: np.ndarray) -> np.ndarray:
    """The share of aerosol returns among the returns that made each point (float32)."""
    made = np.bincount(points.point, minlength=len(points))
    aerosol = np.bincount(points.point, np.asarray(label)[points.origin] == codes.LABEL_AEROSOL,
                          minlength=len(points))
    return (aerosol / np.maximum(made, 1)).astype(np.float32)
