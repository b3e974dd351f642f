"""Sessions in ROS bags: the PointCloud2 messages of one topic, named by their index, with the
poses of the bag's odometry or TF (or ``--poses``)."""

from __future__ import annotations

import functools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, SmokecleanError
from smokeclean.sessions.source import TREES, Part, Place, ScanRef, ScanSource, SessionOutput
from smokeclean.trajectories import Trajectory

BAG_SUFFIXES = (".bag", ".mcap", ".db3")


@dataclass(frozen=True, eq=False)
class BagSource(ScanSource):
    """``files``: the bag (a ROS1 file, a ROS2 folder, a bare storage file) or the split ROS1
    files of one recording in order; ``stamps_ns``: the topic's log times in bag order."""

    files: tuple[Path, ...] = ()
    topic: str = ""
    stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    poses: Path | None = None

    layout = "bag"

    def inputs(self) -> list[Place]:
        return [("the bag", path) for path in self.files] + \
            ([("the poses file", self.poses)] if self.poses else [])

    def identity(self, ref: ScanRef) -> dict:
        """The bag's name, size and newest modification time (a folder: of its files), with
        the message's topic, index and time."""
        return {**self._stat, "topic": self.topic, "index": ref.index, "time_s": ref.time_s}

    @functools.cached_property
    def _stat(self) -> dict:
        parts = [p for path in self.files
                 for p in (sorted(path.iterdir()) if path.is_dir() else [path]) if p.is_file()]
        stats = [p.stat() for p in parts]
        return {"file": self.files[0].name, "bytes": sum(s.st_size for s in stats),
                "mtime_ns": max((s.st_mtime_ns for s in stats), default=None)}

    def read(self, refs: Sequence[ScanRef]
             ) -> Iterator[tuple[ScanRef, Cloud | SmokecleanError, str | None]]:
        from smokeclean.bags import read_each

        by_index = {ref.index: ref for ref in refs}
        for run in self.chunks(sorted(by_index), len(by_index)):
            for index, scan in read_each(self.files, self.topic, run[0], run[-1] + 1,
                                         self.stamps_ns):
                if isinstance(scan, SmokecleanError):
                    yield by_index[index], scan, None
                else:
                    yield by_index[index], scan.cloud, scan.sha256

    def sha256s(self, refs: Sequence[ScanRef]) -> dict[str, str]:
        from smokeclean.bags import message_sha256s

        found = message_sha256s(self.files, self.topic, [ref.index for ref in refs],
                                self.stamps_ns)
        return {ref.name: found[ref.index] for ref in refs if ref.index in found}

    def describe(self) -> dict:
        return {**super().describe(), "files": [str(path) for path in self.files],
                "topic": self.topic}

    def tree_root(self, tree: Path) -> Path:
        return tree if len(self.files) > 1 else tree / self.files[0].name

    def scan_parts(self, ref: ScanRef, result, out: SessionOutput) -> dict[str, Part]:
        """Which points the scan lost, one bit each (the bags are written from it at the
        end)."""
        mask = result.smoke_mask
        return {"smoke_mask": (out.reports / f"{ref.name}.smoke.npz",
                               lambda path: save_mask(mask, path))}

    def cleaned_paths(self, out: SessionOutput) -> list[Path]:
        poses = [out.root / "poses.txt"] if self.scan_poses() is not None else []
        return [out.tree(kind) / path.name for kind in TREES for path in self.files] + poses

    def write_cleaned(self, out: SessionOutput, failed: set[str], drop_failed: bool) -> None:
        """The bag (each split file) in both trees: in ``clean/`` the kept points of each scan
        on its topic, in ``smoke/`` the removed ones, every other message copied into both;
        and beside them ``poses.txt``, each scan's pose (TUM)."""
        from smokeclean.bags import write_cleaned_bag
        from smokeclean.outputs.session_summary import write_if_changed
        from smokeclean.trajectories.text import format_tum

        names = [ref.name for ref in self.scans]

        def masks(index: int) -> np.ndarray | None:
            name = names[index]
            return None if name in failed else load_mask(out.reports / f"{name}.smoke.npz")

        write_cleaned_bag(self.files, [out.tree("clean") / path.name for path in self.files],
                          [out.tree("smoke") / path.name for path in self.files], self.topic,
                          masks, replace=True, drop_failed=drop_failed)
        poses = self.scan_poses()
        if poses is not None:
            write_if_changed(out.root / "poses.txt", format_tum(poses))

    def scan_poses(self) -> Trajectory | None:
        """The trajectory at each scan's log time (held at its ends outside its times)."""
        if self.trajectory is None or self.trajectory.times_s is None:
            return None
        return self.trajectory.at(np.asarray([ref.time_s for ref in self.scans]))


