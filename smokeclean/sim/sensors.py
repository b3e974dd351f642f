"""Spinning LiDAR models: beam layout, range limits, range noise and intensity model.

Each sensor names the intensity model it reports with by default (``intensity_model``:
``velodyne`` calibrated 0-255 counts or ``ouster`` 16-bit photon signal, see
:mod:`smokeclean.sim.intensity`); a call may choose another one. ``intensity_scale`` and
``intensity_max`` serve the ``legacy`` model only: its reference 0-255 intensity times the scale,
clipped. Nothing downstream may assume one scale; the simulator makes sure of that.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from smokeclean.errors import ConfigError


@dataclass(frozen=True)
class Sensor:
    name: str
    beams: int
    # Elevation of the lowest and highest beam, degrees; beams are spaced evenly between them
    # unless ``elevations_deg`` lists every beam's elevation (lowest first).
    fov_down_deg: float
    fov_up_deg: float
    columns: int
    min_range_m: float
    max_range_m: float
    range_noise_m: float
    # legacy model: reported intensity = reference intensity (0..255) * intensity_scale, clipped.
    intensity_scale: float
    intensity_max: float
    rate_hz: float = 10.0
    elevations_deg: tuple[float, ...] | None = None
    intensity_model: str = "velodyne"

    @property
    def n_beams(self) -> int:
        return self.beams * self.columns

    @cached_property
    def _layout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.elevations_deg is None:
            elevation = np.deg2rad(np.linspace(self.fov_down_deg, self.fov_up_deg, self.beams))
        else:
            elevation = np.deg2rad(np.asarray(self.elevations_deg, dtype=np.float64))
        azimuth = 2.0 * np.pi * np.arange(self.columns) / self.columns
        el, az = np.meshgrid(elevation, azimuth, indexing="ij")  # ring-major
        directions = np.stack(
            [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1
        ).reshape(-1, 3)
        ring = np.repeat(np.arange(self.beams, dtype=np.uint16), self.columns)
        column = np.tile(np.arange(self.columns, dtype=np.uint32), self.beams)
        return directions, ring, column

    def beam_directions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit directions (N, 3) in the sensor frame (x forward, y left, z up), ring-major order,
        with the ring (uint16, 0 = lowest beam) and column (uint32) of each beam."""
        return self._layout


# Velodyne VLP-32C beam elevations (degrees), lowest first: dense around the horizon.
VLP32C_ELEVATIONS_DEG = (
    -25.0, -15.639, -11.31, -8.843, -7.254, -6.148, -5.333, -4.667, -4.0, -3.667, -3.333, -3.0,
    -2.667, -2.333, -2.0, -1.667, -1.333, -1.0, -0.667, -0.333, 0.0, 0.333, 0.667, 1.0, 1.333,
    1.667, 2.333, 3.333, 4.667, 7.0, 10.333, 15.0,
)

SENSORS: dict[str, Sensor] = {
    "vlp16": Sensor("vlp16", 16, -15.0, 15.0, 1800, 0.4, 100.0, 0.03, 1.0, 255.0),
    "hdl32": Sensor("hdl32", 32, -30.67, 10.67, 2160, 1.0, 100.0, 0.02, 1.0, 255.0),
    "vlp32c": Sensor("vlp32c", 32, -25.0, 15.0, 1800, 1.0, 200.0, 0.03, 1.0, 255.0,
                     elevations_deg=VLP32C_ELEVATIONS_DEG),
    "os1-64": Sensor("os1-64", 64, -16.6, 16.6, 1024, 0.3, 120.0, 0.03, 16.0, 65535.0,
                     intensity_model="ouster"),
    "os0-128": Sensor("os0-128", 128, -45.0, 45.0, 2048, 0.3, 50.0, 0.03, 16.0, 65535.0,
                      intensity_model="ouster"),
}


def get_sensor(name: str | Sensor) -> Sensor:
    """The sensor called ``name`` (see :data:`SENSORS`)."""
    if isinstance(name, Sensor):
        return name
    try:
        return SENSORS[name]
    except KeyError:
        raise ConfigError(
            f"unknown sensor '{name}'; choose one of: {', '.join(SENSORS)}"
        ) from None
