"""LAS and LAZ files (ASPRS LiDAR exchange format), read and written through laspy.

Reading keeps every point dimension: ``x``, ``y``, ``z`` as float64 from the scaled integers
(x = X * scale + offset), then every other standard dimension under laspy's name and dtype (bit
fields such as ``return_number`` or ``synthetic`` as uint8; ``intensity`` is the LAS intensity,
uint16 counts), then the extra-bytes dimensions (scaled ones as float64, arrays of 2 or 3 as
(N, k) fields). The header (point format, version, scales, offsets, VLRs and EVLRs such as the
CRS) rides along as ``Cloud.las_header``, so a cloud read, filtered and written back has the
same point format, scales, offsets and VLRs. LAZ is decompressed by lazrs, in chunks, so a header
that declares more points than the file holds costs no memory. It is lazrs's single-threaded
decompressor: the parallel one allocates what the LASzip record's chunk size declares (3 GB for
a corrupt one, which aborts the process), and on 2 shared cores it was no faster (3 M points:
1.39 s single-threaded, 1.52 s parallel, medians of 3).

Writing starts from ``cloud.las_header`` when there is one, else from a fresh header:

* point format: the source's if it holds every field named like a LAS dimension, else the first
  of 0, 1, 2, 3, 6, 7, 8, 4, 5, 9, 10 that does; a field holds only when its values fit the
  dimension exactly (whole numbers in range for integer dimensions: ``classification`` 32 to 255
  needs format 6 or above). Dimensions without a field are written as 0.
* scales 0.0001 m per axis (0.001 m when an axis spans more than +-214 km), offsets the middle of
  each axis' range in whole metres; a source header's scales and offsets are kept (offsets are
  moved only when the points no longer fit them).
* every other field becomes an extra-bytes dimension of its own dtype (bool as uint8; (N, 2) and
  (N, 3) fields as arrays); a source's extra-bytes description, scale and offset are kept.
* refused with OutputError: NaN or infinite x/y/z (LAS coordinates are integers), float16 and
  other dtypes LAS has no type for, (N, k) fields with k > 3, names that are not ASCII or longer
  than 32 characters.

Classification 7 is ASPRS "low point (noise)": :func:`mark_low_noise` sets it on removed points
and leaves every other dimension alone, for a map that keeps all its points.
"""

from __future__ import annotations

import functools
import os
import struct
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, OutputError
from smokeclean.io.atomic import atomic_path

LOW_NOISE = 7  # ASPRS classification "low point (noise)"
FORMAT_ORDER = (0, 1, 2, 3, 6, 7, 8, 4, 5, 9, 10)  # simplest first
_CHUNK_BYTES = 64 << 20
_LAS12_HEADER, _LAS14_HEADER = 227, 375  # bytes in the public header block
_FINE_SCALE_M, _COARSE_SCALE_M = 1e-4, 1e-3
_INT32_MAX = 2**31 - 1
_MAX_NAME = 32  # bytes in an extra-bytes name
_AXES = ("x", "y", "z")  # scaled coordinates, float64
_RAW = ("X", "Y", "Z")  # the int32 records they come from


def _laspy():
    import laspy

    return laspy


def _read_errors() -> tuple[type[BaseException], ...]:
    """What laspy and lazrs raise on a file that is not valid LAS/LAZ."""
    import lazrs

    # struct.error: a header field cut off (laspy unpacks what it read without checking its
    # length); ZeroDivisionError: laspy divides by an extra-bytes dimension's element count,
    # which a corrupt extra-bytes record can make 0.
    return (_laspy().errors.LaspyException, lazrs.LazrsError, ValueError, struct.error,
            ZeroDivisionError)


def _is_rust_panic(error: BaseException) -> bool:
    """A panic inside lazrs (corrupt compressed data: an index out of bounds, a LASzip record
    without items) reaches Python as pyo3's PanicException, a BaseException with no importable
    class."""
    return type(error).__module__ == "pyo3_runtime"


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

