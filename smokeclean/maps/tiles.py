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
    """``core``: indices (into the map) of the points the tile decides; ``points``: core and
    halo together, core first (so ``points[:len(core)] == core``)."""

    cell: tuple[int, int]
    core: np.ndarray
    points: np.ndarray


def make_tiles(xy: np.ndarray, size_m: float, halo_m: float) -> list[Tile]:
    """The tiles of the points ``xy`` (N, 2); non-finite points go to no tile (the caller
    keeps them, as the pipeline keeps no-returns)."""
    if not size_m > 0 or not halo_m >= 0:
        raise ConfigError(f"tile size must be > 0 and halo >= 0; got {size_m}, {halo_m}")
    if halo_m > size_m:
        raise ConfigError(f"the halo ({halo_m:g} m) is wider than a tile ({size_m:g} m); use "
                          "--tile-size of at least the halo")
    finite = np.flatnonzero(np.isfinite(xy).all(axis=1))
    if not len(finite):
        return []
    origin = xy[finite].min(axis=0)
    cells = np.floor((xy[finite] - origin) / size_m).astype(np.int64)
    order = np.lexsort((cells[:, 1], cells[:, 0]))
    cells, finite = cells[order], finite[order]
    keys, starts = np.unique(cells, axis=0, return_index=True)
    ends = np.r_[starts[1:], len(cells)]
    by_cell = {tuple(k): finite[s:e] for k, s, e in zip(keys.tolist(), starts, ends)}
    tiles = []
    for (i, j), core in by_cell.items():
        lo = origin + np.array([i, j]) * size_m - halo_m
        hi = lo + size_m + 2 * halo_m
        halo = []
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                neighbour = by_cell.get((i + di, j + dj))
                if neighbour is None or (di == 0 and dj == 0):
                    continue
                p = xy[neighbour]
                inside = ((p >= lo) & (p < hi)).all(axis=1)
                halo.append(neighbour[inside])
        points = np.concatenate([core, *halo]) if halo else core
        tiles.append(Tile((i, j), core, points))
    return tiles
