"""Temporal evidence on crafted scans, and the movers of the simulator.

The crafted scans come from a 16-beam spinning sensor 1 m above the floor of a closed room
(floor z = 0, walls at x, y = +-10 m, roof at 4 m), with boxes in it, cast exactly; the sensor
moves along x between scans."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from smokeclean.cloud import Cloud
from smokeclean.errors import ConfigError, InputError
from smokeclean.stages import KEPT, MOVING, STAGE_NAMES, TEMPORAL
from smokeclean.temporal import (
    TemporalConfig,
    clean_session,
    judge,
    look,
    neighbours,
    prepare,
    range_image,
    session_windows,
    sliding,
)
from smokeclean.temporal.decide import decide
from smokeclean.temporal.evidence import Evidence
from smokeclean.temporal.views import OCCLUDED, SUPPORTED, THROUGH, UNSEEN, VERDICT

ELEVATIONS_DEG = np.linspace(-15.0, 15.0, 16)
COLUMNS = 900
ROOM_M = np.array([[-10.0, -10.0, 0.0], [10.0, 10.0, 4.0]])
BRIGHT, DARK = 50.0, 1.0
AEROSOL_CODE = 12  # the aerosol stage's code, standing for a scan's own cleaning


@dataclass(frozen=True)
class Box:
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    intensity: float = BRIGHT
    scattered: bool = False  # aerosol: each beam returns from a random depth inside the box


def directions() -> tuple[np.ndarray, np.ndarray]:
    el, az = np.meshgrid(np.deg2rad(ELEVATIONS_DEG), 2 * np.pi * np.arange(COLUMNS) / COLUMNS,
                         indexing="ij")
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    ring = np.repeat(np.arange(len(ELEVATIONS_DEG)), COLUMNS)
    return d.reshape(-1, 3), ring


def _slabs(origin, d, lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (np.asarray(lo) - origin) / d, (np.asarray(hi) - origin) / d
    return np.nanmax(np.fmin(t1, t2), axis=1), np.nanmin(np.fmax(t1, t2), axis=1)


def cast(x_m: float, boxes=()) -> Cloud:
    """One scan from (x_m, 0, 1) in the sensor frame: the room and the boxes, nearest hit."""
    origin = np.array([x_m, 0.0, 1.0])
    d, ring = directions()
    _, t_room = _slabs(origin, d, ROOM_M[0], ROOM_M[1])  # inside the room: its far side
    t, intensity = t_room, np.full(len(d), BRIGHT)
    depth = np.random.default_rng(int(x_m * 1000)).random(len(d))
    for box in boxes:
        near, far = _slabs(origin, d, box.lo, box.hi)
        hit = (near <= far) & (near > 0) & (near < t)
        t = np.where(hit, near + depth * (far - near) if box.scattered else near, t)
        intensity = np.where(hit, box.intensity, intensity)
    p = d * t[:, None]
    return Cloud.from_arrays(p.astype(np.float32), intensity=intensity.astype(np.float32),
                             ring=ring.astype(np.uint16))


def pose(x_m: float) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = [x_m, 0.0, 1.0]
    return out


def world(cloud: Cloud, x_m: float) -> np.ndarray:
    return cloud.positions + pose(x_m)[:3, 3]


@dataclass(frozen=True)
class Own:
    """A scan's own cleaning: a stage code per point."""

    stage: np.ndarray


def own(cloud: Cloud, removed=None) -> Own:
    stage = np.zeros(len(cloud), dtype=np.uint8)
    if removed is not None:
        stage[removed] = AEROSOL_CODE
    return Own(stage)


def in_box(cloud: Cloud, x_m: float, box: Box, margin_m: float = 0.01) -> np.ndarray:
    w = world(cloud, x_m)
    return np.all((w >= np.asarray(box.lo) - margin_m) & (w <= np.asarray(box.hi) + margin_m),
                  axis=1)


CFG = TemporalConfig()


