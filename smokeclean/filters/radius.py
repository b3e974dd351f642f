"""Radius outlier removal: 2D ROR (paper Sec. III-E), 3D ROR (PCL/Open3D), DROR (Charron 2018),
and the intensity-gated LIOR / LIDROR variants. Each returns a keep mask over its input points.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from smokeclean.filters.neighbors import kdtree, neighbor_counts, query_workers

if TYPE_CHECKING:
    from scipy.spatial import cKDTree


def ror_keep(points: np.ndarray, *, radius_m: float, min_neighbors: int,
             candidates: np.ndarray | None = None) -> np.ndarray:
    """Keep a point with at least ``min_neighbors`` other points within ``radius_m``.

    Same semantics as Open3D's ``remove_radius_outlier(nb_points=min_neighbors, radius)``.
    Pass (N, 2) points for the paper's 2D ROR in the XY plane. With ``candidates`` (a bool mask)
    only those points are tested, against all points; the others are kept.
    """
    keep = np.ones(len(points), dtype=bool)
    if len(points) == 0:
        return keep
    tested = np.ones(len(points), dtype=bool) if candidates is None else candidates
    counts = neighbor_counts(points, tested, min_neighbors, radius_m)
    keep[tested] = counts >= min_neighbors
    return keep


def azimuth_ratios(points: np.ndarray, ranges_xy_m: np.ndarray, queries: np.ndarray,
                   tree: cKDTree | None = None, max_distance_m: float = np.inf) -> np.ndarray:
    """Nearest-neighbour distance / r_xy of the ``queries`` (indices) farther than 1 m: each is
    an estimate of the scan's angular spacing (a surface point's nearest neighbour is usually
    its neighbour along the scan line). Duplicates (ratio 0) and points without a neighbour
    within ``max_distance_m`` are left out."""
    queries = queries[ranges_xy_m[queries] > 1.0]
    if not len(queries):
        return np.zeros(0)
    tree = tree if tree is not None else kdtree(points)
    dist, _ = tree.query(points[queries], k=min(2, len(points)), workers=query_workers(),
                         distance_upper_bound=max_distance_m)
    ratio = np.asarray(dist).reshape(len(queries), -1)[:, -1] / ranges_xy_m[queries]
    return ratio[(ratio > 0) & np.isfinite(ratio)]


def azimuth_resolution_rad(points: np.ndarray, ranges_xy_m: np.ndarray, sample: int = 2000,
                           tree: cKDTree | None = None) -> float:
    """Angular spacing of the scan, measured: the median of :func:`azimuth_ratios` over
    ``sample`` points taken evenly from those farther than 1 m (0.2 deg when too few)."""
    far = np.flatnonzero(ranges_xy_m > 1.0)
    if len(far) < 10:
        return np.deg2rad(0.2)
    picks = far[np.linspace(0, len(far) - 1, min(sample, len(far))).astype(int)]
    ratio = azimuth_ratios(points, ranges_xy_m, picks, tree)
    return float(np.median(ratio)) if len(ratio) else np.deg2rad(0.2)


def dror_keep(points: np.ndarray, *, radius_multiplier: float = 3.0,
              azimuth_resolution_deg: float = 0.0, min_search_radius_m: float = 0.04,
              min_neighbors: int = 3, candidates: np.ndarray | None = None,
              ranges_xy_m: np.ndarray | None = None) -> np.ndarray:
    """Dynamic radius outlier removal (Charron et al. 2018).

    SR_i = max(beta alpha r_xy,i, SR_min); keep a point with at least k_min points within SR_i,
    the point itself counted as in the authors' code (so k_min - 1 others). alpha = 0 measures the
    resolution from the scan. With ``candidates`` only those points are tested (LIDROR).
    ``ranges_xy_m``: horizontal distances to the sensor (default: from the origin).
    """
    keep = np.ones(len(points), dtype=bool)
    if len(points) == 0:
        return keep
    r_xy = np.hypot(points[:, 0], points[:, 1]) if ranges_xy_m is None else ranges_xy_m
    tree = kdtree(points)
    alpha = (np.deg2rad(azimuth_resolution_deg) if azimuth_resolution_deg > 0
             else azimuth_resolution_rad(points, r_xy, tree=tree))
    tested = np.ones(len(points), dtype=bool) if candidates is None else candidates
    radius = np.maximum(radius_multiplier * alpha * r_xy[tested], min_search_radius_m)
    others = min_neighbors - 1
    if others == 0:
        return keep
    counts = neighbor_counts(points, tested, others, radius, tree=tree)
    keep[tested] = counts >= others
    return keep


def low_intensity(intensity: np.ndarray, quantile: float,
                  threshold: float | None = None) -> tuple[np.ndarray, float]:
    """The intensity gate of LIOR / LIDROR and its value: intensity at or below ``threshold``,
    or at or below its ``quantile`` (no fixed scale). Ties count: with integer intensities the
    10 % quantile is often 0, and the points at exactly 0 are the ones the gate is for."""
    if threshold is None:
        threshold = float(np.quantile(intensity, quantile)) if len(intensity) else 0.0
    return intensity <= threshold, float(threshold)


# Neighbours fetched per candidate beyond the count that decides: room for the later passes.
_SPARE_NEIGHBORS = 6


def sparse_candidates(points: np.ndarray, candidates: np.ndarray, radius_m: np.ndarray,
                      min_neighbors: int, passes: int = 1, tree: cKDTree | None = None
                      ) -> np.ndarray:
    """The candidates with fewer than ``min_neighbors`` other points within their radius.

    ``radius_m`` holds one radius per candidate. Pass 1 counts among all points; every further
    pass counts only neighbours not yet found sparse, so a cluster of candidates thins out from
    its edges while a dense surface keeps its neighbours. One k-d tree query serves every pass:
    the ``min_neighbors`` + 6 nearest points within the radius are fetched once, and later passes
    count the ones still kept among them.
    """
    sparse = np.zeros(len(points), dtype=bool)
    queried = np.flatnonzero(candidates)
    if len(queried) == 0:
        return sparse
    tree = tree if tree is not None else kdtree(points)
    k = min(min_neighbors + _SPARE_NEIGHBORS + 1, len(points))
    # the bound is exclusive in scipy: widened a hair so a neighbour at the radius counts
    dist, idx = tree.query(points[queried], k=k,
                           distance_upper_bound=float(radius_m.max()) * (1 + 1e-9),
                           workers=query_workers())
    dist, idx = dist.reshape(len(queried), k)[:, 1:], idx.reshape(len(queried), k)[:, 1:]
    within = dist <= radius_m[:, None]
    idx = np.where(within, idx, 0)
    for _ in range(passes):
        counts = (within & ~sparse[idx]).sum(axis=1)
        found = queried[(counts < min_neighbors) & ~sparse[queried]]
        if not len(found):
            break
        sparse[found] = True
    return sparse
