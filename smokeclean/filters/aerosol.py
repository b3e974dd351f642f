"""The geometry of the ``aerosol`` stage: which dark points are aerosol.

    removed = join( components( seeds ) )
    seeds   = (I <= I_th      & r <= dense_range_m & dark context & volumetric)   dust, thick smoke
            | (I <= 2 I_th                          & dark context & sparse)       snow, haze

Per candidate (intensity at or below the sparse gate), from its k nearest points:

* sparse: its nearest other point is farther than beta s(r) (DROR's radius), s(r) = max(alpha r,
  s_min) the point spacing at range r: alpha r the beam spacing (alpha the scan's angular
  spacing), s_min the spacing below which a cloud holds no points (a voxel-filtered map's voxel;
  0 in a scan);
* dark context: all of its ``k_context`` nearest points (``context_share`` < 1: at least
  ceil(context_share x k_context) of them) are darker than max(context_ratio x its branch's
  gate, ``context_min``: the end of the aerosol's intensity mode) (aerosol returns are weak, so
  are their neighbours; a dropout on a surface has brighter neighbours);
* volumetric: sqrt(lambda_3) of the covariance of its ``k_nn`` nearest points exceeds
  max(thickness s(r), noise_multiple floor), or (``min_volume_ratio`` > 0: maps)
  sqrt(lambda_3 / lambda_1) exceeds it at the scales of ``k_context`` and ``k_nn`` points
  (:func:`volume_ratio`, free of the point spacing) where sqrt(lambda_3) > volume_min_thickness
  x s_min (a neighbourhood thinner than half the spacing floor is no volume: the repeated
  returns of a surface in an accumulated map are round at their own scale); with
  ``flat_ratio`` (maps) a neighbourhood whose ratio is at most flat_ratio is a surface however
  thick it is in metres (a floor inside aerosol, a coarse voxel map's noisy wall), and with
  ``wide_ratio`` (maps) so is one whose ratio over its ``wide_k`` nearest points is at most
  wide_ratio (a dark object or floor looks round over 16 points of an accumulated map, flat
  over 64; aerosol is a volume at every scale); floor =
  how thick this sensor's surfaces look (:func:`surface_floor_m`), at the candidate's range
  (:func:`floor_by_range`) or one for all; a surface has lambda_3 ~ (range noise)^2, a
  volume of scattered returns lambda_3 ~ lambda_1;
  or, on a scan, in front (:func:`in_front`): a return that a beam beside it (in direction)
  sees past, to at least range / front_ratio. Dense aerosol returns from its front, a surface
  as smooth as a wall at a few metres and thinner than the range noise at one metre; what no
  surface does is float in mid-air with the beams beside it reaching the walls behind.

On a scan, an isolated candidate beyond ``dense_range_m`` that is :func:`range_coherent` (half
of its returns nearest in direction at its own range, within a share of it) is no seed: a dark
surface sampled sparsely, not a flake in front of the surfaces behind it. Nearer, where dust
fills a volume, its sparse edge is as coherent as a surface, so the test does not run there.

Then the seeds linked by their k-nn graph form components; components of fewer than
``min_component`` seeds are kept (a dark patch on a dark object is small, a dust cloud or a
snowfall is not); on a scan, so are components of which fewer than ``front_share`` of the seeds
are :func:`in_front` (a solid surface hides what is behind it, aerosol does not), and components
of which at least ``surface_share`` of the seeds are :func:`range_coherent` within
``surface_tolerance`` (a dark car side is one smooth surface in the range image; the front of a
dust cloud is ragged at that scale), and, in a component of which at least ``snowfall_share``
of the seeds are isolated (a snowfall holds no volume), the dense seeds that are range-coherent
(a dark tyre or car body among the flakes). A candidate
whose in-degree among the kept seeds' k-nn lists is at least join_share x k_nn joins them
(aerosol beside aerosol whose own context failed). On a scan, a removed point that is not an
isolated seed stays when it is a surface seen through aerosol
(:func:`seen_through`: the farthest of the returns around it in direction, with one well in
front of it).

:func:`aerosol_seeds` is local (it looks at k nearest points, within ``max_distance_m`` when
given), :func:`resolve_seeds` is global (components): a tiled map computes seeds per tile and
resolves them once over the whole map.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from smokeclean.filters.neighbors import kdtree, kdtree_soon, query_workers


@dataclass(frozen=True)
class Seeds:
    """``candidates``: indices of every point tested (I <= the sparse gate); ``rows``: the seeds;
    ``neighbours``: (S, k_nn) the seeds' nearest points (-1: none within the search bound);
    ``isolated``: (S,) the seeds found by the isolated test."""

    candidates: np.ndarray
    rows: np.ndarray
    neighbours: np.ndarray
    dense: int = 0
    sparse: int = 0
    isolated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


def local_thickness(points: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """sqrt(lambda_3) [m], lambda_3 the smallest eigenvalue of the covariance of each row's
    neighbour points (``neighbours``: (M, k) indices into ``points``; :func:`local_extent`)."""
    return local_extent(points, neighbours)[1]


def volume_ratio(points: np.ndarray, neighbours: np.ndarray, inner_k: int | None = None,
                 extent: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """sqrt(lambda_3 / lambda_1) of each row's neighbour points (:func:`local_extent`; nearest
    first): about 0 on a surface, up to 1 in a volume of scattered returns, whatever the point
    spacing (a 5 cm voxel map's surface and its aerosol look alike in metres, not in this
    ratio). With ``inner_k``, the smaller of the ratios of the first ``inner_k`` neighbours and
    of all of them: a small object (a box, a person) is volumetric at the scale of its whole
    extent but a surface at the scale of its nearest points; aerosol is a volume at both.
    ``extent``: :func:`local_extent` of ``neighbours`` when already computed."""
    largest, smallest = extent if extent is not None else local_extent(points, neighbours)
    ratio = smallest / np.maximum(largest, 1e-12)
    if inner_k is None or inner_k >= neighbours.shape[1]:
        return ratio
    largest, smallest = local_extent(points, neighbours[:, :inner_k])
    return np.minimum(ratio, smallest / np.maximum(largest, 1e-12))


def local_extent(points: np.ndarray, neighbours: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sqrt(lambda_1), sqrt(lambda_3)) [m], the largest and smallest eigenvalues of the
    covariance of each row's neighbour points (``neighbours``: (M, k) indices into ``points``).

    Closed form for symmetric 3 x 3 matrices A: with q = tr(A) / 3, p = sqrt(tr((A - qI)^2) / 6),
    B = (A - qI) / p and phi = arccos(det(B) / 2) / 3, lambda_1 = q + 2 p cos(phi) and
    lambda_3 = q + 2 p cos(phi + 2 pi / 3).

    Each coordinate is gathered into its own contiguous (M, k) array (half the time of
    gathering (M, k, 3) rows); the centroid is summed neighbour by neighbour, in the order of a
    mean over the middle axis of (M, k, 3), so the result is the same to the last bit.
    """
    planes = np.ascontiguousarray(points.T)
    x, y, z = planes[0][neighbours], planes[1][neighbours], planes[2][neighbours]
    for coordinate in (x, y, z):
        total = coordinate[:, 0].copy()
        for column in range(1, coordinate.shape[1]):
            total += coordinate[:, column]
        coordinate -= (total / coordinate.shape[1])[:, None]
    a, d, f = (x * x).mean(1), (y * y).mean(1), (z * z).mean(1)
    b, c, e = (x * y).mean(1), (x * z).mean(1), (y * z).mean(1)
    mean = (a + d + f) / 3
    a, d, f = a - mean, d - mean, f - mean
    p = np.sqrt((a * a + d * d + f * f + 2 * (b * b + c * c + e * e)) / 6)
    safe = np.where(p > 0, p, 1.0)
    det = (a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c)) / safe**3
    phi = np.arccos(np.clip(det / 2, -1.0, 1.0)) / 3
    lam1 = mean + 2 * p * np.cos(phi)
    lam3 = mean + 2 * p * np.cos(phi + 2 * np.pi / 3)
    return np.sqrt(np.clip(lam1, 0, None)), np.sqrt(np.clip(lam3, 0, None))