def judged(scans, xs, times, k, owns=None, cfg=CFG):
    """judge() of scan k against every other scan."""
    owns = owns or [own(s) for s in scans]
    prepared = [prepare(s, pose(x), t, o, cfg) for s, x, t, o in zip(scans, xs, times, owns)]
    return judge(prepared[k], {j: p for j, p in enumerate(prepared) if j != k}, cfg)


# --------------------------------------------------------------------------------------------
# range images and what a view saw


def test_range_image_rows_columns_and_own_points_are_supported():
    scan = cast(0.0)
    image = range_image(scan.positions, pose(0.0), scan.column("ring"))
    assert image.rows == 16 and image.columns == COLUMNS
    np.testing.assert_allclose(np.degrees(np.arcsin(image.sin_elevation)), ELEVATIONS_DEG,
                               atol=1e-3)
    clustered = range_image(scan.positions, pose(0.0))  # no ring field: rows from elevation
    np.testing.assert_array_equal(clustered.ranges_m, image.ranges_m)
    code = look(image, world(scan, 0.0), support_m=0.1, through_m=0.3) & VERDICT
    assert np.all(code == SUPPORTED)


def test_a_point_in_front_is_seen_through_behind_is_hidden_beyond_the_rows_unseen():
    image = range_image(cast(0.0).positions, pose(0.0))
    points = np.array([[5.0, 0.3, 1.2],      # in the air in front of the x = 10 wall
                       [10.5, 0.3, 1.2],     # behind the wall
                       [3.0, 0.0, 3.5]])     # 48 deg up: above the top row
    code = look(image, points, support_m=0.1, through_m=0.3) & VERDICT
    assert list(code) == [THROUGH, OCCLUDED, UNSEEN]


def test_a_floor_crossed_at_grazing_incidence_between_rows_is_supported():
    """The rows of the other view hit the floor well before and after the point; the floor
    between them (1 / R linear in the sine of the elevation) supports it."""
    image = range_image(cast(0.0).positions, pose(0.0))
    x = np.linspace(4.0, 8.0, 41)
    floor = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    code = look(image, floor, support_m=0.05, through_m=0.3) & VERDICT
    assert np.all(code == SUPPORTED)
    nearest_only = look(image, floor, support_m=0.05, through_m=0.3, smooth_ratio=-1.0)
    assert np.mean((nearest_only & VERDICT) == SUPPORTED) < 0.5  # the interpolation matters


# --------------------------------------------------------------------------------------------
# known answers on crafted scan pairs


XS = [0.0, 0.3, 0.6, 0.9, 1.2]
TIMES = [0.0, 0.25, 0.5, 0.75, 1.0]


def test_a_wall_seen_from_several_poses_is_supported_and_persistent():
    scans = [cast(x) for x in XS]
    result = judged(scans, XS, TIMES, 2)
    wall = world(scans[2], XS[2])[:, 0] > 9.99
    ev = result.evidence
    assert wall.sum() > 500
    assert np.all(ev.supported[wall] >= 3) and np.all(ev.through[wall] == 0)
    persistent = ev.persistent(CFG.persist_views, CFG.persist_share, CFG.persist_kept)
    assert persistent[wall].mean() > 0.99
    assert np.all(result.stage == KEPT)


BLOB = Box((5.0, -0.3, 0.8), (5.4, 0.3, 1.4), DARK, scattered=True)
# Dust that a scan's own cleaning removed: the window has seen aerosol.
DUST = Box((-6.0, -6.5, 0.5), (-5.0, -5.5, 1.5), DARK, scattered=True)


def with_dust(xs, boxes_of, k: int):
    """(scans, own cleanings): scan j holds boxes_of(j), scan k also DUST, which its own
    cleaning removed."""
    scans = [cast(x, [*boxes_of(j), *([DUST] if j == k else [])]) for j, x in enumerate(xs)]
    owns = [own(s, in_box(s, x, DUST) if j == k else None)
            for j, (s, x) in enumerate(zip(scans, xs))]
    return scans, owns


