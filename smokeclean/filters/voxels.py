"""Sparse voxels: int64 keys of occupied voxels, a hashed index over them, and the connected
groups they form. Shared by free-space carving (:mod:`smokeclean.maps.carve`) and the moving
bodies of temporal evidence (:mod:`smokeclean.temporal.bodies`).
"""

from __future__ import annotations

import numpy as np

from smokeclean.errors import InputError

# Voxel keys pack three 21-bit indices into an int64.
BITS = 21
_OFFSET = 1 << (BITS - 1)
# A 64-bit odd multiplier for the key hash of the voxel index (Fibonacci hashing).
_HASH_MULTIPLIER = np.int64(-7046029254386353131)


def voxel_keys(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """int64 key of the voxel ``floor(xyz / voxel_m)`` of each (N, 3) point: the three indices
    offset by 2^20 and packed 21 bits each (about +-200 km at 0.2 m). The packing is linear, so
    ``key + (dx << 42) + (dy << 21) + dz`` is the key of the voxel (dx, dy, dz) away."""
    index = np.floor(xyz / voxel_m).astype(np.int64) + _OFFSET
    if index.size and (index.min() < 0 or index.max() >= 1 << BITS):
        raise InputError(f"points lie farther than {_OFFSET * voxel_m / 1000:.0f} km from the "
                         "origin; shift the map and scans closer to it")
    return (index[:, 0] << (2 * BITS)) + (index[:, 1] << BITS) + index[:, 2]


def neighbour_offsets(distance_voxels: int) -> np.ndarray:
    """Key offsets of the (2d + 1)^3 voxels within Chebyshev distance d."""
    d = np.arange(-distance_voxels, distance_voxels + 1, dtype=np.int64)
    dx, dy, dz = np.meshgrid(d, d, d, indexing="ij")
    return ((dx << (2 * BITS)) + (dy << BITS) + dz).ravel()


def expand(sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(owner, local) of ``sizes.sum()`` items: item j of owner i is (i, j)."""
    owner = np.repeat(np.arange(len(sizes)), sizes)
    return owner, np.arange(len(owner)) - np.repeat(np.cumsum(sizes) - sizes, sizes)


class VoxelIndex:
    """The occupied voxels of a point set as sorted keys; each point's voxel, and the points of
    each voxel (``order[starts[v]:starts[v] + sizes[v]]``). A table of flags indexed by a hash
    of the key rejects most keys of empty voxels before the binary search."""

    def __init__(self, xyz: np.ndarray, voxel_m: float):
        self.keys, self.of_point, self.sizes = np.unique(
            voxel_keys(xyz, voxel_m), return_inverse=True, return_counts=True)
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
        """Index of each key among the occupied voxels, -1 where none is."""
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
        owner, local = expand(self.sizes[voxel])
        return owner, self.order[self.starts[voxel][owner] + local]

    def components(self) -> np.ndarray:
        """A group label per voxel: voxels that touch (26-neighbourhood) share a label, numbered
        0, 1, ... in the order of their first voxel."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        here = np.arange(len(self.keys))
        source, target = [here], [here]
        for offset in neighbour_offsets(1):
            if offset <= 0:  # each pair once; the graph is undirected
                continue
            index = self.lookup(self.keys + offset)
            found = index >= 0
            source.append(here[found])
            target.append(index[found])
        source, target = np.concatenate(source), np.concatenate(target)
        graph = coo_matrix((np.ones(len(source), dtype=np.int8), (source, target)),
                           shape=(len(here), len(here)))
        return connected_components(graph, directed=False)[1]
