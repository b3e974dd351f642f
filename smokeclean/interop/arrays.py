"""numpy arrays and mappings of arrays as a Cloud, and back in the same layout.

* an (N, 3) or (N, 4) array of numbers: the columns x, y, z and, for four, intensity, each a
  field of the array's dtype (KITTI's float32 x y z intensity is the common case);
* a structured array: one field per name, subarray names as (N, k) fields; an organised (H, W)
  array is read row by row (row-major), as PCL and ROS order points;
* a mapping of arrays: ``x``, ``y``, ``z`` or ``positions`` (N, 3), plus any per-point fields.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError

COLUMNS = ("x", "y", "z", "intensity")


def _is_number_array(values: np.ndarray) -> bool:
    return values.dtype.kind in "fiu"


def from_columns(points: np.ndarray) -> Cloud:
    """An (N, 3) or (N, 4) array: x y z [intensity], each column a field of the array's dtype."""
    if points.ndim != 2 or points.shape[1] not in (3, 4) or not _is_number_array(points):
        raise InputError(f"an array of points must be (N, 3) or (N, 4) numbers (x y z "
                         f"[intensity]); got shape {points.shape} of {points.dtype}; name more "
                         "columns with a structured array or a dict of arrays")
    return Cloud({name: np.ascontiguousarray(points[:, i])
                  for i, name in enumerate(COLUMNS[:points.shape[1]])})


def columns_like(cloud: Cloud, example: np.ndarray) -> np.ndarray:
    """``cloud`` as an array with the columns and dtype of ``example`` ((N, 3) or (N, 4))."""
    if example.ndim != 2 or example.shape[1] not in (3, 4):
        raise InputError(f"cannot give a cloud back as an array of shape {example.shape}; "
                         "give an (N, 3) or (N, 4) array, a structured array or numpy.ndarray")
    names = COLUMNS[:example.shape[1]]
    columns = [cloud.field(name, "the array has this column") for name in names]
    return np.column_stack(columns).astype(example.dtype, copy=False).reshape(-1, len(names))


def from_structured(points: np.ndarray) -> Cloud:
    """A structured array: every name a field (subarrays as (N, k) fields)."""
    points = points.reshape(-1)
    nested = [name for name in points.dtype.names if points.dtype[name].names]
    if nested:
        raise InputError(f"structured field {nested[0]!r} is itself structured; flatten it into "
                         "fields of numbers")
    return Cloud({name: np.ascontiguousarray(points[name]) for name in points.dtype.names})


def to_structured(cloud: Cloud) -> np.ndarray:
    """A structured array of every field, in order, each of its own dtype and shape."""
    dtype = np.dtype([(name, values.dtype, values.shape[1:])
                      for name, values in cloud.fields.items()])
    out = np.empty(len(cloud), dtype)
    for name, values in cloud.fields.items():
        out[name] = values
    return out


def structured_like(cloud: Cloud, example: np.ndarray) -> np.ndarray:
    """``cloud`` as a structured array of ``example``'s dtype."""
    out = np.empty(len(cloud), example.dtype)
    for name in example.dtype.names:
        out[name] = cloud.field(name, "the structured array has this field")
    return out


def from_mapping(fields: Mapping) -> Cloud:
    """``{"x": ..., "y": ..., "z": ...}`` or ``{"positions": (N, 3), ...}`` plus fields."""
    bad_keys = [key for key in fields if not isinstance(key, str)]
    if bad_keys:
        raise InputError(f"a dict of arrays needs field names as keys; got {bad_keys[0]!r}")
    arrays = {key: np.asarray(values) for key, values in fields.items()}
    scalars = [key for key, values in arrays.items() if values.ndim == 0]
    if scalars:
        raise InputError(f"field {scalars[0]!r} is one value; every field holds one value per "
                         "point")
    if "positions" in arrays:
        if any(axis in arrays for axis in "xyz"):
            raise InputError("a dict of arrays gives either positions or x, y, z, not both")
        positions = arrays.pop("positions")
        if positions.ndim != 2 or positions.shape[1] != 3 or not _is_number_array(positions):
            raise InputError(f"positions must be an (N, 3) array of numbers; got shape "
                             f"{positions.shape} of {positions.dtype}")
        arrays = {**{a: np.ascontiguousarray(positions[:, i]) for i, a in enumerate("xyz")},
                  **arrays}
    return Cloud(arrays)


def mapping_like(cloud: Cloud, example: Mapping) -> dict[str, np.ndarray]:
    """``cloud`` as a dict with ``example``'s keys (``positions`` as (N, 3) of its dtype)."""
    out = {}
    for key in example:
        if key == "positions":
            dtype = np.asarray(example[key]).dtype
            out[key] = np.column_stack([cloud.fields[a] for a in "xyz"]).astype(
                dtype, copy=False).reshape(-1, 3)
        else:
            out[key] = cloud.field(key, "the dict has this key")
    return out
