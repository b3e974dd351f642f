"""Sessions of scan files: a folder with ``scans/`` (and ``poses.txt``, ``times.txt``), a flat
folder of scans, loose scan files, and the KITTI odometry layout (``velodyne/*.bin`` with
``times.txt``)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, SmokecleanError
from smokeclean.sessions.source import TREES, Part, Place, ScanRef, ScanSource, SessionOutput
from smokeclean.trajectories import Trajectory


@dataclass(frozen=True, eq=False)
class FolderSource(ScanSource):
    """Scan files in name order; ``scans_dir`` holds them (None for loose files), ``poses`` and
    ``times`` are the files the trajectory and times came from."""

    scans_dir: Path | None = None
    poses: Path | None = None
    times: Path | None = None
    extra: tuple[Path, ...] = ()  # other files of the session, copied into the trees as they are

    layout = "folder"

    def inputs(self) -> list[Place]:
        places = [] if self.scans_dir is None else [("the session folder", self.root),
                                                     ("the scans folder", self.scans_dir)]
        places += [(role, path) for role, path in (("the poses file", self.poses),
                                                    ("the times file", self.times)) if path]
        places += [("the session's file", path) for path in self.extra]
        return places + [("the scan", ref.path) for ref in self.scans]

    def identity(self, ref: ScanRef) -> dict:
        try:
            stat = ref.path.stat()
        except OSError:  # gone or a broken link: reading it fails with its own error
            return {"file": ref.path.name, "bytes": None, "mtime_ns": None}
        return {"file": ref.path.name, "bytes": stat.st_size, "mtime_ns": stat.st_mtime_ns}

    def read(self, refs: Sequence[ScanRef]
             ) -> Iterator[tuple[ScanRef, Cloud | SmokecleanError, str | None]]:
        from smokeclean.io import load
        from smokeclean.io.content import sha256_file

        for ref in refs:
            try:
                yield ref, load(ref.path), sha256_file(ref.path)
            except SmokecleanError as error:
                yield ref, error, None
            except OSError as error:  # the file went away after it was read
                yield ref, InputError(f"{ref.path}: cannot be read ({error.strerror})"), None

    def sha256s(self, refs: Sequence[ScanRef]) -> dict[str, str]:
        from smokeclean.io.content import sha256_file

        hashes = {}
        for ref in refs:
            try:
                hashes[ref.name] = sha256_file(ref.path)
            except OSError:
                continue
        return hashes

    def scan_poses(self) -> Trajectory | None:
        return self.trajectory  # one pose per scan, checked when the session was found

    def tree_root(self, tree: Path) -> Path:
        return tree

    def _relative(self, ref: ScanRef) -> Path:
        """The scan's path in a tree: as in the session folder (loose files: its name)."""
        return ref.path.relative_to(self.root) if self.scans_dir is not None else \
            Path(ref.path.name)

    def scan_parts(self, ref: ScanRef, result, out: SessionOutput) -> dict[str, Part]:
        """The kept and removed points in the trees, under the scan's own name and format."""
        from smokeclean.io import save

        return {kind: (out.tree(kind) / self._relative(ref),
                       lambda path, cloud=cloud: save(cloud, path))
                for kind, cloud in (("clean", result.clean), ("smoke", result.smoke))}

    def _files(self) -> list[tuple[str, Path]]:
        """(name in the trees, file) of the session's other files."""
        named = [("poses.txt", self.poses), ("times.txt", self.times)]
        return [(name, path) for name, path in named if path] + \
            [(path.name, path) for path in self.extra]

    def cleaned_paths(self, out: SessionOutput) -> list[Path]:
        return [out.tree(kind) / name for kind in TREES for name, _ in self._files()]

    def write_cleaned(self, out: SessionOutput, failed: set[str], drop_failed: bool) -> None:
        """Each tree holds its scans and, for them, the lines of the poses and times files as
        they were (other files as they are); a scan that failed is copied into ``clean/`` as
        it is, and left out of ``smoke/``. Scan files of a tree that are no scan of the session
        are removed."""
        kept = {"clean": [i for i, ref in enumerate(self.scans)
                          if ref.name not in failed or not drop_failed],
                "smoke": [i for i, ref in enumerate(self.scans) if ref.name not in failed]}
        for kind in TREES:
            tree = out.tree(kind)
            if kind == "clean" and not drop_failed:
                for ref in self.scans:
                    if ref.name in failed and ref.path.is_file():
                        _copy(ref.path, tree / self._relative(ref))
            folders = {(tree / self._relative(ref)).parent for ref in self.scans}
            wanted = {tree / self._relative(self.scans[i]) for i in kept[kind]}
            for folder in folders:
                for path in cloud_files(folder) if folder.is_dir() else []:
                    if path not in wanted:
                        path.unlink()
            for name, path in self._files():
                _write_lines(path, tree / name, kept[kind], self.trajectory)


