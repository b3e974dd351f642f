"""Configuration: one section per stage, presets, YAML, and resolving what a run uses.

The sections come from the stage registry (:data:`smokeclean.stages.REGISTRY`) plus ``input``
(what is read from the cloud), ``range`` for the split, ``carve`` for free-space carving of
session maps, ``temporal`` for the scans of a session judging each other and ``session`` for
what a session decides once (both ``batch``); each option is declared once, in its stage's
(or carving's) module, with :func:`~smokeclean.options.option`. Presets are named sets of
overrides of the same machinery (``PRESETS``); a YAML file holds the same nested mapping
``smokeclean config`` prints.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from smokeclean.errors import ConfigError
from smokeclean.options import Section, option
from smokeclean.stages import REGISTRY, RangeConfig
from smokeclean.stages.carve import CarveConfig
from smokeclean.stages.session import SessionConfig
from smokeclean.stages.temporal import TemporalConfig

# ``input.intensity_field: auto`` reads the first of these fields a cloud has. ``reflectivity``
# comes first: an Ouster cloud has both, ``intensity`` being the photon signal (it falls with
# range) and ``reflectivity`` the same returns calibrated for range, and ``default`` cleans
# simulated Ouster scans better with the latter (docs/quality.md, "Which intensity field").
INTENSITY_FIELDS = ("reflectivity", "intensity", "i", "Intensity", "signal")
AUTO = "auto"


@dataclass(frozen=True)
class InputConfig(Section):
    SECTION = "input"
    intensity_field: str = option(AUTO, "the field the intensity stages read; auto: the first "
                                  f"of {', '.join(INTENSITY_FIELDS)} the cloud has")

    def check(self) -> None:
        name = self.intensity_field
        if any(c.isspace() for c in name) or name in ("x", "y", "z"):
            raise ConfigError(f"input.intensity_field must name a per-point field other than x, "
                              f"y, z, without spaces (or be auto); got {name!r}")


SECTIONS: dict[str, type] = {"input": InputConfig, "range": RangeConfig,
                             **{stage.name: stage.settings for stage in REGISTRY},
                             "carve": CarveConfig, "temporal": TemporalConfig,
                             "session": SessionConfig}


def _enabled_stages(self) -> list[str]:
    """Names of the enabled stages, in run order."""
    return [stage.name for stage in REGISTRY if getattr(self, stage.name).enabled]


def _to_dict(self) -> dict:
    return {name: dataclasses.asdict(getattr(self, name)) for name in SECTIONS}


def _modified(self) -> bool:
    """True when the options differ from those of the preset ``base``."""
    return preset_config(self.base) != self


Config = dataclasses.make_dataclass(
    "Config", [(name, cls, field(default_factory=cls)) for name, cls in SECTIONS.items()]
    + [("base", str, field(default="paper", compare=False))],
    frozen=True,
    namespace={"enabled_stages": _enabled_stages, "to_dict": _to_dict, "modified": _modified,
               "__doc__": "Every section of the pipeline: ``config.<section>.<option>``, and "
                          "``base``, the preset it was built from (not part of equality). "
                          "``Config()`` holds the paper's defaults."})
Config.__module__ = __name__  # so a Config pickles (worker processes) and prints as ours


def _classic(stage: str, **options) -> dict:
    """A preset that runs one classic stage as published: over the whole cloud (no split, no
    r_max), every stage of the paper off."""
    paper_stages = {s.name: {"enabled": False} for s in REGISTRY if s.settings().enabled}
    return {**paper_stages, "range": {"split": False, "apply_max_range": False},
            stage: {"enabled": True, **options}}


PAPER = {}
# Measured on real labelled frames (falling snow, mine dust) and simulated variants, with whole
# variants held out (docs/quality.md): the aerosol stage over the whole cloud up to r_max; the
# paper's stages off (each costs environment or small objects there without finding aerosol the
# aerosol stage misses).
DEFAULT = {
    "range": {"split": False},
    "aerosol": {"enabled": True, "range_compensation": "auto", "no_mode": "reference",
                "context_mode": True, "floor_bins": 5, "noise_multiple": 1.5,
                "front_ratio": 0.5, "through_front": 0.7, "coherent_tolerance": 0.05,
                "reference_share": 0.25, "surface_share": 0.8, "dense_ratio": 1.5,
                "snowfall_share": 0.9,
                "map_gate": "geometry", "map_volume_ratio": 0.45,
                "map_context_share": 0.5, "map_volume_min_thickness": 0.5,
                "map_flat_ratio": 0.2, "map_wide_ratio": 0.4},
    "intensity": {"enabled": False},
    "doscor": {"enabled": False},
    "sg": {"enabled": False},
    "ror2d": {"enabled": False},
}
PRESETS: dict[str, tuple[str, dict]] = {
    "default": ("our best: an intensity gate from the lowest intensity mode, then dark points "
                "isolated for their range or forming a volume near the sensor", DEFAULT),
    "paper": ("the paper as written: RSS split, Weibull Q(0.10), DoSCOR 0.05 m, SG, 2D ROR",
              PAPER),
    "ror": ("radius outlier removal, 6 neighbours in 0.15 m (PCL/Open3D)", _classic("ror")),
    "sor": ("statistical outlier removal, k=20, 2 sigma (PCL/Open3D)", _classic("sor")),
    "dror": ("dynamic radius outlier removal (Charron et al. 2018)", _classic("dror")),
    "dsor": ("dynamic statistical outlier removal (Kurup & Bos 2021)", _classic("dsor")),
    "lior": ("low-intensity outlier removal (Park et al. 2020)", _classic("lior")),
    "lidror": ("low-intensity dynamic radius outlier removal (Afzalaghaeinaeini et al. 2022)",
               _classic("lidror")),
}


def _merge(base: Config, overrides: dict, source: str) -> Config:
    if not isinstance(overrides, dict):
        raise ConfigError(f"{source}: expected a mapping of sections, got "
                          f"{type(overrides).__name__}")
    changes = {}
    for section, values in overrides.items():
        if section not in SECTIONS:
            raise ConfigError(f"{source}: unknown section '{section}'; known: "
                              f"{', '.join(SECTIONS)}")
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: section '{section}' must be a mapping of options")
        current = getattr(base, section)
        known = {f.name for f in fields(current)}
        for key in values:
            if key not in known:
                raise ConfigError(f"{source}: unknown option '{section}.{key}'; known: "
                                  f"{', '.join(sorted(known))}")
        changes[section] = replace(current, **values)
    return replace(base, **changes)


@functools.cache
def preset_config(name: str) -> Config:
    """The preset's Config (frozen, so one instance per preset is shared)."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset '{name}'; choose one of {', '.join(PRESETS)}")
    return replace(_merge(Config(), PRESETS[name][1], f"preset {name}"), base=name)


