"""PCD (Point Cloud Library) files: a plain numpy reader and writer.

Reads ``DATA ascii``, ``binary`` and ``binary_compressed`` (LZF, decompressed here in pure Python),
``VERSION`` .7 and older headers (missing ``COUNT``/``WIDTH``/``HEIGHT``/``VIEWPOINT`` take their
defaults). Every ``TYPE``/``SIZE`` pair I1..I8, U1..U8, F2, F4, F8 maps to the matching numpy dtype;
a field with ``COUNT`` k > 1 becomes an (N, k) array.

Decisions:

* PCL's padding fields, named ``_``, are dropped on read; a field called ``_`` is refused on write.
* NaN points and (0, 0, 0) points are returned as they are: the pipeline decides about them.
* The header is checked before anything is allocated: ``POINTS`` must equal ``WIDTH * HEIGHT`` and
  the file must hold the bytes the header announces, so a header declaring 10**12 points in a
  1 kB file fails at once.
* An organised cloud (``HEIGHT`` > 1) keeps ``width`` and ``height``; ``VIEWPOINT`` is kept.
* The writer stores every field with its dtype (bool becomes U1), ``COUNT`` from the array's
  second dimension, ``WIDTH``/``HEIGHT`` from the cloud when they multiply to N (else N x 1).
  ``data="ascii"`` writes the shortest decimal form that reads back to the same float, so ascii
  round trips are exact.
"""

from __future__ import annotations

import io
import itertools
import os
import struct
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, OutputError
from smokeclean.io.atomic import atomic_path

DATA_MODES = ("binary", "binary_compressed", "ascii")

_KEYWORDS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT",
             "POINTS", "DATA")
_MAX_HEADER_LINES = 256
_MAX_LINE = 1 << 16
_MAX_POINT_BYTES = 2**31 - 1  # numpy's limit for one record
_DEFAULT_VIEWPOINT = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
_PAD = "_"

# (TYPE, SIZE) -> little-endian numpy dtype
_DTYPES = {
    ("I", 1): np.dtype("i1"), ("I", 2): np.dtype("<i2"), ("I", 4): np.dtype("<i4"),
    ("I", 8): np.dtype("<i8"),
    ("U", 1): np.dtype("u1"), ("U", 2): np.dtype("<u2"), ("U", 4): np.dtype("<u4"),
    ("U", 8): np.dtype("<u8"),
    ("F", 2): np.dtype("<f2"), ("F", 4): np.dtype("<f4"), ("F", 8): np.dtype("<f8"),
}
_KIND_TO_TYPE = {"i": "I", "u": "U", "f": "F"}


# --------------------------------------------------------------------------------------------
# LZF (liblzf's format, as PCL's binary_compressed uses it)
# --------------------------------------------------------------------------------------------

