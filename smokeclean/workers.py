"""Worker processes that never outlive the process that started them.

Every command that runs work in parallel (``batch -j``, ``map -j``, ``filter -j``) takes its pool
from :func:`worker_pool`. Each worker:

* dies with its parent: on Linux the kernel sends it SIGKILL when the parent goes
  (``prctl(PR_SET_PDEATHSIG)``), even after a ``kill -9`` of the parent; elsewhere a thread
  watches the parent's pid once a second;
* runs its neighbour queries on one thread (:func:`smokeclean.filters.neighbors.set_query_threads`),
  so processes, not threads, fill the cores; the parent's own settings and environment are left
  as they were;
* needs nothing inherited from the parent but the task it is sent (no module state), so the
  pool works the same under ``fork``, ``forkserver`` and ``spawn``.

Leaving the ``with`` block by any path (the work done, an error, Ctrl-C, SIGTERM) cancels the
tasks not started and stops the workers still running.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

# prctl option: the signal a process gets when its parent dies (linux/prctl.h).
_PR_SET_PDEATHSIG = 1


def _die_with(parent_pid: int) -> None:
    """Make this process end when ``parent_pid`` does."""
    if sys.platform.startswith("linux"):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
            if os.getppid() != parent_pid:  # the parent went before prctl took effect
                os._exit(1)
            return
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(1.0)
    os._exit(1)


def _start_worker(parent_pid: int) -> None:
    """Runs first in every worker process."""
    from smokeclean.filters.neighbors import set_query_threads

    _die_with(parent_pid)
    # Ctrl-C reaches the whole process group: the parent stops the pool, the workers need not
    # print a traceback each.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    set_query_threads(1)


def default_jobs() -> int:
    """Worker processes by default: every core this process may run on."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@contextmanager
def worker_pool(jobs: int, start_method: str | None = None) -> Iterator[ProcessPoolExecutor]:
    """A process pool of ``jobs`` workers (see the module docstring); ``start_method``:
    ``fork``, ``forkserver`` or ``spawn`` (default: the platform's)."""
    context = multiprocessing.get_context(start_method)
    pool = ProcessPoolExecutor(jobs, mp_context=context, initializer=_start_worker,
                               initargs=(os.getpid(),))
    try:
        yield pool
    except BaseException:
        stop(pool)
        raise
    pool.shutdown(wait=True)


def stop(pool: ProcessPoolExecutor) -> None:
    """Cancel the tasks not started and end the workers, also those mid-task."""
    # The executor keeps no public list of its processes; without it a worker busy with a long
    # task would run on after Ctrl-C until the task ends.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5)
