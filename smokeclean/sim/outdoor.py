"""Outdoor scenes: an open mine yard and a town road, under an open sky (no returns above).

Both are built in the world frame with the route along +x from the origin, where the sensor
starts, and the ground at z = 0 there.

* ``yard``: a gravel yard at the bottom of a pit: undulating ground, windrow berms and a
  stockpile, the pit wall 45 to 55 m away, a haul truck, a pickup, a lighting mast and a person.
* ``road``: a two-lane road with lane markings, a parking strip with parked cars, kerbs and
  pavements, street lamps, a sign, a person on the pavement and building fronts with windows
  6 to 15 m to each side.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from smokeclean.sim import codes
from smokeclean.sim._noise import WaveNoise
from smokeclean.sim.geometry import (
    REFLECTIVITY,
    Mesh,
    Scene,
    box,
    grid_triangles,
    height_field,
    rotation_z,
    tube,
)

YARD_SENSOR_HEIGHT_M = 1.8      # a lidar on a light vehicle's roof
ROAD_SENSOR_HEIGHT_M = 1.9


@dataclass
class Route:
    """A straight route along +x over the smooth terrain z = ground(x, y): the outdoor
    counterpart of a tunnel's centreline (u along x, v = y, w = z)."""
    ground: Callable[[np.ndarray, np.ndarray], np.ndarray]
    u_min: float
    u_max: float

    def centre(self, u) -> tuple[np.ndarray, np.ndarray]:
        """Offset (v, w) of the route at u: v = 0, w the ground height."""
        u = np.asarray(u, dtype=np.float64)
        return np.zeros_like(u), self.ground(u, np.zeros_like(u))

    def floor_height(self, u, v) -> np.ndarray:
        return self.ground(*np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float)))

    def heading(self, u) -> np.ndarray:
        return np.zeros_like(np.asarray(u, dtype=np.float64))

    def to_world(self, u, v, w) -> np.ndarray:
        return np.stack(np.broadcast_arrays(u, v, w), -1).astype(np.float64)


def vehicle(x: float, y: float, ground_z: float, yaw: float, length_m: float, width_m: float,
            height_m: float, wheel_radius_m: float, paint: float, axles: int = 2,
            source: int = codes.SOURCE_VEHICLE, tyre_source: int = codes.SOURCE_TYRE
            ) -> list[Mesh]:
    """A vehicle on the ground at (x, y): a body box, a cab with glass all round (reflectivity
    0.02: glass sends the beam away), and dark tyres (reflectivity 0.03) on ``axles`` axles;
    body and glass carry ``source``, the tyres ``tyre_source``."""
    rot = rotation_z(yaw)
    at = np.array([x, y, ground_z])
    clearance = 0.6 * wheel_radius_m
    body_h = 0.55 * (height_m - clearance)
    cab_h = height_m - clearance - body_h
    meshes = [box(at + [0, 0, clearance + body_h / 2], (length_m, width_m, body_h), yaw,
                  source, paint)]
    cab_l = 0.45 * length_m
    cab_at = at + rot @ np.array([0.1 * length_m, 0.0, clearance + body_h + cab_h / 2])
    meshes.append(box(cab_at, (cab_l, 0.9 * width_m, cab_h), yaw, source, paint))
    glass_at = cab_at - [0, 0, 0.06 * cab_h]
    meshes.append(box(glass_at, (cab_l + 0.04, 0.9 * width_m + 0.04, 0.8 * cab_h), yaw,
                      source, 0.02))
    side = rot @ np.array([0.0, 1.0, 0.0])
    for k in range(axles):
        along = (0.35 - 0.7 * k / max(axles - 1, 1)) * length_m
        for sign in (-1.0, 1.0):
            hub = at + rot @ np.array([along, sign * (width_m / 2 - 0.15 * wheel_radius_m),
                                       wheel_radius_m])
            half = side * 0.18 * wheel_radius_m
            meshes.append(tube(np.array([hub - half, hub + half]), wheel_radius_m,
                               tyre_source, segments=20, reflectivity=REFLECTIVITY[
                                   codes.SOURCE_TYRE]))
    return meshes


def _person(x: float, y: float, z: float) -> Mesh:
    return tube(np.array([[x, y, z], [x, y, z + 1.75]]), 0.23, codes.SOURCE_PERSON)


def _pole(x: float, y: float, z: float, height_m: float, radius_m: float) -> Mesh:
    return tube(np.array([[x, y, z], [x, y, z + height_m]]), radius_m, codes.SOURCE_POLE,
                segments=12)


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


