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


@dataclass(frozen=True)
class SessionOutput:
    """Where a batch run writes one session, ``root`` = OUTDIR/<session>: the ``clean/`` and
    ``smoke/`` trees, in the session's own layout and formats, and beside them ``reports/``
    (each scan's report, and what else a scan's set holds) and the summaries."""

    root: Path

    @property
    def reports(self) -> Path:
        return self.root / "reports"

    def tree(self, kind: str) -> Path:
        """``clean`` or ``smoke``: the tree of the kept or of the removed points."""
        return self.root / kind

    def report(self, ref: ScanRef) -> Path:
        return self.reports / f"{ref.name}.report.json"

    def figure(self, ref: ScanRef) -> Path:
        return self.reports / f"{ref.name}.weibull.png"

    def screenshot(self, ref: ScanRef) -> Path:
        return self.reports / f"{ref.name}.png"


# A file of a scan's output set: its path and the function that writes it there (atomically).
Part = tuple[Path, Callable[[Path], object]]
TREES = ("clean", "smoke")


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

    @abstractmethod
    def tree_root(self, tree: Path) -> Path:
        """Where the cleaned session lies in an output tree (``clean/`` or ``smoke/``): the
        tree itself, or for a bag the bag in it."""

    @abstractmethod
    def scan_parts(self, ref: ScanRef, result, out: SessionOutput) -> dict[str, Part]:
        """What a worker writes for scan ``ref`` cleaned into ``result`` (a pipeline Result):
        kind -> (path, writer), each listed in the scan's report."""

    @abstractmethod
    def cleaned_paths(self, out: SessionOutput) -> list[Path]:
        """What :meth:`write_cleaned` writes."""

    @abstractmethod
    def write_cleaned(self, out: SessionOutput, failed: set[str], drop_failed: bool) -> None:
        """Complete the ``clean/`` and ``smoke/`` trees once the scans are cleaned, so each is a
        session of its own: the session's other files (poses, times), and the scans that
        ``failed`` passed through unchanged into ``clean/`` (left out with ``drop_failed``);
        for a bag, the bags themselves."""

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
