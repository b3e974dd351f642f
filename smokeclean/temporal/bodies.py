"""Moving bodies: the points of a scan that other views see through, not because they were
aerosol but because a person or a vehicle stood there and moved on.

The candidates are the points that at least one view saw through and that are not persistent.
Candidates on neighbouring beams of the scan's range image at nearly the same range form groups
(:func:`smokeclean.temporal.views.image_groups`: within ``link_m`` + 3 % of the range). A group
is a body when it is a solid, bright thing that moves as one:

* bright: at least ``min_points`` of its points, and at least a quarter of them, are brighter
  than the dark gate (aerosol groups are dark but for a few per cent; a person or a car is
  not, though its tyres and glass may be);
* moving as one: a view of the window within 0.8 s (tried nearest in time first) holds its
  bright points again, shifted, among the bright points of that view that this scan saw
  through (where the body was when the view looked, once it has moved clear of where it is
  now). The shift is fitted by a few rounds of translation-only ICP, started from each group
  of those moved points (grouped on the view's own range image as above): the difference of
  the two centroids, then each round adds the median offset from each body point to its
  nearest moved point. It must be at most ``max_speed_mps`` times the time between the scans,
  and at least ``match_share`` of the bright points must then lie within ``match_m`` of a
  moved point. What a later view sees of aerosol (new dust, drifted smoke) is dark and not the
  same shape moved.

Every point of a body, dark or bright (a car's glass and tyres), belongs to it, and so do the
growable points (dark or removed by the scan's own cleaning, and not persistent) up to two
beams beyond it at nearly the same range: the parts of a walker that the smoke around it
darkened so much that no view saw through them.

A group that is not found moving is solid all the same when it is bright (at least half its
points: a walker far away, a car too fast to match within 0.8 s) or a surface of its own scan
(at least ``min_points`` points whose neighbouring returns' ranges differ by a median of at
most ``surface_ratio`` of their range, :func:`smokeclean.temporal.views.image_groups_roughness`: a
person in dark clothes at 7 m, 0.6 %; aerosol groups, 4 %): its points keep their own verdict
(:mod:`.decide`), so the dark parts of a mover its own cleaning kept are not taken for aerosol.
So are the small groups (fewer than ``min_points``) within ``FRAGMENT_M`` (0.6 m) of a body or
a solid group: a car's glass and tyres, a walker's dark clothes broken into a few returns each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.filters.neighbors import kdtree
from smokeclean.temporal.views import (
    THROUGH,
    RangeImage,
    image_groups,
    image_groups_roughness,
    image_grow,
    look,
)

ICP_ROUNDS = 4
# A body takes in the growable points up to this many beams beyond it.
GROW_STEPS = 2
# Views at most this far in time test whether a group moved (enough for a walker to step clear
# of where it stood; farther ones only widen the search).
MOTION_WINDOW_S = 0.8
# Neighbouring beams belong to one group when their ranges differ by at most link_m plus this
# share of the range.
LINK_RATIO = 0.03
# A body's group holds at least this share of bright points (aerosol groups a few per cent).
BRIGHT_SHARE = 0.25
# A group not found moving is solid when at least this share of its points are bright.
SOLID_SHARE = 0.5
# A group of fewer than min_points candidates within this distance (m) of a body or a solid
# group is solid too: the glass, tyres and dark clothes a mover's returns break up into.
FRAGMENT_M = 0.6
# A surface of removed points is an object when at most this share of its points is transient.
TRANSIENT_SHARE = 0.75


@dataclass(frozen=True)
class View:
    """A scan in the window: its range image, its world points (float32), their ranges, which
    of them are dark, and its time (s)."""

    image: RangeImage
    world: np.ndarray
    ranges_m: np.ndarray
    dark: np.ndarray
    time_s: float


def _moved(body: np.ndarray, moved: np.ndarray, group: np.ndarray, dt_s: float, *,
           max_speed_mps: float, match_m: float, match_share: float) -> bool:
    """Whether the ``moved`` points of a view (its bright points this scan saw through, in
    groups ``group``) hold the ``body`` points again, moved as one (module docstring)."""
    limit = max_speed_mps * abs(dt_s) + match_m
    lo, hi = body.min(axis=0) - limit, body.max(axis=0) + limit
    near = np.all((moved >= lo) & (moved <= hi), axis=1)
    moved, group = moved[near], group[near]
    if len(moved) < 3:
        return False
    from scipy.spatial import cKDTree  # here: a rerun that plans windows needs no scipy

    tree = cKDTree(moved)
    labels, size = np.unique(group, return_counts=True)
    centre = body.mean(axis=0)
    for label in labels[size >= max(3, len(body) // 3)]:  # each moved group as a start
        shift = moved[group == label].mean(axis=0) - centre
        for _ in range(ICP_ROUNDS):
            _, nearest = tree.query(body + shift, workers=1)
            shift = shift + np.median(moved[nearest] - (body + shift), axis=0)
        if np.linalg.norm(shift) > limit:
            continue
        distance, _ = tree.query(body + shift, distance_upper_bound=match_m, workers=1)
        if np.mean(np.isfinite(distance)) >= match_share:
            return True
    return False


def surface_groups(own: RangeImage, members: np.ndarray, ranges_m: np.ndarray, *,
                   link_m: float, min_points: int, surface_ratio: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(group per point, -1 outside; size per group; whether each group is a surface): the
    ``members`` on neighbouring beams of ``own`` at nearly the same range, and the groups of at
    least ``min_points`` whose neighbouring returns' ranges differ by a median of at most
    ``surface_ratio`` of their range (:func:`image_groups_roughness`)."""
    group, roughness = image_groups_roughness(own, members, ranges_m, link_m=link_m,
                                              link_ratio=LINK_RATIO)
    size = np.bincount(group[group >= 0], minlength=len(roughness))
    return group, size, (size >= min_points) & (roughness <= surface_ratio)