# --------------------------------------------------------------------------------------------
# yard


class _YardTerrain:
    """z(x, y) = gentle undulation + berms + a stockpile + the pit wall; berms and the pit wall
    are source berm where they stand more than 0.3 m above the yard floor."""

    def __init__(self, rng: np.random.Generator):
        self.undulation = WaveNoise(rng, 2, 8.0, 40.0, 12)
        self.roughness = WaveNoise(rng, 2, 1.0, 4.0, 16)
        self.patch = WaveNoise(rng, 2, 1.5, 8.0, 12)
        self.wet = WaveNoise(rng, 2, 2.0, 6.0, 12)
        # Windrows: (x0, y0, x1, y1, height, half width).
        self.berms = [
            (rng.uniform(-5, 5), rng.uniform(6.5, 8.5), rng.uniform(30, 40), rng.uniform(7, 10),
             rng.uniform(1.4, 2.0), rng.uniform(2.0, 2.8)),
            (rng.uniform(-20, -10), rng.uniform(-16, -13), rng.uniform(20, 30),
             rng.uniform(-18, -14), rng.uniform(1.6, 2.4), rng.uniform(2.2, 3.0)),
        ]
        self.pile = (rng.uniform(24, 32), rng.uniform(13, 17), rng.uniform(3.0, 4.5),
                     rng.uniform(6.0, 8.0))
        self.pit = (rng.uniform(10, 18), rng.uniform(-3, 3), rng.uniform(45, 55),
                    rng.uniform(10, 14))

    def relief(self, x, y) -> np.ndarray:
        """Height of berms, stockpile and pit wall above the yard floor."""
        z = np.zeros(np.shape(x))
        for x0, y0, x1, y1, h, w in self.berms:
            d = np.array([x1 - x0, y1 - y0])
            t = np.clip(((x - x0) * d[0] + (y - y0) * d[1]) / (d @ d), 0.0, 1.0)
            dist = np.hypot(x - x0 - t * d[0], y - y0 - t * d[1])
            z = np.maximum(z, h * np.clip(1 - (dist / w) ** 2, 0.0, 1.0) ** 0.7)
        px, py, ph, pr = self.pile
        z = np.maximum(z, ph * np.clip(1 - np.hypot(x - px, y - py) / pr, 0.0, 1.0) ** 0.9)
        cx, cy, radius, wall = self.pit
        beyond = np.hypot(x - cx, y - cy) - radius
        # A bench halfway up: two steep faces 6 m apart.
        z += 0.5 * wall * (_smoothstep(beyond / 4.0) + _smoothstep((beyond - 9.0) / 4.0))
        return z

    def floor(self, x, y) -> np.ndarray:
        """The yard floor without roughness, berms or pit wall: where the route runs."""
        xy = np.stack(np.broadcast_arrays(x, y), -1)
        return 0.12 * (self.undulation(xy) - self.undulation(np.zeros(2)))

    def __call__(self, x, y) -> np.ndarray:
        xy = np.stack(np.broadcast_arrays(x, y), -1)
        return self.floor(x, y) + 0.1 * self.roughness(xy) + self.relief(x, y)

    def source(self, x, y) -> np.ndarray:
        return np.where(self.relief(x, y) > 0.3, codes.SOURCE_BERM, codes.SOURCE_GROUND)

    def reflectivity(self, x, y) -> np.ndarray:
        """Dry gravel 0.48 with lighter and darker patches and a few wet (5 times darker) ones;
        berms and the pit wall (blasted rock, spoil) 0.36."""
        xy = np.stack([x, y], -1)
        texture = np.exp(0.4 * self.patch(xy)) * np.where(self.wet(xy) > 1.6, 0.2, 1.0)
        base = np.where(self.relief(x, y) > 0.3, 0.36, 0.48)
        return np.clip(base * texture, 0.02, 0.9)


def _axis(lo: float, hi: float, fine_lo: float, fine_hi: float, fine_m: float,
          coarse_m: float) -> np.ndarray:
    """Grid coordinates from lo to hi: ``fine_m`` spacing within [fine_lo, fine_hi], coarser
    outside."""
    parts = [np.arange(lo, fine_lo, coarse_m), np.arange(fine_lo, fine_hi, fine_m),
             np.arange(fine_hi, hi + 1e-9, coarse_m)]
    return np.unique(np.concatenate(parts))


