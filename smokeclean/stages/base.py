"""What a stage is: its declaration, what it sees, and what it returns.

A stage is declared once, as a :class:`Stage`: a stable code, its options (a :class:`Section`
dataclass whose ``SECTION`` is the stage's name), the function that applies it and what it
needs. The pipeline derives everything else from the declarations: the config sections, the run
order, the codes written into ``.marked`` clouds, the report and the docs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from smokeclean.cloud import Cloud
from smokeclean.filters.statistical import Moments
from smokeclean.options import Section

# What a stage may need from its input; the pipeline skips a stage (with a warning) when a need
# is not met, e.g. "origin" and "scan_lines" for a map without a trajectory.
NEEDS = ("intensity", "origin", "scan_lines")


@dataclass(frozen=True)
class ScanView:
    """The per-point quantities every stage reads, computed once per run; stages never write it.

    ``positions`` are where the points are (neighbour searches use them); ``ranges_m``,
    ``inclination_rad`` and ``azimuth_rad`` are spherical coordinates around each point's sensor
    origin (``origins``: one per point, None: the sensor at (0, 0, 0)); the azimuth is computed
    on first use (only the scan-line stages read it). ``intensity`` is float64 or None when no
    stage needs it.
    """

    cloud: Cloud
    positions: np.ndarray
    ranges_m: np.ndarray
    inclination_rad: np.ndarray
    intensity: np.ndarray | None
    origins: np.ndarray | None = None

    @cached_property
    def azimuth_rad(self) -> np.ndarray:
        """phi [rad] around each point's origin (:func:`~smokeclean.filters.range.azimuth`)."""
        from smokeclean.filters.range import azimuth

        return azimuth(self.positions if self.origins is None else
                       self.positions - self.origins)

    @cached_property
    def ranges_xy_m(self) -> np.ndarray:
        """Horizontal distance to the sensor origin, r sin(theta)."""
        return self.ranges_m * np.sin(self.inclination_rad)


@dataclass(frozen=True)
class StageOutput:
    """What a stage found on its candidate points.

    ``keep``: one bool per candidate. ``details``: the stage's own frozen dataclass (or None),
    written into the report and readable by later stages that declare it in ``reads``.
    ``notes``: lines for the report. ``skipped``: why the stage tested no point at all; the
    pipeline turns it into a warning, as it does ``warnings`` (e.g. almost nothing removed, and
    what the stage saw).
    """

    keep: np.ndarray
    details: object | None = None
    notes: tuple[str, ...] = ()
    skipped: str | None = None
    warnings: tuple[str, ...] = ()

    @classmethod
    def keep_all(cls, count: int, skipped: str, details: object | None = None) -> StageOutput:
        return cls(np.ones(count, dtype=bool), details, (), skipped)


Apply = Callable[[ScanView, np.ndarray, Section, Mapping[str, object]], StageOutput]


def fixed_moments(cfg: Section) -> Moments | None:
    """The moments fixed by a section's ``mean_m`` and ``std_m`` (set together, as
    :class:`~smokeclean.options.Section` checks); None: from the cloud."""
    return None if cfg.mean_m is None else Moments.fixed(cfg.mean_m, cfg.std_m)


@dataclass(frozen=True)
class Reach:
    """What bounds how far a stage's test looks around a point: the largest range it inspects
    and the beam spacing (rad) its range-scaled radii use."""

    max_range_m: float
    beam_spacing_rad: float
    r_min_m: float | None = None

    def band_range_m(self, band: str) -> float:
        """The largest range a stage on ``band`` inspects (the close band ends at r_min)."""
        return min(self.max_range_m, self.r_min_m) if band == "close" and self.r_min_m \
            else self.max_range_m


