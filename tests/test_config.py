"""Config resolution: overrides, YAML files and what their errors say, and the printed YAML."""

from __future__ import annotations

import dataclasses
import re

import pytest
import yaml

from smokeclean.config import (
    SECTIONS,
    Config,
    dump_yaml,
    flat_overrides,
    load_yaml,
    preset_config,
    resolve,
)
from smokeclean.errors import ConfigError
from smokeclean.options import Section, option


def _error(call, *args, **kwargs) -> str:
    """The message of the ConfigError that ``call(*args, **kwargs)`` raises."""
    with pytest.raises(ConfigError) as error:
        call(*args, **kwargs)
    return str(error.value)


def test_resolve_names_the_base_preset_of_a_config_object():
    ror = preset_config("ror")
    assert resolve(None, ror) == ("ror", ror)
    assert resolve("ror", ror)[0] == "ror"
    # base is not part of equality: an equal Config labelled otherwise is still the asked preset
    relabelled = dataclasses.replace(ror, base="paper")
    assert resolve("ror", relabelled)[0] == "ror"
    assert resolve(None, relabelled)[0] == "paper"


def test_overrides_split_at_the_first_separator_only():
    assert flat_overrides({"doscor_radius_m": 0.1, "range.max_range_m": 20.0,
                           "range_min_range_m": 4.0}) == {
        "doscor": {"radius_m": 0.1}, "range": {"max_range_m": 20.0, "min_range_m": 4.0}}
    assert flat_overrides({"doscor.radius.m": 0.1}) == {"doscor": {"radius.m": 0.1}}
    with pytest.raises(ConfigError, match=r"unknown option 'doscor\.radius\.m'"):
        resolve("paper", overrides={"doscor.radius.m": 0.1})


@pytest.mark.parametrize("key", ["nosuch_radius_m", "nosuch.radius_m", "doscor", "radius"])
def test_an_override_naming_no_section_is_rejected(key):
    message = _error(flat_overrides, {key: 1})
    assert f"'{key}'" in message and "<section>_<option>" in message
    assert ", ".join(SECTIONS) in message


def test_unknown_sections_and_options_list_the_known_ones():
    text = _error(resolve, "paper", {"nosuch": {"enabled": True}})
    assert "unknown section 'nosuch'" in text
    assert ", ".join(SECTIONS) in text
    text = _error(resolve, "paper", overrides={"doscor_nosuch": 1})
    assert "unknown option 'doscor.nosuch'" in text
    assert "radius_m" in text and "max_neighbors" in text
    with pytest.raises(ConfigError, match="section 'doscor' must be a mapping of options"):
        resolve("paper", {"doscor": 0.1})


@pytest.mark.parametrize("config", [["doscor"], [], 0.1])
def test_a_config_that_is_no_mapping_is_an_error_not_ignored(config):
    text = _error(resolve, "paper", config)
    assert f"expected a mapping of sections, got {type(config).__name__}" in text


