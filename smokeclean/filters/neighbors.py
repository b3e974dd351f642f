"""Neighbour counts and distances from one k-d tree query with a distance bound.

``cKDTree.query(k, distance_upper_bound)`` is several times faster than ball queries for the small
counts the filters need (FACTS: 0.10 s against 0.26 s on a 100k scan). Neighbours at distance zero
(duplicate points) can be left out (``distinct=True``): for the statistics of DoSCOR and DSOR,
duplicates would otherwise make any point look dense. Radius counts keep them, as PCL and Open3D
do, and the 2D ROR needs them: a vertical pole projects onto one spot of the XY plane.
"""

from __future__ import annotations

import os
import threading
import time
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scipy.spatial import cKDTree


# Threads per k-d tree query in this process: None reads SMOKECLEAN_QUERY_THREADS (default -1,
# all cores); a worker process of smokeclean.workers sets 1.
_query_threads: int | None = None


def set_query_threads(threads: int | None) -> None:
    """Threads per k-d tree query in this process (-1: all cores; None: the environment's)."""
    global _query_threads
    _query_threads = threads


def query_workers() -> int:
    """Threads per k-d tree query: :func:`set_query_threads`, else ``SMOKECLEAN_QUERY_THREADS``,
    else all cores (-1). Worker processes use 1, so processes and threads do not both fill the
    cores."""
    if _query_threads is not None:
        return _query_threads
    return int(os.environ.get("SMOKECLEAN_QUERY_THREADS", "-1"))


def kdtree(points: np.ndarray) -> cKDTree:
    """A k-d tree of ``points`` (scipy imported on first use, so the CLI starts fast)."""
    from scipy.spatial import cKDTree

    return cKDTree(points, balanced_tree=False, compact_nodes=False)


TREE_THREAD = "smokeclean-kdtree"  # the name of a background build's thread


def wait_for_tree_threads(timeout_s: float = 10.0) -> None:
    """Wait, up to ``timeout_s`` in all, for the threads still doing k-d tree work: background
    builds and scipy's query threads (daemons named after its ``_thread_func``). When Ctrl-C or
    SIGTERM interrupts the main thread while it waits for them, they go on; an exit that frees
    the arrays under them crashes the process."""
    deadline = time.monotonic() + timeout_s
    while (threads := [t for t in threading.enumerate() if t.name == TREE_THREAD
                       or t.name.endswith("(_thread_func)")]) and time.monotonic() < deadline:
        for thread in threads:  # again until none is left: a query may start more
            try:
                thread.join(max(0.0, deadline - time.monotonic()))
            except RuntimeError:  # started, not yet running: join refuses it for a moment
                time.sleep(0.001)


class TreeInBackground:
    """:func:`kdtree` of ``points`` built in a thread (scipy releases the GIL while it builds)
    while the caller goes on; its attributes (``query``, ``data``, ``n``) wait for the tree."""

    def __init__(self, points: np.ndarray) -> None:
        self._tree: cKDTree | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._build, args=(points,), daemon=True,
                                        name=TREE_THREAD)
        self._thread.start()

    def _build(self, points: np.ndarray) -> None:
        try:
            self._tree = kdtree(points)
        except BaseException as error:  # raised again where the tree is used
            self._error = error

    def __getattr__(self, name: str):
        self._thread.join()
        if self._error is not None:
            raise self._error
        return getattr(self._tree, name)


def kdtree_soon(points: np.ndarray) -> cKDTree | TreeInBackground:
    """:func:`kdtree` of ``points``, built in the background (:class:`TreeInBackground`) when
    the queries may use more than one thread (:func:`query_workers` != 1), else at once (a
    worker process, one thread per query)."""
    return kdtree(points) if query_workers() == 1 else TreeInBackground(points)


def neighbor_distances(tree: cKDTree, queries: np.ndarray, k: int,
                       radius_m: float | np.ndarray = np.inf, distinct: bool = False
                       ) -> np.ndarray:
    """(M, k) distances from each query point (a point of the tree) to its k nearest others.

    Entries beyond ``radius_m`` (a scalar or one radius per query), and with ``distinct`` those of
    zero-distance duplicates, are ``inf``. The query point itself is left out.
    """
    if len(queries) == 0:
        return np.empty((0, k))
    radius = np.asarray(radius_m, dtype=np.float64)
    bound = float(radius.max()) if radius.size else np.inf
    k_total = min(k + 1, tree.n)
    dist, _ = tree.query(queries, k=k_total, distance_upper_bound=bound * (1 + 1e-9),
                         workers=query_workers())
    dist = np.asarray(dist, dtype=np.float64).reshape(len(queries), k_total)[:, 1:]
    if dist.shape[1] < k:  # fewer points in the tree than k + 1
        dist = np.hstack([dist, np.full((len(queries), k - dist.shape[1]), np.inf)])
    too_far = dist > (radius[:, None] if radius.ndim else radius)
    dist[too_far | ((dist == 0) if distinct else False)] = np.inf
    return dist


def neighbor_counts(points: np.ndarray, queries_mask: np.ndarray | None, k: int,
                    radius_m: float | np.ndarray, tree: cKDTree | None = None) -> np.ndarray:
    """Number of other points within ``radius_m`` of each queried point, counted up to ``k``."""
    tree = tree if tree is not None else kdtree(points)
    queries = points if queries_mask is None else points[queries_mask]
    return np.isfinite(neighbor_distances(tree, queries, k, radius_m)).sum(axis=1)
