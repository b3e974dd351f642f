"""Temporal evidence over a whole session, one scan after the other, with a sliding window.

Each scan comes with its pose, its time and its own cleaning (a pipeline result: the stage code
per point, and whether the aerosol stage compared I r^2). :func:`prepare` turns it into what
the window holds (its range image with its own verdicts, its world points, its dark mask);
:func:`judge` decides one scan from its window; :func:`clean_session` runs both over the
session, holding only the scans some window still needs.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.errors import InputError
from smokeclean.filters.intensity_gate import (
    photon_signal,
    range_compensated,
    reference_intensity,
)
from smokeclean.stages import BEYOND_R_MAX, KEPT, MOVING, TEMPORAL, Partition
from smokeclean.stages.temporal import TemporalConfig
from smokeclean.temporal.bodies import View, moving_bodies, removed_surfaces
from smokeclean.temporal.decide import decide
from smokeclean.temporal.evidence import Evidence, scan_evidence
from smokeclean.temporal.views import range_image, transform
from smokeclean.temporal.window import session_windows, sliding


@dataclass(frozen=True)
class Prepared:
    """A scan as the window holds it: its :class:`View` (range image with its own verdicts,
    world points, dark mask, time), its own stage codes, its ranges and the milliseconds
    preparing it took."""

    cloud: Cloud
    view: View
    stage: np.ndarray
    ranges_m: np.ndarray
    milliseconds: float = 0.0

    @property
    def removed_any(self) -> bool:
        """Whether the scan's own cleaning removed any point it judged (beyond r_max aside)."""
        return bool(((self.stage != KEPT) & (self.stage != BEYOND_R_MAX)).any())


@dataclass
class TemporalResult(Partition):
    """One scan after temporal evidence: ``stage`` per point (the scan's own codes, TEMPORAL
    where the window removed a point its cleaning kept, MOVING for moving bodies when asked to
    remove them), the evidence, the moving bodies' points, the views that judged it (indices
    into the session), whether the scan's own cleaning or a view's removed anything
    (``aerosol_seen``; when none did, the window removes nothing as aerosol) and the
    milliseconds it cost (preparing the scan for the window and judging it)."""

    cloud: Cloud
    stage: np.ndarray
    own: np.ndarray
    evidence: Evidence
    body: np.ndarray
    views: tuple[int, ...]
    milliseconds: float
    aerosol_seen: bool = True

    def changes(self) -> dict[str, int]:
        """Points kept that the scan's cleaning removed, points removed that it kept (aerosol
        by temporal evidence), and points of moving bodies."""
        own_removed = self.own != KEPT
        return {"kept": int((own_removed & (self.stage == KEPT)).sum()),
                "removed": int((self.stage == TEMPORAL).sum()),
                "moving": int(self.body.sum()),
                "moving_removed": int((self.stage == MOVING).sum())}


def _dark(cloud: Cloud, ranges_m: np.ndarray, result, cfg: TemporalConfig) -> np.ndarray:
    """I <= dark_ratio x the surfaces' intensity, read from the field the scan's cleaning read
    as intensity (``result.intensity_field``; else ``intensity``) on the aerosol stage's scale
    (I r^2 when it compared that; without an aerosol stage, when the intensity is a photon
    signal). A cloud without that field has no dark point."""
    field = getattr(result, "intensity_field", "intensity")
    if field is None or not cloud.has(field):
        return np.zeros(len(cloud), dtype=bool)
    values = cloud.column(field).astype(np.float64)
    report = result.report("aerosol") if hasattr(result, "report") else None
    details = getattr(report, "details", None)
    compensated = details.range_compensated if details is not None \
        else photon_signal(values, ranges_m)
    if compensated:
        values = range_compensated(values, ranges_m)
    return values <= cfg.dark_ratio * reference_intensity(values, ranges_m)


def prepare(cloud: Cloud, pose: np.ndarray, time_s: float, result,
            cfg: TemporalConfig) -> Prepared:
    """What the window holds of one scan; ``result`` is its own cleaning (a pipeline result,
    or anything with ``stage``)."""
    started = time.perf_counter()
    stage = np.asarray(result.stage, dtype=np.uint8)
    if len(stage) != len(cloud):
        raise InputError(f"a scan of {len(cloud)} points came with {len(stage)} stage codes")
    pose = np.asarray(pose, dtype=np.float64)
    positions = cloud.positions
    ranges = np.sqrt(np.einsum("ij,ij->i", positions, positions))
    ring = cloud.column("ring") if cloud.has("ring") else None
    image = range_image(positions, pose, ring, removed=stage != KEPT)
    world = np.column_stack(transform(positions, pose[:3, :3])) + pose[:3, 3]
    world = world.astype(np.float32)
    dark = _dark(cloud, ranges, result, cfg)
    return Prepared(cloud, View(image, world, ranges, dark, float(time_s)), stage, ranges,
                    (time.perf_counter() - started) * 1000)


