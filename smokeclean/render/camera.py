"""Cameras for pictures of clouds: presets framed from the cloud's extent, and view files.

A :class:`Camera` is a pinhole: ``eye`` (where it sits), ``center`` (what it looks at), ``up`` and a
vertical field of view in degrees. The same camera gives the same picture with either rendering
backend, and a camera saved to a view file (JSON) makes every picture of a session comparable.

Presets (see :func:`preset_camera`):

``bev``
    Bird's-eye view: straight down the -z axis, x to the right and y up the image, with a narrow
    field of view from far away so it looks orthographic.
``sensor``
    From the sensor origin looking along +x (or along the cloud's main horizontal axis).
``orbit``
    An oblique three-quarter view from above and behind-left of the cloud.

Pure numpy; no Open3D here.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smokeclean.errors import ConfigError, InputError, OutputError

PRESETS = ("bev", "sensor", "orbit")

#: Fraction of the frame left free around the cloud by the automatic framing.
MARGIN = 0.05


@dataclass(frozen=True)
class Camera:
    """A pinhole camera. Units: metres, degrees."""

    eye: tuple[float, float, float]
    center: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_deg: float = 60.0  # vertical field of view

    def __post_init__(self) -> None:
        for name in ("eye", "center", "up"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ConfigError(f"camera {name} must be three finite numbers, got {value}")
            object.__setattr__(self, name, value)
        fov = float(self.fov_deg)
        if not 0.5 <= fov <= 170.0:
            raise ConfigError(f"camera fov_deg must be within [0.5, 170] degrees, got {fov:g}")
        object.__setattr__(self, "fov_deg", fov)
        forward = np.subtract(self.center, self.eye)
        if np.linalg.norm(forward) < 1e-9:
            raise ConfigError("camera eye and center coincide; they must differ")
        if np.linalg.norm(np.cross(forward, self.up)) < 1e-9 * np.linalg.norm(forward):
            raise ConfigError("camera up is parallel to the viewing direction; choose another up")

    # --- geometry -------------------------------------------------------------------------------

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit vectors (right, true up, forward) of the image in world coordinates."""
        forward = np.subtract(self.center, self.eye)
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, self.up)
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        return right, up, forward

    def extrinsic(self) -> np.ndarray:
        """4x4 world-to-camera matrix, camera axes x right, y down, z forward (OpenCV/Open3D)."""
        right, up, forward = self.axes()
        rotation = np.stack([right, -up, forward])
        matrix = np.eye(4)
        matrix[:3, :3] = rotation
        matrix[:3, 3] = -rotation @ np.asarray(self.eye)
        return matrix

    def intrinsic(self, width: int, height: int) -> np.ndarray:
        """3x3 pinhole matrix for an image of ``width`` x ``height`` pixels (square pixels)."""
        focal = (height / 2.0) / math.tan(math.radians(self.fov_deg) / 2.0)
        return np.array([[focal, 0.0, width / 2.0 - 0.5],
                         [0.0, focal, height / 2.0 - 0.5],
                         [0.0, 0.0, 1.0]])

    def project(self, positions: np.ndarray, width: int,
                height: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) as (column, row) and depths (N,) of world points."""
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        cam = positions @ self.extrinsic()[:3, :3].T + self.extrinsic()[:3, 3]
        depth = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            pixels = (cam @ self.intrinsic(width, height).T)[:, :2] / depth[:, None]
        return pixels, depth

    def unproject(self, pixels: np.ndarray, depth: float, width: int,
                  height: int) -> np.ndarray:
        """World points (N, 3) seen at pixel coordinates (N, 2) (column, row) at ``depth`` metres
        along the viewing direction: the inverse of :meth:`project`."""
        pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        rays = np.column_stack([pixels, np.ones(len(pixels))]) @ \
            np.linalg.inv(self.intrinsic(width, height)).T
        rotation, translation = self.extrinsic()[:3, :3], self.extrinsic()[:3, 3]
        return (rays * float(depth) - translation) @ rotation

    def clip_range(self, positions: np.ndarray) -> tuple[float, float]:
        """Near and far clipping distances that keep every point in front of the camera."""
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        if len(positions) == 0:
            return 0.01, 100.0
        depth = (positions - np.asarray(self.eye)) @ self.axes()[2]
        far = float(depth.max()) if depth.size else 1.0
        far = max(far, 1e-3) * 1.05 + 1e-3
        ahead = depth[depth > 0]
        nearest = float(ahead.min()) if ahead.size else far * 1e-3
        near = max(min(nearest * 0.5, far * 1e-3), far * 1e-6, 1e-4)
        return near, far

    # --- files ----------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        return {"eye": list(self.eye), "center": list(self.center), "up": list(self.up),
                "fov_deg": self.fov_deg}

    @classmethod
    def from_dict(cls, data: dict, source: str = "view") -> Camera:
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: a view is a JSON object with eye, center, up, fov_deg")
        unknown = set(data) - {"eye", "center", "up", "fov_deg"}
        if unknown:
            raise ConfigError(f"{source}: unknown view key(s) {', '.join(sorted(unknown))} "
                              "(allowed: eye, center, up, fov_deg)")
        missing = {"eye", "center"} - set(data)
        if missing:
            raise ConfigError(f"{source}: the view lacks {', '.join(sorted(missing))}")
        try:
            return cls(eye=tuple(data["eye"]), center=tuple(data["center"]),
                       up=tuple(data.get("up", (0.0, 0.0, 1.0))),
                       fov_deg=data.get("fov_deg", 60.0))
        except (TypeError, ValueError) as error:
            raise ConfigError(f"{source}: bad view value ({error})") from None


def save_view(camera: Camera, path: str | os.PathLike) -> Path:
    """Write ``camera`` to a JSON view file (atomically) and return its path."""
    from smokeclean.io.atomic import atomic_path

    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(camera.to_dict(), indent=2) + "\n")
    except OSError as error:
        raise OutputError(f"cannot write view file {path}: {error.strerror or error}") from None
    return path


def load_view(path: str | os.PathLike) -> Camera:
    """Read a JSON view file written by :func:`save_view` (or by hand)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(f"view file {path} does not exist") from None
    except OSError as error:
        raise InputError(f"cannot read view file {path}: {error.strerror or error}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ConfigError(f"{path}: not valid JSON ({error.msg}, line {error.lineno})") from None
    return Camera.from_dict(data, source=str(path))


# --- presets --------------------------------------------------------------------------------------

def _extent(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    finite = positions[np.isfinite(positions).all(axis=1)]
    if len(finite) == 0:
        return np.full(3, -1.0), np.full(3, 1.0)
    low, high = finite.min(axis=0), finite.max(axis=0)
    # A flat or single-point cloud still gets a frame of at least 1 m.
    pad = np.maximum(0.0, 0.5 - (high - low) / 2.0)
    return low - pad, high + pad


def frame_camera(positions: np.ndarray, direction, up, fov_deg: float,
                 aspect: float, margin: float = MARGIN) -> Camera:
    """A camera looking along ``direction`` that fits the whole extent of ``positions``.

    The eye is pulled back along ``direction`` until all eight corners of the axis-aligned bounding
    box (hence every point) fall inside the frustum, ``margin`` of the half-frame left free.
    ``aspect`` is width / height.
    """
    low, high = _extent(positions)
    center = (low + high) / 2.0
    corners = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1])
                        for z in (low[2], high[2])]) - center
    forward = np.asarray(direction, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    tan_v = math.tan(math.radians(fov_deg) / 2.0) * (1.0 - margin)
    tan_h = tan_v * aspect
    along = corners @ forward
    distance = max(float(np.max(np.abs(corners @ right) / tan_h - along)),
                   float(np.max(np.abs(corners @ true_up) / tan_v - along)))
    # Keep every corner in front of the eye.
    distance = max(distance, float(np.max(-along)) + 1e-3 * float(np.ptp(corners)) + 1e-6)
    eye = center - distance * forward
    return Camera(eye=tuple(eye), center=tuple(center), up=tuple(true_up), fov_deg=fov_deg)


def main_axis(positions: np.ndarray, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The cloud's main horizontal axis (unit, z = 0), pointing to where most points lie."""
    xy = np.asarray(positions, dtype=np.float64).reshape(-1, 3)[:, :2] - np.asarray(origin)[:2]
    xy = xy[np.isfinite(xy).all(axis=1)]
    if len(xy) < 2:
        return np.array([1.0, 0.0, 0.0])
    centred = xy - xy.mean(axis=0)
    _, vectors = np.linalg.eigh(centred.T @ centred)
    axis = vectors[:, -1]
    if np.count_nonzero(xy @ axis > 0) < len(xy) / 2:
        axis = -axis
    return np.array([axis[0], axis[1], 0.0])


def preset_camera(name: str, positions: np.ndarray, size: tuple[int, int] = (1280, 720), *,
                  origin=(0.0, 0.0, 0.0), axis: str = "x") -> Camera:
    """The camera preset ``name`` (``bev``, ``sensor``, ``orbit``) framed for ``positions``.

    ``size`` is the picture's (width, height), for the aspect ratio. For ``sensor``, ``origin`` is
    the sensor position and ``axis`` is ``"x"`` (look along +x) or ``"main"`` (along
    :func:`main_axis`).
    """
    width, height = size
    aspect = width / height
    if name == "bev":
        return frame_camera(positions, (0.0, 0.0, -1.0), (0.0, 1.0, 0.0), 10.0, aspect)
    if name == "orbit":
        azimuth, elevation = math.radians(225.0), math.radians(35.0)
        toward_eye = np.array([math.cos(elevation) * math.cos(azimuth),
                               math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
        return frame_camera(positions, -toward_eye, (0.0, 0.0, 1.0), 40.0, aspect)
    if name == "sensor":
        if axis == "x":
            forward = np.array([1.0, 0.0, 0.0])
        elif axis == "main":
            forward = main_axis(positions, origin)
        else:
            raise ConfigError(f"sensor camera axis must be 'x' or 'main', got {axis!r}")
        eye = np.asarray(origin, dtype=np.float64)
        # 90 degrees across the picture: what a forward-looking observer at the sensor sees.
        fov = math.degrees(2.0 * math.atan(math.tan(math.radians(45.0)) / aspect))
        return Camera(eye=tuple(eye), center=tuple(eye + forward), up=(0.0, 0.0, 1.0), fov_deg=fov)
    raise ConfigError(f"unknown camera {name!r}; choose one of {', '.join(PRESETS)} "
                      "or give a view file (.json)")


# --- zooming on a part of the cloud -------------------------------------------------------------

#: The zoom on a part of a cloud (the removed points) frames the 1st to 99th percentiles of the
#: part's coordinates (a few stray points far away do not undo it), widened on each side by
#: ZOOM_CONTEXT of that size and to at least ZOOM_MIN_HALF_M either side of its centre, so the
#: surroundings show.
ZOOM_PERCENTILES = (1.0, 99.0)
ZOOM_CONTEXT = 0.25
ZOOM_MIN_HALF_M = 2.0
#: A zoom that would cover more than this share of the whole view's picture is not worth it.
ZOOM_MAX_SHARE = 0.4
#: The presets that zoom (``sensor`` looks from the sensor and keeps its view).
ZOOM_PRESETS = ("bev", "orbit")


@dataclass(frozen=True)
class Views:
    """The camera of a picture and, when it zooms on a part of the cloud, the same preset framed
    on the whole cloud (for an inset); ``whole`` is None when ``main`` frames everything."""

    main: Camera
    whole: Camera | None = None


def zoom_extent(part: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) corners of the box a zoom on the points ``part`` (N, 3) frames."""
    part = np.asarray(part, dtype=np.float64).reshape(-1, 3)
    part = part[np.isfinite(part).all(axis=1)]
    low, high = np.percentile(part, ZOOM_PERCENTILES, axis=0)
    centre = (low + high) / 2.0
    half = np.maximum((high - low) * (0.5 + ZOOM_CONTEXT), ZOOM_MIN_HALF_M)
    return centre - half, centre + half


def _box_corners(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    return np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1])
                     for z in (low[2], high[2])])


def frame_views(camera, positions: np.ndarray, size: tuple[int, int],
                focus: np.ndarray | None = None) -> Views:
    """The cameras of a picture of ``positions``: ``camera`` as :func:`resolve_camera` makes it,
    or, with ``focus`` (a bool mask: the points to zoom on, e.g. the removed ones) and a preset
    of :data:`ZOOM_PRESETS`, that preset framed on the focus's :func:`zoom_extent`, with the
    preset framed on everything as ``whole``. No zoom (``whole`` None) for an empty focus, a
    view file or :class:`Camera`, or when the zoom would cover more than
    :data:`ZOOM_MAX_SHARE` of the whole picture."""
    whole = resolve_camera(camera, positions, size)
    if focus is None or not (isinstance(camera, str) and camera in ZOOM_PRESETS):
        return Views(whole)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    focus = np.asarray(focus, dtype=bool).reshape(-1)
    if focus.shape[0] != positions.shape[0]:
        raise InputError(f"focus has {focus.shape[0]} flags for {positions.shape[0]} points")
    part = positions[focus]
    if not np.isfinite(part).all(axis=1).any():
        return Views(whole)
    corners = _box_corners(*zoom_extent(part))
    width, height = size
    pixels, depth = whole.project(corners, width, height)
    if not np.all(depth > 0):
        return Views(whole)
    span = np.clip(pixels, 0, [width, height])
    share = float(np.prod(span.max(axis=0) - span.min(axis=0))) / (width * height)
    if share > ZOOM_MAX_SHARE:
        return Views(whole)
    return Views(preset_camera(camera, corners, size), whole)


def resolve_camera(camera, positions: np.ndarray, size: tuple[int, int]) -> Camera:
    """A :class:`Camera` from a preset name, a view-file path (``*.json``) or a Camera."""
    if isinstance(camera, Camera):
        return camera
    if isinstance(camera, dict):
        return Camera.from_dict(camera)
    text = os.fspath(camera)
    if text in PRESETS:
        return preset_camera(text, positions, size)
    if text.lower().endswith(".json"):
        return load_view(text)
    raise ConfigError(f"unknown camera {text!r}; choose one of {', '.join(PRESETS)} "
                      "or give a view file (.json)")
