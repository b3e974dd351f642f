"""LIO-SAM's ``transformations.pcd``: one point per key pose with fields
``x y z intensity roll pitch yaw time``, the rotation R = Rz(yaw) Ry(pitch) Rx(roll) (PCL's
``getTransformation``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smokeclean.errors import InputError
from smokeclean.trajectories.trajectory import Trajectory

LIOSAM_FIELDS = ("x", "y", "z", "roll", "pitch", "yaw")


def rpy_matrices(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations Rz(yaw) Ry(pitch) Rx(roll), angles in radians."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    return np.stack([
        np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
        np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
        np.stack([-sp, cp * sr, cp * cr], -1)], axis=-2)


def read_liosam_transformations(path: Path) -> Trajectory:
    """LIO-SAM's key poses (see the module docstring)."""
    from smokeclean.io import load

    cloud = load(path)
    missing = [name for name in LIOSAM_FIELDS if not cloud.has(name)]
    if missing:
        raise InputError(f"{path}: not a LIO-SAM transformations.pcd (no {', '.join(missing)} "
                         "fields); give a TUM or KITTI trajectory instead")
    values = {name: cloud.column(name).astype(np.float64) for name in cloud.fields}
    if not all(np.isfinite(values[name]).all() for name in LIOSAM_FIELDS):
        raise InputError(f"{path}: a pose holds NaN or infinite values")
    poses = np.tile(np.eye(4), (len(cloud), 1, 1))
    poses[:, :3, :3] = rpy_matrices(values["roll"], values["pitch"], values["yaw"])
    poses[:, :3, 3] = np.column_stack([values["x"], values["y"], values["z"]])
    trajectory = Trajectory(poses)
    return trajectory.with_times(values["time"]) if "time" in values else trajectory