def read(path: str | os.PathLike) -> Cloud:
    """Read a LAS or LAZ file into a :class:`Cloud` (see the module docstring)."""
    laspy = _laspy()
    path = Path(path)
    with open(path, "rb") as f:
        file_size = os.fstat(f.fileno()).st_size
        _check_layout(f, file_size, path)
        f.seek(0)
        try:
            with laspy.open(f, closefd=False, laz_backend=laspy.LazBackend.Lazrs) as reader:
                header = reader.header
                _check_point_bytes(header, file_size, path)
                chunks = [_point_fields(points, path) for points in _point_chunks(reader, path)]
        except laspy.errors.PointFormatNotSupported as error:
            raise InputError(f"{path}: LAS point format {error} is unknown (LAS has 0 to 10); "
                             f"the file is corrupt or not LAS/LAZ") from None
        except BaseException as error:  # noqa: BLE001 (lazrs panics derive from BaseException)
            if not isinstance(error, _read_errors()) and not _is_rust_panic(error):
                raise
            text = " ".join(str(error).split())[:120] or type(error).__name__
            raise InputError(f"{path}: not a valid LAS/LAZ file ({text}); the file is "
                             f"truncated, corrupt or of another format") from None
    fields = chunks[0] if len(chunks) == 1 else {
        name: np.concatenate([chunk[name] for chunk in chunks]) for name in chunks[0]}
    return Cloud(fields, las_header=header)


