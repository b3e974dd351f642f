"""KITTI Velodyne ``.bin`` scans: little-endian float32 ``x y z intensity`` records, no header.

Having no header, a 0-byte file is a valid scan of 0 points.

The format holds exactly those four fields. Writing a cloud with other fields raises OutputError
(nothing is dropped silently) unless ``drop_fields=True``; x, y, z and intensity are stored as
float32 whatever their dtype.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, MissingFieldError, OutputError
from smokeclean.io.atomic import atomic_path

FIELDS = ("x", "y", "z", "intensity")
_RECORD = 16  # four float32


def read(path: str | os.PathLike) -> Cloud:
    """Read a KITTI ``.bin`` scan into a Cloud with float32 x, y, z and intensity."""
    path = Path(path)
    size = path.stat().st_size
    if size % _RECORD:
        raise InputError(f"{path}: {size} bytes is not a multiple of 16 (4 float32 per point: "
                         f"x y z intensity); the file is truncated or not a KITTI .bin scan")
    data = np.fromfile(path, dtype="<f4").reshape(-1, 4)
    return Cloud({name: np.ascontiguousarray(data[:, i]) for i, name in enumerate(FIELDS)})


def check(cloud: Cloud, path: str | os.PathLike, *, drop_fields: bool = False) -> None:
    """Raise the error :func:`write` would for ``cloud``, without writing."""
    if "intensity" not in cloud.fields:
        raise MissingFieldError("intensity", cloud.field_names,
                                f"{path}: a KITTI .bin scan stores x y z intensity")
    extra = [name for name in cloud.fields if name not in FIELDS]
    if extra and not drop_fields:
        raise OutputError(f"{path}: KITTI .bin holds only x y z intensity and cannot hold "
                          f"{', '.join(extra)}; save as .pcd to keep them, or pass "
                          f"drop_fields=True")
    for name in FIELDS:
        if np.asarray(cloud.fields[name]).ndim != 1:
            raise OutputError(f"{path}: field {name!r} has shape {cloud.fields[name].shape}; "
                              f"KITTI .bin needs one value per point")


def write(cloud: Cloud, path: str | os.PathLike, *, drop_fields: bool = False) -> Path:
    """Write ``cloud`` as a KITTI ``.bin`` scan (atomically) and return the path.

    Needs an ``intensity`` field (MissingFieldError otherwise). Fields other than x, y, z and
    intensity raise OutputError unless ``drop_fields`` is True.
    """
    path = Path(path)
    check(cloud, path, drop_fields=drop_fields)
    data = np.empty((len(cloud), 4), dtype="<f4")
    for i, name in enumerate(FIELDS):
        data[:, i] = cloud.fields[name]
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data.tobytes())
    return path
