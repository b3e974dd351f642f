"""Free-space carving: a map point that beams of other scans passed *through* is transient.

Aerosol drifts and is drawn anew every frame; rock is not. When another scan sees something
behind a map point along the same line of sight, the point was not there then, as DUFOMap,
Removert and ERASOR decide for moving objects.

Counting works on a hash of voxel keys (edge ``voxel_m``, int64 keys sorted once), not a dense
grid. For every scan:

* the scan hits a point when one of its beams ends in the point's voxel;
* the scan passes through a point when one of its beams does, in the beam's free part (from the
  origin to ``end_margin_m`` short of the endpoint, and no farther than ``max_range_m``):

  - where the map around the point is flat, the beam must cross the point's plane within
    ``pass_radius_m`` of the point and end at least ``surface_margin_m`` beyond the plane. A
    beam that grazes a floor, a wall or the top of a crate and ends on it, or just beyond its
    edge, does not cross it there. Flat: the map points in the 3 x 3 x 3 voxels around the
    point, or else those of its own voxel (a floor next to dust), have a smallest covariance
    eigenvalue at most ``FLAT_EIGEN_RATIO`` times the middle one; the plane's normal is the
    smallest principal axis;
  - elsewhere (aerosol, thin or rough things) the beam must pass within ``pass_radius_m`` of
    the point;
  - and the point's voxel must not be within ``dilation_voxels`` (Chebyshev distance) of a
    voxel the scan hits: a scan does not carve next to what it sees itself (its own returns,
    the sides of a thin object, a rough wall between its beams).

  Candidate voxels come from sampling each beam every ``voxel_m``; a point is only tested
  against the beams whose samples fall in its voxel, once per beam (the samples of a beam in one
  voxel are consecutive, a voxel being convex). A voxel the beam only clips is missed, which
  can only lower ``free``.

``free`` and ``hits`` count scans, not beams: a near wall is hit by hundreds of beams of every
scan and a far one by a few, so beam counts would compare near with far; one scan is one
observation. A point is transient when ``free >= min_free`` and
``free >= min_ratio * (free + hits)`` (:func:`transient_mask`). A point no scan passed through
(behind a wall, never in view again) is kept.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import ConfigError, InputError
from smokeclean.stages import CARVE, Partition
from smokeclean.stages.carve import (
    DILATION_VOXELS,
    END_MARGIN_M,
    MAX_RANGE_M,
    PASS_RADIUS_M,
    SURFACE_MARGIN_M,
    VOXEL_M,
    CarveConfig,
    transient_mask,
)

# A neighbourhood is flat when its smallest covariance eigenvalue is at most this times the
# middle one.
FLAT_EIGEN_RATIO = 0.2
# Ray samples (and beam-point pairs) per block, about 100 bytes each; small blocks also let a
# point that a beam of the scan passed through skip the tests of the scan's later blocks.
CHUNK_SAMPLES = 1 << 17
# Voxel keys pack three 21-bit indices into an int64.
_BITS = 21
_OFFSET = 1 << (_BITS - 1)
# A 64-bit odd multiplier for the key hash of the voxel filter (Fibonacci hashing).
_HASH_MULTIPLIER = np.int64(-7046029254386353131)
_MOMENT_PAIRS = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _check_chunk_samples(value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"carve chunk_samples must be an integer >= 1, got {value!r}")


def voxel_keys(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """int64 key of the voxel ``floor(xyz / voxel_m)`` of each (N, 3) point: the three indices
    offset by 2^20 and packed 21 bits each (about +-200 km at 0.2 m). The packing is linear, so
    ``key + (dx << 42) + (dy << 21) + dz`` is the key of the voxel (dx, dy, dz) away."""
    index = np.floor(xyz / voxel_m).astype(np.int64) + _OFFSET
    if index.size and (index.min() < 0 or index.max() >= 1 << _BITS):
        raise InputError(f"points lie farther than {_OFFSET * voxel_m / 1000:.0f} km from the "
                         "origin; shift the map and scans closer to it")
    return (index[:, 0] << (2 * _BITS)) + (index[:, 1] << _BITS) + index[:, 2]


def _neighbour_offsets(distance_voxels: int) -> np.ndarray:
    """Key offsets of the (2d + 1)^3 voxels within Chebyshev distance d."""
    d = np.arange(-distance_voxels, distance_voxels + 1, dtype=np.int64)
    dx, dy, dz = np.meshgrid(d, d, d, indexing="ij")
    return ((dx << (2 * _BITS)) + (dy << _BITS) + dz).ravel()


def _expand(sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(owner, local) of ``sizes.sum()`` items: item j of owner i is (i, j)."""
    owner = np.repeat(np.arange(len(sizes)), sizes)
    return owner, np.arange(len(owner)) - np.repeat(np.cumsum(sizes) - sizes, sizes)