def _point_chunks(reader, path: Path):
    """The points in chunks that start small and double (up to 64 MiB), so that a header
    declaring more points than a LAZ file holds fails before much is allocated. Always yields
    at least one chunk (an empty one for 0 points)."""
    declared = reader.header.point_count
    left = declared
    chunk_points = 4096
    most = max(1, _CHUNK_BYTES // reader.header.point_format.size)
    while True:
        points = reader.read_points(min(left, chunk_points))
        if left and not len(points):
            raise InputError(f"{path}: header declares {declared} points but the file ends "
                             f"after {declared - left}; the file is truncated")
        yield points
        left -= len(points)
        if left <= 0:
            return
        chunk_points = min(2 * chunk_points, most)


def _check_layout(f, file_size: int, path: Path) -> None:
    """Check what laspy and lazrs would trust blindly, before they read anything.

    laspy reads as many VLRs and EVLRs as the header declares, past the end of the file if need
    be (a corrupt count of 4 x 10^9 VLRs takes hours), and lazrs allocates the LAZ chunk table
    for as many chunks as it declares (a corrupt count aborts the process). So VLRs must lie
    between the header and the points, EVLRs within the file, and a LAZ file may declare at most
    one chunk per point record's worth of compressed bytes (each chunk starts with a raw point).
    Files too short for a LAS header, or without its signature, are left to laspy to describe.
    """
    head = f.read(_LAS14_HEADER)
    if len(head) < _LAS12_HEADER or head[:4] != b"LASF":
        return
    header_size, point_offset, vlr_count, point_format, record_bytes = struct.unpack_from(
        "<HIIBH", head, 94)
    if point_offset > file_size:
        raise InputError(f"{path}: header says the points start at byte {point_offset} but the "
                         f"file has {file_size} bytes; the file is truncated or corrupt")
    _walk_records(f, header_size, vlr_count, point_offset, 54, "<H", "VLRs", path)
    if head[25] >= 4 and len(head) >= 247:  # LAS 1.4: EVLRs after the points
        evlr_start, evlr_count = struct.unpack_from("<QI", head, 235)
        _walk_records(f, evlr_start, evlr_count, file_size, 60, "<Q", "EVLRs", path)
    if point_format & 0xC0 == 0x80:  # compressed, as laspy reads the point format byte
        _check_chunk_table(f, point_offset, max(record_bytes, 1), file_size, path)


def _walk_records(f, start: int, count: int, end: int, record_header: int, length_format: str,
                  what: str, path: Path) -> None:
    """Follow ``count`` (E)VLR headers from ``start``; each must end by byte ``end``."""
    position = start
    for index in range(count):
        if position + record_header > end:
            length = None
        else:
            f.seek(position)
            length = struct.unpack_from(length_format, f.read(record_header), 20)[0]
        if length is None or position + record_header + length > end:
            raise InputError(f"{path}: header declares {count} {what} but only {index} fit in "
                             f"the file; the file is truncated or corrupt")
        position += record_header + length


def _check_chunk_table(f, point_offset: int, record_bytes: int, file_size: int,
                       path: Path) -> None:
    """The LAZ chunk table (its offset is the first 8 bytes of the point data, or the last 8
    of the file when that is -1) may declare at most one chunk per ``record_bytes`` of data."""
    f.seek(point_offset)
    raw = f.read(8)
    if len(raw) < 8:
        return  # lazrs reports the truncation
    table = struct.unpack("<q", raw)[0]
    if table == -1 and file_size >= 8:
        f.seek(file_size - 8)
        table = struct.unpack("<q", f.read(8))[0]
    if not 0 <= table <= file_size - 8:
        return  # lazrs cannot read a table outside the file, and says so
    f.seek(table)
    chunks = struct.unpack("<II", f.read(8))[1]
    most = max(table - point_offset - 8, 0) // record_bytes
    if chunks > most:
        raise InputError(f"{path}: LAZ chunk table declares {chunks} chunks but the compressed "
                         f"points have room for {most}; the file is corrupt")


def _check_point_bytes(header, file_size: int, path: Path) -> None:
    """Scales must be finite and not 0, offsets finite; uncompressed points must all be in the
    file before any is read."""
    if not (np.isfinite(header.scales).all() and np.isfinite(header.offsets).all()
            and header.scales.all()):
        raise InputError(f"{path}: header scales {list(header.scales)} and offsets "
                         f"{list(header.offsets)} must be finite (scales not 0); the file is "
                         f"corrupt")
    if header.are_points_compressed:
        return
    need = header.point_count * header.point_format.size
    available = file_size - header.offset_to_point_data
    if need > available:
        raise InputError(f"{path}: header declares {header.point_count} points ({need} bytes) "
                         f"but the file holds {max(available, 0)} bytes of point data; the file "
                         f"is truncated")


def _point_fields(points, path: Path) -> dict[str, np.ndarray]:
    with np.errstate(over="ignore"):  # a huge scale gives inf: a no-return for the pipeline
        fields = {axis: np.array(getattr(points, axis), dtype=np.float64) for axis in _AXES}
    for name in points.point_format.dimension_names:
        if name in _RAW:
            continue
        if name in fields:
            raise InputError(f"{path}: LAS point format names dimension {name!r} twice; "
                             f"the extra-bytes description is corrupt")
        fields[name] = np.array(points[name])
    return fields


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------

def write(cloud: Cloud, path: str | os.PathLike, *, compress: bool = False) -> Path:
    """Write ``cloud`` as LAS (``compress=False``) or LAZ (atomically) and return the path."""
    laspy = _laspy()
    path = Path(path)
    header = _header_for(cloud, path)
    data = laspy.LasData(header)
    data.points = laspy.ScaleAwarePointRecord.zeros(len(cloud), header=header)
    for name, values in cloud.fields.items():
        values = np.asarray(values)
        if values.dtype == np.bool_:
            values = values.astype(np.uint8)
        if name not in _AXES and header.point_format.dimension_by_name(name).is_standard:
            dtype = header.point_format.dimension_by_name(name).dtype
            values = values.astype(dtype or np.uint8)  # bit fields (dtype None) take uint8
        data[name] = values
    with atomic_path(path) as tmp, np.errstate(invalid="ignore"):  # NaN in the extra-bytes
        data.write(tmp, do_compress=compress)                       # statistics laspy writes
    return path


def check(cloud: Cloud, path: str | os.PathLike) -> None:
    """Raise the OutputError :func:`write` would for ``cloud``, without writing."""
    _header_for(cloud, Path(path))


def _header_for(cloud: Cloud, path: Path):
    """The header to write ``cloud`` with: the cloud's own LAS header adapted, or a new one."""
    laspy = _laspy()
    positions = cloud.positions
    bad = ~np.isfinite(positions).all(axis=1)
    if bad.any():
        raise OutputError(f"{path}: {int(bad.sum())} points have NaN or infinite x/y/z, which LAS "
                          f"cannot store (its coordinates are scaled integers); drop them first "
                          f"or save as .pcd")
    source = cloud.las_header if isinstance(cloud.las_header, laspy.LasHeader) else None
    fmt = _point_format_id(cloud, source.point_format.id if source else None, path)
    standard = set(laspy.PointFormat(fmt).standard_dimension_names) - set(_RAW)
    extras = [_extra_bytes(name, np.asarray(values), source, path)
              for name, values in cloud.fields.items()
              if name not in _AXES and name not in standard]
    if source is None:
        header = laspy.LasHeader(point_format=fmt)
    else:
        header = source.copy()
        if fmt != header.point_format.id:  # a new point format starts without extra bytes
            version = str(header.version)
            if not laspy.point.dims.is_point_fmt_compatible_with_version(fmt, version):
                version = laspy.point.dims.preferred_file_version_for_point_format(fmt)
            header.set_version_and_point_format(laspy.header.Version.from_str(version),
                                                laspy.PointFormat(fmt))
    current = list(header.point_format.extra_dimension_names)
    if [params.name for params, _ in extras] != current or not all(kept for _, kept in extras):
        header.remove_extra_dims(current)  # rebuilt only when they change: VLR order stays
        header.add_extra_dims([params for params, _ in extras])
    axes = [_scale_offset_m(positions[:, i], None if source is None else
                            (header.scales[i], header.offsets[i]), path) for i in range(3)]
    header.scales = np.array([scale for scale, _ in axes])
    header.offsets = np.array([offset for _, offset in axes])
    return header


def _scale_offset_m(values: np.ndarray, kept: tuple[float, float] | None,
                    path: Path) -> tuple[float, float]:
    """(scale, offset) for one axis so that every (value - offset) / scale fits an int32.

    With ``kept`` (a source header's pair) the scale stays and so does the offset when the values
    fit it; otherwise the offset is the middle of the range in whole metres.
    """
    lo, hi = (float(values.min()), float(values.max())) if len(values) else (0.0, 0.0)

    def fits(scale: float, offset: float) -> bool:
        return max(abs(hi - offset), abs(lo - offset)) / scale < _INT32_MAX

    middle = float(np.round((lo + hi) / 2))
    if kept is not None:
        scale, offset = float(kept[0]), float(kept[1])
        if fits(scale, offset):
            return scale, offset
        if fits(scale, middle):
            return scale, middle
        raise OutputError(f"{path}: the points span [{lo}, {hi}] m, too wide for the source "
                          f"header's scale {scale} m; save as .pcd")
    for scale in (_FINE_SCALE_M, _COARSE_SCALE_M):
        if fits(scale, middle):
            return scale, middle
    raise OutputError(f"{path}: the points span [{lo}, {hi}] m, more than LAS holds at "
                      f"{_COARSE_SCALE_M} m resolution; save as .pcd")


@functools.cache
def _standard_dimensions() -> dict[str, set[int]]:
    """Standard dimension name -> the point formats that have it (X, Y, Z left out)."""
    laspy = _laspy()
    formats: dict[str, set[int]] = {}
    for fmt in FORMAT_ORDER:
        for name in laspy.PointFormat(fmt).standard_dimension_names:
            if name not in _RAW:
                formats.setdefault(name, set()).add(fmt)
    return formats


@functools.cache
def _reserved_names() -> set[str]:
    """Names an extra-bytes dimension cannot take: the raw X, Y, Z, laspy's packed bytes
    (``bit_fields``, ``raw_classification``, ...), its old aliases (``return_num``, ...) and
    the attributes of its point records (``offsets``, ``scales``, ...: a dimension of that name
    would shadow them)."""
    laspy = _laspy()
    dims = laspy.point.dims
    packed = {name for fmt in FORMAT_ORDER for name in dims.COMPOSED_FIELDS[fmt]}
    attributes = {name for kind in (laspy.ScaleAwarePointRecord, laspy.LasData)
                  for name in dir(kind) if not name.startswith("_")}
    attributes |= {"array", "header", "offsets", "scales", "sub_fields_dict"}
    return set(_RAW) | packed | set(dims.OLD_LASPY_NAMES) | attributes


def _fits(values: np.ndarray, dimension) -> bool:
    """True when every value is exactly representable in the LAS dimension."""
    if values.ndim != 1:
        return False
    if values.dtype == np.bool_:
        values = values.astype(np.uint8)
    if values.dtype.kind not in "iuf":
        return False
    if dimension.kind.name == "FloatingPoint":  # float64: exact for floats, integers to 2**53
        return values.dtype.kind == "f" or not len(values) or \
            max(-int(values.min()), int(values.max())) <= 2**53
    if values.dtype.kind == "f" and not (np.isfinite(values).all()
                                         and (values == np.floor(values)).all()):
        return False
    return not len(values) or (dimension.min <= values.min() and values.max() <= dimension.max)


def _point_format_id(cloud: Cloud, preferred: int | None, path: Path) -> int:
    """The first point format (``preferred`` first) that holds every LAS-named field exactly."""
    laspy = _laspy()
    named = [name for name in cloud.fields if name in _standard_dimensions()]
    candidates = ((preferred,) if preferred is not None else ()) + FORMAT_ORDER
    for fmt in candidates:
        point_format = laspy.PointFormat(fmt)
        dims = set(point_format.standard_dimension_names)
        if all(name in dims and _fits(np.asarray(cloud.fields[name]),
                                      point_format.dimension_by_name(name)) for name in named):
            return fmt
    for name in named:
        if not any(_fits(np.asarray(cloud.fields[name]),
                         laspy.PointFormat(fmt).dimension_by_name(name))
                   for fmt in _standard_dimensions()[name]):
            dimension = laspy.PointFormat(max(_standard_dimensions()[name])
                                          ).dimension_by_name(name)
            holds = ("float64 values, integers up to 2**53" if dimension.dtype == np.float64
                     else f"whole numbers in [{dimension.min}, {dimension.max}]")
            raise OutputError(f"{path}: field {name!r} holds values LAS {name} cannot hold "
                              f"exactly ({holds}); convert it, rename it (it then becomes an "
                              f"extra-bytes dimension) or save as .pcd")
    if preferred is not None:
        point_format = laspy.PointFormat(preferred)
        misfits = [name for name in named if name in point_format.standard_dimension_names
                   and not _fits(np.asarray(cloud.fields[name]),
                                 point_format.dimension_by_name(name))]
        if misfits:
            raise OutputError(f"{path}: {', '.join(misfits)} no longer fit the source's LAS "
                              f"point format {preferred}, and no other point format holds all "
                              f"its fields; keep the values in range or save as .pcd")
    raise OutputError(f"{path}: no LAS point format has all of {', '.join(named)}; rename one "
                      f"of them or save as .pcd")


def _extra_bytes(name: str, values: np.ndarray, source, path: Path):
    """(ExtraBytesParams for field ``name``, whether they are the source's): the source's when
    they still match the field's dtype and shape, else new ones from the field."""
    laspy = _laspy()
    if name in _reserved_names() or not name.isascii() or not 0 < len(name) <= _MAX_NAME \
            or "\0" in name:
        raise OutputError(f"{path}: field name {name!r} cannot be a LAS extra-bytes name (1 to "
                          f"{_MAX_NAME} ASCII characters, not X, Y, Z or a name laspy reserves); "
                          f"rename the field")
    if values.dtype == np.bool_:
        values = values.astype(np.uint8)
    count = 1 if values.ndim == 1 else (values.shape[1] if values.ndim == 2 else 0)
    if values.dtype.kind not in "iuf" or values.dtype == np.float16 or not 1 <= count <= 3:
        raise OutputError(f"{path}: field {name!r} ({values.dtype}, shape {values.shape}) has no "
                          f"LAS extra-bytes type (integers, float32, float64; 1 to 3 values per "
                          f"point); convert it or save as .pcd")
    type_str = values.dtype.str[1:] if count == 1 else f"{count}{values.dtype.str[1:]}"
    if source is not None and name in source.point_format.extra_dimension_names:
        kept = source.point_format.dimension_by_name(name)
        read_dtype = np.dtype(np.float64) if kept.is_scaled else np.dtype(kept.dtype).base
        if kept.num_elements == count and values.dtype == read_dtype:
            return laspy.ExtraBytesParams(name, kept.type_str(), kept.description,
                                          kept.offsets, kept.scales, kept.no_data), True
    return laspy.ExtraBytesParams(name, type_str), False


def mark_low_noise(cloud: Cloud, removed: np.ndarray) -> Cloud:
    """``cloud`` with ``classification`` = 7 (ASPRS low point, noise) where ``removed`` is True.

    Other points keep their classification (0, "never classified", when the cloud has none);
    every other field is unchanged. Saved as .las/.laz, the field is the LAS Classification.
    """
    removed = np.asarray(removed, dtype=bool)
    if removed.shape != (len(cloud),):
        raise ValueError(f"removed has shape {removed.shape}, expected ({len(cloud)},)")
    if "classification" in cloud.fields:
        classification = np.array(cloud.fields["classification"])
    else:
        classification = np.zeros(len(cloud), np.uint8)
    classification[removed] = LOW_NOISE
    return cloud.with_field("classification", classification)
