"""The objects users hold, as a :class:`~smokeclean.cloud.Cloud` and back.

:func:`as_cloud` takes a Cloud, an (N, 3) or (N, 4) array (x y z, then intensity), a numpy
structured array, a mapping of arrays (``x``, ``y``, ``z`` or ``positions``, plus fields) or an
Open3D ``PointCloud`` (legacy or tensor); :func:`like` gives a Cloud back in the kind and layout
of such an object. Every field keeps its dtype and nothing is reordered, so the clean and smoke
sides of a run come back as two parts of what was given. Open3D is imported only for Open3D
objects.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError
from smokeclean.interop import arrays

EXPECTED = ("a smokeclean.Cloud, an (N, 3) or (N, 4) array (x y z [intensity]), a numpy "
            "structured array, a dict of arrays (x, y, z or positions, plus fields) or an Open3D "
            "PointCloud (legacy or tensor)")


def _is_open3d(obj) -> bool:
    module = obj.__module__ if isinstance(obj, type) else type(obj).__module__
    return module.partition(".")[0] == "open3d"


def is_legacy_open3d(obj) -> bool:
    """True for an ``open3d.geometry.PointCloud`` (which holds no intensity)."""
    if not _is_open3d(obj):
        return False
    from smokeclean._open3d import open3d  # imported already: ``obj`` is one of its objects

    return isinstance(obj, open3d().geometry.PointCloud)


def as_cloud(obj) -> Cloud:
    """``obj`` as a Cloud (see the module docstring); an InputError naming what is expected
    for anything else."""
    if isinstance(obj, Cloud):
        return obj
    if _is_open3d(obj):
        from smokeclean.interop.o3d import from_open3d

        return from_open3d(obj)
    if isinstance(obj, np.ndarray):
        return arrays.from_structured(obj) if obj.dtype.names else arrays.from_columns(obj)
    if isinstance(obj, Mapping):
        return arrays.from_mapping(obj)
    raise InputError(f"expected {EXPECTED}; got {type(obj).__name__}")


def like(cloud: Cloud, kind):
    """``cloud`` as ``kind``: an object of one of the kinds :func:`as_cloud` takes gives the same
    kind and layout back (the same columns, structured dtype, keys or Open3D type); a type gives
    ``Cloud``, ``numpy.ndarray`` (structured, every field), ``dict`` (every field) or the Open3D
    type."""
    if kind is Cloud or isinstance(kind, Cloud):
        return cloud
    if _is_open3d(kind):
        from smokeclean.interop.o3d import to_open3d_like

        return to_open3d_like(cloud, kind)
    if kind is np.ndarray:
        return arrays.to_structured(cloud)
    if kind is dict:
        return dict(cloud.fields)
    if isinstance(kind, np.ndarray):
        return arrays.structured_like(cloud, kind) if kind.dtype.names else \
            arrays.columns_like(cloud, kind)
    if isinstance(kind, Mapping):
        return arrays.mapping_like(cloud, kind)
    raise InputError(f"cannot give a cloud back as {getattr(kind, '__name__', type(kind).__name__)}"
                     f"; give {EXPECTED}, or one of the types Cloud, numpy.ndarray, dict")


__all__ = ["EXPECTED", "as_cloud", "is_legacy_open3d", "like"]
