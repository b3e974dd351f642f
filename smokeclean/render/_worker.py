"""The rendering process: ``python -m smokeclean.render._worker BACKEND``.

Open3D's renderers can abort the whole process (a Vulkan loader without a driver) or segfault (two
backends in one process), so smokeclean renders in this child process, one backend per process.
It reads one JSON request per line on stdin and answers one JSON line on its original stdout;
everything Open3D prints goes to stderr.

Requests: ``{"op": "probe"}``, ``{"op": "render", "frames": [...], "background": [r, g, b]}``
where each frame is ``{"positions": file.npy, "colors": file.npy, "out": file.npy, "width": w,
"height": h, "point_size": px, "camera": {eye, center, up, fov_deg}, "near": d, "far": d}``, and
``{"op": "quit"}``. Replies: ``{"ok": true, ...}`` or ``{"ok": false, "error": "one line"}``.
"""

from __future__ import annotations

import gc
import json
import os
import sys
import time

import numpy as np

BACKENDS = ("legacy", "filament")


class LegacyBackend:
    """Open3D's legacy ``Visualizer`` with a hidden window: Mesa EGL when there is no display."""

    name = "legacy"

    def __init__(self, o3d):
        self.o3d = o3d
        self.vis = None
        self.size = None

    def _window(self, width: int, height: int):
        if self.size != (width, height):
            if self.vis is not None:
                self.vis.destroy_window()
            self.vis = self.o3d.visualization.Visualizer()
            if not self.vis.create_window(width=width, height=height, visible=False):
                self.vis = None
                raise RuntimeError("the legacy Visualizer could not create an offscreen window "
                                   "(no EGL and no display)")
            self.size = (width, height)
        return self.vis

    def render(self, positions, colors, camera, width, height, point_size, near, far, background):
        o3d = self.o3d
        vis = self._window(width, height)
        option = vis.get_render_option()
        option.background_color = np.asarray(background, dtype=np.float64)
        option.point_size = float(point_size)
        option.light_on = False
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(positions.astype(np.float64)))
        cloud.colors = o3d.utility.Vector3dVector(colors.astype(np.float64))
        vis.clear_geometries()
        vis.add_geometry(cloud, reset_bounding_box=True)
        control = vis.get_view_control()
        control.set_constant_z_near(near)
        control.set_constant_z_far(far)
        params = o3d.camera.PinholeCameraParameters()
        params.intrinsic = o3d.camera.PinholeCameraIntrinsic(width, height,
                                                             np.asarray(camera["intrinsic"]))
        params.extrinsic = np.asarray(camera["extrinsic"])
        if not control.convert_from_pinhole_camera_parameters(params, allow_arbitrary=True):
            raise RuntimeError("the legacy Visualizer refused the camera")
        vis.poll_events()
        # do_render draws the frame once; a separate update_renderer() would draw it twice.
        image = np.asarray(vis.capture_screen_float_buffer(do_render=True))
        vis.clear_geometries()
        return np.clip(np.rint(image * 255.0), 0, 255).astype(np.uint8)


class FilamentBackend:
    """Open3D's ``OffscreenRenderer`` (Filament); needs Vulkan (Mesa's lavapipe on the CPU)."""

    name = "filament"

    def __init__(self, o3d):
        self.o3d = o3d
        self.renderer = None
        self.material = None
        self.size = None

    def render(self, positions, colors, camera, width, height, point_size, near, far, background):
        o3d = self.o3d
        rendering = o3d.visualization.rendering
        if self.size != (width, height):
            if self.renderer is not None:
                # Empty the old scene before the renderer goes, or Filament aborts.
                self.renderer.scene.clear_geometry()
                self.renderer = None
                self.material = None
                gc.collect()
            self.renderer = rendering.OffscreenRenderer(width, height)
            self.renderer.scene.view.set_post_processing(False)
            self.size = (width, height)
        scene = self.renderer.scene
        scene.set_background([*map(float, background), 1.0])
        cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(positions.astype(np.float32)))
        cloud.point.colors = o3d.core.Tensor(colors.astype(np.float32))
        # Keep the material alive as long as the scene may use it (Filament aborts otherwise).
        self.material = rendering.MaterialRecord()
        self.material.shader = "defaultUnlit"
        self.material.point_size = float(point_size)
        if scene.has_geometry("cloud"):
            scene.remove_geometry("cloud")
        scene.add_geometry("cloud", cloud, self.material)
        self.renderer.setup_camera(float(camera["fov_deg"]), np.asarray(camera["center"]),
                                   np.asarray(camera["eye"]), np.asarray(camera["up"]),
                                   float(near), float(far))
        image = np.asarray(self.renderer.render_to_image())
        return np.ascontiguousarray(image[:, :, :3]).astype(np.uint8)


