"""Crafted clouds with known answers, built analytically (no simulator needed)."""

from __future__ import annotations

import numpy as np
import pytest

from smokeclean.cloud import Cloud
from smokeclean.filters.range import range_inclination
from smokeclean.stages.base import ScanView


@pytest.fixture(scope="session", autouse=True)
def written_reports_follow_their_schemas(tmp_path_factory):
    """After the whole run: every report.json and summary.json any test wrote (under the run's
    temporary folder) follows the schema it names (smokeclean/outputs/schemas/)."""
    yield
    import json

    from jsonschema import ValidationError

    from schemas import validate, written_documents

    failures, checked = [], 0
    for path in written_documents(tmp_path_factory.getbasetemp()):
        try:
            document = json.loads(path.read_text())
        except (OSError, ValueError):
            continue  # a test's deliberately damaged report
        checked += 1
        try:
            validate(document)
        except ValidationError as error:
            failures.append(f"{path}: {error.message} at {list(error.absolute_path)}")
    assert not failures, f"{len(failures)} of {checked} written documents break their " \
        "schema:\n" + "\n".join(failures[:20])


def scan_view(positions: np.ndarray, **fields: np.ndarray) -> tuple[ScanView, np.ndarray]:
    """A stage's view of ``positions`` (with ``fields``) seen from the origin, and the index of
    every point (all candidates)."""
    positions = np.asarray(positions, dtype=np.float64)
    r, inclination = range_inclination(positions)
    intensity = np.asarray(fields["intensity"], np.float64) if "intensity" in fields else None
    view = ScanView(Cloud.from_arrays(positions, **fields), positions, r, inclination, intensity)
    return view, np.arange(len(positions))


def box_tunnel_scan(beams: int = 32, columns: int = 512, half_width_m: float = 2.0,
                    floor_m: float = -1.0, ceiling_m: float = 2.5, length_m: float = 40.0,
                    fov_deg: float = 30.0, range_noise_m: float = 0.01, seed: int = 0,
                    smoke_center=(3.0, 0.0, 0.3), smoke_radius_m: float = 0.8,
                    smoke_points: int = 400) -> Cloud:
    """A sensor at the origin in a straight box tunnel, plus a ball of weak smoke returns.

    Walls return intensity ~ 40 +- 8 (0-255 scale); smoke returns Weibull(2, 2). Fields: x y z
    float32, intensity float32, ring uint16, label uint8 (0 environment, 1 smoke).
    """
    rng = np.random.default_rng(seed)
    elevation = np.deg2rad(np.linspace(-fov_deg / 2, fov_deg / 2, beams))
    azimuth = np.linspace(-np.pi, np.pi, columns, endpoint=False)
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)
    ring = np.repeat(np.arange(beams), columns)
    with np.errstate(divide="ignore", invalid="ignore"):
        hits = np.stack([
            np.where(d[:, 1] > 0, half_width_m / d[:, 1], np.inf),
            np.where(d[:, 1] < 0, -half_width_m / d[:, 1], np.inf),
            np.where(d[:, 2] < 0, floor_m / d[:, 2], np.inf),
            np.where(d[:, 2] > 0, ceiling_m / d[:, 2], np.inf),
            np.where(d[:, 0] != 0, length_m / 2 / np.abs(d[:, 0]), np.inf),
        ], 1)
    t = hits.min(1) + rng.normal(0, range_noise_m, len(d))
    points = d * t[:, None]
    intensity = np.clip(rng.normal(40, 8, len(points)), 1, 255)
    label = np.zeros(len(points), np.uint8)
    if smoke_points:
        u = rng.normal(size=(smoke_points, 3))
        radius = smoke_radius_m * rng.random(smoke_points) ** (1 / 3)
        u *= (radius / np.linalg.norm(u, axis=1))[:, None]
        smoke = np.asarray(smoke_center) + u
        smoke_el = np.arcsin(smoke[:, 2] / np.linalg.norm(smoke, axis=1))
        points = np.vstack([points, smoke])
        ring = np.r_[ring, np.clip(np.searchsorted(elevation, smoke_el), 0, beams - 1)]
        intensity = np.r_[intensity, 2.0 * rng.weibull(2.0, smoke_points)]
        label = np.r_[label, np.ones(smoke_points, np.uint8)]
    return Cloud.from_arrays(points.astype(np.float32), intensity=intensity.astype(np.float32),
                             ring=ring.astype(np.uint16), label=label)


@pytest.fixture
def tunnel() -> Cloud:
    return box_tunnel_scan()


@pytest.fixture(scope="module")
def renderer():
    """Headless rendering (skip when it cannot work here); the rendering child is stopped after
    the module, so no later test sees it among the process's children."""
    from smokeclean.render import close_renderer, rendering_status

    ok, message = rendering_status()
    if not ok:
        pytest.skip(message)
    yield message
    close_renderer()


# The intensity stage's lowest-mode model with the density confirmation, as a config on top of
# the paper's preset (what the default preset was before the aerosol stage).
LOWEST_MODE = {
    "range": {"min_range_m": 8.0},
    "intensity": {"model": "aerosol", "quantile": 0.99, "confirm_density": True,
                  "confirm_neighbors": 2, "confirm_radius_scale": 3.0, "confirm_passes": 2},
    "doscor": {"enabled": False},
    "sg": {"enabled": False},
    "ror2d": {"enabled": False},
}
