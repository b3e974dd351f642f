"""Maps from cleaned sessions: the cleaned scans of a ``smokeclean batch`` output, moved into
the world frame by their poses and put together, the map SLAM would have built without the
aerosol.

``voxel_m`` thins the map to one point per cube of that size: the first point (in scan order)
of each voxel is kept as it is, so no coordinate or field value is invented.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError
from smokeclean.sessions.poses import Trajectory, read_poses

# World coordinates farther than this from the origin are kept as float64 (float32 would lose
# centimetres).
FLOAT32_LIMIT_M = 10_000.0


@dataclass(frozen=True)
class SessionScans:
    """A session's scans for a map: ``map_files`` are put together into the map, ``beams[i]``
    are the files whose points are scan i's returns (for carving), ``poses`` sensor-to-world."""

    map_files: list[Path]
    beams: list[list[Path]]
    poses: np.ndarray
    cleaned: bool
    inputs: tuple[tuple[str, Path], ...]  # (role, path) of everything read
    left_out: tuple[str, ...] = ()  # scans that failed in batch, left out with force

    @property
    def returns(self) -> Sequence[Cloud]:
        """Scan i's returns, read from its files when asked (one scan in memory at a time)."""
        return _ScanReturns(self.beams)


class _ScanReturns(Sequence):
    def __init__(self, beams: list[list[Path]]):
        self.beams = beams

    def __len__(self) -> int:
        return len(self.beams)

    def __getitem__(self, i: int) -> Cloud:
        return load_scan(self.beams[i])


def session_scans(session_dir: Path, force: bool = False) -> SessionScans:
    """A session cleaned by ``smokeclean batch`` (its cleaned scans make the map; cleaned and
    removed points together are the returns), or a raw session (``scans/`` and ``poses.txt``:
    its scans are both). A cleaned session with failed scans is refused, naming them, unless
    ``force`` (the map is then built without them)."""
    session_dir = Path(session_dir)
    if (session_dir / "summary.json").is_file():
        files, trajectory, left_out = _batch_scans(session_dir, force)
        beams = [[f, f.with_name(f.name.replace(".clean.", ".smoke."))] for f in files]
        inputs = [("the session folder", session_dir), ("the scans folder", session_dir / "scans"),
                  ("the poses file", session_dir / "poses.txt")]
        inputs += [("the scan", path) for beam in beams for path in beam]
        return SessionScans(files, beams, trajectory.poses, True, tuple(inputs), left_out)
    from smokeclean.sessions.discovery import discover_session

    session = discover_session(session_dir)
    if session.kind != "folder" or session.trajectory is None:
        raise InputError(f"{session_dir}: a map needs scan files and their poses (poses.txt), "
                         "or a session cleaned by `smokeclean batch`")
    files = [ref.path for ref in session.scans]
    return SessionScans(files, [[f] for f in files], session.trajectory.poses, False,
                        session.inputs)


def _batch_scans(session_dir: Path,
                 force: bool) -> tuple[list[Path], Trajectory, tuple[str, ...]]:
    """The ``<stem>.clean.pcd`` files of a batch output session, in its summary's order, with
    the poses batch wrote for them, and the scans that failed."""
    summary, poses = session_dir / "summary.json", session_dir / "poses.txt"
    if not poses.is_file():
        raise InputError(f"{session_dir} has no poses.txt: the session was cleaned without "
                         "poses, so its scans cannot be put into one frame")
    rows = json.loads(summary.read_text())["scans"]
    trajectory = read_poses(poses)
    if len(trajectory) != len(rows):
        raise InputError(f"{poses}: {len(trajectory)} poses for {len(rows)} scans")
    ok = [i for i, row in enumerate(rows) if row["status"] == "ok"]
    if not ok:
        raise InputError(f"{session_dir}: no scan was cleaned")
    failed = [row["scan"] for row in rows if row["status"] != "ok"]
    if failed and not force:
        raise InputError(f"{session_dir}: {len(failed)} of {len(rows)} scans failed "
                         f"({', '.join(failed[:5])}{', ...' if len(failed) > 5 else ''}; see "
                         "its summary.csv), so the map would lack them; clean them again with "
                         "`smokeclean batch`, or pass --force to build the map without them")
    files = [session_dir / "scans" / f"{rows[i]['scan']}.clean.pcd" for i in ok]
    return files, Trajectory(trajectory.poses[ok], None if trajectory.times_s is None else
                             trajectory.times_s[ok]), tuple(failed)


def to_world(cloud: Cloud, pose: np.ndarray) -> np.ndarray:
    """(N, 3) float64 world coordinates of a sensor-frame cloud: R p + t."""
    return cloud.positions @ pose[:3, :3].T + pose[:3, 3]


def first_per_voxel(positions: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices (ascending) of the first point in each voxel of size ``voxel_m``; a point with a
    NaN or infinite coordinate (a no-return) is in no voxel and is left out."""
    finite = np.flatnonzero(np.isfinite(positions).all(axis=1))
    keys = np.floor(positions[finite] / voxel_m).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(finite[first])


def load_scan(paths: list[Path]) -> Cloud:
    """One scan from its files (a cleaned and a removed part are put back together)."""
    from smokeclean.io import load

    clouds = [load(p) for p in paths]
    if len(clouds) == 1:
        return clouds[0]
    return Cloud({name: np.concatenate([c.fields[name] for c in clouds])
                  for name in clouds[0].fields})


def accumulate(files: list[Path], poses: np.ndarray, voxel_m: float | None = None) -> Cloud:
    """One cloud of every scan in ``files`` moved by its pose (sensor to world), every field
    kept; x y z as float32 unless the map reaches beyond :data:`FLOAT32_LIMIT_M`."""
    from smokeclean.io import load

    parts, fields = [], None
    for path, pose in zip(files, poses):
        cloud = load(path)
        if fields is None:
            fields = {name: values.dtype for name, values in cloud.fields.items()}
        elif list(cloud.fields) != list(fields):
            raise InputError(f"{path} has fields {list(cloud.fields)}, the scans before it "
                             f"{list(fields)}; a map needs one layout")
        world = to_world(cloud, pose)
        rest = {n: v for n, v in cloud.fields.items() if n not in ("x", "y", "z")}
        parts.append((rest, world))
    world = np.concatenate([w for _, w in parts])
    keep = first_per_voxel(world, voxel_m) if voxel_m else np.arange(len(world))
    dtype = np.float64 if np.abs(world).max(initial=0) > FLOAT32_LIMIT_M else np.float32
    out = {axis: world[keep, i].astype(dtype) for i, axis in enumerate("xyz")}
    for name in fields:
        if name not in ("x", "y", "z"):
            out[name] = np.concatenate([f[name] for f, _ in parts])[keep]
    return Cloud(out)
