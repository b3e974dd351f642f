"""Readers and writers: round trips, agreement with Open3D, and every bad input we refuse."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, MissingFieldError, OutputError, UnsupportedFormatError
from smokeclean.io import FORMATS, READERS, WRITERS, guess_format, load, pcd, save

PCD_MODES = ["binary", "binary_compressed", "ascii"]


# --------------------------------------------------------------------------------------------
# Fixtures
# --------------------------------------------------------------------------------------------

def make_cloud(n: int = 500, seed: int = 0, wide: bool = True) -> Cloud:
    """Every dtype PCD holds, a COUNT 3 field, a constant field, NaN and (0, 0, 0) points."""
    rng = np.random.default_rng(seed)
    fields = {
        "x": rng.normal(0, 20, n).astype(np.float32),
        "y": rng.normal(0, 20, n).astype(np.float32),
        "z": rng.normal(0, 2, n).astype(np.float32),
        "intensity": rng.uniform(0, 65535, n).astype(np.float32),
        "ring": rng.integers(0, 128, n).astype(np.uint16),
        "tag": rng.integers(0, 256, n).astype(np.uint8),
        "delta": rng.integers(-128, 128, n).astype(np.int8),
        "offset": rng.integers(-30000, 30000, n).astype(np.int16),
        "label": rng.integers(-2**31, 2**31 - 1, n).astype(np.int32),
        "t": rng.integers(0, 2**32 - 1, n, dtype=np.uint64).astype(np.uint32),
        "range": rng.uniform(0, 1e3, n),  # float64
        "flat": np.zeros(n, dtype=np.float32),
    }
    if wide:
        fields["stamp"] = rng.integers(-2**62, 2**62, n)  # int64
        fields["id"] = rng.integers(0, 2**63, n, dtype=np.uint64) * 2 + 1  # uint64 > 2**63
        fields["normal"] = rng.normal(size=(n, 3)).astype(np.float32)  # COUNT 3
    if n >= 8:
        fields["x"][3] = np.nan
        for axis in "xyz":
            fields[axis][7] = 0.0
        # Float extremes that a decimal writer must get right.
        fields["range"][:4] = [np.finfo(np.float64).max, 5e-324, -0.0, 0.1]
        fields["intensity"][:3] = [np.finfo(np.float32).max, np.finfo(np.float32).tiny / 8,
                                   1 / 3]
    return Cloud(fields, viewpoint=(1.0, -2.5, 0.125, 0.7071067811865476, 0.0, 0.0,
                                    0.7071067811865476))


def assert_same(read: Cloud, expected: Cloud) -> None:
    assert list(read.fields) == list(expected.fields)
    for name, values in expected.fields.items():
        got = read.fields[name]
        assert got.dtype == values.dtype, name
        assert got.shape == values.shape, name
        np.testing.assert_array_equal(got, values, err_msg=name)


def pcd_header(fields, sizes, types, counts=None, width=4, height=1, points=None,
               data="binary", version="0.7") -> bytes:
    lines = [f"VERSION {version}", "FIELDS " + " ".join(fields),
             "SIZE " + " ".join(map(str, sizes)), "TYPE " + " ".join(types)]
    if counts is not None:
        lines.append("COUNT " + " ".join(map(str, counts)))
    lines += [f"WIDTH {width}", f"HEIGHT {height}", "VIEWPOINT 0 0 0 1 0 0 0",
              f"POINTS {width * height if points is None else points}", f"DATA {data}"]
    return ("\n".join(lines) + "\n").encode()


def xyz_pcd(tmp_path, n=4, name="xyz.pcd") -> tuple:
    """A valid binary x y z float32 PCD and its data."""
    xyz = np.arange(n * 3, dtype=np.float32).reshape(n, 3)
    path = tmp_path / name
    path.write_bytes(pcd_header("xyz", [4] * 3, "FFF", width=n) + xyz.tobytes())
    return path, xyz


@pytest.fixture(scope="module")
def o3d():
    from smokeclean._open3d import open3d

    return open3d()


def o3d_cloud(o3d, cloud: Cloud):
    """An Open3D tensor cloud with every field stored (N, 1), as its writer needs."""
    t = o3d.t.geometry.PointCloud()
    t.point.positions = o3d.core.Tensor(cloud.positions.astype(np.float32))
    for name, values in cloud.fields.items():
        if name not in "xyz":
            t.point[name] = o3d.core.Tensor(np.ascontiguousarray(values.reshape(len(cloud), -1)))
    return t


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------

def test_registry_is_explicit():
    assert FORMATS == ["bin", "las", "laz", "pcd", "ply"]
    assert set(READERS) == set(WRITERS) == set(FORMATS)


def test_guess_format(tmp_path):
    assert guess_format("a/scan.PCD") == "pcd"
    assert guess_format("scan.ply") == "ply"
    assert guess_format("000000.bin") == "bin"
    assert guess_format("map.LAZ") == "laz" and guess_format("map.las") == "las"
    assert guess_format("scan.xyz", format="pcd") == "pcd"
    known = r"\.bin, \.las, \.laz, \.pcd, \.ply"
    with pytest.raises(UnsupportedFormatError, match=rf"scan\.e57.*{known}"):
        guess_format("scan.e57")
    with pytest.raises(UnsupportedFormatError, match="use one of bin, las, laz, pcd, ply"):
        guess_format("scan.pcd", format="e57")


def test_importing_io_does_not_import_open3d():
    code = "import sys, smokeclean.io; assert 'open3d' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True,
                   env={**os.environ, "PYTHONPATH": os.getcwd()})


# --------------------------------------------------------------------------------------------
# PCD round trips
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("data", PCD_MODES)
def test_pcd_round_trip_every_dtype(tmp_path, data):
    cloud = make_cloud()
    path = save(cloud, tmp_path / "scan.pcd", data=data)
    assert path == tmp_path / "scan.pcd"
    read = load(path)
    assert_same(read, cloud)
    assert read.viewpoint == cloud.viewpoint
    assert read.width is None and read.height is None


@pytest.mark.parametrize("data", PCD_MODES)
def test_pcd_organised_64x1024(tmp_path, data):
    n = 64 * 1024
    rng = np.random.default_rng(1)
    fields = {a: rng.normal(size=n).astype(np.float32) for a in "xyz"}
    fields["reflectivity"] = rng.integers(0, 65535, n).astype(np.uint16)
    fields["x"][::5] = 0.0  # no-return pixels
    cloud = Cloud(fields, width=1024, height=64)
    path = save(cloud, tmp_path / "organised.pcd", data=data)
    assert b"WIDTH 1024\nHEIGHT 64\n" in path.read_bytes()[:400]
    read = load(path)
    assert (read.width, read.height) == (1024, 64)
    assert_same(read, cloud)


def test_pcd_inconsistent_grid_is_written_as_a_row(tmp_path):
    cloud = make_cloud(n=10)
    cloud = Cloud(cloud.fields, width=3, height=4)
    read = load(save(cloud, tmp_path / "row.pcd"))
    assert read.width is None and read.height is None
    assert b"WIDTH 10\nHEIGHT 1\n" in (tmp_path / "row.pcd").read_bytes()


def test_pcd_binary_bool_becomes_uint8(tmp_path):
    cloud = make_cloud(n=6, wide=False).with_field("smoke", np.array([1, 0, 1, 1, 0, 0], bool))
    read = load(save(cloud, tmp_path / "b.pcd"))
    assert read.fields["smoke"].dtype == np.uint8
    np.testing.assert_array_equal(read.fields["smoke"], [1, 0, 1, 1, 0, 0])


def test_pcd_float64_positions_kept(tmp_path):
    xyz = np.random.default_rng(2).normal(size=(20, 3)) * 1e5
    read = load(save(Cloud.from_arrays(xyz), tmp_path / "f8.pcd", data="ascii"))
    assert read.fields["x"].dtype == np.float64
    np.testing.assert_array_equal(read.positions, xyz)


def test_pcd_refuses_unwritable_fields(tmp_path):
    base = make_cloud(n=3, wide=False)
    with pytest.raises(OutputError, match="'c'.*complex"):
        save(base.with_field("c", np.ones(3, complex)), tmp_path / "a.pcd")
    with pytest.raises(OutputError, match="'_'"):
        save(base.with_field("_", np.ones(3)), tmp_path / "a.pcd")
    with pytest.raises(OutputError, match="shape"):
        save(base.with_field("m", np.ones((3, 2, 2))), tmp_path / "a.pcd")
    with pytest.raises(OutputError, match="data mode 'zip'"):
        save(base, tmp_path / "a.pcd", data="zip")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("data", PCD_MODES)
def test_pcd_padding_fields_dropped(tmp_path, data):
    """PCL's `_` padding (here COUNT 4 and COUNT 1) is skipped; COUNT 2 stays (N, 2)."""
    n = 5
    rng = np.random.default_rng(3)
    xyz = rng.normal(size=(n, 3)).astype(np.float32)
    pad = rng.integers(0, 255, (n, 4)).astype(np.uint8)
    uv = rng.integers(0, 999, (n, 2)).astype(np.uint16)
    header = pcd_header(["x", "y", "z", "_", "uv", "_"], [4, 4, 4, 1, 2, 4], "FFFUUF",
                        [1, 1, 1, 4, 2, 1], width=n, data=data)
    tail = np.full(n, 7.5, np.float32)
    if data == "binary":
        rec = np.dtype([("xyz", "<f4", 3), ("p", "u1", 4), ("uv", "<u2", 2), ("t", "<f4")])
        records = np.empty(n, rec)
        records["xyz"], records["p"], records["uv"], records["t"] = xyz, pad, uv, tail
        body = records.tobytes()
    elif data == "binary_compressed":
        raw = b"".join(a.tobytes() for a in (xyz[:, 0], xyz[:, 1], xyz[:, 2], pad, uv, tail))
        packed = pcd.lzf_compress(raw)
        body = struct.pack("<II", len(packed), len(raw)) + packed
    else:
        rows = [" ".join([*(repr(float(v)) for v in xyz[i]), *map(str, pad[i]),
                          *map(str, uv[i]), "7.5"]) for i in range(n)]
        body = ("\n".join(rows) + "\n").encode()
    path = tmp_path / "padded.pcd"
    path.write_bytes(header + body)
    read = load(path)
    assert list(read.fields) == ["x", "y", "z", "uv"]
    np.testing.assert_array_equal(read.positions, xyz.astype(np.float64))
    np.testing.assert_array_equal(read.fields["uv"], uv)


