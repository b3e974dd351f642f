"""The partition invariant as a property: for random clouds and every preset, the cleaned and the
smoke cloud hold every input point exactly once, every field and dtype unchanged."""

from __future__ import annotations

import string

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import smokeclean
from smokeclean.cloud import Cloud
from smokeclean.config import PRESETS
from smokeclean.errors import EmptyCloudError, MissingFieldError

from test_pipeline import assert_partition

PROPERTY = settings(derandomize=True, database=None, deadline=None, max_examples=12,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

EXTRA_DTYPES = ["i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8", "f2", "f4", "f8", "?"]
INTENSITY_DTYPES = ["f4", "f8", "u1", "u2", "u4", "i4"]


@st.composite
def scans(draw) -> Cloud:
    """A random scan around a sensor at the origin: a near cluster and far scatter, duplicate
    points, NaN and (0, 0, 0) no-returns, integer intensities with ties (or none at all), an
    optional ring field and random extra fields of random dtypes and counts."""
    n = draw(st.integers(1, 160))  # 0 points, and only no-returns: see the examples below
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    near = rng.random(n) < draw(st.floats(0, 1))
    radius_m = np.where(near, rng.uniform(0.3, 8, n), rng.uniform(8, 60, n))
    direction = rng.normal(size=(n, 3)) * [1, 1, 0.2]
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-9)
    positions = direction * radius_m[:, None]
    copies = rng.integers(0, n, draw(st.integers(0, n)))  # duplicates of existing points
    positions[rng.integers(0, n, len(copies))] = positions[copies]
    positions[rng.random(n) < draw(st.sampled_from([0.1, 0, 0.5]))] = np.nan
    positions[rng.random(n) < draw(st.sampled_from([0.1, 0, 0.5]))] = 0.0
    positions = positions.astype(draw(st.sampled_from(["f4", "f8"])))
    fields = {axis: np.ascontiguousarray(positions[:, i]) for i, axis in enumerate("xyz")}
    if not draw(st.booleans()) or not draw(st.booleans()):
        top = draw(st.sampled_from([1, 4, 40, 255]))  # few distinct values: many ties
        dark = rng.integers(0, 3, n)
        fields["intensity"] = np.where(near & (rng.random(n) < 0.5), dark,
                                       rng.integers(0, top + 1, n)).astype(
            draw(st.sampled_from(INTENSITY_DTYPES)))
    if draw(st.booleans()):
        fields["ring"] = rng.integers(0, draw(st.integers(1, 64)), n).astype(np.uint16)
    names = st.text(string.ascii_lowercase + "_", min_size=1, max_size=8).filter(
        lambda name: name not in ("x", "y", "z", "intensity", "ring"))
    for name in draw(st.lists(names, max_size=3, unique=True)):
        count = draw(st.sampled_from([1, 1, 3]))
        fields[name] = draw(arrays(np.dtype(draw(st.sampled_from(EXTRA_DTYPES))),
                                   (n,) if count == 1 else (n, count)))
    return Cloud(fields)


def refusal_expected(cloud: Cloud) -> bool:
    """Inputs the pipeline may refuse: empty, only no-returns, or no intensity field."""
    positions = cloud.positions
    valid = np.isfinite(positions).all(axis=1) & (positions != 0).any(axis=1)
    return not valid.any() or not cloud.has("intensity")


def _cloud(positions, **fields) -> Cloud:
    return Cloud.from_arrays(np.asarray(positions, np.float32), **fields)


@pytest.mark.parametrize("preset", list(PRESETS))
@PROPERTY
@given(cloud=scans())
@example(cloud=_cloud(np.zeros((0, 3)), intensity=np.zeros(0, np.float32)))
@example(cloud=_cloud([[np.nan, 0, 0], [0, 0, 0]], intensity=np.ones(2, np.float32)))
@example(cloud=_cloud(np.arange(30).reshape(10, 3) + 1.0))
@example(cloud=_cloud(np.ones((50, 3)), intensity=np.zeros(50, np.uint8)))  # one point 50 times
def test_every_preset_partitions_random_clouds(preset, cloud):
    try:
        result = smokeclean.clean(cloud, preset=preset)
    except (EmptyCloudError, MissingFieldError) as error:
        assert refusal_expected(cloud), f"{preset} refused a valid cloud: {error}"
        if isinstance(error, MissingFieldError):
            assert error.field == "intensity"
        event(f"refused: {type(error).__name__}")
        return
    mask = result.smoke_mask
    event(f"partitioned, {'some' if mask.any() else 'no'} points removed")
    assert mask.dtype == bool and mask.shape == (len(cloud),)
    clean, smoke = result.clean, result.smoke
    assert len(clean) + len(smoke) == len(cloud)
    assert_partition(cloud, clean, smoke)  # the same multiset of rows, every field and dtype
    for name, values in cloud.fields.items():  # and each side is the mask's, in input order
        assert clean.fields[name].tobytes() == values[~mask].tobytes(), name
        assert smoke.fields[name].tobytes() == values[mask].tobytes(), name
