"""`smokeclean presets` and `smokeclean config`: what the presets are and what they resolve to."""

from __future__ import annotations

from pathlib import Path

import click

from smokeclean.cli.common import config_options, guarded, resolve_config, result_text


@click.command("presets")
def presets_command():
    """List the filter presets, one line each."""
    from smokeclean.config import PRESETS

    width = max(map(len, PRESETS))
    for name, (summary, _) in PRESETS.items():
        result_text(f"{name:<{width}}  {summary}")


@click.command("config")
@config_options
@guarded
def config_command(preset, config_path: Path | None, velocity_mps, intensity_field, sets):
    """Print the resolved configuration as YAML (the format --config reads).

    \b
    Examples:
      smokeclean config --preset paper > paper.yaml
      smokeclean filter scan.pcd --config paper.yaml
    """
    from smokeclean.config import dump_yaml

    name, config = resolve_config(preset, config_path, velocity_mps, sets, intensity_field)
    result_text(dump_yaml(config, name), nl=False)


COMMANDS = [presets_command, config_command]
