"""People walking and vehicles driving through a session's scene, and dark static objects near
the sensor's start.

A mover is a solid body on a straight path in the route frame (u along the route, v sideways
from its centreline): at time t it stands at (u0 + du t, v0 + dv t), on the ground found by
casting a ray down onto the static scene. Its meshes are rebuilt at every scan's time and cast
together with the scene (the nearer hit wins), so between scans it moves as one body; a walker
swings its legs. Every part of a mover carries the mover's source, its tyres and glass included:
``walker`` (18) or ``moving_vehicle`` (19), both label 2 (objects to keep), so a benchmark can
tell them from the static objects.

* Walkers: two legs (radius 0.08 m, feet to the hips at 0.9 m) swinging +-0.3 m along the
  heading, one stride every 1.4 m; a torso (0.18 m, 0.85 to 1.5 m) and a head (0.11 m, to
  1.75 m). Clothes of reflectivity 0.2 to 0.6; 0.8 to 1.6 m/s. In a drift they walk along it,
  towards the sensor or away, 0.7 to 1.6 m beside the centreline, starting 4 to 12 m ahead of
  the start; outdoors they also cross the route.
* Vehicles: in a drift a utility vehicle (3.6 x 1.7 x 1.8 m) driving away 7 to 9 m ahead at
  1.5 to 2.5 m/s; in the yard a pickup crossing 22 to 28 m ahead at 4 to 6 m/s, from 8 to 12 m
  to the right; on the road a car in the other lane driving towards the sensor at 6 to 10 m/s,
  starting 25 to 40 m ahead.

Dark objects (``dark_objects``): a tyre lying flat 4.4 m ahead and one standing 6 m ahead
(reflectivity 0.035, source tyre), a rubber mat on the floor 5 m ahead (1.2 x 0.8 m, 0.03,
source mat) and a hose along the route from 2 to 5.5 m (0.07 m, 0.035, source hose): the dark
things in the smoke that a cleaner must not take for aerosol.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.errors import ConfigError
from smokeclean.sim import codes
from smokeclean.sim.geometry import Mesh, box, torus, tube
from smokeclean.sim.outdoor import vehicle

DARK_RUBBER = 0.035
GROUND_PROBE_M = 0.5   # rays down onto the ground start this far above the route's floor
LEG_SWING_M = 0.3
STRIDE_M = 1.4


def _route_point(main, u, v, up=0.0) -> np.ndarray:
    """World point(s) at (u, v from the centreline) ``up`` above the route's nominal floor."""
    u = np.asarray(u, dtype=np.float64)
    vc, _ = main.centre(u)
    return main.to_world(u, vc + v, main.floor_height(u, vc + v) + up)


def on_ground(raycaster, points: np.ndarray) -> np.ndarray:
    """``points`` (M, 3) moved down (or up) onto the static scene below them: the first hit of a
    ray cast straight down from GROUND_PROBE_M above each point (the point itself when the ray
    hits nothing)."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    start = points + [0.0, 0.0, GROUND_PROBE_M]
    down = np.tile([0.0, 0.0, -1.0], (len(points), 1))
    out = points.copy()
    for i in range(len(points)):  # one origin per cast; a handful of probes per frame
        t, *_ = raycaster.cast(start[i], down[i:i + 1])
        if np.isfinite(t[0]):
            out[i, 2] = start[i, 2] - t[0]
    return out


def dark_objects(scene, raycaster) -> list[Mesh]:
    """The dark static objects of the module docstring, placed from the scene's route start."""
    main, u0 = scene.main, scene.start_u

    def ground(u, v, up=0.0):
        return on_ground(raycaster, _route_point(main, u0 + np.atleast_1d(u), v)) + [0, 0, up]

    heading = float(main.heading(u0 + 4.0))
    side = np.array([-np.sin(heading), np.cos(heading), 0.0])
    out = [torus(ground(4.4, -1.0, 0.14)[0], 0.4, 0.14, (0, 0, 1), codes.SOURCE_TYRE,
                 reflectivity=DARK_RUBBER),
           torus(ground(6.0, 1.3, 0.45)[0], 0.4, 0.15, side, codes.SOURCE_TYRE,
                 reflectivity=DARK_RUBBER),
           box(ground(5.0, 0.9, 0.04)[0], (1.2, 0.8, 0.04), heading, codes.SOURCE_MAT)]
    u = np.linspace(2.0, 5.5, 36)
    hose = ground(u, 1.5 + 0.2 * np.sin(2 * np.pi * u / 2.0), 0.035)
    out.append(tube(hose, 0.035, codes.SOURCE_HOSE, segments=10, reflectivity=DARK_RUBBER))
    return out


