"""A session's scans, whatever holds them: the one interface batch, ``apf`` and session maps use.

:class:`ScanSource` is implemented by :class:`~smokeclean.sessions.folder.FolderSource` (a
folder with ``scans/``, a flat folder of scans, loose scan files),
:class:`~smokeclean.sessions.folder.KittiSource` (the KITTI odometry layout) and
:class:`~smokeclean.sessions.bag.BagSource` (ROS1, ROS2 and MCAP bags, split ROS1 recordings).
Callers never ask which one they hold: every difference lives behind these methods.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import SmokecleanError
from smokeclean.trajectories import Trajectory

# (role, path): what an input is, for the check that no output lands on or inside it.
Place = tuple[str, Path]


@dataclass(frozen=True)
class ScanRef:
    """One scan of a session: its position in the session, output stem (unique in the
    session), time (s) if known, and its file (None for a bag message)."""

    index: int
    name: str
    time_s: float | None
    path: Path | None = None


@dataclass(frozen=True, eq=False)
class ScanSource(ABC):
    """A mapping session: its scans in order and the sensor trajectory when known.

    ``root`` is what the user gave (a folder, a bag, the first of the loose files), ``notes``
    what the user should be told about it (one line each), ``layout`` names the kind of session
    for summaries; ``trajectory`` carries times (TUM, or KITTI with times) where there are any.
    """

    name: str
    root: Path
    scans: list[ScanRef]
    trajectory: Trajectory | None = None
    notes: tuple[str, ...] = ()

    layout = "session"

    @abstractmethod
    def inputs(self) -> list[Place]:
        """Everything the session is read from, with its role."""

    @abstractmethod
    def identity(self, ref: ScanRef) -> dict:
        """What identifies the scan's input without reading it (name, size, modification time;
        for a bag message also topic, index and time)."""

    @abstractmethod
    def read(self, refs: Sequence[ScanRef]
             ) -> Iterator[tuple[ScanRef, Cloud | SmokecleanError, str | None]]:
        """(ref, cloud or the SmokecleanError reading it, SHA-256 of what was read) for each of
        ``refs``, in order: a scan that cannot be read fails alone."""

    @abstractmethod
    def sha256s(self, refs: Sequence[ScanRef]) -> dict[str, str]:
        """Name -> SHA-256 of each scan's input as it is now (what :meth:`read` records); an
        input that cannot be read is left out."""

    @abstractmethod
    def scan_poses(self) -> Trajectory | None:
        """One pose per scan (with the scans' times where known), or None without poses."""

    def describe(self) -> dict:
        """What a summary records of the session's source."""
        return {"layout": self.layout, "source": str(self.root)}

    def cleaned_paths(self, out_dir: Path) -> list[Path]:
        """What :meth:`write_cleaned` writes into ``out_dir``."""
        return []

    @abstractmethod
    def write_cleaned(self, out_dir: Path, parts: Callable[[int], tuple[Cloud, Cloud] | None],
                      drop_failed: bool) -> None:
        """The cleaned session in the source's own form, once its scans are cleaned: scan i is
        ``parts(i)`` = (kept, removed), None for a scan that failed (passed through unchanged,
        or left out with ``drop_failed``)."""

    def read_one(self, ref: ScanRef) -> Cloud:
        """The scan's cloud; its SmokecleanError when it cannot be read."""
        ((_, cloud, _),) = self.read([ref])
        if isinstance(cloud, SmokecleanError):
            raise cloud
        return cloud

    def chunks(self, indices: Sequence[int], size: int) -> list[list[int]]:
        """The scans ``indices`` (ascending) in runs of consecutive scans of at most ``size``,
        each a task a worker reads in one go."""
        runs: list[list[int]] = []
        for i in indices:
            if runs and len(runs[-1]) < size and i == runs[-1][-1] + 1:
                runs[-1].append(i)
            else:
                runs.append([i])
        return runs

    def for_workers(self) -> ScanSource:
        """A copy that reads the same scans but carries no scan list or trajectory, cheap to
        send to a worker process with each task."""
        return dataclasses.replace(self, scans=[], trajectory=None)

    def scan_times(self) -> np.ndarray | None:
        """(N,) scan times (s) when every scan has one, else None."""
        times = [ref.time_s for ref in self.scans]
        if not times or any(t is None for t in times):
            return None
        return np.asarray(times, dtype=np.float64)
