"""Import Open3D on machines that lack the system libusb.

Open3D's wheels link ``libusb-1.0.so.0``; a fresh headless machine often has none, and
``import open3d`` then fails. The ``libusb-package`` wheel ships the library: loading it with
RTLD_GLOBAL before the import satisfies the dependency. Every Open3D import in smokeclean goes
through :func:`open3d`; a plain ``import open3d`` elsewhere gets :func:`preload_libusb` from the
start-up hook the install puts into site-packages (``_smokeclean_libusb.py``).
"""

from __future__ import annotations

import ctypes
import functools


def preload_libusb() -> None:
    """Load ``libusb-1.0.so.0`` globally: the system's if there is one, else the bundled one."""
    try:
        ctypes.CDLL("libusb-1.0.so.0", mode=ctypes.RTLD_GLOBAL)
        return
    except OSError:
        pass
    try:
        import libusb_package
    except ImportError:
        return
    path = libusb_package.get_library_path()
    if path is not None:
        ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)


@functools.cache
def open3d():
    """Return the ``open3d`` module, loading a bundled libusb first if the system has none."""
    preload_libusb()
    import open3d as o3d

    return o3d
