"""The command line: the only place that prints or exits.

Each command lives in its own module and is registered on the group below; heavy imports happen
inside command bodies so ``smokeclean --help`` stays instant.
"""

from __future__ import annotations

import click

from smokeclean import __version__

# Each command's name and the module that declares it (in ``COMMANDS``): a command's module is
# imported when the command runs or its help is shown, so ``smokeclean filter`` imports no other
# command's dependencies.
COMMAND_MODULES = {"demo": "demo_cmd", "filter": "filter_cmd", "batch": "batch_cmd",
                   "map": "map_cmd", "presets": "config_cmd", "config": "config_cmd",
                   "eval": "eval_cmd", "apf": "apf_cmd", "sim": "sim_cmd", "view": "view_cmd"}


class LazyGroup(click.Group):
    """A group whose commands are imported from their modules (:data:`COMMAND_MODULES`) on
    first use, each with -q/--verbose."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMAND_MODULES)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in self.commands and name in COMMAND_MODULES:
            import importlib

            module = importlib.import_module(f"smokeclean.cli.{COMMAND_MODULES[name]}")
            for command in module.COMMANDS:
                if command.name not in self.commands:
                    _add_verbosity(command)
                    self.add_command(command)
        return self.commands.get(name)


@click.group(cls=LazyGroup,
             context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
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


def _add_verbosity(command) -> None:
    """-q/--quiet and -v/--verbose on ``command`` and, for a group, on each of its commands."""
    from smokeclean.cli.common import verbosity_options

    command.params.extend(verbosity_options())
    if command is not cli:
        for sub in getattr(command, "commands", {}).values():
            _add_verbosity(sub)


_add_verbosity(cli)  # smokeclean -q COMMAND, as well as smokeclean COMMAND -q


def main() -> None:
    cli()
