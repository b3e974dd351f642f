"""Make a plain ``import open3d`` work on machines without the system libusb.

Open3D's Linux wheels link ``libusb-1.0.so.0``, which headless machines often lack. Installing
smokeclean puts ``smokeclean-libusb.pth`` into site-packages; Python runs its one line at
start-up, which puts :class:`OpenThreeDFinder` first on ``sys.meta_path``. The finder finds
nothing: when ``open3d`` is imported it takes itself off ``sys.meta_path``, loads a libusb
(:func:`smokeclean._open3d.preload_libusb`) and lets the import go on as usual. Until then each
import costs one string comparison, and start-up imports nothing but this module and ``sys``.

A top-level module, not part of the ``smokeclean`` package, so that start-up does not import
smokeclean (and numpy).
"""

import sys


class OpenThreeDFinder:
    """A meta path finder that finds nothing: it preloads libusb when ``open3d`` is imported."""

    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        if fullname == "open3d":
            uninstall()
            try:
                from smokeclean._open3d import preload_libusb
            except ImportError:  # smokeclean itself is gone: nothing to preload
                return None
            preload_libusb()
        return None


def install() -> None:
    """Put the finder first on ``sys.meta_path``: once, on Linux (where Open3D links libusb),
    and only before ``open3d`` is imported."""
    if sys.platform.startswith("linux") and "open3d" not in sys.modules and \
            OpenThreeDFinder not in sys.meta_path:
        sys.meta_path.insert(0, OpenThreeDFinder)


def uninstall() -> None:
    while OpenThreeDFinder in sys.meta_path:
        sys.meta_path.remove(OpenThreeDFinder)
