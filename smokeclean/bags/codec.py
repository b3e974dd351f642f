"""PointCloud2 messages to Clouds and back, on the message objects rosbags deserialises.

* **PointCloud2 -> Cloud.** Every PointField becomes a field of the same name and numpy dtype
  (INT8..FLOAT64 -> int8..float64) in native byte order, ``count`` k > 1 as an (N, k) array;
  ``point_step``, ``row_step`` and padding between fields are respected, ``is_bigendian`` is
  honoured. An organised cloud (height > 1) keeps ``width``/``height`` and its no-return pixels
  as they are (NaN or (0, 0, 0)).
* **Cloud -> PointCloud2.** A written cloud has the PointFields of the message it replaces
  (names, offsets, datatypes, counts, ``point_step``, endianness; padding bytes are 0); fields of
  the cloud that the layout does not name are not written. It is one row (height 1) unless it
  holds every point of the organised message it replaces (in their order), which keeps the
  message's grid; ``is_dense`` is true when every x, y, z is finite.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, MissingFieldError, OutputError

# PointField datatype -> numpy type code (sensor_msgs/PointField INT8 = 1 .. FLOAT64 = 8).
_DATATYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def stamp_ns(stamp: object) -> int:
    """A ROS time (sec, nanosec) in nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def point_dtype(message: object, where: str) -> np.dtype:
    """The structured dtype of one point: each PointField at its offset, itemsize point_step."""
    order = ">" if message.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for point_field in message.fields:
        name, count = point_field.name, point_field.count
        if point_field.datatype not in _DATATYPES:
            raise InputError(f"{where}: field {name!r} has datatype {point_field.datatype}; "
                             f"PointField datatypes are 1 (INT8) to 8 (FLOAT64)")
        if count < 1 or not name or name in names:
            problem = "count 0" if count < 1 else "no name" if not name else "a repeated name"
            raise InputError(f"{where}: PointField {name!r} has {problem}; the message is "
                             f"malformed")
        scalar = np.dtype(order + _DATATYPES[point_field.datatype])
        if point_field.offset + scalar.itemsize * count > message.point_step:
            raise InputError(f"{where}: field {name!r} ends beyond point_step "
                             f"{message.point_step}; the message is malformed")
        names.append(name)
        formats.append(scalar if count == 1 else (scalar, (count,)))
        offsets.append(point_field.offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": message.point_step})


def decode(message: object, where: str) -> Cloud:
    """The points of a PointCloud2 message, every field in native byte order."""
    dtype = point_dtype(message, where)
    missing = [axis for axis in "xyz" if axis not in dtype.names]
    if missing:
        raise MissingFieldError(missing[0], list(dtype.names),
                                f"{where}: a scan needs x, y and z fields")
    height, width = message.height, message.width
    row_bytes = width * message.point_step
    row_step = message.row_step if height > 1 else row_bytes  # one row: row_step is not needed
    data = np.asarray(message.data, dtype=np.uint8)
    if height * width == 0:
        points = np.zeros(0, dtype)
    elif row_step < row_bytes or len(data) < (height - 1) * row_step + row_bytes:
        raise InputError(f"{where}: {len(data)} data bytes with row_step {message.row_step} do "
                         f"not hold {height} x {width} points of {message.point_step} bytes; "
                         f"the message is truncated")
    else:
        rows = np.lib.stride_tricks.as_strided(data, (height, row_bytes), (row_step, 1))
        points = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    fields = {name: points[name].astype(points[name].dtype.newbyteorder("="))
              for name in dtype.names}
    organised = height > 1
    return Cloud(fields, width if organised else None, height if organised else None)


def _grid(cloud: Cloud, message: object) -> tuple[int, int]:
    """(height, width) to write: the message's grid when the cloud holds all its points (as
    the partition of an organised scan does when nothing was removed), else one row."""
    count = len(cloud)
    if count and message.height > 1 and message.height * message.width == count:
        return message.height, message.width
    return 1, count


def encode(template: object, cloud: Cloud, where: str) -> object:
    """``template`` (a PointCloud2 message) holding ``cloud`` in the template's field layout."""
    dtype = point_dtype(template, where)
    points = np.zeros(len(cloud), dtype)
    for name in dtype.names:
        values = np.asarray(cloud.field(name, f"{where}: the message layout needs it"))
        target = dtype.fields[name][0]
        if values.shape != (len(cloud), *target.shape) or not np.can_cast(
                values.dtype, target.base, casting="same_kind"):
            raise OutputError(f"{where}: field {name!r} is {values.dtype} {values.shape}; the "
                              f"message layout holds {target.base} "
                              f"{(len(cloud), *target.shape)}")
        points[name] = values
    height, width = _grid(cloud, template)
    dense = all(np.isfinite(cloud.fields[axis]).all() for axis in "xyz")
    return dataclasses.replace(template, height=height, width=width,
                               row_step=width * template.point_step,
                               data=points.view(np.uint8).reshape(-1), is_dense=bool(dense))
