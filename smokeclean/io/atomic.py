"""Atomic output: write under a temporary name beside the target, then rename over it.

Every temporary name any command writes is ``.<name>.tmp-<host>-<pid>-<random><suffix>``: the
files of :func:`atomic_path` and the scratch folders of :func:`atomic_tree` (in which a tool
that creates its own files, such as a bag writer, builds a file or a folder). A crash, Ctrl-C
or ``kill -9`` leaves at most such a file or folder, never a half-written output under its
final name. :func:`remove_stale_temporaries` deletes those whose writing process is gone (same
host, that process id no longer running), so the next run into a folder cleans up after a
killed one without touching another run that is writing into the same folder.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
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


def unwritable(target: str | os.PathLike, error: OSError) -> OutputError:
    """The one-line error for an output the system refuses (read-only, full, no permission)."""
    return OutputError(f"{target}: cannot be written ({error.strerror or error}); check the "
                       "folder's permissions and free space")


def check_folder_writable(folder: str | os.PathLike) -> Path:
    """One OutputError line up front for an output folder that is a file, read-only or full:
    write (and remove) a temporary file in it, or, while it does not exist, in the folder it
    would be created in (nothing is created)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"output folder {folder} is a file; pass a folder with -o")
    _check_parents(folder)
    where = next(p for p in (folder, *folder.parents) if p.exists())
    try:
        with _signals_held():
            fd, name = tempfile.mkstemp(prefix=f".write-test.tmp-{_HOST}-{os.getpid()}-",
                                        dir=where)
        try:
            os.write(fd, bytes(4096))
        finally:
            os.close(fd)
            os.unlink(name)
    except OSError as error:
        raise unwritable(folder, error) from None
    return folder


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in ``target``'s folder; on success rename it to ``target``.

    The temporary name keeps ``target``'s suffix, so writers that pick a format by extension
    work. An OSError on the way (a read-only or full disk) becomes one OutputError line.
    """
    target = Path(target)
    if target.is_dir():
        raise OutputError(f"{target}: is a directory; give a file path")
    _check_parents(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with temporary_file(target.parent, target.stem, target.suffix) as tmp:
            yield tmp
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
            os.replace(tmp, target)
    except OSError as error:
        raise unwritable(target, error) from None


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
            with contextlib.suppress(OSError):  # a read-only folder: nothing was written
                tmp.unlink(missing_ok=True)


def _check_parents(target: Path) -> None:
    """OutputError when the nearest existing ancestor of ``target`` is not a folder."""
    for parent in target.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"{target}: cannot create it because {parent} is a file; "
                                  "choose another output folder")
            return


@contextlib.contextmanager
def atomic_tree(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a path named like ``target``, not yet created, inside a new scratch folder beside
    it; the file or folder the body creates there then replaces ``target``.

    A folder replaces an older ``target`` in two renames (the old one moved into the scratch
    folder first), so a kill between them leaves no ``target`` and a scratch folder, never a
    mix of old and new. The scratch folder is removed in any case; an OSError on the way
    becomes one OutputError line.
    """
    target = Path(target)
    _check_parents(target)
    scratch = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with _signals_held():
            scratch = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-{_HOST}-{os.getpid()}-",
                                            dir=target.parent))
        yield scratch / target.name
        built = scratch / target.name
        if built.is_dir() and target.is_dir():
            os.rename(target, scratch / f"{target.name}.old")
        os.replace(built, target)
    except OSError as error:
        raise unwritable(target, error) from None
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)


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
    """Delete the temporary files and scratch folders (:func:`atomic_path`,
    :func:`atomic_tree`) left in ``folder`` by a killed process; returns what was deleted. Only
    names of this pattern are touched."""
    folder = Path(folder)
    removed = []
    if not folder.is_dir():
        return removed
    now = time.time()
    for path in folder.iterdir():
        match = _TEMPORARY.match(path.name)
        if match is None or path.is_symlink() or not (path.is_file() or path.is_dir()):
            continue
        if match["pid"] is None:
            stale = now - path.stat().st_mtime > _UNOWNED_STALE_S
        else:
            stale = match["host"] == _HOST and not _running(int(match["pid"]))
        if stale:
            if path.is_dir():
                shutil.rmtree(path, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):  # a read-only folder: it stays
                    path.unlink(missing_ok=True)
            removed.append(path)
    return removed