def nearest_others(tree, points: np.ndarray, queries: np.ndarray, k: int,
         max_distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(distances, indices) of the k nearest other points of each query (the query point
    itself left out); beyond ``max_distance_m``: inf and the query's own index."""
    count = min(k + 1, len(points))
    dist, index = tree.query(points[queries], k=count, distance_upper_bound=max_distance_m,
                             workers=query_workers())
    dist = np.asarray(dist).reshape(len(queries), count)[:, 1:]
    index = np.asarray(index).reshape(len(queries), count)[:, 1:]
    missing = ~np.isfinite(dist)
    index = np.where(missing, queries[:, None], index)
    if count - 1 < k:
        pad = k - (count - 1)
        dist = np.hstack([dist, np.full((len(queries), pad), np.inf)])
        index = np.hstack([index, np.repeat(queries[:, None], pad, axis=1)])
    return dist, index


def isolation_reach_m(radius_m: np.ndarray, max_distance_m: float = np.inf) -> float:
    """How far a 1-nn search must look to tell, for each query, whether its nearest point lies
    beyond ``radius_m`` (one per query): just past the largest radius, within
    ``max_distance_m``. A nearest point beyond it is then reported at inf, beyond its radius as
    its distance was; within it, at its distance: the same test, with less of the tree
    searched."""
    if not len(radius_m):
        return max_distance_m
    return min(max_distance_m, float(radius_m.max()) * (1 + 1e-6) + 1e-9)


def surface_floor_m(points: np.ndarray, bright: np.ndarray, k: int, sample: int = 500,
                    max_distance_m: float = np.inf, tree=None, min_bright: int | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(indices, sqrt(lambda_3) [m]) of the k-nn neighbourhoods of up to ``sample`` of the
    ``bright`` points (evenly spaced in index order): how thick this sensor's surfaces look
    (their median: its range noise); none when there are fewer than ``min_bright`` (default
    3 k) bright points (a map's tile passes 0: the minimum applies to the pooled sample)."""
    picks = np.flatnonzero(bright)
    if not len(picks) or len(picks) < (3 * k if min_bright is None else min_bright):
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    picks = picks[np.linspace(0, len(picks) - 1, min(sample, len(picks))).astype(int)]
    tree = tree if tree is not None else kdtree(points)
    _, neighbours = nearest_others(tree, points, picks, k, max_distance_m)
    return picks, local_thickness(points, neighbours)


def floor_by_range(ranges_m: np.ndarray, sample_ranges_m: np.ndarray,
                   sample_floor_m: np.ndarray, bins: int = 5) -> np.ndarray:
    """The surface floor [m] at each of ``ranges_m``, from a sample of surface neighbourhoods
    (their ranges and thicknesses): knots at the median range and median thickness of ``bins``
    equal-count range bins of the sample; linear between the knots, constant beyond the last
    and proportional to the range below the first. A surface looks thicker with range (its
    footprint and incidence grow), and nearer than the first knot a k-nn patch is narrower than
    the range noise, so its apparent thickness scales with the beam spacing alpha r."""
    order = np.argsort(sample_ranges_m, kind="stable")
    chunks = [c for c in np.array_split(order, bins) if len(c)]
    r_k = np.array([np.median(sample_ranges_m[c]) for c in chunks])
    f_k = np.array([np.median(sample_floor_m[c]) for c in chunks])
    inner = np.interp(ranges_m, r_k, f_k)
    return np.where(ranges_m < r_k[0], f_k[0] * ranges_m / max(r_k[0], 1e-12), inner)


def aerosol_seeds(points: np.ndarray, ranges_m: np.ndarray, intensity: np.ndarray, *,
                  threshold: float, sparse_threshold: float, alpha_rad: float,
                  floor_m: float | np.ndarray, min_spacing_m: float = 0.0,
                  k_nn: int = 16, k_context: int = 8, context_ratio: float = 1.5,
                  context_min: float = 0.0, context_share: float = 1.0,
                  beta: float = 3.0, thickness: float = 0.8, noise_multiple: float = 3.0,
                  dense_range_m: float = 10.0, geometry_only: bool = False,
                  min_volume_ratio: float = 0.0, volume_min_thickness: float = 0.0,
                  flat_ratio: float = 0.0, wide_ratio: float = 0.0, wide_k: int = 64,
                  isolated: bool = True,
                  max_distance_m: float = np.inf, queries: np.ndarray | None = None,
                  tree=None, front_ratio: float = 0.0, front_k: int = 8,
                  coherent_tolerance: float = 0.0, coherent_share: float = 0.5,
                  directions=None, dense_ratio: float = 1.0) -> Seeds:
    """The seeds among the candidates (see the module docstring); only ``queries`` (indices;
    default all points) are tested, against every point. ``floor_m``: one surface floor, or one
    per point (:func:`floor_by_range`). ``front_ratio`` > 0 (one sensor origin): a dense
    candidate that fails the volume test is a seed when it is :func:`in_front` of its
    ``front_k`` returns nearest in direction (``directions``: their :func:`direction_tree`).
    ``coherent_tolerance`` > 0 (one sensor origin): an isolated candidate beyond
    ``dense_range_m`` that is :func:`range_coherent` with its ``front_k`` returns nearest in
    direction is no seed."""
    queries = np.arange(len(points)) if queries is None else queries
    values = intensity
    wide = queries[values[queries] <= sparse_threshold]
    empty = np.zeros(0, dtype=np.int64)
    if len(wide) == 0 or len(points) <= 1:
        return Seeds(wide, empty, np.zeros((0, k_nn), np.int64))
    tree = tree if tree is not None else kdtree(points)
    spacing = np.maximum(alpha_rad * ranges_m, min_spacing_m)
    near = wide[(values[wide] <= dense_ratio * threshold) & (ranges_m[wide] <= dense_range_m)]
    band = np.setdiff1d(wide, near, assume_unique=True)
    # One k_nn query per tested candidate serves every test: its first column is the isolated
    # test's nearest point, its first k_context columns the dark context, all of it the
    # thickness, the graph and the join. The far band is first pruned by a 1-nn query: only its
    # isolated candidates are tested.
    band = band if isolated else band[:0]
    band_dist, _ = nearest_others(tree, points, band, 1, isolation_reach_m(
        beta * spacing[band], max_distance_m))
    band_sparse = band[band_dist[:, 0] > beta * spacing[band]]
    tested = np.r_[near, band_sparse]
    dist, nbr = nearest_others(tree, points, tested, k_nn, max_distance_m)
    is_sparse = np.r_[(dist[:len(near), 0] > beta * spacing[near]) & isolated,
                      np.ones(len(band_sparse), dtype=bool)]
    is_dense = ~is_sparse  # near, dark and not sparse: the volume test
    gate = np.where(is_sparse, sparse_threshold, threshold)
    brightest = dark_context_level(values[nbr[:, :k_context]], context_share)
    context = (brightest <= np.maximum(context_ratio * gate, context_min)) | geometry_only
    thick = np.ones(len(tested), dtype=bool)
    rows = np.flatnonzero(is_dense & context)
    floor = floor_m[tested[rows]] if np.ndim(floor_m) else floor_m
    around = nbr[rows]
    extent = local_extent(points, around)
    thick[rows] = extent[1] > np.maximum(thickness * spacing[tested[rows]], noise_multiple * floor)
    if min_volume_ratio:
        ratio = volume_ratio(points, around, k_context, extent)
        volumetric = ratio > min_volume_ratio
        if volume_min_thickness:
            volumetric &= extent[1] > volume_min_thickness * min_spacing_m
        thick[rows] |= volumetric
        if flat_ratio:
            thick[rows] &= ratio > flat_ratio
    del around, extent
    if wide_ratio:  # flat over its wide_k nearest points: a surface (a tyre, a floor), no seed
        volume = rows[thick[rows]]
        _, widest = nearest_others(tree, points, tested[volume], wide_k, max_distance_m)
        thick[volume] = volume_ratio(points, widest) > wide_ratio
    if front_ratio:
        flat = rows[~thick[rows]]
        thick[flat] = in_front(points, ranges_m, tested[flat], k=front_k, ratio=front_ratio,
                               tree=directions)
    seed = context & thick
    if coherent_tolerance:  # beyond the dense range: no aerosol volume a surface could be part of
        lone = np.flatnonzero(seed & is_sparse & (ranges_m[tested] > dense_range_m))
        seed[lone] = ~range_coherent(points, ranges_m, tested[lone], k=front_k,
                                     tolerance=coherent_tolerance, share=coherent_share,
                                     tree=directions)
    listed = nbr[seed]
    return Seeds(wide, tested[seed], np.where(listed == tested[seed][:, None], -1, listed),
                 int((seed & is_dense).sum()), int((seed & is_sparse).sum()), is_sparse[seed])


def row_max(values: np.ndarray) -> np.ndarray:
    """The largest value of each row of an (M, k) array, one column at a time (k passes over M
    values are faster than M reductions of k; the same values)."""
    return functools.reduce(np.maximum, values.T)


def row_min(values: np.ndarray) -> np.ndarray:
    """The smallest value of each row of an (M, k) array (:func:`row_max`)."""
    return functools.reduce(np.minimum, values.T)


def dark_context_level(around: np.ndarray, share: float = 1.0) -> np.ndarray:
    """Per row of ``around`` (the intensities of a candidate's k_context nearest points): the
    m-th darkest, m = ceil(share x k_context); share 1: the brightest (every neighbour must be
    dark, :func:`row_max`)."""
    k = around.shape[1]
    m = min(max(int(np.ceil(share * k - 1e-9)), 1), k)
    if m == k:
        return row_max(around)
    return np.partition(around, m - 1, axis=1)[:, m - 1]


def direction_tree(points: np.ndarray, ranges_m: np.ndarray, *, soon: bool = False):
    """A k-d tree of the points' directions (unit vectors p / r from the sensor origin): the
    range image of an unorganised scan; with ``soon``, built in the background
    (:func:`kdtree_soon`)."""
    return (kdtree_soon if soon else kdtree)(points / np.maximum(ranges_m, 1e-12)[:, None])


def _around(points: np.ndarray, ranges_m: np.ndarray, queries: np.ndarray, k: int,
            tree=None) -> np.ndarray:
    """(Q, k) ranges of the k returns nearest to each query in direction, the query left out."""
    tree = tree if tree is not None else direction_tree(points, ranges_m)
    _, around = tree.query(tree.data[queries], k=k + 1, workers=query_workers())
    return ranges_m[around[:, 1:]]


def in_front(points: np.ndarray, ranges_m: np.ndarray, queries: np.ndarray, *, k: int = 8,
             ratio: float = 0.5, tree=None) -> np.ndarray:
    """One bool per query: one of the k returns nearest in direction reaches beyond
    range / ratio (twice as far for 0.5): the query floats in front of the surface that the
    beams beside it see, as aerosol does in a single-return scan. ``tree``: a
    :func:`direction_tree` of ``points``."""
    if len(queries) == 0 or len(points) <= k:
        return np.zeros(len(queries), dtype=bool)
    return ranges_m[queries] < ratio * row_max(_around(points, ranges_m, queries, k, tree))


def range_coherent(points: np.ndarray, ranges_m: np.ndarray, queries: np.ndarray, *,
                   k: int = 8, tolerance: float = 0.05, share: float = 0.5,
                   tree=None) -> np.ndarray:
    """One bool per query: at least ceil(share x k) of the k returns nearest in direction lie
    at its range within a share ``tolerance`` of it, |r_n - r| <= tolerance x r. The query
    continues the surface the beams beside it see (a dark car door sampled by every other
    beam of its ring looks isolated in 3D, as a snowflake does); a flake or a haze droplet
    floats in front of the surfaces its direction neighbours reach. Needs one sensor origin;
    ``tree``: a :func:`direction_tree` of ``points``."""
    if len(queries) == 0 or len(points) <= k:
        return np.zeros(len(queries), dtype=bool)
    r = ranges_m[queries][:, None]
    close = np.abs(_around(points, ranges_m, queries, k, tree) - r) <= tolerance * r
    return close.sum(axis=1) >= np.ceil(share * k - 1e-9)


def seen_through(points: np.ndarray, ranges_m: np.ndarray, queries: np.ndarray, *,
                 k: int = 8, back_ratio: float = 0.97, front_ratio: float = 0.7,
                 tree=None) -> np.ndarray:
    """One bool per query: a surface seen through aerosol, not aerosol.

    Among the k returns nearest in direction, the query is the farthest (r >= back_ratio x
    their largest range) while one of them is nearer than front_ratio x r. In a single-return
    scan aerosol lies in front of the surface that the beams around it reach; a return that
    nothing around it reaches past, with a return well in front of it, is the surface behind
    the aerosol (a wall, a person, a tyre dimmed by the smoke before it). A dense front filling
    the view has no return well in front of it and is left to the other tests. Needs one sensor
    origin (a scan, not a map); ``tree``: a :func:`direction_tree` of ``points``."""
    if len(queries) == 0 or len(points) <= k:
        return np.zeros(len(queries), dtype=bool)
    r_around = _around(points, ranges_m, queries, k, tree)
    r = ranges_m[queries]
    return (r >= back_ratio * row_max(r_around)) & (row_min(r_around) < front_ratio * r)


def resolve_seeds(candidates: np.ndarray, rows: np.ndarray, neighbours: np.ndarray,
                  n_points: int, *, min_component: int = 64, join_share: float = 0.375,
                  k_nn: int = 16, floating: np.ndarray | None = None,
                  front_share: float = 0.0, surface: np.ndarray | None = None,
                  surface_share: float = 0.0, isolated: np.ndarray | None = None,
                  snowfall_share: float = 0.0) -> tuple[np.ndarray, int]:
    """(removed mask over the ``n_points``, kept seeds): the seeds in k-nn graph components of
    at least ``min_component`` seeds, and the candidates listed by at least join_share x k_nn of
    the kept seeds (``neighbours`` -1: no neighbour). With ``floating`` (one bool per seed: it
    floats in front of the surfaces the beams beside it reach, :func:`in_front`) and
    ``front_share`` > 0, a component of which fewer than front_share of the seeds float is kept
    too: beams see past aerosol to the surfaces behind it, never past a solid surface. With
    ``surface`` (one bool per seed: :func:`range_coherent`) and ``surface_share`` > 0, a
    component of which at least surface_share of the seeds are coherent is kept: one surface
    in the range image, not a volume of scattered returns. With ``isolated`` (one bool per
    seed: found by the isolated test) and ``snowfall_share`` > 0, in a component of which at
    least snowfall_share of the seeds are isolated (a snowfall), a seed that is neither
    isolated nor off the surface (``surface``) is kept: a dark surface among the flakes."""
    removed = np.zeros(n_points, dtype=bool)
    if len(rows) == 0:
        return removed, 0
    keep = np.ones(len(rows), dtype=bool)
    if min_component > 1 or front_share or surface_share or snowfall_share:
        label = seed_components(rows, neighbours, n_points)
        size = np.bincount(label)
        keep = size[label] >= min_component
        if front_share and floating is not None:
            seen_past = np.bincount(label, weights=floating, minlength=len(size))
            keep &= (seen_past >= front_share * size)[label]
        if surface_share and surface is not None:
            coherent = np.bincount(label, weights=surface, minlength=len(size))
            keep &= (coherent < surface_share * size)[label]
        if snowfall_share and surface is not None and isolated is not None:
            lone = np.bincount(label, weights=isolated, minlength=len(size))
            keep &= ~((lone >= snowfall_share * size)[label] & surface & ~isolated)
    kept = rows[keep]
    listed = neighbours[keep].ravel()
    indegree = np.bincount(listed[listed >= 0], minlength=n_points)
    removed[kept] = True
    removed[candidates[indegree[candidates] >= join_share * k_nn]] = True
    return removed, int(keep.sum())


def seed_components(rows: np.ndarray, neighbours: np.ndarray, n_points: int) -> np.ndarray:
    """The component (0 .. C-1) of each seed in the seeds' k-nn graph (``rows`` the seeds,
    indices below ``n_points``; ``neighbours`` their lists, -1: none; an edge where a seed lists
    a seed), weakly connected."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    if len(rows) == 0:
        return np.zeros(0, dtype=np.int32)
    node = np.full(n_points + 1, -1, dtype=np.int64)  # the last slot: "no neighbour" (-1)
    node[rows] = np.arange(len(rows))
    target = node[neighbours]
    linked = target >= 0  # row by row: the seed graph's CSR arrays as they stand
    indptr = np.r_[0, np.cumsum(linked.sum(axis=1))]
    graph = csr_matrix((np.ones(int(indptr[-1]), dtype=bool), target[linked], indptr),
                       shape=(len(rows), len(rows)))
    return connected_components(graph, directed=True, connection="weak")[1]
