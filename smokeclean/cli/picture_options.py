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

Earlier names still work, with a line saying they are deprecated, and are left out of
``--help`` (:func:`smokeclean.cli.common.renamed_option`): ``--plot`` (``apf``) is ``--figure``,
``--histograms`` (``batch``) is ``--figures``.
"""

from __future__ import annotations

from pathlib import Path

import click

from smokeclean.cli.common import renamed_option
from smokeclean.errors import SmokecleanError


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
    help_text = ("Write <stem>.weibull.png per scan: the intensities the threshold saw, on a "
                 "log count axis, with I_th." + (" [default: on]" if default else ""))
    if default:
        return click.option("--figures/--no-figures", "figures", default=True, help=help_text)

    def decorate(command):
        command = renamed_option("--histograms", "--figures", "figures", is_flag=True)(command)
        return click.option("--figures", "figures", is_flag=True, help=help_text)(command)

    return decorate


def figure_option(command):
    """``--figure PNG`` (earlier ``--plot``)."""
    path = click.Path(dir_okay=False, path_type=Path)
    command = renamed_option("--plot", "--figure", "figure_path", type=path)(command)
    return click.option("--figure", "figure_path", metavar="PNG", type=path,
                        help="Write the chart to this PNG.")(command)


def require_rendering(option: str) -> None:
    """Fail before any work when a picture was asked for and cannot be rendered here."""
    from smokeclean.render import rendering_status

    ok, message = rendering_status()
    if not ok:
        raise SmokecleanError(f"{option}: {message}")
