"""The picture options, one name for one thing across the commands.

=================  =====================================================================
``--screenshot``   PNG: one picture rendered headless, written to that file (``view``)
``--screenshots``  a rendered picture per scan, ``<stem>.png`` with its outputs (``filter``,
                   ``batch``)
``--whole-view``   rendered pictures frame the whole cloud instead of zooming on the removed
                   points (``filter``, ``batch``, ``view``)
``--figure``       PNG: one chart written to that file (``apf``)
``--figures``      a chart per scan, ``<stem>.weibull.png`` (``filter``: on, ``--no-figures``
                   leaves it out; ``batch``: off)
=================  =====================================================================

Earlier names still work and are left out of ``--help``: ``--plot`` (``apf``) is
``--figure``, ``--histograms`` (``batch``) is ``--figures``.
"""

from __future__ import annotations

from pathlib import Path

import click

from smokeclean.errors import SmokecleanError


class RenamedOption(click.Option):
    """An option that still takes its earlier names (``old_names``) and shows only the
    current ones in ``--help``."""

    def __init__(self, *args, old_names: tuple[str, ...] = (), **kwargs):
        super().__init__(*args, **kwargs)
        self.old_names = tuple(old_names)

    def get_help_record(self, ctx):
        opts, secondary = self.opts, self.secondary_opts
        self.opts = [o for o in opts if o not in self.old_names]
        self.secondary_opts = [o for o in secondary if o not in self.old_names]
        try:
            return super().get_help_record(ctx)
        finally:
            self.opts, self.secondary_opts = opts, secondary


def screenshots_option(command):
    """``--screenshots``: a rendered picture per scan."""
    return click.option("--screenshots", is_flag=True,
                        help="Also write <stem>.png per scan: raw | cleaned | smoke, rendered "
                             "headless, zoomed on the removed points.")(command)


def whole_view_option(command):
    """``--whole-view``: pictures frame the whole cloud."""
    return click.option("--whole-view", is_flag=True,
                        help="Rendered pictures frame the whole cloud [default: zoomed on the "
                             "removed points, the whole view as an inset].")(command)


def figures_option(default: bool):
    """``--figures`` (``batch``, off unless given; earlier ``--histograms``) or
    ``--figures/--no-figures`` (``filter``, on)."""
    names = ("--figures/--no-figures",) if default else ("--figures", "--histograms")
    help_text = ("Write <stem>.weibull.png per scan: the intensities the threshold saw, on a "
                 "log count axis, with I_th." + (" [default: on]" if default else ""))
    return click.option(*names, "figures", cls=RenamedOption, old_names=("--histograms",),
                        is_flag=True, default=default, help=help_text)


def figure_option(command):
    """``--figure PNG`` (earlier ``--plot``)."""
    return click.option("--figure", "--plot", "figure_path", cls=RenamedOption,
                        old_names=("--plot",), metavar="PNG",
                        type=click.Path(dir_okay=False, path_type=Path),
                        help="Write the chart to this PNG.")(command)


def require_rendering(option: str) -> None:
    """Fail before any work when a picture was asked for and cannot be rendered here."""
    from smokeclean.render import rendering_status

    ok, message = rendering_status()
    if not ok:
        raise SmokecleanError(f"{option}: {message}")