@dataclass(frozen=True, eq=False)
class KittiSource(FolderSource):
    """The KITTI odometry layout: ``velodyne/*.bin`` and ``times.txt`` (``calib.txt`` beside
    them); the poses come with ``--poses`` (``poses/00.txt``)."""

    layout = "kitti"


def _copy(src: Path, dst: Path) -> None:
    """``src`` copied to ``dst`` (atomically) unless ``dst`` holds the same bytes."""
    import shutil

    from smokeclean.io.atomic import atomic_path
    from smokeclean.io.content import sha256_file

    if dst.is_file() and dst.stat().st_size == src.stat().st_size and \
            sha256_file(dst) == sha256_file(src):
        return
    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)


def _write_lines(src: Path, dst: Path, keep: list[int], trajectory: Trajectory | None) -> None:
    """``dst``: the records ``keep`` of ``src`` (a poses or times text), each line as it was; a
    poses file that is not text (LIO-SAM .pcd, KISS-ICP .npy) as KITTI or TUM text."""
    from smokeclean.outputs.session_summary import write_if_changed
    from smokeclean.trajectories import READERS
    from smokeclean.trajectories.text import format_kitti, format_tum, select_lines

    if src.suffix.lower() not in READERS:
        write_if_changed(dst, select_lines(src.read_text(), keep))
        return
    poses = Trajectory(trajectory.poses[keep], None if trajectory.times_s is None else
                       trajectory.times_s[keep])
    write_if_changed(dst, format_kitti(poses) if poses.times_s is None else format_tum(poses))


def cloud_files(folder: Path) -> list[Path]:
    """The point-cloud files directly in ``folder`` (by extension), in name order; a broken
    symbolic link among them is kept, so reading it fails with its own error."""
    from smokeclean.io import EXTENSIONS

    return sorted(p for p in folder.iterdir() if p.suffix.lower() in EXTENSIONS and
                  (p.is_file() or (p.is_symlink() and not p.exists())))


def expand_inputs(paths) -> list[Path]:
    """Files as given; a folder means every cloud file in it, in name order."""
    from smokeclean.io import EXTENSIONS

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


def _refs(files: list[Path], times) -> list[ScanRef]:
    """A ref per file, named by its stem; two files of one stem are an error."""
    seen: dict[str, Path] = {}
    for path in files:
        if path.stem in seen:
            raise InputError(f"{seen[path.stem]} and {path} share the name {path.stem!r}; their "
                             "outputs would collide: rename one")
        seen[path.stem] = path
    return [ScanRef(i, path.stem, None if times is None else float(times[i]), path)
            for i, path in enumerate(files)]


def _scan_times(count: int, times_path: Path | None, trajectory: Trajectory | None,
                rate_hz: float | None, where: str):
    """Scan times: times.txt, else the poses' own times, else index / rate; None if unknown."""
    import numpy as np

    from smokeclean.trajectories import read_times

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


def folder_session(folder: Path, poses: Path | None, rate_hz: float | None) -> FolderSource:
    """The session of a folder: ``scans/``, ``velodyne/`` (KITTI) or the folder's own scans."""
    from smokeclean.trajectories import read_trajectory

    kind = FolderSource
    if (folder / "scans").is_dir():
        scans_dir = folder / "scans"
    elif (folder / "velodyne").is_dir():
        scans_dir, kind = folder / "velodyne", KittiSource
    else:
        scans_dir = folder
    files = expand_inputs([scans_dir])
    poses = poses or _optional(folder / "poses.txt")
    times_path = _optional(folder / "times.txt")
    trajectory = read_trajectory(poses) if poses is not None else None
    if trajectory is not None and len(trajectory) != len(files):
        raise InputError(f"{poses}: {len(trajectory)} poses for {len(files)} scans in {folder}")
    times = _scan_times(len(files), times_path, trajectory, rate_hz, str(folder))
    if trajectory is not None and trajectory.times_s is None:
        if times is None:
            raise InputError(f"{poses} holds poses without times; add times.txt beside the "
                             "scans or pass --rate HZ")
        trajectory = trajectory.with_times(times)
    notes = () if times is not None else (
        "no scan times (no times.txt, TUM poses or --rate): r_min is chosen per scan",)
    extra = (folder / "calib.txt",) if kind is KittiSource and (folder / "calib.txt").is_file() \
        else ()
    return kind(folder.name, folder, _refs(files, times), trajectory, notes, scans_dir, poses,
                times_path, extra)


def loose_session(files: list[Path]) -> FolderSource:
    """Scan files given one by one: one session without poses."""
    return FolderSource("scans" if len(files) > 1 else files[0].stem, files[0].parent,
                        _refs(files, None))
