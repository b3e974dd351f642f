"""Finding the clouds to work on: files, folders of scans, and sessions.

A session is a folder with ``scans/`` (the scans in name order) and optionally ``poses.txt``
(TUM or KITTI) and ``times.txt``, as the simulator and SC-LIO-SAM write it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from smokeclean.errors import InputError
from smokeclean.io import EXTENSIONS


def cloud_files(folder: Path) -> list[Path]:
    """The point-cloud files directly in ``folder`` (by extension), in name order."""
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in EXTENSIONS)


def expand_inputs(paths) -> list[Path]:
    """Files as given; a folder means every cloud file in it, in name order."""
    out: list[Path] = []
    for path in map(Path, paths):
        if path.is_dir():
            found = cloud_files(path)
            if not found:
                raise InputError(f"{path} holds no {', '.join(sorted(EXTENSIONS))} files")
            out.extend(found)
        elif path.exists():
            out.append(path)
        else:
            raise InputError(f"{path} does not exist")
    return out


@dataclass(frozen=True)
class Sequence:
    """Scans that belong together, in order, with their pose and time files when known."""

    name: str
    scans: list[Path]
    poses: Path | None = None
    times: Path | None = None


def _optional(path: Path) -> Path | None:
    return path if path.is_file() else None


def find_sequences(paths) -> list[Sequence]:
    """A folder with ``scans/`` is a session; another folder is a sequence of its clouds; loose
    files together form one sequence."""
    sequences, loose = [], []
    for path in map(Path, paths):
        if path.is_dir() and (path / "scans").is_dir():
            sequences.append(Sequence(path.name, expand_inputs([path / "scans"]),
                                      _optional(path / "poses.txt"), _optional(path / "times.txt")))
        elif path.is_dir():
            sequences.append(Sequence(path.name, expand_inputs([path])))
        elif path.exists():
            loose.append(path)
        else:
            raise InputError(f"{path} does not exist")
    if loose:
        sequences.append(Sequence("scans" if len(loose) > 1 else loose[0].stem, loose))
    return sequences
