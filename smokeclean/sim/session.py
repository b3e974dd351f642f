"""Public entry points: one scan, a mapping session, and the session writer."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import ConfigError, OutputError
from smokeclean.sim.aerosol import AerosolModel, parse_aerosol
from smokeclean.sim.intensity import get_intensity_model
from smokeclean.sim.movers import dark_objects, make_movers
from smokeclean.sim.raycast import Raycaster, simulate_beams
from smokeclean.sim.scene import build_scene
from smokeclean.sim.sensors import Sensor, get_sensor

MAP_VOXEL_M = 0.1


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)


class _World:
    """Scene, ray caster, aerosols, movers and intensity model of one seeded run."""

    def __init__(self, sensor, scene: str, aerosol: str, seed: int, intensity_model: str | None,
                 walkers: int = 0, vehicles: int = 0, dark: bool = False):
        self.sensor = get_sensor(sensor)
        self.model = get_intensity_model(intensity_model, self.sensor)
        self.kinds = parse_aerosol(aerosol)
        seed = _check_seed(seed)
        # The movers' stream is the fifth child: the first four are those of a run without.
        scene_seq, aerosol_seq, self.beam_seq, dust_seq, mover_seq = \
            np.random.SeedSequence(seed).spawn(5)
        self.scene = build_scene(scene, np.random.default_rng(scene_seq))
        self.aerosol = AerosolModel(self.kinds, self.scene, np.random.default_rng(aerosol_seq),
                                    dust_seq)
        self.raycaster = Raycaster(self.scene.meshes)
        self.movers = make_movers(self.scene, walkers, vehicles,
                                  np.random.default_rng(mover_seq))
        self.dark = dark_objects(self.scene, self.raycaster) if dark else []

    def start_pose(self) -> np.ndarray:
        return self.scene.pose(self.scene.start_u, self.scene.sensor_height_m)

    def scan(self, pose: np.ndarray, time: float, rng: np.random.Generator,
             frame: int = 0) -> Cloud:
        fields = self.aerosol.fields(time, pose, frame)
        meshes = self.dark + [m for mover in self.movers
                              for m in mover.meshes(self.scene, self.raycaster, time)]
        extra = Raycaster(meshes) if meshes else None
        return Cloud(simulate_beams(self.raycaster, fields, self.sensor, pose, rng, self.model,
                                    self.aerosol.snow, extra))


def _check_pose(pose) -> np.ndarray:
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ConfigError(f"pose must be a finite 4x4 matrix, got shape {pose.shape}")
    return pose


def simulate_scan(sensor: str | Sensor = "os1-64", scene: str = "tunnel", aerosol: str = "smoke",
                  seed: int = 0, pose: np.ndarray | None = None, time: float = 0.0,
                  intensity_model: str | None = None, walkers: int = 0, vehicles: int = 0,
                  dark_objects: bool = False) -> Cloud:
    """Simulate one labelled scan, in the sensor frame.

    Parameters
    ----------
    sensor : "vlp16", "hdl32", "vlp32c", "os1-64" or "os0-128" (see
        :data:`smokeclean.sim.SENSORS`), or a :class:`Sensor`.
    scene : "tunnel", "junction", "yard" or "road".
    aerosol : "none" or a "+"-joined list of "smoke", "haze", "dust", "snow" (e.g.
        "smoke+dust"); snow falls only outdoors (yard, road).
    seed : int >= 0; the same seed gives identical arrays.
    pose : 4x4 sensor-to-world matrix; default: on the route at its start, facing along it,
        1 m above a tunnel floor, 1.8 m (yard) or 1.9 m (road) above the ground.
    time : seconds; aerosols drift with time.
    intensity_model : "velodyne" (calibrated counts 0-255), "ouster" (photon signal 0-65535)
        or "legacy"; None: the sensor's own (velodyne for vlp16, hdl32, vlp32c; ouster for
        os1-64, os0-128). See :mod:`smokeclean.sim.intensity`.
    walkers, vehicles : people walking and vehicles driving through the scene (0 to 10 each),
        where they are at ``time`` (see :mod:`smokeclean.sim.movers`); sources walker and
        moving_vehicle, label 2.
    dark_objects : add dark rubber near the start: two tyres, a mat and a hose.

    Returns
    -------
    Cloud with x y z (float32, m), intensity (float32, the model's scale), ring (uint16, 0 =
    lowest beam), t (float32 s from the scan start), label (uint8) and source (uint8).
    """
    world = _World(sensor, scene, aerosol, seed, intensity_model, walkers, vehicles,
                   dark_objects)
    pose = world.start_pose() if pose is None else _check_pose(pose)
    return world.scan(pose, float(time), np.random.default_rng(world.beam_seq))


@dataclass
class Session:
    """Scans in the sensor frame, their poses (N, 4, 4, sensor to world) and times (s), and the
    accumulated world-frame map."""
    sensor: str
    scene: str
    aerosol: str
    seed: int
    scans: list[Cloud]
    poses: np.ndarray
    times: np.ndarray
    map: Cloud
    walkers: int = 0
    vehicles: int = 0
    dark_objects: bool = False


def simulate_session(sensor: str | Sensor = "vlp16", scene: str = "tunnel", aerosol: str = "smoke",
                     frames: int = 10, speed_mps: float = 1.2, rate_hz: float = 10.0,
                     seed: int = 0, map_voxel_m: float = MAP_VOXEL_M,
                     intensity_model: str | None = None, walkers: int = 0, vehicles: int = 0,
                     dark_objects: bool = False) -> Session:
    """Simulate a robot driving along the scene's route at ``speed_mps``, scanning at
    ``rate_hz``. The scene is static but for its movers (``walkers``, ``vehicles``); smoke
    drifts and spreads between frames, dust and snow are drawn anew every frame. The map keeps
    one point (the first seen) per ``map_voxel_m`` voxel, with its fields. ``intensity_model``,
    ``walkers``, ``vehicles`` and ``dark_objects`` as in :func:`simulate_scan`."""
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise ConfigError(f"frames must be an integer >= 1, got {frames!r}")
    if not (np.isfinite(speed_mps) and 0 <= speed_mps <= 20):
        raise ConfigError(f"speed_mps must be within [0, 20] m/s, got {speed_mps}")
    if not (np.isfinite(rate_hz) and 0 < rate_hz <= 100):
        raise ConfigError(f"rate_hz must be within (0, 100] Hz, got {rate_hz}")
    if not (np.isfinite(map_voxel_m) and map_voxel_m > 0):
        raise ConfigError(f"map_voxel_m must be > 0, got {map_voxel_m}")
    world = _World(sensor, scene, aerosol, seed, intensity_model, walkers, vehicles,
                   dark_objects)
    times = np.arange(frames) / rate_hz
    distance = speed_mps * times
    reach = world.scene.main.u_max - world.scene.start_u - 15.0
    if distance[-1] > reach:
        raise ConfigError(f"the trajectory ({distance[-1]:.0f} m) leaves the scene; keep "
                          f"frames * speed / rate below {reach:.0f} m")
    u = world.scene.arc_to_u(distance)
    poses = np.stack([world.scene.pose(float(ui), world.scene.sensor_height_m) for ui in u])
    rngs = [np.random.default_rng(s) for s in world.beam_seq.spawn(frames)]
    scans = [world.scan(p, float(t), r, k)
             for k, (p, t, r) in enumerate(zip(poses, times, rngs))]
    return Session(world.sensor.name, scene, aerosol, _check_seed(seed), scans, poses, times,
                   accumulate_map(scans, poses, map_voxel_m), walkers, vehicles,
                   bool(dark_objects))


def accumulate_map(scans: list[Cloud], poses: np.ndarray, voxel_m: float = MAP_VOXEL_M) -> Cloud:
    """World-frame map: every scan transformed by its pose, one point per voxel (the first one
    seen, so its label, source and intensity are those of a real return)."""
    keep = ("intensity", "label", "source")
    parts = {name: [] for name in ("xyz",) + keep}
    for scan, pose in zip(scans, poses):
        parts["xyz"].append(scan.positions @ pose[:3, :3].T + pose[:3, 3])
        for name in keep:
            if scan.has(name):
                parts[name].append(scan.fields[name])
    xyz = np.concatenate(parts["xyz"]) if parts["xyz"] else np.zeros((0, 3))
    key = np.floor(xyz / voxel_m).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    first.sort()
    fields = {name: np.concatenate(v)[first] for name, v in parts.items()
              if name != "xyz" and len(v) == len(scans)}
    return Cloud.from_arrays(xyz[first].astype(np.float32), **fields)


def check_session_folder(folder: str | os.PathLike, overwrite: bool = False) -> Path:
    """OutputError unless ``folder`` is missing, empty, or ``overwrite`` is set."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{folder} is a file; give a folder for the session")
    if folder.is_dir() and any(folder.iterdir()) and not overwrite:
        raise OutputError(f"{folder} is not empty; choose another folder or pass --overwrite")
    return folder


def write_session(session: Session, folder: str | os.PathLike, overwrite: bool = False) -> Path:
    """Write ``scans/000000.pcd ...`` (sensor frame), ``poses.txt`` (TUM) and ``map.pcd``.

    Refuses a folder that exists and is not empty unless ``overwrite``; every file is written
    atomically."""
    from smokeclean.io import save
    from smokeclean.trajectories import Trajectory, write_poses

    folder = check_session_folder(folder, overwrite)
    scans = folder / "scans"
    try:
        scans.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"cannot create {scans}: {error.strerror}") from None
    if overwrite:
        for old in scans.glob("*.pcd"):
            if not old.name[:6].isdigit() or int(old.stem) >= len(session.scans):
                old.unlink()
    for i, scan in enumerate(session.scans):
        save(scan, scans / f"{i:06d}.pcd")
    write_poses(Trajectory(session.poses, session.times), folder / "poses.txt", "tum")
    save(session.map, folder / "map.pcd")
    return folder