def flat_overrides(overrides: dict[str, Any]) -> dict:
    """``{"doscor_radius_m": 0.1}`` or ``{"doscor.radius_m": 0.1}`` -> nested mapping."""
    nested: dict[str, dict] = {}
    for key, value in overrides.items():
        section, sep, name = key.replace(".", "_", 1).partition("_")  # section names hold no "_"
        if not sep or section not in SECTIONS:
            raise ConfigError(f"override '{key}' must be <section>_<option>, e.g. doscor_radius_m; "
                              f"sections: {', '.join(SECTIONS)}")
        nested.setdefault(section, {})[name] = value
    return nested


def resolve(preset: str | None = None, config: Config | dict | str | Path | None = None,
            overrides: dict | None = None) -> tuple[str, Config]:
    """(preset name, config): a preset, then a config (object, mapping or YAML path), then keyword
    overrides. A YAML file may name its own base preset; an explicit different one is an error."""
    if isinstance(config, Config):
        if preset is not None and preset_config(preset) != config:
            raise ConfigError(f"preset '{preset}' and the Config given differ; pass one of them")
        result = config
        preset = preset or config.base
    else:
        data = {}
        if isinstance(config, (str, os.PathLike)):
            file_preset, data = load_yaml(config)
            if preset and file_preset and preset != file_preset:
                raise ConfigError(f"{config} is based on preset '{file_preset}' but preset "
                                  f"'{preset}' was asked for; drop one of them")
            preset = preset or file_preset
        elif config is not None:
            data = config  # a mapping; anything else is _merge's error, not silently ignored
        preset = preset or "default"
        result = _merge(preset_config(preset), data, str(config) if config else "config")
    if overrides:
        result = _merge(result, flat_overrides(overrides), "override")
    return preset, result


def load_yaml(path: str | Path) -> tuple[str | None, dict]:
    """(base preset named in the file or None, the nested option mapping)."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as error:
        raise ConfigError(f"cannot read config file {path}: {error}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        line = getattr(getattr(error, "problem_mark", None), "line", None)
        where = f" (line {line + 1})" if line is not None else ""
        raise ConfigError(f"config file {path} is not valid YAML{where}") from None
    data = data or {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping of sections")
    preset = data.pop("preset", None)
    if preset is not None and preset not in PRESETS:
        raise ConfigError(f"{path}: unknown preset '{preset}'; choose one of {', '.join(PRESETS)}")
    return preset, data


def dump_yaml(config: Config, preset: str | None = None) -> str:
    import yaml

    data = ({"preset": preset} if preset else {}) | config.to_dict()
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)
