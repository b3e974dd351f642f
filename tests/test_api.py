"""The Python API takes the objects users hold (arrays, structured arrays, dicts, Open3D clouds)
and gives the clean and smoke sides back in the same kind: a partition, every field and dtype
kept; a wrong object is one clear SmokecleanError."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import smokeclean
from smokeclean.cloud import Cloud
from smokeclean.errors import EmptyCloudError, InputError, MissingFieldError, SmokecleanError

from conftest import box_tunnel_scan
from test_pipeline import assert_partition


@pytest.fixture(scope="module")
def scan() -> Cloud:
    return box_tunnel_scan(beams=16)


@pytest.fixture(scope="module")
def reference(scan):
    return smokeclean.clean(scan)


@pytest.fixture(scope="module")
def o3d():
    from smokeclean._open3d import open3d

    return open3d()


def sorted_rows(rows: np.ndarray) -> np.ndarray:
    """The rows of a 2-D array (or the records of a structured one) in a canonical order."""
    if rows.dtype.names:
        return np.sort(rows)
    return rows[np.lexsort(rows.T[::-1])]


def assert_rows_partition(original: np.ndarray, clean: np.ndarray, smoke: np.ndarray) -> None:
    assert clean.dtype == smoke.dtype == original.dtype
    assert len(clean) + len(smoke) == len(original)
    merged = np.concatenate([clean, smoke])
    assert np.array_equal(sorted_rows(merged), sorted_rows(original.reshape(len(merged), -1)
                                                          if not original.dtype.names
                                                          else original.reshape(-1)))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_an_n_by_4_array_is_x_y_z_intensity(scan, reference, dtype):
    """clean(ndarray) used to raise AttributeError: no attribute 'positions'."""
    points = np.column_stack([scan.fields[k] for k in ("x", "y", "z", "intensity")]).astype(dtype)
    result = smokeclean.clean(points)
    assert np.array_equal(result.stage, reference.stage)
    clean, smoke = result.clean_as(points), result.smoke_as(points)
    assert clean.shape == (len(points) - result.smoke_mask.sum(), 4) and clean.dtype == dtype
    np.testing.assert_array_equal(clean, points[~result.smoke_mask])
    np.testing.assert_array_equal(smoke, points[result.smoke_mask])
    assert_rows_partition(points, clean, smoke)


def test_an_n_by_3_array_needs_a_preset_without_intensity(scan):
    points = scan.positions
    result = smokeclean.clean(points, preset="ror")
    assert result.clean_as(points).shape[1] == 3 and result.clean_as(points).dtype == np.float64
    assert_rows_partition(points, result.clean_as(points), result.smoke_as(points))
    with pytest.raises(MissingFieldError, match=r"no 'intensity' field \(the cloud has: x, y, "
                       r"z\).*preset without intensity stages"):
        smokeclean.clean(points)


def test_a_structured_array_keeps_its_dtype_and_every_field(scan, reference):
    n = len(scan)
    dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"),
                      ("t", "<u4"), ("ring", "<u2"), ("normal", "<f4", (3,)), ("flag", "?")])
    points = np.zeros(n, dtype)
    for name in ("x", "y", "z", "intensity", "ring"):
        points[name] = scan.fields[name]
    points["t"] = np.arange(n, dtype=np.uint32) * 97
    points["normal"] = np.random.default_rng(0).normal(size=(n, 3))
    points["flag"] = np.arange(n) % 3 == 0
    result = smokeclean.clean(points)
    assert np.array_equal(result.stage, reference.stage)
    assert result.cloud.fields["normal"].shape == (n, 3)
    clean, smoke = result.clean_as(points), result.smoke_as(points)
    assert_rows_partition(points, clean, smoke)
    np.testing.assert_array_equal(clean, points[~result.smoke_mask])
    # a structured array of every field, without an example to follow
    every = result.clean_as(np.ndarray)
    assert every.dtype == points.dtype and np.array_equal(every, clean)


def test_an_organised_structured_array_is_read_row_by_row(scan):
    n = len(scan) // 16 * 16
    dtype = np.dtype([("x", "f4"), ("y", "f4"), ("z", "f4"), ("intensity", "f4")])
    flat = np.zeros(n, dtype)
    for name in dtype.names:
        flat[name] = scan.fields[name][:n]
    result = smokeclean.clean(flat.reshape(16, -1))
    assert np.array_equal(result.stage, smokeclean.clean(flat).stage)
    assert result.clean_as(flat.reshape(16, -1)).ndim == 1


@pytest.mark.parametrize("layout", ["xyz", "positions"])
def test_a_dict_of_arrays_comes_back_with_its_keys(scan, reference, layout):
    if layout == "positions":
        points = {"positions": scan.positions.astype(np.float32),
                  "intensity": scan.fields["intensity"], "ring": scan.fields["ring"]}
    else:
        points = {k: scan.fields[k] for k in ("x", "y", "z", "intensity", "ring")}
    result = smokeclean.clean(points)
    assert np.array_equal(result.stage, reference.stage)
    clean, smoke = result.clean_as(points), result.smoke_as(points)
    assert list(clean) == list(points) == list(smoke)
    for key, values in points.items():
        assert clean[key].dtype == values.dtype and clean[key].shape[1:] == values.shape[1:]
        np.testing.assert_array_equal(clean[key], values[~result.smoke_mask])
        np.testing.assert_array_equal(smoke[key], values[result.smoke_mask])
    assert result.clean_as(dict).keys() == result.cloud.fields.keys()
    assert result.clean_as(smokeclean.Cloud) is not None and \
        result.clean_as(result.cloud).field_names == result.cloud.field_names


def test_an_open3d_tensor_cloud_keeps_every_attribute(tmp_path, o3d, scan):
    """clean(o3d.t.geometry.PointCloud) used to raise TypeError."""
    path = smokeclean.save(scan, tmp_path / "scan.pcd")
    pcd = o3d.t.io.read_point_cloud(str(path))
    result = smokeclean.clean(pcd)
    assert np.array_equal(result.stage, smokeclean.clean(smokeclean.load(path)).stage)
    clean, smoke = result.clean_as(pcd), result.smoke_as(pcd)
    assert isinstance(clean, o3d.t.geometry.PointCloud)
    for part in (clean, smoke):
        assert set(part.point) == set(pcd.point)
        for name in pcd.point:
            assert part.point[name].dtype == pcd.point[name].dtype, name
            assert part.point[name].shape[1:] == pcd.point[name].shape[1:], name
    assert_partition(smokeclean.from_open3d(pcd), smokeclean.from_open3d(clean),
                     smokeclean.from_open3d(smoke))
    np.testing.assert_array_equal(clean.point["intensity"].numpy(),
                                  pcd.point["intensity"].numpy()[~result.smoke_mask])
    # the input is not modified, and the result does not share its memory
    before = pcd.point["intensity"].numpy().copy()
    result.cloud.fields["intensity"][:] = -1
    np.testing.assert_array_equal(pcd.point["intensity"].numpy(), before)


OPEN3D_DTYPES = ["bool", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
                 "uint64", "float32", "float64"]


def test_to_and_from_open3d_round_trip_every_dtype(o3d):
    rng = np.random.default_rng(1)
    n = 50
    fields = {"x": rng.normal(size=n), "y": rng.normal(size=n), "z": rng.normal(size=n)}
    for name in OPEN3D_DTYPES:
        fields[f"f_{name}"] = (rng.random(n) * 100).astype(name)
    fields["normals"] = rng.normal(size=(n, 3)).astype(np.float32)
    cloud = Cloud(fields)
    pcd = smokeclean.to_open3d(cloud)
    assert pcd.point["positions"].dtype == o3d.core.float64
    assert pcd.point["f_uint16"].shape == (n, 1) and pcd.point["normals"].shape == (n, 3)
    back = smokeclean.from_open3d(pcd)
    assert set(back.fields) == set(cloud.fields)
    for name, values in cloud.fields.items():
        assert back.fields[name].dtype == values.dtype and back.fields[name].shape == \
            values.shape, name
        np.testing.assert_array_equal(back.fields[name], values, err_msg=name)
    mixed = Cloud({"x": np.zeros(2, np.float32), "y": np.zeros(2), "z": np.zeros(2)})
    assert smokeclean.to_open3d(mixed).point["positions"].dtype == o3d.core.float64
    assert smokeclean.to_open3d(box_tunnel_scan(beams=4, columns=8)).point["positions"].dtype \
        == o3d.core.float32


def test_a_legacy_open3d_cloud_partitions_and_says_it_holds_no_intensity(o3d, scan):
    """clean(o3d.geometry.PointCloud) used to raise TypeError."""
    legacy = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scan.positions))
    legacy.colors = o3d.utility.Vector3dVector(np.random.default_rng(2).random((len(scan), 3)))
    legacy.estimate_normals()
    result = smokeclean.clean(legacy, preset="ror")
    assert result.cloud.field_names == ["x", "y", "z", "colors", "normals"]
    clean, smoke = result.clean_as(legacy), result.smoke_as(legacy)
    assert isinstance(clean, o3d.geometry.PointCloud) and clean.has_normals()
    assert len(clean.points) + len(smoke.points) == len(legacy.points) > len(clean.points)
    np.testing.assert_array_equal(np.asarray(clean.colors),
                                  np.asarray(legacy.colors)[~result.smoke_mask])
    np.testing.assert_array_equal(np.asarray(smoke.points),
                                  np.asarray(legacy.points)[result.smoke_mask])
    with pytest.raises(MissingFieldError, match="legacy Open3D PointCloud holds none: read the "
                       "file with open3d.t.io.read_point_cloud"):
        smokeclean.clean(legacy)
    # a tensor cloud of the same points gives the same answer
    tensor = o3d.t.geometry.PointCloud.from_legacy(legacy, o3d.core.float64)
    assert np.array_equal(smokeclean.clean(tensor, preset="ror").stage, result.stage)


def test_to_legacy_open3d_refuses_to_drop_fields_unless_asked(o3d, scan):
    with pytest.raises(InputError, match="not intensity, ring, label; convert to the tensor "
                       r"cloud \(legacy=False\) or pass drop_fields=True"):
        smokeclean.to_open3d(scan, legacy=True)
    legacy = smokeclean.to_open3d(scan, legacy=True, drop_fields=True)
    np.testing.assert_array_equal(np.asarray(legacy.points), scan.positions)
    colored = Cloud.from_arrays(np.zeros((2, 3)), colors=np.array([[255, 0, 0], [0, 51, 255]],
                                                                   np.uint8))
    np.testing.assert_allclose(np.asarray(smokeclean.to_open3d(colored, legacy=True).colors),
                               [[1, 0, 0], [0, 0.2, 1]])


@pytest.mark.parametrize("obj, error, fragment", [
    ([[0, 0, 0]], InputError, "expected a smokeclean.Cloud, an (N, 3) or (N, 4) array"),
    ("scan.pcd", InputError, "got str"),
    (None, InputError, "got NoneType"),
    (np.zeros((5, 5)), InputError, "must be (N, 3) or (N, 4) numbers"),
    (np.zeros(5), InputError, "got shape (5,)"),
    (np.zeros((5, 3), bool), InputError, "of bool"),
    (np.zeros((5, 3), complex), InputError, "of complex128"),
    ({"x": np.zeros(3), "y": np.zeros(3)}, MissingFieldError, "no 'z' field"),
    ({"positions": np.zeros((3, 3)), "x": np.zeros(3)}, InputError, "not both"),
    ({"positions": np.zeros((3, 2))}, InputError, "positions must be an (N, 3) array"),
    ({0: np.zeros(3)}, InputError, "field names as keys"),
    ({"x": np.zeros(3), "y": np.zeros(3), "z": np.zeros(3), "i": 1.0}, InputError,
     "field 'i' is one value"),
    ({"x": np.zeros(3), "y": np.zeros(3), "z": np.zeros(4)}, InputError,
     "fields have different lengths"),
    (np.zeros(3, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("p", [("a", "f4")])]), InputError,
     "'p' is itself structured"),
    (np.zeros(3, [("x", "f4"), ("y", "f4")]), MissingFieldError, "needs x, y and z"),
])
def test_a_wrong_object_is_one_clear_error(obj, error, fragment):
    with pytest.raises(error) as caught:
        smokeclean.clean(obj, preset="ror")
    assert issubclass(caught.type, SmokecleanError)
    assert fragment in str(caught.value) and "\n" not in str(caught.value)


def test_wrong_open3d_objects_are_one_clear_error(o3d):
    with pytest.raises(InputError, match="expected an Open3D PointCloud .* got an Open3D "
                       "TriangleMesh"):
        smokeclean.clean(o3d.geometry.TriangleMesh.create_box())
    with pytest.raises(EmptyCloudError, match="holds no points"):
        smokeclean.clean(o3d.t.geometry.PointCloud())
    uneven = o3d.t.geometry.PointCloud(o3d.core.Tensor(np.zeros((3, 3), np.float32)))
    uneven.point["intensity"] = o3d.core.Tensor(np.zeros((4, 1), np.float32))
    with pytest.raises(InputError, match="fields have different lengths"):
        smokeclean.clean(uneven)
    with pytest.raises(InputError, match="dtype float16, which Open3D cannot hold"):
        smokeclean.to_open3d(Cloud.from_arrays(np.zeros((2, 3)), h=np.zeros(2, np.float16)))
    result = smokeclean.clean(np.zeros((4, 3)) + np.arange(4)[:, None], preset="ror")
    with pytest.raises(InputError, match="cannot give a cloud back as list"):
        result.clean_as([])
    with pytest.raises(InputError, match="cannot give a cloud back as an Open3D TriangleMesh"):
        result.clean_as(o3d.geometry.TriangleMesh)


def test_importing_and_cleaning_arrays_does_not_import_open3d():
    code = ("import sys, numpy as np, smokeclean\n"
            "pts = np.random.default_rng(0).normal(size=(500, 4)).astype('f4')\n"
            "r = smokeclean.clean(pts, preset='ror')\n"
            "r.clean_as(pts); r.clean_as({'x': 0, 'y': 0, 'z': 0}); r.clean_as(np.ndarray)\n"
            "assert 'open3d' not in sys.modules, 'open3d was imported'\n")
    subprocess.run([sys.executable, "-c", code], check=True,
                   env={**os.environ, "PYTHONPATH": os.getcwd()})
