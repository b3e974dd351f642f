"""How config options are declared: default, one-line doc, unit, allowed range, paper equation.

Every option of every section is declared once with :func:`option`; :class:`Section` validates
the declared options when a section is built, and ``smokeclean config``, the README's parameter
tables and the error messages all read the same declaration.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field, fields
from typing import Any

from smokeclean.errors import ConfigError

BANDS = ("close", "long", "all")


def option(default, doc: str, *, unit: str = "", lo=None, hi=None, choices=None, eq: str = "",
           nullable: bool = False, lo_open: bool = False, hi_open: bool = False):
    """Declare a config option: default, one-line doc, unit, allowed range (open or closed ends)
    or choices, and the paper equation it comes from."""
    meta = dict(doc=doc, unit=unit, lo=lo, hi=hi, choices=choices, eq=eq, nullable=nullable,
                lo_open=lo_open, hi_open=hi_open)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


def _check_scalar(where: str, value, meta: dict, default) -> Any:
    if value is None:
        if meta["nullable"]:
            return None
        raise ConfigError(f"{where} must not be null")
    if meta["choices"] is not None:
        if value not in meta["choices"]:
            raise ConfigError(f"{where} must be one of {', '.join(map(str, meta['choices']))}; "
                              f"got {value!r}")
        return value
    kind = type(default) if default is not None else float
    if kind is str:
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{where} must be a non-empty string; got {value!r}")
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false; got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where} must be a number; got {value!r}")
    if kind is int and not float(value).is_integer():
        raise ConfigError(f"{where} must be a whole number; got {value!r}")
    value = int(value) if kind is int else float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{where} must be finite; got {value!r}")
    lo, hi = meta["lo"], meta["hi"]
    too_low = lo is not None and (value <= lo if meta["lo_open"] else value < lo)
    too_high = hi is not None and (value >= hi if meta["hi_open"] else value > hi)
    if too_low or too_high:
        left = "(" if meta["lo_open"] else "["
        right = ")" if meta["hi_open"] else "]"
        raise ConfigError(f"{where} must be in {left}{lo if lo is not None else '-inf'}, "
                          f"{hi if hi is not None else 'inf'}{right}; got {value!r}")
    return value


class Section:
    """Mixin for a frozen dataclass of options: validate every declared option on construction.

    ``SECTION`` is the section's name in YAML files, ``--set`` and error messages.
    """

    SECTION = ""

    def __post_init__(self) -> None:
        name = self.SECTION or type(self).__name__
        for f in fields(self):
            meta = f.metadata
            value = getattr(self, f.name)
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            where = f"{name}.{f.name}"
            if isinstance(default, list):
                if not isinstance(value, (list, tuple)) or len(value) != len(default):
                    raise ConfigError(f"{where} must be a list of {len(default)} values; "
                                      f"got {value!r}")
                checked = [_check_scalar(f"{where}[{i}]", v, meta, d)
                           for i, (v, d) in enumerate(zip(value, default))]
                object.__setattr__(self, f.name, checked)
            else:
                object.__setattr__(self, f.name, _check_scalar(where, value, meta, default))
        _check_together(name, self)
        self.check()

    def check(self) -> None:
        """Cross-field checks; override where needed."""


TOGETHER = (("mean_m", "std_m"),)  # options that are set both or neither


def _check_together(name: str, section: Section) -> None:
    for first, second in TOGETHER:
        values = getattr(section, first, None), getattr(section, second, None)
        if (values[0] is None) != (values[1] is None):
            raise ConfigError(f"{name}.{first} and {name}.{second} are set together (both or "
                              f"neither); got {first}={values[0]!r}, {second}={values[1]!r}")


def band_option(default: str):
    """The ``band`` option every stage has: which points of the range split it sees."""
    return option(default, "which points the stage sees: close (r < r_min), long "
                  "(r_min <= r <= r_max) or all", choices=BANDS)


def search_bound_option():
    """``max_distance_m``: how far a k-nearest search looks (a map bounds it by its halo)."""
    return option(None, "neighbours searched within this distance, farther ones count at it "
                  "(null: unbounded, as published; maps: the tile halo)", unit="m", lo=0,
                  lo_open=True, nullable=True)


def fixed_mean_option():
    """``mean_m``: mu of a stage's mean-distance statistic, fixed instead of taken from the
    cloud (a map fits it once)."""
    return option(None, "fixed mu of the mean distances (null: from the cloud; maps: fitted "
                  "once)", unit="m", lo=0, nullable=True)


def fixed_std_option():
    """``std_m``: sigma of the same statistic (with ``mean_m``)."""
    return option(None, "fixed sigma of the mean distances (with mean_m)", unit="m", lo=0,
                  nullable=True)
