"""The command line: the only place that prints or exits.

Each command lives in its own module and is registered on the group below; heavy imports happen
inside command bodies so ``smokeclean --help`` stays instant.
"""

from __future__ import annotations

import click

from smokeclean import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="smokeclean")
def cli() -> None:
    """Remove smoke and dust from 3D LiDAR scans and maps.

    \b
    Examples:
      smokeclean demo                         # clean the bundled sample
      smokeclean filter scan.pcd -o out/      # clean one scan
      smokeclean batch session/ -o out/       # clean a whole session (folder or bag)
      smokeclean map map.pcd --trajectory poses.txt -o out/   # clean a SLAM map
      smokeclean presets                      # list the filter presets
    """


def _register() -> None:
    from smokeclean.cli import (
        apf_cmd,
        batch_cmd,
        config_cmd,
        demo_cmd,
        eval_cmd,
        filter_cmd,
        map_cmd,
        sim_cmd,
        view_cmd,
    )

    _add_verbosity(cli)  # smokeclean -q COMMAND, as well as smokeclean COMMAND -q
    for module in (demo_cmd, filter_cmd, batch_cmd, map_cmd, config_cmd, eval_cmd, apf_cmd,
                   sim_cmd, view_cmd):
        for command in module.COMMANDS:
            _add_verbosity(command)
            cli.add_command(command)


def _add_verbosity(command) -> None:
    """-q/--quiet and -v/--verbose on ``command`` and, for a group, on each of its commands."""
    from smokeclean.cli.common import verbosity_options

    command.params.extend(verbosity_options())
    if command is not cli:
        for sub in getattr(command, "commands", {}).values():
            _add_verbosity(sub)


_register()


def main() -> None:
    cli()
