"""Which renderer works here, and the child process that does the rendering.

Rendering runs in a child process (:mod:`smokeclean.render._worker`) so that nothing Open3D does
(an uncatchable abort in a Vulkan loader without a driver, a segfault when two backends meet) can
take the caller down. The first call probes the backends in order, each in a fresh child, and keeps
the first child that renders a test frame alive for every later picture of this process: the
start-up cost (about 0.5 s, mostly ``import open3d``) is paid once.

Backends, in order of preference (override with ``SMOKECLEAN_RENDER_BACKEND=legacy|filament``):

``legacy``
    Open3D's legacy ``Visualizer(visible=False)``; with no display it renders through Mesa's EGL on
    the CPU. Needs only what ``import open3d`` already needs (``libegl1``, ``libgl1``, which pull in
    Mesa's software driver). The child runs without ``DISPLAY`` so it never opens a window.
``filament``
    Open3D's ``OffscreenRenderer``; needs Vulkan: ``libvulkan1`` and ``mesa-vulkan-drivers``.
"""

from __future__ import annotations

import atexit
import json
import os
import queue
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from smokeclean.errors import RenderUnavailableError

BACKENDS = ("legacy", "filament")
INSTALL_HINT = ("install Mesa's EGL (apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or "
                "Vulkan for Filament (apt-get install libvulkan1 mesa-vulkan-drivers)")
PROBE_TIMEOUT_S = 90.0

_lock = threading.RLock()
_state: dict = {"pid": None, "status": None, "worker": None}


class _Worker:
    """One rendering child process speaking the JSON-lines protocol of ``_worker``."""

    def __init__(self, backend: str):
        self.backend = backend
        env = dict(os.environ)
        package_root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [package_root, env.get("PYTHONPATH")]))
        if backend == "legacy" and sys.platform.startswith("linux"):
            # Headless EGL, the same picture with or without a desktop, and no window flashing up.
            env.pop("DISPLAY", None)
            env.pop("WAYLAND_DISPLAY", None)
        self.log = tempfile.TemporaryFile(mode="w+b")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "smokeclean.render._worker", backend],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log, env=env,
            text=True, bufsize=1)
        self.replies: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.replies.put(line)
        self.replies.put(None)

    def log_tail(self) -> str:
        """The last meaningful line the child wrote on stderr."""
        try:
            self.log.seek(0)
            lines = [line.strip() for line in self.log.read().decode(errors="replace").splitlines()]
        except (OSError, ValueError):
            return ""
        lines = [line for line in lines if line and "INFO" not in line]
        return lines[-1] if lines else ""

    def request(self, message: dict, timeout: float) -> dict:
        """Send one request; the reply, or ``{"ok": False, "error": ...}`` if the child died."""
        try:
            self.process.stdin.write(json.dumps(message) + "\n")
            self.process.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            pass
        try:
            line = self.replies.get(timeout=timeout)
        except queue.Empty:
            self.close()
            return {"ok": False,
                    "error": f"{self.backend} renderer did not answer in {timeout:.0f} s"}
        if line is None:
            code = self.process.wait()
            tail = self.log_tail()
            return {"ok": False, "error": f"{self.backend} renderer died (exit code {code})"
                    + (f": {tail}" if tail else "")}
        return json.loads(line)

    def close(self) -> None:
        if self.process.poll() is None:
            try:
                self.process.stdin.write(json.dumps({"op": "quit"}) + "\n")
                self.process.stdin.flush()
                self.process.wait(timeout=5)
            except (OSError, ValueError, subprocess.TimeoutExpired):
                self.process.kill()
                self.process.wait()
        self.log.close()


def _candidates() -> tuple[str, ...]:
    forced = os.environ.get("SMOKECLEAN_RENDER_BACKEND", "").strip().lower()
    if forced in BACKENDS:
        return (forced,)
    return BACKENDS


def _reset_after_fork() -> None:
    if _state["pid"] != os.getpid():
        _state.update(pid=os.getpid(), status=None, worker=None)


def _probe() -> tuple[bool, str]:
    reasons = []
    for backend in _candidates():
        try:
            worker = _Worker(backend)
        except OSError as error:
            reasons.append(f"{backend}: cannot start ({error})")
            continue
        answer = worker.request({"op": "probe"}, PROBE_TIMEOUT_S)
        if answer.get("ok"):
            _state["worker"] = worker
            return True, f"rendering with Open3D's {backend} backend"
        worker.close()
        reasons.append(f"{backend}: {answer.get('error', 'failed')}")
    return False, f"headless rendering is unavailable ({'; '.join(reasons)}); {INSTALL_HINT}"


def rendering_status() -> tuple[bool, str]:
    """Whether pictures can be rendered here, and a one-line message.

    Probes the backends in a child process the first time; the answer is cached for this process.
    When rendering cannot work the message names the Debian packages to install.
    """
    with _lock:
        _reset_after_fork()
        if _state["status"] is None:
            _state["status"] = _probe()
        return _state["status"]


def rendering_backend() -> str | None:
    """The backend in use in this process (``legacy`` or ``filament``), None if none works."""
    ok, _ = rendering_status()
    worker = _state["worker"]
    return worker.backend if ok and worker is not None else None


def render_frames(frames: list[dict], background, timeout: float) -> list[float]:
    """Have the child render ``frames`` (see ``_worker``); the per-frame seconds.

    Raises RenderUnavailableError when no backend works or the child fails.
    """
    with _lock:
        ok, message = rendering_status()
        if not ok:
            raise RenderUnavailableError(message)
        worker = _state["worker"]
        answer = worker.request({"op": "render", "frames": frames, "background": list(background)},
                                timeout)
        if not answer.get("ok"):
            if worker.process.poll() is not None:
                # The child is gone: the next picture probes again.
                worker.close()
                _state.update(status=None, worker=None)
            raise RenderUnavailableError(
                f"rendering failed: {answer.get('error', 'unknown error')}")
        return answer.get("seconds", [])


def close_renderer() -> None:
    """Stop the rendering child of this process (it is stopped at exit anyway)."""
    with _lock:
        worker = _state["worker"]
        if worker is not None and _state["pid"] == os.getpid():
            worker.close()
        _state.update(status=None, worker=None)


atexit.register(close_renderer)
