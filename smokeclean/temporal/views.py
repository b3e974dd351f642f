"""A scan as its sensor saw it (a range image), and what another scan's points look like from it.

A spinning LiDAR fires its beams at fixed elevations (rows, one per ring) and evenly spaced
azimuths (columns). :func:`range_image` puts every return of a scan into its cell: the row of
its ring (the ``ring`` field, or rings clustered from the elevation), the column
round(azimuth / alpha - phase), alpha = 2 pi / columns, columns from the median azimuth gap
along the rings, phase the circular mean of each row's offset from the grid; a cell keeps its
nearest return and holds inf when the beam came back empty (open sky, a lost return).

:func:`look` takes points of another scan (world frame) and asks, for each, what the four beams
of this scan around its direction saw: the two rows above and below it (sin of elevation
bracketed), and in each the two columns either side of its azimuth. With t the point's
distance from this sensor and R_k the four beams' ranges (inf when empty):

* ``SUPPORTED``: some |R_k - t| <= support_m, or the four beams end on one smooth surface
  (their ranges within a factor 1 + ``smooth_ratio``) whose range in the point's direction,
  interpolated, is within support_m of t: this scan saw a surface there too. The interpolation
  is bilinear in 1 / R over the azimuth and the sine of the elevation, which is exact for a
  floor (1 / R of a horizontal plane is linear in sin(elevation)), so a floor that the rows of
  this scan cross at grazing incidence, half a metre either side of the point, supports it;
* ``THROUGH``: every R_k >= t + through_m: each of the beams around the point's direction
  passed its place and reached farther (or nothing), so nothing stood there at this scan's
  time; a thing between the beams cannot hide, since all four pass;
* ``OCCLUDED``: every R_k <= t - support_m: something nearer hid it;
* ``MIXED``: anything else (an edge, a surface at grazing incidence between the rows), and
  any point beyond the outer rows that is not supported: only one row passes it there, so
  neither its beams' reaching farther nor their stopping short says what is at the point;
* ``UNSEEN``: beyond this scan's outer rows (by more than half their gap), or nearer than its
  nearest return or farther than its farthest (by more than support_m).

The cost is a few vector operations per point and view, no search: a transform, a square root,
one arctangent and four gathers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.errors import InputError
from smokeclean.filters.smoothing import rings_from_elevation

UNSEEN, SUPPORTED, THROUGH, OCCLUDED, MIXED = 0, 1, 2, 3, 4
VERDICT = 7      # code & VERDICT: one of the five above
TIGHT = 8        # flag: supported within tight_m as well
REMOVED = 16     # flag: the supporting beam's return was removed by its own scan's cleaning
_ROW_BINS = 4096  # the table that finds a sine of elevation's row bracket without a search


@dataclass(frozen=True)
class RangeImage:
    """One scan's returns by beam: ``ranges_m`` (rows * columns,) float32 in row-major order
    (rows by ascending elevation), inf where the beam returned nothing; ``sin_elevation`` (rows,)
    of each row; ``phase`` (rows,) of each row's columns, in columns; the sensor's pose
    (``rotation`` sensor to world, ``origin``), the nearest and farthest return, and
    ``removed`` (rows * columns,) bool: whether the scan's own cleaning removed each cell's
    return (None: not known), and ``cell_of`` (N,) the cell of each of the scan's points (-1:
    not a measurement, or a farther return of a shared cell). ``padded_m`` and
    ``padded_removed`` hold the same cells with the columns wrapped around
    (:func:`_padded`), so that :func:`look` indexes them without a modulo."""

    rotation: np.ndarray
    origin: np.ndarray
    sin_elevation: np.ndarray
    phase: np.ndarray
    columns: int
    ranges_m: np.ndarray
    min_range_m: float
    max_range_m: float
    row_table: np.ndarray
    removed: np.ndarray | None = None
    cell_of: np.ndarray | None = None
    padded_m: np.ndarray | None = None
    padded_removed: np.ndarray | None = None

    @property
    def rows(self) -> int:
        return len(self.sin_elevation)


def _check_pose(pose) -> np.ndarray:
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (4, 4) or not np.isfinite(pose).all():
        raise InputError(f"a pose must be a finite 4 x 4 matrix, got shape {pose.shape}")
    return pose


def _columns(row: np.ndarray, azimuth: np.ndarray, count: np.ndarray) -> int:
    """Columns of the scan: 2 pi over the median azimuth gap between neighbours on its fullest
    ring."""
    gaps = np.diff(np.sort(azimuth[row == np.argmax(count)]))
    gaps = gaps[gaps > 1e-7]
    if not len(gaps):
        return 1
    return max(1, int(round(2 * np.pi / float(np.median(gaps)))))


def _rows(labels: np.ndarray) -> tuple[np.ndarray, int]:
    """(row per point, rows): the distinct labels numbered 0, 1, ... in increasing order."""
    if labels.min() >= 0 and labels.max() < 1 << 16:
        present = np.bincount(labels) > 0
        number = np.cumsum(present) - 1
        return number[labels], int(present.sum())
    values, row = np.unique(labels, return_inverse=True)
    return row, len(values)


def range_image(points: np.ndarray, pose: np.ndarray, ring: np.ndarray | None = None,
                columns: int | None = None, removed: np.ndarray | None = None) -> RangeImage:
    """The range image of a scan: ``points`` (N, 3) in its sensor frame, ``pose`` (4, 4)
    sensor to world, ``ring`` per point (None: clustered from the elevation), ``columns``
    (None: measured), ``removed`` (N,) bool: the scan's own verdict per point (None: not
    known). Non-finite points and (0, 0, 0) no-returns are left out."""
    pose = _check_pose(pose)
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"scan points must be an (N, 3) array, got shape {points.shape}")
    ranges = np.sqrt(np.einsum("ij,ij->i", points, points))
    valid = np.isfinite(ranges) & (ranges > 0)
    if not valid.any():
        return RangeImage(pose[:3, :3], pose[:3, 3], np.zeros(1), np.zeros(1, np.float32), 1,
                          np.full(1, np.inf, np.float32), 0.0, 0.0, np.zeros(_ROW_BINS, np.int64),
                          None if removed is None else np.zeros(1, dtype=bool),
                          np.full(len(points), -1, dtype=np.int64))
    p, r = points[valid], ranges[valid]
    sin_el = p[:, 2] / r
    azimuth = np.arctan2(p[:, 1], p[:, 0])
    if ring is None:
        labels = rings_from_elevation(np.arccos(np.clip(sin_el, -1, 1)))
    else:
        labels = np.asarray(ring).reshape(len(points), -1)[valid, 0].astype(np.int64)
    row, rows = _rows(labels)
    count = np.bincount(row, minlength=rows)
    mean_sin = np.bincount(row, sin_el, rows) / count
    by_elevation = np.argsort(mean_sin, kind="stable")
    rank = np.empty(rows, dtype=np.int64)
    rank[by_elevation] = np.arange(rows)
    row, count, sin_elevation = rank[row], count[by_elevation], mean_sin[by_elevation]
    columns = _columns(row, azimuth, count) if columns is None else int(columns)
    position = azimuth * (columns / (2 * np.pi))
    turn = 2 * np.pi * (position - np.round(position))
    phase = (np.arctan2(np.bincount(row, np.sin(turn), rows),
                        np.bincount(row, np.cos(turn), rows)) / (2 * np.pi)).astype(np.float32)
    cell = row * columns + np.round(position - phase[row]).astype(np.int64) % columns
    image = np.full(rows * columns, np.inf, dtype=np.float32)
    r32 = r.astype(np.float32)
    shared = np.bincount(cell, minlength=rows * columns)[cell] > 1
    image[cell[~shared]] = r32[~shared]
    np.minimum.at(image, cell[shared], r32[shared])  # the nearest return
    held = ~shared | (image[cell] == r32)  # the return each cell keeps
    cell_of = np.full(len(points), -1, dtype=np.int64)
    cell_of[np.flatnonzero(valid)[held]] = cell[held]
    verdict = None
    if removed is not None:
        verdict = np.zeros(rows * columns, dtype=bool)
        verdict[cell[held]] = np.asarray(removed, dtype=bool).reshape(-1)[valid][held]
    return RangeImage(pose[:3, :3].copy(), pose[:3, 3].copy(), sin_elevation, phase, columns,
                      image, float(r.min()), float(r.max()), _row_table(sin_elevation), verdict,
                      cell_of, _padded(image, rows, columns),
                      None if verdict is None else _padded(verdict, rows, columns))


def _pad(columns: int) -> int:
    """Columns before column 0 in a padded row: a point's first bracketing column lies in
    [-columns / 2 - 1, columns / 2] (arctan2 in [-pi, pi], the phase within half a column)."""
    return columns // 2 + 2


def _padded(cells: np.ndarray, rows: int, columns: int) -> np.ndarray:
    """(rows * (columns + 2 pad)) the cells of each row, column k of the padded row holding
    column (k - pad) mod columns."""
    pad = _pad(columns)
    wrap = (np.arange(columns + 2 * pad) - pad) % columns
    return cells.reshape(rows, columns)[:, wrap].ravel()


def _row_table(sin_elevation: np.ndarray) -> np.ndarray:
    """For each of _ROW_BINS equal bins of the sines from the lowest row's to the highest's,
    the number of rows below the bin's left edge (a bin holds at most one row)."""
    lo, hi = sin_elevation[0], sin_elevation[-1]
    edges = lo + (hi - lo) * np.arange(_ROW_BINS) / _ROW_BINS
    return np.searchsorted(sin_elevation, edges, side="left").astype(np.int64)