def test_a_blob_in_one_scan_only_is_seen_through_and_removed():
    """Aerosol that drifted away: a dark blob only in scan 2, kept by scan 2's own cleaning;
    the other scans' beams pass its place, so it is transient and removed (TEMPORAL)."""
    scans, owns = with_dust(XS, lambda j: [BLOB] if j == 2 else [], 0)
    result = judged(scans, XS, TIMES, 2, owns)
    assert result.aerosol_seen
    blob = in_box(scans[2], XS[2], BLOB)
    assert blob.sum() > 50
    ev = result.evidence
    assert np.all(ev.through[blob] >= 3) and np.all(ev.supported[blob] == 0)
    assert np.all(result.stage[blob] == TEMPORAL)
    assert np.all(result.stage[~blob] == KEPT)
    assert result.changes()["removed"] == blob.sum()


def test_a_window_whose_cleaning_removed_nothing_removes_nothing():
    """No scan's own cleaning removed a point: the window saw no aerosol, so the blob the other
    views see through stays (a clean stretch stays as single-scan cleaning left it)."""
    scans = [cast(x, [BLOB] if k == 2 else []) for k, x in enumerate(XS)]
    result = judged(scans, XS, TIMES, 2)
    blob = in_box(scans[2], XS[2], BLOB)
    assert np.all(result.evidence.through[blob] >= 3)
    assert not result.aerosol_seen and np.all(result.stage == KEPT)


def test_a_bright_blob_seen_through_stays_when_it_is_too_small_to_be_a_body():
    """Transient but bright (not dark): neither aerosol nor a moving body (too few points
    for a body), so it keeps its own verdict."""
    bright = Box(BLOB.lo, BLOB.hi, BRIGHT)
    scans = [cast(x, [bright] if k == 2 else []) for k, x in enumerate(XS)]
    result = judged(scans, XS, TIMES, 2, cfg=TemporalConfig(body_points=10_000))
    assert np.all(result.stage == KEPT) and not result.body.any()


def box_at(y_m: float, intensity: float = BRIGHT, bottom_m: float = 0.0) -> Box:
    return Box((5.0, y_m, bottom_m), (5.6, y_m + 0.8, 1.6), intensity)


def test_a_box_moving_as_one_body_is_a_moving_object_kept_or_removed_on_request():
    """A person-sized box crossing at 2 m/s: seen through by the other views, bright, and
    found again shifted in the view half a second later: a moving body, kept; with
    moving: remove it gets MOVING. Its dark bottom part (a tyre) goes with it."""
    ys = [-2.0 + 2.0 * t for t in TIMES]
    boxes = [[box_at(y, bottom_m=0.3), Box((5.0, y, 0.0), (5.6, y + 0.8, 0.3), DARK)]
             for y in ys]
    scans = [cast(x, b) for x, b in zip(XS, boxes)]
    body = in_box(scans[2], XS[2], boxes[2][0]) | in_box(scans[2], XS[2], boxes[2][1])
    result = judged(scans, XS, TIMES, 2)
    assert body.sum() > 100
    assert result.body[body].mean() > 0.95 and not result.body[~body].any()
    assert np.all(result.stage == KEPT)
    removing = judged(scans, XS, TIMES, 2, cfg=TemporalConfig(moving="remove"))
    assert np.all(removing.stage[removing.body] == MOVING)
    assert np.all(removing.stage[~removing.body] == KEPT)
    dark = in_box(scans[2], XS[2], boxes[2][1]) & (scans[2].column("intensity") == DARK)
    assert dark.sum() > 10 and removing.body[dark].mean() > 0.95


def test_a_bright_thing_not_found_moving_keeps_its_dark_parts():
    """A car too fast to match: in scan 2 only, bright with a dark bottom (a tyre), kept by
    scan 2's own cleaning. Not found moving, but a bright group: its dark part keeps its own
    verdict instead of going as aerosol."""
    car = [box_at(-0.4, bottom_m=0.3), Box((5.0, -0.4, 0.0), (5.6, 0.4, 0.3), DARK)]
    scans, owns = with_dust(XS, lambda j: car if j == 2 else [], 0)
    result = judged(scans, XS, TIMES, 2, owns)
    tyre = in_box(scans[2], XS[2], car[1]) & (scans[2].column("intensity") == DARK)
    assert tyre.sum() > 10 and not result.body.any()
    assert np.all(result.stage[~in_box(scans[2], XS[2], DUST)] == KEPT)


