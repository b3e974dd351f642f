"""Static scenes: underground mine drifts (``tunnel``, ``junction``) built as triangle meshes with
numpy, and the outdoor ones of :mod:`smokeclean.sim.outdoor` (``yard``, ``road``).

Coordinates are metres, z up. The main drift runs along +x from the origin; the sensor starts on
its centreline at x = 0. A tunnel is described in its own frame (u along the axis, v to the left,
w up); its cross section is a flat-floored, rounded box (a clamped superellipse) whose walls are
displaced by smooth random fields to look like blasted rock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from smokeclean.errors import ConfigError
from smokeclean.sim import codes
from smokeclean.sim._noise import WaveNoise
from smokeclean.sim.geometry import Mesh, Scene, box, grid_triangles, rotation_z, torus, tube
from smokeclean.sim.outdoor import build_road, build_yard

SCENES = ("tunnel", "junction", "yard", "road")

# --------------------------------------------------------------------------------------------
# Tunnels


_PROFILE_N = 4.0          # superellipse exponent of the cross section
_PROFILE_CENTRE = 0.4     # centre of the superellipse, as a fraction of the height


def _profile(n_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit cross section (width 2, height 1) resampled evenly by arc length.

    Returns (y, z) coordinates, outward normals (n_points, 2) and a floor flag.
    """
    theta = np.linspace(0.0, 2.0 * np.pi, 4001)[:-1]
    e = 2.0 / _PROFILE_N
    y = np.sign(np.cos(theta)) * np.abs(np.cos(theta)) ** e
    s = np.sin(theta)
    z = _PROFILE_CENTRE + (1 - _PROFILE_CENTRE) * np.sign(s) * np.abs(s) ** e
    z = np.maximum(z, 0.0)
    # Scale to a realistic aspect before resampling so spacing is even in metres.
    pts = np.column_stack([y * 2.25, z * 4.0])
    closed = np.vstack([pts, pts[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.linspace(0.0, arc[-1], n_points + 1)[:-1]
    py = np.interp(target, arc, closed[:, 0])
    pz = np.interp(target, arc, closed[:, 1])
    floor = pz < 1e-6
    # Outward normal from the neighbours (the loop runs counter-clockwise in the v-w plane).
    dy = np.roll(py, -1) - np.roll(py, 1)
    dz = np.roll(pz, -1) - np.roll(pz, 1)
    normal = np.column_stack([dz, -dy])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return np.column_stack([py / 2.25, pz / 4.0]), normal, floor


@dataclass
class Tunnel:
    """A drift in its own frame: u along the axis, v left, w up, mapped to the world by a yaw and
    an origin. The centreline wanders in v and w; width and height vary slowly along u."""

    origin: np.ndarray
    yaw: float
    u_min: float
    u_max: float
    rng: np.random.Generator
    width: float = 4.5
    height: float = 4.0
    wander: float = 1.2
    taper: float = 0.0         # wander and grade start from zero over this length (galleries)
    _fields: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        r = self.rng
        self._fields = {
            "v": (r.uniform(35, 55), r.uniform(0, 2 * np.pi),
                  r.uniform(14, 20), r.uniform(0, 2 * np.pi)),
            "w": (r.uniform(0.005, 0.02), r.uniform(20, 30), r.uniform(0, 2 * np.pi)),
            "size": WaveNoise(r, 1, 5.0, 20.0, 8),
            "size2": WaveNoise(r, 1, 5.0, 20.0, 8),
            "wall_big": WaveNoise(r, 2, 2.0, 9.0, 16),
            "wall_mid": WaveNoise(r, 2, 0.4, 1.5, 16),
            "patch": WaveNoise(r, 2, 1.0, 5.0, 12),
            "floor": WaveNoise(r, 2, 1.0, 6.0, 12),
            "floor_patch": WaveNoise(r, 2, 0.8, 4.0, 12),
        }
        self.rotation = rotation_z(self.yaw)

    def _taper(self, u):
        if self.taper <= 0:
            return np.ones_like(u)
        x = np.clip(u / self.taper, 0.0, 1.0)
        return x * x * (3 - 2 * x)

    def centre(self, u) -> tuple[np.ndarray, np.ndarray]:
        """Centreline offset (v, w) at u; w is the floor height on the centreline."""
        u = np.asarray(u, dtype=np.float64)
        l1, p1, l2, p2 = self._fields["v"]
        grade, l3, p3 = self._fields["w"]
        t = self._taper(u)
        v = t * self.wander * (np.sin(2 * np.pi * u / l1 + p1) - np.sin(p1)
                               + 0.3 * (np.sin(2 * np.pi * u / l2 + p2) - np.sin(p2)))
        w = t * (grade * u + 0.15 * (np.sin(2 * np.pi * u / l3 + p3) - np.sin(p3)))
        return v, w

    def size(self, u) -> tuple[np.ndarray, np.ndarray]:
        u = np.asarray(u, dtype=np.float64)[..., None]
        return (self.width + 0.3 * self._fields["size"](u),
                self.height + 0.25 * self._fields["size2"](u))

    def floor_offset(self, u, v) -> np.ndarray:
        """Floor height above the centreline floor level at (u, v)."""
        return 0.04 * self._fields["floor"](np.stack(np.broadcast_arrays(u, v), -1))

    def floor_height(self, u, v) -> np.ndarray:
        return self.centre(u)[1] + self.floor_offset(u, v)

    def heading(self, u) -> np.ndarray:
        """World yaw of the centreline at u."""
        dv = (self.centre(np.asarray(u) + 0.05)[0] - self.centre(np.asarray(u) - 0.05)[0]) / 0.1
        return self.yaw + np.arctan(dv)

    def to_world(self, u, v, w) -> np.ndarray:
        local = np.stack(np.broadcast_arrays(u, v, w), -1).astype(np.float64)
        return local @ self.rotation.T + self.origin

    def to_local(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points) - self.origin) @ self.rotation

    def contains(self, points: np.ndarray, margin: float, floor_margin: float) -> np.ndarray:
        """True where a point lies inside the nominal (noise-free) cross section, at least
        ``margin`` from the walls and roof and ``floor_margin`` above the floor."""
        u, v, w = self.to_local(points).T
        vc, wc = self.centre(u)
        width, height = self.size(u)
        zc = _PROFILE_CENTRE * height
        a = width / 2 - margin
        b = height - zc - margin
        dv, dw = np.abs(v - vc), w - wc
        inside = (dv / a) ** _PROFILE_N + (np.abs(dw - zc) / b) ** _PROFILE_N < 1.0
        return inside & (dw > floor_margin) & (u > self.u_min) & (u < self.u_max)

    def mesh(self, cap_start: bool, cap_end: bool, du: float = 0.2,
             n_profile: int = 72) -> list[Mesh]:
        """The rock tube (walls, roof and floor) and optional end faces."""
        r = self.rng
        unit, normal, floor = _profile(n_profile)
        u = np.linspace(self.u_min, self.u_max, round((self.u_max - self.u_min) / du) + 1)
        vc, wc = self.centre(u)
        width, height = self.size(u)
        uu = np.repeat(u[:, None], n_profile, 1)
        # Arc length around the section, used as the second coordinate of the wall fields.
        arc = np.linspace(0, 14.0, n_profile, endpoint=False)[None, :].repeat(len(u), 0)
        uv = np.stack([uu, arc], -1)
        disp = 0.22 * self._fields["wall_big"](uv) + 0.07 * self._fields["wall_mid"](uv)
        disp += r.normal(0.0, 0.015, disp.shape)
        v = vc[:, None] + unit[None, :, 0] * width[:, None] / 2
        w = wc[:, None] + unit[None, :, 1] * height[:, None]
        wall = ~floor[None, :]
        # Walls move along the outward normal (outward positive); the floor moves only up/down.
        v = v + np.where(wall, disp * normal[None, :, 0], 0.0)
        w = w + np.where(wall, disp * normal[None, :, 1],
                         self.floor_offset(uu, v) + r.normal(0.0, 0.005, disp.shape))
        vertices = self.to_world(uu, v, w).reshape(-1, 3)
        tris = grid_triangles(len(u), n_profile, wrap=True)
        # Per-triangle attributes from the first vertex of each triangle.
        first = tris[:, 0]
        row, col = first // n_profile, first % n_profile
        on_floor = floor[col] & floor[(col + 1) % n_profile]
        patch_uv = uv[row, col]
        rock = 0.20 * np.exp(0.35 * self._fields["patch"](patch_uv))
        mud = 0.12 * np.exp(0.30 * self._fields["floor_patch"](patch_uv))
        reflectivity = np.where(on_floor, mud, rock).clip(0.05, 0.5).astype(np.float32)
        source = np.where(on_floor, codes.SOURCE_FLOOR, codes.SOURCE_ROCK).astype(np.uint8)
        meshes = [Mesh(vertices, tris, reflectivity, source)]
        ring = vertices.reshape(len(u), n_profile, 3)
        for at, wanted in ((0, cap_start), (-1, cap_end)):
            if not wanted:
                continue
            centre = ring[at].mean(axis=0)
            verts = np.vstack([centre, ring[at]])
            k = np.arange(n_profile)
            fan = np.stack([np.zeros(n_profile, int), 1 + k, 1 + (k + 1) % n_profile], 1)
            meshes.append(Mesh.uniform(verts, fan, codes.SOURCE_ROCK))
        return meshes


# --------------------------------------------------------------------------------------------
# Scenes


def _place(t: Tunnel, u: float, v: float, up: float = 0.0) -> np.ndarray:
    """World point on tunnel ``t`` at (u, v relative to the centreline), ``up`` above the floor."""
    vc, _ = t.centre(u)
    return t.to_world(u, vc + v, t.floor_height(u, vc + v) + up)


def _along(t: Tunnel, u0: float, u1: float, v, up, step: float = 0.25) -> np.ndarray:
    u = np.linspace(u0, u1, max(2, round(abs(u1 - u0) / step) + 1))
    v = np.broadcast_to(np.asarray(v(u) if callable(v) else v, dtype=float), u.shape)
    vc, wc = t.centre(u)
    return t.to_world(u, vc + v, wc + up)


def _objects(t: Tunnel, junction: bool, gallery: Tunnel | None) -> list[Mesh]:
    S = codes
    out: list[Mesh] = []

    def person(where, h=1.75, r=0.25):
        out.append(tube(np.array([where, where + [0, 0, h]]), r, S.SOURCE_PERSON))

    def pole(where, h=2.6):
        out.append(tube(np.array([where, where + [0, 0, h]]), 0.025, S.SOURCE_POLE, segments=12))

    def crate(where, size, yaw):
        out.append(box(where + [0, 0, size[2] / 2], size, float(t.heading(0)) + yaw,
                       S.SOURCE_CRATE))

    person(_place(t, 4.0, 1.1))
    if junction:
        g = gallery
        person(_place(g, 6.0, 0.3), h=1.7, r=0.22)
    else:
        person(_place(t, 10.5, -0.9), h=1.7, r=0.22)
    for u, v in ((2.5, -1.5), (7.0, 1.6), (13.5, -1.4)):
        pole(_place(t, u, v))
    out.append(tube(_along(t, 1.0, 15.0, -1.85, 2.8), 0.08, S.SOURCE_PIPE))
    out.append(tube(_along(t, 5.0, 9.0 if junction else 14.0, 1.9, 0.6), 0.10, S.SOURCE_PIPE))
    crate(_place(t, 6.0, -1.2), (0.6, 0.8, 0.5), 0.3)
    crate(_place(t, 9.0, 1.3), (0.5, 0.5, 0.5), -0.2)
    crate(_place(t, 14.5, 0.9 if not junction else -0.6), (1.0, 0.6, 0.6), 0.1)
    out.append(torus(_place(t, 3.0, -0.9, 0.14), 0.4, 0.14, (0, 0, 1), S.SOURCE_TYRE))
    side = t.rotation @ np.array([0.0, 1.0, 0.0])
    out.append(torus(_place(t, 8.5, 1.55, 0.55), 0.4, 0.15, side, S.SOURCE_TYRE))
    hose = _along(t, 1.5, 6.5, lambda u: 0.4 + 0.35 * np.sin(2 * np.pi * u / 2.5), 0.0, 0.1)
    hose[:, 2] = t.floor_height(*t.to_local(hose)[:, :2].T) + 0.035
    out.append(tube(hose, 0.035, S.SOURCE_HOSE, segments=10))
    yaw0 = float(t.heading(5.0))
    out.append(box(_place(t, 5.0, 1.85, 1.8), (0.45, 0.02, 0.3), yaw0, S.SOURCE_SIGN))
    out.append(box(_place(t, 13.46, -1.4, 2.0), (0.01, 0.4, 0.4), float(t.heading(13.5)),
                   S.SOURCE_SIGN))
    return out


def build_scene(name: str, rng: np.random.Generator) -> Scene:
    """Build scene ``name`` (one of :data:`SCENES`) with its random rock from ``rng``."""
    if name not in SCENES:
        raise ConfigError(f"unknown scene '{name}'; choose one of: {', '.join(SCENES)}")
    if name == "yard":
        return build_yard(rng)
    if name == "road":
        return build_road(rng)
    main = Tunnel(np.zeros(3), 0.0, -12.0, 62.0, rng)
    meshes = main.mesh(cap_start=True, cap_end=True)
    gallery = None
    if name == "junction":
        uj = 12.0
        vc, wc = main.centre(uj)
        origin = main.to_world(uj, vc, wc)
        gallery = Tunnel(origin, float(main.heading(uj)) + np.deg2rad(60.0), 0.0, 32.0, rng,
                         width=4.2, height=3.8, wander=0.8, taper=8.0)
        side = gallery.mesh(cap_start=False, cap_end=True)
        trimmed = []
        for m in meshes:
            c = m.vertices[m.triangles].mean(axis=1)
            trimmed.append(m.keep(~gallery.contains(c, margin=0.15, floor_margin=0.15)))
        for m in side:
            c = m.vertices[m.triangles].mean(axis=1)
            trimmed.append(m.keep(~main.contains(c, margin=0.15, floor_margin=-1.0)))
        meshes = trimmed
    meshes += _objects(main, name == "junction", gallery)
    return Scene(name, meshes, main)
