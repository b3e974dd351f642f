"""Sensor trajectories: TUM and KITTI pose files, read and written, as full SE(3) poses.

* TUM: one line per pose, ``t tx ty tz qx qy qz qw`` (time in seconds, Hamilton quaternion).
* KITTI: one line per pose, the 12 numbers of the 3x4 matrix [R | t] row by row; no times (they
  come from a ``times.txt`` with one time per line, or from a rate).

Poses are sensor-to-world 4x4 matrices: ``world = T @ [p, 1]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smokeclean.errors import InputError
from smokeclean.io.atomic import atomic_path


@dataclass(frozen=True)
class Trajectory:
    """``poses`` (N, 4, 4) sensor-to-world; ``times_s`` (N,) or None when the file has none."""

    poses: np.ndarray
    times_s: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def positions_m(self) -> np.ndarray:
        return self.poses[:, :3, 3]

    @property
    def rotations(self) -> np.ndarray:
        return self.poses[:, :3, :3]

    def at(self, times_s: np.ndarray) -> Trajectory:
        """The poses at ``times_s``: translations interpolated linearly, rotations by slerp,
        held at the first / last pose outside the trajectory's times."""
        from scipy.spatial.transform import Rotation, Slerp

        if self.times_s is None:
            raise InputError("the trajectory has no times to interpolate at")
        times_s = np.clip(np.asarray(times_s, dtype=np.float64), self.times_s[0],
                          self.times_s[-1])
        poses = np.tile(np.eye(4), (len(times_s), 1, 1))
        for axis in range(3):
            poses[:, axis, 3] = np.interp(times_s, self.times_s, self.poses[:, axis, 3])
        if len(self) == 1:
            poses[:, :3, :3] = self.poses[0, :3, :3]
        else:
            slerp = Slerp(self.times_s, Rotation.from_matrix(self.poses[:, :3, :3]))
            poses[:, :3, :3] = slerp(times_s).as_matrix()
        return Trajectory(poses, times_s)

    def with_times(self, times_s: np.ndarray) -> Trajectory:
        times_s = np.asarray(times_s, dtype=np.float64)
        if times_s.shape != (len(self),):
            raise InputError(f"{len(times_s)} times for {len(self)} poses")
        _check_times(times_s, "the trajectory's times")
        return Trajectory(self.poses, times_s)


def quaternion_matrix(qx: float, qy: float, qz: float, qw: float) -> np.ndarray:
    """3x3 rotation of the unit quaternion (qx, qy, qz, qw) (normalised first)."""
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    norm = np.linalg.norm(q)
    if not np.isfinite(norm) or norm == 0:
        raise InputError("a pose quaternion is all zeros or not finite")
    w, x, y, z = q / norm
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def matrix_quaternion(rotation: np.ndarray) -> np.ndarray:
    """(qx, qy, qz, qw) of a 3x3 rotation, qw >= 0 (Shepperd's method)."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = s / 4
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    return -q if q[3] < 0 else q


def _check_times(times_s: np.ndarray, source: str, lines: list[int] | None = None) -> None:
    """InputError naming ``source`` (and the line, with ``lines``, each time's line number)
    unless the times are finite and increase."""
    def where(i: int) -> str:
        return f"line {lines[i]}" if lines is not None else f"time {i + 1}"

    finite = np.isfinite(times_s)
    if not finite.all():
        raise InputError(f"{source}: {where(int(np.flatnonzero(~finite)[0]))}: a time is NaN "
                         "or infinite")
    if len(times_s) > 1 and not (np.diff(times_s) > 0).all():
        i = int(np.flatnonzero(np.diff(times_s) <= 0)[0]) + 1
        raise InputError(f"{source}: {where(i)}: times must increase; {float(times_s[i])!r} "
                         f"is not later than {float(times_s[i - 1])!r} ({where(i - 1)})")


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
        _check_times(data[:, 0], source, lines)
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
    _check_times(times, str(path), lines)
    return times


def read_poses(path: str | Path, times_path: str | Path | None = None) -> Trajectory:
    """A TUM or KITTI pose file (detected); ``times_path`` gives KITTI poses their times."""
    trajectory = parse_poses(_read_text(path), str(path))
    if times_path is not None and trajectory.times_s is None:
        trajectory = trajectory.with_times(read_times(times_path))
    return trajectory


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
