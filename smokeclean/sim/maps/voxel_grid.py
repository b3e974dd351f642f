"""PCL's ``VoxelGrid`` with downsample-all-data on, as the SLAM systems' map savers run it.

Voxel of a point (``pcl::VoxelGrid::applyFilter``, in float32 as PCL computes it):

    ijk = floor(p / leaf) - floor(min_p / leaf),   idx = i + j * d_x + k * d_x * d_y,
    d = floor(max_p / leaf) - floor(min_p / leaf) + 1   (p / leaf computed as p * (1 / leaf)),

so the voxel boundaries are multiples of the leaf and the cloud's minimum bound only numbers
the voxels: the output holds one point per occupied voxel, in ascending ``idx``. Each output
point is the centroid of its voxel's points and every other field is their mean
(``pcl::CentroidPoint``): integer intensities become fractions k / n. Non-finite points are
dropped. When n_x n_y n_z, n = trunc((max_p - min_p) / leaf) + 1, exceeds the int32 range,
PCL warns "Leaf size is too small for the input dataset. Integer indices would overflow." and
returns the input unchanged; so does :func:`voxel_grid` (``overflow`` True).

Pure numpy: arrays in, arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INT32_MAX = np.iinfo(np.int32).max


@dataclass(frozen=True)
class Voxels:
    """Which output point each input point went into (``inverse``, -1 for a dropped non-finite
    point), how many output points there are, and whether PCL's index overflow left the input
    as it was."""

    inverse: np.ndarray
    count: int
    overflow: bool = False


def voxel_index(positions: np.ndarray, leaf_m: float) -> Voxels:
    """The voxel of every point of ``positions`` ((N, 3), cast to float32) at cube edge
    ``leaf_m``, numbered in PCL's output order; see the module docstring."""
    xyz = np.asarray(positions, dtype=np.float32)
    n = len(xyz)
    finite = np.isfinite(xyz).all(axis=1)
    if not finite.any():
        return Voxels(np.full(n, -1, np.int64), 0)
    inverse_leaf = np.float32(1.0) / np.float32(leaf_m)
    low_m, high_m = xyz[finite].min(axis=0), xyz[finite].max(axis=0)
    extent = ((high_m - low_m) * inverse_leaf).astype(np.int64) + 1
    if int(extent[0]) * int(extent[1]) * int(extent[2]) > INT32_MAX:
        inverse = np.full(n, -1, np.int64)
        inverse[finite] = np.arange(int(finite.sum()))
        return Voxels(inverse, int(finite.sum()), overflow=True)
    cell = np.floor(xyz[finite] * inverse_leaf).astype(np.int64)
    low = np.floor(low_m * inverse_leaf).astype(np.int64)
    size = np.floor(high_m * inverse_leaf).astype(np.int64) - low + 1
    cell -= low
    linear = cell[:, 0] + cell[:, 1] * size[0] + cell[:, 2] * (size[0] * size[1])
    occupied, voxel = np.unique(linear, return_inverse=True)
    inverse = np.full(n, -1, np.int64)
    inverse[finite] = voxel.reshape(-1)
    return Voxels(inverse, len(occupied))


def voxel_means(voxels: Voxels, values: np.ndarray) -> np.ndarray:
    """The mean of ``values`` ((N,) or (N, k)) over each voxel's points, float32 (summed in
    float64, so within float32 rounding of PCL's float32 sums)."""
    values = np.asarray(values, dtype=np.float64)
    keep = voxels.inverse >= 0
    index = voxels.inverse[keep]
    counts = np.bincount(index, minlength=voxels.count).astype(np.float64)
    flat = values[keep].reshape(len(index), int(np.prod(values.shape[1:])))
    sums = np.stack([np.bincount(index, flat[:, j], minlength=voxels.count)
                     for j in range(flat.shape[1])], axis=1)
    means = sums / counts[:, None]
    return means.reshape((voxels.count,) + values.shape[1:]).astype(np.float32)


def voxel_grid(positions: np.ndarray, values: dict[str, np.ndarray], leaf_m: float
               ) -> tuple[np.ndarray, dict[str, np.ndarray], Voxels]:
    """(centroids (M, 3) float32, {name: voxel mean} float32, the :class:`Voxels`) of PCL's
    ``VoxelGrid`` at ``leaf_m`` with downsample-all-data on; with ``overflow`` the points are
    returned as they were (float32), as PCL does."""
    voxels = voxel_index(positions, leaf_m)
    if voxels.overflow:
        keep = voxels.inverse >= 0
        return (np.asarray(positions, np.float32)[keep],
                {name: np.asarray(v, np.float32)[keep] for name, v in values.items()}, voxels)
    return (voxel_means(voxels, positions),
            {name: voxel_means(voxels, v) for name, v in values.items()}, voxels)