def test_pcd_old_header_without_count_width_viewpoint(tmp_path):
    path = tmp_path / "old.pcd"
    path.write_bytes(b"# .PCD v.5 - Point Cloud Data file format\nVERSION .5\nFIELDS x y z\n"
                     b"SIZE 4 4 4\nTYPE F F F\nPOINTS 2\nDATA ascii\n1 2 3\n4 5 nan\n")
    read = load(path)
    np.testing.assert_array_equal(read.fields["z"], np.array([3, np.nan], np.float32))
    assert read.viewpoint == (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


def test_lzf_round_trip_and_corruption():
    rng = np.random.default_rng(4)
    samples = [b"", b"a", bytes(1000), rng.bytes(5000), b"ab" * 40 + bytes(300) + b"\1" * 265,
               np.repeat(rng.integers(0, 4, 3000).astype(np.uint8), rng.integers(1, 90, 3000))
               .tobytes()]
    for data in samples:
        assert bytes(pcd.lzf_decompress(pcd.lzf_compress(data), len(data))) == data
    # Overlapping back-reference with a period of 2 ("ab" repeated), written by hand.
    assert bytes(pcd.lzf_decompress(b"\x01ab" + bytes((7 << 5 | 0, 3, 1)), 14)) == b"ab" * 7
    with pytest.raises(ValueError, match="before the start"):
        pcd.lzf_decompress(b"\x00a" + bytes((1 << 5, 5)), 4)
    with pytest.raises(ValueError, match="not the declared"):
        pcd.lzf_decompress(b"\x03abcd", 10)


# --------------------------------------------------------------------------------------------
# PLY and KITTI round trips
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("data", ["binary", "ascii"])
def test_ply_round_trip_every_dtype(tmp_path, data):
    cloud = make_cloud(wide=False)
    path = save(cloud, tmp_path / "scan.ply", data=data)
    assert f"format {'ascii' if data == 'ascii' else 'binary_little_endian'} 1.0" in \
        path.read_bytes()[:40].decode()
    assert_same(load(path), cloud)


def _ply_properties(path: Path) -> dict[str, str]:
    """Property name -> PLY type, from a written file's header."""
    header = path.read_bytes().split(b"end_header")[0].decode().splitlines()
    return {w[2]: w[1] for w in (line.split() for line in header) if w[0] == "property"}


def test_ply_writer_conversions_and_limits(tmp_path):
    base = make_cloud(n=4, wide=False)
    small = base.with_field("stamp", np.array([-5, 0, 7, 2**31 - 1], np.int64))
    small = small.with_field("big", np.array([0, 1, 2**32 - 1, 3], np.uint64))
    small = small.with_field("huge", np.array([0, 1, 2**53, -2**53], np.int64))
    small = small.with_field("flag", np.array([True, False, True, True]))
    path = save(small, tmp_path / "ok.ply")
    stored = _ply_properties(path)
    assert (stored["stamp"], stored["big"], stored["huge"], stored["flag"]) == \
        ("int32", "float64", "float64", "uint8")
    read = load(path)
    assert_same(read, small)  # the header comments give every dtype back
    with pytest.raises(OutputError, match="'stamp'.*save as .pcd"):
        save(base.with_field("stamp", np.array([0, 1, 2, 2**53 + 1])), tmp_path / "bad.ply")
    with pytest.raises(OutputError, match="'normal'.*save as .pcd"):
        save(base.with_field("normal", np.ones((4, 3), np.float32)), tmp_path / "bad.ply")
    with pytest.raises(OutputError, match="'half'.*float16"):
        save(base.with_field("half", np.ones(4, np.float16)), tmp_path / "bad.ply")
    assert not (tmp_path / "bad.ply").exists()


def test_ply_dtype_comment_restores_only_what_converts_exactly(tmp_path):
    """A file another tool edited keeps its stored values when they no longer fit the dtype
    the comment names; an unknown dtype in the comment is ignored."""
    header = ("ply\nformat ascii 1.0\ncomment smokeclean dtype t uint32\n"
              "comment smokeclean dtype d int16\ncomment smokeclean dtype x object\n"
              "element vertex 2\nproperty float32 x\nproperty float32 y\nproperty float32 z\n"
              "property float64 t\nproperty int32 d\nend_header\n")
    path = tmp_path / "edited.ply"
    path.write_text(header + "0 0 0 4294967295 -7\n1 1 1 12 300\n")
    read = load(path)
    assert read.fields["t"].dtype == np.uint32 and read.fields["d"].dtype == np.int16
    assert read.fields["x"].dtype == np.float32
    path.write_text(header + "0 0 0 -1 70000\n1 1 1 0.5 0\n")
    read = load(path)
    assert read.fields["t"].dtype == np.float64 and read.fields["d"].dtype == np.int32
    np.testing.assert_array_equal(read.fields["t"], [-1, 0.5])


@pytest.mark.parametrize("order", ["<", ">"])
def test_ply_binary_endianness_and_skipped_elements(tmp_path, order):
    fmt = {"<": "binary_little_endian", ">": "binary_big_endian"}[order]
    xyz = np.arange(9, dtype=np.float64).reshape(3, 3)
    rec = np.dtype([("x", order + "f8"), ("y", order + "f8"), ("z", order + "f8"),
                    ("red", "u1"), ("quality", order + "i2")])
    records = np.empty(3, rec)
    records["x"], records["y"], records["z"] = xyz.T
    records["red"], records["quality"] = [1, 2, 3], [-1, 0, 300]
    header = (f"ply\nformat {fmt} 1.0\ncomment made by hand\nelement camera 1\n"
              "property float32 f\nelement vertex 3\nproperty double x\nproperty double y\n"
              "property double z\nproperty uint8 red\nproperty int16 quality\n"
              "element face 1\nproperty list uchar int vertex_indices\nend_header\n")
    face = b"\x03" + np.array([0, 1, 2], order + "i4").tobytes()
    path = tmp_path / "mesh.ply"
    path.write_bytes(header.encode() + np.array([9.5], order + "f4").tobytes()
                     + records.tobytes() + face)
    read = load(path)
    assert list(read.fields) == ["x", "y", "z", "red", "quality"]
    np.testing.assert_array_equal(read.positions, xyz)
    assert read.fields["quality"].dtype == np.int16
    np.testing.assert_array_equal(read.fields["quality"], [-1, 0, 300])


def test_ply_ascii_with_faces(tmp_path):
    path = tmp_path / "a.ply"
    path.write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
                    "property float y\nproperty float z\nproperty uchar intensity\n"
                    "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                    "0.5 1 2 255\n3 4 5 0\n3 0 1 1\n")
    read = load(path)
    np.testing.assert_array_equal(read.fields["x"], np.array([0.5, 3], np.float32))
    np.testing.assert_array_equal(read.fields["intensity"], np.array([255, 0], np.uint8))


def test_kitti_round_trip_and_field_rules(tmp_path):
    cloud = make_cloud(wide=False)
    with pytest.raises(OutputError, match="cannot hold ring.*drop_fields=True"):
        save(cloud, tmp_path / "000000.bin")
    path = save(cloud, tmp_path / "000000.bin", drop_fields=True)
    assert path.stat().st_size == 16 * len(cloud)
    read = load(path)
    assert list(read.fields) == ["x", "y", "z", "intensity"]
    for name in read.fields:
        np.testing.assert_array_equal(read.fields[name], cloud.fields[name])
    with pytest.raises(MissingFieldError, match="intensity"):
        save(Cloud.from_arrays(np.zeros((2, 3), np.float32)), tmp_path / "000001.bin")


# --------------------------------------------------------------------------------------------
# Agreement with Open3D
# --------------------------------------------------------------------------------------------

O3D_WRITES = [
    ("scan.pcd", {}),
    ("scan.pcd", {"compressed": True}),
    ("scan.pcd", {"write_ascii": True}),
    ("scan.ply", {}),
    ("scan.ply", {"write_ascii": True}),
]


@pytest.mark.parametrize("name, options", O3D_WRITES, ids=["pcd-binary", "pcd-compressed",
                                                            "pcd-ascii", "ply-binary", "ply-ascii"])
def test_reads_what_open3d_writes(tmp_path, o3d, name, options):
    cloud = make_cloud(n=3000, wide=False)
    cloud.fields["range"][0] = 1e300  # Open3D's ascii writer turns float64 max into inf
    keep = ["x", "y", "z", "intensity", "ring", "tag", "label", "range", "flat"]
    if name.endswith(".pcd"):
        keep += ["delta", "offset", "t"]  # Open3D's PLY cannot hold int8, int16 or uint32
    cloud = Cloud({k: cloud.fields[k] for k in keep})
    path = tmp_path / name
    assert o3d.t.io.write_point_cloud(str(path), o3d_cloud(o3d, cloud), **options)
    read = load(path)
    theirs = o3d.t.io.read_point_cloud(str(path)).point
    assert set(read.fields) == set(cloud.fields)  # Open3D does not keep the field order
    np.testing.assert_array_equal(read.positions.astype(np.float32), theirs.positions.numpy())
    for field, values in cloud.fields.items():
        assert read.fields[field].dtype == values.dtype, field
        if field not in "xyz":
            np.testing.assert_array_equal(read.fields[field], theirs[field].numpy()[:, 0],
                                          err_msg=field)
        if "write_ascii" not in options:  # Open3D's ascii writer rounds to fewer digits
            np.testing.assert_array_equal(read.fields[field], values, err_msg=field)


@pytest.mark.parametrize("data", PCD_MODES)
def test_open3d_reads_what_we_write(tmp_path, o3d, data):
    cloud = make_cloud(n=3000, wide=False)
    path = save(cloud, tmp_path / "ours.pcd", data=data)
    t = o3d.t.io.read_point_cloud(str(path))
    np.testing.assert_array_equal(t.point.positions.numpy(), cloud.positions.astype(np.float32))
    for field in ("intensity", "ring", "label", "range", "flat"):
        np.testing.assert_array_equal(t.point[field].numpy()[:, 0], cloud.fields[field])


PLY_DTYPES = ["bool", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
              "float32", "float64"]


@pytest.mark.parametrize("data", ["binary", "ascii"])
def test_open3d_reads_every_field_of_our_ply(tmp_path, o3d, data):
    """Open3D's tensor reader skips char, short, ushort and uint properties: every field of
    every dtype we write must reach it, with its values, and come back from its writer."""
    rng = np.random.default_rng(3)
    n = 200
    fields = {"x": rng.normal(size=n).astype(np.float32), "y": rng.normal(size=n).astype(
        np.float32), "z": rng.normal(size=n).astype(np.float32)}
    for name in PLY_DTYPES:
        dtype = np.dtype(name)
        if dtype.kind == "b":
            values = rng.random(n) < 0.5
        elif dtype.kind == "f":
            values = rng.normal(0, 1e3, n).astype(dtype)
        else:
            info = np.iinfo(dtype)
            values = rng.integers(max(info.min, -2**40), min(info.max, 2**40), n, dtype=dtype,
                                  endpoint=True)
            values[:2] = max(info.min, -2**40), min(info.max, 2**40)
        fields[f"f_{name}"] = values
    cloud = Cloud(fields)
    path = save(cloud, tmp_path / "ours.ply", data=data)
    theirs = o3d.t.io.read_point_cloud(str(path)).point
    assert set(theirs) == {"positions", *(f for f in fields if f not in "xyz")}
    np.testing.assert_array_equal(theirs.positions.numpy(), cloud.positions.astype(np.float32))
    for name in PLY_DTYPES:
        np.testing.assert_array_equal(theirs[f"f_{name}"].numpy()[:, 0],
                                      fields[f"f_{name}"], err_msg=name)
    again = tmp_path / "theirs.ply"
    assert o3d.t.io.write_point_cloud(str(again), o3d.t.io.read_point_cloud(str(path)))
    read = load(again)
    for name in PLY_DTYPES:  # Open3D drops our comments: the values in the stored type
        np.testing.assert_array_equal(read.fields[f"f_{name}"], fields[f"f_{name}"],
                                      err_msg=name)
    assert_same(load(path), cloud)


# --------------------------------------------------------------------------------------------
# Bad inputs
# --------------------------------------------------------------------------------------------

def test_missing_directory_and_empty(tmp_path):
    with pytest.raises(InputError, match=r"nope\.pcd: no such file"):
        load(tmp_path / "nope.pcd")
    (tmp_path / "folder.pcd").mkdir()
    with pytest.raises(InputError, match=r"folder\.pcd: is a directory"):
        load(tmp_path / "folder.pcd")
    for ext in set(FORMATS) - {"bin"}:  # a 0-byte KITTI scan is a valid empty cloud
        (tmp_path / f"empty.{ext}").write_bytes(b"")
        with pytest.raises(InputError, match=rf"empty\.{ext}: the file is empty \(0 bytes\)"):
            load(tmp_path / f"empty.{ext}")


def test_unknown_extension(tmp_path):
    (tmp_path / "scan.e57").write_bytes(b"ASTM-E57")
    with pytest.raises(UnsupportedFormatError, match=r"scan\.e57.*known extensions"):
        load(tmp_path / "scan.e57")


@pytest.mark.parametrize("ext, match", [("pcd", "not a PCD file"), ("ply", "not a PLY file")])
def test_garbage_files(tmp_path, ext, match):
    rng = np.random.default_rng(5)
    (tmp_path / f"random.{ext}").write_bytes(rng.bytes(100_000))
    with pytest.raises(InputError, match=rf"random\.{ext}: {match}"):
        load(tmp_path / f"random.{ext}")
    (tmp_path / f"notes.{ext}").write_text("shopping list\neggs\nmilk\n")
    with pytest.raises(InputError, match=rf"notes\.{ext}: {match}"):
        load(tmp_path / f"notes.{ext}")


def test_truncated_binary_pcd(tmp_path):
    path = save(make_cloud(n=100), tmp_path / "cut.pcd")
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(InputError, match=r"cut\.pcd: header declares 100 points .* truncated"):
        load(path)


def test_truncated_binary_compressed_pcd(tmp_path):
    path = save(make_cloud(n=100), tmp_path / "cut.pcd", data="binary_compressed")
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(InputError, match=r"cut\.pcd: compressed block .* truncated"):
        load(path)


def test_corrupt_binary_compressed_pcd(tmp_path):
    path = tmp_path / "bad.pcd"
    stream = b"\x00a" + bytes((1 << 5, 9)) + b"\x1fx"
    path.write_bytes(pcd_header("xyz", [4] * 3, "FFF", width=1, data="binary_compressed")
                     + struct.pack("<II", len(stream), 12) + stream)
    with pytest.raises(InputError, match=r"bad\.pcd: binary_compressed data is corrupt"):
        load(path)
    path.write_bytes(pcd_header("xyz", [4] * 3, "FFF", width=2, data="binary_compressed")
                     + struct.pack("<II", 4, 12) + b"\x02abc")
    with pytest.raises(InputError, match=r"declares 2 points \(24 bytes\).*expands to 12"):
        load(path)


def test_huge_points_in_tiny_file_fails_fast(tmp_path):
    path = tmp_path / "huge.pcd"
    for data in ("binary", "binary_compressed", "ascii"):
        path.write_bytes(pcd_header("xyz", [4] * 3, "FFF", width=10**12, data=data)
                         + bytes(1000))
        start = time.perf_counter()
        with pytest.raises(InputError, match=r"huge\.pcd: .*1000000000000 points"):
            load(path)
        assert time.perf_counter() - start < 0.5


def test_points_must_match_width_height(tmp_path):
    path = tmp_path / "grid.pcd"
    path.write_bytes(pcd_header("xyz", [4] * 3, "FFF", width=4, height=2, points=5)
                     + bytes(12 * 8))
    with pytest.raises(InputError, match=r"WIDTH 4 x HEIGHT 2 = 8 points but POINTS 5"):
        load(path)


def test_bad_pcd_headers(tmp_path):
    path = tmp_path / "h.pcd"
    cases = [
        (pcd_header("xyz", [4, 4], "FFF"), "3 FIELDS but 2 SIZE"),
        (pcd_header("xyz", [4] * 3, "FFX"), "TYPE X SIZE 4"),
        (pcd_header("xyz", [4] * 3, "FFF", data="zip"), "DATA is 'zip'"),
        (pcd_header("xyw", [4] * 3, "FFF"), "no 'z' field"),
        (pcd_header("xyz", [4] * 3, "FFF").replace(b"DATA binary\n", b""), "no DATA line"),
        (pcd_header("xyz", [4] * 3, "FFF").replace(b"WIDTH 4", b"WIDTH many"), "line 5"),
    ]
    for content, match in cases:
        path.write_bytes(content + (bytes(48) if b"DATA" in content else b""))
        with pytest.raises(InputError, match=rf"h\.pcd: .*{match}"):
            load(path)


ZERO_FILES = {
    "binary.pcd": pcd_header("xyz", [4] * 3, "FFF", width=0),
    "binary_compressed.pcd": pcd_header("xyz", [4] * 3, "FFF", width=0,
                                        data="binary_compressed") + struct.pack("<II", 0, 0),
    "no_size_header.pcd": pcd_header("xyz", [4] * 3, "FFF", width=0, data="binary_compressed"),
    "ascii.pcd": pcd_header("xyz", [4] * 3, "FFF", width=0, data="ascii") + b"\n",
    "ascii.ply": b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                 b"property float y\nproperty float z\nend_header\n",
    "binary.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\n"
                  b"property float y\nproperty float z\nend_header\n",
    "000000.bin": b"",
}


@pytest.mark.parametrize("name", ZERO_FILES)
def test_zero_point_files_are_empty_clouds(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(ZERO_FILES[name])
    cloud = load(path)
    assert len(cloud) == 0
    expected = ["x", "y", "z", "intensity"] if name.endswith(".bin") else ["x", "y", "z"]
    assert cloud.field_names == expected
    assert all(v.dtype == np.float32 and v.shape == (0,) for v in cloud.fields.values())
    assert cloud.positions.shape == (0, 3)


def test_zero_point_pcd_keeps_field_shapes_and_padding_rules(tmp_path):
    path = tmp_path / "zero.pcd"
    for data in PCD_MODES:
        path.write_bytes(pcd_header(["x", "y", "z", "_", "normal", "ring"], [8, 8, 8, 1, 4, 2],
                                    "FFFUFU", [1, 1, 1, 3, 3, 1], width=0, data=data))
        cloud = load(path)
        assert cloud.field_names == ["x", "y", "z", "normal", "ring"]
        assert cloud.fields["normal"].shape == (0, 3)
        assert cloud.fields["normal"].dtype == np.float32
        assert cloud.fields["ring"].dtype == np.uint16 and cloud.fields["x"].dtype == np.float64


WRITES = [("scan.pcd", {"data": "binary"}), ("scan.pcd", {"data": "binary_compressed"}),
          ("scan.pcd", {"data": "ascii"}), ("scan.ply", {"data": "binary"}),
          ("scan.ply", {"data": "ascii"}), ("000000.bin", {})]


@pytest.mark.parametrize("name, options", WRITES)
def test_every_writer_writes_an_empty_cloud_that_reads_back(tmp_path, name, options):
    cloud = make_cloud(n=0, wide=name.endswith(".pcd"))
    if name.endswith(".bin"):
        cloud = Cloud({k: cloud.fields[k] for k in ("x", "y", "z", "intensity")})
    read = load(save(cloud, tmp_path / name, **options))
    assert len(read) == 0
    assert_same(read, cloud)


def test_empty_files_with_data_after_them_are_refused(tmp_path):
    path = tmp_path / "zero.pcd"
    path.write_bytes(pcd_header("xyz", [4] * 3, "FFF", width=0, data="ascii") + b"1 2 3\n")
    with pytest.raises(InputError, match=r"declares 0 points but the ascii data goes on at "
                                         r"line 10"):
        load(path)
    path.write_bytes(pcd_header("xyz", [4] * 3, "FFF", width=0, data="binary_compressed")
                     + struct.pack("<II", 4, 12) + b"\x02abc")
    with pytest.raises(InputError, match=r"declares 0 points \(0 bytes\).*expands to 12"):
        load(path)


@pytest.mark.parametrize("row, match", [
    ("1 2", r"line 12 has 2 values, expected 3"),
    ("1 2 3 4", r"line 12 has 4 values, expected 3"),
    ("1 two 3", r"line 12: 'two' is not a valid float32 value for field 'y'"),
])
def test_ascii_pcd_bad_row(tmp_path, row, match):
    path = tmp_path / "bad.pcd"
    # 1 comment line + 9 header lines; data starts on line 11.
    path.write_bytes(b"# comment\n" + pcd_header("xyz", [4] * 3, "FFF", width=3, data="ascii")
                     + f"0 0 0\n{row}\n1 1 1\n".encode())
    with pytest.raises(InputError, match=rf"bad\.pcd: {match}"):
        load(path)


def test_ascii_pcd_row_count(tmp_path):
    path = tmp_path / "rows.pcd"
    path.write_bytes(pcd_header("xyz", [4] * 3, "FFF", width=3, data="ascii") + b"0 0 0\n")
    with pytest.raises(InputError, match=r"declares 3 points but the ascii data has only 1 lines"):
        load(path)
    path.write_bytes(pcd_header("xyz", [4] * 3, "FFF", width=1, data="ascii") + b"0 0 0\n1 1 1\n")
    with pytest.raises(InputError, match=r"declares 1 points but the ascii data"):
        load(path)
    path.write_bytes(pcd_header("xyz", [1, 1, 1], "UUU", width=1, data="ascii") + b"0 0 300\n")
    with pytest.raises(InputError, match=r"line 10: '300' is not a valid uint8"):
        load(path)


PLY_XYZ = "ply\nformat {fmt} 1.0\nelement vertex {n}\nproperty float x\nproperty float y\n" \
          "property float z\nend_header\n"


def test_ply_more_vertices_than_data(tmp_path):
    path = tmp_path / "short.ply"
    header = PLY_XYZ.format(fmt="binary_little_endian", n=1000).encode()
    path.write_bytes(header + np.zeros((10, 3), np.float32).tobytes())
    with pytest.raises(InputError, match=r"short\.ply: header declares 1000 vertices .* "
                                         r"holds 120 bytes .* truncated"):
        load(path)
    path.write_text(PLY_XYZ.format(fmt="ascii", n=3) + "0 0 0\n1 1 1\n")
    with pytest.raises(InputError, match=r"short\.ply: header declares 3 points .* only 2 lines"):
        load(path)


def test_ply_no_data_after_header(tmp_path):
    path = tmp_path / "nodata.ply"
    path.write_text(PLY_XYZ.format(fmt="binary_little_endian", n=5))
    with pytest.raises(InputError, match=r"nodata\.ply: .* holds 0 bytes .* truncated"):
        load(path)
    path.write_text(PLY_XYZ.format(fmt="ascii", n=5))
    with pytest.raises(InputError, match=r"nodata\.ply: header declares 5 points .* only 0 lines"):
        load(path)


def test_ply_bad_headers(tmp_path):
    path = tmp_path / "h.ply"
    cases = [
        (PLY_XYZ.replace("property float z\n", "property list uchar float z\n"),
         "vertex property 'z' is a list"),
        (PLY_XYZ.replace("property float z\n", "property float w\n"), "no 'z' field"),
        (PLY_XYZ.replace("property float z\n", "property half z\n"), "unknown property"),
        (PLY_XYZ.replace("end_header\n", ""), "no end_header"),
        (PLY_XYZ.replace("vertex", "points"), "no 'vertex' element"),
    ]
    for content, match in cases:
        data = bytes(12) if "end_header" in content else b""
        path.write_bytes(content.format(fmt="binary_little_endian", n=1).encode() + data)
        with pytest.raises(InputError, match=match):
            load(path)
    path.write_text(PLY_XYZ.format(fmt="ascii", n=2) + "0 0 0\n0 x 0\n")
    with pytest.raises(InputError, match=r"h\.ply: line 9: 'x' is not a valid float32"):
        load(path)


def test_kitti_size_not_a_multiple_of_16(tmp_path):
    path = tmp_path / "000000.bin"
    path.write_bytes(bytes(17))
    with pytest.raises(InputError, match=r"000000\.bin: 17 bytes is not a multiple of 16"):
        load(path)


# --------------------------------------------------------------------------------------------
# Writer paths and atomicity
# --------------------------------------------------------------------------------------------

def test_save_creates_parent_folders(tmp_path):
    path = save(make_cloud(n=5), tmp_path / "a" / "b" / "scan.pcd")
    assert path.is_file()


def test_save_refuses_directory_and_file_parent(tmp_path):
    (tmp_path / "out.pcd").mkdir()
    with pytest.raises(OutputError, match=r"out\.pcd: is a directory"):
        save(make_cloud(n=5), tmp_path / "out.pcd")
    (tmp_path / "file").write_text("x")
    for target in (tmp_path / "file" / "scan.pcd", tmp_path / "file" / "sub" / "scan.ply"):
        with pytest.raises(OutputError, match=r"because .*file is a file"):
            save(make_cloud(n=5, wide=False), target)


def test_save_rejects_options_of_other_formats(tmp_path):
    with pytest.raises(TypeError, match="no option drop_fields"):
        save(make_cloud(n=5, wide=False), tmp_path / "scan.ply", drop_fields=True)
    with pytest.raises(OutputError, match="PLY data mode 'binary_compressed'"):
        save(make_cloud(n=5, wide=False), tmp_path / "scan.ply", data="binary_compressed")


class _FailingFile:
    """A file whose ``fail_at``-th write stores half its bytes and then raises."""

    def __init__(self, path, mode, fail_at):
        self._file = open(path, mode)
        self._writes = 0
        self._fail_at = fail_at

    def write(self, data):
        self._writes += 1
        if self._writes == self._fail_at:
            self._file.write(bytes(data)[: len(data) // 2])
            self._file.flush()
            raise OSError(28, "No space left on device")
        return self._file.write(data)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._file.close()


@pytest.mark.parametrize("name, options, fail_at", [
    ("scan.pcd", {}, 2), ("scan.pcd", {"data": "binary_compressed"}, 3),
    ("scan.pcd", {"data": "ascii"}, 2), ("scan.ply", {}, 2), ("000000.bin", {}, 1),
])
def test_writer_failing_mid_way_leaves_nothing(tmp_path, monkeypatch, name, options, fail_at):
    import smokeclean.io as sio

    module = sio.READERS[guess_format(name)].__module__.rsplit(".", 1)[1]
    monkeypatch.setattr(getattr(sio, module), "open",
                        lambda path, mode: _FailingFile(path, mode, fail_at), raising=False)
    cloud = make_cloud(n=50, wide=False)
    if name.endswith(".bin"):
        options = {"drop_fields": True}
    with pytest.raises(OutputError, match=rf"{name}: cannot be written \(No space left"):
        save(cloud, tmp_path / "out" / name, **options)
    assert list((tmp_path / "out").iterdir()) == []


def test_failing_writer_keeps_the_old_file(tmp_path, monkeypatch):
    path = save(make_cloud(n=5), tmp_path / "scan.pcd")
    before = path.read_bytes()

    def boom(f, fields, n):
        f.write(b"half")
        raise KeyboardInterrupt

    monkeypatch.setattr(pcd, "_write_binary", boom)
    with pytest.raises(KeyboardInterrupt):
        save(make_cloud(n=9), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["scan.pcd"]


@pytest.mark.parametrize("ext, data", [("pcd", "ascii"), ("pcd", "binary_compressed"),
                                       ("ply", None)])
def test_every_float_bit_pattern_round_trips(tmp_path, ext, data):
    """Random finite float32/float64 bit patterns (subnormals included) come back bit-exact."""
    rng = np.random.default_rng(6)
    f4 = rng.integers(0, 2**32, 20000, dtype=np.uint64).astype(np.uint32).view(np.float32)
    f8 = rng.integers(0, 2**64, 20000, dtype=np.uint64).view(np.float64)
    f4, f8 = f4[np.isfinite(f4)][:15000], f8[np.isfinite(f8)][:15000]
    cloud = Cloud({"x": f4, "y": f4[::-1].copy(), "z": f8})
    options = {"data": data} if data else {}
    read = load(save(cloud, tmp_path / f"bits.{ext}", **options))
    for axis in "xyz":
        assert read.fields[axis].tobytes() == cloud.fields[axis].tobytes()


def test_ply_ascii_skips_scalar_elements_before_vertex(tmp_path):
    path = tmp_path / "pre.ply"
    path.write_text("ply\nformat ascii 1.0\nelement camera 2\nproperty float f\n"
                    "element vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
                    "end_header\n1.5\n2.5\n7 8 9\n")
    np.testing.assert_array_equal(load(path).positions, [[7, 8, 9]])


def test_format_override(tmp_path):
    path = save(make_cloud(n=10), tmp_path / "scan.dat", format="pcd")
    assert_same(load(path, format="pcd"), make_cloud(n=10))


# --------------------------------------------------------------------------------------------
# LAS and LAZ
# --------------------------------------------------------------------------------------------

LAS_EXTRA_TYPES = ["u1", "i1", "u2", "i2", "u4", "i4", "u8", "i8", "f4", "f8", "3f8", "2i2"]


def random_dimension(rng, dimension, n: int) -> np.ndarray:
    """Random values over the whole range of a laspy dimension (NaN and inf among floats)."""
    shape = (n, dimension.num_elements) if dimension.num_elements > 1 else (n,)
    dtype = np.dtype(dimension.dtype).base if dimension.dtype is not None else np.dtype("u1")
    if dtype.kind == "f":
        values = rng.normal(0, 1e6, shape).astype(dtype)
        values.reshape(-1)[:3] = [np.nan, np.inf, -0.0]
        return values
    if dimension.kind.name == "BitField":
        return rng.integers(0, 2**dimension.num_bits, shape, dtype=dtype)
    info = np.iinfo(dtype)
    return rng.integers(info.min, info.max, shape, dtype=dtype, endpoint=True)


def write_laspy_file(path, point_format: int = 3, n: int = 200, seed: int = 0):
    """A LAS/LAZ file written by laspy itself: every standard dimension random, every extra-bytes
    type, a scaled extra dimension, a WKT CRS and a custom VLR. Returns the LasData."""
    import laspy

    rng = np.random.default_rng(seed)
    header = laspy.LasHeader(point_format=point_format)
    header.scales = np.array([0.001, 0.001, 0.01])
    header.offsets = np.array([412000.0, 6.5e6, -20.0])
    header.add_extra_dims([laspy.ExtraBytesParams(f"e_{t}", t, f"a {t} field")
                           for t in LAS_EXTRA_TYPES])
    header.add_extra_dims([laspy.ExtraBytesParams("range_m", "u4", "range", offsets=[0.0],
                                                  scales=[0.004])])
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr('PROJCS["WGS 84 / UTM 33N"]'))
    header.vlrs.append(laspy.VLR("smokeclean-test", 42, "a custom record", b"\x01\x02\x03"))
    data = laspy.LasData(header)
    data.points = laspy.ScaleAwarePointRecord.zeros(n, header=header)
    for name in header.point_format.dimension_names:
        dimension = header.point_format.dimension_by_name(name)
        if name in ("X", "Y", "Z"):
            data[name] = rng.integers(-2**31, 2**31, n, dtype=np.int32)
        elif name == "range_m":
            data[name] = rng.integers(0, 2**32, n, dtype=np.uint32).astype(np.float64) * 0.004
        else:
            data[name] = random_dimension(rng, dimension, n)
    data.write(str(path))
    return laspy.read(str(path))


def assert_las_dimensions_equal(ours_path, theirs) -> None:
    """Every dimension of the file at ``ours_path`` equals that of LasData ``theirs``, bitwise."""
    import laspy

    ours = laspy.read(str(ours_path))
    assert list(ours.point_format.dimension_names) == list(theirs.point_format.dimension_names)
    for name in theirs.point_format.dimension_names:
        assert np.asarray(ours[name]).tobytes() == np.asarray(theirs[name]).tobytes(), name
    assert ours.header.point_format.id == theirs.header.point_format.id
    assert ours.header.version == theirs.header.version
    np.testing.assert_array_equal(ours.header.scales, theirs.header.scales)
    np.testing.assert_array_equal(ours.header.offsets, theirs.header.offsets)
    assert [(v.user_id, v.record_id) for v in ours.header.vlrs] == \
        [(v.user_id, v.record_id) for v in theirs.header.vlrs]


@pytest.mark.parametrize("point_format", [0, 3, 6, 8])
@pytest.mark.parametrize("ext", ["las", "laz"])
def test_las_round_trip_keeps_every_dimension(tmp_path, point_format, ext):
    source = write_laspy_file(tmp_path / f"in.{ext}", point_format, seed=point_format)
    cloud = load(tmp_path / f"in.{ext}")
    assert cloud.field_names[:4] == ["x", "y", "z", "intensity"]
    assert cloud.fields["x"].dtype == np.float64
    np.testing.assert_array_equal(cloud.fields["x"], np.asarray(source.x))
    np.testing.assert_array_equal(cloud.fields["intensity"], np.asarray(source.intensity))
    assert cloud.fields["e_3f8"].shape == (len(cloud), 3)
    assert cloud.fields["range_m"].dtype == np.float64
    assert cloud.las_header.point_format.id == point_format
    out = save(cloud, tmp_path / f"out.{ext}")
    assert out.read_bytes()[104] & 0x80 == (0x80 if ext == "laz" else 0)  # LAZ flag of the id
    assert_las_dimensions_equal(out, source)
    again = load(out)
    assert_same(again, cloud)
    wkt = [v for v in again.las_header.vlrs if v.record_id == 2112]
    assert wkt and "UTM 33N" in wkt[0].string


def test_las_subset_keeps_the_header_and_updates_counts(tmp_path):
    import laspy

    source = write_laspy_file(tmp_path / "in.las", 6)
    cloud = load(tmp_path / "in.las")
    keep = np.arange(len(cloud)) % 3 == 0
    out = save(cloud.select(keep), tmp_path / "subset.laz")
    read = laspy.read(str(out))
    assert read.header.point_count == keep.sum()
    np.testing.assert_array_equal(read.x, np.asarray(source.x)[keep])
    np.testing.assert_allclose(read.header.mins, [np.min(read.x), np.min(read.y), np.min(read.z)])
    np.testing.assert_array_equal(read.header.offsets, source.header.offsets)


def test_non_las_cloud_written_as_las(tmp_path):
    import laspy

    n = 300
    rng = np.random.default_rng(7)
    cloud = Cloud({
        "x": rng.normal(0, 30, n).astype(np.float32), "y": rng.normal(5e3, 30, n),
        "z": rng.normal(0, 2, n).astype(np.float32),
        "intensity": rng.integers(0, 256, n).astype(np.float32),  # whole counts: LAS intensity
        "ring": rng.integers(0, 128, n).astype(np.uint16),
        "t": rng.integers(0, 2**32, n, dtype=np.uint64).astype(np.uint32),
        "stamp": rng.integers(-2**62, 2**62, n), "id": rng.integers(0, 2**64, n, np.uint64),
        "tag": rng.integers(-128, 128, n).astype(np.int8),
        "range": np.r_[np.nan, np.inf, rng.uniform(0, 1e3, n - 2)],
        "normal": rng.normal(size=(n, 3)).astype(np.float32), "smoke": rng.random(n) < 0.1,
    })
    for ext in ("las", "laz"):
        path = save(cloud, tmp_path / f"cloud.{ext}")
        header = laspy.read(str(path)).header
        assert header.point_format.id == 0
        np.testing.assert_array_equal(header.scales, [1e-4] * 3)
        np.testing.assert_array_equal(header.offsets, np.round((cloud.positions.min(0)
                                                                + cloud.positions.max(0)) / 2))
        read = load(path)
        assert np.abs(read.positions - cloud.positions).max() <= 0.5e-4 + 1e-9
        np.testing.assert_array_equal(read.fields["intensity"], cloud.fields["intensity"])
        assert read.fields["intensity"].dtype == np.uint16
        for name in ("ring", "t", "stamp", "id", "tag", "range", "normal"):
            assert read.fields[name].dtype == cloud.fields[name].dtype, name
            assert read.fields[name].tobytes() == cloud.fields[name].tobytes(), name
        np.testing.assert_array_equal(read.fields["smoke"], cloud.fields["smoke"])
        assert not read.fields["classification"].any() and not read.fields["user_data"].any()
        assert_same(load(save(read, tmp_path / f"again.{ext}")), read)  # a fixed point


@pytest.mark.parametrize("fields, point_format", [
    ({"gps_time": np.array([1.5, 2.5])}, 1),
    ({"red": np.array([1, 65535], np.uint16)}, 2),
    ({"classification": np.array([2, 200], np.uint8)}, 6),  # > 31: not in formats 0 to 5
    ({"nir": np.array([3, 4], np.uint16), "gps_time": np.array([0.0, 1.0])}, 8),
])
def test_las_point_format_follows_the_fields(tmp_path, fields, point_format):
    cloud = Cloud({"x": np.zeros(2), "y": np.ones(2), "z": np.zeros(2), **fields})
    read = load(save(cloud, tmp_path / "f.las"))
    assert read.las_header.point_format.id == point_format
    for name, values in fields.items():
        np.testing.assert_array_equal(read.fields[name], values)


def test_las_source_format_grows_to_hold_new_fields(tmp_path):
    write_laspy_file(tmp_path / "in.las", 6)
    cloud = load(tmp_path / "in.las")
    colour = np.arange(len(cloud), dtype=np.uint16)
    coloured = cloud.with_field("red", colour).with_field("green", colour)
    read = load(save(coloured, tmp_path / "out.las"))
    assert read.las_header.point_format.id == 7 and str(read.las_header.version) == "1.4"
    np.testing.assert_array_equal(read.fields["red"], colour)
    assert not read.fields["blue"].any()
    for name in cloud.field_names:
        assert read.fields[name].tobytes() == cloud.fields[name].tobytes(), name
    np.testing.assert_array_equal(read.las_header.scales, cloud.las_header.scales)
    write_laspy_file(tmp_path / "legacy.las", 3)
    legacy = load(tmp_path / "legacy.las")
    with pytest.raises(OutputError, match=r"classification no longer fit the source's LAS point "
                                          r"format 3"):
        save(legacy.with_field("classification", np.full(len(legacy), 64)), tmp_path / "x.las")


@pytest.mark.parametrize("point_format", [3, 6])
def test_mark_low_noise_sets_classification_7_only(tmp_path, point_format):
    from smokeclean.io.las import LOW_NOISE, mark_low_noise

    write_laspy_file(tmp_path / "map.laz", point_format)
    cloud = load(tmp_path / "map.laz")
    removed = np.random.default_rng(3).random(len(cloud)) < 0.3
    marked = load(save(mark_low_noise(cloud, removed), tmp_path / "map.marked.laz"))
    assert LOW_NOISE == 7
    np.testing.assert_array_equal(marked.fields["classification"][removed], 7)
    np.testing.assert_array_equal(marked.fields["classification"][~removed],
                                  cloud.fields["classification"][~removed])
    for name in cloud.field_names:
        if name != "classification":
            assert marked.fields[name].tobytes() == cloud.fields[name].tobytes(), name
    assert marked.las_header.point_format.id == point_format
    plain = mark_low_noise(Cloud.from_arrays(np.ones((4, 3))), np.array([1, 0, 0, 1], bool))
    np.testing.assert_array_equal(load(save(plain, tmp_path / "p.las")).fields["classification"],
                                  [7, 0, 0, 7])
    with pytest.raises(ValueError, match="shape"):
        mark_low_noise(cloud, removed[:-1])


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_empty_las_round_trip(tmp_path, ext):
    write_laspy_file(tmp_path / f"in.{ext}", 6)
    cloud = load(tmp_path / f"in.{ext}")
    empty = load(save(cloud.select(np.zeros(len(cloud), bool)), tmp_path / f"empty.{ext}"))
    assert len(empty) == 0
    assert empty.field_names == cloud.field_names
    assert all(empty.fields[k].dtype == v.dtype for k, v in cloud.fields.items())
    assert empty.fields["e_3f8"].shape == (0, 3)
    fresh = load(save(Cloud.from_arrays(np.zeros((0, 3), np.float32)), tmp_path / f"e2.{ext}"))
    assert len(fresh) == 0 and fresh.las_header.point_format.id == 0


def test_las_writer_refusals(tmp_path):
    base = Cloud.from_arrays(np.ones((3, 3)))
    cases = [
        (Cloud.from_arrays(np.array([[0, 0, np.nan], [1, 1, 1]])), "1 points have NaN or inf"),
        (base.with_field("half", np.ones(3, np.float16)), "'half' .*float16.* no LAS"),
        (base.with_field("wide", np.ones((3, 4))), "'wide' .*shape \\(3, 4\\)"),
        (base.with_field("n" * 33, np.ones(3)), "cannot be a LAS extra-bytes name"),
        (base.with_field("X", np.ones(3)), "'X' cannot be a LAS extra-bytes name"),
        (base.with_field("offsets", np.ones(3)), "'offsets' cannot be a LAS extra-bytes"),
        (base.with_field("return_num", np.ones(3)), "laspy reserves"),  # laspy's old alias
        (base.with_field("intensity", np.array([0.5, 1, 2])),
         "'intensity' holds values LAS intensity cannot hold exactly"),
        (base.with_field("intensity", np.array([-1, 1, 2])), r"in \[0, 65535\]"),
        (base.with_field("gps_time", np.array([-2**63, 0, 1])), "float64 values, integers up"),
        (base.with_field("scan_angle_rank", np.ones(3, np.int8)).with_field(
            "overlap", np.ones(3, np.uint8)), "no LAS point format has all of"),
        (Cloud.from_arrays(np.array([[0, 0, 0], [1e6, 0, 0]]) * 1e4), "too wide|more than LAS"),
    ]
    for cloud, match in cases:
        with pytest.raises(OutputError, match=match):
            save(cloud, tmp_path / "bad.las")
    assert list(tmp_path.iterdir()) == []


def test_las_writer_failing_mid_way_leaves_nothing(tmp_path, monkeypatch):
    import laspy

    def half_then_fail(self, destination, do_compress=None, laz_backend=None):
        Path(destination).write_bytes(b"LASF" + bytes(100))
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(laspy.LasData, "write", half_then_fail)
    with pytest.raises(OutputError, match=r"scan\.laz: cannot be written \(No space left"):
        save(Cloud.from_arrays(np.ones((3, 3))), tmp_path / "out" / "scan.laz")
    assert list((tmp_path / "out").iterdir()) == []


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_truncated_and_corrupt_las(tmp_path, ext):
    write_laspy_file(tmp_path / f"in.{ext}", 3, n=2000)
    data = (tmp_path / f"in.{ext}").read_bytes()
    path = tmp_path / f"bad.{ext}"
    corrupt = [data[:len(data) // 2], data[:len(data) - 7], data[:300], data[:50], b"LASF",
               b"not a las file at all" * 20, data[:104] + b"\x63" + data[105:]]
    for content in corrupt:
        path.write_bytes(content)
        with pytest.raises(InputError) as error:
            load(path)
        message = str(error.value)
        assert message.startswith(f"{path}: ") and "\n" not in message
        assert any(word in message for word in ("truncated", "not a valid LAS", "point format"))


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_las_header_declaring_4e9_points_fails_without_allocating(tmp_path, ext):
    import tracemalloc

    write_laspy_file(tmp_path / f"in.{ext}", 6, n=100)
    data = bytearray((tmp_path / f"in.{ext}").read_bytes())
    data[107:111] = struct.pack("<I", 0)  # legacy count 0, as LAS 1.4 allows
    data[247:255] = struct.pack("<Q", 4 * 10**9)
    path = tmp_path / f"bomb.{ext}"
    path.write_bytes(bytes(data))
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match=rf"bomb\.{ext}: .*(4000000000 points|not a valid)"):
            load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 300 * 2**20


def _record_data_at(data: bytes, user_id: bytes, record_id: int) -> int:
    """Byte offset of the data of the first VLR (user_id, record_id) of a LAS file."""
    header_size, _, count = struct.unpack_from("<HII", data, 94)
    position = header_size
    for _ in range(count):
        length = struct.unpack_from("<H", data, position + 20)[0]
        if data[position + 2:position + 18].rstrip(b"\0") == user_id and \
                struct.unpack_from("<H", data, position + 18)[0] == record_id:
            return position + 54
        position += 54 + length
    raise AssertionError(f"no VLR {user_id!r} {record_id}")


def test_las_corrupt_counts_and_cut_headers_fail_with_one_line(tmp_path):
    """Found by fuzzing: laspy reads as many VLRs and EVLRs as the header declares, past the end
    of the file (4 x 10^9 took hours); lazrs allocates the chunk table a LAZ file declares (the
    process aborted); a header cut inside a field and an extra-bytes record of 0 values raised
    struct.error and ZeroDivisionError."""
    write_laspy_file(tmp_path / "in.laz", 6, n=50)
    laz = (tmp_path / "in.laz").read_bytes()
    write_laspy_file(tmp_path / "in.las", 6, n=50)
    las_data = (tmp_path / "in.las").read_bytes()
    point_offset = struct.unpack_from("<I", laz, 96)[0]
    table = struct.unpack_from("<q", laz, point_offset)[0]
    extra = _record_data_at(las_data, b"LASF_Spec", 4)
    cases = {
        "vlrs.las": (las_data[:100] + struct.pack("<I", 2**32 - 1) + las_data[104:],
                     "declares 4294967295 VLRs but only"),
        "evlrs.las": (las_data[:235] + struct.pack("<QI", 2**63, 7) + las_data[247:],
                      "declares 7 EVLRs but only 0"),
        "chunks.laz": (laz[:table + 4] + struct.pack("<I", 2**31) + laz[table + 8:],
                       "chunk table declares 2147483648 chunks"),
        "cut.las": (las_data[:25] + b"\x05" + las_data[26:94]  # LAS 1.5 fields cut off
                    + struct.pack("<HII", 21313, 300, 0) + las_data[104:362],
                    "not a valid LAS/LAZ file \\(unpack requires"),
        "zero.las": (las_data[:extra + 2] + b"\0\0" + las_data[extra + 4:],
                     "not a valid LAS/LAZ file \\(integer division"),
    }
    for name, (content, match) in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(InputError, match=rf"{name}: .*{match}"):
            load(tmp_path / name)


def test_laz_with_a_huge_chunk_size_does_not_abort(tmp_path):
    """Found by fuzzing: lazrs's parallel decompressor allocated the 3 GB chunk size a corrupt
    LASzip record declared, and the process aborted; the single-threaded one reads the points."""
    write_laspy_file(tmp_path / "in.laz", 3, n=20)
    data = bytearray((tmp_path / "in.laz").read_bytes())
    at = _record_data_at(bytes(data), b"laszip encoded", 22204) + 12
    data[at:at + 4] = struct.pack("<I", 3_288_289_280)
    (tmp_path / "chunky.laz").write_bytes(bytes(data))
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30)); "
            "from smokeclean.io import load; from smokeclean.errors import InputError\n"
            "try: print(len(load(sys.argv[1])))\nexcept InputError as e: print('refused')")
    result = subprocess.run([sys.executable, "-c", code, str(tmp_path / "chunky.laz")],
                            capture_output=True, text=True, check=False,
                            env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert result.returncode == 0, result.stderr[-500:]
    assert result.stdout.strip() in ("20", "refused")


def test_ply_property_named_twice_in_any_element(tmp_path):
    """Found by fuzzing: a repeated property in an element before the vertex raised numpy's
    ValueError while the reader sized that element."""
    path = tmp_path / "twice.ply"
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement camera 1\nproperty float x\n"
                     b"property float x\nelement vertex 1\nproperty float x\nproperty float y\n"
                     b"property float z\nend_header\n" + bytes(20))
    with pytest.raises(InputError, match=r"twice\.ply: PLY element 'camera' names property 'x' "
                                         r"twice \(line 5\)"):
        load(path)


def test_ply_ascii_huge_element_count_before_vertex(tmp_path):
    """Found by fuzzing: an element before the vertex declaring 10**30 rows overflowed
    str.split in the ascii reader (OverflowError)."""
    path = tmp_path / "huge.ply"
    path.write_text("ply\nformat ascii 1.0\nelement camera 1000000000000000000000000000000\n"
                    "property float f\nelement vertex 1\nproperty float x\nproperty float y\n"
                    "property float z\nend_header\n1.5\n7 8 9\n")
    with pytest.raises(InputError, match=r"huge\.ply: PLY ascii data ends before the vertex rows"):
        load(path)


def test_laz_decoder_panic_is_an_input_error(tmp_path):
    """Found by fuzzing: lazrs panics on some corrupt LAZ data (here a LASzip record listing no
    items), and pyo3 raises the panic as a BaseException that passed every except clause."""
    write_laspy_file(tmp_path / "in.laz", 3, n=20)
    data = bytearray((tmp_path / "in.laz").read_bytes())
    at = _record_data_at(bytes(data), b"laszip encoded", 22204) + 32  # the number of items
    data[at:at + 2] = b"\0\0"
    (tmp_path / "noitems.laz").write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"noitems\.laz: not a valid LAS/LAZ file \(.*LazItem"):
        load(tmp_path / "noitems.laz")


