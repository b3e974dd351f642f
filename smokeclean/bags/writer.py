"""Writing cleaned bags with rosbags' writers: two copies of a bag, every message as it is but
the scans of one topic, which hold their kept points in one copy and their removed points in
the other.

Each output bag is written in a scratch folder beside its final path under the name it will
have (:func:`smokeclean.io.atomic.atomic_tree`), so a ROS2 bag's ``metadata.yaml`` names its own
storage file, and renamed into place when complete. The format, ROS2 version (8 or 9),
compression and custom data follow the source. The split files of one ROS1 recording are
written file by file, each to its own outputs.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag1.reader import decompressors as ros1_decompressors
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer

from smokeclean.bags.codec import decode, encode
from smokeclean.bags.reader import (
    ROSBAG1,
    ROSBAG2_MCAP,
    Bag,
    bag_format,
    bag_paths,
    cloud_connections,
    deserialize,
    messages,
    open_bag,
    ros2_metadata,
)
from smokeclean.errors import OutputError
from smokeclean.io.atomic import atomic_tree


def _check_output(src: Path, dst: Path, replace: bool) -> None:
    if dst.resolve() == src.resolve() or src.resolve() in dst.resolve().parents:
        raise OutputError(f"{dst}: is the input bag or inside it; write the cleaned bag "
                          f"elsewhere")
    if src.is_dir():
        if dst.exists() and not replace:
            raise OutputError(f"{dst}: exists; a ROS2 bag is a folder, written only where "
                              f"nothing is: remove it or choose another name")
        if dst.suffix == ".bag":
            raise OutputError(f"{dst}: a ROS2 bag folder must not end in .bag (that names a "
                              f"ROS1 bag); choose another name")
    elif dst.suffix != src.suffix:
        raise OutputError(f"{dst}: the cleaned bag is in the input's format and must end in "
                          f"{src.suffix}; rename the output")


@contextlib.contextmanager
def _bag_output(src: Path, dst: Path, fmt: str, replace: bool) -> Iterator[Path]:
    """Yield the path where the writer creates the bag; on success it appears at ``dst``. A
    bare ROS2 storage file is taken out of the folder the writer makes around it."""
    _check_output(src, dst, replace)
    with atomic_tree(dst) as path:
        if src.is_dir() or fmt == ROSBAG1:
            yield path
        else:  # rosbags writes a ROS2 folder <stem>/ holding <stem><suffix>
            folder = path.with_name(dst.stem)
            yield folder
            os.replace(folder / dst.name, path)


def _source_compression(reader: AnyReader) -> str | None:
    """The chunk compression of the source file (ROS1 ``bz2``/``lz4``, MCAP ``zstd``) or None.

    rosbags' API tells a bag's chunk compression only through its readers' chunk lists; this is
    the one place that looks at them (no data is read).
    """
    (source,) = reader.readers
    if not reader.is2:
        names = {decompress: name for name, decompress in ros1_decompressors.items()}
        used = {names.get(chunk.decompressor, "none") for chunk in source.chunks.values()}
        used.discard("none")
        return min(used) if used else None
    storages = getattr(source.storage, "storages", [source.storage])
    compressed = any(getattr(chunk, "compression", "") for storage in storages
                     for chunk in getattr(storage, "chunks", []))
    return "zstd" if compressed else None


def _ros1_writer(reader: AnyReader, path: Path) -> Ros1Writer:
    """A ROS1 writer at ``path`` compressing chunks as the source bag does."""
    writer = Ros1Writer(path)
    compression = _source_compression(reader)
    if compression:
        writer.set_compression(Ros1Writer.CompressionFormat[compression.upper()])
    return writer


def _ros2_writer(reader: AnyReader, src: Path, path: Path, fmt: str) -> Ros2Writer:
    """A ROS2 writer at ``path`` with the source's storage, version (8 or 9), compression and
    custom data."""
    info = ros2_metadata(src) if src.is_dir() else {}
    writer = Ros2Writer(path, version=9 if int(info.get("version", 9)) >= 9 else 8,
                        storage_plugin=StoragePlugin.MCAP if fmt == ROSBAG2_MCAP
                        else StoragePlugin.SQLITE3)
    mode = str(info.get("compression_mode") or "").upper()
    if mode in ("FILE", "MESSAGE"):
        writer.set_compression(CompressionMode[mode], CompressionFormat.ZSTD)
    elif fmt == ROSBAG2_MCAP and _source_compression(reader):
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    for key, value in (info.get("custom_data") or {}).items():
        writer.set_custom_data(str(key), str(value))
    return writer


def _add_connection(writer: Ros1Writer | Ros2Writer, reader: AnyReader, source: Connection,
                    topic: str) -> Connection:
    """A connection on ``topic`` with the type, definition, hash and options of ``source``."""
    if isinstance(writer, Ros1Writer):
        return writer.add_connection(topic, source.msgtype, msgdef=source.msgdef.data,
                                     md5sum=source.digest, callerid=source.ext.callerid,
                                     latching=source.ext.latching)
    if source.msgdef.format == MessageDefinitionFormat.NONE or not source.digest:
        definition = {"typestore": reader.typestore}
    else:
        definition = {"msgdef": source.msgdef.data, "rihs01": source.digest}
    return writer.add_connection(topic, source.msgtype,
                                 serialization_format=source.ext.serialization_format,
                                 offered_qos_profiles=source.ext.offered_qos_profiles,
                                 **definition)


Masks = Callable[[int], "np.ndarray | None"]


def write_cleaned_bag(src: Bag, clean: Path | Sequence[Path], smoke: Path | Sequence[Path],
                      topic: str | None, masks: Masks, replace: bool = False,
                      drop_failed: bool = False) -> list[Path]:
    """Copy the bag ``src`` to ``clean`` and ``smoke`` (same format; one output per split file)
    with the scans of ``topic`` split between them.

    Every message of every other topic is copied unchanged into both (raw bytes, connection,
    type, definition, log time). PointCloud2 message i of ``topic`` (counted over the split
    files in order) holds its points where ``masks(i)`` is False in ``clean`` and those where it
    is True in ``smoke``; both keep the message's log time, header and field layout.
    ``masks(i)`` None (a scan that failed) passes message i through unchanged into ``clean``,
    or leaves it out with ``drop_failed``; ``smoke`` has no message for it. Existing ROS2 bag
    folders are replaced only with ``replace``. Returns the outputs, clean ones first.
    """
    sources, cleans, smokes = bag_paths(src), bag_paths(clean), bag_paths(smoke)
    if not len(sources) == len(cleans) == len(smokes):
        raise OutputError(f"{len(cleans)} and {len(smokes)} outputs for the {len(sources)} "
                          f"files of {sources[0]}")
    first = 0
    for source, kept, removed in zip(sources, cleans, smokes):
        first += _write_one(source, (kept, removed), topic, masks, first, replace, drop_failed)
    return cleans + smokes


def _write_one(src: Path, dst: tuple[Path, Path], topic: str | None, masks: Masks, first: int,
               replace: bool, drop_failed: bool) -> int:
    """Write the clean and smoke copies of one bag file whose first scan is scan ``first`` of
    the recording; returns how many scans it holds."""
    fmt = bag_format(src)
    with open_bag(src) as reader, contextlib.ExitStack() as stack:
        clouds = {connection.id for connection in cloud_connections(reader, src, topic)}
        topic = next(c.topic for c in reader.connections if c.id in clouds)
        types = reader.typestore
        serialize = types.serialize_cdr if reader.is2 else types.serialize_ros1
        writers = []
        for path in dst:
            where = stack.enter_context(_bag_output(src, path, fmt, replace))
            writer = (_ros2_writer(reader, src, where, fmt) if reader.is2
                      else _ros1_writer(reader, where))
            writers.append(stack.enter_context(writer))
        added: dict[tuple, Connection] = {}  # one output connection per distinct source

        def output(k: int, source: Connection) -> Connection:
            key = (k, repr((source.topic, source.msgtype, source.msgdef, source.digest,
                            source.ext)))
            if key not in added:
                added[key] = _add_connection(writers[k], reader, source, source.topic)
            return added[key]

        copies = [{c.id: output(k, c) for c in reader.connections} for k in (0, 1)]
        index = first
        for connection, log_time_ns, raw in messages(reader, src):
            if connection.id not in clouds:
                for k in (0, 1):
                    writers[k].write(copies[k][connection.id], log_time_ns, raw)
                continue
            number, index = index, index + 1
            where = f"{src}: {topic} message {number}"
            mask = masks(number)
            if mask is None:
                if not drop_failed:
                    writers[0].write(copies[0][connection.id], log_time_ns, raw)
                continue
            message = deserialize(reader, raw, connection, where)
            cloud = decode(message, where)
            if len(mask) != len(cloud):
                raise OutputError(f"{where}: a mask of {len(mask)} points for a scan of "
                                  f"{len(cloud)}; clean the session again with --force")
            for k, part in ((0, cloud.select(~mask)), (1, cloud.select(mask))):
                writers[k].write(copies[k][connection.id], log_time_ns,
                                 serialize(encode(message, part, where), connection.msgtype))
    return index - first