def save_mask(mask: np.ndarray, path: Path) -> Path:
    """A bool mask as one bit per point (``.npz``: the packed bits and their count),
    atomically."""
    from smokeclean.io.atomic import atomic_path

    with atomic_path(path) as tmp:
        np.savez(tmp, bits=np.packbits(mask), count=len(mask))
    return path


def load_mask(path: Path) -> np.ndarray:
    """The bool mask :func:`save_mask` wrote."""
    try:
        with np.load(path) as saved:
            return np.unpackbits(saved["bits"], count=int(saved["count"])).astype(bool)
    except (OSError, ValueError, KeyError) as error:
        raise InputError(f"{path}: cannot be read ({error}); clean the session again with "
                         "--force") from None


def is_bag(path: Path) -> bool:
    return path.suffix.lower() in BAG_SUFFIXES or (path.is_dir() and
                                                    (path / "metadata.yaml").is_file())


def bag_session(files: Sequence[Path], poses: Path | None, topic: str | None) -> BagSource:
    """The session of a bag (or of the split files of one recording)."""
    from smokeclean import bags
    from smokeclean.trajectories import read_trajectory

    files = tuple(files)
    for path in files:
        bags.bag_format(path)
    topic = bags.choose_topic(files, topic)
    stamps_ns = bags.scan_stamps(files, topic)
    if poses is not None:
        trajectory = read_trajectory(poses)
        if trajectory.times_s is None:
            raise InputError(f"{poses}: poses for a bag need times (TUM format)")
    else:
        trajectory = bags.read_odometry(files, cloud_topic=topic)
    refs = [ScanRef(i, f"{i:06d}", float(t) * 1e-9) for i, t in enumerate(stamps_ns)]
    first = files[0]
    name = first.name[:-len(first.suffix)] if first.suffix else first.name
    if len(files) > 1:
        name = split_prefix(first) or name
    notes = _pose_notes(bags.bag_name(files), trajectory, stamps_ns * 1e-9)
    return BagSource(name, first, refs, trajectory, notes, files, topic, stamps_ns, poses)


def split_prefix(path: Path) -> str | None:
    """``<prefix>`` of a split ROS1 file ``<prefix>_<n>.bag``, else None."""
    stem, sep, number = path.stem.rpartition("_")
    return stem if sep and number.isdigit() and path.suffix == ".bag" else None


def split_order(files: Sequence[Path]) -> list[Path]:
    """The split files of one recording in recording order (by their number)."""
    return sorted(files, key=lambda p: (split_prefix(p) is None, int(p.stem.rpartition("_")[2])
                                        if split_prefix(p) else 0, p.name))


def _pose_notes(name: str, trajectory: Trajectory | None,
                scan_times_s: np.ndarray) -> tuple[str, ...]:
    """What the user should know about a bag's poses: none at all, or scans outside them."""
    if trajectory is None:
        return (f"{name} has no nav_msgs/Odometry topic and no TF that moves the cloud's frame: "
                "every scan gets --velocity and no poses.txt is written; give the poses with "
                "--poses FILE (TUM: t x y z qx qy qz qw)",)
    times = trajectory.times_s
    outside = int(((scan_times_s < times[0]) | (scan_times_s > times[-1])).sum())
    if not outside:
        return ()
    return (f"{name}: {outside} of {len(scan_times_s)} scans lie outside the poses' times "
            f"({times[0]:.3f} to {times[-1]:.3f} s); they get the first or last pose",)