@dataclass(frozen=True)
class Mover:
    """One walker or vehicle on a straight path in the route frame (see the module docstring).
    ``size`` is (length, width, height, wheel radius) m for a vehicle; ``reflectivity`` its
    paint or a walker's clothes."""

    kind: str
    u0: float
    v0: float
    du: float
    dv: float
    reflectivity: float
    phase: float = 0.0
    size: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def meshes(self, scene, raycaster, time: float) -> list[Mesh]:
        """The mover's meshes at ``time`` seconds."""
        main = scene.main
        u, v = self.u0 + self.du * time, self.v0 + self.dv * time
        at = on_ground(raycaster, _route_point(main, u, v))[0]
        ahead = _route_point(main, u + 0.1 * self.du, v + 0.1 * self.dv) - \
            _route_point(main, u, v)
        yaw = float(np.arctan2(ahead[1], ahead[0]))
        if self.kind == "vehicle":
            length, width, height, wheel = self.size
            return vehicle(at[0], at[1], at[2], yaw, length, width, height, wheel,
                           self.reflectivity, source=codes.SOURCE_MOVING_VEHICLE,
                           tyre_source=codes.SOURCE_MOVING_VEHICLE)
        return _walker(at, yaw, np.hypot(self.du, self.dv) * time + self.phase,
                       self.reflectivity)


def _walker(at: np.ndarray, yaw: float, walked_m: float, reflectivity: float) -> list[Mesh]:
    """A walker standing at ``at`` facing ``yaw``, ``walked_m`` into its gait."""
    heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    side = np.array([-heading[1], heading[0], 0.0])
    up = np.array([0.0, 0.0, 1.0])
    swing = LEG_SWING_M * np.sin(2 * np.pi * walked_m / STRIDE_M)
    source = codes.SOURCE_WALKER
    out = []
    for sign in (-1.0, 1.0):
        hip = at + sign * 0.1 * side + 0.9 * up
        foot = at + sign * 0.1 * side + sign * swing * heading - 0.15 * up
        out.append(tube(np.array([foot, hip]), 0.08, source, segments=12,
                        reflectivity=reflectivity))
    out.append(tube(np.array([at + 0.85 * up, at + 1.5 * up]), 0.18, source, segments=16,
                    reflectivity=reflectivity))
    out.append(tube(np.array([at + 1.5 * up, at + 1.75 * up]), 0.11, source, segments=12,
                    reflectivity=reflectivity))
    return out


def make_movers(scene, walkers: int, vehicles: int, rng: np.random.Generator) -> list[Mover]:
    """``walkers`` walkers and ``vehicles`` vehicles on paths drawn from ``rng`` for ``scene``
    (see the module docstring)."""
    for name, value in (("walkers", walkers), ("vehicles", vehicles)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                or not 0 <= value <= 10:
            raise ConfigError(f"{name} must be an integer in [0, 10], got {value!r}")
    start = scene.start_u
    out = []
    for _ in range(walkers):
        speed = rng.uniform(0.8, 1.6)
        reflectivity = rng.uniform(0.2, 0.6)
        phase = rng.uniform(0, STRIDE_M)
        u0 = start + rng.uniform(4.0, 12.0)
        side = rng.choice([-1.0, 1.0])
        if scene.outdoor and rng.random() < 0.5:  # crossing the route
            v0 = -side * rng.uniform(3.0, 6.0)
            out.append(Mover("walker", u0, v0, 0.0, side * speed, reflectivity, phase))
        else:
            v0 = side * rng.uniform(0.7, 1.6)
            out.append(Mover("walker", u0, v0, rng.choice([-1.0, 1.0]) * speed, 0.0,
                             reflectivity, phase))
    for _ in range(vehicles):
        paint = rng.uniform(0.1, 0.6)
        if not scene.outdoor:
            out.append(Mover("vehicle", start + rng.uniform(7.0, 9.0), 0.0,
                             rng.uniform(1.5, 2.5), 0.0, paint, size=(3.6, 1.7, 1.8, 0.35)))
        elif scene.name == "road":
            out.append(Mover("vehicle", start + rng.uniform(25.0, 40.0), 3.5,
                             -rng.uniform(6.0, 10.0), 0.0, paint, size=(4.5, 1.8, 1.5, 0.33)))
        else:
            out.append(Mover("vehicle", start + rng.uniform(22.0, 28.0), -rng.uniform(8.0, 12.0),
                             0.0, rng.uniform(4.0, 6.0), paint, size=(5.2, 1.9, 1.9, 0.4)))
    return out
