"""The one point-cloud type: named per-point fields, nothing else.

``fields`` maps a name to an array whose first axis is the point index: shape (N,) for scalar
fields, (N, k) for fields with PCD ``COUNT`` k. ``x``, ``y`` and ``z`` are required and keep the
dtype they were read with, so a cloud written back is byte-identical field by field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from smokeclean.errors import InputError, MissingFieldError


@dataclass(frozen=True)
class Cloud:
    fields: dict[str, np.ndarray]
    # Organised clouds (PCD HEIGHT > 1) keep their grid shape until points are selected.
    width: int | None = None
    height: int | None = None
    # PCD VIEWPOINT (tx ty tz qw qx qy qz); written back unchanged.
    viewpoint: tuple[float, ...] | None = field(default=None)
    # The laspy.LasHeader of a cloud read from LAS/LAZ (point format, version, scales, offsets,
    # VLRs); the LAS writer starts from it. Never modified in place.
    las_header: object | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        for axis in "xyz":
            if axis not in self.fields:
                raise MissingFieldError(axis, list(self.fields), "a point cloud needs x, y and z")
        sizes = {name: len(values) for name, values in self.fields.items()}
        if len(set(sizes.values())) > 1:
            raise InputError(f"fields have different lengths: {sizes}")

    def __len__(self) -> int:
        return len(self.fields["x"])

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) float64 array of x, y, z."""
        return np.column_stack([self.fields[a].astype(np.float64, copy=False) for a in "xyz"])

    @property
    def field_names(self) -> list[str]:
        return list(self.fields)

    def has(self, name: str) -> bool:
        return name in self.fields

    def field(self, name: str, hint: str = "") -> np.ndarray:
        """The field ``name``, or a MissingFieldError that lists the available ones."""
        if name not in self.fields:
            raise MissingFieldError(name, self.field_names, hint)
        return self.fields[name]

    def column(self, name: str, hint: str = "") -> np.ndarray:
        """The first component of field ``name`` as an (N,) array (a MissingFieldError if absent).
        """
        values = np.asarray(self.field(name, hint))
        return values if values.ndim == 1 else values.reshape(len(values), -1)[:, 0]

    def select(self, mask: np.ndarray) -> Cloud:
        """The points where ``mask`` is True (a bool array of length N), every field kept."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (len(self),):
            raise ValueError(f"mask has shape {mask.shape}, expected ({len(self)},)")
        return Cloud({name: values[mask] for name, values in self.fields.items()},
                     viewpoint=self.viewpoint, las_header=self.las_header)

    def take(self, indices: np.ndarray) -> Cloud:
        """The points at ``indices`` (integer positions), in that order, every field kept."""
        return Cloud({name: values[indices] for name, values in self.fields.items()},
                     viewpoint=self.viewpoint)

    def with_field(self, name: str, values: np.ndarray) -> Cloud:
        """A copy with field ``name`` added or replaced."""
        return Cloud({**self.fields, name: np.asarray(values)}, self.width, self.height,
                     self.viewpoint, self.las_header)

    @classmethod
    def from_arrays(cls, positions: np.ndarray, **fields: np.ndarray) -> Cloud:
        """Build a cloud from an (N, 3) array and named per-point arrays."""
        positions = np.asarray(positions)
        xyz = {a: np.ascontiguousarray(positions[:, i]) for i, a in enumerate("xyz")}
        return cls({**xyz, **{k: np.asarray(v) for k, v in fields.items()}})
