"""Helpers shared by every command: printing lines, progress, errors, and the config options."""

from __future__ import annotations

import functools
import signal
import sys
from contextlib import contextmanager
from pathlib import Path

import click

from smokeclean.errors import SmokecleanError

# Where a run's verbosity lives: the click context's meta, shared by the group's and the
# command's contexts, so every invocation starts at the normal level.
_VERBOSITY = "smokeclean.verbosity"
QUIET, NORMAL, VERBOSE = -1, 0, 1


def verbosity() -> int:
    """QUIET (-q: errors only, no progress bars), NORMAL or VERBOSE (-v: per-stage lines)."""
    context = click.get_current_context(silent=True)
    return context.meta.get(_VERBOSITY, NORMAL) if context is not None else NORMAL


def _set_verbosity(context, parameter, value) -> None:
    if not value:
        return
    level = QUIET if parameter.name == "quiet" else VERBOSE
    if context.meta.get(_VERBOSITY, level) != level:
        raise click.UsageError("-q/--quiet and -v/--verbose exclude each other; give one")
    context.meta[_VERBOSITY] = level


def verbosity_options() -> list[click.Option]:
    """-q/--quiet and -v/--verbose, which every command takes (cli/__init__.py adds them)."""
    return [click.Option(["-q", "--quiet"], is_flag=True, expose_value=False, is_eager=True,
                         callback=_set_verbosity,
                         help="Print errors only, no progress bars."),
            click.Option(["-v", "--verbose"], is_flag=True, expose_value=False, is_eager=True,
                         callback=_set_verbosity,
                         help="Also print what each stage saw and removed, and the intensity "
                              "gate's branch and I_th.")]


def error_line(message: str) -> None:
    """Print one error line on stderr (above a progress bar, if one is showing); always."""
    from tqdm import tqdm

    tqdm.write(f"smokeclean: error: {message}", file=sys.stderr)


def warning_line(message: str) -> None:
    """Print one warning line on stderr (above a progress bar, if one is showing); not with
    -q."""
    from tqdm import tqdm

    if verbosity() > QUIET:
        tqdm.write(f"smokeclean: warning: {message}", file=sys.stderr)


def info_line(message: str, err: bool = False) -> None:
    """Print one line on stdout, or stderr with ``err`` (above a progress bar, if one is
    showing); not with -q."""
    from tqdm import tqdm

    if verbosity() > QUIET:
        tqdm.write(message, file=sys.stderr if err else sys.stdout)


def detail_line(message: str) -> None:
    """Print one line on stdout with -v only."""
    if verbosity() >= VERBOSE:
        info_line(message)


def result_text(text: str, nl: bool = True) -> None:
    """The command's result on stdout (a table, a config), printed also with -q."""
    click.echo(text, nl=nl)


def stage_lines(stages, threshold: float | None = None, branch: str | None = None,
                indent: str = "  ") -> None:
    """With -v: what each stage saw and removed (``stages``: a report's entries, each with
    ``name``, ``points_in``, ``removed`` and maybe ``skipped``), then the intensity gate's
    I_th and the branch that found it."""
    if verbosity() < VERBOSE:
        return
    for stage in stages:
        if stage.get("skipped"):
            info_line(f"{indent}{stage['name']}: skipped: {stage['skipped']}")
        else:
            info_line(f"{indent}{stage['name']}: saw {stage['points_in']} points, removed "
                      f"{stage['removed']}")
    if threshold is not None or branch is not None:
        found = f"{threshold:.6g}" if threshold is not None else "none"
        info_line(f"{indent}intensity gate: I_th {found} (branch {branch or 'none'})")


def progress(items, unit: str, total: int | None = None, position: int = 0):
    """A progress bar on stderr over ``items``: shown for more than one item on a terminal
    (never with -q); ``position`` 1 nests it under a bar at 0."""
    from tqdm import tqdm

    if total is None:
        items = list(items)
        total = len(items)
    return tqdm(items, unit=unit, file=sys.stderr, leave=False, total=total, position=position,
                disable=True if total < 2 or verbosity() == QUIET else None)


def report_failures(outcomes, total: int, what: str = "inputs") -> None:
    """After a loop: one error line per failed outcome was printed; fail the command (exit 1)
    when any failed, with the count when there were several inputs."""
    failures = sum(1 for o in outcomes if not o.ok)
    if failures and total > 1:
        raise SmokecleanError(f"{failures} of {total} {what} failed")
    if failures:
        raise SystemExit(1)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so writes in progress clean up as for Ctrl-C."""


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


def guarded(command):
    """Run ``command`` with one-line errors: a SmokecleanError is one stderr line and exit 1;
    Ctrl-C (SIGINT) and SIGTERM stop it with one line and exit 130 / 143, the temporary file
    being written removed (every write is atomic), nothing left under a final name."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
        # Ctrl-C raises KeyboardInterrupt even when started with SIGINT ignored (a background
        # job of a non-interactive shell inherits SIG_IGN)
        previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            return command(*args, **kwargs)
        except SmokecleanError as error:
            error_line(str(error))
            sys.exit(1)
        except KeyboardInterrupt:
            error_line("interrupted; no partial output was left under a final name")
            sys.exit(130)
        except Terminated:
            error_line("terminated; no partial output was left under a final name")
            sys.exit(143)
        finally:
            signal.signal(signal.SIGTERM, previous)
            signal.signal(signal.SIGINT, previous_int)
            neighbors = sys.modules.get("smokeclean.filters.neighbors")
            if neighbors is not None:  # an interrupted query's threads finish before the exit
                neighbors.wait_for_tree_threads()

    return wrapper


