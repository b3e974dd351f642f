"""Atomic output: write to a temporary file beside the target, then rename over it.

A crash or Ctrl-C leaves at most a ``.<name>.tmp-<host>-<pid>-<random><suffix>`` file, never a
half-written file under the final name. :func:`remove_stale_temporaries` deletes such files
whose writing process is gone (same host, that process id no longer running), so a later run
cleans up after a killed one without touching another run that is writing into the same folder.
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from smokeclean.errors import OutputError

_HOST = re.sub(r"[^A-Za-z0-9_.]", "_", socket.gethostname()) or "host"
_TEMPORARY = re.compile(r"^\..+\.tmp-(?:(?P<host>[A-Za-z0-9_.]+)-(?P<pid>\d+)-)?[a-z0-9_]{8}"
                        r"(?:\.[^.]*)?$")
# Temporary files of older versions carry no process id: stale when older than this.
_UNOWNED_STALE_S = 600.0


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in ``target``'s folder; on success rename it to ``target``.

    The temporary name keeps ``target``'s suffix, so writers that pick a format by extension work.
    """
    target = Path(target)
    if target.is_dir():
        raise OutputError(f"{target}: is a directory; give a file path")
    for parent in target.parents:  # the nearest existing ancestor must be a folder
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"{target}: cannot create it because {parent} is a file; "
                                  "choose another output folder")
            break
    folder = target.parent
    folder.mkdir(parents=True, exist_ok=True)
    with temporary_file(folder, target.stem, target.suffix) as tmp:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
        os.replace(tmp, target)


@contextlib.contextmanager
def temporary_file(folder: str | os.PathLike, stem: str, suffix: str = "") -> Iterator[Path]:
    """Yield a new empty file ``.<stem>.tmp-<host>-<pid>-<random><suffix>`` in ``folder`` (the
    pattern :func:`remove_stale_temporaries` knows); whatever is at its name when the block
    ends is removed."""
    tmp = None
    try:
        with _signals_held():  # a Ctrl-C between creating the file and naming it would leave it
            fd, tmp_name = tempfile.mkstemp(prefix=f".{stem}.tmp-{_HOST}-{os.getpid()}-",
                                            suffix=suffix, dir=folder)
            tmp = Path(tmp_name)
            os.close(fd)
        yield tmp
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back (delivered on leaving), where the OS allows it."""
    import signal

    held = {signal.SIGINT, signal.SIGTERM}
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Delete the temporary files :func:`atomic_path` left in ``folder`` when its process was
    killed; returns what was deleted. Only files of this naming pattern are touched."""
    folder = Path(folder)
    removed = []
    if not folder.is_dir():
        return removed
    now = time.time()
    for path in folder.iterdir():
        match = _TEMPORARY.match(path.name)
        if match is None or not path.is_file():
            continue
        if match["pid"] is None:
            stale = now - path.stat().st_mtime > _UNOWNED_STALE_S
        else:
            stale = match["host"] == _HOST and not _running(int(match["pid"]))
        if stale:
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed
