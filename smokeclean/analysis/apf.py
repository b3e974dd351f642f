"""Artificial potential field (APF): the repulsive force a scan puts on the robot at its origin.

The paper (Sec. IV-C, Figs. 6-7) feeds raw and cleaned scans to the reactive APF planner of
Lindqvist et al. (2021) and compares the forces: smoke makes them noisier and can hide real
obstacles. This module computes that force per scan, pure numpy.

For the points ``p`` of a scan (sensor frame, sensor at the origin) with ``min_range_m <= |p| <
radius_m`` (the influence radius ``r_F``), the default ``inverse`` form is

.. math::  F_{rep} = \\sum_{|p| < r_F} k \\left(\\frac{1}{|p|} - \\frac{1}{r_F}\\right)^2
           \\left(-\\frac{p}{|p|}\\right)

so each point pushes the robot straight away from itself, with a magnitude that is 0 at ``r_F``
and grows without bound as the point comes closer. Two other forms are available:

* ``khatib``: the negative gradient of Khatib's (1986) potential
  ``U = k/2 (1/|p| - 1/r_F)^2``, magnitude ``k (1/|p| - 1/r_F) / |p|^2``;
* ``linear``: magnitude ``k (1 - |p|/r_F)^2``, bounded by ``k`` (no singularity).

Forces are sums over points, so they grow with point density (a 128-beam sensor pushes harder
than a 16-beam one at the same geometry). Compare raw against cleaned on the same sensor; the
absolute scale (gain ``k``) is arbitrary.

Points at exactly (0, 0, 0) (no-return placeholders) and non-finite points never contribute.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from smokeclean.errors import ConfigError, InputError

FORMS = ("inverse", "khatib", "linear")
RADIUS_M = 2.5
GAIN = 1.0
MIN_RANGE_M = 0.0


def check_params(radius_m: float, gain: float, form: str, min_range_m: float) -> None:
    if not (math.isfinite(radius_m) and radius_m > 0):
        raise ConfigError(f"APF radius must be > 0 m, got {radius_m}")
    if not (math.isfinite(gain) and gain > 0):
        raise ConfigError(f"APF gain must be > 0, got {gain}")
    if form not in FORMS:
        raise ConfigError(f"unknown APF form '{form}'; choose one of {', '.join(FORMS)}")
    if not (math.isfinite(min_range_m) and 0 <= min_range_m < radius_m):
        raise ConfigError(f"APF min range must be within [0, radius), got {min_range_m}")


def repulsive_force(positions: np.ndarray, *, radius_m: float = RADIUS_M, gain: float = GAIN,
                    form: str = "inverse", min_range_m: float = MIN_RANGE_M) -> np.ndarray:
    """The repulsive force vector (3,) of ``positions`` (N, 3, metres, sensor frame).

    See the module docstring for the forms. An empty input, or no point inside the radius, gives
    the zero vector.

    >>> repulsive_force(np.array([[1.0, 0.0, 0.0]]), radius_m=2.0)
    array([-0.25,  0.  ,  0.  ])
    """
    check_params(radius_m, gain, form, min_range_m)
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    d = np.sqrt(np.einsum("ij,ij->i", p, p))
    inside = np.isfinite(d) & (d > 0) & (d >= min_range_m) & (d < radius_m)
    if not inside.any():
        return np.zeros(3)
    p, d = p[inside], d[inside]
    if form == "inverse":
        magnitude = gain * (1.0 / d - 1.0 / radius_m) ** 2
    elif form == "khatib":
        magnitude = gain * (1.0 / d - 1.0 / radius_m) / (d * d)
    else:
        magnitude = gain * (1.0 - d / radius_m) ** 2
    return -(magnitude / d) @ p


def points_within(positions: np.ndarray, radius_m: float, min_range_m: float = 0.0) -> int:
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    d = np.sqrt(np.einsum("ij,ij->i", p, p))
    return int((np.isfinite(d) & (d > 0) & (d >= min_range_m) & (d < radius_m)).sum())


def component_stats(forces: np.ndarray) -> dict[str, dict[str, float]]:
    """Mean and (population) variance of each force component over scans: {"x": {...}, ...}."""
    forces = np.asarray(forces, dtype=np.float64).reshape(-1, 3)
    out = {}
    for i, axis in enumerate("xyz"):
        column = forces[:, i]
        out[axis] = {"mean": float(column.mean()) if len(column) else math.nan,
                     "var": float(column.var()) if len(column) else math.nan}
    out["norm"] = {"mean": float(np.linalg.norm(forces, axis=1).mean()) if len(forces)
                   else math.nan,
                   "var": float(np.linalg.norm(forces, axis=1).var()) if len(forces)
                   else math.nan}
    return out


def force_error(forces: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """RMSE of each component against ``reference`` over scans, and the mean norm of the error
    vector (metres-free, in force units)."""
    diff = np.asarray(forces, dtype=np.float64) - np.asarray(reference, dtype=np.float64)
    out = {f"rmse_{axis}": float(np.sqrt(np.mean(diff[:, i] ** 2))) for i, axis in enumerate("xyz")}
    out["mean_error_norm"] = float(np.linalg.norm(diff, axis=1).mean())
    return out


# ---- sequences --------------------------------------------------------------------------------

@dataclass
class ForceSeries:
    """Per-scan forces of one sequence, raw and cleaned (and environment-only when labelled)."""

    name: str
    scans: list[str]
    times: np.ndarray  # seconds, or the scan index when no times are known
    time_label: str
    raw: np.ndarray  # (S, 3)
    clean: np.ndarray  # (S, 3)
    reference: np.ndarray | None  # (S, 3): points whose label is not aerosol
    raw_points: list[int]
    clean_points: list[int]
    reference_points: list[int] | None
    frame: str = "sensor"

    def summary(self) -> dict:
        out = {"scans": len(self.scans),
               "raw": component_stats(self.raw), "clean": component_stats(self.clean),
               "points_within_radius": {"raw": float(np.mean(self.raw_points)),
                                        "clean": float(np.mean(self.clean_points))}}
        if self.reference is not None:
            out["reference"] = component_stats(self.reference)
            out["points_within_radius"]["reference"] = float(np.mean(self.reference_points))
            out["error_raw"] = force_error(self.raw, self.reference)
            out["error_clean"] = force_error(self.clean, self.reference)
        return out


@dataclass(frozen=True)
class ApfParams:
    """The force's form and constants (see the module docstring)."""

    radius_m: float = RADIUS_M
    gain: float = GAIN
    form: str = "inverse"
    min_range_m: float = MIN_RANGE_M

    def __post_init__(self) -> None:
        check_params(self.radius_m, self.gain, self.form, self.min_range_m)

    def as_dict(self) -> dict:
        return {"form": self.form, "radius_m": self.radius_m, "gain": self.gain,
                "min_range_m": self.min_range_m}


