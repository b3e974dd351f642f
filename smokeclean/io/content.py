"""What a file holds, told cheaply: its size and modification time first, its SHA-256 only when
the time moved.

A record is ``{"file", "bytes", "mtime_ns", "sha256"}``. :func:`compare` says whether a file still
holds what its record describes:

* another size: changed;
* the same size and modification time: the same (the file is not read);
* the same size and another time (a copy, ``cp -r``, ``touch``, another run rewriting it with
  the same bytes): the same exactly when its SHA-256 is the recorded one.

So every change that moves the size or the modification time is found by content. What this
misses is a rewrite with other bytes of the same size that also sets the old modification time
back (``touch -r``, a copy that keeps times, ``cp -p``, of a different file): ``--force``
redoes everything.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

SAME, MOVED, CHANGED = "same", "moved", "changed"  # MOVED: same bytes, another mtime


def sha256_file(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_record(path: str | os.PathLike, name: str | None = None) -> dict:
    """The record of a file as it is: ``name`` (default: the file's name), size, modification
    time and SHA-256."""
    path = Path(path)
    sha256 = sha256_file(path)
    stat = path.stat()
    return {"file": name or path.name, "bytes": stat.st_size, "mtime_ns": stat.st_mtime_ns,
            "sha256": sha256}


def compare(record: dict, path: str | os.PathLike, sha256: str | None = None) -> str:
    """SAME, MOVED or CHANGED (see the module docstring); ``sha256``: the file's hash when the
    caller has it already. A file that is gone is CHANGED."""
    try:
        stat = Path(path).stat()
    except OSError:
        return CHANGED
    if stat.st_size != record.get("bytes"):
        return CHANGED
    if stat.st_mtime_ns == record.get("mtime_ns"):
        return SAME
    if record.get("sha256") is None:
        return CHANGED
    try:
        current = sha256 if sha256 is not None else sha256_file(path)
    except OSError:
        return CHANGED
    return MOVED if current == record["sha256"] else CHANGED
