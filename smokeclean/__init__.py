"""smokeclean: remove smoke and dust from 3D LiDAR point clouds.

>>> import smokeclean
>>> cloud = smokeclean.load("scan.pcd")                      # doctest: +SKIP
>>> result = smokeclean.clean(cloud, preset="default")       # doctest: +SKIP
>>> smokeclean.save(result.clean, "scan.clean.pcd")          # doctest: +SKIP

``clean`` also takes an (N, 3) or (N, 4) array, a structured array, a dict of arrays or an Open3D
PointCloud, and ``result.clean_as(x)`` gives the kept points back in the kind of ``x``.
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
    """Run the filter pipeline (preset ``default`` unless a preset or config is given) on a
    Cloud, an (N, 3) / (N, 4) array, a structured array, a dict of arrays or an Open3D
    PointCloud; see :func:`smokeclean.pipeline.clean`."""
    from smokeclean.pipeline import clean as _clean

    return _clean(cloud, preset=preset, config=config, **overrides)


def as_cloud(obj):
    """``obj`` (an array, a structured array, a dict of arrays, an Open3D PointCloud) as a
    :class:`Cloud`; see :func:`smokeclean.interop.as_cloud`."""
    from smokeclean.interop import as_cloud as _as_cloud

    return _as_cloud(obj)


def from_open3d(pcd):
    """A :class:`Cloud` of an Open3D ``PointCloud`` (legacy or tensor), every attribute kept."""
    from smokeclean.interop.o3d import from_open3d as _from_open3d

    return _from_open3d(pcd)


def to_open3d(cloud, legacy=False, drop_fields=False):
    """An Open3D tensor ``PointCloud`` with every field (``legacy=True``: a legacy one, which
    holds points, colors, normals and covariances only); see
    :func:`smokeclean.interop.o3d.to_open3d`."""
    from smokeclean.interop.o3d import to_open3d as _to_open3d

    return _to_open3d(cloud, legacy=legacy, drop_fields=drop_fields)


__all__ = ["Cloud", "SmokecleanError", "as_cloud", "clean", "from_open3d", "load", "save",
           "to_open3d", "__version__"]
