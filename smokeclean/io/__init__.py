"""Point-cloud files: one explicit registry of readers and writers, chosen by extension.

>>> from smokeclean import io
>>> io.FORMATS
['bin', 'las', 'laz', 'pcd', 'ply']

``load`` and ``save`` check the path first (missing, a directory, a 0-byte file of a format with a
header; a target that is a directory or under a file), then hand over to the format's reader or
writer. A valid file of 0 points reads as an empty cloud with its fields. Every writer is
atomic: a failure leaves neither a partial file under the final name nor a temporary file.
Extra keywords of ``save`` go to the writer: ``data="binary" | "binary_compressed" | "ascii"`` for
PCD, ``data="binary" | "ascii"`` for PLY, ``drop_fields=True`` for KITTI ``.bin``.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from pathlib import Path

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, UnsupportedFormatError
from smokeclean.io import kitti, las, pcd, ply
from smokeclean.io.atomic import unwritable

READERS: dict[str, Callable[[Path], Cloud]] = {
    "pcd": pcd.read,
    "ply": ply.read,
    "bin": kitti.read,
    "las": las.read,
    "laz": las.read,  # laspy tells LAZ from LAS by the header, not the name
}
WRITERS: dict[str, Callable[..., Path]] = {
    "pcd": pcd.write,
    "ply": ply.write,
    "bin": kitti.write,
    "las": las.write,
    "laz": functools.partial(las.write, compress=True),
}
# What each writer would refuse, checked without writing (before a long run).
CHECKS: dict[str, Callable[..., None]] = {"pcd": pcd.check, "ply": ply.check, "bin": kitti.check,
                                          "las": las.check, "laz": las.check}
FORMATS = sorted(READERS)
# File extension -> format name.
EXTENSIONS = {".pcd": "pcd", ".ply": "ply", ".bin": "bin", ".las": "las", ".laz": "laz"}
# Formats without a header, whose 0-byte file is a valid cloud of 0 points.
_HEADERLESS = {"bin"}
# Writer keywords each format accepts.
_WRITER_OPTIONS = {"pcd": {"data"}, "ply": {"data"}, "bin": {"drop_fields"}, "las": set(),
                   "laz": set()}


def guess_format(path: str | os.PathLike, format: str | None = None) -> str:
    """The format name for ``path``: ``format`` if given (validated), else from the extension."""
    if format is not None:
        key = format.lower().lstrip(".")
        if key not in READERS:
            raise UnsupportedFormatError(f"{path}: unknown format {format!r}; "
                                         f"use one of {', '.join(FORMATS)}")
        return key
    suffix = Path(path).suffix.lower()
    if suffix not in EXTENSIONS:
        known = ", ".join(sorted(EXTENSIONS))
        raise UnsupportedFormatError(f"{path}: unknown extension {suffix or '(none)'!r}; "
                                     f"known extensions are {known}; rename the file with the "
                                     "one of its format")
    return EXTENSIONS[suffix]


def load(path: str | os.PathLike, format: str | None = None) -> Cloud:
    """Read a point cloud file into a :class:`~smokeclean.cloud.Cloud`.

    Raises InputError for a missing path, a directory, a 0-byte file (but for KITTI ``.bin``,
    which has no header) or a file that is not a valid cloud of its format, and
    UnsupportedFormatError for an unknown extension. A valid file of 0 points gives an empty cloud.
    """
    path = Path(path)
    fmt = guess_format(path, format)
    if not path.exists():
        if path.is_symlink():
            raise InputError(f"{path}: a broken symbolic link (to {os.readlink(path)}); "
                             "restore what it points to or remove it")
        raise InputError(f"{path}: no such file; check the path")
    if path.is_dir():
        raise InputError(f"{path}: is a directory; give a point cloud file")
    try:
        if path.stat().st_size == 0 and fmt not in _HEADERLESS:
            raise InputError(f"{path}: the file is empty (0 bytes); it holds no point cloud")
        return READERS[fmt](path)
    except OSError as error:
        raise InputError(f"{path}: cannot be read ({error.strerror or error}); "
                         f"check its permissions") from None


def save(cloud: Cloud, path: str | os.PathLike, format: str | None = None, **options) -> Path:
    """Write ``cloud`` to ``path`` atomically, creating parent folders; return the path.

    Raises OutputError when ``path`` is a directory or a parent is a file, and when the format
    cannot hold one of the cloud's fields (the message says which and what to use instead).
    """
    path = Path(path)
    fmt = guess_format(path, format)
    unknown = set(options) - _WRITER_OPTIONS[fmt]
    if unknown:
        raise TypeError(f"save() to {fmt} takes no option {', '.join(sorted(unknown))}; "
                        f"{fmt} options: {', '.join(sorted(_WRITER_OPTIONS[fmt])) or 'none'}")
    try:
        return WRITERS[fmt](cloud, path, **options)
    except OSError as error:
        raise unwritable(path, error) from None


def check_writable(cloud: Cloud, path: str | os.PathLike, format: str | None = None) -> None:
    """Raise the error :func:`save` would for the fields and values of ``cloud`` (a field the
    format cannot hold, a value out of its range), without writing: what a long run checks
    before it starts."""
    CHECKS[guess_format(path, format)](cloud, path)


__all__ = ["CHECKS", "EXTENSIONS", "FORMATS", "READERS", "WRITERS", "check_writable",
           "guess_format", "load", "save"]