def test_a_dark_surface_seen_through_keeps_its_own_verdict():
    """A person in dark clothes, too dark to be a body and not matched: a surface of its own
    scan (its neighbouring returns at nearly the same range), so what its own cleaning kept
    stays, and so do the few returns of a dark shred just in front of it (alone, they go);
    the same place filled with scattered returns (aerosol) goes."""
    person = Box((5.0, -0.4, 0.0), (5.4, 0.4, 1.8), DARK)
    scans, owns = with_dust(XS, lambda j: [person] if j == 2 else [], 0)
    body = in_box(scans[2], XS[2], person)
    result = judged(scans, XS, TIMES, 2, owns)
    assert body.sum() > 50 and np.all(result.evidence.through[body] >= 2)
    assert result.aerosol_seen and np.all(result.stage[body] == KEPT)
    shred = Box((4.5, 0.2, 1.0), (4.52, 0.3, 1.1), DARK)  # a few returns in front of it
    scans, owns = with_dust(XS, lambda j: [person, shred] if j == 2 else [], 0)
    result = judged(scans, XS, TIMES, 2, owns)
    near = in_box(scans[2], XS[2], shred)
    assert 0 < near.sum() < CFG.body_points and np.all(result.stage[near] == KEPT)
    scans, owns = with_dust(XS, lambda j: [shred] if j == 2 else [], 0)
    result = judged(scans, XS, TIMES, 2, owns)
    assert np.all(result.stage[in_box(scans[2], XS[2], shred)] == TEMPORAL)  # alone: aerosol
    smoke = Box(person.lo, person.hi, DARK, scattered=True)
    scans, owns = with_dust(XS, lambda j: [smoke] if j == 2 else [], 0)
    result = judged(scans, XS, TIMES, 2, owns)
    assert (result.stage[in_box(scans[2], XS[2], smoke)] == TEMPORAL).mean() > 0.9


def test_a_dark_blob_moving_like_aerosol_is_not_a_body():
    """The same motion but dark and scattered: aerosol, not a body: removed."""
    ys = [-2.0 + 2.0 * t for t in TIMES]

    def blob(y):
        return Box(box_at(y).lo, box_at(y).hi, DARK, scattered=True)

    scans, owns = with_dust(XS, lambda j: [blob(ys[j])], 0)
    box = in_box(scans[2], XS[2], box_at(ys[2]))
    result = judged(scans, XS, TIMES, 2, owns)
    assert not result.body.any()
    assert (result.stage[box] == TEMPORAL).mean() > 0.9


TYRE = Box((4.0, 0.5, 0.0), (4.8, 1.3, 0.3), DARK)


def test_a_dark_static_box_removed_by_its_own_scan_stays():
    """A dark tyre that scan 2's own cleaning removed while the others kept it: every view
    supports it tightly and none sees through it, so it is persistent and kept."""
    scans = [cast(x, [TYRE]) for x in XS]
    tyre = in_box(scans[2], XS[2], TYRE)
    owns = [own(s, in_box(s, x, TYRE) if k == 2 else None) for k, (s, x) in
            enumerate(zip(scans, XS))]
    result = judged(scans, XS, TIMES, 2, owns)
    assert tyre.sum() > 20
    assert np.all(result.stage[tyre] == KEPT)
    assert result.changes()["kept"] == tyre.sum()


