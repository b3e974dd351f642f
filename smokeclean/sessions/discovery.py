"""Finding the clouds to work on: files, folders of scans, and mapping sessions.

A session is one of:

* a folder with ``scans/`` (PCD, PLY or KITTI ``.bin``, in name order) and optionally
  ``poses.txt`` (TUM or KITTI, detected) and ``times.txt`` (one time per scan), as the
  simulator and SC-LIO-SAM write it; a folder of scans with nothing else;
* the KITTI odometry layout: ``velodyne/*.bin`` with ``times.txt`` (poses given separately);
* a ROS1 ``.bag``, a ROS2 bag folder (``metadata.yaml`` + ``.db3``) or a ``.mcap`` file with
  ``sensor_msgs/PointCloud2`` messages (:mod:`smokeclean.sessions.rosbag`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smokeclean.errors import InputError
from smokeclean.io import EXTENSIONS
from smokeclean.sessions.poses import Trajectory, read_poses, read_times


def cloud_files(folder: Path) -> list[Path]:
    """The point-cloud files directly in ``folder`` (by extension), in name order; a broken
    symbolic link among them is kept, so reading it fails with its own error."""
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in EXTENSIONS and
                  (p.is_file() or (p.is_symlink() and not p.exists())))


def expand_inputs(paths) -> list[Path]:
    """Files as given; a folder means every cloud file in it, in name order."""
    out: list[Path] = []
    for path in map(Path, paths):
        if path.is_dir():
            found = cloud_files(path)
            if not found:
                raise InputError(f"{path} holds no {', '.join(sorted(EXTENSIONS))} files")
            out.extend(found)
        elif path.exists():
            out.append(path)
        else:
            raise InputError(f"{path} does not exist")
    return out


def _optional(path: Path) -> Path | None:
    return path if path.is_file() else None

BAG_SUFFIXES = (".bag", ".mcap", ".db3")


@dataclass(frozen=True)
class ScanRef:
    """One scan of a session: its position in the session, output stem, time (s) if known, and
    its file (None for a bag message)."""

    index: int
    name: str
    time_s: float | None
    path: Path | None = None


@dataclass(frozen=True)
class Session:
    """A mapping session: its scans in order and the sensor trajectory when known.

    ``kind`` is "folder" or "bag"; for a bag, ``source`` is the bag and ``topic`` the
    PointCloud2 topic. ``trajectory`` carries times (TUM, or KITTI with times).
    """

    name: str
    kind: str
    source: Path
    scans: list[ScanRef]
    trajectory: Trajectory | None = None
    topic: str | None = None
    notes: tuple[str, ...] = field(default=())
    # (role, path) of everything the session is read from, for the check that no output
    # lands on or inside it
    inputs: tuple[tuple[str, Path], ...] = field(default=())


def is_bag(path: Path) -> bool:
    return path.suffix.lower() in BAG_SUFFIXES or (path.is_dir() and
                                                    (path / "metadata.yaml").is_file())


def _scan_times(count: int, times_path: Path | None, trajectory: Trajectory | None,
                rate_hz: float | None, where: str) -> np.ndarray | None:
    """Scan times: times.txt, else the poses' own times, else index / rate; None if unknown."""
    if times_path is not None:
        times = read_times(times_path)
        if len(times) != count:
            raise InputError(f"{times_path}: {len(times)} times for {count} scans in {where}")
        return times
    if trajectory is not None and trajectory.times_s is not None:
        return trajectory.times_s
    if rate_hz is not None:
        return np.arange(count) / rate_hz
    return None