@dataclass(frozen=True)
class StageFit:
    """How a stage's global parameters (a threshold, moments, a beam spacing) are fitted once for
    a whole map and then fixed, so every tile applies the same test.

    ``gather(scan, index, sample, settings, bound_m)`` runs on each tile: ``index`` holds the
    tile's candidates, ``sample`` the positions within ``index`` of the sampled points of its
    core, ``bound_m`` how far a neighbour search may look (the tile's halo); it returns a part.
    ``combine(parts, settings)`` returns the option values that fix the parameters (e.g.
    ``{"intensity_threshold": 2.0}``). Optional: ``seen(parts, settings)`` says what the fit saw
    (a dict for the report), and ``quiet(seen, removed, points_in)`` the warning line for a run
    that removed almost nothing (None: no warning).
    """

    gather: Callable[[ScanView, np.ndarray, np.ndarray, Section, float], object]
    combine: Callable[[list, Section], dict]
    seen: Callable[[list, Section], dict] | None = None
    quiet: Callable[[dict, int, int], str | None] | None = None


@dataclass(frozen=True)
class GroupTest:
    """A stage decided over groups of points (connected components) in two parts, so a tiled map
    gets what one run over the whole map would: ``seeds(scan, index, queries, settings)`` on each
    tile returns a :class:`~smokeclean.filters.aerosol.Seeds` (indices into ``index``) for the
    candidates among ``queries`` (the core), or None when it tests nothing (``untested`` says
    why); ``summarise(seeds, to_map, outside)``, in the tile's process, turns them into what the
    map-wide part needs (map indices: ``to_map`` per point of ``index``, ``outside`` True where
    a point is not in the tile's core); ``resolve(summaries, n_points, settings)`` takes the
    summaries of every tile and returns the removed mask."""

    seeds: Callable
    summarise: Callable
    resolve: Callable
    untested: str = "tested no point"


@dataclass(frozen=True)
class Stage:
    """One stage: ``apply(scan, index, settings, earlier) -> StageOutput``.

    ``index`` holds the candidate points (its band, not yet removed); ``earlier`` maps the names
    in ``reads`` to the details those stages returned in this run. ``code`` is written into
    ``.marked`` clouds and never changes or gets reused; ``title`` heads the stage's docs.
    ``fit`` fixes its global parameters for a tiled map; ``reach(settings, reach)`` is the
    farthest (m) its test looks from a point (inf: unbounded; None: only the point itself);
    ``groups``, for a stage whose decision rests on groups that can span tiles, splits it into a
    local and a map-wide part. ``without_origin(settings)``, for a stage that needs an
    ``origin``, gives the settings of its origin-free equivalent (no range-dependent terms),
    which runs where no point has a sensor origin (a map without a trajectory). ``imports``: the
    modules its filters import on first use (:func:`smokeclean.pipeline.preload` imports them
    before a run starts its clock).
    """

    code: int
    title: str
    settings: type[Section]
    apply: Apply
    needs: frozenset[str] = frozenset()
    reads: tuple[str, ...] = ()
    fit: StageFit | None = None
    reach: Callable[[Section, Reach], float] | None = None
    groups: GroupTest | None = None
    imports: tuple[str, ...] = ("scipy.spatial",)
    without_origin: Callable[[Section], Section] | None = None

    def missing(self, have: set[str]) -> list[str]:
        """The needs ``have`` does not meet; an origin is not missed by a stage with an
        origin-free equivalent."""
        free = {"origin"} if self.without_origin is not None else set()
        return sorted(set(self.needs) - set(have) - free)

    def settings_for(self, settings: Section, have: set[str]) -> Section:
        """The settings it runs with: its origin-free equivalent's without an origin."""
        if "origin" in have or self.without_origin is None or "origin" not in self.needs:
            return settings
        return self.without_origin(settings)

    def __post_init__(self) -> None:
        unknown = set(self.needs) - set(NEEDS)
        if unknown or not self.settings.SECTION:
            raise ValueError(f"stage {self.settings.__name__}: unknown needs {unknown} or no "
                             "SECTION name")

    @property
    def name(self) -> str:
        return self.settings.SECTION
