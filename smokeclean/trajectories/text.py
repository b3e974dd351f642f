"""TUM and KITTI pose text, read and written.

* TUM: one line per pose, ``t tx ty tz qx qy qz qw`` (time in seconds, Hamilton quaternion).
* KITTI: one line per pose, the 12 numbers of the 3x4 matrix [R | t] row by row; no times (they
  come from a ``times.txt`` with one time per line, or from a rate).

``#`` comments and blank lines are skipped; every error names the file and the line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smokeclean.errors import InputError
from smokeclean.io.atomic import atomic_path
from smokeclean.trajectories.trajectory import (
    Trajectory,
    check_times,
    matrix_quaternion,
    quaternion_matrix,
)


def _numbers(text: str, source: str) -> tuple[list[list[float]], list[int]]:
    """The numbers of each data line and the line numbers (1-based); ``#`` comments and blank
    lines skipped."""
    rows, lines = [], []
    for number, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            rows.append([float(v) for v in line.replace(",", " ").split()])
        except ValueError:
            raise InputError(f"{source}: line {number} is not numbers") from None
        lines.append(number)
    return rows, lines


def parse_poses(text: str, source: str = "poses") -> Trajectory:
    """A trajectory from TUM (8 numbers per line) or KITTI (12) text; ``#`` comments and blank
    lines skipped. NaN values, a zero quaternion and times that do not increase are errors
    naming the line."""
    rows, lines = _numbers(text, source)
    if not rows:
        raise InputError(f"{source}: holds no poses")
    widths = [len(r) for r in rows]
    if widths[0] not in (8, 12) or len(set(widths)) > 1:
        odd = next((i for i, w in enumerate(widths) if w != widths[0]), 0)
        raise InputError(f"{source}: line {lines[odd]}: expected 8 numbers per line (TUM) or 12 "
                         f"(KITTI), got {widths[odd]}")
    data = np.array(rows)
    finite = np.isfinite(data).all(axis=1)
    if not finite.all():
        raise InputError(f"{source}: line {lines[int(np.flatnonzero(~finite)[0])]}: a pose "
                         "holds NaN or infinite values")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    if widths[0] == 8:
        check_times(data[:, 0], source, lines)
        poses[:, :3, 3] = data[:, 1:4]
        for pose, row, line in zip(poses, data, lines):
            try:
                pose[:3, :3] = quaternion_matrix(*row[4:8])
            except InputError as error:
                raise InputError(f"{source}: line {line}: {error}") from None
        return Trajectory(poses, data[:, 0].copy())
    poses[:, :3, :] = data.reshape(-1, 3, 4)
    return Trajectory(poses)


def read_times(path: str | Path) -> np.ndarray:
    """One time (seconds) per line, as KITTI's ``times.txt``."""
    rows, lines = _numbers(_read_text(path), str(path))
    if not rows or {len(r) for r in rows} != {1}:
        raise InputError(f"{path}: expected one number (seconds) per line")
    times = np.array([r[0] for r in rows])
    check_times(times, str(path), lines)
    return times


def read_poses(path: str | Path) -> Trajectory:
    """A TUM or KITTI pose file (detected)."""
    return parse_poses(_read_text(path), str(path))


def select_lines(text: str, keep) -> str:
    """``text`` (poses or times, one record a line) with only the records ``keep`` (0-based,
    in order), each line as it was; the comments and blank lines before the first record
    stay."""
    keep = set(keep)
    lines = text.splitlines(keepends=True)
    records = sum(1 for line in lines if line.strip() and not line.strip().startswith("#"))
    if keep >= set(range(records)):
        return text
    out, record = [], 0
    for line in lines:
        data = line.strip() and not line.strip().startswith("#")
        if not data:
            if record == 0:
                out.append(line)
            continue
        if record in keep:
            out.append(line)
        record += 1
    return "".join(out)


def _read_text(path: str | Path) -> str:
    try:
        return Path(path).read_text()
    except FileNotFoundError:
        raise InputError(f"{path} does not exist") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as error:
        raise InputError(f"cannot read {path}: {error}") from None


def format_tum(trajectory: Trajectory) -> str:
    """``t tx ty tz qx qy qz qw`` lines (needs times); numbers written to round-trip exactly."""
    if trajectory.times_s is None:
        raise InputError("TUM poses need times; give the trajectory times first")
    lines = []
    for t, pose in zip(trajectory.times_s, trajectory.poses):
        q = matrix_quaternion(pose[:3, :3])
        lines.append(" ".join(repr(float(v)) for v in (t, *pose[:3, 3], *q)))
    return "\n".join(lines) + "\n"


def format_kitti(trajectory: Trajectory) -> str:
    """12 numbers per line: the 3x4 matrix [R | t] row by row."""
    return "".join(" ".join(repr(float(v)) for v in pose[:3, :].ravel()) + "\n"
                   for pose in trajectory.poses)


def write_poses(trajectory: Trajectory, path: str | Path, format: str = "tum") -> Path:
    """Write ``trajectory`` as TUM or KITTI text, atomically."""
    text = {"tum": format_tum, "kitti": format_kitti}[format](trajectory)
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)