def _half_gaps(sin_elevation: np.ndarray) -> tuple[float, float]:
    """Half the gap between the two lowest rows and between the two highest: how far beyond
    the outer rows the field of view reaches."""
    if len(sin_elevation) < 2:
        return 0.0, 0.0
    return (sin_elevation[1] - sin_elevation[0]) / 2, (sin_elevation[-1] - sin_elevation[-2]) / 2


def transform(points: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, ...]:
    """(x, y, z) of ``rotation`` @ p for each of the (N, 3) ``points``, written out: a BLAS
    product would start threads for a 3 x 3 matrix, which costs more than it saves on a busy
    machine."""
    return tuple(points[:, 0] * rotation[k, 0] + points[:, 1] * rotation[k, 1]
                 + points[:, 2] * rotation[k, 2] for k in range(3))


def look(image: RangeImage, world: np.ndarray, *, support_m: float, through_m: float,
         tight_m: float | None = None, smooth_ratio: float = 0.5) -> np.ndarray:
    """What ``image``'s scan saw at each of the ``world`` points (M, 3): one code per point,
    UNSEEN, SUPPORTED, THROUGH, OCCLUDED or MIXED (see the module docstring), and on a
    supported point the flags TIGHT (supported within ``tight_m`` too) and REMOVED (the
    closest beam's return was removed by the image's own cleaning)."""
    if image.rows < 2 or not len(world):
        return np.zeros(len(world), dtype=np.uint8)
    f32 = np.float32
    x, y, z = transform(np.asarray(world, dtype=f32) - image.origin.astype(f32),
                        image.rotation.T.astype(f32))
    t = np.sqrt(x * x + y * y + z * z)
    sin_el = z / np.maximum(t, f32(1e-6))
    sines = image.sin_elevation.astype(f32)
    lo, hi = sines[0], sines[-1]
    below_lo, above_hi = _half_gaps(image.sin_elevation)
    seen = (sin_el >= lo - f32(below_lo)) & (sin_el <= hi + f32(above_hi)) \
        & (t >= f32(image.min_range_m - support_m)) & (t <= f32(image.max_range_m + support_m))
    bins = np.clip(((sin_el - lo) * f32(_ROW_BINS / (hi - lo))).astype(np.int64), 0,
                   _ROW_BINS - 1)
    below = image.row_table[bins]  # rows whose sine is at most the point's
    below += sin_el >= sines[np.minimum(below, image.rows - 1)]
    upper = np.minimum(below, image.rows - 1)  # the rows above and below the point (one row
    lower = np.maximum(below - 1, 0)           # twice beyond the outer rows)
    position = np.arctan2(y, x) * f32(image.columns / (2 * np.pi))
    width = image.columns + 2 * _pad(image.columns)
    ranges = image.padded_m
    beams, cells, inverse = [], [], []  # the four beams; per row: 1 / R in azimuth
    for row in (lower, upper):
        offset = position - image.phase[row]
        first = np.floor(offset)
        share = offset - first
        cell = row * width + first.astype(np.int64) + _pad(image.columns)
        pair = (ranges.take(cell), ranges.take(cell + 1))
        inverse.append((1 - share) / pair[0] + share / pair[1])
        beams += pair
        cells += (cell, cell + 1)
    nearest = np.minimum(np.minimum(beams[0], beams[1]), np.minimum(beams[2], beams[3]))
    farthest = np.maximum(np.maximum(beams[0], beams[1]), np.maximum(beams[2], beams[3]))
    gaps = [np.abs(beam - t) for beam in beams]
    closest = np.minimum(np.minimum(gaps[0], gaps[1]), np.minimum(gaps[2], gaps[3]))
    s_lower, s_upper = sines[lower], sines[upper]
    weight = np.clip((sin_el - s_lower) / np.where(upper > lower, s_upper - s_lower, f32(np.inf)),
                     0, 1)
    surface = (1 - weight) * inverse[0] + weight * inverse[1]  # 1 / its range at the point
    off_surface = np.where(farthest <= f32(1 + smooth_ratio) * nearest,
                           np.abs(t * surface - 1) * t, f32(np.inf))  # m; inf: no one surface
    miss = np.minimum(closest, off_surface)
    supported = seen & (miss <= support_m)
    code = np.where(seen, MIXED, UNSEEN).astype(np.uint8)
    bracketed = seen & (upper > lower)  # beyond the outer rows only the support counts
    code[bracketed & (nearest >= t + f32(through_m))] = THROUGH
    code[bracketed & (farthest <= t - f32(support_m))] = OCCLUDED
    code[supported] = SUPPORTED
    if tight_m is not None:
        code[supported & (miss <= tight_m)] |= TIGHT
    if image.padded_removed is not None:
        held = np.flatnonzero(supported)
        best = closest[held]
        cell = cells[3][held]
        for k in (2, 1, 0):  # the closest beam's cell (the first of equals)
            cell = np.where(gaps[k][held] == best, cells[k][held], cell)
        code[held[image.padded_removed[cell]]] |= REMOVED
    return code