@pytest.mark.parametrize("name, fields, match", [
    ("m.las", {"intensity": np.array([1.5, 2.0], np.float32)}, "intensity"),
    ("m.laz", {"intensity": np.array([1.0, 2.0], np.float32), "half": np.zeros(2, np.float16)},
     "half"),
    ("m.ply", {"multi": np.zeros((2, 2), np.float32)}, "shape"),
    ("m.pcd", {"with space": np.zeros(2, np.float32)}, "with space"),
    ("m.bin", {"intensity": np.zeros(2, np.float32), "ring": np.zeros(2, np.uint16)}, "ring"),
])
def test_check_writable_raises_what_save_would_without_writing(tmp_path, name, fields, match):
    from smokeclean.io import check_writable

    cloud = Cloud.from_arrays(np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]), **fields)
    with pytest.raises(OutputError, match=match) as checked:
        check_writable(cloud, tmp_path / name)
    assert not list(tmp_path.iterdir())
    with pytest.raises(OutputError) as saved:
        save(cloud, tmp_path / name)
    assert str(checked.value) == str(saved.value) and not list(tmp_path.iterdir())
    fine = Cloud.from_arrays(np.array([[1.0, 2.0, 3.0]]), intensity=np.array([3.0], np.float32))
    check_writable(fine, tmp_path / name)
    assert not list(tmp_path.iterdir())