@dataclass(frozen=True)
class ScanForces:
    """One scan's forces (3,) and point counts within r_F: raw, cleaned and, when labelled,
    environment-only (``reference``)."""

    raw: np.ndarray
    clean: np.ndarray
    raw_points: int
    clean_points: int
    reference: np.ndarray | None = None
    reference_points: int | None = None


def scan_forces(cloud, config, params: ApfParams, *, label_field: str = "label",
                aerosol_labels: Sequence[int] = (1,), run: Callable | None = None) -> ScanForces:
    """Clean ``cloud`` with ``config`` and return its forces before and after."""
    if run is None:
        from smokeclean.pipeline import run
    kw = dict(radius_m=params.radius_m, gain=params.gain, form=params.form,
              min_range_m=params.min_range_m)
    positions = cloud.positions
    keep = ~run(cloud, config).smoke_mask if len(cloud) else np.zeros(0, dtype=bool)
    reference = reference_points = None
    if cloud.has(label_field):
        env = ~np.isin(cloud.column(label_field), np.asarray(aerosol_labels))
        reference = repulsive_force(positions[env], **kw)
        reference_points = points_within(positions[env], params.radius_m, params.min_range_m)
    return ScanForces(repulsive_force(positions, **kw), repulsive_force(positions[keep], **kw),
                      points_within(positions, params.radius_m, params.min_range_m),
                      points_within(positions[keep], params.radius_m, params.min_range_m),
                      reference, reference_points)


def force_series(name: str, scans: Sequence[tuple[str, ScanForces]], *,
                 times: np.ndarray | None = None,
                 rotations: np.ndarray | None = None) -> ForceSeries:
    """The series of (scan name, forces) in order; ``times`` (S,) seconds give the time axis and
    ``rotations`` (S, 3, 3, sensor to world) turn the forces into the world frame. The reference
    is kept only when every scan has one."""
    if not scans:
        raise InputError(f"{name}: no scans")
    names = [n for n, _ in scans]
    forces = [f for _, f in scans]
    count = len(names)
    for what, values in (("times", times), ("poses", rotations)):
        if values is not None and len(values) != count:
            raise InputError(f"{name}: {len(values)} {what} for {count} scans")
    labelled = all(f.reference is not None for f in forces)
    raw = np.array([f.raw for f in forces])
    clean = np.array([f.clean for f in forces])
    reference = np.array([f.reference for f in forces]) if labelled else None
    frame = "sensor"
    if rotations is not None:
        raw, clean = (np.einsum("sij,sj->si", rotations, a) for a in (raw, clean))
        if reference is not None:
            reference = np.einsum("sij,sj->si", rotations, reference)
        frame = "world"
    if times is None:
        t, label = np.arange(count, dtype=np.float64), "scan index"
    else:
        t, label = np.asarray(times, dtype=np.float64) - float(times[0]), "time (s)"
    return ForceSeries(name, names, t, label, raw, clean, reference,
                       [f.raw_points for f in forces], [f.clean_points for f in forces],
                       [f.reference_points for f in forces] if labelled else None, frame)
