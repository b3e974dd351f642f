"""Writing cleaned bags with rosbags' writers: every message copied as it is, but the scans of
one topic, which are replaced by their cleaned points.

Each output bag is written in a scratch folder beside its final path under the name it will
have (:func:`smokeclean.io.atomic.atomic_tree`), so a ROS2 bag's ``metadata.yaml`` names its own
storage file, and renamed into place when complete. The format, ROS2 version (8 or 9),
compression and custom data follow the source. The split files of one ROS1 recording are
written file by file, each to its own output.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag1.reader import decompressors as ros1_decompressors
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer

from smokeclean.bags.codec import encode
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
from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, OutputError
from smokeclean.io.atomic import atomic_tree

SMOKE_SUFFIX = "/smoke"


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


Parts = Callable[[int], "tuple[Cloud, Cloud] | None"]


def write_cleaned_bag(src: Bag, dst: Path | Sequence[Path], topic: str | None, parts: Parts,
                      replace: bool = False, drop_failed: bool = False) -> list[Path]:
    """Copy the bag ``src`` to ``dst`` (same format; one output per split file) with the scans of
    ``topic`` cleaned.

    Every message of every other topic is copied unchanged (raw bytes, connection, type,
    definition, log time). PointCloud2 message i of ``topic`` (counted over the split files in
    order) becomes ``clean`` and a message on ``<topic>/smoke`` holds ``smoke``, where
    ``(clean, smoke) = parts(i)`` must partition the scan's points; both keep the message's log
    time, header and field layout. ``parts(i)`` None (a scan that failed) passes message i
    through unchanged, or leaves it out with ``drop_failed``. An existing ROS2 bag folder is
    replaced only with ``replace``. Returns the outputs.
    """
    sources, outputs = bag_paths(src), bag_paths(dst)
    if len(sources) != len(outputs):
        raise OutputError(f"{len(outputs)} outputs for the {len(sources)} files of {sources[0]}")
    first = 0
    for source, output in zip(sources, outputs):
        first += _write_one(source, output, topic, parts, first, replace, drop_failed)
    return outputs


def _write_one(src: Path, dst: Path, topic: str | None, parts: Parts, first: int, replace: bool,
               drop_failed: bool) -> int:
    """Write the cleaned copy of one bag file whose first scan is scan ``first`` of the
    recording; returns how many scans it holds."""
    fmt = bag_format(src)
    with open_bag(src) as reader:
        clouds = {connection.id for connection in cloud_connections(reader, src, topic)}
        topic = next(c.topic for c in reader.connections if c.id in clouds)
        smoke_topic = topic.rstrip("/") + SMOKE_SUFFIX
        if smoke_topic in reader.topics:
            raise InputError(f"{src}: already has a topic {smoke_topic}; clean the original "
                             f"bag, not a cleaned one")
        types = reader.typestore
        serialize = types.serialize_cdr if reader.is2 else types.serialize_ros1
        with _bag_output(src, dst, fmt, replace) as path:
            writer = (_ros2_writer(reader, src, path, fmt) if reader.is2
                      else _ros1_writer(reader, path))
            with writer:
                added: dict[str, Connection] = {}  # one output connection per distinct source

                def output(source: Connection, name: str) -> Connection:
                    key = repr((name, source.msgtype, source.msgdef, source.digest, source.ext))
                    if key not in added:
                        added[key] = _add_connection(writer, reader, source, name)
                    return added[key]

                copies = {c.id: output(c, c.topic) for c in reader.connections}
                smokes = {c.id: output(c, smoke_topic)
                          for c in reader.connections if c.id in clouds}
                index = first
                for connection, log_time_ns, raw in messages(reader, src):
                    if connection.id not in clouds:
                        writer.write(copies[connection.id], log_time_ns, raw)
                        continue
                    number, index = index, index + 1
                    where = f"{src}: {topic} message {number}"
                    cleaned = parts(number)
                    if cleaned is None:
                        if not drop_failed:
                            writer.write(copies[connection.id], log_time_ns, raw)
                        continue
                    clean, smoke = cleaned
                    message = deserialize(reader, raw, connection, where)
                    if len(clean) + len(smoke) != message.width * message.height:
                        raise OutputError(f"{where}: parts({number}) gave {len(clean)} clean and "
                                          f"{len(smoke)} smoke points for a scan of "
                                          f"{message.width * message.height}; they must "
                                          f"partition it")
                    for connections, cloud in ((copies, clean), (smokes, smoke)):
                        written = encode(message, cloud, where)
                        writer.write(connections[connection.id], log_time_ns,
                                     serialize(written, connection.msgtype))
    return index - first
