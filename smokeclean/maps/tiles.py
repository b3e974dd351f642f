"""Square tiles in the XY plane, each with a halo, so a map is cleaned a tile at a time.

Every point belongs to the core of exactly one tile: the cell ``floor((x - x0) / size)``,
``floor((y - y0) / size)``. A tile's halo holds the points of neighbouring cells within
``halo_m`` of its core (in x and y). A test that looks no farther than ``halo_m`` from a point
(a radius search, k nearest within a bound) therefore sees in the tile exactly what it would
see in the whole map, and the tiled result equals the untiled one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.errors import ConfigError


@dataclass(frozen=True)
class Tile:
    """``core``: indices (into the map; int32 below 2**31 points) of the points the tile
    decides; ``points``: core and halo together, core first (so ``points[:len(core)] ==
    core``)."""

    cell: tuple[int, int]
    core: np.ndarray
    points: np.ndarray


def make_tiles(x: np.ndarray, y: np.ndarray, size_m: float, halo_m: float) -> list[Tile]:
    """The tiles of the points (``x``, ``y``: (N,) coordinates, any float dtype); non-finite
    points go to no tile (the caller keeps them, as the pipeline keeps no-returns). Cells are
    sorted by one int64 key per point, without an (N, 2) float64 copy of the coordinates."""
    if not size_m > 0 or not halo_m >= 0:
        raise ConfigError(f"tile size must be > 0 and halo >= 0; got {size_m}, {halo_m}")
    if halo_m > size_m:
        raise ConfigError(f"the halo ({halo_m:g} m) is wider than a tile ({size_m:g} m); use "
                          "--tile-size of at least the halo")
    finite = np.isfinite(x) & np.isfinite(y)
    if not finite.any():
        return []
    x0, y0 = float(x[finite].min()), float(y[finite].min())
    index_type = np.int32 if len(x) < 2**31 else np.int64
    key = _cell(x, x0, size_m)
    cell_j = _cell(y, y0, size_m)
    columns = int(np.max(cell_j, where=finite, initial=0)) + 1
    key *= columns
    key += cell_j
    del cell_j
    if finite.all():
        del finite
        order = np.argsort(key, kind="stable").astype(index_type)  # cell by cell in (i, j)
    else:                                                            # order, map order within
        kept = np.flatnonzero(finite).astype(index_type)
        del finite
        order = kept[np.argsort(key[kept], kind="stable")]
        del kept
    key = key[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    ends = np.r_[starts[1:], len(key)]
    by_cell = {divmod(int(key[s]), columns): order[s:e] for s, e in zip(starts, ends)}
    del key
    border = {cell: _border(x, y, points, x0 + cell[0] * size_m, y0 + cell[1] * size_m,
                            size_m, halo_m) for cell, points in by_cell.items()}
    tiles = []
    for (i, j), core in by_cell.items():
        # float64 bounds (strong scalars), so float32 coordinates compare in float64
        x_lo, y_lo = np.float64(x0 + i * size_m - halo_m), np.float64(y0 + j * size_m - halo_m)
        x_hi, y_hi = x_lo + size_m + 2 * halo_m, y_lo + size_m + 2 * halo_m
        halo = []
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                neighbour = border.get((i + di, j + dj))
                if neighbour is None or (di == 0 and dj == 0):
                    continue
                px, py = x[neighbour], y[neighbour]
                halo.append(neighbour[(px >= x_lo) & (px < x_hi) & (py >= y_lo) & (py < y_hi)])
        points = np.concatenate([core, *halo]) if halo else core
        tiles.append(Tile((i, j), core, points))
    return tiles


def _border(x: np.ndarray, y: np.ndarray, points: np.ndarray, x_lo: float, y_lo: float,
            size_m: float, halo_m: float) -> np.ndarray:
    """The points of a cell (map order kept) that can lie in a neighbouring tile's halo: within
    ``halo_m`` of one of the cell's edges, with a margin far wider than the rounding of the
    edges, so the exact test of each tile's box sees every point it would see in the cell."""
    margin = halo_m + 1e-6 * (1.0 + abs(x_lo) + abs(y_lo) + size_m)
    px, py = x[points], y[points]
    near = (px < x_lo + margin) | (px >= x_lo + size_m - margin)
    near |= (py < y_lo + margin) | (py >= y_lo + size_m - margin)
    return points[near]


def _cell(values: np.ndarray, origin: float, size_m: float) -> np.ndarray:
    """floor((v - origin) / size) as int64, computed in float64 (non-finite values give
    meaningless cells, which the caller leaves out)."""
    scaled = values.astype(np.float64)
    scaled -= origin
    scaled /= size_m
    np.floor(scaled, out=scaled)
    scaled[~np.isfinite(scaled)] = 0.0
    return scaled.astype(np.int64)