def parse_sets(values: tuple[str, ...]) -> dict:
    """``--set doscor.radius_m=0.1`` (YAML values) -> {"doscor.radius_m": 0.1}."""
    import yaml

    from smokeclean.errors import ConfigError

    overrides = {}
    for item in values:
        key, sep, raw = item.partition("=")
        if not sep or "." not in key:
            raise ConfigError(f"--set {item!r} must look like section.option=value, e.g. "
                              "doscor.radius_m=0.1")
        try:
            overrides[key.strip()] = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ConfigError(f"--set {item!r}: the value is not valid YAML") from None
    return overrides


def intensity_field_option(command):
    """--intensity-field NAME: the field read as intensity (``input.intensity_field``)."""
    from smokeclean.config import INTENSITY_FIELDS

    return click.option("--intensity-field", "intensity_field", metavar="NAME",
                        help="The field read as intensity, e.g. reflectivity "
                             "(input.intensity_field). [default: the first of "
                             f"{', '.join(INTENSITY_FIELDS)} the cloud has]")(command)


def intensity_column(cloud, intensity_field: str | None, what: str):
    """(name, values) of the field a run with ``--intensity-field`` (None: ``auto``) reads as
    intensity in ``cloud`` (:func:`smokeclean.pipeline.intensity_field`); ``what`` names the
    cloud in the error when it has none."""
    from smokeclean.config import INTENSITY_FIELDS, resolve
    from smokeclean.errors import MissingFieldError
    from smokeclean.pipeline import intensity_field as chosen_field

    _, config = resolve(None, None, intensity_override(intensity_field))
    name = chosen_field(cloud, config)
    if name is None:
        raise MissingFieldError(" or ".join(INTENSITY_FIELDS), cloud.field_names,
                                f"{what}: name its intensity field with --intensity-field NAME")
    return name, cloud.column(name)


def intensity_override(intensity_field: str | None) -> dict:
    """The override --intensity-field makes (none when it was not given)."""
    return {} if intensity_field is None else {"input.intensity_field": intensity_field}


def config_options(command):
    """--preset, --config, --velocity, --intensity-field and --set, shared by every command
    that filters."""
    command = intensity_field_option(command)
    command = click.option("--set", "sets", multiple=True, metavar="SECTION.OPTION=VALUE",
                           help="Override one option, e.g. --set doscor.radius_m=0.1 "
                                "(repeatable).")(command)
    command = click.option("--velocity", "velocity_mps", type=float, metavar="MPS",
                           help="Robot velocity for the RSS range r_max (range.velocity_mps).")(
        command)
    command = click.option("--config", "config_path",
                           type=click.Path(dir_okay=False, path_type=Path),
                           help="YAML config (as printed by `smokeclean config`).")(command)
    command = click.option("--preset", default=None, metavar="NAME",
                           help="Preset: default, paper, ror, sor, dror, dsor, lior, lidror "
                                "(see `smokeclean presets`). [default: default]")(command)
    return command


def resolve_config(preset, config_path, velocity_mps, sets, intensity_field=None):
    """(base preset, Config) from the shared options."""
    from smokeclean.config import resolve

    overrides = parse_sets(sets) | intensity_override(intensity_field)
    if velocity_mps is not None:
        overrides["range.velocity_mps"] = velocity_mps
    return resolve(preset, config_path, overrides)


def renamed_option(old: str | tuple[str, ...], new: str, dest: str, default=None,
                   required: bool = False, **option):
    """Keep the former spelling ``old`` of option ``new`` (whose value the command receives as
    ``dest``) working: hidden from --help, it says on one warning line that it is deprecated;
    giving both is an error. With the new option's own default left None, ``default`` is the
    value when neither is given, and ``required`` asks for one of them."""
    names = (old,) if isinstance(old, str) else tuple(old)
    hidden_dest = f"former_{dest}"

    def decorate(command):
        @functools.wraps(command)
        def wrapper(*args, **kwargs):
            former, value = kwargs.pop(hidden_dest), kwargs.get(dest)
            if former not in (None, False):  # given (a flag not given is False)
                if value not in (None, False):
                    raise click.UsageError(f"{names[-1]} is the former name of {new}; give "
                                           f"{new} only")
                warning_line(f"{names[-1]} is deprecated; use {new}")
                value = former
            if value is None and required:
                raise click.UsageError(f"Missing option {new}")
            kwargs[dest] = default if value is None else value
            return command(*args, **kwargs)

        return click.option(*names, hidden_dest, hidden=True, default=None, **option)(wrapper)

    return decorate


@contextmanager
def scan_pool(jobs: int):
    """A :func:`smokeclean.workers.worker_pool` of ``jobs`` processes (their workers stop with
    this command), or None (this process) for one job."""
    if jobs <= 1:
        yield None
        return
    from smokeclean.workers import worker_pool

    with worker_pool(jobs) as pool:
        yield pool
