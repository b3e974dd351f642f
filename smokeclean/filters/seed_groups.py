"""The aerosol stage's components over a whole map, from a small summary of each tile's seeds.

:func:`~smokeclean.filters.aerosol.resolve_seeds` needs every seed's k-nn list at once: over a
map of 10^7 points that is 10^6-10^7 lists of k_nn indices in one process. A tile knows more
than its lists: its seeds' links to other seeds of the same tile join into components there
(:func:`tile_groups`), and only what can cross a tile's border goes to the map-wide part:

* each seed's group (its component within the tile) and each group's size;
* the group's links to points outside the tile's core (maybe seeds of a neighbouring tile);
* how many times the group's seeds list each point (the join's in-degree, counted per group).

:func:`resolve_groups` then joins the groups through their links (weak components over groups
instead of seeds) and sums the in-degree of the kept groups: the removed mask and the kept seeds
are those of :func:`~smokeclean.filters.aerosol.resolve_seeds` on all the tiles' seeds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.filters.aerosol import Seeds, seed_components


@dataclass(frozen=True)
class TileGroups:
    """One tile's seeds as the map-wide resolution takes them (map indices, int32 below 2**31
    points): ``candidates`` every point tested; ``seeds`` the seeds and ``group`` each one's
    component within the tile (0 .. G-1); ``sizes`` (G,) seeds per group; ``links`` (L, 2)
    (group, point outside the tile's core that one of its seeds lists); ``listed`` (E, 3)
    (group, point, how many of the group's seeds list it)."""

    candidates: np.ndarray
    seeds: np.ndarray
    group: np.ndarray
    sizes: np.ndarray
    links: np.ndarray
    listed: np.ndarray


def tile_groups(seeds: Seeds, to_map: np.ndarray, outside: np.ndarray) -> TileGroups:
    """The summary of one tile's ``seeds`` (indices into the tile's points, neighbours -1 for
    none): ``to_map`` the map index of each of the tile's points, ``outside`` True where a point
    is not in the tile's core (its seed status is decided by another tile)."""
    rows, neighbours = seeds.rows, seeds.neighbours
    index_type = to_map.dtype
    group = seed_components(rows, neighbours, len(to_map))
    sizes = np.bincount(group, minlength=int(group.max()) + 1 if len(group) else 0)
    owner = np.repeat(group, neighbours.shape[1])
    listed = neighbours.ravel()
    found = listed >= 0
    owner, listed = owner[found], listed[found]
    pairs, counts = np.unique(owner.astype(np.int64) * len(to_map) + listed, return_counts=True)
    pair_group, pair_point = np.divmod(pairs, len(to_map))
    crossing = outside[pair_point]
    return TileGroups(
        to_map[seeds.candidates], to_map[rows], group.astype(index_type),
        sizes.astype(index_type),
        np.column_stack([pair_group[crossing], to_map[pair_point[crossing]]]).astype(index_type),
        np.column_stack([pair_group, to_map[pair_point], counts]).astype(index_type))


def resolve_groups(tiles: list[TileGroups], n_points: int, *, min_component: int = 64,
                   join_share: float = 0.375, k_nn: int = 16) -> tuple[np.ndarray, int]:
    """(removed mask over the ``n_points``, kept seeds), as
    :func:`~smokeclean.filters.aerosol.resolve_seeds` on the seeds of all the ``tiles``: the
    seeds in components of at least ``min_component`` seeds, and the candidates listed by at
    least join_share x k_nn of the kept seeds."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    removed = np.zeros(n_points, dtype=bool)
    first = np.cumsum([0, *(len(t.sizes) for t in tiles)])[:-1]
    sizes = np.concatenate([t.sizes for t in tiles]).astype(np.int64) if tiles else []
    if not len(sizes):
        return removed, 0
    keep = np.ones(len(sizes), dtype=bool)
    if min_component > 1:
        node = np.full(n_points + 1, -1, dtype=np.int32 if n_points < 2**31 else np.int64)
        for start, t in zip(first, tiles):
            node[t.seeds] = t.group + start
        source = np.concatenate([t.links[:, 0] + start for start, t in zip(first, tiles)])
        target = node[np.concatenate([t.links[:, 1] for t in tiles])]
        del node
        linked = target >= 0
        graph = coo_matrix((np.ones(int(linked.sum()), dtype=bool),
                            (source[linked], target[linked])), shape=(len(sizes),) * 2)
        _, label = connected_components(graph.tocsr(), directed=True, connection="weak")
        keep = np.bincount(label, weights=sizes)[label] >= min_component
    mine = [t.listed[keep[t.listed[:, 0] + start]] for start, t in zip(first, tiles)]
    listed = np.concatenate([m[:, 1] for m in mine])
    counts = np.concatenate([m[:, 2] for m in mine])
    del mine
    indegree = np.bincount(listed, weights=counts, minlength=n_points)
    del listed, counts
    for start, t in zip(first, tiles):
        removed[t.seeds[keep[t.group + start]]] = True
    candidates = np.concatenate([t.candidates for t in tiles])
    removed[candidates[indegree[candidates] >= join_share * k_nn]] = True
    return removed, int(sizes[keep].sum())
