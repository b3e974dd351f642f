"""The map-wide resolution from tile summaries equals resolve_seeds on all the seeds at once."""

import numpy as np
import pytest

from smokeclean.filters.aerosol import Seeds, resolve_seeds
from smokeclean.filters.seed_groups import resolve_groups, tile_groups


def _graph(seed: int, n: int = 600, k: int = 6):
    """Seeds (a third of the points) listing random points near them in index order (chains
    of components that cross the tiles' borders), some entries -1; candidates a half."""
    rng = np.random.default_rng(seed)
    rows = np.sort(rng.choice(n, n // 3, replace=False))
    neighbours = np.clip(rows[:, None] + rng.integers(-12, 13, (len(rows), k)), 0, n - 1)
    neighbours[rng.random(neighbours.shape) < 0.2] = -1
    candidates = np.union1d(rows, rng.choice(n, n // 4, replace=False))
    return n, k, candidates, rows, neighbours


def _tiles(n, candidates, rows, neighbours, cuts, shuffle_seed):
    """One summary per tile: the core [lo, hi) of the map indices; the tile's points its core
    and every point its seeds list, in a shuffled order (indices into them)."""
    rng = np.random.default_rng(shuffle_seed)
    out = []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        mine = (rows >= lo) & (rows < hi)
        listed = neighbours[mine]
        points = np.union1d(np.arange(lo, hi), listed[listed >= 0])
        points = points[rng.permutation(len(points))]
        local = np.full(n, -1)
        local[points] = np.arange(len(points))
        found = Seeds(local[candidates[(candidates >= lo) & (candidates < hi)]], local[rows[mine]],
                      np.where(listed >= 0, local[listed], -1))
        outside = (points < lo) | (points >= hi)
        out.append(tile_groups(found, points.astype(np.int32), outside))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("min_component", [1, 5, 30])
def test_tile_summaries_resolve_as_all_the_seeds_at_once(seed, min_component):
    n, k, candidates, rows, neighbours = _graph(seed)
    options = dict(min_component=min_component, join_share=0.34, k_nn=k)
    whole, whole_kept = resolve_seeds(candidates, rows, neighbours, n, **options)
    assert 0 < whole.sum() < n
    for cuts in ([0, n], [0, 150, 310, 480, n], list(range(0, n + 1, 40))):
        tiles = _tiles(n, candidates, rows, neighbours, cuts, seed)
        removed, kept = resolve_groups(tiles, n, **options)
        np.testing.assert_array_equal(removed, whole)
        assert kept == whole_kept


def test_a_tiles_summary_is_smaller_than_its_lists():
    """Seeds of one component listing each other: one group, each listed point once."""
    rows = np.arange(20)
    neighbours = (rows[:, None] + np.arange(1, 9)) % 20
    groups = tile_groups(Seeds(rows, rows, neighbours), np.arange(20, dtype=np.int32),
                         np.zeros(20, dtype=bool))
    assert groups.sizes.tolist() == [20] and len(groups.links) == 0
    assert groups.listed.tolist() == [[0, p, 8] for p in range(20)]
    assert groups.group.dtype == groups.listed.dtype == np.int32
