"""The job behind ``smokeclean filter`` and ``demo``: read one scan file, clean it, write its
outputs, and return a small summary (picklable, so it can come back from a worker process)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from smokeclean.analysis.metrics import Counts, count
from smokeclean.config import Config
from smokeclean.outputs.files import Pictures
from smokeclean.pipeline import Result


@dataclass(frozen=True)
class ScanJob:
    """Clean ``path`` with ``config`` into ``out_dir``, its clouds written as ``output_format``
    (None: the input's format). With ``label_field`` present in the cloud, the summary also
    scores the result against it (label 1 aerosol, 2 small object)."""

    path: Path
    out_dir: Path
    config: Config
    input_format: str | None = None
    output_format: str | None = None
    marked: bool = False
    pictures: Pictures = Pictures()
    label_field: str | None = "label"

    def __str__(self) -> str:
        return str(self.path)


@dataclass(frozen=True)
class ScanSummary:
    """What one scan's run found, without its clouds."""

    name: str
    points: int
    removed: int
    removed_by: dict[str, int]
    r_min_m: float | None
    r_max_m: float | None
    intensity_threshold: float | None
    intensity_branch: str | None
    milliseconds: float
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    outputs: dict[str, Path] = field(default_factory=dict)
    scores: Counts | None = None
    # Per stage: name, points_in (points it saw), removed and, when it did not run, skipped.
    stages: tuple[dict, ...] = ()


def summarise(result: Result, name: str, outputs: dict[str, Path],
              label_field: str | None = None) -> ScanSummary:
    """The summary of ``result``; scored against ``label_field`` when the cloud has it."""
    cloud = result.cloud
    stage = result.threshold_stage()
    details = stage.details if stage is not None else None
    scores = None
    if label_field and cloud.has(label_field):
        scores = count(cloud.column(label_field), result.smoke_mask, cloud.positions)
    return ScanSummary(name, len(cloud), int(result.smoke_mask.sum()),
                       {k: v for k, v in result.removed_by().items() if v}, result.r_min_m,
                       result.r_max_m, getattr(details, "threshold", None),
                       getattr(details, "branch", None), result.milliseconds,
                       tuple(result.notes), tuple(result.warnings), outputs, scores,
                       tuple({"name": s.name, "points_in": s.points_in, "removed": s.removed,
                              "skipped": s.skipped} for s in result.stages))


def clean_scan_file(job: ScanJob) -> ScanSummary:
    """Read, clean and write one scan; a bad file, or a cloud the output format cannot hold,
    raises a SmokecleanError (one line) before anything is written."""
    from smokeclean.io import guess_format, load
    from smokeclean.outputs.files import check_partition_writable, write_outputs
    from smokeclean.pipeline import run

    input_format = guess_format(job.path, job.input_format)
    cloud = load(job.path, format=input_format)
    ext = job.output_format or input_format
    check_partition_writable(cloud, job.path, job.out_dir, ext=ext, marked=job.marked)
    result = run(cloud, job.config)
    paths = write_outputs(result, job.path, job.out_dir, ext=ext, marked=job.marked,
                          pictures=job.pictures)
    return summarise(result, job.path.name, paths, job.label_field)