def build_yard(rng: np.random.Generator) -> Scene:
    terrain = _YardTerrain(rng)
    xs = _axis(-60.0, 90.0, -20.0, 45.0, 0.5, 1.5)
    ys = _axis(-75.0, 75.0, -25.0, 25.0, 0.5, 1.5)
    meshes = [height_field(xs, ys, terrain, terrain.source, terrain.reflectivity)]

    def z(x, y):
        return float(terrain(np.array(x), np.array(y)))

    # Boulders and clods of spoil scattered over the yard, 0.2 to 0.9 m.
    boulders = 0
    while boulders < 80:
        bx, by = rng.uniform(-45, 60), rng.uniform(-45, 45)
        if np.hypot(bx - 15.0, by) > 42.0 or abs(by) < 3.0:
            continue
        size = rng.uniform(0.2, 0.9) * np.array([1.0, rng.uniform(0.6, 1.0), rng.uniform(0.5, 0.8)])
        meshes.append(box([bx, by, z(bx, by) + 0.4 * size[2]], size, rng.uniform(0, np.pi),
                          codes.SOURCE_BERM, 0.36 * np.exp(0.3 * rng.standard_normal())))
        boulders += 1
    tx, ty = rng.uniform(12, 16), rng.uniform(-9, -7)
    meshes += vehicle(tx, ty, z(tx, ty), rng.uniform(-0.4, 0.4), 9.0, 5.0, 4.6, 1.3,
                      paint=0.55, axles=2)
    px, py = rng.uniform(-10, -6), rng.uniform(4, 5)
    meshes += vehicle(px, py, z(px, py), rng.uniform(-0.3, 0.3), 5.2, 1.9, 1.9, 0.4, paint=0.6)
    meshes.append(_pole(22.0, 5.0, z(22.0, 5.0), 9.0, 0.12))
    meshes.append(_person(9.0, -4.0, z(9.0, -4.0)))
    route = Route(terrain.floor, -10.0, 60.0)
    return Scene("yard", meshes, route, sensor_height_m=YARD_SENSOR_HEIGHT_M, outdoor=True)


# --------------------------------------------------------------------------------------------
# road

KERB_RIGHT_Y = -4.5       # kerb of the parking strip (right side)
KERB_LEFT_Y = 6.0
KERB_HEIGHT_M = 0.15
PAVEMENT_M = 3.0
LANE_LINES_Y = (-1.75, 1.75, 5.25)   # edge, centre (dashed), edge


class _RoadSurface:
    """The carriageway (cross fall 2 % towards the kerbs), kerbs as 4 cm wide steps and the
    pavements behind them. Asphalt 0.12 with slush patches, paint 0.45, kerb stones and
    snow-covered pavements 0.45."""

    def __init__(self, rng: np.random.Generator):
        self.wear = WaveNoise(rng, 2, 1.0, 10.0, 12)
        self.slush = WaveNoise(rng, 2, 0.5, 4.0, 12)

    def __call__(self, x, y) -> np.ndarray:
        y = np.asarray(y, dtype=np.float64) + 0 * np.asarray(x)
        crown = -0.02 * np.minimum(np.abs(y - 1.75), 6.0)
        rise = (_smoothstep((KERB_RIGHT_Y - y) / 0.04 + 0.5)
                + _smoothstep((y - KERB_LEFT_Y) / 0.04 + 0.5))
        return crown + KERB_HEIGHT_M * rise - crown * rise

    def source(self, x, y) -> np.ndarray:
        on_road = (y > KERB_RIGHT_Y + 0.02) & (y < KERB_LEFT_Y - 0.02)
        return np.where(on_road, codes.SOURCE_ROAD, codes.SOURCE_KERB)

    def reflectivity(self, x, y) -> np.ndarray:
        xy = np.stack([x, y], -1)
        asphalt = 0.12 * np.exp(0.25 * self.wear(xy) + 0.6 * self.slush(xy))
        paint = np.zeros(np.shape(x), bool)
        for line in LANE_LINES_Y:
            near = np.abs(y - line) < 0.07
            paint |= near & ((line != 1.75) | (np.mod(x, 9.0) < 3.0))
        kerb = 0.45 * np.exp(0.3 * self.wear(xy * 0.5))
        value = np.where(paint, 0.45, asphalt)
        return np.clip(np.where(self.source(x, y) == codes.SOURCE_KERB, kerb, value), 0.02, 0.9)