def judge(scan: Prepared, views: dict[int, Prepared], cfg: TemporalConfig) -> TemporalResult:
    """The decision on one scan from the scans of its window (:mod:`smokeclean.temporal.decide`).
    A window in which neither the scan's own cleaning nor any view's removed a point saw no
    aerosol: the views' seeing through is then people, vehicles and pose noise, and nothing
    is removed as aerosol (a clean stretch stays as single-scan cleaning left it)."""
    started = time.perf_counter()
    world = scan.view.world
    evidence = scan_evidence(world, scan.ranges_m, [v.view.image for v in views.values()],
                             support_m=cfg.support_m, tight_m=cfg.tight_m,
                             through_m=cfg.through_m, max_range_m=cfg.max_range_m,
                             smooth_ratio=cfg.smooth_ratio)
    dark = scan.view.dark
    static = evidence.persistent(cfg.persist_views, cfg.persist_share, cfg.persist_kept)
    candidates = (evidence.through >= 1) & ~static
    # what a body may take in beyond it (not the shell round the sensor)
    doubtful = ~static & ((scan.stage != KEPT) | dark) & (scan.ranges_m >= cfg.shell_m)
    body, solid = moving_bodies(world, scan.ranges_m, candidates, dark, doubtful,
                                scan.view.image, scan.view.time_s,
                                [v.view for v in views.values()], link_m=cfg.body_link_m,
                                min_points=cfg.body_points, max_speed_mps=cfg.max_speed_mps,
                                support_m=cfg.support_m, through_m=cfg.through_m,
                                match_m=cfg.match_m, match_share=cfg.match_share,
                                surface_ratio=cfg.surface_ratio)
    aerosol_seen = scan.removed_any or any(v.removed_any for v in views.values())
    # no aerosol seen: no point is dark aerosol, so neither the transient rule nor the vote
    # removes one
    stage = decide(scan.stage, evidence, dark & aerosol_seen, body, cfg, solid,
                   scan.ranges_m)
    # what is still removed, within reach of the window, and lies on a surface of its own scan
    # is a person or an object in the smoke, not a volume: kept
    removed = (stage != KEPT) & (stage != BEYOND_R_MAX) & (stage != MOVING) & \
        (scan.ranges_m <= cfg.max_range_m)
    transient = evidence.transient(cfg.min_through, cfg.through_ratio)
    stage[removed_surfaces(world, scan.view.image, removed, scan.ranges_m, transient,
                           link_m=cfg.body_link_m, min_points=cfg.body_points,
                           surface_ratio=cfg.surface_ratio, shell_m=cfg.shell_m)] = KEPT
    return TemporalResult(scan.cloud, stage, scan.stage, evidence, body, tuple(views),
                          scan.milliseconds + (time.perf_counter() - started) * 1000,
                          aerosol_seen)


def clean_session(scans: Iterable[tuple[Cloud, object]], poses: np.ndarray, times_s: np.ndarray,
                  config: TemporalConfig | None = None, **options) -> Iterator[TemporalResult]:
    """Temporal evidence for every scan of a session, in order: ``scans`` yields (cloud, its own
    cleaning) one scan at a time, ``poses`` (S, 4, 4) sensor to world and ``times_s`` (S,)
    belong to them. ``options`` override fields of ``config`` (default: TemporalConfig())."""
    cfg = replace(config or TemporalConfig(), **options)
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or not np.isfinite(poses).all():
        raise InputError(f"a session needs finite poses of shape (S, 4, 4), got {poses.shape}")
    windows = session_windows(times_s, poses[:, :3, 3], window_s=cfg.window_s, views=cfg.views,
                              max_distance_m=cfg.max_distance_m)
    times_s = np.asarray(times_s, dtype=np.float64)

    def enter(i: int, item) -> Prepared:
        cloud, result = item
        return prepare(cloud, poses[i], times_s[i], result, cfg)

    for _, scan, views in sliding(scans, windows, enter):
        yield judge(scan, views, cfg)