def camera_request(view, width: int, height: int) -> dict:
    """A camera as the backends take it: both the look-at form and the pinhole matrices."""
    return {**view.to_dict(), "intrinsic": view.intrinsic(width, height).tolist(),
            "extrinsic": view.extrinsic().tolist()}


def _probe(backend) -> dict:
    positions = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.2, 0.0]])
    colors = np.array([[1.0, 0.0, 0.0]] * 3)
    from smokeclean.render.camera import Camera

    view = Camera(eye=(0.1, 0.1, 2.0), center=(0.1, 0.1, 0.0), up=(0.0, 1.0, 0.0), fov_deg=30.0)
    camera = camera_request(view, 64, 48)
    start = time.perf_counter()
    image = backend.render(positions, colors, camera, 64, 48, 5.0, 0.1, 10.0, (1.0, 1.0, 1.0))
    red = (image[:, :, 0] > 150) & (image[:, :, 1] < 100) & (image[:, :, 2] < 100)
    if image.shape != (48, 64, 3) or not red.any():
        return {"ok": False, "error": f"{backend.name} rendered a blank test frame"}
    return {"ok": True, "seconds": time.perf_counter() - start}


def _render(backend, request: dict) -> dict:
    seconds = []
    for frame in request["frames"]:
        start = time.perf_counter()
        positions = np.load(frame["positions"])
        colors = np.load(frame["colors"])
        image = backend.render(positions, colors, frame["camera"], int(frame["width"]),
                               int(frame["height"]), frame["point_size"], frame["near"],
                               frame["far"], request.get("background", (1.0, 1.0, 1.0)))
        np.save(frame["out"], image)
        seconds.append(time.perf_counter() - start)
    return {"ok": True, "seconds": seconds}


def main(argv: list[str]) -> int:
    if len(argv) != 1 or argv[0] not in BACKENDS:
        print(f"usage: python -m smokeclean.render._worker {{{','.join(BACKENDS)}}}",
              file=sys.stderr)
        return 2
    # Answers go to the original stdout; Open3D's own messages to stderr.
    reply_stream = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr

    def reply(message: dict) -> None:
        reply_stream.write(json.dumps(message) + "\n")
        reply_stream.flush()

    try:
        from smokeclean._open3d import open3d

        o3d = open3d()
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    except Exception as error:  # any import failure is reported, not raised
        reply({"ok": False, "error": f"cannot import Open3D: {error}".splitlines()[0]})
        return 1
    backend = (LegacyBackend if argv[0] == "legacy" else FilamentBackend)(o3d)
    for line in sys.stdin:
        try:
            request = json.loads(line)
            op = request.get("op")
            if op == "quit":
                break
            if op == "probe":
                reply(_probe(backend))
            elif op == "render":
                reply(_render(backend, request))
            else:
                reply({"ok": False, "error": f"unknown request {op!r}"})
        except Exception as error:  # the parent gets a one-line answer instead of a dead pipe
            text = str(error).strip().splitlines()
            reply({"ok": False, "error": f"{type(error).__name__}: {text[0] if text else ''}"})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