def _blocks(sizes: np.ndarray, limit: int) -> list[np.ndarray]:
    """Consecutive index runs whose ``sizes`` add up to at most about ``limit`` (an item larger
    than ``limit`` alone in its run)."""
    block = (np.cumsum(sizes) - sizes) // limit
    return np.split(np.arange(len(sizes)), np.flatnonzero(np.diff(block)) + 1)


class _MapVoxels:
    """The map's occupied voxels as sorted keys; each point's voxel, and the points of each
    voxel (``order[starts[v]:starts[v] + sizes[v]]``). A table of flags indexed by a hash of the
    key rejects most keys of empty voxels before the binary search."""

    def __init__(self, map_xyz: np.ndarray, voxel_m: float):
        self.keys, self.of_point, self.sizes = np.unique(
            voxel_keys(map_xyz, voxel_m), return_inverse=True, return_counts=True)
        self.order = np.argsort(self.of_point, kind="stable")
        self.starts = np.cumsum(self.sizes) - self.sizes
        self._hash_bits = int(np.clip(np.ceil(np.log2(8 * len(self.keys) + 1)), 16, 26))
        self._table = np.zeros(1 << self._hash_bits, dtype=bool)
        self._table[self._hash(self.keys)] = True

    def __len__(self) -> int:
        return len(self.keys)

    def _hash(self, keys: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore"):
            return (keys * _HASH_MULTIPLIER) >> (64 - self._hash_bits) \
                & ((1 << self._hash_bits) - 1)

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        """Index of each key among the map's voxels, -1 where the map has none."""
        out = np.full(len(keys), -1, dtype=np.int64)
        maybe = np.flatnonzero(self._table[self._hash(keys)])
        if len(maybe):
            index = np.minimum(np.searchsorted(self.keys, keys[maybe]), len(self.keys) - 1)
            found = self.keys[index] == keys[maybe]
            out[maybe[found]] = index[found]
        return out

    def points_of(self, voxel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(owner, point): for every point of every listed voxel, the position of its voxel in
        ``voxel`` and the point's index."""
        owner, local = _expand(self.sizes[voxel])
        return owner, self.order[self.starts[voxel][owner] + local]


def _surface_normals(map_xyz: np.ndarray, voxels: _MapVoxels) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) normal of each voxel's local surface and (K,) whether it is flat: from the map
    points in the 3 x 3 x 3 voxels around it, else (aerosol or an object next to a floor) from
    those of the voxel alone (see :func:`_principal_plane`)."""
    p = map_xyz - (map_xyz.mean(axis=0) if len(map_xyz) else 0.0)
    moments = np.column_stack([np.ones(len(p)), p] + [p[:, a] * p[:, b] for a, b in _MOMENT_PAIRS])
    own = np.column_stack([np.bincount(voxels.of_point, column, len(voxels))
                           for column in moments.T])
    sums = np.zeros_like(own)
    for offset in _neighbour_offsets(1):
        index = voxels.lookup(voxels.keys + offset)
        found = index >= 0
        sums[found] += own[index[found]]
    normal, flat = _principal_plane(sums)
    rough = np.flatnonzero(~flat)
    own_normal, own_flat = _principal_plane(own[rough])
    normal[rough[own_flat]] = own_normal[own_flat]
    flat[rough[own_flat]] = True
    return normal, flat


def _principal_plane(sums: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normal (smallest principal axis) and flatness of point sets given by their moment sums
    (count, x, y, z, xx, xy, xz, yy, yz, zz), one set a row. Flat: at least 3 points, not on a
    line, smallest covariance eigenvalue at most FLAT_EIGEN_RATIO times the middle one."""
    n = np.maximum(sums[:, :1], 1)
    mean, second = sums[:, 1:4] / n, sums[:, 4:] / n
    cov = np.empty((len(sums), 3, 3))
    for j, (a, b) in enumerate(_MOMENT_PAIRS):
        cov[:, a, b] = cov[:, b, a] = second[:, j] - mean[:, a] * mean[:, b]
    values, vectors = np.linalg.eigh(cov)
    flat = (sums[:, 0] >= 3) & (values[:, 0] <= FLAT_EIGEN_RATIO * values[:, 1]) \
        & (values[:, 1] > 1e-6 * values[:, 2])
    return vectors[:, :, 0], flat


def _check_scan(origin, endpoints) -> tuple[np.ndarray, np.ndarray]:
    origin = np.asarray(origin, dtype=np.float64)
    endpoints = np.asarray(endpoints, dtype=np.float64)
    if origin.shape != (3,) or not np.isfinite(origin).all():
        raise InputError(f"a scan origin must be 3 finite numbers, got shape {origin.shape}")
    if endpoints.ndim != 2 or endpoints.shape[1] != 3:
        raise InputError(f"scan endpoints must be an (M, 3) array, got shape {endpoints.shape}")
    return origin, endpoints


def _sample_keys(origin: np.ndarray, directions: np.ndarray, samples: np.ndarray,
                 voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(beam, key) of ``samples[i]`` samples of each beam i, every ``voxel_m`` from the
    origin. Sample positions are float32 voxel units relative to the origin's voxel, added to
    its key (the packing is linear)."""
    origin_voxels = origin / voxel_m
    base = np.floor(origin_voxels)
    origin_key = voxel_keys((base + 0.5)[None] * voxel_m, voxel_m)[0]
    beam, step = _expand(samples)
    position = np.repeat(directions.astype(np.float32), samples, axis=0)
    position *= step.astype(np.float32)[:, None]
    position += (origin_voxels - base).astype(np.float32)
    index = np.floor(position).astype(np.int64)
    return beam, (index[:, 0] << (2 * _BITS)) + (index[:, 1] << _BITS) + index[:, 2] + origin_key


def _passed_voxels(origin: np.ndarray, directions: np.ndarray, samples: np.ndarray,
                   voxels: _MapVoxels, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(map voxel, beam) index pairs: the map voxels the beams' samples fall in, once per beam
    and voxel."""
    beam, keys = _sample_keys(origin, directions, samples, voxel_m)
    first = np.ones(len(keys), dtype=bool)
    first[1:] = (keys[1:] != keys[:-1]) | (beam[1:] != beam[:-1])
    index = voxels.lookup(keys[first])
    found = index >= 0
    return index[found], beam[first][found]


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


class _Counter:
    """Counts of one map: the voxels, their surfaces and the per-scan tests."""

    def __init__(self, points: np.ndarray, voxel_m: float, end_margin_m: float,
                 max_range_m: float, pass_radius_m: float, surface_margin_m: float,
                 dilation_voxels: int, chunk_samples: int):
        self.points, self.voxel_m, self.chunk_samples = points, voxel_m, chunk_samples
        self.end_margin_m, self.max_range_m = end_margin_m, max_range_m
        self.pass_radius_m, self.surface_margin_m = pass_radius_m, surface_margin_m
        self.voxels = _MapVoxels(points, voxel_m)
        self.normals, self.flat = _surface_normals(points, self.voxels)
        self.offsets = _neighbour_offsets(dilation_voxels)
        self.free = np.zeros(len(points), dtype=np.int64)
        self.hits = np.zeros(len(self.voxels), dtype=np.int64)

    def add_scan(self, origin: np.ndarray, endpoints: np.ndarray) -> None:
        rays = endpoints[np.isfinite(endpoints).all(axis=1)] - origin
        length_m = np.linalg.norm(rays, axis=1)
        rays, length_m = rays[length_m > 0], length_m[length_m > 0]
        if not len(self.voxels) or not len(rays):
            return
        end_keys = np.unique(voxel_keys(origin + rays, self.voxel_m))
        end_index = self.voxels.lookup(end_keys)
        self.hits[end_index[end_index >= 0]] += 1
        near_hit = self.voxels.lookup((end_keys[:, None] + self.offsets).ravel())
        protected = np.zeros(len(self.voxels), dtype=bool)
        protected[near_hit[near_hit >= 0]] = True
        free_m = np.minimum(length_m - self.end_margin_m, self.max_range_m)
        traced = free_m >= 0
        rays, free_m = rays[traced], free_m[traced]
        directions = rays / length_m[traced, None]
        samples = np.floor(free_m / self.voxel_m).astype(np.int64) + 1
        passed = np.zeros(len(self.points), dtype=bool)
        for block in _blocks(samples, self.chunk_samples):
            voxel, beam = _passed_voxels(origin, directions[block], samples[block],
                                         self.voxels, self.voxel_m)
            open_ = ~protected[voxel]
            voxel, beam = voxel[open_], block[beam[open_]]
            for pairs in _blocks(self.voxels.sizes[voxel], self.chunk_samples):
                owner, point = self.voxels.points_of(voxel[pairs])
                todo = ~passed[point]
                passed[self._passing(point[todo], voxel[pairs][owner[todo]],
                                     beam[pairs][owner[todo]], origin, rays, directions,
                                     free_m)] = True
        self.free[passed] += 1

    def _passing(self, point: np.ndarray, voxel: np.ndarray, beam: np.ndarray,
                 origin: np.ndarray, rays: np.ndarray, directions: np.ndarray,
                 free_m: np.ndarray) -> np.ndarray:
        """The points of the (point, its voxel, beam) triples whose beam passes through them
        (the tests of the module docstring)."""
        radius2 = self.pass_radius_m ** 2
        relative = self.points[point] - origin
        along_m = _dot(relative, directions[beam])
        near = (along_m >= 0) & (along_m <= free_m[beam]) \
            & (_dot(relative, relative) - along_m ** 2 <= radius2)
        point, voxel, beam, relative = point[near], voxel[near], beam[near], relative[near]
        flat = np.flatnonzero(self.flat[voxel])
        normal, direction, to_point = self.normals[voxel[flat]], directions[beam[flat]], \
            relative[flat]
        with np.errstate(divide="ignore", invalid="ignore"):
            cross_m = _dot(normal, to_point) / _dot(normal, direction)  # along the beam
        miss = to_point - direction * cross_m[:, None]  # from the crossing to the point
        end_side_m = _dot(normal, rays[beam[flat]] - to_point)
        keep = np.ones(len(point), dtype=bool)
        keep[flat] = (cross_m >= 0) & (cross_m <= free_m[beam[flat]]) \
            & (_dot(miss, miss) <= radius2) & (np.abs(end_side_m) >= self.surface_margin_m)
        return point[keep]


def free_space_counts(map_xyz: np.ndarray, scans: Iterable[tuple[np.ndarray, np.ndarray]], *,
                      voxel_m: float = VOXEL_M, end_margin_m: float = END_MARGIN_M,
                      max_range_m: float | None = MAX_RANGE_M,
                      pass_radius_m: float = PASS_RADIUS_M,
                      surface_margin_m: float = SURFACE_MARGIN_M,
                      dilation_voxels: int = DILATION_VOXELS,
                      chunk_samples: int = CHUNK_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """Scans that passed through and scans that hit each map point (see the module docstring).

    Parameters
    ----------
    map_xyz : (N, 3) map points, world frame, metres.
    scans : iterable of (origin (3,), endpoints (M, 3)) in the world frame, one per scan; read
        once, one at a time. Non-finite endpoints and endpoints at the origin (no-returns) are
        left out.
    voxel_m : voxel edge, metres.
    end_margin_m : a beam's free part ends this far short of its endpoint, metres.
    max_range_m : the free part ends at most this far from the origin, metres (None: no
        limit); hits count at any range.
    pass_radius_m : a beam passes through a point when it passes within this distance, metres.
    surface_margin_m : where the map around a point is flat, the beam must end at least this
        far beyond its plane, metres.
    dilation_voxels : a scan passes through no voxel within this Chebyshev distance (voxels) of
        a voxel it hits.
    chunk_samples : ray samples per block; bounds memory (about 100 bytes a sample), not the
        result.

    Returns
    -------
    free, hits : (N,) int64. Non-finite map points get 0 and 0.

    The options are checked as :class:`CarveConfig` declares them (ConfigError).
    """
    CarveConfig(voxel_m=voxel_m, end_margin_m=end_margin_m, max_range_m=max_range_m,
                pass_radius_m=pass_radius_m, surface_margin_m=surface_margin_m,
                dilation_voxels=dilation_voxels)
    _check_chunk_samples(chunk_samples)
    max_range_m = np.inf if max_range_m is None else max_range_m
    map_xyz = np.asarray(map_xyz, dtype=np.float64)
    if map_xyz.ndim != 2 or map_xyz.shape[1] != 3:
        raise InputError(f"map points must be an (N, 3) array, got shape {map_xyz.shape}")
    finite = np.flatnonzero(np.isfinite(map_xyz).all(axis=1))
    counter = _Counter(map_xyz[finite], voxel_m, end_margin_m, max_range_m, pass_radius_m,
                       surface_margin_m, dilation_voxels, chunk_samples)
    for origin, endpoints in scans:
        counter.add_scan(*_check_scan(origin, endpoints))
    free = np.zeros(len(map_xyz), dtype=np.int64)
    hits = np.zeros(len(map_xyz), dtype=np.int64)
    free[finite] = counter.free
    hits[finite] = counter.hits[counter.voxels.of_point]
    return free, hits


def world_scans(scans: Sequence[Cloud], poses: np.ndarray
                ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(origin, endpoints) per scan in the world frame, ``world = R p + t`` of each pose,
    transformed one scan at a time as they are read; the poses are checked at once."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape != (len(scans), 4, 4):
        raise InputError(f"{len(scans)} scans need poses of shape ({len(scans)}, 4, 4), got "
                         f"{poses.shape}")
    bad = np.flatnonzero(~np.isfinite(poses).all(axis=(1, 2)))
    if len(bad):
        raise InputError(f"pose {bad[0]} (of {len(poses)}) holds NaN or infinite values")
    from smokeclean.maps.accumulate import to_world

    return ((pose[:3, 3], to_world(scan, pose)) for scan, pose in zip(scans, poses))


@dataclass
class CarveResult(Partition):
    """A map and which of its points carving found transient (stage code CARVE): the scans'
    counts per point, how many scans, the options and the time taken."""

    cloud: Cloud
    stage: np.ndarray
    free: np.ndarray
    hits: np.ndarray
    scans: int
    settings: CarveConfig
    milliseconds: float
    warnings: list[str]


def carve_map(map_cloud: Cloud, scans: Sequence[Cloud], poses: np.ndarray,
              settings: CarveConfig | None = None) -> CarveResult:
    """Carve ``map_cloud`` (world frame) with the returns of the sensor-frame ``scans`` (any
    sequence, e.g. one that reads each scan when asked: one scan is in memory at a time) and
    their sensor-to-world ``poses`` (S, 4, 4), checked before any scan is read."""
    settings = CarveConfig() if settings is None else settings
    started = time.perf_counter()
    world = world_scans(scans, poses)
    free, hits = free_space_counts(
        map_cloud.positions, world, voxel_m=settings.voxel_m,
        end_margin_m=settings.end_margin_m, max_range_m=settings.max_range_m,
        pass_radius_m=settings.pass_radius_m, surface_margin_m=settings.surface_margin_m,
        dilation_voxels=settings.dilation_voxels)
    transient = transient_mask(free, hits, min_free=settings.min_free,
                               min_ratio=settings.min_ratio)
    stage = np.where(transient, CARVE, 0).astype(np.uint8)
    warnings = [] if transient.any() else [
        f"carve: removed nothing: {int((free > 0).sum())} of {len(free)} map points were passed "
        f"through by a scan, none by {settings.min_free} or more (carve.min_free) making "
        f"{settings.min_ratio:g} of their observations (carve.min_ratio)"]
    return CarveResult(map_cloud, stage, free, hits, len(scans), settings,
                       (time.perf_counter() - started) * 1000, warnings)