def _linked_pairs(image: RangeImage, points: np.ndarray, ranges_m: np.ndarray, *,
                  link_m: float, link_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) positions within ``points`` (indices of the image's own scan) of the pairs that
    are neighbours in the range image (the next column, the next row, or diagonally) with
    ranges within link_m + link_ratio x range of each other."""
    at = np.full(image.rows * image.columns, -1, dtype=np.int64)  # cell -> position in points
    cell = image.cell_of[points]
    at[cell] = np.arange(len(points))
    row, column = cell // image.columns, cell % image.columns
    source, target = [], []
    for d_row, d_column in ((0, 1), (1, -1), (1, 0), (1, 1)):
        other_row = row + d_row
        ok = other_row < image.rows
        other = at[np.where(ok, other_row * image.columns + (column + d_column) % image.columns,
                            0)]
        ok &= other >= 0
        here, there = np.flatnonzero(ok), other[ok]
        r_here, r_there = ranges_m[points[here]], ranges_m[points[there]]
        close = np.abs(r_here - r_there) <= link_m + link_ratio * np.minimum(r_here, r_there)
        source.append(here[close])
        target.append(there[close])
    return np.concatenate(source), np.concatenate(target)


def image_groups(image: RangeImage, members: np.ndarray, ranges_m: np.ndarray, *,
                 link_m: float, link_ratio: float) -> np.ndarray:
    """A group label per point of the image's own scan (-1 for non-members): members that are
    neighbours in the range image (the next column, the next row, or diagonally) with ranges
    within link_m + link_ratio x range of each other share a label. Neighbouring beams, not a
    distance in space: the rows of a sparse sensor lie half a metre apart on a car 20 m away."""
    return _groups(image, members, ranges_m, link_m=link_m, link_ratio=link_ratio)[0]


def image_groups_roughness(image: RangeImage, members: np.ndarray, ranges_m: np.ndarray, *,
                           link_m: float, link_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """(:func:`image_groups`, the roughness of each group from the same links): per group, the
    median over its linked neighbour pairs of |r_i - r_j| / min(r_i, r_j); inf for a group
    without a pair. A surface's neighbouring returns differ by its slope and the range noise
    (a person at 7 m: about 0.6 %), an aerosol's by wherever each echo crossed the threshold
    (4 %)."""
    label, points, source, target = _groups(image, members, ranges_m, link_m=link_m,
                                            link_ratio=link_ratio)
    roughness = np.full(int(label.max()) + 1 if len(points) else 0, np.inf)
    if not len(source):
        return label, roughness
    group = label[points[source]]  # a link joins two points of one group
    r_source, r_target = ranges_m[points[source]], ranges_m[points[target]]
    relative = np.abs(r_source - r_target) / np.maximum(np.minimum(r_source, r_target), 1e-6)
    order = np.lexsort((relative, group))
    group, relative = group[order], relative[order]
    present, start, count = np.unique(group, return_index=True, return_counts=True)
    low, high = start + (count - 1) // 2, start + count // 2  # the median of a sorted run
    roughness[present] = (relative[low] + relative[high]) / 2
    return label, roughness


def _groups(image: RangeImage, members: np.ndarray, ranges_m: np.ndarray, *, link_m: float,
            link_ratio: float) -> tuple[np.ndarray, ...]:
    """(label, the members' indices, the links' source and target positions within them)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    label = np.full(len(members), -1, dtype=np.int64)
    points = np.flatnonzero(members & (image.cell_of >= 0))
    if not len(points):
        empty = np.zeros(0, dtype=np.int64)
        return label, points, empty, empty
    source, target = _linked_pairs(image, points, ranges_m, link_m=link_m,
                                   link_ratio=link_ratio)
    graph = coo_matrix((np.ones(len(source), dtype=np.int8), (source, target)),
                       shape=(len(points), len(points)))
    label[points] = connected_components(graph, directed=False)[1]
    return label, points, source, target


def image_grow(image: RangeImage, seeds: np.ndarray, allowed: np.ndarray,
               ranges_m: np.ndarray, *, link_m: float, link_ratio: float,
               steps: int) -> np.ndarray:
    """``seeds`` (N,) bool grown ``steps`` times onto ``allowed`` points linked to them as in
    :func:`image_groups`."""
    grown = seeds.copy()
    points = np.flatnonzero((seeds | allowed) & (image.cell_of >= 0))
    if not len(points) or not seeds.any():
        return grown
    source, target = _linked_pairs(image, points, ranges_m, link_m=link_m,
                                   link_ratio=link_ratio)
    for _ in range(steps):
        inside = grown[points]
        reach = np.zeros(len(points), dtype=bool)
        reach[target[inside[source]]] = True
        reach[source[inside[target]]] = True
        grown[points[reach]] = True
    return grown
