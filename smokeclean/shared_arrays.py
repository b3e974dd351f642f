"""Arrays that worker processes read without a copy each: one scratch file, written once by the
parent and mapped read-only by every worker.

:func:`shared_arrays` writes named arrays into a scratch file and yields a
:class:`SharedArrays`, a small picklable handle whose :meth:`~SharedArrays.open` maps the file
in any process (started by ``fork``, ``forkserver`` or ``spawn``) and returns the arrays as
read-only views. A task sent to a worker carries the handle, not the arrays. The file lies in
``/dev/shm`` (memory) when it has room, else in the temporary folder; it is removed when the
block ends, and one left by a killed run (its name holds the host and process id) is removed by
the next run (:func:`~smokeclean.io.atomic.remove_stale_temporaries`). :class:`LocalArrays`
has the same ``open`` for work done in the process that holds the arrays.
"""

from __future__ import annotations

import mmap
import os
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smokeclean.errors import OutputError
from smokeclean.io.atomic import remove_stale_temporaries, temporary_file

MEMORY_FOLDER = Path("/dev/shm")
ALIGN_BYTES = 64
# Written in blocks of this many bytes (a strided column is copied one block at a time).
_BLOCK_BYTES = 16 << 20
# /dev/shm is used when it has this much room beyond the arrays.
_SPARE_BYTES = 256 << 20


@dataclass(frozen=True)
class LocalArrays:
    """The arrays themselves, for work done in this process."""

    arrays: Mapping[str, np.ndarray]

    def open(self) -> Mapping[str, np.ndarray]:
        return self.arrays


@dataclass(frozen=True)
class SharedArrays:
    """Where the arrays are: the scratch file and, per array, (name, dtype, shape, offset)."""

    path: str
    layout: tuple[tuple[str, str, tuple[int, ...], int], ...]

    def open(self) -> dict[str, np.ndarray]:
        """The arrays, read-only views of the mapped file (unmapped when the last goes)."""
        with open(self.path, "rb") as f:
            mapped = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        return {name: np.ndarray(shape, np.dtype(dtype), buffer=mapped, offset=offset)
                for name, dtype, shape, offset in self.layout}


@contextmanager
def shared_arrays(arrays: Mapping[str, np.ndarray]) -> Iterator[SharedArrays]:
    """Write ``arrays`` into a scratch file; yield its handle; remove the file at the end."""
    layout, size = [], 0
    for name, values in arrays.items():
        size = -(-size // ALIGN_BYTES) * ALIGN_BYTES
        layout.append((name, values.dtype.str, tuple(values.shape), size))
        size += values.nbytes
    folder = _scratch_folder(size)
    remove_stale_temporaries(folder)
    with temporary_file(folder, "shared-arrays") as path:
        try:
            with open(path, "r+b") as f:
                for (_, _, _, offset), values in zip(layout, arrays.values()):
                    f.seek(offset)
                    _write(f, values)
                f.truncate(max(size, 1))  # an empty file cannot be mapped
        except OSError as error:
            raise OutputError(f"cannot write {size / 2**20:.0f} MB of shared arrays to {folder} "
                              f"({error.strerror or error}); free space there or use -j 1"
                              ) from None
        yield SharedArrays(str(path), tuple(layout))


def _write(f, values: np.ndarray) -> None:
    rows = max(1, _BLOCK_BYTES // max(values.itemsize * int(np.prod(values.shape[1:])), 1))
    for start in range(0, len(values), rows):
        f.write(np.ascontiguousarray(values[start:start + rows]).data)


def _scratch_folder(size: int) -> Path:
    """``/dev/shm`` when it is a writable folder with room for ``size`` bytes and some spare,
    else the temporary folder."""
    if MEMORY_FOLDER.is_dir() and os.access(MEMORY_FOLDER, os.W_OK):
        stat = os.statvfs(MEMORY_FOLDER)
        if stat.f_bavail * stat.f_frsize >= size + _SPARE_BYTES:
            return MEMORY_FOLDER
    return Path(tempfile.gettempdir())
