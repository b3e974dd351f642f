"""The JSON report of each kind of result, one builder per kind: :func:`scan_report` (a scan's
:class:`~smokeclean.pipeline.Result`), :func:`map_report` (a
:class:`~smokeclean.maps.clean.MapResult`) and :func:`carve_report` (a
:class:`~smokeclean.maps.carve.CarveResult`).

Every report holds the same core (:func:`_head`, :func:`_outcome`): its schema (name and version,
:mod:`smokeclean.outputs.schema`), smokeclean's version, the input, its
points and fields, what each stage removed, the totals, the aerosol scores when the cloud
carries ground truth (a ``label`` field), the notes and the warnings. :func:`write_set
<smokeclean.outputs.files.write_set>` adds the files written with it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from smokeclean import __version__
from smokeclean.analysis.metrics import label_scores
from smokeclean.outputs.schema import CARVE_REPORT, MAP_REPORT, SCAN_REPORT, schema_tag
from smokeclean.pipeline import Result, StageReport
from smokeclean.stages import CARVE, Partition
from smokeclean.tables import json_safe


def scan_report(result: Result, input_path: str | Path | None = None,
                made_from: dict | None = None, extra: dict | None = None) -> dict:
    """A scan's report: the core, the preset and resolved config, r_min and r_max, the
    intensity threshold (I_th, its Weibull and branch) and every stage's counts and details;
    ``made_from`` says what the set was made from (for resuming), ``extra`` adds entries (a
    batch run's)."""
    stage = result.threshold_stage()
    details = stage.details if stage is not None else None
    fit = getattr(details, "fit", None)
    return json_safe({
        **_head(SCAN_REPORT, result, input_path),
        "intensity_field": result.intensity_field,
        **_config(result.config),
        "r_min_m": result.r_min_m,
        "r_max_m": result.r_max_m,
        "weibull": None if fit is None else {"alpha_scale": fit.scale, "gamma_shape": fit.shape,
                                             "mu_location": fit.location, "n": fit.n},
        "I_th": getattr(details, "threshold", None),
        "intensity_branch": getattr(details, "branch", None),
        "stages": [_stage_entry(s) for s in result.stages],
        **_outcome(result, result.notes, result.warnings,
                   no_return_points=result.no_return_points),
        "made_from": made_from or {},
        **(extra or {}),
    })


def map_report(result, input_path: str | Path | None, trajectory: dict | None) -> dict:
    """A map run's report: the core, the preset and resolved config (fitted values included),
    the trajectory, the fitted parameters, the tiling, the point-to-origin ranges and every
    stage's counts over the whole map."""
    return json_safe({
        **_head(MAP_REPORT, result, input_path),
        "intensity_field": result.intensity_field,
        **_config(result.config),
        "trajectory": trajectory,
        "fitted": result.fitted,
        "fit_seen": result.fit_seen,
        "tiles": result.tiles,
        "halo_m": result.halo_m,
        "origin_ranges": result.origin_ranges,
        "stages": result.stages,
        **_outcome(result, result.notes, result.warnings),
    })


def carve_report(result, session: str | Path | None) -> dict:
    """A carved session map's report: the core (the input is the session), the scans, the
    carving options, the carve stage's counts and how many points any scan passed through."""
    removed = int(result.smoke_mask.sum())
    return json_safe({
        **_head(CARVE_REPORT, result, session),
        "scans": result.scans,
        "config": {"carve": dataclasses.asdict(result.settings)},
        "stages": [{"name": "carve", "code": CARVE, "points_in": len(result.cloud),
                    "removed": removed, "milliseconds": round(result.milliseconds, 3)}],
        "seen_through": {"points_with_free_observations": int((result.free > 0).sum()),
                         "points_never_seen_through": int((result.free == 0).sum())},
        **_outcome(result, [], result.warnings),
    })


def _head(schema: str, result: Partition, input_path: str | Path | None) -> dict:
    cloud = result.cloud
    return {
        "schema": schema_tag(schema),
        "smokeclean_version": __version__,
        "input": str(input_path) if input_path is not None else None,
        "points": len(cloud),
        "fields": {name: str(values.dtype) + ("" if values.ndim == 1 else f"x{values.shape[1]}")
                   for name, values in cloud.fields.items()},
    }


def _config(config) -> dict:
    return {"preset": config.base, "preset_modified": config.modified(),
            "config": config.to_dict()}


def _outcome(result: Partition, notes: list[str], warnings: list[str], **totals) -> dict:
    """What was removed, by which stage, the totals (``totals`` adds to them), the scores, the
    notes and the warnings."""
    cloud = result.cloud
    removed_mask = result.smoke_mask
    removed = int(removed_mask.sum())
    scores = label_scores(cloud.column("label"), removed_mask) if cloud.has("label") else None
    return {
        "removed_by": {k: v for k, v in result.removed_by().items() if v},
        "totals": {"points": len(cloud), "kept": len(cloud) - removed, "removed": removed,
                   "removed_share": removed / len(cloud) if len(cloud) else 0.0,
                   **totals, "milliseconds": round(result.milliseconds, 3)},
        "scores": scores,
        "notes": list(notes),
        "warnings": list(warnings),
    }


def _stage_entry(report: StageReport) -> dict:
    details = report.details
    if dataclasses.is_dataclass(details):
        details = dataclasses.asdict(details)
    entry = {"name": report.name, "code": report.code, "band": report.band,
             "points_in": report.points_in, "removed": report.removed,
             "milliseconds": round(report.milliseconds, 3)}
    if details:
        entry["details"] = details
    if report.notes:
        entry["notes"] = list(report.notes)
    if report.skipped:
        entry["skipped"] = report.skipped
    return entry
