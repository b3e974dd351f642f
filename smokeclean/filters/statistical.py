"""Statistical outlier removal: DoSCOR (paper Sec. III-C, Eq. 5), SOR (Open3D) and DSOR.

Each filter has a per-point statistic (a mean neighbour distance), global moments of it
(:class:`Moments`, mean and sigma with ddof 1) and a keep mask. The moments are computed from
the input unless given: a tiled map passes moments gathered once over the whole map, so every
tile applies the same threshold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.filters.neighbors import kdtree, neighbor_distances, query_workers


@dataclass(frozen=True)
class Moments:
    """Count, sum and sum of squares of a statistic (tiles pool theirs with :meth:`pooled`)."""

    count: int = 0
    total: float = 0.0
    total_sq: float = 0.0

    @classmethod
    def of(cls, values: np.ndarray) -> Moments:
        values = np.asarray(values, dtype=np.float64)
        values = values[np.isfinite(values)]
        return cls(len(values), float(values.sum()), float((values * values).sum()))

    @classmethod
    def pooled(cls, parts: list[np.ndarray]) -> Moments:
        """The moments of the values of every part, summed in sorted order so the result does
        not depend on how the values were split into parts (tiles)."""
        values = np.sort(np.concatenate(parts)) if parts else np.zeros(0)
        return cls.of(values)

    @classmethod
    def fixed(cls, mean: float, std: float) -> Moments:
        """Two values with this mean and sample standard deviation."""
        return cls(2, 2 * mean, 2 * mean * mean + std * std)

    @property
    def mean(self) -> float:
        return self.total / self.count if self.count else float("nan")

    @property
    def std(self) -> float:
        """Sample standard deviation (ddof 1); 0 for fewer than two values."""
        if self.count < 2:
            return 0.0
        variance = (self.total_sq - self.total * self.total / self.count) / (self.count - 1)
        return float(np.sqrt(max(variance, 0.0)))


def _mean_finite(dist: np.ndarray) -> np.ndarray:
    counts = np.isfinite(dist).sum(axis=1)
    sums = np.where(np.isfinite(dist), dist, 0.0).sum(axis=1)
    return np.divide(sums, counts, out=np.full(len(dist), np.inf), where=counts > 0)


def _queries(points: np.ndarray, queries: np.ndarray | None) -> np.ndarray:
    return np.arange(len(points)) if queries is None else queries


def doscor_distances(points: np.ndarray, ranges_m: np.ndarray, *, radius_m: float = 0.05,
                     radius_per_m: float = 0.0, min_neighbors: int = 6, max_neighbors: int = 32,
                     queries: np.ndarray | None = None) -> np.ndarray:
    """DoSCOR's m_i for the ``queries`` (indices into ``points``; all by default): the mean
    distance to their (at most ``max_neighbors`` nearest) neighbours within R_i = max(radius_m,
    radius_per_m r_i), duplicates left out; inf for points with <= ``min_neighbors`` of them."""
    index = _queries(points, queries)
    radius = (np.maximum(radius_m, radius_per_m * ranges_m[index]) if radius_per_m > 0
              else radius_m)
    dist = neighbor_distances(kdtree(points), points[index], max_neighbors, radius,
                              distinct=True)
    mean = _mean_finite(dist)
    mean[np.isfinite(dist).sum(axis=1) <= min_neighbors] = np.inf
    return mean


def doscor_keep(points: np.ndarray, ranges_m: np.ndarray, *, radius_m: float = 0.05,
                radius_per_m: float = 0.0, min_neighbors: int = 6, max_neighbors: int = 32,
                c_th: float = 0.4, r_th: float = 0.45, moments: Moments | None = None
                ) -> np.ndarray:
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
    mean_dist = doscor_distances(points, ranges_m, radius_m=radius_m, radius_per_m=radius_per_m,
                                 min_neighbors=min_neighbors, max_neighbors=max_neighbors)
    keep = np.isfinite(mean_dist)
    moments = moments or Moments.of(mean_dist)
    if moments.count < 2:
        return keep
    s_th = moments.mean + c_th * moments.std
    keep[keep] = mean_dist[keep] <= s_th * ranges_m[keep] * r_th
    return keep


def sor_distances(points: np.ndarray, *, k: int = 20, max_distance_m: float = np.inf,
                  queries: np.ndarray | None = None) -> np.ndarray:
    """SOR's m_i: mean distance to the k nearest points, the point itself (distance 0)
    included, as Open3D counts; a neighbour beyond ``max_distance_m`` counts at that distance
    (a tile bounds every search by its halo)."""
    index = _queries(points, queries)
    count = min(k, len(points))
    dist, _ = kdtree(points).query(points[index], k=count, workers=query_workers(),
                                   distance_upper_bound=max_distance_m)
    dist = np.minimum(np.asarray(dist, dtype=np.float64).reshape(len(index), count),
                      max_distance_m)
    if count < k:
        dist = np.hstack([dist, np.full((len(index), k - count), max_distance_m)])
    return dist.mean(axis=1)


def sor_keep(points: np.ndarray, *, k: int = 20, std_ratio: float = 2.0,
             max_distance_m: float = np.inf, moments: Moments | None = None) -> np.ndarray:
    """Statistical outlier removal with Open3D's semantics (``remove_statistical_outlier``):
    keep m_i <= mu + std_ratio sigma (sigma with ddof 1). Fewer than k points and no moments
    given: keep all."""
    if moments is None and len(points) < k:
        return np.ones(len(points), dtype=bool)
    mean_dist = sor_distances(points, k=k, max_distance_m=max_distance_m)
    moments = moments or Moments.of(mean_dist)
    if moments.count < 2:
        return np.ones(len(points), dtype=bool)
    return mean_dist <= moments.mean + std_ratio * moments.std


def dsor_distances(points: np.ndarray, *, k: int = 4, max_distance_m: float = np.inf,
                   queries: np.ndarray | None = None) -> np.ndarray:
    """DSOR's m_i: mean distance to the k nearest other distinct points within
    ``max_distance_m`` (inf when there are none)."""
    index = _queries(points, queries)
    return _mean_finite(neighbor_distances(kdtree(points), points[index], k, max_distance_m,
                                           distinct=True))


def dsor_keep(points: np.ndarray, ranges_m: np.ndarray, *, k: int = 4, std_mul: float = 0.01,
              range_mul: float = 0.05, max_distance_m: float = np.inf,
              moments: Moments | None = None) -> np.ndarray:
    """Dynamic statistical outlier removal (Kurup & Bos 2021).

    m_i = mean distance to the k nearest other points; global T = mu + std_mul sigma; a point goes
    when m_i > T range_mul r_i. Fewer than k + 1 points and no moments given: keep all.
    """
    if moments is None and len(points) <= k:
        return np.ones(len(points), dtype=bool)
    mean_dist = dsor_distances(points, k=k, max_distance_m=max_distance_m)
    moments = moments or Moments.of(mean_dist)
    if moments.count < 2:  # no point has k distinct neighbours: no statistic to test against
        return np.ones(len(points), dtype=bool)
    threshold = moments.mean + std_mul * moments.std
    return mean_dist <= threshold * range_mul * ranges_m
