"""What every map builder shares: the session's returns as one table, the odometry frame, and
the :class:`SlamMap` a builder returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.sim.maps.points import MapPoints, majority
from smokeclean.trajectories import Trajectory


@dataclass(frozen=True)
class TrajectoryFile:
    """A trajectory text file a system writes: the poses and ``tum`` or ``kitti``."""

    trajectory: Trajectory
    format: str


@dataclass
class SlamMap:
    """A map as a SLAM system saves it, with everything it writes beside it.

    ``files`` maps file names to a :class:`Cloud` (PCD) or a :class:`TrajectoryFile`;
    ``map_file`` is the map among them and ``trajectory_file`` the file ``smokeclean map
    --trajectory`` takes. The map carries ``label`` (0 environment, 1 aerosol, 2 small object)
    and ``source`` fields: the majority of the returns that made each point
    (:func:`~smokeclean.sim.maps.points.majority`). ``scan_positions_m`` holds every scan's
    sensor position in the map's frame (the truth, for scoring); ``made_of`` the provenance of
    the map's points; ``keyframes`` the scans the map is built from."""

    kind: str
    leaf_m: float | None
    files: dict[str, object]
    map_file: str
    trajectory_file: str
    scan_positions_m: np.ndarray
    keyframes: list[int]
    made_of: MapPoints
    notes: list[str] = field(default_factory=list)

    @property
    def cloud(self) -> Cloud:
        return self.files[self.map_file]


@dataclass(frozen=True)
class SessionReturns:
    """Every return of a session numbered scan by scan: scan ``k`` holds the ids
    ``first[k] .. first[k] + len(scan) - 1``; ``label`` and ``source`` are indexed by id."""

    first: np.ndarray
    label: np.ndarray
    source: np.ndarray

    @classmethod
    def of(cls, scans: list[Cloud]) -> SessionReturns:
        sizes = [len(scan) for scan in scans]
        first = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        return cls(first, np.concatenate([s.fields["label"] for s in scans]),
                   np.concatenate([s.fields["source"] for s in scans]))


def odometry_poses(poses: np.ndarray) -> np.ndarray:
    """The poses in the frame of the first one, where an odometry system starts (identity)."""
    return np.linalg.inv(poses[0]) @ poses


def labelled(points: MapPoints, returns: SessionReturns, fields: dict[str, np.ndarray]
             ) -> Cloud:
    """The cloud of ``points`` with the system's ``fields`` (x y z added first) and the
    ``label`` and ``source`` fields last."""
    label, source = majority(points, returns.label, returns.source)
    xyz = {axis: np.ascontiguousarray(points.xyz[:, i]) for i, axis in enumerate("xyz")}
    return Cloud({**xyz, **fields, "label": label, "source": source})


def crop_box(points: MapPoints, half_size_m: float) -> MapPoints:
    """Remove the points inside the cube |x|, |y|, |z| <= half_size_m around the sensor
    (PCL's ``CropBox`` with ``setNegative(true)``, as DLO and DLIO crop their own platform)."""
    inside = (np.abs(points.xyz) <= half_size_m).all(axis=1)
    return points.select(~inside)


def saved_map(parts: list[MapPoints], leaf_m: float) -> tuple[MapPoints, list[str]]:
    """``parts`` joined and voxelised at ``leaf_m`` (a map saver's last ``VoxelGrid``), and a
    note when PCL's index overflow left them unfiltered."""
    points, overflow = MapPoints.joined(parts).voxelised(leaf_m)
    notes = [f"PCL's VoxelGrid cannot index this map at a {leaf_m:g} m leaf (more than 2^31 "
             "voxels); like PCL, it was left unfiltered"] if overflow else []
    return points, notes
