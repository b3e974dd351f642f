"""One decision per session: what the aerosol stage would otherwise re-guess on every scan (the
intensity scale, i.e. whether to compare I r^2; the gate's calibration where :data:`FIXED`
names it) fitted once from a sample of the session's scans and fixed for all of them.

The fit is the stage's own :class:`~smokeclean.stages.base.StageFit`, the one a map uses: each
sampled scan gives a part (``gather``), one ``combine`` over the pooled parts returns the option
values, and :data:`FIXED` says which of them a session fixes. A session whose sensor drives into
smoke keeps the scale and gate of its clear stretches, which a scan inside the smoke, whose
returns are mostly smoke, cannot tell.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.config import Config
from smokeclean.errors import SmokecleanError

# What a session fixes, per fitting stage (the other fitted values stay per scan): the intensity
# scale. Fixing the gate too (threshold, sparse_threshold) lost F1 on the tuning sessions
# (docs/sessions.md, "One decision per session").
FIXED = {"aerosol": ("range_compensation",)}


def sample_indices(scans: int, sample_scans: int) -> list[int]:
    """At most ``sample_scans`` of ``scans`` scans, spread evenly, the first and last included."""
    if scans <= 0:
        return []
    return sorted({int(i) for i in np.round(np.linspace(0, scans - 1, min(scans,
                                                                           sample_scans)))})


def fit_clouds(clouds: Iterable[Cloud], config: Config) -> dict[str, dict]:
    """Stage name -> the option values of :data:`FIXED` fitted over ``clouds`` (a scan that
    cannot be cleaned, or has no intensity, gives no part); {} when nothing was fitted."""
    from smokeclean.pipeline import prepare
    from smokeclean.stages import BY_NAME

    stride = config.session.sample_stride
    parts: dict[str, list] = {name: [] for name in FIXED if getattr(config, name).enabled}
    for cloud in clouds:
        try:
            prepared = prepare(cloud, config)
        except SmokecleanError:
            continue
        if prepared.scan.intensity is None:
            continue
        for stage in prepared.stages:
            if stage.name not in parts:
                continue
            section = getattr(config, stage.name)
            index = np.flatnonzero(prepared.split.bands[prepared.band(stage)])
            bound_m = getattr(section, "max_distance_m", None)
            parts[stage.name].append(stage.fit.gather(
                prepared.scan, index, np.arange(0, len(index), stride), section,
                np.inf if bound_m is None else bound_m))
    fitted = {}
    for name, got in parts.items():
        if got:
            values = BY_NAME[name].fit.combine(got, getattr(config, name))
            fitted[name] = {key: values[key] for key in FIXED[name] if key in values}
    return {name: values for name, values in fitted.items() if values}


def fixed_config(config: Config, fitted: dict[str, dict]) -> Config:
    """``config`` with the ``fitted`` option values fixed."""
    return dataclasses.replace(config, **{
        name: dataclasses.replace(getattr(config, name), **values)
        for name, values in fitted.items()})


def scale_of(fitted: dict[str, dict]) -> str | None:
    """The intensity scale the session's figures are on: ``I r^2`` or ``I`` (None: not
    fixed)."""
    compensation = fitted.get("aerosol", {}).get("range_compensation")
    return None if compensation is None else ("I r^2" if compensation == "on" else "I")


def session_decision(session, config: Config, ledger: Path, config_sha256: str
                     ) -> tuple[Config, dict | None]:
    """(the config every scan of ``session`` runs, what was decided) with
    ``session.decide_once``: :data:`FIXED` fitted over ``session.sample_scans`` scans spread
    over the session. ``ledger`` keeps the fit with what it was made from (the config's
    ``config_sha256`` and the sampled scans' identities), so a rerun reads no scan for it."""
    import json

    from smokeclean.io.atomic import atomic_path

    if not config.session.decide_once or not session.scans:
        return config, None
    refs = [session.scans[i] for i in sample_indices(len(session.scans),
                                                     config.session.sample_scans)]
    made_from = {"config_sha256": config_sha256,
                 "sampled": [session.identity(ref) for ref in refs]}
    try:
        kept = json.loads(ledger.read_text())
    except (OSError, ValueError):
        kept = None
    if isinstance(kept, dict) and kept.get("made_from") == made_from:
        fitted = kept["fitted"]
    else:
        fitted = fit_clouds((cloud for _, cloud, _ in session.read(refs)
                             if not isinstance(cloud, SmokecleanError)), config)
        ledger.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(ledger) as tmp:
            tmp.write_text(json.dumps({"made_from": made_from, "fitted": fitted}, indent=2)
                           + "\n")
    record = {"sampled_scans": [ref.name for ref in refs], "fixed": fitted,
              "scale": scale_of(fitted)}
    return fixed_config(config, fitted), record