def _folder_session(folder: Path, poses: Path | None, rate_hz: float | None) -> Session:
    if (folder / "scans").is_dir():
        scans_dir = folder / "scans"
    elif (folder / "velodyne").is_dir():
        scans_dir = folder / "velodyne"
    else:
        scans_dir = folder
    files = expand_inputs([scans_dir])
    poses = poses or _optional(folder / "poses.txt")
    times_path = _optional(folder / "times.txt")
    trajectory = read_poses(poses) if poses is not None else None
    if trajectory is not None and len(trajectory) != len(files):
        raise InputError(f"{poses}: {len(trajectory)} poses for {len(files)} scans in {folder}")
    times = _scan_times(len(files), times_path, trajectory, rate_hz, str(folder))
    if trajectory is not None and trajectory.times_s is None:
        if times is None:
            raise InputError(f"{poses} holds KITTI poses without times; add times.txt beside "
                             "the scans or pass --rate HZ")
        trajectory = trajectory.with_times(times)
    refs = [ScanRef(i, path.stem, None if times is None else float(times[i]), path)
            for i, path in enumerate(files)]
    notes = () if times is not None else (
        "no scan times (no times.txt, TUM poses or --rate): r_min is chosen per scan",)
    inputs = [("the session folder", folder), ("the scans folder", scans_dir)]
    inputs += [(role, path) for role, path in (("the poses file", poses),
                                                ("the times file", times_path)) if path]
    inputs += [("the scan", path) for path in files]
    return Session(folder.name, "folder", folder, refs, trajectory, notes=notes,
                   inputs=tuple(inputs))


def _bag_session(path: Path, poses: Path | None, topic: str | None) -> Session:
    from smokeclean.sessions import rosbag

    rosbag.bag_format(path)
    topic = rosbag.choose_topic(path, topic)
    stamps_ns = rosbag.scan_stamps(path, topic)
    if poses is not None:
        trajectory = read_poses(poses)
        if trajectory.times_s is None:
            raise InputError(f"{poses}: poses for a bag need times (TUM format)")
    else:
        odometry = rosbag.read_odometry(path, cloud_topic=topic)
        trajectory = None if odometry is None else Trajectory(odometry[1], odometry[0])
    refs = [ScanRef(i, f"{i:06d}", float(t) * 1e-9) for i, t in enumerate(stamps_ns)]
    notes = _bag_pose_notes(path, trajectory, stamps_ns * 1e-9)
    name = path.name[:-len(path.suffix)] if path.suffix else path.name
    inputs = [("the bag", path)] + ([("the poses file", poses)] if poses else [])
    return Session(name, "bag", path, refs, trajectory, topic, notes, tuple(inputs))


def _bag_pose_notes(path: Path, trajectory: Trajectory | None,
                    scan_times_s: np.ndarray) -> tuple[str, ...]:
    """What the user should know about a bag's poses: none at all, or scans outside them."""
    if trajectory is None:
        return (f"{path} has no nav_msgs/Odometry topic and no TF that moves the cloud's frame: "
                "every scan gets --velocity and no poses.txt is written; give the poses with "
                "--poses FILE (TUM: t x y z qx qy qz qw)",)
    times = trajectory.times_s
    outside = int(((scan_times_s < times[0]) | (scan_times_s > times[-1])).sum())
    if not outside:
        return ()
    return (f"{path}: {outside} of {len(scan_times_s)} scans lie outside the poses' times "
            f"({times[0]:.3f} to {times[-1]:.3f} s); they get the first or last pose",)


def discover_session(path: str | Path, *, poses: str | Path | None = None,
                     topic: str | None = None, rate_hz: float | None = None) -> Session:
    """The session at ``path`` (see the module docstring); ``poses`` overrides its pose file,
    ``rate_hz`` gives scans without times their times."""
    path = Path(path)
    poses = Path(poses) if poses is not None else None
    if not path.exists():
        raise InputError(f"{path} does not exist")
    if is_bag(path):
        return _bag_session(path, poses, topic)
    if not path.is_dir():
        raise InputError(f"{path} is neither a session folder nor a bag (.bag, .mcap, or a ROS2 "
                         "bag folder)")
    if topic is not None:
        raise InputError(f"{path}: --topic {topic} names a topic of a bag, and this is a folder "
                         "of scans; leave --topic out")
    return _folder_session(path, poses, rate_hz)


def find_sessions(paths) -> list[Session]:
    """Each folder or bag is a session (:func:`discover_session`); loose files together form
    one more session, without poses."""
    sessions, loose = [], []
    for path in map(Path, paths):
        if path.is_dir() or is_bag(path):
            sessions.append(discover_session(path))
        elif path.exists():
            loose.append(path)
        else:
            raise InputError(f"{path} does not exist")
    if loose:
        refs = [ScanRef(i, p.stem, None, p) for i, p in enumerate(loose)]
        sessions.append(Session("scans" if len(loose) > 1 else loose[0].stem, "folder",
                                loose[0].parent, refs,
                                inputs=tuple(("the scan", p) for p in loose)))
    return sessions
