"""Aerosols: extinction fields sigma(p) in 1/m, not meshes, and falling snow.

* ``smoke``: a few large ellipsoidal Gaussian puffs a few metres ahead of the sensor, each broken
  into smaller puffs and modulated by a smooth turbulence field, so dense smoke forms coherent
  patches with holes. Puffs drift with a slow draught along the route and spread out over time.
* ``haze`` (drifts only): a thin, nearly uniform extinction along the whole tunnel.
* ``dust``: underground, dust thrown up by a drone's propellers: a ragged ring of dense puffs
  0.5 to 3 m around the sensor, mostly below it. Outdoors, dust thrown up behind and beside the
  vehicle that carries the sensor: a dense plume 2 to 6 m away, from the ground to above the
  sensor, over a 20 to 45 degree sector. It moves with the sensor and is drawn anew every frame.
* ``snow`` (outdoors only): falling flakes, each a point-like return on one beam. A beam meets a
  flake with the hazard h(s) = rate * LogNormal(s; median 6.6 m, sigma_ln 0.36) per metre
  between 2 and 20 m (the beam's growing footprint meets more flakes, their echo weakens with
  range); flakes are drawn anew every frame.

Fields are sampled on a 0.1 m voxel grid (smoke, dust) or analytically (haze, snow).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from smokeclean.errors import ConfigError
from smokeclean.sim import codes
from smokeclean.sim._noise import WaveNoise

AEROSOL_KINDS = {"smoke": codes.SOURCE_SMOKE, "haze": codes.SOURCE_HAZE,
                 "dust": codes.SOURCE_DUST, "snow": codes.SOURCE_SNOW}
AEROSOLS = ("none", "smoke", "haze", "dust", "snow")

VOXEL_M = 0.1
MAX_VOXELS = 6_000_000


def parse_aerosol(spec: str) -> tuple[str, ...]:
    """``"smoke+dust"`` -> ("smoke", "dust"); ``"none"`` -> ()."""
    parts = [p.strip().lower() for p in str(spec).split("+") if p.strip()]
    if not parts:
        raise ConfigError("empty aerosol; choose none or a '+'-joined list of "
                          "smoke, haze, dust, snow")
    if parts == ["none"]:
        return ()
    for p in parts:
        if p not in AEROSOL_KINDS:
            raise ConfigError(f"unknown aerosol '{p}'; choose none or a '+'-joined list of "
                              f"{', '.join(AEROSOL_KINDS)} (e.g. smoke+dust)")
    return tuple(dict.fromkeys(parts))


@dataclass
class GridField:
    """Extinction sampled on an axis-aligned voxel grid (nearest voxel)."""
    source: int
    origin: np.ndarray
    voxel: float
    values: np.ndarray  # (nx, ny, nz) float32, 1/m

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.origin, self.origin + np.array(self.values.shape) * self.voxel

    def sample(self, points: np.ndarray) -> np.ndarray:
        idx = np.floor((points - self.origin) / self.voxel).astype(np.int64)
        shape = np.array(self.values.shape)
        ok = np.all((idx >= 0) & (idx < shape), axis=1)
        out = np.zeros(len(points), np.float32)
        i = idx[ok]
        out[ok] = self.values.ravel()[(i[:, 0] * shape[1] + i[:, 1]) * shape[2] + i[:, 2]]
        return out


@dataclass
class HazeField:
    """sigma0 * (1 + 0.5 sin(2 pi x / L + phase)): thin haze varying slowly along the drift."""
    source: int
    sigma0: float
    wavelength: float
    phase: float
    bounds = None

    def sample(self, points: np.ndarray) -> np.ndarray:
        x = points[:, 0]
        return (self.sigma0 * (1 + 0.5 * np.sin(2 * np.pi * x / self.wavelength + self.phase))
                ).astype(np.float32)


@dataclass
class _Puffs:
    centre: np.ndarray    # (P, 3)
    axes: np.ndarray      # (P, 3) standard deviations, m
    yaw: np.ndarray       # (P,)
    peak: np.ndarray      # (P,) 1/m


def _rasterise(p: _Puffs, texture: WaveNoise, texture_shift: np.ndarray, strength: float,
               source: int) -> GridField:
    reach = 3.0 * p.axes.max(axis=1)
    lo = (p.centre - reach[:, None]).min(axis=0)
    hi = (p.centre + reach[:, None]).max(axis=0)
    voxel = VOXEL_M
    while np.prod(np.ceil((hi - lo) / voxel)) > MAX_VOXELS:
        voxel *= 1.25
    shape = np.ceil((hi - lo) / voxel).astype(int)
    grid = np.zeros(shape, np.float32)
    for c, ax, yaw, peak, r in zip(p.centre, p.axes, p.yaw, p.peak, reach):
        i0 = np.clip(np.floor((c - r - lo) / voxel).astype(int), 0, shape)
        i1 = np.clip(np.ceil((c + r - lo) / voxel).astype(int), 0, shape)
        axes_1d = [lo[k] + (np.arange(i0[k], i1[k]) + 0.5) * voxel - c[k] for k in range(3)]
        dx, dy, dz = np.meshgrid(*axes_1d, indexing="ij", sparse=True)
        cy, sy = np.cos(yaw), np.sin(yaw)
        a = dx * cy + dy * sy
        b = -dx * sy + dy * cy
        q = (a / ax[0]) ** 2 + (b / ax[1]) ** 2 + (dz / ax[2]) ** 2
        grid[i0[0]:i1[0], i0[1]:i1[1], i0[2]:i1[2]] += (peak * np.exp(-0.5 * q)).astype(np.float32)
    nz = np.nonzero(grid > 1e-4)
    if len(nz[0]):
        centres = lo + (np.column_stack(nz) + 0.5) * voxel
        mod = np.clip(1.0 + strength * texture(centres - texture_shift), 0.0, None)
        grid[nz] *= mod.astype(np.float32)
    return GridField(source, lo, voxel, grid)


@dataclass(frozen=True)
class SnowFall:
    """Falling snow as flakes met along a beam: hazard h(s) = rate * LogNormal pdf(s) per metre
    on [2, 20] m, so the first flake on a beam that reaches s_hi is drawn by inverting
    H(s) = rate * (F(s) - F(max(s_lo, 2 m))), F the log-normal CDF."""
    rate: float
    median_m: float = 6.6
    sigma_ln: float = 0.36
    near_m: float = 2.0
    far_m: float = 20.0

    def _cdf(self, s: np.ndarray) -> np.ndarray:
        return ndtr((np.log(s) - np.log(self.median_m)) / self.sigma_ln)

    def first_return(self, s_lo: np.ndarray, s_hi: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Distance of the first flake per beam between s_lo and s_hi (nan: none), from one
        standard exponential variate ``e`` per beam."""
        f_lo = self._cdf(np.clip(s_lo, self.near_m, self.far_m))
        f_hi = self._cdf(np.clip(s_hi, self.near_m, self.far_m))
        hit = e < self.rate * (f_hi - f_lo)
        out = np.full(len(e), np.nan)
        q = np.clip(f_lo[hit] + e[hit] / self.rate, 1e-12, 1 - 1e-12)
        out[hit] = self.median_m * np.exp(self.sigma_ln * ndtri(q))
        return out


