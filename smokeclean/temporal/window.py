"""Which scans judge which: the window of neighbours of every scan, and a sliding pass over a
session that holds only the scans some window still needs.

The neighbours of scan i are the scans within ``window_s`` seconds of it on either side and
within ``max_distance_m`` of its position, at most ``views`` on each side, spread evenly over
the side's span (the nearest and the farthest first: views far apart in time see smoke that has
drifted, near ones see a walker that has moved only a little).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

import numpy as np

from smokeclean.errors import InputError


def _side(candidates: np.ndarray, views: int) -> np.ndarray:
    """At most ``views`` of the ``candidates`` (in time order, nearest to the scan first),
    evenly spaced over them, the nearest and the farthest included."""
    if len(candidates) <= views:
        return candidates
    picks = np.unique(np.round(np.linspace(0, len(candidates) - 1, views)).astype(int))
    return candidates[picks]


def neighbours(times_s: np.ndarray, positions_m: np.ndarray, index: int, *, window_s: float,
               views: int, max_distance_m: float = np.inf) -> np.ndarray:
    """Indices (ascending) of the scans that judge scan ``index`` (see the module docstring).
    ``times_s`` (S,) must not decrease; ``positions_m`` (S, 3) are the sensor positions."""
    times_s = np.asarray(times_s, dtype=np.float64)
    positions_m = np.asarray(positions_m, dtype=np.float64)
    lo = np.searchsorted(times_s, times_s[index] - window_s, side="left")
    hi = np.searchsorted(times_s, times_s[index] + window_s, side="right")
    before = np.arange(index - 1, lo - 1, -1)
    after = np.arange(index + 1, hi)
    close = [side[np.linalg.norm(positions_m[side] - positions_m[index], axis=1)
                  <= max_distance_m] for side in (before, after)]
    return np.sort(np.concatenate([_side(side, views) for side in close]))


def session_windows(times_s: np.ndarray, positions_m: np.ndarray, *, window_s: float,
                    views: int, max_distance_m: float = np.inf) -> list[np.ndarray]:
    """:func:`neighbours` of every scan; InputError when the times decrease or are not
    finite."""
    times_s = np.asarray(times_s, dtype=np.float64)
    if times_s.ndim != 1 or len(times_s) != len(positions_m):
        raise InputError(f"{len(positions_m)} poses need as many scan times, got shape "
                         f"{times_s.shape}")
    if not np.isfinite(times_s).all() or np.any(np.diff(times_s) < 0):
        raise InputError("scan times must be finite and in order; sort the scans by time")
    return [neighbours(times_s, positions_m, i, window_s=window_s, views=views,
                       max_distance_m=max_distance_m) for i in range(len(times_s))]


def sliding(items: Iterable, windows: list[np.ndarray], prepare: Callable
            ) -> Iterator[tuple[int, object, dict[int, object]]]:
    """(i, prepared item i, {j: prepared item j for j in windows[i]}) for every item in order,
    ``prepare`` called once per item as it enters. An item is dropped once no later window
    needs it, so only the items between the lowest and the highest index a window still needs
    are held: a bounded number for a window bounded in time."""
    needed_last = np.full(len(windows), -1, dtype=np.int64)  # the last scan whose window needs j
    for i, window in enumerate(windows):
        needed_last[i] = max(needed_last[i], i)
        for j in window:
            needed_last[j] = max(needed_last[j], i)
    source = iter(items)
    held: dict[int, object] = {}
    loaded = 0
    for i, window in enumerate(windows):
        reach = max([i, *map(int, window)])
        while loaded <= reach:
            try:
                item = next(source)
            except StopIteration:
                raise InputError(f"{len(windows)} windows for {loaded} scans") from None
            held[loaded] = prepare(loaded, item)
            loaded += 1
        yield i, held[i], {int(j): held[int(j)] for j in window}
        for j in [j for j in held if needed_last[j] <= i]:
            del held[j]
