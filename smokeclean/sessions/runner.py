"""The one loop over many items (files, scans, tiles): each item on its own, one failure policy.

``run_each(items, task)`` calls ``task(item)`` for every item and yields an :class:`Outcome` per
item. A :class:`~smokeclean.errors.SmokecleanError` (a bad file, a bad value) fails that item
only: its message is kept and the loop goes on. Any other exception is a bug and propagates.
With an ``executor`` (a ``concurrent.futures`` process pool, or a Dask client's executor) the
tasks run there and outcomes arrive as they finish; ``task`` must then be picklable (a module
function or a ``functools.partial`` of one).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass
from typing import Any

from smokeclean.errors import SmokecleanError


@dataclass(frozen=True)
class Outcome:
    """One item's result: ``value`` when it succeeded, ``error`` (one line) when it failed."""

    item: Any
    value: Any = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def attempt(task: Callable[[Any], Any], item: Any) -> Outcome:
    """``task(item)`` as an Outcome; a SmokecleanError becomes the outcome's error, prefixed with
    ``str(item)`` (a path) unless the message already names it."""
    try:
        return Outcome(item, task(item))
    except SmokecleanError as error:
        message, name = str(error), str(item)
        return Outcome(item, error=message if name in message else f"{name}: {message}")


def run_each(items: Iterable[Any], task: Callable[[Any], Any], *,
             executor: Executor | None = None) -> Iterator[Outcome]:
    """Outcomes of ``task`` on every item: in input order, or as finished with an executor."""
    if executor is None:
        for item in items:
            yield attempt(task, item)
        return
    futures = [executor.submit(attempt, task, item) for item in items]
    try:
        for future in as_completed(futures):
            yield future.result()
    finally:
        for future in futures:
            future.cancel()
