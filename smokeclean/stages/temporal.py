"""The options of temporal evidence (:mod:`smokeclean.temporal`), stage codes
:data:`~smokeclean.stages.TEMPORAL` and :data:`~smokeclean.stages.MOVING`: not a stage of one
cloud but the scans of a session judging each other in ``batch``, with its own config section
``temporal`` (defaults, units, ranges, one-line docs declared once)."""

from __future__ import annotations

from dataclasses import dataclass

from smokeclean.options import Section, option


@dataclass(frozen=True)
class TemporalConfig(Section):
    SECTION = "temporal"
    enabled: bool = option(True, "batch: judge every scan of a session with poses by the scans "
                           "around it (off: each scan alone, as filter does)")
    window_s: float = option(1.5, "the window reaches this far before and after a scan",
                             unit="s", lo=0, lo_open=True)
    views: int = option(3, "at most this many scans of the window on each side judge a scan, "
                        "spread over the side", unit="scans", lo=1, hi=20)
    max_distance_m: float = option(20.0, "scans whose sensor is farther than this from the "
                                   "scan's do not judge it", unit="m", lo=0, lo_open=True)
    max_range_m: float = option(30.0, "points farther than this from their own sensor are not "
                                "judged (kept as the scan's cleaning left them)", unit="m",
                                lo=0, lo_open=True)
    support_m: float = option(0.1, "a view supports a point when a beam around its direction "
                              "ends this close to it (or the surface those beams lie on does)",
                              unit="m", lo=0, lo_open=True)
    tight_m: float = option(0.05, "... tightly, for persistence: a solid surface is seen again "
                            "within the range noise", unit="m", lo=0, lo_open=True)
    through_m: float = option(0.3, "a view sees through a point when all four beams around "
                              "its direction reach at least this far past it", unit="m", lo=0,
                              lo_open=True)
    smooth_ratio: float = option(0.5, "the four beams lie on one surface when their ranges are "
                                 "within a factor 1 + smooth_ratio", lo=0)
    min_through: int = option(2, "transient: seen through by at least this many views ...",
                              unit="views", lo=1)
    through_ratio: float = option(0.5, "... and by this share of the views that saw through "
                                  "or supported it", lo=0, hi=1)
    persist_views: int = option(3, "persistent: supported tightly by at least this many "
                                "views ...", unit="views", lo=1)
    persist_share: float = option(0.8, "... and by this share of the views that saw its place "
                                  "unhidden, none seeing through it ...", lo=0, hi=1)
    persist_kept: int = option(2, "... and supported by at least this many returns their own "
                               "scans kept: kept", unit="views", lo=0)
    vote: bool = option(True, "a supported point that is neither takes the verdict of most of "
                        "the scans that saw it (its own, and each supporting view's on its "
                        "own return there)")
    dark_ratio: float = option(0.5, "dark: I <= dark_ratio x the surfaces' intensity (the "
                               "median of the farther half of the returns, on the aerosol "
                               "stage's scale); a transient dark point is aerosol", lo=0)
    body_link_m: float = option(0.3, "moving bodies: candidates on neighbouring beams whose "
                                "ranges differ by at most this (+ 3 % of the range) form a "
                                "group", unit="m", lo=0, lo_open=True)
    body_points: int = option(10, "... with at least this many bright points", unit="points",
                              lo=1)
    max_speed_mps: float = option(15.0, "... that moved at most this fast", unit="m/s", lo=0,
                                  lo_open=True)
    match_m: float = option(0.15, "... and lies, shifted, within this of what a view within "
                            "0.8 s saw there", unit="m", lo=0, lo_open=True)
    match_share: float = option(0.5, "... with at least this share of its points", lo=0, hi=1)
    surface_ratio: float = option(0.012, "a group of at least body_points candidates is a "
                                  "surface of its own scan (solid, kept as its own cleaning "
                                  "left it) when its neighbouring returns' ranges differ by a "
                                  "median of at most this share of their range; a group "
                                  "of removed points beyond shell_m that is one is kept", lo=0)
    shell_m: float = option(1.5, "the shell round the sensor: a dark point nearer than this "
                            "that at least 3 views saw unhidden, none supported tightly and at "
                            "most one supported is aerosol round a sensor inside it; removed "
                            "points nearer than this are not tested for a surface", unit="m",
                            lo=0)
    moving: str = option("keep", "moving bodies: keep (a robot must see people and vehicles) "
                         "or remove (map building; stage code 15)", choices=("keep", "remove"))
