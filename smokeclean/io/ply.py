"""PLY files: the ``vertex`` element as a point cloud, read and written with plain numpy.

Reads ``ascii``, ``binary_little_endian`` and ``binary_big_endian``. Every scalar vertex property
becomes a field with its own dtype (``char``/``uchar``/``short``/``ushort``/``int``/``uint``/
``float``/``double`` and the ``int8``/``uint8``/.../``float64`` aliases).

Limits, decided here:

* List properties inside ``vertex`` are refused (a point cloud has one value per property).
* Elements before ``vertex`` are skipped when all their properties are scalar; elements after it
  (faces, edges) are ignored. The vertex data itself must be complete: a header that declares more
  vertices than the file holds is an error, never a cloud of uninitialised points.
* The writer writes ``binary_little_endian`` (or ``ascii``, with the shortest decimal form of
  every float that reads back to the same value) with every field, in types Open3D's tensor
  reader reads: ``uint8``, ``uint16``, ``int32``, ``float32`` and ``float64`` (Open3D 0.20 skips
  ``char``/``int8``, ``short``/``int16``, ``ushort`` and ``uint``/``uint32`` properties with a
  warning). Other dtypes are stored in the first of these that holds every value exactly: bool as
  ``uint8``; int8 and int16 as ``int32``; uint32, int64 and uint64 as ``int32`` when every value
  fits, else ``float64`` (exact up to 2**53), else OutputError (use PCD). A header comment
  ``comment smokeclean dtype <name> <dtype>`` records the original dtype, and the reader gives it
  back when the stored values convert to it exactly. Multi-column (N, k) fields are refused with
  OutputError pointing to PCD: PLY has no per-property count, and splitting them into
  ``name_0..`` would not read back as the same cloud.
* PLY holds no organised grid (width/height) and no viewpoint; those are not written.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, MissingFieldError, OutputError
from smokeclean.io.atomic import atomic_path
from smokeclean.io.pcd import read_ascii_table, write_ascii_table

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
# What the writer stores, by the names Open3D's tensor reader reads (it skips char/int8,
# short/int16, ushort and uint/uint32 properties).
_WRITE_NAMES = {"u1": "uint8", "u2": "uint16", "i4": "int32", "f4": "float32", "f8": "float64"}
# The header comment that records a field's dtype when it was stored in another type.
_DTYPE_COMMENT = "smokeclean dtype"
# Dtypes the reader gives back from that comment.
_RESTORABLE = {"bool", "int8", "int16", "uint32", "int64", "uint64"}
# Integers float64 holds exactly.
_EXACT_FLOAT_INT = 2**53
_FORMATS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}
DATA_MODES = ("binary", "ascii")
_MAX_HEADER_LINES = 4096
_MAX_LINE = 1 << 16


class _Element:
    def __init__(self, name: str, count: int) -> None:
        self.name = name
        self.count = count
        self.properties: list[tuple[str, str]] = []  # (name, numpy code) or (name, "list")


def _read_header(f, name: str) -> tuple[str, list[_Element], int, int, dict[str, str]]:
    """Return (format, elements, data offset, number of header lines, the dtypes recorded in
    ``comment smokeclean dtype <name> <dtype>`` lines)."""
    first = f.readline(8)
    if first.rstrip(b"\r\n") != b"ply":
        raise InputError(f"{name}: not a PLY file (it does not start with 'ply'); "
                         f"give a .ply point cloud")
    offset = len(first)
    fmt = None
    elements: list[_Element] = []
    dtypes: dict[str, str] = {}
    for number in range(2, _MAX_HEADER_LINES + 1):
        raw = f.readline(_MAX_LINE)
        if not raw:
            break
        offset += len(raw)
        text = raw.decode("latin-1").strip()
        words = text.split()
        if words[:3] == ["comment", *_DTYPE_COMMENT.split()] and len(words) == 5:
            dtypes[words[3]] = words[4]
        if not words or words[0] in ("comment", "obj_info"):
            continue
        key = words[0]
        if key == "end_header":
            if fmt is None:
                raise InputError(f"{name}: PLY header has no 'format' line; add "
                                 f"'format binary_little_endian 1.0'")
            return fmt, elements, offset, number, dtypes
        if key == "format":
            if len(words) < 2 or words[1] not in _FORMATS:
                raise InputError(f"{name}: PLY format {text[7:40]!r} is unknown; expected ascii, "
                                 f"binary_little_endian or binary_big_endian")
            fmt = words[1]
        elif key == "element":
            try:
                count = int(words[2])
                if count < 0 or len(words) != 3:
                    raise ValueError
            except (ValueError, IndexError):
                raise InputError(f"{name}: PLY header line {number} is malformed: {text[:60]!r}; "
                                 f"expected 'element <name> <count>'") from None
            elements.append(_Element(words[1], count))
        elif key == "property":
            if not elements:
                raise InputError(f"{name}: PLY header line {number} has a property before any "
                                 f"element; the header is malformed")
            element = elements[-1]
            if words[-1] in (p for p, _ in element.properties):
                raise InputError(f"{name}: PLY element {element.name!r} names property "
                                 f"{words[-1]!r} twice (line {number}); property names must be "
                                 f"unique")
            if len(words) == 5 and words[1] == "list":
                element.properties.append((words[4], "list"))
            elif len(words) == 3 and words[1] in _TYPES:
                element.properties.append((words[2], _TYPES[words[1]]))
            else:
                raise InputError(f"{name}: PLY header line {number} has an unknown property "
                                 f"{text[:60]!r}; types are {' '.join(sorted(_TYPES))}")
        else:
            raise InputError(f"{name}: unknown PLY header line {number}: {text[:60]!r}")
    raise InputError(f"{name}: PLY header has no end_header line; the file is truncated or not "
                     f"a PLY file")


def read(path: str | os.PathLike) -> Cloud:
    """Read the ``vertex`` element of a PLY file into a :class:`Cloud`."""
    path = Path(path)
    name = str(path)
    with open(path, "rb") as f:
        fmt, elements, data_offset, header_lines, dtypes = _read_header(f, name)
        index = next((i for i, e in enumerate(elements) if e.name == "vertex"), None)
        if index is None:
            raise InputError(f"{name}: PLY file has no 'vertex' element; it holds no points")
        vertex = elements[index]
        names = [p for p, _ in vertex.properties]
        lists = [p for p, code in vertex.properties if code == "list"]
        if lists:
            raise InputError(f"{name}: vertex property {lists[0]!r} is a list; smokeclean reads "
                             f"scalar vertex properties only")
        for axis in "xyz":
            if axis not in names:
                raise MissingFieldError(axis, names, f"{name} needs x, y and z vertex properties")
        for before in elements[:index]:
            if any(code == "list" for _, code in before.properties):
                raise InputError(f"{name}: element {before.name!r} comes before 'vertex' and has "
                                 f"list properties; put the vertex element first")
        n = vertex.count
        available = os.fstat(f.fileno()).st_size - data_offset
        if fmt == "ascii":
            skip = sum(e.count for e in elements[:index])
            fields = _read_ascii(f, vertex, n, skip, header_lines, name)
        else:
            order = _FORMATS[fmt]
            skip = sum(e.count * _record(e, order).itemsize for e in elements[:index])
            record = _record(vertex, order)
            need = n * record.itemsize
            if available - skip < need:
                raise InputError(f"{name}: header declares {n} vertices ({need} bytes) but the "
                                 f"file holds {max(available - skip, 0)} bytes of vertex data; "
                                 f"the file is truncated")
            f.seek(data_offset + skip)
            buf = bytearray(need)
            f.readinto(buf)
            records = np.frombuffer(buf, dtype=record, count=n)
            fields = {p: records[p].astype(records.dtype[p].newbyteorder("="))
                      for p in names}
    return Cloud({p: _restore(values, dtypes.get(p)) for p, values in fields.items()})


def _restore(values: np.ndarray, dtype: str | None) -> np.ndarray:
    """``values`` as the dtype the writer recorded for them, when they convert to it exactly
    (a file edited by another tool may hold values that no longer do: then as stored)."""
    if dtype not in _RESTORABLE:
        return values
    with np.errstate(invalid="ignore"):
        restored = values.astype(dtype)
    return restored if np.array_equal(restored.astype(values.dtype), values) else values


def _record(element: _Element, order: str) -> np.dtype:
    return np.dtype([(p, order + code) for p, code in element.properties])


def _read_ascii(f, vertex: _Element, n: int, skip: int, header_lines: int, name: str) -> dict:
    text = f.read().decode("latin-1")
    if skip and text.count("\n") < skip:  # one line per element before the vertex rows
        raise InputError(f"{name}: PLY ascii data ends before the vertex rows; "
                         f"the file is truncated")
    lines = text.split("\n", skip) if skip else [text]
    record = _record(vertex, "")
    columns = [(p, np.dtype(code), 1) for p, code in vertex.properties]
    table = read_ascii_table(lines[-1], record, columns, name, header_lines + skip + 1,
                             rows=n, exact=False)
    return {p: np.ascontiguousarray(table[p]) for p in record.names}


def write(cloud: Cloud, path: str | os.PathLike, *, data: str = "binary") -> Path:
    """Write ``cloud`` as PLY (atomically) and return the path.

    ``data`` is ``"binary"`` (binary little-endian, the default) or ``"ascii"``.
    Raises OutputError for a field PLY cannot hold: (N, k) fields, integers beyond 2**53 that do
    not fit 32 bits, other dtypes (float16, complex, strings), names that are empty or have spaces.
    """
    path = Path(path)
    if data not in DATA_MODES:
        raise OutputError(f"{path}: PLY data mode {data!r} is unknown; use one of "
                          f"{', '.join(DATA_MODES)}")
    props = _properties(cloud, path)
    n = len(cloud)
    fmt = "binary_little_endian" if data == "binary" else "ascii"
    header = ["ply", f"format {fmt} 1.0"]
    header += [f"comment {_DTYPE_COMMENT} {p} {cloud.fields[p].dtype.name}"
               for p, v in props.items() if v.dtype.name != cloud.fields[p].dtype.name]
    header.append(f"element vertex {n}")
    header += [f"property {_WRITE_NAMES[v.dtype.str[1:]]} {p}" for p, v in props.items()]
    header.append("end_header")
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        if data == "ascii":
            write_ascii_table(f, props)
        else:
            records = np.empty(n, dtype=[(p, "<" + v.dtype.str[1:]) for p, v in props.items()])
            for p, v in props.items():
                records[p] = v
            f.write(records.tobytes())
    return path


def check(cloud: Cloud, path: str | os.PathLike) -> None:
    """Raise the OutputError :func:`write` would for ``cloud``, without writing."""
    _properties(cloud, Path(path))


def _properties(cloud: Cloud, path: Path) -> dict[str, np.ndarray]:
    """Property name -> values in a dtype PLY holds, or OutputError."""
    props = {}
    for field, values in cloud.fields.items():
        values = np.asarray(values)
        if not field or any(c.isspace() for c in field):
            raise OutputError(f"{path}: field name {field!r} cannot be a PLY property name; "
                              f"rename the field")
        if values.ndim != 1:
            raise OutputError(f"{path}: field {field!r} has shape {values.shape}; PLY holds one "
                              f"value per property, save as .pcd to keep multi-column fields")
        props[field] = _narrow(values, field, path)
    return props


def _narrow(values: np.ndarray, field: str, path: Path) -> np.ndarray:
    """``values`` in a type Open3D reads that holds every value exactly, or OutputError."""
    code = values.dtype.str[1:]
    if code in _WRITE_NAMES:
        return values
    if values.dtype == np.bool_:
        return values.astype(np.uint8)
    if code in ("i1", "i2"):
        return values.astype(np.int32)
    if values.dtype.kind not in "iu":
        raise OutputError(f"{path}: field {field!r} has dtype {values.dtype}, which PLY cannot "
                          f"hold; convert it or save as .pcd")
    lo = int(values.min()) if len(values) else 0
    hi = int(values.max()) if len(values) else 0
    if -(2**31) <= lo and hi < 2**31:
        return values.astype(np.int32)
    if -_EXACT_FLOAT_INT <= lo and hi <= _EXACT_FLOAT_INT:
        return values.astype(np.float64)
    raise OutputError(f"{path}: field {field!r} holds {values.dtype} values in [{lo}, {hi}] "
                      f"that PLY's types cannot hold exactly; save as .pcd")
