"""Properties of every reader/writer pair: random clouds round trip exactly, and mutated files
raise only SmokecleanError (never another exception, never a large allocation)."""

from __future__ import annotations

import string
import tempfile
import tracemalloc
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from smokeclean.cloud import Cloud
from smokeclean.errors import SmokecleanError
from smokeclean.io import las, load, save

# Deterministic, so a failure in CI is a failure on every machine.
PROPERTY = settings(derandomize=True, database=None, deadline=None, max_examples=30,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

INTS = ["i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8"]
FLOATS = ["f2", "f4", "f8"]
# Bit patterns every float dtype must carry: NaN (quiet, signalling, negative), +-inf, -0.0,
# the smallest subnormal.
SPECIAL_BITS = {
    "f2": [0x7E00, 0x7C01, 0xFE00, 0x7C00, 0xFC00, 0x8000, 0x0001],
    "f4": [0x7FC00000, 0x7F800001, 0xFFC00000, 0x7F800000, 0xFF800000, 0x80000000, 0x00000001],
    "f8": [0x7FF8000000000000, 0x7FF0000000000001, 0xFFF8000000000000, 0x7FF0000000000000,
           0xFFF0000000000000, 0x8000000000000000, 0x0000000000000001],
}


@dataclass(frozen=True)
class Pair:
    """One reader/writer pair and what its format holds."""

    ext: str
    options: dict = field(default_factory=dict)
    dtypes: tuple = ()  # dtypes of the fields it holds
    max_count: int = 1  # values per point a field may hold
    axis_dtypes: tuple = ("f4", "f8")
    text: bool = False  # decimal text: NaN comes back as a NaN, not with its payload
    reserved: frozenset = frozenset()  # names it gives a meaning of its own

    @property
    def id(self) -> str:
        return "-".join([self.ext, *map(str, self.options.values())])


def _las_reserved() -> frozenset:
    return frozenset(las._standard_dimensions()) | frozenset(las._reserved_names())


PAIRS = [
    Pair("pcd", {"data": "binary"}, tuple(INTS + FLOATS), 4, tuple(INTS + FLOATS)),
    Pair("pcd", {"data": "binary_compressed"}, tuple(INTS + FLOATS), 4, tuple(INTS + FLOATS)),
    Pair("pcd", {"data": "ascii"}, tuple(INTS + FLOATS), 4, tuple(INTS + FLOATS), text=True),
    Pair("ply", {"data": "binary"}, ("i1", "i2", "i4", "u1", "u2", "u4", "f4", "f8")),
    Pair("ply", {"data": "ascii"}, ("i1", "i2", "i4", "u1", "u2", "u4", "f4", "f8"), text=True),
    Pair("bin", axis_dtypes=("f4",)),
    Pair("las", {}, tuple(INTS + ["f4", "f8"]), 3, ("f8",), reserved=_las_reserved()),
    Pair("laz", {}, tuple(INTS + ["f4", "f8"]), 3, ("f8",), reserved=_las_reserved()),
]


def float_values(dtype: str, shape) -> st.SearchStrategy:
    """Arrays of any bit pattern of a float dtype, special values included."""
    width = np.dtype(dtype).itemsize
    bits = st.one_of(st.integers(0, 2**(8 * width) - 1), st.sampled_from(SPECIAL_BITS[dtype]))
    return arrays(np.dtype(f"u{width}"), shape, elements=bits).map(
        lambda a: a.view(np.dtype(dtype)))


def field_values(dtype: str, shape) -> st.SearchStrategy:
    return float_values(dtype, shape) if dtype in FLOATS else arrays(np.dtype(dtype), shape)


@st.composite
def clouds(draw, pair: Pair) -> Cloud:
    """A random cloud the format holds: 0 to 40 points, random extra fields of random dtypes."""
    n = draw(st.integers(0, 40))
    if pair.ext == "bin":
        return Cloud({name: draw(float_values("f4", (n,)))
                      for name in ("x", "y", "z", "intensity")})
    if pair.ext in ("las", "laz"):  # finite coordinates; LAS stores them as scaled integers
        coordinate = st.floats(-1e5, 1e5, allow_nan=False, width=64)
        fields = {axis: draw(arrays(np.float64, (n,), elements=coordinate)) for axis in "xyz"}
    else:
        fields = {axis: draw(field_values(draw(st.sampled_from(pair.axis_dtypes)), (n,)))
                  for axis in "xyz"}
    alphabet = string.ascii_letters + string.digits + "_"
    names = st.text(alphabet, min_size=1, max_size=12).filter(
        lambda name: name not in ("x", "y", "z", "_") and name not in pair.reserved)
    for name in draw(st.lists(names, max_size=5, unique=True)):
        count = draw(st.integers(1, pair.max_count))
        shape = (n,) if count == 1 else (n, count)
        fields[name] = draw(field_values(draw(st.sampled_from(pair.dtypes)), shape))
    return Cloud(fields)


def assert_bitwise_equal(got: np.ndarray, expected: np.ndarray, name: str, text: bool) -> None:
    assert got.dtype == expected.dtype, name
    assert got.shape == expected.shape, name
    if text and expected.dtype.kind == "f":  # a NaN stays a NaN; every other value bit-exact
        nan = np.isnan(expected)
        np.testing.assert_array_equal(np.isnan(got), nan, err_msg=name)
        assert got[~nan].tobytes() == expected[~nan].tobytes(), name
    else:
        assert got.tobytes() == expected.tobytes(), name


def round_trip(cloud: Cloud, pair: Pair, folder: Path, stem: str = "cloud") -> Cloud:
    return load(save(cloud, folder / f"{stem}.{pair.ext}", **pair.options))


@pytest.mark.parametrize("pair", PAIRS, ids=[p.id for p in PAIRS])
@PROPERTY
@given(data=st.data())
def test_random_clouds_round_trip_exactly(pair, data):
    cloud = data.draw(clouds(pair))
    with tempfile.TemporaryDirectory() as folder:
        read = round_trip(cloud, pair, Path(folder))
        assert len(read) == len(cloud)
        if pair.ext in ("las", "laz"):
            # LAS adds its standard dimensions (0 here) and quantises x, y, z to the scale.
            assert set(cloud.field_names) <= set(read.field_names)
            scales = read.las_header.scales
            for i, axis in enumerate("xyz"):
                assert np.all(np.abs(read.fields[axis] - cloud.fields[axis]) <= scales[i] / 2
                              * (1 + 1e-9) + 1e-9), axis
            extra = [name for name in read.field_names if name not in cloud.fields]
            assert all(not read.fields[name].any() for name in extra)
            # What LAS read back is a fixed point: written again it comes back bit-exact.
            again = round_trip(read, pair, Path(folder), "again")
            assert again.field_names == read.field_names
            for name, values in read.fields.items():
                assert_bitwise_equal(again.fields[name], values, name, False)
            expected = {name: v for name, v in cloud.fields.items() if name not in "xyz"}
        else:
            assert read.field_names == cloud.field_names
            expected = cloud.fields
        for name, values in expected.items():
            assert_bitwise_equal(read.fields[name], values, name, pair.text)


# --------------------------------------------------------------------------------------------
# Mutated files
# --------------------------------------------------------------------------------------------

def seed_file(pair: Pair) -> bytes:
    """A small valid file of the pair's format: 12 points, several dtypes, COUNT 3 for PCD."""
    rng = np.random.default_rng(0)
    n = 12
    fields = {axis: rng.normal(0, 10, n).astype(np.float32) for axis in "xyz"}
    fields["intensity"] = rng.integers(0, 255, n).astype(np.float32)
    if pair.ext != "bin":
        fields["ring"] = rng.integers(0, 16, n).astype(np.uint16)
        fields["t"] = rng.normal(size=n)
    if pair.max_count > 1:
        fields["normal"] = rng.normal(size=(n, 3)).astype(np.float32)
    with tempfile.TemporaryDirectory() as folder:
        return save(Cloud(fields), Path(folder) / f"seed.{pair.ext}",
                    **pair.options).read_bytes()


SEEDS = {pair.id: seed_file(pair) for pair in PAIRS}


@st.composite
def mutated(draw, original: bytes) -> bytes:
    """1 to 4 edits of ``original``: byte flips, truncations, insertions and deletions, half
    of them inside the first 400 bytes, where the header is."""
    data = bytearray(original)
    for _ in range(draw(st.integers(1, 4))):
        size = max(len(data), 1)
        at = draw(st.one_of(st.integers(0, min(size, 400) - 1), st.integers(0, size - 1)))
        edit = draw(st.sampled_from(["flip", "set", "truncate", "insert", "delete", "digits"]))
        if edit == "flip" and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif edit == "set" and data:
            data[at] = draw(st.sampled_from([0, 0xFF, 0x7F, 0x80, ord("9"), ord("\n")]))
        elif edit == "truncate":
            del data[at:]
        elif edit == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif edit == "delete":
            del data[at:at + draw(st.integers(1, 16))]
        elif edit == "digits":  # a header number grows: a point count of 10**12, say
            data[at:at] = draw(st.sampled_from([b"9", b"999999", b"1000000000000", b"-1"]))
    return bytes(data)


@pytest.mark.parametrize("pair", PAIRS, ids=[p.id for p in PAIRS])
@settings(PROPERTY, max_examples=50)
@given(data=st.data())
def test_mutated_files_raise_only_smokeclean_errors(pair, data):
    content = data.draw(mutated(SEEDS[pair.id]))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"mutated.{pair.ext}"
        path.write_bytes(content)
        tracemalloc.start()
        try:
            try:
                load(path)
            except SmokecleanError as error:
                assert "\n" not in str(error)
            peak_bytes = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
    assert peak_bytes < 64 * 2**20, f"{peak_bytes} bytes allocated for a {len(content)}-byte file"
