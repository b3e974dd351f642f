"""Open3D point clouds as a Cloud and back.

A tensor ``o3d.t.geometry.PointCloud``: ``positions`` become x, y, z (with their dtype), every
other attribute a field of its dtype, (N, 1) as (N,) and (N, k) as it is, in the order of their
names (Open3D keeps no order). Back: ``positions``
(N, 3) of x, y and z's dtype (float64 when they differ or are not floats) and every other field,
(N,) as (N, 1), the shape Open3D's readers give and its writers need.

A legacy ``o3d.geometry.PointCloud`` holds points (float64) and optionally colors, normals
(N, 3) and covariances (N, 3, 3): they become x, y, z and fields of those names. It holds no
intensity and no other field: converting a cloud with more fields to legacy is an InputError
unless ``drop_fields=True``.
"""

from __future__ import annotations

import numpy as np

from smokeclean._open3d import open3d
from smokeclean.cloud import Cloud
from smokeclean.errors import EmptyCloudError, InputError

LEGACY_FIELDS = ("colors", "normals", "covariances")


def from_open3d(pcd) -> Cloud:
    """A Cloud of an Open3D ``PointCloud``, legacy or tensor, with every attribute."""
    o3d = open3d()
    if isinstance(pcd, o3d.t.geometry.PointCloud):
        return _from_tensor(pcd)
    if isinstance(pcd, o3d.geometry.PointCloud):
        return _from_legacy(pcd)
    raise InputError(f"expected an Open3D PointCloud (open3d.geometry or open3d.t.geometry); "
                     f"got an Open3D {type(pcd).__name__}")


def _from_tensor(pcd) -> Cloud:
    names = sorted(pcd.point)
    if "positions" not in names:
        raise EmptyCloudError("the Open3D cloud holds no points (it has no positions)")
    positions = pcd.point["positions"].cpu().numpy()
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise InputError(f"the Open3D cloud's positions have shape {positions.shape}; "
                         "expected (N, 3)")
    clash = sorted(set(names) & set("xyz"))
    if clash:
        raise InputError(f"the Open3D cloud has an attribute {clash[0]!r} beside its positions; "
                         "rename it")
    fields = {a: positions[:, i].copy() for i, a in enumerate("xyz")}
    for name in names:
        if name != "positions":
            values = pcd.point[name].cpu().numpy()
            fields[name] = (values[:, 0] if values.ndim == 2 and values.shape[1] == 1
                            else values).copy()
    return Cloud(fields)


def _from_legacy(pcd) -> Cloud:
    points = np.asarray(pcd.points)
    fields = {a: points[:, i].copy() for i, a in enumerate("xyz")}
    present = {"colors": pcd.has_colors(), "normals": pcd.has_normals(),
               "covariances": pcd.has_covariances()}
    for name in LEGACY_FIELDS:
        if present[name]:
            fields[name] = np.array(getattr(pcd, name))
    return Cloud(fields)


def to_open3d(cloud, legacy: bool = False, drop_fields: bool = False):
    """An Open3D tensor ``PointCloud`` of ``cloud`` (anything :func:`smokeclean.as_cloud`
    takes) with every field, or with ``legacy=True`` a legacy one (see the module docstring)."""
    from smokeclean.interop import as_cloud

    cloud = as_cloud(cloud)
    return _to_legacy(cloud, drop_fields) if legacy else _to_tensor(cloud)


def to_open3d_like(cloud: Cloud, kind):
    """``cloud`` as the Open3D type of ``kind`` (a legacy or tensor PointCloud or its type)."""
    o3d = open3d()
    for cls, legacy in ((o3d.geometry.PointCloud, True), (o3d.t.geometry.PointCloud, False)):
        if kind is cls or isinstance(kind, cls):
            return to_open3d(cloud, legacy=legacy)
    name = kind.__name__ if isinstance(kind, type) else type(kind).__name__
    raise InputError(f"cannot give a cloud back as an Open3D {name}; give a PointCloud")


def _positions(cloud: Cloud) -> np.ndarray:
    dtypes = {cloud.fields[a].dtype for a in "xyz"}
    dtype = dtypes.pop() if len(dtypes) == 1 else np.dtype(np.float64)
    dtype = dtype if dtype in (np.float32, np.float64) else np.dtype(np.float64)
    return np.column_stack([cloud.fields[a] for a in "xyz"]).astype(dtype).reshape(-1, 3)


def _to_tensor(cloud: Cloud):
    o3d = open3d()
    pcd = o3d.t.geometry.PointCloud()
    pcd.point["positions"] = o3d.core.Tensor(_positions(cloud))
    for name, values in cloud.fields.items():
        if name in ("x", "y", "z"):
            continue
        if name == "positions":
            raise InputError("the cloud has a field called positions, the name Open3D gives x, "
                             "y, z; rename it")
        values = values.reshape(len(cloud), 1) if values.ndim == 1 else values
        try:
            pcd.point[name] = o3d.core.Tensor(np.ascontiguousarray(values))
        except RuntimeError:
            raise InputError(f"field {name!r} has dtype {values.dtype}, which Open3D cannot "
                             "hold; convert it") from None
    return pcd


def _to_legacy(cloud: Cloud, drop_fields: bool):
    o3d = open3d()
    others = [n for n in cloud.field_names if n not in ("x", "y", "z", *LEGACY_FIELDS)]
    if others and not drop_fields:
        raise InputError(f"a legacy Open3D PointCloud holds points, colors, normals and "
                         f"covariances only, not {', '.join(others)}; convert to the tensor "
                         "cloud (legacy=False) or pass drop_fields=True")
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(cloud.positions)
    for name in LEGACY_FIELDS:
        if not cloud.has(name):
            continue
        values = cloud.fields[name]
        shape = (len(cloud), 3, 3) if name == "covariances" else (len(cloud), 3)
        if values.shape != shape:
            raise InputError(f"field {name!r} has shape {values.shape}; a legacy Open3D "
                             f"PointCloud's {name} are {shape}")
        if name == "colors" and values.dtype.kind in "iu":  # 0..255 (or 65535) to 0..1
            values = values / np.iinfo(values.dtype).max
        vector = o3d.utility.Matrix3dVector if name == "covariances" else \
            o3d.utility.Vector3dVector
        setattr(pcd, name, vector(np.ascontiguousarray(values, dtype=np.float64)))
    return pcd
