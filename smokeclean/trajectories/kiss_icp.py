"""KISS-ICP's ``<sequence>_poses.npy``: an (N, 4, 4) float64 array of sensor-to-world poses, one
per scan, no times (they come from a ``times.txt``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smokeclean.errors import InputError
from smokeclean.trajectories.trajectory import Trajectory


def read_npy_poses(path: Path) -> Trajectory:
    """The poses of a ``.npy`` file holding an (N, 4, 4) array with last rows [0, 0, 0, 1]."""
    try:
        poses = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: not a NumPy array file ({error}); give KISS-ICP's "
                         "_poses.npy, or a TUM or KITTI trajectory") from None
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or poses.dtype.kind not in "fiu":
        raise InputError(f"{path}: holds a {poses.dtype} array of shape {poses.shape}; poses "
                         "are (N, 4, 4) numbers, as KISS-ICP saves them")
    poses = poses.astype(np.float64)
    bad = ~np.isfinite(poses).all(axis=(1, 2)) | \
        ~np.all(np.isclose(poses[:, 3], [0, 0, 0, 1]), axis=1)
    if bad.any():
        raise InputError(f"{path}: pose {int(np.flatnonzero(bad)[0])} is not finite or its "
                         "last row is not [0, 0, 0, 1]")
    return Trajectory(poses)