def test_a_dark_surface_every_scan_removed_is_kept_and_a_volume_there_is_not():
    """A dark tyre that every scan's own cleaning removed: no view kept it, but its returns lie
    on one smooth surface of its own scan, so it is an object, not aerosol: kept. The same
    place filled with scattered returns (aerosol, as every scan removed it) stays removed, and
    so does the smooth box when it is in one scan only (gone in the others: a plume)."""
    scans = [cast(x, [TYRE]) for x in XS]
    owns = [own(s, in_box(s, x, TYRE)) for s, x in zip(scans, XS)]
    result = judged(scans, XS, TIMES, 2, owns)
    tyre = in_box(scans[2], XS[2], TYRE)
    assert tyre.sum() > CFG.body_points and np.all(result.stage[tyre] == KEPT)
    assert result.changes()["kept"] == tyre.sum()
    volume = Box(TYRE.lo, TYRE.hi, DARK, scattered=True)
    scans = [cast(x, [volume]) for x in XS]
    owns = [own(s, in_box(s, x, volume)) for s, x in zip(scans, XS)]
    result = judged(scans, XS, TIMES, 2, owns)
    assert np.all(result.stage[in_box(scans[2], XS[2], volume)] == AEROSOL_CODE)
    # smooth but in scan 2 alone, the other views seeing through its place: a plume, removed
    smooth = Box(BLOB.lo, BLOB.hi, DARK)
    scans = [cast(x, [smooth] if k == 2 else []) for k, x in enumerate(XS)]
    owns = [own(s, in_box(s, x, smooth)) for s, x in zip(scans, XS)]
    result = judged(scans, XS, TIMES, 2, owns)
    plume = in_box(scans[2], XS[2], smooth)
    assert plume.sum() > CFG.body_points and np.all(result.evidence.through[plume] >= 2)
    assert np.all(result.stage[plume] == AEROSOL_CODE)


# A dark box round scan 2's sensor, nearer than shell_m: where the shell of aerosol round a
# sensor inside it lies, no surface is looked for.
NEAR = Box((XS[2] + 0.8, -0.4, 0.4), (XS[2] + 1.0, 0.4, 1.2), DARK)


def test_a_dark_surface_every_scan_removed_within_the_shell_stays_removed():
    """Nearer than shell_m there is nothing to rescue it with: the vote stays removed."""
    scans = [cast(x, [NEAR]) for x in XS]
    owns = [own(s, in_box(s, x, NEAR)) for s, x in zip(scans, XS)]
    result = judged(scans, XS, TIMES, 2, owns)
    near = in_box(scans[2], XS[2], NEAR)
    assert near.sum() > CFG.body_points
    assert np.linalg.norm(scans[2].positions[near], axis=1).max() < CFG.shell_m
    assert np.all(result.stage[near] == AEROSOL_CODE)


def test_the_vote_removes_what_most_views_removed_on_the_same_surface():
    """A dark surface that scan 2 kept but the four other scans removed as aerosol (within the
    shell, where no surface is looked for)."""
    scans = [cast(x, [NEAR]) for x in XS]
    owns = [own(s, in_box(s, x, NEAR) if k != 2 else None) for k, (s, x) in
            enumerate(zip(scans, XS))]
    near = in_box(scans[2], XS[2], NEAR)
    result = judged(scans, XS, TIMES, 2, owns)
    assert (result.stage[near] == TEMPORAL).mean() > 0.9
    without = judged(scans, XS, TIMES, 2, owns, cfg=TemporalConfig(vote=False))
    assert np.all(without.stage == KEPT)


# --------------------------------------------------------------------------------------------
# windows and the session pass


def test_neighbours_known_answers():
    times = np.arange(10) * 0.1
    positions = np.column_stack([np.arange(10) * 0.5, np.zeros(10), np.zeros(10)])
    assert list(neighbours(times, positions, 5, window_s=0.35, views=3)) == [2, 3, 4, 6, 7, 8]
    assert list(neighbours(times, positions, 5, window_s=0.45, views=2)) == [1, 4, 6, 9]
    assert list(neighbours(times, positions, 0, window_s=0.25, views=5)) == [1, 2]
    assert list(neighbours(times, positions, 5, window_s=1.0, views=3,
                           max_distance_m=1.0)) == [3, 4, 6, 7]


