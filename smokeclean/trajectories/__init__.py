"""Sensor trajectories: one reader registry for every command that takes poses (``batch
--poses``, a session's ``poses.txt``, ``map --trajectory``, ``apf``).

The reader is chosen by the file's extension:

* ``.pcd``: LIO-SAM's ``transformations.pcd`` (:mod:`.liosam`);
* ``.npy``: KISS-ICP's ``_poses.npy`` (:mod:`.kiss_icp`);
* anything else: TUM (``t tx ty tz qx qy qz qw``) or KITTI (12 numbers per line) text, told
  apart by the line width (:mod:`.text`); KISS-ICP's ``_poses_tum.txt`` and ``_poses_kitti.txt``
  and DLO's ``kitti_traj.txt`` are such files.

Poses without times (KITTI, ``.npy``) get them from a ``times.txt`` (one time per line).
Everything is a :class:`Trajectory` of sensor-to-world poses.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from smokeclean.errors import InputError
from smokeclean.trajectories.kiss_icp import read_npy_poses
from smokeclean.trajectories.liosam import read_liosam_transformations
from smokeclean.trajectories.text import read_poses, read_times, write_poses
from smokeclean.trajectories.trajectory import Trajectory

# Extension -> reader; every other extension is TUM or KITTI text.
READERS: dict[str, Callable[[Path], Trajectory]] = {
    ".pcd": read_liosam_transformations,
    ".npy": read_npy_poses,
}


def read_trajectory(path: str | Path, times: str | Path | None = None) -> Trajectory:
    """The trajectory in ``path`` (see the module docstring); ``times``: a times.txt for poses
    that carry none."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"trajectory {path} does not exist or is not a file")
    trajectory = READERS.get(path.suffix.lower(), read_poses)(path)
    if len(trajectory) == 0:
        raise InputError(f"{path}: the trajectory holds no poses")
    if times is not None and trajectory.times_s is None:
        times_s = read_times(times)
        if len(times_s) != len(trajectory):
            raise InputError(f"{times}: {len(times_s)} times for the {len(trajectory)} poses of "
                             f"{path}")
        trajectory = trajectory.with_times(times_s)
    return trajectory


__all__ = ["READERS", "Trajectory", "read_times", "read_trajectory", "write_poses"]
