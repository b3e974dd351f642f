"""One decision per session: what the aerosol stage would otherwise re-guess on every scan (the
intensity scale, i.e. whether to compare I r^2; the gate's calibration where :data:`FIXED`
names it) fitted once from a sample of the session's scans and fixed for all of them.

The fit is the stage's own :class:`~smokeclean.stages.base.StageFit`, the one a map uses: each
sampled scan gives a part (``gather``), one ``combine`` over the pooled parts returns the option
values, and :data:`FIXED` says which of them a session fixes. A session whose sensor drives into
smoke keeps the scale of its clear stretches, which a scan inside the smoke, whose returns are
mostly smoke, cannot tell.

Each sampled scan's own gate (I_th from its part alone, on the session's scale) is kept too;
the stretches of sampled scans whose gate fell below :data:`COLLAPSED_SHARE` of the session's
median are said (:func:`collapsed_stretches`): there the sensor is inside the aerosol, the
surfaces' reference is smoke, and single-scan recall is low. With ``session.stretch_gate`` the
scans of such a stretch, from its first sampled scan to its last, run with the session's median
gate fixed (:func:`stretch_configs`): one explicit config per scan, chosen here.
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
# A sampled scan whose own gate is below this share of the session's median gate lies in a
# stretch where the gate collapsed.
COLLAPSED_SHARE = 0.5


def sample_indices(scans: int, sample_scans: int) -> list[int]:
    """At most ``sample_scans`` of ``scans`` scans, spread evenly, the first and last included."""
    if scans <= 0:
        return []
    return sorted({int(i) for i in np.round(np.linspace(0, scans - 1, min(scans,
                                                                           sample_scans)))})


def fit_session(clouds: Iterable[Cloud], config: Config
                ) -> tuple[dict[str, dict], list[float | None]]:
    """(stage name -> the option values of :data:`FIXED` fitted over ``clouds``, {} when
    nothing was fitted; each cloud's own aerosol gate I_th on the fitted scale). A scan that
    cannot be cleaned, or has no intensity, gives no part and no gate (None)."""
    return fit_parts((cloud_parts(cloud, config) for cloud in clouds), config)


def cloud_parts(cloud: Cloud, config: Config) -> dict[str, object]:
    """Stage name -> the part (``StageFit.gather``) one cloud gives each fitting stage of
    :data:`FIXED`; {} for a cloud that cannot be cleaned or has no intensity."""
    from smokeclean.pipeline import prepare

    stride = config.session.sample_stride
    try:
        prepared = prepare(cloud, config)
    except SmokecleanError:
        return {}
    if prepared.scan.intensity is None:
        return {}
    parts = {}
    for stage in prepared.stages:
        if stage.name not in FIXED or not getattr(config, stage.name).enabled:
            continue
        section = getattr(config, stage.name)
        index = np.flatnonzero(prepared.split.bands[prepared.band(stage)])
        bound_m = getattr(section, "max_distance_m", None)
        parts[stage.name] = stage.fit.gather(
            prepared.scan, index, np.arange(0, len(index), stride), section,
            np.inf if bound_m is None else bound_m)
    return parts


def fit_parts(per_cloud: Iterable[dict[str, object]], config: Config
              ) -> tuple[dict[str, dict], list[float | None]]:
    """:func:`fit_session` from each cloud's :func:`cloud_parts`, in the clouds' order."""
    from smokeclean.stages import BY_NAME

    parts: dict[str, list] = {name: [] for name in FIXED if getattr(config, name).enabled}
    owner: list[int] = []  # the cloud of each aerosol part
    count = 0  # clouds read
    for number, got in enumerate(per_cloud):
        count = number + 1
        for name, part in got.items():
            parts[name].append(part)
            if name == "aerosol":
                owner.append(number)
    fitted = {}
    for name, got in parts.items():
        if got:
            values = BY_NAME[name].fit.combine(got, getattr(config, name))
            fitted[name] = {key: values[key] for key in FIXED[name] if key in values}
    fitted = {name: values for name, values in fitted.items() if values}
    gates: list[float | None] = [None] * count
    if parts.get("aerosol"):
        section = fixed_config(config, fitted).aerosol
        for cloud, part in zip(owner, parts["aerosol"]):
            gates[cloud] = BY_NAME["aerosol"].fit.combine([part], section).get("threshold")
    return fitted, gates


def collapsed_stretches(names: list[str], gates: list[float | None]) -> list[dict]:
    """The runs of consecutive sampled scans whose own gate is below COLLAPSED_SHARE of the
    median gate (scans without a gate left out): {"first", "last" (scan names), "I_th" (their
    median gate), "session_I_th"}."""
    names, gates = zip(*[(n, g) for n, g in zip(names, gates) if g is not None]) \
        if any(g is not None for g in gates) else ((), ())
    if len(gates) < 3:
        return []
    median = float(np.median(gates))
    low = [g < COLLAPSED_SHARE * median for g in gates]
    stretches, start = [], None
    for i, is_low in enumerate([*low, False]):
        if is_low and start is None:
            start = i
        elif not is_low and start is not None:
            stretches.append({"first": names[start], "last": names[i - 1],
                              "I_th": float(np.median(gates[start:i])), "session_I_th": median})
            start = None
    return stretches


def stretch_names(names: list[str], stretch: dict) -> list[str]:
    """The scans of ``names`` (the session's, in order) from the stretch's first sampled scan
    to its last."""
    return names[names.index(stretch["first"]):names.index(stretch["last"]) + 1]


def gate_config(config: Config, threshold: float) -> Config:
    """``config`` with the aerosol gate fixed at ``threshold`` (the isolated test's gate
    ``sparse_ratio`` times it)."""
    return dataclasses.replace(config, aerosol=dataclasses.replace(
        config.aerosol, threshold=threshold,
        sparse_threshold=config.aerosol.sparse_ratio * threshold))


def stretch_configs(config: Config, names: list[str], collapsed: list[dict]
                    ) -> dict[str, tuple[Config, dict]]:
    """Scan name -> (its own config, what its report says of it: the stretch's ``first``,
    ``last``, ``I_th`` and ``session_I_th``) for the scans of the collapsed stretches: ``config``
    with the session's median gate (``session_I_th``); {} without ``session.stretch_gate``."""
    if not config.session.stretch_gate:
        return {}
    gated = {}
    for stretch in collapsed:
        said = {key: stretch[key] for key in ("first", "last", "I_th", "session_I_th")}
        gate = gate_config(config, stretch["session_I_th"])
        gated.update({name: (gate, said) for name in stretch_names(names, stretch)})
    return gated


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


def read_parts(source, config: Config, refs) -> list[tuple[str, dict[str, object]]]:
    """(name, :func:`cloud_parts`) of each of ``refs`` that ``source`` can read, in order."""
    return [(ref.name, cloud_parts(cloud, config)) for ref, cloud, _ in source.read(refs)
            if not isinstance(cloud, SmokecleanError)]


def session_decision(session, config: Config, ledger: Path, config_sha256: str,
                     executor=None, preload=lambda: None
                     ) -> tuple[Config, dict | None, dict[str, tuple[Config, dict]]]:
    """(the config every scan of ``session`` runs, what was decided, :func:`stretch_configs`
    for the scans of a collapsed stretch) with ``session.decide_once``: :data:`FIXED`
    fitted over ``session.sample_scans`` scans spread over the session, and the stretches
    where their own gates collapsed. ``ledger`` keeps the fit with what it was made from (the
    config's ``config_sha256`` and the sampled scans' identities), so a rerun reads no scan
    for it. With an ``executor`` the sampled scans are read and gathered there, one task each
    (``preload()`` first, so forked workers inherit its imports), and combined here in their
    order: the same decision as in one process."""
    import json

    from smokeclean.io.atomic import atomic_path

    if not config.session.decide_once or not session.scans:
        return config, None, {}
    refs = [session.scans[i] for i in sample_indices(len(session.scans),
                                                     config.session.sample_scans)]
    names = [ref.name for ref in refs]
    every_name = [ref.name for ref in session.scans]
    made_from = {"config_sha256": config_sha256,
                 "sampled": [session.identity(ref) for ref in refs]}
    try:
        kept = json.loads(ledger.read_text())
    except (OSError, ValueError):
        kept = None
    if isinstance(kept, dict) and kept.get("made_from") == made_from and "collapsed" in kept:
        fitted, gates, collapsed = kept["fitted"], kept["gates"], kept["collapsed"]
    else:
        if executor is None:
            read = read_parts(session, config, refs)
        else:
            preload()
            reader = session.for_workers()
            futures = [executor.submit(read_parts, reader, config, [ref]) for ref in refs]
            read = [item for future in futures for item in future.result()]
        fitted, own = fit_parts((parts for _, parts in read), config)
        gates = dict(zip((name for name, _ in read), own))
        collapsed = collapsed_stretches(names, [gates.get(name) for name in names])
        for stretch in collapsed:
            stretch["scans"] = len(stretch_names(every_name, stretch))
            stretch["applied"] = config.session.stretch_gate
        ledger.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(ledger) as tmp:
            tmp.write_text(json.dumps({"made_from": made_from, "fitted": fitted,
                                       "gates": gates, "collapsed": collapsed}, indent=2)
                           + "\n")
    record = {"sampled_scans": names, "fixed": fitted, "scale": scale_of(fitted),
              "gates": gates, "collapsed": collapsed}
    decided = fixed_config(config, fitted)
    return decided, record, stretch_configs(decided, every_name, collapsed)
