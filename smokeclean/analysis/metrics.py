"""Quality metrics on labelled clouds: aerosol precision / recall / F1 and what is kept.

Pure numpy: :func:`count` takes per-point labels, the removed mask and the positions, and
returns :class:`Counts`; scoring methods over many files is :mod:`.evaluation`.

Definitions (positive = aerosol; predicted positive = removed by the method):

* ``precision = TP / (TP + FP)``, ``recall = TP / (TP + FN)``,
  ``F1 = 2 TP / (2 TP + FP + FN)``.
* environment = points whose label is neither an aerosol label nor an object label;
  ``env_kept = kept environment / environment``, ``env_kept_near`` the same for environment points
  closer than ``near_m`` (5 m) to the sensor (the origin of the cloud).
* ``objects_kept = kept object points / object points``.

Zero divisions are defined, not warned about: precision is undefined (NaN) when nothing is
removed, recall when the file holds no aerosol, a kept fraction when its class is empty. F1 is
1.0 when there is no aerosol and nothing is removed (nothing to find, nothing wrong), and
otherwise follows the formula (0.0 when TP = 0).

Pooled scores sum the counts over files and divide once (micro average), so a file with many
aerosol points weighs more than a file with a few; they are not the mean of the per-file ratios.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields

import numpy as np

NEAR_M = 5.0

COUNT_FIELDS = ("points", "aerosol", "tp", "fp", "fn", "environment", "environment_kept",
                "environment_near", "environment_near_kept", "objects", "objects_kept")
METRIC_FIELDS = ("precision", "recall", "f1", "env_kept", "env_kept_near", "objects_kept_frac")

# How reports and tables name each count and metric: a count of points ends in ``_points``, a
# share of a class (0 to 1) in ``_share``; precision, recall and F1 keep their names.
RECORD_NAMES = {"points": "points", "aerosol": "aerosol_points", "tp": "tp_points",
                "fp": "fp_points", "fn": "fn_points", "environment": "environment_points",
                "environment_kept": "environment_kept_points",
                "environment_near": "environment_near_points",
                "environment_near_kept": "environment_near_kept_points",
                "objects": "objects_points", "objects_kept": "objects_kept_points",
                "precision": "precision", "recall": "recall", "f1": "f1",
                "env_kept": "environment_kept_share",
                "env_kept_near": "environment_near_kept_share",
                "objects_kept_frac": "objects_kept_share"}


def _ratio(num: int, den: int) -> float:
    return num / den if den else math.nan


@dataclass(frozen=True)
class Counts:
    """Point counts of one method on one file (or summed over files)."""

    points: int = 0
    aerosol: int = 0
    tp: int = 0  # aerosol, removed
    fp: int = 0  # not aerosol, removed
    fn: int = 0  # aerosol, kept
    environment: int = 0
    environment_kept: int = 0
    environment_near: int = 0
    environment_near_kept: int = 0
    objects: int = 0
    objects_kept: int = 0

    def __add__(self, other: Counts) -> Counts:
        return Counts(*(getattr(self, f.name) + getattr(other, f.name) for f in fields(self)))

    @property
    def precision(self) -> float:
        return _ratio(self.tp, self.tp + self.fp)

    @property
    def recall(self) -> float:
        return _ratio(self.tp, self.tp + self.fn)

    @property
    def f1(self) -> float:
        den = 2 * self.tp + self.fp + self.fn
        return 2 * self.tp / den if den else 1.0

    @property
    def env_kept(self) -> float:
        return _ratio(self.environment_kept, self.environment)

    @property
    def env_kept_near(self) -> float:
        return _ratio(self.environment_near_kept, self.environment_near)

    @property
    def objects_kept_frac(self) -> float:
        return _ratio(self.objects_kept, self.objects)

    def metrics(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in METRIC_FIELDS}

    def record(self) -> dict:
        """Every count and metric under the name reports and tables give it
        (:data:`RECORD_NAMES`: counts ``*_points``, shares ``*_share``)."""
        return {RECORD_NAMES[name]: getattr(self, name) for name in (*COUNT_FIELDS,
                                                                     *METRIC_FIELDS)}


def pooled(counts: Iterable[Counts]) -> Counts:
    """Sum of counts (micro average); see the module docstring."""
    total = Counts()
    for item in counts:
        total = total + item
    return total


def count(labels: np.ndarray, removed: np.ndarray, positions: np.ndarray | None = None, *,
          aerosol_labels: Sequence[int] = (1,), object_labels: Sequence[int] = (2,),
          near_m: float = NEAR_M) -> Counts:
    """Counts of one prediction against per-point labels.

    Parameters
    ----------
    labels : (N,) integer labels.
    removed : (N,) bool, True where the method removed the point.
    positions : (N, 3) metres in the sensor frame; needed for the near-field counts (without it
        they stay 0 and ``env_kept_near`` is NaN).
    aerosol_labels, object_labels : label values of the two classes; every other value is
        environment.
    near_m : radius of the near field around the sensor (origin), metres; points with
        ``|p| < near_m`` count as near.
    """
    labels = np.asarray(labels)
    labels = labels[:, 0] if labels.ndim > 1 else labels  # a (N, 1) field: its column
    removed = np.asarray(removed, dtype=bool)
    if removed.shape != labels.shape:
        raise ValueError(f"removed has shape {removed.shape}, labels {labels.shape}")
    aerosol = np.isin(labels, np.asarray(aerosol_labels))
    objects = np.isin(labels, np.asarray(object_labels)) & ~aerosol
    env = ~aerosol & ~objects
    kept = ~removed
    if positions is not None:
        positions = np.asarray(positions, dtype=np.float64)
        near = np.einsum("ij,ij->i", positions, positions) < near_m * near_m
    else:
        near = np.zeros(len(labels), dtype=bool)
    env_near = env & near
    return Counts(
        points=int(len(labels)),
        aerosol=int(aerosol.sum()),
        tp=int((aerosol & removed).sum()),
        fp=int((~aerosol & removed).sum()),
        fn=int((aerosol & kept).sum()),
        environment=int(env.sum()),
        environment_kept=int((env & kept).sum()),
        environment_near=int(env_near.sum()),
        environment_near_kept=int((env_near & kept).sum()),
        objects=int(objects.sum()),
        objects_kept=int((objects & kept).sum()),
    )


def label_scores(labels: np.ndarray, removed: np.ndarray) -> dict:
    """The counts and metrics of one prediction (default labels, no near field) as one flat
    mapping: what a report holds for a cloud that carries ground truth."""
    return count(labels, removed).record()