def test_session_windows_need_times_in_order():
    positions = np.zeros((3, 3))
    with pytest.raises(InputError, match="in order"):
        session_windows(np.array([0.0, 0.2, 0.1]), positions, window_s=1.0, views=2)
    with pytest.raises(InputError, match="scan times"):
        session_windows(np.array([0.0, 0.1]), positions, window_s=1.0, views=2)


def test_sliding_holds_only_what_the_windows_need():
    times = np.arange(40) * 0.1
    windows = session_windows(times, np.zeros((40, 3)), window_s=0.3, views=3)
    held, seen = [], []

    def items():
        for i in range(40):
            held.append(i)
            yield i

    prepared = set()

    def prepare_item(i, item):
        prepared.add(i)
        return item * 10

    for i, item, views in sliding(items(), windows, prepare_item):
        seen.append(i)
        assert item == 10 * i and sorted(views) == list(windows[i])
        assert all(v == 10 * j for j, v in views.items())
        assert max(held) <= i + 3  # read at most the window ahead
    assert seen == list(range(40)) and prepared == set(range(40))


def test_clean_session_partitions_every_scan_and_drops_what_it_no_longer_needs():
    xs = np.arange(8) * 0.3
    times = np.arange(8) * 0.25
    scans, owns = with_dust(xs, lambda j: [BLOB] if j == 3 else [], 3)
    results = list(clean_session(zip(scans, owns), np.stack([pose(x) for x in xs]),
                                 times, window_s=0.6, views=2))
    assert len(results) == 8
    for scan, result in zip(scans, results):
        assert len(result.stage) == len(scan)
        assert len(result.clean) + len(result.smoke) == len(scan)
        assert len(result.views) <= 4
    assert results[3].changes()["removed"] == in_box(scans[3], xs[3], BLOB).sum()
    assert all(r.changes()["removed"] == 0 for k, r in enumerate(results) if k != 3)
    assert STAGE_NAMES[TEMPORAL] == "temporal" and STAGE_NAMES[MOVING] == "moving"


def test_the_dark_gate_reads_the_field_the_cleaning_read_as_intensity():
    """A scan whose cleaning read ``reflectivity`` as its intensity: the blob is dark there (and
    bright in ``intensity``), so it is removed; with no such field nothing is dark."""
    scans, dusty = with_dust(XS, lambda j: [BLOB] if j == 2 else [], 0)
    renamed = [Cloud.from_arrays(s.positions, reflectivity=s.column("intensity"),
                                 intensity=np.full(len(s), BRIGHT, np.float32),
                                 ring=s.column("ring")) for s in scans]
    owns = [ReadAs(o.stage, "reflectivity") for o in dusty]
    blob = in_box(renamed[2], XS[2], BLOB)
    assert np.all(judged(renamed, XS, TIMES, 2, owns).stage[blob] == TEMPORAL)
    owns = [ReadAs(o.stage, None) for o in dusty]
    assert np.all(judged(renamed, XS, TIMES, 2, owns).stage == KEPT)


@dataclass(frozen=True)
class ReadAs:
    """A scan's own cleaning that read ``intensity_field`` as its intensity."""

    stage: np.ndarray
    intensity_field: str | None


def test_bad_inputs_and_options():
    scan = cast(0.0)
    with pytest.raises(InputError, match="stage codes"):
        prepare(scan, pose(0.0), 0.0, Own(np.zeros(3, np.uint8)), CFG)
    with pytest.raises(InputError, match="poses"):
        list(clean_session([(scan, own(scan))], np.eye(3), [0.0]))
    with pytest.raises(ConfigError, match="temporal.views"):
        TemporalConfig(views=0)
    with pytest.raises(ConfigError, match="temporal.moving"):
        TemporalConfig(moving="drop")


# --------------------------------------------------------------------------------------------
# the movers of the simulator


@pytest.fixture(scope="module")
def moving_session():
    from smokeclean.sim import simulate_session

    return simulate_session("vlp16", "tunnel", "none", frames=3, walkers=2, vehicles=1,
                            dark_objects=True, seed=5)


