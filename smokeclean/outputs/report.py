"""The JSON report of one run: input, preset and resolved config, each stage's counts, times and
details, the Weibull fit, totals, notes and warnings, and the files written with it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from smokeclean import __version__
from smokeclean.outputs.tables import json_safe
from smokeclean.pipeline import Result, StageReport, intensity_field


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


def report_dict(result: Result, input_path: str | Path | None = None,
                outputs: dict | None = None, made_from: dict | None = None,
                extra: dict | None = None) -> dict:
    """The report as a JSON-safe mapping; ``outputs`` describes the files written with it,
    ``made_from`` what they were made from, ``extra`` adds entries (a batch run's)."""
    cloud = result.cloud
    removed = int(result.smoke_mask.sum())
    stage = result.threshold_stage()
    details = stage.details if stage is not None else None
    fit = getattr(details, "fit", None)
    return json_safe({
        "smokeclean_version": __version__,
        "input": str(input_path) if input_path is not None else None,
        "points": len(cloud),
        "fields": {name: str(values.dtype) + ("" if values.ndim == 1 else f"x{values.shape[1]}")
                   for name, values in cloud.fields.items()},
        "intensity_field": result.intensity_field,
        "preset": result.preset,
        "preset_modified": result.config.modified(),
        "config": result.config.to_dict(),
        "r_min_m": result.r_min_m,
        "r_max_m": result.r_max_m,
        "weibull": None if fit is None else {"alpha_scale": fit.scale, "gamma_shape": fit.shape,
                                             "mu_location": fit.location, "n": fit.n},
        "I_th": getattr(details, "threshold", None),
        "intensity_branch": getattr(details, "branch", None),
        "stages": [_stage_entry(s) for s in result.stages],
        "removed_by": {k: v for k, v in result.removed_by().items() if v},
        "totals": {"points": len(cloud), "kept": len(cloud) - removed, "removed": removed,
                   "removed_fraction": removed / len(cloud) if len(cloud) else 0.0,
                   "no_return_points": result.no_return_points,
                   "milliseconds": round(result.milliseconds, 3)},
        "notes": result.notes,
        "warnings": result.warnings,
        "outputs": outputs or {},
        "made_from": made_from or {},
        **(extra or {}),
    })





def map_report_dict(result, input_path: str | Path | None, trajectory: dict | None) -> dict:
    """The report of a map run (:class:`smokeclean.maps.clean.MapResult`): as a scan's, plus
    the tiling, the fitted parameters, the trajectory and the point-to-origin ranges."""
    cloud = result.cloud
    removed = int(result.smoke_mask.sum())
    return {
        "smokeclean_version": __version__,
        "input": str(input_path) if input_path is not None else None,
        "points": len(cloud),
        "fields": {name: str(values.dtype) + ("" if values.ndim == 1 else f"x{values.shape[1]}")
                   for name, values in cloud.fields.items()},
        "intensity_field": intensity_field(cloud, result.config),
        "preset": result.config.base,
        "preset_modified": result.config.modified(),
        "config": result.config.to_dict(),
        "trajectory": trajectory,
        "fitted": result.fitted,
        "tiles": result.tiles,
        "halo_m": result.halo_m,
        "origin_ranges": result.origin_ranges,
        "stages": result.stages,
        "removed_by": {k: v for k, v in result.removed_by().items() if v},
        "totals": {"points": len(cloud), "kept": len(cloud) - removed, "removed": removed,
                   "removed_fraction": removed / len(cloud) if len(cloud) else 0.0,
                   "milliseconds": round(result.milliseconds, 3)},
        "scores": _scores(cloud, result.smoke_mask),
        "notes": result.notes,
        "warnings": result.warnings,
    }


def _scores(cloud, removed) -> dict | None:
    """Aerosol P/R/F1 and what was kept, when the cloud carries ground truth (``label``)."""
    if not cloud.has("label"):
        return None
    from dataclasses import asdict

    from smokeclean.analysis.metrics import count

    counts = count(cloud.column("label"), removed)
    return {**asdict(counts), **counts.metrics()}
