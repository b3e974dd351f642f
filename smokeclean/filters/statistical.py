"""Statistical outlier removal: DoSCOR (paper Sec. III-C, Eq. 5), SOR (Open3D) and DSOR.

Each function returns a keep mask over its input points.
"""

from __future__ import annotations

import numpy as np

from smokeclean.filters.neighbors import kdtree, neighbor_distances


def _mean_finite(dist: np.ndarray) -> np.ndarray:
    counts = np.isfinite(dist).sum(axis=1)
    sums = np.where(np.isfinite(dist), dist, 0.0).sum(axis=1)
    return np.divide(sums, counts, out=np.full(len(dist), np.inf), where=counts > 0)


def doscor_keep(points: np.ndarray, ranges_m: np.ndarray, *, radius_m: float = 0.05,
                radius_per_m: float = 0.0, min_neighbors: int = 6, max_neighbors: int = 32,
                c_th: float = 0.4, r_th: float = 0.45) -> np.ndarray:
    """DoSCOR keep mask (paper Sec. III-C, Eq. 5).

    Ball search of radius R_i = max(radius_m, radius_per_m r_i) (the paper: a fixed 0.05 m);
    points with <= K_nn = ``min_neighbors`` neighbours go. For the rest, m_i is the mean distance
    to their (at most ``max_neighbors`` nearest) ball neighbours; mu and sigma (ddof 1) of m_i give
    the global s_th = mu + c_th sigma, and a point goes when m_i > d_th = s_th r_i r_th.
    Duplicate points do not count as neighbours. Degenerate: fewer than two dense points -> only
    the neighbour-count test applies.
    """
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    radius = np.maximum(radius_m, radius_per_m * ranges_m) if radius_per_m > 0 else radius_m
    dist = neighbor_distances(kdtree(points), points, max_neighbors, radius, distinct=True)
    keep = np.isfinite(dist).sum(axis=1) > min_neighbors
    if keep.sum() < 2:
        return keep
    mean_dist = _mean_finite(dist[keep])
    s_th = mean_dist.mean() + c_th * mean_dist.std(ddof=1)
    keep[keep] = mean_dist <= s_th * ranges_m[keep] * r_th
    return keep


def sor_keep(points: np.ndarray, *, k: int = 20, std_ratio: float = 2.0) -> np.ndarray:
    """Statistical outlier removal with Open3D's semantics (``remove_statistical_outlier``).

    m_i = mean distance to the k nearest points, the point itself (distance 0) included;
    keep m_i <= mu + std_ratio sigma (sigma with ddof 1). Fewer than k points: keep all.
    """
    if len(points) < k:
        return np.ones(len(points), dtype=bool)
    dist, _ = kdtree(points).query(points, k=k, workers=-1)
    mean_dist = dist.mean(axis=1)
    return mean_dist <= mean_dist.mean() + std_ratio * mean_dist.std(ddof=1)


def dsor_keep(points: np.ndarray, ranges_m: np.ndarray, *, k: int = 4, std_mul: float = 0.01,
              range_mul: float = 0.05) -> np.ndarray:
    """Dynamic statistical outlier removal (Kurup & Bos 2021).

    m_i = mean distance to the k nearest other points; global T = mu + std_mul sigma; a point goes
    when m_i > T range_mul r_i. Fewer than k + 1 points: keep all.
    """
    if len(points) <= k:
        return np.ones(len(points), dtype=bool)
    mean_dist = _mean_finite(neighbor_distances(kdtree(points), points, k, distinct=True))
    finite = np.isfinite(mean_dist)
    threshold = mean_dist[finite].mean() + std_mul * mean_dist[finite].std(ddof=1)
    return mean_dist <= threshold * range_mul * ranges_m
