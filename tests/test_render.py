"""Pictures: colours, cameras, view files, and real renders read back pixel by pixel."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smokeclean.errors import ConfigError, InputError
from smokeclean.render import (
    ENVIRONMENT,
    SMOKE,
    Camera,
    frame_views,
    intensity_colors,
    label_colors,
    load_view,
    normalise_intensity,
    preset_camera,
    render_cloud,
    render_comparison,
    save_view,
    stage_colors,
    stage_legend,
)
from smokeclean.render.camera import ZOOM_MIN_HALF_M, zoom_extent
from smokeclean.render.layout import GAP_PX, INSET_MARGIN_PX, TITLE_PX, inset_size
from smokeclean.render.overlays import (
    footprint,
    nice_length,
    outline_mask,
    projected_mask,
    scale_bar,
)

STAGES = ["kept", "intensity", "doscor"]


# --- colours --------------------------------------------------------------------------------------

def test_normalise_intensity_is_scale_free():
    values = np.linspace(0.0, 1.0, 101)
    for scale in (1.0, 255.0, 65535.0):
        assert np.allclose(normalise_intensity(values * scale), normalise_intensity(values))
    t = normalise_intensity(values)
    assert t.min() == 0.0 and t.max() == 1.0 and np.all(np.diff(t) >= 0)


def test_normalise_intensity_degenerate_inputs():
    assert np.all(normalise_intensity(np.full(10, 7.0)) == 0.5)
    assert np.all(normalise_intensity(np.full(3, np.nan)) == 0.5)
    assert normalise_intensity(np.array([])).shape == (0,)
    t = normalise_intensity(np.array([0.0, np.nan, 10.0, 5.0]))
    assert t[1] == 0.5 and t[0] < t[3] < t[2]


def test_intensity_colors_are_grey_and_strong_returns_dark():
    colors = intensity_colors(np.array([0.0, 50.0, 100.0]))
    assert colors.shape == (3, 3)
    assert np.allclose(colors[:, 0], colors[:, 1]) and np.allclose(colors[:, 1], colors[:, 2])
    assert colors[0, 0] > colors[1, 0] > colors[2, 0]
    assert colors.max() < 0.7  # never as light as the white page


def test_stage_colors_known_answers():
    stage = np.array([0, 1, 2, 0, 9], dtype=np.uint8)
    colors = stage_colors(stage, STAGES)
    assert np.allclose(colors[0], ENVIRONMENT) and np.allclose(colors[3], ENVIRONMENT)
    assert np.allclose(colors[1], SMOKE)
    assert np.allclose(colors[2], (1.0, 0.55, 0.0))
    assert np.allclose(colors[4], (0.5, 0.5, 0.5))  # a code with no name is grey
    assert [name for name, _ in stage_legend(stage, STAGES)] == ["kept", "intensity", "doscor"]
    assert [name for name, _ in stage_legend(np.array([2, 2]), STAGES)] == ["doscor"]


def test_unknown_stage_names_get_distinct_colours():
    colors = stage_colors(np.array([1, 2]), ["kept", "alpha", "beta"])
    assert not np.allclose(colors[0], colors[1])
    assert not np.allclose(colors[0], SMOKE) and not np.allclose(colors[0], ENVIRONMENT)


def test_label_colors_known_answers():
    colors, legend = label_colors(np.array([0, 1, 2, 1], dtype=np.uint8))
    assert np.allclose(colors[0], ENVIRONMENT) and np.allclose(colors[1], SMOKE)
    assert [name for name, _ in legend] == ["environment", "aerosol", "small object"]
    colors, legend = label_colors(np.array([0.0, 1.0]))  # read back as float64
    assert np.allclose(colors[1], SMOKE) and len(legend) == 2


# --- cameras --------------------------------------------------------------------------------------

def _cloud(seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform([-3.0, 10.0, -1.0], [40.0, 25.0, 6.0], size=(2000, 3))


@pytest.mark.parametrize("preset", ["bev", "orbit"])
@pytest.mark.parametrize("size", [(1280, 720), (600, 900)])
def test_preset_frames_the_whole_extent(preset, size):
    positions = _cloud()
    camera = preset_camera(preset, positions, size)
    low, high = positions.min(axis=0), positions.max(axis=0)
    corners = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1])
                        for z in (low[2], high[2])])
    for points in (positions, corners):
        pixels, depth = camera.project(points, *size)
        assert np.all(depth > 0)
        assert np.all((pixels[:, 0] >= 0) & (pixels[:, 0] <= size[0] - 1))
        assert np.all((pixels[:, 1] >= 0) & (pixels[:, 1] <= size[1] - 1))
    pixels, _ = camera.project(corners, *size)
    # Framed, not lost in the middle: the extent fills most of one image dimension.
    span = pixels.max(axis=0) - pixels.min(axis=0)
    assert max(span[0] / size[0], span[1] / size[1]) > 0.7
    near, far = camera.clip_range(positions)
    _, depth = camera.project(positions, *size)
    assert near < depth.min() and depth.max() < far


def test_bev_looks_down_with_x_right_and_y_up():
    camera = preset_camera("bev", _cloud(), (800, 800))
    right, up, forward = camera.axes()
    assert np.allclose(forward, [0, 0, -1]) and np.allclose(right, [1, 0, 0])
    assert np.allclose(up, [0, 1, 0])


def test_sensor_camera_sits_at_the_origin():
    positions = _cloud()
    camera = preset_camera("sensor", positions, (1280, 720))
    assert camera.eye == (0.0, 0.0, 0.0)
    assert np.allclose(camera.axes()[2], [1, 0, 0])
    along_y = preset_camera("sensor", positions, (1280, 720), axis="main")
    assert abs(along_y.axes()[2][2]) < 1e-12  # horizontal
    pixels, depth = camera.project(np.array([[10.0, 0.0, 0.0]]), 1280, 720)
    assert depth[0] == pytest.approx(10.0) and np.allclose(pixels[0], [639.5, 359.5])


def test_degenerate_clouds_still_get_a_camera():
    for positions in (np.zeros((1, 3)), np.zeros((0, 3)), np.full((4, 3), np.nan)):
        camera = preset_camera("bev", positions, (64, 48))
        assert np.all(np.isfinite(camera.eye))


def test_unproject_inverts_project():
    camera = preset_camera("orbit", _cloud(), (640, 480))
    points = _cloud(1)[:50]
    pixels, depth = camera.project(points, 640, 480)
    for k in range(0, 50, 7):
        back = camera.unproject(pixels[k:k + 1], depth[k], 640, 480)
        assert np.allclose(back[0], points[k], atol=1e-9)


def _yard(seed=0):
    """A 100 m x 100 m ground plane and a dust blob of about 1 m at (10, 5, 1): the blob is a
    dot when the whole yard is framed."""
    rng = np.random.default_rng(seed)
    ground = np.column_stack([rng.uniform(-50, 50, (30000, 2)), rng.normal(0, 0.05, 30000)])
    blob = rng.normal([10.0, 5.0, 1.0], 0.4, size=(3000, 3))
    positions = np.vstack([ground, blob])
    stage = np.zeros(len(positions), dtype=np.uint8)
    stage[30000:] = 1
    return positions, stage


@pytest.mark.parametrize("preset", ["bev", "orbit"])
def test_zoom_frames_the_focus_and_its_surroundings(preset):
    positions, stage = _yard()
    size = (400, 300)
    views = frame_views(preset, positions, size, stage > 0)
    assert views.whole == preset_camera(preset, positions, size)
    blob = positions[stage > 0]
    pixels, depth = views.main.project(blob, *size)
    low, high = np.percentile(blob, [1, 99], axis=0)
    inside = np.all((blob >= low) & (blob <= high), axis=1)
    assert np.all(depth > 0)
    assert np.all((pixels[inside] >= 0).all(axis=1) & (pixels[inside] < size).all(axis=1))
    span = np.ptp(pixels[inside], axis=0)
    assert max(span[0] / size[0], span[1] / size[1]) > 0.25  # framed, not a dot
    whole_span = np.ptp(views.whole.project(blob, *size)[0][inside], axis=0)
    assert span.max() > 8 * whole_span.max()
    box_low, box_high = zoom_extent(blob)
    assert np.all(box_high - box_low >= 2 * ZOOM_MIN_HALF_M - 1e-9)
    assert np.all(box_low < low) and np.all(box_high > high)


def test_no_zoom_when_it_would_not_help():
    positions, stage = _yard()
    size = (400, 300)
    everywhere = np.ones(len(positions), dtype=bool)
    for camera, focus in [("bev", None), ("bev", np.zeros(len(positions), bool)),
                          ("bev", everywhere), ("sensor", stage > 0)]:
        views = frame_views(camera, positions, size, focus)
        assert views.whole is None
        assert views.main == preset_camera(camera, positions, size)
    given = preset_camera("orbit", positions, size)
    assert frame_views(given, positions, size, stage > 0) == type(views)(given)
    with pytest.raises(InputError, match="focus"):
        frame_views("bev", positions, size, stage[:-1] > 0)


def test_scale_bar_matches_the_projection():
    positions, stage = _yard()
    size = (400, 300)
    views = frame_views("bev", positions, size, stage > 0)
    bar = scale_bar(views.main, positions, size)
    assert bar.label == f"{bar.length_m:g} m" and bar.length_m in (1.0, 2.0, 5.0)
    # two points bar.length_m apart on the ground, where the view looks
    centre = np.array(views.main.center)
    ends = np.array([[centre[0], centre[1], 1.0], [centre[0] + bar.length_m, centre[1], 1.0]])
    pixels, _ = views.main.project(ends, *size)
    assert abs(np.linalg.norm(pixels[1] - pixels[0]) - bar.length_px) < 0.02 * bar.length_px
    assert 0.05 * size[0] < bar.length_px <= 0.2 * size[0]
    orbit = preset_camera("orbit", positions, size)
    assert "from the camera" in scale_bar(orbit, positions, size).label  # perspective: says where
    assert scale_bar(views.main, np.full((3, 3), np.nan), size) is None


@pytest.mark.parametrize("value, expected", [(1.0, 1.0), (1.99, 1.0), (2.0, 2.0), (4.9, 2.0),
                                             (7.0, 5.0), (0.3, 0.2), (1234.0, 1000.0)])
def test_nice_length(value, expected):
    assert nice_length(value) == pytest.approx(expected)


def test_outline_surrounds_the_points_it_marks():
    positions, stage = _yard()
    size = (400, 300)
    views = frame_views("bev", positions, size, stage > 0)
    blob = positions[stage > 0]
    points = projected_mask(views.main, blob, size)
    outline = outline_mask(views.main, blob, size)
    assert points.any() and np.all(outline[points])
    assert outline.mean() < 0.6 and outline.sum() > 2 * points.sum()


def test_footprint_frames_the_zoomed_area_in_the_whole_view():
    positions, stage = _yard()
    size = (400, 300)
    small = inset_size(size)
    views = frame_views("bev", positions, size, stage > 0)
    corners = footprint(views.main, views.whole, size, small)
    centre, _ = views.whole.project(np.array([views.main.center]), *small)
    assert corners.shape == (4, 2)
    assert np.all(corners.min(axis=0) < centre[0]) and np.all(corners.max(axis=0) > centre[0])
    # the zoomed area is a tenth of the inset or less across
    assert np.ptp(corners[:, 0]) < 0.1 * small[0]


def test_view_file_round_trip(tmp_path):
    camera = preset_camera("orbit", _cloud(), (1280, 720))
    path = save_view(camera, tmp_path / "views" / "session.json")
    assert set(json.loads(path.read_text())) == {"eye", "center", "up", "fov_deg"}
    assert load_view(path) == camera


def test_bad_view_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_view(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ConfigError, match="not valid JSON"):
        load_view(bad)
    bad.write_text(json.dumps({"eye": [0, 0, 1], "center": [0, 0, 1]}))
    with pytest.raises(ConfigError, match="coincide"):
        load_view(bad)
    bad.write_text(json.dumps({"eye": [0, 0, 1], "center": [0, 0, 0], "zoom": 2}))
    with pytest.raises(ConfigError, match="zoom"):
        load_view(bad)
    with pytest.raises(ConfigError, match="fov_deg"):
        Camera(eye=(0, 0, 1), center=(0, 0, 0), up=(0, 1, 0), fov_deg=0.0)


# --- real renders ---------------------------------------------------------------------------------

def _scene(seed=0):
    """A wall at x = 10 m, a smoke blob at x = 5 m in front of it; stage codes for both."""
    rng = np.random.default_rng(seed)
    wall = np.column_stack([np.full(30000, 10.0), rng.uniform(-5, 5, 30000),
                            rng.uniform(-1, 3, 30000)])
    smoke = rng.normal([5.0, 0.0, 1.0], 0.3, size=(4000, 3))
    positions = np.vstack([wall, smoke])
    stage = np.zeros(len(positions), dtype=np.uint8)
    stage[30000:] = 1
    stage[-1000:] = 2
    return positions, stage


def _read_png(path):
    import matplotlib.image

    image = matplotlib.image.imread(path)
    return (np.asarray(image)[:, :, :3] * 255).round().astype(np.uint8)


def _red(image):
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r > 150) & (g < 90) & (b < 90)


def _dark(image):
    return image.astype(int).sum(axis=-1) < 200


def _light(image):
    return image.astype(int).min(axis=-1) > 240


def _blue(image):
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r < 90) & (g > 80) & (g < 160) & (b > 170)


def _panels(image, panel):
    """The three panel images of a comparison, without the titles and the legend band."""
    width, height = panel
    return [image[TITLE_PX:TITLE_PX + height, k * (width + GAP_PX):k * (width + GAP_PX) + width]
            for k in range(3)]


def test_render_cloud_sensor_view_puts_smoke_where_it_projects(renderer, tmp_path):
    positions, stage = _scene()
    colors = stage_colors(np.minimum(stage, 1), STAGES)
    size = (640, 360)
    path = tmp_path / "sensor.png"
    camera = render_cloud(positions, colors, path, camera="sensor", size=size)
    image = _read_png(path)
    assert image.shape == (360, 640, 3)
    assert _light(image).mean() > 0.3  # white page
    pixels, _ = camera.project(np.array([[5.0, 0.0, 1.0], [10.0, 4.0, 0.0]]), *size)
    (sc, sr), (wc, wr) = np.rint(pixels).astype(int)
    assert _red(image[sr - 4:sr + 5, sc - 4:sc + 5]).mean() > 0.5  # blob centre is red
    assert _dark(image[wr - 4:wr + 5, wc - 4:wc + 5]).mean() > 0.3  # the wall is dark
    assert _red(image).mean() > 0.005 and _dark(image).mean() > 0.05
    assert not list(tmp_path.glob(".*tmp*"))  # nothing left behind by the atomic write


def test_render_comparison_three_panels(renderer, tmp_path):
    positions, stage = _scene()
    path = tmp_path / "comparison.png"
    panel = (400, 300)
    camera = render_comparison(positions, stage, STAGES, path, camera="bev", size=panel,
                               zoom=False)
    assert camera == preset_camera("bev", positions, panel)
    image = _read_png(path)
    assert image.shape[1] == 3 * panel[0] + 2 * GAP_PX
    raw, cleaned, smoke = _panels(image, panel)
    assert _dark(raw).mean() > 0.01 and _dark(cleaned).mean() > 0.01
    assert not _red(cleaned).any() and not _blue(raw).any()  # no inset without a zoom
    assert _red(smoke).mean() > 0.002
    assert _dark(smoke[:-30]).mean() < 0.001  # no environment in the smoke panel (bar aside)
    # the raw panel marks the removed points: red only on their outline
    marked = outline_mask(camera, positions[stage > 0], panel)
    from scipy.ndimage import binary_dilation

    near = binary_dilation(marked, iterations=3)
    assert _red(raw).sum() > 50 and not (_red(raw) & ~near).any()


def test_render_comparison_zooms_on_the_removed_points(renderer, tmp_path):
    positions, stage = _yard()
    panel = (400, 300)
    path = tmp_path / "zoom.png"
    camera = render_comparison(positions, stage, STAGES, path, size=panel)
    views = frame_views("bev", positions, panel, stage > 0)
    assert camera == views.main
    raw, cleaned, smoke = _panels(_read_png(path), panel)
    # the removed points fill the smoke panel where they project, red
    blob = projected_mask(camera, positions[stage > 0], panel)
    rows, cols = np.nonzero(blob)
    assert np.ptp(cols) > 0.25 * panel[0]
    assert _red(smoke)[blob].mean() > 0.5
    # the raw panel: dark points under the blob, a red outline around it, the whole view inset
    # in the upper-left corner with the zoomed area ringed in blue
    assert _dark(raw)[blob].mean() > 0.3
    width, height = inset_size(panel)
    inset = (slice(INSET_MARGIN_PX, INSET_MARGIN_PX + height),
             slice(INSET_MARGIN_PX, INSET_MARGIN_PX + width))
    outside = np.ones(panel[::-1], dtype=bool)
    outside[inset] = False
    ring = outline_mask(camera, positions[stage > 0], panel) & ~blob
    assert _red(raw)[ring & outside].any()
    assert _blue(raw[inset]).any() and not _blue(raw[outside]).any()
    assert not _red(cleaned).any()
    # a scale bar in the lower-left corner of each panel: a dark run of its length
    bar = scale_bar(camera, positions, panel)
    for image in (raw, cleaned, smoke):
        rows = _dark(image[-24:-12, :panel[0] // 2])
        assert abs(rows.sum(axis=1).max() - bar.length_px) < 4


def test_render_comparison_by_stage_has_a_legend(renderer, tmp_path):
    positions, stage = _scene()
    path = tmp_path / "stages.png"
    render_comparison(positions, stage, STAGES, path, camera="orbit", size=(400, 300),
                      color="stage", intensity=np.linspace(0, 255, len(positions)))
    image = _read_png(path)
    orange = (image[..., 0] > 200) & (image[..., 1] > 100) & (image[..., 1] < 180) & \
             (image[..., 2] < 60)
    assert _red(image).any() and orange.any()


def test_nothing_removed_gives_an_empty_smoke_panel(renderer, tmp_path):
    positions, _ = _scene()
    path = tmp_path / "clean.png"
    render_comparison(positions, np.zeros(len(positions), np.uint8), STAGES, path,
                      size=(200, 150))
    assert not _red(_read_png(path)).any()


def test_bad_inputs_leave_no_png(tmp_path):
    positions, stage = _scene()
    with pytest.raises(InputError):
        render_comparison(positions, stage[:-1], STAGES, tmp_path / "x.png")
    with pytest.raises(ConfigError):
        render_cloud(positions, np.zeros_like(positions), tmp_path / "x.png", size=(0, 10))
    with pytest.raises(ConfigError):
        render_cloud(positions, np.zeros_like(positions), tmp_path / "x.png", camera="top")
    assert list(tmp_path.iterdir()) == []


# --- the view command -----------------------------------------------------------------------------

def _write_clouds(folder):
    import smokeclean
    from smokeclean import Cloud

    positions, stage = _scene()
    positions = positions.astype(np.float32)
    intensity = np.where(stage > 0, 1.0, 40.0).astype(np.float32)
    env, smoke = stage == 0, stage > 0
    smokeclean.save(Cloud.from_arrays(positions[env], intensity=intensity[env]),
                    folder / "scan.clean.pcd")
    smokeclean.save(Cloud.from_arrays(positions[smoke], intensity=intensity[smoke]),
                    folder / "scan.smoke.pcd")
    smokeclean.save(Cloud.from_arrays(positions, intensity=intensity, stage=stage),
                    folder / "scan.marked.pcd")


def _invoke(*args, env=None):
    from click.testing import CliRunner

    from smokeclean.cli.view_cmd import view

    return CliRunner().invoke(view, [str(a) for a in args], env=env)


def test_view_screenshot_clean_and_smoke(renderer, tmp_path):
    _write_clouds(tmp_path)
    out = tmp_path / "view.png"
    result = _invoke(tmp_path / "scan.clean.pcd", tmp_path / "scan.smoke.pcd", "--screenshot",
                     out, "--camera", "sensor", "--size", "480x270", "--save-view",
                     tmp_path / "v.json")
    assert result.exit_code == 0, result.output
    image = _read_png(out)
    assert image.shape[1] == 480
    assert _red(image).mean() > 0.005 and _dark(image).mean() > 0.02
    again = tmp_path / "again.png"
    result = _invoke(tmp_path / "scan.marked.pcd", "--color", "stage", "--camera",
                     tmp_path / "v.json", "--size", "480x270", "--screenshot", again)
    assert result.exit_code == 0, result.output
    assert _red(_read_png(again)).any()


def test_view_zooms_on_the_smoke_unless_whole_view(renderer, tmp_path):
    import smokeclean
    from smokeclean import Cloud

    positions, stage = _yard()
    smokeclean.save(Cloud.from_arrays(positions[stage == 0]), tmp_path / "yard.clean.pcd")
    smokeclean.save(Cloud.from_arrays(positions[stage > 0]), tmp_path / "yard.smoke.pcd")
    views = {}
    for args in ([], ["--whole-view"]):
        out = tmp_path / f"view{len(args)}.png"
        result = _invoke(tmp_path / "yard.clean.pcd", tmp_path / "yard.smoke.pcd", "--size",
                         "400x300", "--screenshot", out, "--save-view",
                         tmp_path / f"v{len(args)}.json", *args)
        assert result.exit_code == 0, result.output
        views[bool(args)] = load_view(tmp_path / f"v{len(args)}.json")
        image = _read_png(out)
        assert _blue(image).any() != bool(args)  # the inset's frame only when zoomed
    whole = preset_camera("bev", positions.astype(np.float32), (400, 300))
    assert np.allclose(views[True].eye, whole.eye, atol=1e-3)
    assert views[False].eye[2] < 0.2 * views[True].eye[2]


@pytest.mark.parametrize("args, message", [
    (["missing.pcd", "--screenshot", "o.png"], "no such file"),
    (["scan.clean.pcd", "--color", "label", "--screenshot", "o.png"], "no 'label' field"),
    (["scan.clean.pcd", "--size", "big", "--screenshot", "o.png"], "--size"),
    (["scan.clean.pcd", "--camera", "top", "--screenshot", "o.png"], "unknown camera"),
    (["scan.clean.pcd"], "--screenshot"),
])
def test_view_errors_are_one_line(tmp_path, monkeypatch, args, message):
    _write_clouds(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    result = _invoke(*args)
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in result.output
    assert not (tmp_path / "o.png").exists()