def test_movers_are_labelled_objects_with_their_own_sources(moving_session):
    from smokeclean.sim import (
        LABEL_OBJECT,
        MOVING_SOURCES,
        SOURCE_MAT,
        SOURCE_MOVING_VEHICLE,
        SOURCE_TYRE,
        SOURCE_WALKER,
    )

    for scan in moving_session.scans:
        source, label = scan.column("source"), scan.column("label")
        for code in (SOURCE_WALKER, SOURCE_MOVING_VEHICLE):
            assert (source == code).sum() > 20
        assert np.all(label[np.isin(source, MOVING_SOURCES + (SOURCE_MAT,))] == LABEL_OBJECT)
        near_tyre = (source == SOURCE_TYRE) & (np.linalg.norm(scan.positions, axis=1) < 6)
        assert near_tyre.sum() > 20  # the dark tyres near the start
    assert moving_session.walkers == 2 and moving_session.vehicles == 1


def test_movers_move_as_bodies_between_frames(moving_session):
    from smokeclean.sim import SOURCE_MOVING_VEHICLE

    centres = []
    for scan, p in zip(moving_session.scans, moving_session.poses):
        w = scan.positions @ p[:3, :3].T + p[:3, 3]
        centres.append(w[scan.column("source") == SOURCE_MOVING_VEHICLE].mean(axis=0))
    step = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    assert np.all((step > 0.1) & (step < 0.3))  # 1.5 to 2.5 m/s at 10 Hz, driving away


def test_movers_are_deterministic_and_leave_runs_without_them_unchanged(moving_session):
    from smokeclean.sim import simulate_scan, simulate_session

    again = simulate_session("vlp16", "tunnel", "none", frames=3, walkers=2, vehicles=1,
                             dark_objects=True, seed=5)
    for a, b in zip(again.scans, moving_session.scans):
        for name in a.fields:
            np.testing.assert_array_equal(a.fields[name], b.fields[name])
    plain = simulate_scan("vlp16", "tunnel", "none", seed=5)
    explicit = simulate_scan("vlp16", "tunnel", "none", seed=5, walkers=0, vehicles=0,
                             dark_objects=False)
    for name in plain.fields:
        np.testing.assert_array_equal(plain.fields[name], explicit.fields[name])
    with pytest.raises(ConfigError, match="walkers"):
        simulate_scan("vlp16", "tunnel", "none", walkers=-1)


def test_the_shell_round_the_sensor_known_answers():
    """A dark point nearer than shell_m that at least 3 views saw unhidden, none supported
    tightly and at most one supported, is aerosol (TEMPORAL); one supported by two views, one
    supported tightly, one only two views saw (or one hid), one beyond the shell, a bright one,
    and any without ranges, keep their own verdict."""
    def counts(*values):
        return np.array(values, dtype=np.int16)

    evidence = Evidence(seen=counts(4, 4, 4, 4, 2, 4, 4, 4),
                        supported=counts(1, 0, 2, 1, 0, 0, 0, 0),
                        tight=counts(0, 0, 0, 1, 0, 0, 0, 0), supported_removed=counts(*[0] * 8),
                        through=counts(*[0] * 8), occluded=counts(0, 0, 0, 0, 0, 2, 0, 0))
    ranges = np.array([1.0, 1.4, 1.0, 1.0, 1.0, 1.0, 2.0, 1.0])
    dark = np.array([True] * 7 + [False])
    stage = np.zeros(8, dtype=np.uint8)
    nobody = np.zeros(8, dtype=bool)
    out = decide(stage, evidence, dark, nobody, CFG, None, ranges)
    assert list(out) == [TEMPORAL, TEMPORAL, KEPT, KEPT, KEPT, KEPT, KEPT, KEPT]
    assert np.all(decide(stage, evidence, dark, nobody, CFG) == KEPT)
    wider = decide(stage, evidence, dark, nobody, TemporalConfig(shell_m=2.5), None, ranges)
    assert wider[6] == TEMPORAL