class AerosolModel:
    """The aerosols of one run; :meth:`fields` gives their extinction at a time and sensor pose,
    :attr:`snow` the falling snow (or None).

    ``frame_seeds`` seeds the dust of every frame after the first (dust is drawn anew each
    frame; frame 0 uses the draw made here)."""

    def __init__(self, kinds: tuple[str, ...], scene, rng: np.random.Generator,
                 frame_seeds: np.random.SeedSequence):
        if "snow" in kinds and not scene.outdoor:
            raise ConfigError(f"snow falls only outdoors; choose scene yard or road, or smoke, "
                              f"haze or dust for '{scene.name}'")
        if "haze" in kinds and scene.outdoor:
            raise ConfigError(f"haze is the thin haze of a mine drift; choose scene tunnel or "
                              f"junction, or smoke, dust or snow for '{scene.name}'")
        self.kinds = kinds
        self.scene = scene
        self._frame_seeds = frame_seeds
        self._smoke = self._make_smoke(rng) if "smoke" in kinds else None
        self._dust = self._make_dust(rng) if "dust" in kinds else None
        self._haze = (rng.uniform(0.005, 0.008), rng.uniform(12, 20), rng.uniform(0, 2 * np.pi)) \
            if "haze" in kinds else None
        self.snow = SnowFall(rng.uniform(0.04, 0.08)) if "snow" in kinds else None

    def _make_smoke(self, rng):
        t = self.scene.main
        start = self.scene.start_u
        n = int(rng.integers(3, 6))
        u = start + rng.uniform(3.0, 11.0, n)
        vc, _ = t.centre(u)
        v = vc + rng.uniform(-1.0, 1.0, n)
        w = t.floor_height(u, v) + rng.uniform(0.8, 2.4, n)
        centre = t.to_world(u, v, w)
        axes = np.column_stack([rng.uniform(0.7, 1.5, n), rng.uniform(0.5, 1.0, n),
                                rng.uniform(0.4, 0.8, n)])
        yaw = t.heading(u) + rng.normal(0, 0.2, n)
        peak = rng.uniform(1.0, 3.0, n)
        # Each cloud is broken into smaller puffs: denser cores, ragged edges.
        subs = [(centre, axes, yaw, peak)]
        for c, ax, y, pk in zip(centre, axes, yaw, peak):
            m = int(rng.integers(4, 9))
            subs.append((c + rng.normal(0, 1, (m, 3)) * ax * 0.7,
                         ax * rng.uniform(0.25, 0.5, (m, 1)),
                         y + rng.normal(0, 0.5, m), pk * rng.uniform(0.5, 1.3, m)))
        puffs = _Puffs(*[np.concatenate(parts) for parts in zip(*subs)])
        heading = float(t.heading(start))
        wind = rng.uniform(0.15, 0.45) * np.array([np.cos(heading), np.sin(heading), 0.0])
        velocity = wind + rng.normal(0, 0.08, puffs.centre.shape) * [1, 1, 0.5]
        return {"puffs": puffs, "velocity": velocity, "spread": rng.uniform(0.02, 0.05),
                "texture": WaveNoise(rng, 3, 0.6, 3.0, 10), "wind": wind}

    def _make_dust(self, rng):
        return self._make_plume(rng) if self.scene.outdoor else self._make_ring(rng)

    def _make_ring(self, rng):
        n = 48
        return {
            "phi": rng.uniform(0, 2 * np.pi, n),
            "radius": np.clip(rng.normal(1.5, 0.45, n), 0.55, 3.0),
            "z": -0.95 + 1.2 * rng.beta(1.5, 2.5, n),
            "size": rng.uniform(0.2, 0.5, n),
            "peak": rng.uniform(0.1, 0.4, n),
            "omega": rng.uniform(0.3, 0.8) * rng.choice([-1, 1]),
            "wobble": rng.uniform(0, 2 * np.pi, n),
            "texture": WaveNoise(rng, 3, 0.3, 1.5, 10),
        }

    def _make_plume(self, rng):
        n = int(rng.integers(10, 22))
        heading = rng.uniform(0.5 * np.pi, 1.5 * np.pi)  # left, behind or right of the vehicle
        sector = np.deg2rad(rng.uniform(20.0, 45.0))
        azimuth = heading + sector * (rng.random(n) - 0.5)
        distance = rng.uniform(4.0, 6.6, n)
        height = 0.3 + 1.6 * rng.beta(1.5, 1.8, n) - self.scene.sensor_height_m
        return {
            "local": np.column_stack([distance * np.cos(azimuth), distance * np.sin(azimuth),
                                      height]),
            "size": rng.uniform(0.3, 0.6, n),
            "peak": rng.uniform(1.5, 4.0, n),
            "texture": WaveNoise(rng, 3, 0.3, 1.5, 10),
        }

    def _dust_at(self, frame: int) -> dict:
        if frame == 0:
            return self._dust
        seed = np.random.SeedSequence(self._frame_seeds.entropy,
                                      spawn_key=self._frame_seeds.spawn_key + (frame,))
        return self._make_dust(np.random.default_rng(seed))

    def _dust_field(self, d: dict, time: float, pose: np.ndarray) -> GridField:
        if "local" in d:
            local, shift = d["local"], np.zeros(3)
        else:
            phi = d["phi"] + d["omega"] * time
            radius = d["radius"] + 0.15 * np.sin(1.7 * time + d["wobble"])
            z = d["z"] + 0.08 * np.sin(2.3 * time + 2 * d["wobble"])
            local = np.column_stack([radius * np.cos(phi), radius * np.sin(phi), z])
            shift = np.array([np.cos(time), np.sin(time), 0.3]) * 0.5 * time
        centre = local @ pose[:3, :3].T + pose[:3, 3]
        size = d["size"][:, None] * [1.0, 1.0, 0.7]
        puffs = _Puffs(centre, size, np.zeros(len(local)), d["peak"])
        return _rasterise(puffs, d["texture"], shift, 0.9, codes.SOURCE_DUST)

    def fields(self, time: float, pose: np.ndarray, frame: int = 0) -> list:
        """Extinction fields at ``time`` seconds of frame ``frame`` for a sensor at ``pose``
        (4x4, world)."""
        out = []
        if self._smoke is not None:
            s = self._smoke
            p = s["puffs"]
            grow = 1.0 + s["spread"] * time
            moved = _Puffs(p.centre + s["velocity"] * time, p.axes * grow, p.yaw,
                           p.peak / grow ** 1.5)
            out.append(_rasterise(moved, s["texture"], s["wind"] * time * 0.8, 0.8,
                                  codes.SOURCE_SMOKE))
        if self._dust is not None:
            out.append(self._dust_field(self._dust_at(frame), time, pose))
        if self._haze is not None:
            sigma0, wavelength, phase = self._haze
            out.append(HazeField(codes.SOURCE_HAZE, sigma0, wavelength, phase - 0.2 * time))
        return out
