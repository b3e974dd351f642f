"""Triangle meshes with a reflectivity and a source code per triangle, the primitives the scenes
are built of (tubes, boxes, tori, height fields), and :class:`Scene`, which puts a sensor on a
route through them.

Every triangle carries a reflectivity (0..1 for diffuse surfaces, above 1 for retro-reflectors)
and a source code from :mod:`smokeclean.sim` (rock, floor, person, pole, ...). Coordinates are
metres, z up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.sim import codes

# Nominal reflectivities (fraction of the reference return of a white Lambertian target).
REFLECTIVITY = {
    codes.SOURCE_ROCK: 0.20,
    codes.SOURCE_FLOOR: 0.12,
    codes.SOURCE_PERSON: 0.45,
    codes.SOURCE_POLE: 0.30,
    codes.SOURCE_PIPE: 0.35,
    codes.SOURCE_CRATE: 0.40,
    codes.SOURCE_TYRE: 0.03,
    codes.SOURCE_HOSE: 0.035,
    codes.SOURCE_SIGN: 6.0,
    codes.SOURCE_VEHICLE: 0.40,
    codes.SOURCE_WALKER: 0.40,
    codes.SOURCE_MOVING_VEHICLE: 0.40,
    codes.SOURCE_MAT: 0.03,
}


@dataclass
class Mesh:
    vertices: np.ndarray          # (V, 3) float64, world frame
    triangles: np.ndarray         # (T, 3) int32
    reflectivity: np.ndarray      # (T,) float32
    source: np.ndarray            # (T,) uint8

    @classmethod
    def uniform(cls, vertices, triangles, source: int, reflectivity: float | None = None):
        triangles = np.asarray(triangles, dtype=np.int32)
        value = REFLECTIVITY[source] if reflectivity is None else reflectivity
        return cls(np.asarray(vertices, dtype=np.float64), triangles,
                   np.full(len(triangles), value, np.float32),
                   np.full(len(triangles), source, np.uint8))

    def keep(self, mask: np.ndarray) -> Mesh:
        return Mesh(self.vertices, self.triangles[mask], self.reflectivity[mask], self.source[mask])


def rotation_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def grid_triangles(n_rows: int, n_cols: int, wrap: bool) -> np.ndarray:
    """Two triangles per quad of a (n_rows, n_cols) vertex grid; columns wrap around if asked."""
    cols = n_cols if wrap else n_cols - 1
    i, j = np.meshgrid(np.arange(n_rows - 1), np.arange(cols), indexing="ij")
    i, j = i.ravel(), j.ravel()
    j1 = (j + 1) % n_cols
    a, b, c, d = i * n_cols + j, (i + 1) * n_cols + j, (i + 1) * n_cols + j1, i * n_cols + j1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int32)


# --------------------------------------------------------------------------------------------
# Small objects


def _frames(path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    ref = np.where(np.abs(tangent[:, 2:3]) > 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    n = np.cross(tangent, ref)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.cross(tangent, n)


def tube(path: np.ndarray, radius: float, source: int, closed: bool = False,
         caps: bool = True, segments: int = 16, reflectivity: float | None = None) -> Mesh:
    """A circular tube swept along ``path`` (M, 3): poles, pipes, hoses, people, tyres."""
    path = np.asarray(path, dtype=np.float64)
    if closed:
        n, b = _frames(np.vstack([path[-1:], path, path[:1]]))
        n, b = n[1:-1], b[1:-1]
    else:
        n, b = _frames(path)
    angle = 2 * np.pi * np.arange(segments) / segments
    ring = (path[:, None, :] + radius * (np.cos(angle)[None, :, None] * n[:, None, :]
                                         + np.sin(angle)[None, :, None] * b[:, None, :]))
    vertices = ring.reshape(-1, 3)
    tris = grid_triangles(len(path), segments, wrap=True)
    if closed:
        m = len(path)
        k = np.arange(segments)
        a, bb = (m - 1) * segments + k, (m - 1) * segments + (k + 1) % segments
        tris = np.vstack([tris, np.stack([a, k, (k + 1) % segments], 1),
                          np.stack([a, (k + 1) % segments, bb], 1)])
    elif caps:
        m = len(path)
        vertices = np.vstack([vertices, path[0], path[-1]])
        k = np.arange(segments)
        c0, c1 = m * segments, m * segments + 1
        tris = np.vstack([tris, np.stack([np.full(segments, c0), (k + 1) % segments, k], 1),
                          np.stack([np.full(segments, c1), (m - 1) * segments + k,
                                    (m - 1) * segments + (k + 1) % segments], 1)])
    return Mesh.uniform(vertices, tris, source, reflectivity)


def box(centre, size, yaw: float, source: int, reflectivity: float | None = None) -> Mesh:
    """An axis box of ``size`` (dx, dy, dz) turned by ``yaw`` about z: crates, signs."""
    corners = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    vertices = (corners * np.asarray(size)) @ rotation_z(yaw).T + np.asarray(centre)
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [t for a, b, c, d in faces for t in ((a, b, c), (a, c, d))]
    return Mesh.uniform(vertices, tris, source, reflectivity)


def torus(centre, major: float, minor: float, axis, source: int, segments: int = 24,
          reflectivity: float | None = None) -> Mesh:
    axis = np.asarray(axis, dtype=np.float64)
    axis /= np.linalg.norm(axis)
    ref = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(axis, ref)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    a = 2 * np.pi * np.arange(segments) / segments
    path = np.asarray(centre) + major * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)
    return tube(path, minor, source, closed=True, segments=12, reflectivity=reflectivity)


def height_field(xs: np.ndarray, ys: np.ndarray, height, source, reflectivity) -> Mesh:
    """A terrain surface z = height(x, y) over the grid ``xs`` x ``ys`` (1-D, increasing, m).

    ``height`` and ``reflectivity`` are functions of (x, y) arrays; ``source`` a code or a
    function of (x, y) giving one code per point. Triangle attributes come from the centre of
    each grid cell."""
    x, y = np.meshgrid(xs, ys, indexing="ij")
    vertices = np.column_stack([x.ravel(), y.ravel(), height(x, y).ravel()])
    tris = grid_triangles(len(xs), len(ys), wrap=False)
    centre = vertices[tris].mean(axis=1)
    cx, cy = centre[:, 0], centre[:, 1]
    src = source(cx, cy) if callable(source) else np.full(len(tris), source)
    return Mesh(vertices, tris, np.asarray(reflectivity(cx, cy), np.float32),
                np.asarray(src, np.uint8))


@dataclass
class Scene:
    name: str
    meshes: list[Mesh]
    main: object              # a Tunnel or a Route: centre, heading, to_world
    start_u: float = 0.0
    sensor_height_m: float = 1.0
    outdoor: bool = False

    def pose(self, u: float, height: float = 1.0) -> np.ndarray:
        """Sensor pose (4x4, sensor to world) on the main centreline at u, ``height`` above the
        floor, facing along the drift and levelled with its grade."""
        v, w = self.main.centre(u)
        yaw = float(self.main.heading(u))
        dw = (self.main.centre(u + 0.1)[1] - self.main.centre(u - 0.1)[1]) / 0.2
        pitch = -np.arctan(dw)  # positive pitch turns +x downwards (right-handed about y)
        cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
        rot = np.array([[cy * cp, -sy, cy * sp], [sy * cp, cy, sy * sp], [-sp, 0.0, cp]])
        pose = np.eye(4)
        pose[:3, :3] = rot
        pose[:3, 3] = self.main.to_world(u, v, w + height)
        return pose

    def arc_to_u(self, distance: np.ndarray, start_u: float | None = None) -> np.ndarray:
        """The u reached after travelling ``distance`` metres along the main centreline."""
        start = self.start_u if start_u is None else start_u
        u = np.linspace(start, self.main.u_max, 20001)
        pts = self.main.to_world(u, *self.main.centre(u))
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        return np.interp(distance, arc, u)
