"""Maps from cleaned sessions: the cleaned scans of a ``smokeclean batch`` output, moved into
the world frame by their poses and put together, the map SLAM would have built without the
aerosol.

``voxel_m`` thins the map to one point per cube of that size: the first point (in scan order)
of each voxel is kept as it is, so no coordinate or field value is invented.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, SmokecleanError
from smokeclean.sessions.source import ScanRef, ScanSource
from smokeclean.trajectories import read_trajectory

# World coordinates farther than this from the origin are kept as float64 (float32 would lose
# centimetres).
FLOAT32_LIMIT_M = 10_000.0


@dataclass(frozen=True)
class SessionScans:
    """A session's scans for a map, ``refs`` of ``source`` in order with their ``poses``
    (sensor to world): :meth:`clouds` are put together into the map, :attr:`returns` are each
    scan's returns (for carving), the removed points of a cleaned scan (``smoke``, the same
    scans in ``smoke_refs``) put back with its kept ones."""

    source: ScanSource
    refs: list[ScanRef]
    poses: np.ndarray
    inputs: tuple[tuple[str, Path], ...]  # (role, path) of everything read
    smoke: ScanSource | None = None
    smoke_refs: list[ScanRef] | None = None
    left_out: tuple[str, ...] = ()  # scans that failed in batch, left out with force

    @property
    def cleaned(self) -> bool:
        return self.smoke is not None

    def clouds(self) -> Iterator[tuple[str, Cloud]]:
        """(name, cloud) of each scan, one at a time."""
        for ref, cloud, _ in self.source.read(self.refs):
            if isinstance(cloud, SmokecleanError):
                raise cloud
            yield ref.name, cloud

    @property
    def returns(self) -> Sequence[Cloud]:
        """Scan i's returns (its cloud, with its removed points when it was cleaned), read when
        asked: one scan in memory at a time."""
        return _Returns(self)


class _Returns(Sequence):
    def __init__(self, scans: SessionScans):
        self.scans = scans

    def __len__(self) -> int:
        return len(self.scans.refs)

    def __getitem__(self, i: int) -> Cloud:
        kept = self.scans.source.read_one(self.scans.refs[i])
        if self.scans.smoke is None:
            return kept
        return _merged(kept, self.scans.smoke.read_one(self.scans.smoke_refs[i]))

    def __iter__(self) -> Iterator[Cloud]:  # in order, each source read in one pass
        scans = self.scans
        if scans.smoke is None:
            yield from (cloud for _, cloud in scans.clouds())
            return
        removed = (scans.smoke.read_one(ref) for ref in scans.smoke_refs)
        for (_, kept), smoke in zip(scans.clouds(), removed):
            yield _merged(kept, smoke)


def _merged(kept: Cloud, removed: Cloud) -> Cloud:
    return Cloud({name: np.concatenate([kept.fields[name], removed.fields[name]])
                  for name in kept.fields})


def session_scans(session_dir: Path, force: bool = False) -> SessionScans:
    """A session cleaned by ``smokeclean batch`` (its cleaned scans make the map; cleaned and
    removed points together are the returns), or a raw session with poses (its scans are
    both). A cleaned session with failed scans is refused, naming them, unless ``force`` (the
    map is then built without them)."""
    session_dir = Path(session_dir)
    if (session_dir / "summary.json").is_file():
        return _batch_scans(session_dir, force)
    from smokeclean.sessions.discovery import discover_session

    session = discover_session(session_dir)
    poses = session.scan_poses()
    if poses is None:
        raise InputError(f"{session_dir}: a map needs the scans' poses (poses.txt, a bag's "
                         "odometry or TF), or a session cleaned by `smokeclean batch`")
    return SessionScans(session, session.scans, poses.poses, tuple(session.inputs()))


def _batch_scans(session_dir: Path, force: bool) -> SessionScans:
    """The scans of a batch output session: its ``clean/`` tree's (the map) and ``smoke/``
    tree's (put back for the returns), in its summary's order, with their poses (the trees'
    own, or for a bag those batch wrote beside them); failed scans refused unless ``force``."""
    from smokeclean.sessions.discovery import discover_session

    summary = json.loads((session_dir / "summary.json").read_text())
    rows, trees = summary["scans"], summary.get("trees")
    if not trees:
        raise InputError(f"{session_dir}: cleaned by an older smokeclean (no clean/ and smoke/ "
                         "trees); clean the session again with `smokeclean batch`")
    ok = [i for i, row in enumerate(rows) if row["status"] == "ok"]
    if not ok:
        raise InputError(f"{session_dir}: no scan was cleaned")
    failed = [row["scan"] for row in rows if row["status"] != "ok"]
    if failed and not force:
        raise InputError(f"{session_dir}: {len(failed)} of {len(rows)} scans failed "
                         f"({', '.join(failed[:5])}{', ...' if len(failed) > 5 else ''}; see "
                         "its summary.csv), so the map would lack them; clean them again with "
                         "`smokeclean batch`, or pass --force to build the map without them")
    kept, removed = (discover_session(session_dir / trees[kind], topic=summary.get("topic"))
                     for kind in ("clean", "smoke"))
    kept_refs, removed_refs = (_picked(source, rows, ok, session_dir)
                               for source in (kept, removed))
    beside = session_dir / "poses.txt"
    if beside.is_file():
        trajectory = read_trajectory(beside)
        if len(trajectory) != len(rows):
            raise InputError(f"{beside}: {len(trajectory)} poses for {len(rows)} scans")
        poses = trajectory.poses[ok]
    elif kept.scan_poses() is not None:
        poses = kept.scan_poses().poses[[ref.index for ref in kept_refs]]
    else:
        raise InputError(f"{session_dir}: the session was cleaned without poses, so its scans "
                         "cannot be put into one frame; clean it with --poses FILE")
    inputs = [("the session folder", session_dir), *kept.inputs(), *removed.inputs()]
    if beside.is_file():
        inputs.append(("the poses file", beside))
    return SessionScans(kept, kept_refs, poses, tuple(inputs), removed, removed_refs,
                        tuple(failed))


def _picked(source: ScanSource, rows: list[dict], ok: list[int], where: Path) -> list[ScanRef]:
    """The scans of a tree that are the summary's ``ok`` rows: by name where the tree names
    them so, else the tree's scans in order when it holds exactly those."""
    by_name = {ref.name: ref for ref in source.scans}
    if all(rows[i]["scan"] in by_name for i in ok):
        return [by_name[rows[i]["scan"]] for i in ok]
    if len(source.scans) == len(ok):
        return list(source.scans)
    raise InputError(f"{source.root}: holds {len(source.scans)} scans where {where}'s summary "
                     f"lists {len(ok)} cleaned; clean the session again with `smokeclean batch`")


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


def accumulate(scans: SessionScans, voxel_m: float | None = None) -> Cloud:
    """One cloud of every scan moved by its pose (sensor to world), every field kept; x y z as
    float32 unless the map reaches beyond :data:`FLOAT32_LIMIT_M`."""
    parts, fields = [], None
    for (name, cloud), pose in zip(scans.clouds(), scans.poses):
        if fields is None:
            fields = {field: values.dtype for field, values in cloud.fields.items()}
        elif list(cloud.fields) != list(fields):
            raise InputError(f"{scans.source.root}: scan {name} has fields "
                             f"{list(cloud.fields)}, the scans before it {list(fields)}; a map "
                             "needs one layout")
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
