"""Finding the sessions to work on. A session (a :class:`~smokeclean.sessions.source.ScanSource`)
is one of:

* a folder with ``scans/`` (PCD, PLY, KITTI ``.bin``, LAS/LAZ, in name order) and optionally
  ``poses.txt`` (any trajectory :func:`smokeclean.trajectories.read_trajectory` reads) and
  ``times.txt`` (one time per scan), as the simulator and SC-LIO-SAM write it; a folder of
  scans with nothing else;
* the KITTI odometry layout: ``velodyne/*.bin`` with ``times.txt`` (poses given separately);
* a ROS1 ``.bag``, a ROS2 bag folder (``metadata.yaml`` + ``.db3``) or a ``.mcap`` file with
  ``sensor_msgs/PointCloud2`` messages (:mod:`smokeclean.bags`);
* the split files of one ROS1 recording (``<prefix>_0.bag``, ``<prefix>_1.bag``, ... as
  ``rosbag record --split`` writes them), given together or as the folder that holds them.
"""

from __future__ import annotations

from pathlib import Path

from smokeclean.errors import InputError
from smokeclean.sessions.bag import bag_session, is_bag, split_order, split_prefix
from smokeclean.sessions.folder import (
    cloud_files,
    expand_inputs,
    folder_session,
    loose_session,
)
from smokeclean.sessions.source import ScanSource

__all__ = ["discover_session", "expand_inputs", "find_sessions", "scan_files", "session_groups"]


def session_groups(paths) -> list[list[Path]]:
    """The inputs, each a session of its own, but for the split files of one ROS1 recording
    (``<prefix>_<n>.bag`` of one prefix in one folder), which are one session."""
    groups: list[list[Path]] = []
    splits: dict[tuple[Path, str], list[Path]] = {}
    for path in map(Path, paths):
        prefix = split_prefix(path) if path.is_file() else None
        if prefix is None:
            groups.append([path])
            continue
        key = (path.parent.resolve(), prefix)
        if key not in splits:
            splits[key] = []
            groups.append(splits[key])
        splits[key].append(path)
    return [split_order(group) if len(group) > 1 else group for group in groups]


def discover_session(path: str | Path | list[Path], *, poses: str | Path | None = None,
                     topic: str | None = None, rate_hz: float | None = None) -> ScanSource:
    """The session at ``path`` (a list: the split files of one ROS1 recording; see the module
    docstring); ``poses`` overrides its pose file, ``rate_hz`` gives scans without times their
    times, ``topic`` chooses a bag's PointCloud2 topic."""
    paths = [Path(p) for p in path] if isinstance(path, list) else [Path(path)]
    poses = Path(poses) if poses is not None else None
    for one in paths:
        if not one.exists():
            raise InputError(f"{one} does not exist")
    if len(paths) > 1:
        if not all(one.suffix == ".bag" and one.is_file() for one in paths):
            raise InputError(f"{paths[0]}: only the .bag files of one split ROS1 recording are "
                             "read together; give the others one by one")
        return bag_session(split_order(paths), poses, topic)
    path = paths[0]
    if is_bag(path):
        return bag_session([path], poses, topic)
    if not path.is_dir():
        raise InputError(f"{path} is neither a session folder nor a bag (.bag, .mcap, or a ROS2 "
                         "bag folder)")
    split = sorted(p for p in path.iterdir() if p.suffix == ".bag" and p.is_file())
    if split and not cloud_files(path) and not (path / "scans").is_dir():
        return bag_session(split_order(split), poses, topic)
    if topic is not None:
        raise InputError(f"{path}: --topic {topic} names a topic of a bag, and this is a folder "
                         "of scans; leave --topic out")
    return folder_session(path, poses, rate_hz)


def find_sessions(paths, poses: str | Path | None = None) -> list[ScanSource]:
    """Each folder or bag is a session (:func:`discover_session`); loose files together form
    one more session, without poses."""
    sessions, loose = [], []
    for group in session_groups(paths):
        if len(group) > 1 or group[0].is_dir() or is_bag(group[0]):
            sessions.append(discover_session(group if len(group) > 1 else group[0],
                                             poses=poses))
        elif group[0].exists():
            loose.append(group[0])
        else:
            raise InputError(f"{group[0]} does not exist")
    if loose:
        sessions.append(loose_session(loose))
    return sessions


def scan_files(paths, input_format: str | None = None) -> list[Path]:
    """The scan files of ``paths`` for ``smokeclean filter``, each once (also when given twice,
    or by a folder and by name): a file as given (a missing one too: reading it fails alone); a
    folder its cloud files, or those of its ``scans/`` or ``velodyne/`` (a session folder), in
    name order. Without ``input_format``, a file given by name must have a cloud extension."""
    from smokeclean.io import EXTENSIONS

    files: dict[Path, Path] = {}
    for path in map(Path, paths):
        if path.is_dir():
            folder = next((path / name for name in ("scans", "velodyne")
                           if (path / name).is_dir() and cloud_files(path / name)), path)
            found = cloud_files(folder)
            if not found:
                raise InputError(f"{path} holds no {', '.join(sorted(EXTENSIONS))} files, "
                                 "nor a scans/ or velodyne/ folder of them")
        else:  # a missing file fails alone, with the reader's own line
            if input_format is None and path.suffix.lower() not in EXTENSIONS:
                raise InputError(f"{path}: unknown extension '{path.suffix or '(none)'}'; "
                                 f"known extensions are {', '.join(sorted(EXTENSIONS))}; "
                                 "pass --input-format to read it as one of them")
            found = [path]
        for file in found:
            files.setdefault(file.resolve(), file)
    return list(files.values())
