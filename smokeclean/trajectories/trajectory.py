"""A sensor trajectory: full SE(3) poses, sensor to world (``world = T @ [p, 1]``), with times
when the source has them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.errors import InputError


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
        check_times(times_s, "the trajectory's times")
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


def check_times(times_s: np.ndarray, source: str, lines: list[int] | None = None) -> None:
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


