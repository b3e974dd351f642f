"""smokeclean: remove smoke and dust from 3D LiDAR point clouds.

>>> import smokeclean
>>> cloud = smokeclean.load("scan.pcd")                      # doctest: +SKIP
>>> result = smokeclean.clean(cloud, preset="default")       # doctest: +SKIP
>>> smokeclean.save(result.clean, "scan.clean.pcd")          # doctest: +SKIP
"""

__version__ = "0.1.0"

from smokeclean.cloud import Cloud  # noqa: E402
from smokeclean.errors import SmokecleanError  # noqa: E402


def load(path, format=None):
    """Read a point cloud (PCD, PLY, KITTI .bin, LAS or LAZ) into a :class:`Cloud`; a 0-point
    file gives an empty cloud with its fields."""
    from smokeclean.io import load as _load

    return _load(path, format=format)


def save(cloud, path, format=None, **options):
    """Write ``cloud`` atomically; the format follows the extension unless ``format`` is given.

    Options go to the writer: ``data="binary" | "binary_compressed" | "ascii"`` for PCD,
    ``data="binary" | "ascii"`` for PLY, ``drop_fields=True`` to let KITTI .bin drop what it
    cannot hold.
    """
    from smokeclean.io import save as _save

    return _save(cloud, path, format=format, **options)


def clean(cloud, preset=None, config=None, **overrides):
    """Run the filter pipeline (preset ``default`` unless a preset or config is given); see
    :func:`smokeclean.pipeline.clean`."""
    from smokeclean.pipeline import clean as _clean

    return _clean(cloud, preset=preset, config=config, **overrides)


__all__ = ["Cloud", "SmokecleanError", "clean", "load", "save", "__version__"]