def with_fragments(world: np.ndarray, group: np.ndarray, size: np.ndarray,
                   solid: np.ndarray, min_points: int) -> np.ndarray:
    """``solid`` (N,) bool with the points of the groups of fewer than ``min_points`` that lie
    within FRAGMENT_M of a solid point: the glass, tyres and dark clothes a mover's or an
    object's returns break up into."""
    if not solid.any():
        return solid
    fragments = (group >= 0) & (size[np.maximum(group, 0)] < min_points) & ~solid
    if not fragments.any():
        return solid
    distance, _ = kdtree(world[solid]).query(world[fragments], distance_upper_bound=FRAGMENT_M,
                                             workers=1)
    solid = solid.copy()
    solid[np.flatnonzero(fragments)[np.isfinite(distance)]] = True
    return solid


def removed_surfaces(world: np.ndarray, own: RangeImage, removed: np.ndarray,
                     ranges_m: np.ndarray, transient: np.ndarray, *, link_m: float,
                     min_points: int, surface_ratio: float, shell_m: float) -> np.ndarray:
    """(N,) bool: the ``removed`` points that lie in a surface of their own scan
    (:func:`surface_groups` of the removed points at least ``shell_m`` away), and the fragments
    of fewer points next to one (:func:`with_fragments`): a person or a dark object in the
    smoke, its returns attenuated to the aerosol's intensities, whose neighbouring returns
    still lie on one smooth surface (a walker at 4 m: 0.3 to 1 % of the range apart), where
    aerosol's lie wherever each echo crossed the threshold (2 to 8 %). Nearer than
    ``shell_m`` no surface is looked for: the shell of aerosol round a sensor inside it lies at
    the sensor's minimum range (0.3 to 1 m), its returns a centimetre apart like a surface's.
    A surface most of whose points are ``transient`` (seen through: gone in the other views) is
    a plume of dust that happened to look smooth, not an object."""
    out = np.zeros(len(removed), dtype=bool)
    group, size, surface = surface_groups(own, removed & (ranges_m >= shell_m), ranges_m,
                                          link_m=link_m, min_points=min_points,
                                          surface_ratio=surface_ratio)
    inside = group >= 0
    gone = np.bincount(group[inside], transient[inside], minlength=len(size))
    surface &= gone <= TRANSIENT_SHARE * size
    out[inside] = surface[group[inside]]
    return with_fragments(world, group, size, out, min_points)


def moving_bodies(world: np.ndarray, ranges_m: np.ndarray, candidates: np.ndarray,
                  dark: np.ndarray, growable: np.ndarray, own: RangeImage, time_s: float,
                  views: list[View], *, link_m: float, min_points: int, max_speed_mps: float,
                  support_m: float, through_m: float, match_m: float, match_share: float,
                  surface_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """(moving, solid), (N,) bool each: the points of the scan's moving bodies (see the module
    docstring), and those of the groups that were not found moving (too far, too fast or too
    briefly seen to be matched) but are bright or a surface: solid all the same.
    ``ranges_m``: the points' ranges; ``candidates``, ``dark``, ``growable``: (N,) bool;
    ``own``: the scan's range image; ``views``: the window's scans."""
    body = np.zeros(len(world), dtype=bool)
    if candidates.sum() < min_points or not views:
        return body, body.copy()
    group, size, surface = surface_groups(own, candidates, ranges_m, link_m=link_m,
                                          min_points=min_points, surface_ratio=surface_ratio)
    inside = group >= 0
    bright_count = np.bincount(group[inside], ~dark[inside], minlength=len(size))
    by_gap = sorted((v for v in views if abs(v.time_s - time_s) <= MOTION_WINDOW_S),
                    key=lambda v: abs(v.time_s - time_s))
    moved: dict[int, tuple] = {}  # per view, found once: its bright points seen through

    def moved_of(k: int) -> tuple[np.ndarray, np.ndarray]:
        if k not in moved:
            view = by_gap[k]
            mask = ~view.dark  # look is point by point: only the bright points are asked
            mask[mask] = look(own, view.world[mask], support_m=support_m,
                              through_m=through_m) == THROUGH
            labels = image_groups(view.image, mask, view.ranges_m, link_m=link_m,
                                  link_ratio=LINK_RATIO)
            mask &= labels >= 0
            moved[k] = (view.world[mask], labels[mask])
        return moved[k]

    moving = np.zeros(len(size), dtype=bool)
    bright = (bright_count >= min_points) & (bright_count >= BRIGHT_SHARE * size)
    for g in np.flatnonzero(bright):
        shown = world[(group == g) & ~dark]
        moving[g] = any(_moved(shown, *moved_of(k), view.time_s - time_s,
                               max_speed_mps=max_speed_mps, match_m=match_m,
                               match_share=match_share) for k, view in enumerate(by_gap))
    body[inside] = moving[group[inside]]
    solid = np.zeros(len(world), dtype=bool)
    solid[inside] = (~moving & ((bright & (bright_count >= SOLID_SHARE * size)) | surface)
                     )[group[inside]]
    body = image_grow(own, body, growable & ~body, ranges_m, link_m=link_m,
                      link_ratio=LINK_RATIO, steps=GROW_STEPS)
    solid = with_fragments(world, group, size, body | solid, min_points) & ~body
    return body, solid