def _write(tmp_path, text, name="c.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_any_path_like_names_a_yaml_file(tmp_path):
    class Location:
        def __init__(self, path):
            self.path = path

        def __fspath__(self):
            return str(self.path)

    path = _write(tmp_path, "preset: paper\ndoscor:\n  radius_m: 0.07\n")
    preset, config = resolve(None, Location(path))
    assert preset == "paper" and config.doscor.radius_m == 0.07


def test_errors_in_a_yaml_file_name_the_file(tmp_path):
    path = _write(tmp_path, "doscor:\n  nosuch: 1\n")
    text = _error(resolve, None, path)
    assert text.startswith(f"{path}: unknown option 'doscor.nosuch'")


def test_a_yaml_syntax_error_names_its_line(tmp_path):
    path = _write(tmp_path, "range:\n  split: true\ndoscor: radius_m: 0.1\n")
    text = _error(load_yaml, path)
    assert text == f"config file {path} is not valid YAML (line 3)"


def test_a_yaml_error_without_a_position_is_still_a_config_error(tmp_path):
    """A control character fails in PyYAML's reader, whose error carries no line."""
    path = _write(tmp_path, "doscor:\n  radius_m: 0.1\x07\n")
    text = _error(load_yaml, path)
    assert f"config file {path} is not valid YAML" in text
    assert "(line" not in text


def test_an_unreadable_config_file_is_a_config_error(tmp_path):
    text = _error(resolve, None, tmp_path)
    assert text.startswith(f"cannot read config file {tmp_path}: ")


def test_a_yaml_file_must_hold_a_mapping_of_sections(tmp_path):
    path = _write(tmp_path, "- doscor\n- sg\n")
    text = _error(load_yaml, path)
    assert text == f"config file {path} must hold a mapping of sections"


def test_a_yaml_file_naming_an_unknown_preset_lists_the_presets(tmp_path):
    path = _write(tmp_path, "preset: nosuch\ndoscor:\n  radius_m: 0.1\n")
    message = _error(load_yaml, path)
    assert message.startswith(f"{path}: unknown preset 'nosuch'")
    assert "default, paper, ror" in message


def test_printed_config_lists_preset_then_sections_and_options_in_declared_order():
    config = preset_config("lior")
    printed = yaml.safe_load(dump_yaml(config, "lior"))
    assert list(printed) == ["preset", *SECTIONS] and printed["preset"] == "lior"
    for name, section in SECTIONS.items():
        assert list(printed[name]) == [f.name for f in dataclasses.fields(section)]
    assert list(yaml.safe_load(dump_yaml(config))) == list(SECTIONS)  # no preset: no key


def test_printed_config_is_block_style_one_value_per_line():
    text = dump_yaml(Config(), "paper")
    assert "[" not in text and "{" not in text
    assert "  max_range_bounds_m:\n  - 10.0\n  - 100.0\n" in text
    assert all(line.startswith(("  ", "- ")) or line.endswith(":") or line == "preset: paper"
               for line in text.splitlines())


@dataclasses.dataclass(frozen=True)
class _Checked(Section):
    SECTION = "checked"
    radius_m: float = option(0.5, "open below, closed above", lo=0, hi=10, lo_open=True)
    share: float = option(0.5, "closed below, open above", lo=0, hi=1, hi_open=True)
    count: int = option(3, "whole, at least 1", lo=1)
    bound_m: float | None = option(None, "nullable, positive", lo=0, lo_open=True,
                                   nullable=True)
    band: str = option("all", "a choice", choices=("close", "long", "all"))
    name: str = option("ring", "a non-empty string")
    enabled: bool = option(True, "a bool")
    pair: list = option([1.0, 2.0], "two numbers", lo=0)
    offset: float = option(0.0, "at most 1", hi=1)


@pytest.mark.parametrize("values, message", [
    ({"radius_m": 0}, "checked.radius_m must be in (0, 10]; got 0.0"),
    ({"radius_m": 10.5}, "checked.radius_m must be in (0, 10]; got 10.5"),
    ({"share": 1}, "checked.share must be in [0, 1); got 1.0"),
    ({"share": -0.1}, "checked.share must be in [0, 1); got -0.1"),
    ({"count": 0}, "checked.count must be in [1, inf]; got 0"),
    ({"count": 2.5}, "checked.count must be a whole number; got 2.5"),
    ({"count": True}, "checked.count must be a number; got True"),
    ({"radius_m": "1"}, "checked.radius_m must be a number; got '1'"),
    ({"radius_m": float("inf")}, "checked.radius_m must be finite; got inf"),
    ({"radius_m": None}, "checked.radius_m must not be null"),
    ({"bound_m": 0.0}, "checked.bound_m must be in (0, inf]; got 0.0"),
    ({"band": "near"}, "checked.band must be one of close, long, all; got 'near'"),
    ({"name": ""}, "checked.name must be a non-empty string; got ''"),
    ({"name": 3}, "checked.name must be a non-empty string; got 3"),
    ({"enabled": 1}, "checked.enabled must be true or false; got 1"),
    ({"pair": [1.0]}, "checked.pair must be a list of 2 values; got [1.0]"),
    ({"offset": 2}, "checked.offset must be in [-inf, 1]; got 2.0"),
    ({"pair": [1.0, -2.0]}, "checked.pair[1] must be in [0, inf]; got -2.0"),
])
def test_every_option_is_checked_against_its_declaration(values, message):
    text = _error(_Checked, **values)
    assert text == message


def test_values_at_closed_bounds_pass_and_numbers_take_the_options_type():
    checked = _Checked(radius_m=10, share=0, count=4.0, bound_m=2, band="close", name="beam",
                       enabled=False, pair=(0, 3))
    assert checked.radius_m == 10.0 and isinstance(checked.radius_m, float)
    assert checked.count == 4 and isinstance(checked.count, int)
    assert checked.bound_m == 2.0 and isinstance(checked.bound_m, float)
    assert checked.pair == [0.0, 3.0] and _Checked().bound_m is None


@pytest.mark.parametrize("section", ["sor", "dsor", "doscor"])
def test_search_bounds_and_fixed_moments_must_be_positive_and_set_together(section):
    for values, message in (({"max_distance_m": 0.0}, "max_distance_m must be in (0, inf]"),
                            ({"mean_m": -0.1, "std_m": 0.1}, "mean_m must be in [0, inf]"),
                            ({"mean_m": 0.1, "std_m": -0.1}, "std_m must be in [0, inf]"),
                            ({"std_m": 0.02}, f"{section}.mean_m and {section}.std_m are set "
                                              "together (both or neither); got mean_m=None, "
                                              "std_m=0.02")):
        if section == "doscor" and "max_distance_m" in values:
            continue  # DoSCOR's ball radius bounds its search
        with pytest.raises(ConfigError, match=re.escape(message)):
            resolve("paper" if section == "doscor" else section, {section: values})