def lzf_decompress(data: bytes, expected_size: int) -> bytearray:
    """Decompress an LZF stream that must expand to exactly ``expected_size`` bytes.

    Raises ValueError on a corrupt stream (a back-reference before the start, output longer or
    shorter than declared). Literal runs and non-overlapping back-references are appended as
    slices; overlapping ones (runs of a repeated pattern) by repeating the pattern. The loop does
    one iteration per LZF token and nothing per byte.
    """
    data = bytes(data)
    n = len(data)
    out = bytearray()
    ip = 0
    while ip < n:
        ctrl = data[ip]
        ip += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes (a short slice at the end is caught below)
            end = ip + ctrl + 1
            out += data[ip:end]
            ip = end
        else:  # back-reference: length (3 bits, maybe one more byte), offset (13 bits)
            length = ctrl >> 5
            if length == 7:
                if ip >= n:
                    raise ValueError("back-reference cut off at the end of the data")
                length += data[ip]
                ip += 1
            if ip >= n:
                raise ValueError("back-reference cut off at the end of the data")
            op = len(out)
            ref = op - ((ctrl & 0x1F) << 8) - data[ip] - 1
            ip += 1
            length += 2
            if ref < 0:
                raise ValueError(f"back-reference at input byte {ip} points before the start")
            if op > expected_size:
                raise ValueError("stream expands past the declared uncompressed size")
            if ref + length <= op:
                out += out[ref:ref + length]
            else:
                pattern = out[ref:op]
                out += (pattern * (length // len(pattern) + 1))[:length]
    if len(out) != expected_size:
        raise ValueError(f"stream expands to {len(out)} bytes, not the declared {expected_size}")
    return out


def lzf_compress(data: bytes) -> bytes:
    """Compress ``data`` into a valid LZF stream, quickly and without a compiled extension.

    Runs of 31 or more equal bytes (constant fields, zeros: common in column-major PCD data)
    become back-references; everything else is stored as 32-byte literal runs. This trades some
    ratio against liblzf for speed; any LZF decoder (PCL, Open3D) reads the result.
    """
    buf = np.frombuffer(bytes(data), dtype=np.uint8)
    n = buf.size
    if n == 0:
        return b""
    # A run of >= 31 equal bytes covers an aligned 16-byte block of equal bytes: find those
    # blocks with one vectorised comparison, then widen each group of them in Python.
    m = n // 16
    blocks = buf[:m * 16].reshape(m, 16)
    const = np.flatnonzero((blocks == blocks[:, :1]).all(axis=1))
    runs = []
    if const.size:
        values = blocks[const, 0]
        cut = np.flatnonzero((np.diff(const) != 1) | (np.diff(values) != 0)) + 1
        first = const[np.concatenate(([0], cut))]
        last = const[np.concatenate((cut - 1, [const.size - 1]))]
        runs = list(zip((first * 16).tolist(), (last * 16 + 16).tolist()))
    pieces: list[bytes] = []
    literal_from = 0
    for start, end in runs:
        value = buf[start]
        while start > literal_from and buf[start - 1] == value:
            start -= 1
        while end < n and buf[end] == value:
            end += 1
        start += 1  # the run's first byte goes out as a literal; the rest refers back to it
        if start <= literal_from:
            continue
        pieces.append(_literals(buf[literal_from:start]))
        count = end - start
        while count >= 3:
            size = min(count, 264)
            if count - size in (1, 2):  # keep a remainder of >= 3 for the next reference
                size -= 3
            code = size - 2
            pieces.append(bytes((code << 5, 0)) if code < 7 else bytes((7 << 5, code - 7, 0)))
            count -= size
            start += size
        literal_from = start
    pieces.append(_literals(buf[literal_from:]))
    return b"".join(pieces)


def _literals(chunk: np.ndarray) -> bytes:
    """Encode bytes as LZF literal runs of up to 32 bytes each (vectorised)."""
    n = chunk.size
    if n == 0:
        return b""
    full, rest = divmod(n, 32)
    parts = []
    if full:
        block = np.empty((full, 33), dtype=np.uint8)
        block[:, 0] = 31
        block[:, 1:] = chunk[:full * 32].reshape(full, 32)
        parts.append(block.tobytes())
    if rest:
        parts.append(bytes((rest - 1,)) + chunk[full * 32:].tobytes())
    return b"".join(parts)


# --------------------------------------------------------------------------------------------
# Header
# --------------------------------------------------------------------------------------------

class _Header:
    def __init__(self) -> None:
        self.version = ".7"
        self.fields: list[str] = []
        self.sizes: list[int] = []
        self.types: list[str] = []
        self.counts: list[int] = []
        self.width: int | None = None
        self.height: int | None = None
        self.viewpoint: tuple[float, ...] = _DEFAULT_VIEWPOINT
        self.points: int | None = None
        self.data = ""
        self.data_offset = 0  # byte offset of the first data byte
        self.lines = 0  # number of header lines, for ascii line numbers


def _read_header(f, name: str) -> _Header:
    header = _Header()
    seen: set[str] = set()
    offset = 0
    for number in range(1, _MAX_HEADER_LINES + 1):
        raw = f.readline(_MAX_LINE)
        if not raw:
            break
        offset += len(raw)
        if not raw.endswith(b"\n") and len(raw) >= _MAX_LINE:
            raise InputError(f"{name}: not a PCD file (line {number} is longer than "
                             f"{_MAX_LINE} bytes); give a .pcd point cloud")
        text = raw.decode("latin-1").strip()
        if not text or text.startswith("#"):
            continue
        words = text.split()
        key = words[0].upper()
        if key not in _KEYWORDS:
            if not seen:
                raise InputError(f"{name}: not a PCD file (line {number} is not a PCD header "
                                 f"line); give a .pcd point cloud")
            raise InputError(f"{name}: unknown PCD header line {number}: {text[:60]!r}; "
                             f"expected one of {' '.join(_KEYWORDS)}")
        if key in seen:
            raise InputError(f"{name}: PCD header repeats {key} on line {number}; "
                             f"keep one {key} line")
        seen.add(key)
        values = words[1:]
        try:
            _set_header_value(header, key, values)
        except ValueError:
            raise InputError(f"{name}: PCD header line {number} is malformed: {text[:60]!r}; "
                             f"check the {key} values") from None
        if key == "DATA":
            header.data_offset = offset
            header.lines = number
            return header
    if not seen:
        raise InputError(f"{name}: not a PCD file (no PCD header found); give a .pcd point cloud")
    raise InputError(f"{name}: PCD header has no DATA line; the file is not a complete PCD file")


def _set_header_value(header: _Header, key: str, values: list[str]) -> None:
    if key == "VERSION":
        header.version = values[0] if values else ""
    elif key == "FIELDS":
        if not values:
            raise ValueError
        header.fields = values
    elif key == "SIZE":
        header.sizes = [int(v) for v in values]
    elif key == "TYPE":
        header.types = [v.upper() for v in values]
    elif key == "COUNT":
        header.counts = [int(v) for v in values]
    elif key in ("WIDTH", "HEIGHT", "POINTS"):
        if len(values) != 1 or int(values[0]) < 0:
            raise ValueError
        setattr(header, key.lower(), int(values[0]))
    elif key == "VIEWPOINT":
        if len(values) != 7:
            raise ValueError
        header.viewpoint = tuple(float(v) for v in values)
    elif key == "DATA":
        if len(values) != 1:
            raise ValueError
        header.data = values[0].lower()


def _check_header(header: _Header, name: str) -> np.dtype:
    """Validate the header and return the packed little-endian record dtype of one point."""
    nf = len(header.fields)
    if nf == 0:
        raise InputError(f"{name}: PCD header has no FIELDS line; it must name the fields")
    if not header.counts:
        header.counts = [1] * nf
    for key, values in (("SIZE", header.sizes), ("TYPE", header.types),
                        ("COUNT", header.counts)):
        if len(values) != nf:
            raise InputError(f"{name}: PCD header lists {nf} FIELDS but {len(values)} {key} "
                             f"values; give one {key} per field")
    if header.data not in DATA_MODES:
        raise InputError(f"{name}: PCD DATA is {header.data!r}; expected ascii, binary or "
                         f"binary_compressed")
    names, formats, offsets = [], [], []
    offset = 0
    for field, size, typ, count in zip(header.fields, header.sizes, header.types, header.counts):
        dtype = _DTYPES.get((typ, size))
        if dtype is None:
            raise InputError(f"{name}: field {field!r} has TYPE {typ} SIZE {size}, which is not a "
                             f"PCD type; use I or U with size 1/2/4/8, or F with size 2/4/8")
        if count < 1:
            raise InputError(f"{name}: field {field!r} has COUNT {count}; COUNT must be >= 1")
        if field != _PAD:
            if field in names:
                raise InputError(f"{name}: PCD header names field {field!r} twice; "
                                 f"field names must be unique")
            names.append(field)
            formats.append(dtype if count == 1 else (dtype, (count,)))
            offsets.append(offset)
        offset += size * count
    if offset > _MAX_POINT_BYTES:
        raise InputError(f"{name}: PCD header declares points of {offset} bytes each (SIZE x "
                         f"COUNT summed), more than {_MAX_POINT_BYTES}; the header is corrupt")
    for axis in "xyz":
        if axis not in names:
            raise InputError(f"{name}: PCD has no '{axis}' field (fields: {' '.join(names)}); "
                             f"a point cloud needs x, y and z")
    if header.points is None and header.width is None:
        raise InputError(f"{name}: PCD header has neither POINTS nor WIDTH; add POINTS")
    if header.height is None:
        header.height = 1
    if header.width is None:
        header.width = header.points // header.height if header.height else 0
    if header.points is None:
        header.points = header.width * header.height
    if header.points != header.width * header.height:
        raise InputError(f"{name}: PCD header says WIDTH {header.width} x HEIGHT {header.height} "
                         f"= {header.width * header.height} points but POINTS {header.points}; "
                         f"fix the header so they agree")
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": offset})


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

def read(path: str | os.PathLike) -> Cloud:
    """Read a PCD file into a :class:`Cloud` (fields in header order, ``_`` fields dropped)."""
    path = Path(path)
    name = str(path)
    with open(path, "rb") as f:
        header = _read_header(f, name)
        record = _check_header(header, name)
        n = header.points
        available = os.fstat(f.fileno()).st_size - header.data_offset
        if header.data == "binary":
            fields = _read_binary(f, record, n, available, name)
        elif header.data == "binary_compressed":
            fields = _read_compressed(f, header, record, n, available, name)
        else:
            fields = _read_ascii(f, header, record, n, name)
    organised = header.height > 1
    return Cloud(fields,
                 width=header.width if organised else None,
                 height=header.height if organised else None,
                 viewpoint=header.viewpoint)


def _split_fields(records: np.ndarray) -> dict[str, np.ndarray]:
    return {field: records[field].copy() for field in records.dtype.names}


def _read_binary(f, record: np.dtype, n: int, available: int, name: str) -> dict:
    need = n * record.itemsize
    if available < need:
        raise InputError(f"{name}: header declares {n} points ({need} bytes) but the file holds "
                         f"{available} bytes of data; the file is truncated")
    buf = bytearray(need)
    f.readinto(buf)
    return _split_fields(np.frombuffer(buf, dtype=record, count=n))


def _read_compressed(f, header: _Header, record: np.dtype, n: int, available: int,
                     name: str) -> dict:
    if n == 0 and available == 0:  # an empty cloud may end with its header
        return {field: np.empty((0, *record[field].shape), record[field].base)
                for field in record.names}
    if available < 8:
        raise InputError(f"{name}: binary_compressed PCD holds {available} bytes after the "
                         f"header, too few for the 8-byte size header; the file is truncated")
    compressed_size, uncompressed_size = struct.unpack("<II", f.read(8))
    need = n * record.itemsize
    if uncompressed_size != need:
        raise InputError(f"{name}: header declares {n} points ({need} bytes) but the compressed "
                         f"block says it expands to {uncompressed_size} bytes; the file is "
                         f"corrupt or its POINTS is wrong")
    if compressed_size > available - 8:
        raise InputError(f"{name}: compressed block declares {compressed_size} bytes but the file "
                         f"holds {available - 8}; the file is truncated")
    try:
        raw = lzf_decompress(f.read(compressed_size), uncompressed_size)
    except ValueError as error:
        raise InputError(f"{name}: binary_compressed data is corrupt ({error}); "
                         f"re-export the file") from None
    # Column-major: every header field (padding included) is one contiguous block of N values.
    fields = {}
    offset = 0
    for field, size, typ, count in zip(header.fields, header.sizes, header.types, header.counts):
        block = n * size * count
        if field != _PAD:
            values = np.frombuffer(raw, dtype=_DTYPES[(typ, size)], count=n * count,
                                   offset=offset)
            fields[field] = values if count == 1 else values.reshape(n, count)
        offset += block
    return fields


def _read_ascii(f, header: _Header, record: np.dtype, n: int, name: str) -> dict:
    # Padding columns are parsed too (as their own type) and dropped afterwards.
    columns = [(field, _DTYPES[(typ, size)], count) for field, size, typ, count
               in zip(header.fields, header.sizes, header.types, header.counts)]
    text = f.read().decode("latin-1")
    table = read_ascii_table(text, _ascii_dtype(header), columns, name, header.lines + 1,
                             rows=n, exact=True)
    return {field: np.ascontiguousarray(table[field]) for field in record.names}


def _ascii_dtype(header: _Header) -> np.dtype:
    names, formats = [], []
    for i, (field, size, typ, count) in enumerate(zip(header.fields, header.sizes, header.types,
                                                      header.counts)):
        dtype = _DTYPES[(typ, size)]
        names.append(field if field != _PAD else f"_pad{i}")
        formats.append(dtype if count == 1 else (dtype, (count,)))
    return np.dtype({"names": names, "formats": formats})


def read_ascii_table(text: str, dtype: np.dtype, columns: list[tuple[str, np.dtype, int]],
                     name: str, first_line: int, rows: int, exact: bool) -> np.ndarray:
    """Parse ``rows`` whitespace-separated rows of ``text`` into a structured array.

    ``columns`` lists (field, dtype, count) per field, a field taking ``count`` text columns;
    ``first_line`` is the file's line number of
    the text's first line, so an error names the line to fix. With ``exact`` the text must hold
    exactly ``rows`` rows, otherwise only the first ``rows`` are read (PLY: faces follow).
    """
    lines = text.count("\n") + (1 if text and not text.endswith("\n") else 0)
    if rows > lines:  # checked before numpy sizes anything by ``rows``
        raise InputError(f"{name}: header declares {rows} points but the ascii data has only "
                         f"{lines} lines; the file is truncated")
    per_row = sum(count for _, _, count in columns)
    if rows * per_row > (len(text) + 1) // 2:  # a value takes a character and a separator
        _raise_ascii_error(text, columns, name, first_line, rows, exact)
        raise InputError(f"{name}: header declares {rows} points of {per_row} values but the "
                         f"ascii data has only {len(text)} characters; the file is truncated")
    if rows == 0:
        if exact and text.strip():
            _raise_ascii_error(text, columns, name, first_line, rows, exact)
        return np.empty(0, dtype)
    try:
        table = np.loadtxt(io.StringIO(text), dtype=dtype, comments=None, ndmin=1,
                           max_rows=min(rows + 1, lines) if exact else rows)
    except ValueError as error:
        _raise_ascii_error(text, columns, name, first_line, rows, exact)
        raise InputError(f"{name}: the ascii data cannot be read ({error}); "
                         f"check the rows after the header") from None
    if len(table) < rows:
        raise InputError(f"{name}: header declares {rows} points but the ascii data holds "
                         f"{len(table)} rows; the file is truncated")
    if exact and len(table) > rows:
        raise InputError(f"{name}: header declares {rows} points but the ascii data holds more "
                         f"rows; fix POINTS (and WIDTH/HEIGHT) in the header")
    return table


def _raise_ascii_error(text: str, columns, name: str, first_line: int, rows: int,
                       exact: bool) -> None:
    """Find the first bad row and raise an InputError naming its line number."""
    ncols = sum(count for _, _, count in columns)
    row = 0
    for index, line in enumerate(text.splitlines()):
        tokens = line.split()
        if not tokens:
            continue
        number = first_line + index
        if row == rows:
            if exact:
                raise InputError(f"{name}: header declares {rows} points but the ascii data "
                                 f"goes on at line {number}; fix POINTS (and WIDTH/HEIGHT)")
            return
        if len(tokens) != ncols:
            names = " ".join(field if count == 1 else f"{field}[{count}]"
                             for field, _, count in columns)
            raise InputError(f"{name}: line {number} has {len(tokens)} values, expected {ncols} "
                             f"({names}); fix or remove that line")
        expanded = itertools.chain.from_iterable(itertools.repeat((field, dtype), count)
                                                 for field, dtype, count in columns)
        for token, (field, dtype) in zip(tokens, expanded):
            try:
                np.array([token]).astype(dtype)
            except (ValueError, OverflowError):
                raise InputError(f"{name}: line {number}: {token[:30]!r} is not a valid "
                                 f"{dtype.name} value for field {field!r}; fix that line") from None
        row += 1


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------

def write(cloud: Cloud, path: str | os.PathLike, *, data: str = "binary") -> Path:
    """Write ``cloud`` as PCD (atomically) and return the path.

    ``data`` is ``"binary"`` (default), ``"binary_compressed"`` (LZF) or ``"ascii"``.
    Raises OutputError for a field PCD cannot hold (a dtype other than bool, integers and
    float16/32/64, more than two dimensions, a name that is empty, has spaces or is ``_``).
    """
    path = Path(path)
    if data not in DATA_MODES:
        raise OutputError(f"{path}: PCD data mode {data!r} is unknown; use one of "
                          f"{', '.join(DATA_MODES)}")
    fields = _writable_fields(cloud, path)
    n = len(cloud)
    header = _header_text(cloud, fields, data)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(header.encode("ascii"))
        if data == "binary":
            _write_binary(f, fields, n)
        elif data == "binary_compressed":
            columns = b"".join(np.ascontiguousarray(v).tobytes() for v in fields.values())
            packed = lzf_compress(columns)
            f.write(struct.pack("<II", len(packed), len(columns)))
            f.write(packed)
        else:
            write_ascii_table(f, fields)
    return path


def check(cloud: Cloud, path: str | os.PathLike) -> None:
    """Raise the OutputError :func:`write` would for ``cloud``, without writing."""
    _writable_fields(cloud, Path(path))


def _writable_fields(cloud: Cloud, path: Path) -> dict[str, np.ndarray]:
    fields = {}
    for field, values in cloud.fields.items():
        values = np.asarray(values)
        if not field or any(c.isspace() for c in field) or field == _PAD:
            raise OutputError(f"{path}: field name {field!r} cannot be written to PCD (empty, "
                              f"has spaces or is the padding name '_'); rename the field")
        if values.ndim not in (1, 2):
            raise OutputError(f"{path}: field {field!r} has shape {values.shape}; PCD holds "
                              f"(N,) or (N, k) fields only")
        if values.dtype == np.bool_:
            values = values.astype(np.uint8)
        key = (_KIND_TO_TYPE.get(values.dtype.kind), values.dtype.itemsize)
        if key not in _DTYPES:
            raise OutputError(f"{path}: field {field!r} has dtype {values.dtype}, which PCD "
                              f"cannot hold; convert it to an integer or float type")
        fields[field] = values.astype(_DTYPES[key], copy=False)
    return fields


def _header_text(cloud: Cloud, fields: dict[str, np.ndarray], data: str) -> str:
    n = len(cloud)
    width, height = n, 1
    if cloud.width is not None and cloud.height is not None and cloud.width * cloud.height == n:
        width, height = cloud.width, cloud.height
    viewpoint = cloud.viewpoint if cloud.viewpoint is not None else _DEFAULT_VIEWPOINT
    counts = [1 if v.ndim == 1 else v.shape[1] for v in fields.values()]
    lines = [
        "# .PCD v0.7 - Point Cloud Data file format",
        "VERSION 0.7",
        "FIELDS " + " ".join(fields),
        "SIZE " + " ".join(str(v.dtype.itemsize) for v in fields.values()),
        "TYPE " + " ".join(_KIND_TO_TYPE[v.dtype.kind] for v in fields.values()),
        "COUNT " + " ".join(map(str, counts)),
        f"WIDTH {width}",
        f"HEIGHT {height}",
        "VIEWPOINT " + " ".join(_number(v) for v in viewpoint),
        f"POINTS {n}",
        f"DATA {data}",
    ]
    return "\n".join(lines) + "\n"


def _number(value: float) -> str:
    value = float(value)
    return str(int(value)) if value.is_integer() else repr(value)


def _write_binary(f, fields: dict[str, np.ndarray], n: int, chunk: int = 1 << 20) -> None:
    """Interleave the fields into records ``chunk`` points at a time (a large map is never
    copied whole)."""
    record = np.dtype([(k, v.dtype) if v.ndim == 1 else (k, v.dtype, (v.shape[1],))
                       for k, v in fields.items()])
    for start in range(0, n, chunk):
        records = np.empty(min(chunk, n - start), dtype=record)
        for field, values in fields.items():
            records[field] = values[start:start + chunk]
        f.write(memoryview(records).cast("B"))


def write_ascii_table(f, fields: dict[str, np.ndarray]) -> None:
    """Write one text row per point: every field's values (all k columns of an (N, k) field).

    numpy's ``str`` of a float is the shortest text that parses back to the same value, so every
    finite float and +-inf reads back bit-exact; NaN is written as ``nan``.
    """
    columns = []
    for values in fields.values():
        values = values if values.ndim == 2 else values[:, None]
        columns.extend(values[:, j].astype(str) for j in range(values.shape[1]))
    n = len(columns[0]) if columns else 0
    chunk = 65536
    for start in range(0, n, chunk):
        rows = zip(*(c[start:start + chunk] for c in columns))
        f.write(("\n".join(" ".join(row) for row in rows) + "\n").encode("ascii"))
