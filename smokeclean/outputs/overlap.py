"""The check every command makes before it writes anything: no output is an input, lies inside
an input folder, or is a folder that holds an input.

Inputs and outputs are named by their role ("the session folder", "the poses file", "output
folder"), so the refusal is one line naming both: the input the output is, else the innermost
input folder it lies in, else the outermost input it holds. Paths are compared resolved
(symlinks followed), so a link to an input folder counts as that folder.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from smokeclean.errors import OutputError

# (role, path): what an input or output is, e.g. ("the scans folder", Path("run1/scans")).
Place = tuple[str, Path]


def check_apart(inputs: Iterable[Place], output_folders: Iterable[Place] = (),
                output_files: Iterable[Place] = ()) -> None:
    """OutputError when an output file or folder is an input, would be written inside an input
    folder, or (an output folder) holds an input; ``inputs`` may be files or folders."""
    resolved = [(role, path, path.resolve(), path.is_dir()) for role, path in inputs]
    resolved.sort(key=lambda place: -len(place[2].parts))  # innermost first
    outputs = [(role, path, True) for role, path in output_folders] + \
        [(role, path, False) for role, path in output_files]
    for out_role, out, is_folder in outputs:
        hit = _overlap(out.resolve(), is_folder, resolved)
        if hit is not None:
            relation, role, path = hit
            raise OutputError(f"{out_role} {out} {relation} {role} {path}: nothing may be "
                              "written inside or over an input; choose another -o folder")


def _overlap(target: Path, is_folder: bool, resolved: list) -> tuple[str, str, Path] | None:
    """(relation, role, input) of the first input ``target`` overlaps, or None."""
    parents = set(target.parents)
    for role, path, place, _ in resolved:
        if place == target:
            return "is", role, path
    for role, path, place, place_is_dir in resolved:
        if place_is_dir and place in parents:
            return "would be written inside", role, path
    for role, path, place, _ in reversed(resolved):
        if is_folder and target in place.parents:
            return "holds", role, path
    return None