def _facade(x0: float, x1: float, y: float, height_m: float, wall: float, facing: float,
            rng: np.random.Generator) -> list[Mesh]:
    """A building front from x0 to x1 in the plane y, facing +y (facing = 1) or -y (-1):
    a grid with glass windows (0.02) in a 3 m pattern, and the building's box behind it."""
    xs = np.arange(x0, x1 + 1e-9, 0.5)
    zs = np.arange(0.0, height_m + 1e-9, 0.5)
    xx, zz = np.meshgrid(xs, zs, indexing="ij")
    vertices = np.column_stack([xx.ravel(), np.full(xx.size, y), zz.ravel()])
    tris = grid_triangles(len(xs), len(zs), wrap=False)
    centre = vertices[tris].mean(axis=1)
    cx, cz = centre[:, 0] - x0, centre[:, 2]
    window = ((np.mod(cx, 3.0) > 0.75) & (np.mod(cx, 3.0) < 2.25)
              & (np.mod(cz, 3.0) > 1.0) & (np.mod(cz, 3.0) < 2.5) & (cz > 0.9))
    texture = np.exp(0.2 * rng.standard_normal(len(tris)))
    reflectivity = np.where(window, 0.02, wall * texture).astype(np.float32)
    front = Mesh(vertices, tris, reflectivity, np.full(len(tris), codes.SOURCE_BUILDING, np.uint8))
    depth = 10.0
    behind = box([(x0 + x1) / 2, y - facing * (depth / 2 + 0.05), height_m / 2],
                 (x1 - x0, depth, height_m), 0.0, codes.SOURCE_BUILDING, wall)
    return [front, behind]


def build_road(rng: np.random.Generator) -> Scene:
    surface = _RoadSurface(rng)
    xs = np.arange(-60.0, 150.0 + 1e-9, 0.5)
    kerb_edges = [KERB_RIGHT_Y - 0.02, KERB_RIGHT_Y + 0.02, KERB_LEFT_Y - 0.02,
                  KERB_LEFT_Y + 0.02]
    lines = [line + d for line in LANE_LINES_Y for d in (-0.07, 0.07)]
    ys = np.unique(np.concatenate([
        np.arange(KERB_RIGHT_Y - PAVEMENT_M - 12.0, KERB_LEFT_Y + PAVEMENT_M + 12.0, 0.5),
        kerb_edges, lines]))
    meshes = [height_field(xs, ys, surface, surface.source, surface.reflectivity)]
    for facing, front_y in ((1.0, KERB_RIGHT_Y - PAVEMENT_M), (-1.0, KERB_LEFT_Y + PAVEMENT_M)):
        x = -60.0
        while x < 150.0:
            length = rng.uniform(10.0, 30.0)
            setback = rng.uniform(0.0, 10.0)
            meshes += _facade(x, min(x + length, 150.0), front_y - facing * setback,
                              rng.uniform(5.0, 15.0), rng.uniform(0.08, 0.25), facing, rng)
            x += length + rng.uniform(3.0, 20.0)
    car_paint = (0.08, 0.5, 0.3, 0.6)
    for x, paint in zip((9.0, 15.5, 29.0, 47.0), car_paint):
        y = KERB_RIGHT_Y + 1.3
        meshes += vehicle(x + rng.uniform(-0.5, 0.5), y, float(surface(x, y)),
                          rng.uniform(-0.05, 0.05), 4.5, 1.8, 1.5, 0.33, paint=paint)
    for k, x in enumerate(np.arange(-50.0, 150.0, 25.0)):
        y = KERB_RIGHT_Y - 0.5 if k % 2 == 0 else KERB_LEFT_Y + 0.5
        meshes.append(_pole(x, y, KERB_HEIGHT_M, 7.0, 0.09))
    sign_x, sign_y = 14.0, KERB_RIGHT_Y - 0.4
    meshes.append(_pole(sign_x, sign_y, KERB_HEIGHT_M, 2.6, 0.035))
    meshes.append(box([sign_x - 0.05, sign_y, KERB_HEIGHT_M + 2.3], (0.02, 0.6, 0.6), 0.0,
                      codes.SOURCE_SIGN))
    meshes.append(_person(20.0, KERB_LEFT_Y + 1.2, KERB_HEIGHT_M))
    route = Route(surface, -50.0, 140.0)
    return Scene("road", meshes, route, sensor_height_m=ROAD_SENSOR_HEIGHT_M, outdoor=True)
