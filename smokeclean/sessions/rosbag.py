"""ROS bags without ROS: PointCloud2 scans and odometry in, cleaned bags out.

Formats (:func:`bag_format`): ``rosbag1`` (a ROS1 ``.bag`` file), ``rosbag2-sqlite3`` and
``rosbag2-mcap`` (a ROS2 bag folder with ``metadata.yaml``, or a bare ``.db3`` / ``.mcap`` storage
file), read and written with the pure-Python ``rosbags`` package.

Decisions:

* **Bag order.** A topic's messages are numbered 0, 1, ... in the order rosbags yields them: by
  log time (a ROS2 folder of several storage files: file by file). ``scan_stamps``,
  ``read_scans(start, stop)`` and the ``parts(i)`` of ``write_cleaned_bag`` count in it, so a
  worker can take messages [start, stop) of a bag on its own. ``scan_stamps`` reads the log
  times from the bag's index (ROS1 index records, the sqlite3 ``timestamp`` column, MCAP message
  indexes) without touching message data; ``read_scans`` reads only the time window of its
  messages and deserialises only those.
* **PointCloud2 -> Cloud.** Every PointField becomes a field of the same name and numpy dtype
  (INT8..FLOAT64 -> int8..float64) in native byte order, ``count`` k > 1 as an (N, k) array;
  ``point_step``, ``row_step`` and padding between fields are respected, ``is_bigendian`` is
  honoured. An organised cloud (height > 1) keeps ``width``/``height`` and its no-return pixels as
  they are (NaN or (0, 0, 0)).
* **Cloud -> PointCloud2.** A written cloud has the PointFields of the message it replaces
  (names, offsets, datatypes, counts, ``point_step``, endianness; padding bytes are 0); fields of
  the cloud that the layout does not name are not written. It is one row (height 1) unless it
  holds every point of the organised message it replaces (in their order), which keeps the
  message's grid; ``is_dense`` is true when every x, y, z is finite.
* **Poses** are sensor-to-world 4x4 matrices T with p_world = T p_sensor, at header stamps (s).
  From a nav_msgs/Odometry topic: the pose of its ``child_frame_id``, times the static TF
  (``/tf_static``) from that frame to the cloud's frame when the bag has one. Otherwise from TF:
  the chain of transforms from the cloud's frame up to the root of its tree, at the stamps of
  the moving (``/tf``) transforms in it; where the chain has several moving transforms, each is
  interpolated (linear in translation, slerp in rotation) at the stamps of the others, over the
  time they all cover. Frame names are compared without a leading ``/``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import apsw
import numpy as np
import yaml
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag1.reader import decompressors as ros1_decompressors
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_typestore
from scipy.spatial.transform import Rotation, Slerp

from smokeclean.cloud import Cloud
from smokeclean.errors import (
    InputError,
    MissingFieldError,
    OutputError,
    UnsupportedFormatError,
)
from smokeclean.io.atomic import atomic_tree

ROSBAG1 = "rosbag1"
ROSBAG2_SQLITE3 = "rosbag2-sqlite3"
ROSBAG2_MCAP = "rosbag2-mcap"
FORMATS = (ROSBAG1, ROSBAG2_SQLITE3, ROSBAG2_MCAP)

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
SMOKE_SUFFIX = "/smoke"

# Storage file suffix -> (format, the bytes such a file starts with). rosbags tells formats
# apart by these suffixes (case included), so outputs keep them.
_FILE_FORMATS = {
    ".bag": (ROSBAG1, b"#ROSBAG V2.0\n"),
    ".db3": (ROSBAG2_SQLITE3, b"SQLite format 3\x00"),
    ".mcap": (ROSBAG2_MCAP, b"\x89MCAP0\r\n"),
}
_STORAGE_FORMATS = {"sqlite3": ROSBAG2_SQLITE3, "mcap": ROSBAG2_MCAP}
_REPAIR = {ROSBAG1: "rosbag reindex", ROSBAG2_SQLITE3: "ros2 bag reindex",
           ROSBAG2_MCAP: "mcap recover"}
_A_BAG = "give a ROS1 .bag file, a ROS2 bag folder (with metadata.yaml) or a ROS2 .mcap file"

# What rosbags and the libraries under it raise on a damaged or truncated bag.
_DAMAGE = (AnyReaderError, Ros1ReaderError, Ros2ReaderError, SerdeError, TypesysError,
           apsw.Error, struct.error, EOFError, AssertionError, IndexError, KeyError, TypeError,
           ValueError, RuntimeError, OSError)

# PointField datatype -> numpy type code (sensor_msgs/PointField INT8 = 1 .. FLOAT64 = 8).
_DATATYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's when PyYAML has it
_MCAP_MESSAGE_INDEX = 0x07
_MCAP_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel id, bytes


@dataclass(frozen=True)
class BagScan:
    """One PointCloud2 message: index in bag order, log and header times (ns), frame, points,
    and the SHA-256 of the message as stored (what identifies its content)."""

    index: int
    log_time_ns: int
    header_stamp_ns: int
    frame_id: str
    cloud: Cloud
    sha256: str = ""


# --------------------------------------------------------------------------------------------
# Formats, opening, topics
# --------------------------------------------------------------------------------------------

def bag_format(path: str | os.PathLike) -> str:
    """``"rosbag1"``, ``"rosbag2-sqlite3"`` or ``"rosbag2-mcap"``; InputError for anything else.

    Looks at the folder's metadata.yaml or the file's first bytes; a bag damaged further in is
    reported by the functions that read it.
    """
    path = Path(path)
    if path.is_dir():
        if path.suffix == ".bag":  # rosbags would take it for a ROS1 file
            raise InputError(f"{path}: a folder named .bag cannot be read; rename it without "
                             f".bag")
        storage = _ros2_metadata(path).get("storage_identifier")
        if storage not in _STORAGE_FORMATS:
            raise UnsupportedFormatError(f"{path}: ROS2 storage {storage!r} is not supported; "
                                         f"convert the bag to sqlite3 or mcap")
        return _STORAGE_FORMATS[storage]
    if not path.exists():
        raise InputError(f"{path}: no such file or folder; check the path")
    if path.suffix not in _FILE_FORMATS:
        raise UnsupportedFormatError(f"{path}: not a bag (extension {path.suffix or 'none'!r}); "
                                     f"{_A_BAG}")
    fmt, magic = _FILE_FORMATS[path.suffix]
    try:
        with path.open("rb") as file:
            head = file.read(len(magic))
    except OSError as error:
        raise InputError(f"{path}: cannot be read ({error.strerror or error}); "
                         f"check its permissions") from None
    if head != magic:
        what = "the file is empty" if not head else f"it does not start with {magic!r}"
        raise InputError(f"{path}: not a {fmt} bag ({what}); {_A_BAG}")
    return fmt


def _ros2_metadata(folder: Path) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of a ROS2 bag folder's metadata.yaml."""
    metadata_path = folder / "metadata.yaml"
    if not metadata_path.is_file():
        raise InputError(f"{folder}: a folder without metadata.yaml is not a ROS2 bag; {_A_BAG}")
    try:
        document = yaml.load(metadata_path.read_text(), Loader=_YAML_LOADER)
        info = document["rosbag2_bagfile_information"]
        if not isinstance(info, dict):
            raise TypeError("rosbag2_bagfile_information is not a mapping")
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, KeyError) as error:
        raise InputError(f"{metadata_path}: not a rosbag2 metadata file ({_one_line(error)}); "
                         f"{_A_BAG}") from None
    return info


def _one_line(error: BaseException) -> str:
    lines = str(error).strip().splitlines()
    return lines[0] if lines else type(error).__name__


def _damaged(path: Path, error: BaseException) -> InputError:
    if path.suffix in _FILE_FORMATS:
        fmt = _FILE_FORMATS[path.suffix][0]
    else:
        fmt = ROSBAG2_MCAP if any(path.glob("*.mcap*")) else ROSBAG2_SQLITE3
    return InputError(f"{path}: cannot read the bag ({_one_line(error)}); it is damaged or "
                      f"truncated: repair it ({_REPAIR[fmt]}) or record it again")


@contextlib.contextmanager
def _open(path: Path) -> Iterator[AnyReader]:
    """An open AnyReader for the bag at ``path``; a damaged bag gives one InputError line."""
    fmt = bag_format(path)
    # Used only by bags that store no message definitions (older ROS2 bags).
    fallback_types = get_typestore(Stores.ROS1_NOETIC if fmt == ROSBAG1 else Stores.LATEST)
    reader = AnyReader([path], default_typestore=fallback_types)
    try:
        reader.open()
    except _DAMAGE as error:
        raise _damaged(path, error) from None
    try:
        yield reader
    finally:
        reader.close()


def _messages(reader: AnyReader, path: Path, connections: list[Connection] | None = None,
              start_ns: int | None = None,
              stop_ns: int | None = None) -> Iterator[tuple[Connection, int, bytes]]:
    """(connection, log time ns, raw bytes) on ``connections`` (None: all), damage as InputError."""
    if connections == []:  # rosbags reads every connection when given none
        return
    messages = reader.messages(connections or (), start=start_ns, stop=stop_ns)
    while True:
        try:
            item = next(messages)
        except StopIteration:
            return
        except _DAMAGE as error:
            raise _damaged(path, error) from None
        yield item


def _deserialize(reader: AnyReader, raw: bytes, connection: Connection, where: str) -> object:
    try:
        return reader.deserialize(raw, connection.msgtype)
    except _DAMAGE as error:
        raise InputError(f"{where}: the message cannot be decoded ({_one_line(error)}); "
                         f"the bag is damaged") from None


def _listing(topics: list[tuple[str, int]]) -> str:
    return ", ".join(f"{name} ({count} message{'s' * (count != 1)})" for name, count in topics)


def _pointcloud_topics(reader: AnyReader) -> list[tuple[str, int]]:
    return [(name, info.msgcount) for name, info in sorted(reader.topics.items())
            if info.msgtype == POINTCLOUD2]


def _choose_topic(reader: AnyReader, path: Path, topic: str | None) -> str:
    clouds = _pointcloud_topics(reader)
    if topic is not None:
        if dict(clouds).get(topic, 0) > 0:
            return topic
        if topic in dict(clouds):
            others = [(name, count) for name, count in clouds if count]
            raise InputError(f"{path}: its topic {topic} holds no messages; "
                             + (f"its PointCloud2 topics with messages are {_listing(others)}"
                                if others else "no PointCloud2 topic of it holds any"))
        types = {name: info.msgtype for name, info in reader.topics.items()}
        what = (f"its topic {topic} holds {types[topic]}, not PointCloud2" if topic in types
                else f"it has no topic {topic}")
        others = (f"its PointCloud2 topics are {_listing(clouds)}" if clouds
                  else "it has no PointCloud2 topic")
        raise InputError(f"{path}: {what}; {others}")
    if len(clouds) == 1:
        if clouds[0][1] == 0:
            raise InputError(f"{path}: its PointCloud2 topic {clouds[0][0]} holds no messages; "
                             "there is nothing to clean")
        return clouds[0][0]
    if not clouds:
        topics = ", ".join(f"{name} ({info.msgtype})"
                           for name, info in sorted(reader.topics.items()))
        raise InputError(f"{path}: has no sensor_msgs/PointCloud2 topic (its topics: "
                         f"{topics or 'none'}); record the LiDAR's PointCloud2 topic")
    raise InputError(f"{path}: has {len(clouds)} PointCloud2 topics, {_listing(clouds)}; "
                     f"choose one with --topic")


def _cloud_connections(reader: AnyReader, path: Path, topic: str | None) -> list[Connection]:
    topic = _choose_topic(reader, path, topic)
    return [connection for connection in reader.connections if connection.topic == topic]


def pointcloud_topics(path: str | os.PathLike) -> list[tuple[str, int]]:
    """The bag's sensor_msgs/PointCloud2 topics with their message counts, sorted by name."""
    with _open(Path(path)) as reader:
        return _pointcloud_topics(reader)


def choose_topic(path: str | os.PathLike, topic: str | None = None) -> str:
    """``topic`` if the bag has it as a PointCloud2 topic, else the bag's only PointCloud2 topic.

    InputError (listing the PointCloud2 topics) when ``topic`` is absent or not PointCloud2, when
    there is none, and when ``topic`` is None and there are several.
    """
    path = Path(path)
    with _open(path) as reader:
        return _choose_topic(reader, path, topic)


# --------------------------------------------------------------------------------------------
# Log times from the index
# --------------------------------------------------------------------------------------------

def _log_times(reader: AnyReader, path: Path, connections: list[Connection]) -> np.ndarray:
    """Log times (ns, int64) of the messages on ``connections`` (one topic), in bag order.

    Within one storage file rosbags yields messages sorted by log time, so the times are the
    sorted index times, file after file; an MCAP file without index is read message by message.
    """
    topic = connections[0].topic
    try:
        if not reader.is2:
            (bag,) = reader.readers
            times = [entry.time for connection in connections
                     for entry in bag.indexes[connection.id]]
            return np.sort(np.array(times, dtype=np.int64))
        per_file = [_storage_log_times(storage, topic) for storage in _ros2_storages(reader)]
    except _DAMAGE as error:
        raise _damaged(path, error) from None
    if all(times is not None for times in per_file):
        return np.concatenate([np.empty(0, np.int64), *per_file])
    return np.array([log_time for _, log_time, _ in _messages(reader, path, connections)],
                    dtype=np.int64)


def _ros2_storages(reader: AnyReader) -> list[object]:
    (bag,) = reader.readers
    storage = bag.storage
    return list(storage.storages) if isinstance(storage, DirectoryReader) else [storage]


def _storage_log_times(storage: object, topic: str) -> np.ndarray | None:
    """Sorted log times of ``topic`` in one ROS2 storage file, or None when it has no index."""
    if isinstance(storage, Sqlite3Reader):
        rows = storage.dbconn.execute(
            "SELECT messages.timestamp FROM messages JOIN topics ON messages.topic_id = topics.id "
            "WHERE topics.name = ? ORDER BY messages.timestamp", (topic,))
        return np.array([row[0] for row in rows], dtype=np.int64)
    if isinstance(storage, McapReader) and storage.chunks:
        return _mcap_log_times(storage, topic)
    return None


def _mcap_log_times(storage: McapReader, topic: str) -> np.ndarray:
    """Log times from the MCAP message index records of ``topic``'s channels, sorted."""
    channels = {connection.id for connection in storage.connections if connection.topic == topic}
    times = [np.empty(0, np.uint64)]
    for chunk in storage.chunks:
        for channel in sorted(channels & chunk.message_index_offsets.keys()):
            storage.bio.seek(chunk.message_index_offsets[channel])
            head = storage.bio.read(_MCAP_MESSAGE_INDEX_HEAD.size)
            opcode, _, channel_read, size = _MCAP_MESSAGE_INDEX_HEAD.unpack(head)
            if opcode != _MCAP_MESSAGE_INDEX or channel_read != channel or size % 16:
                raise ValueError(f"bad MCAP message index at byte "
                                 f"{chunk.message_index_offsets[channel]}")
            entries = np.frombuffer(storage.bio.read(size), "<u8")  # (log time, offset) pairs
            if len(entries) * 8 != size:
                raise EOFError("MCAP message index cut short")
            times.append(entries[0::2])
    return np.sort(np.concatenate(times)).astype(np.int64)


def scan_stamps(path: str | os.PathLike, topic: str | None = None) -> np.ndarray:
    """Log times (ns, int64) of the PointCloud2 messages on ``topic``, in bag order.

    Read from the bag's index, without reading or deserialising the messages where it has one.
    """
    path = Path(path)
    with _open(path) as reader:
        return _log_times(reader, path, _cloud_connections(reader, path, topic))


# --------------------------------------------------------------------------------------------
# PointCloud2 <-> Cloud
# --------------------------------------------------------------------------------------------

def _stamp_ns(stamp: object) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _point_dtype(message: object, where: str) -> np.dtype:
    """The structured dtype of one point: each PointField at its offset, itemsize point_step."""
    order = ">" if message.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for point_field in message.fields:
        name, count = point_field.name, point_field.count
        if point_field.datatype not in _DATATYPES:
            raise InputError(f"{where}: field {name!r} has datatype {point_field.datatype}; "
                             f"PointField datatypes are 1 (INT8) to 8 (FLOAT64)")
        if count < 1 or not name or name in names:
            problem = "count 0" if count < 1 else "no name" if not name else "a repeated name"
            raise InputError(f"{where}: PointField {name!r} has {problem}; the message is "
                             f"malformed")
        scalar = np.dtype(order + _DATATYPES[point_field.datatype])
        if point_field.offset + scalar.itemsize * count > message.point_step:
            raise InputError(f"{where}: field {name!r} ends beyond point_step "
                             f"{message.point_step}; the message is malformed")
        names.append(name)
        formats.append(scalar if count == 1 else (scalar, (count,)))
        offsets.append(point_field.offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": message.point_step})


def _cloud(message: object, where: str) -> Cloud:
    """The points of a PointCloud2 message, every field in native byte order."""
    dtype = _point_dtype(message, where)
    missing = [axis for axis in "xyz" if axis not in dtype.names]
    if missing:
        raise MissingFieldError(missing[0], list(dtype.names),
                                f"{where}: a scan needs x, y and z fields")
    height, width = message.height, message.width
    row_bytes = width * message.point_step
    row_step = message.row_step if height > 1 else row_bytes  # one row: row_step is not needed
    data = np.asarray(message.data, dtype=np.uint8)
    if height * width == 0:
        points = np.zeros(0, dtype)
    elif row_step < row_bytes or len(data) < (height - 1) * row_step + row_bytes:
        raise InputError(f"{where}: {len(data)} data bytes with row_step {message.row_step} do "
                         f"not hold {height} x {width} points of {message.point_step} bytes; "
                         f"the message is truncated")
    else:
        rows = np.lib.stride_tricks.as_strided(data, (height, row_bytes), (row_step, 1))
        points = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    fields = {name: points[name].astype(points[name].dtype.newbyteorder("="))
              for name in dtype.names}
    organised = height > 1
    return Cloud(fields, width if organised else None, height if organised else None)


def _grid(cloud: Cloud, message: object) -> tuple[int, int]:
    """(height, width) to write: the message's grid when the cloud holds all its points (as
    the partition of an organised scan does when nothing was removed), else one row."""
    count = len(cloud)
    if count and message.height > 1 and message.height * message.width == count:
        return message.height, message.width
    return 1, count


def _message_with(template: object, cloud: Cloud, where: str) -> object:
    """``template`` (a PointCloud2 message) holding ``cloud`` in the template's field layout."""
    dtype = _point_dtype(template, where)
    points = np.zeros(len(cloud), dtype)
    for name in dtype.names:
        values = np.asarray(cloud.field(name, f"{where}: the message layout needs it"))
        target = dtype.fields[name][0]
        if values.shape != (len(cloud), *target.shape) or not np.can_cast(
                values.dtype, target.base, casting="same_kind"):
            raise OutputError(f"{where}: field {name!r} is {values.dtype} {values.shape}; the "
                              f"message layout holds {target.base} "
                              f"{(len(cloud), *target.shape)}")
        points[name] = values
    height, width = _grid(cloud, template)
    dense = all(np.isfinite(cloud.fields[axis]).all() for axis in "xyz")
    return dataclasses.replace(template, height=height, width=width,
                               row_step=width * template.point_step,
                               data=points.view(np.uint8).reshape(-1), is_dense=bool(dense))


def read_scans(path: str | os.PathLike, topic: str | None = None, start: int | None = None,
               stop: int | None = None) -> Iterator[BagScan]:
    """The PointCloud2 messages [start, stop) of ``topic`` (indices in bag order, a slice); the
    first message that cannot be read or decoded raises its InputError (:func:`read_each`)."""
    for _, scan in read_each(path, topic, start, stop):
        if isinstance(scan, InputError):
            raise scan
        yield scan


def read_each(path: str | os.PathLike, topic: str | None = None, start: int | None = None,
              stop: int | None = None) -> Iterator[tuple[int, BagScan | InputError]]:
    """(index, scan or the InputError reading it) for each PointCloud2 message [start, stop) of
    ``topic``: each message is read and decoded on its own, so a damaged one fails alone.

    Reads only the log-time window that holds those messages and deserialises only them, so
    workers can read chunks of one bag independently. Where the bag's storage breaks down
    inside the window (a damaged chunk), the messages not yet read are read one by one. A bag
    that cannot be opened, or a bad topic, raises on first iteration.
    """
    path = Path(path)
    with _open(path) as reader:
        connections = _cloud_connections(reader, path, topic)
        stamps = _log_times(reader, path, connections)
        wanted = range(len(stamps))[start:stop]
        pending = list(wanted)
        try:
            for index, item in _window(reader, path, connections, stamps, wanted):
                pending.remove(index)
                yield index, _decoded(reader, path, index, stamps[index], *item)
        except InputError:
            pass
        for index in pending:  # one at a time, past the damage
            where = f"{path}: {connections[0].topic} message {index}"
            try:
                found = list(_window(reader, path, connections, stamps, range(index, index + 1)))
                if not found:
                    raise InputError(f"{where}: missing from the bag; it is damaged: repair it")
                yield index, _decoded(reader, path, index, stamps[index], *found[0][1])
            except InputError as error:
                reason = str(error).removeprefix(f"{path}: ")
                yield index, InputError(reason if reason.startswith(str(path)) or
                                        str(error).startswith(where) else f"{where}: {reason}")


def _window(reader: AnyReader, path: Path, connections: list[Connection], stamps: np.ndarray,
            wanted: range) -> Iterator[tuple[int, tuple[Connection, int, bytes]]]:
    """(index, (connection, log time ns, raw bytes)) of the messages ``wanted``, read as one
    log-time window; damage to the storage raises InputError."""
    if not wanted:
        return
    chosen = stamps[wanted.start:wanted.stop]
    first_ns, end_ns = int(chosen.min()), int(chosen.max()) + 1
    in_window = np.flatnonzero((stamps >= first_ns) & (stamps < end_ns)).tolist()
    window = _messages(reader, path, connections, first_ns, end_ns)
    for index, item in zip(in_window, window):
        if index >= wanted.stop:
            return
        if index >= wanted.start:
            yield index, item


def _decoded(reader: AnyReader, path: Path, index: int, stamp_ns: int, connection: Connection,
             log_time_ns: int, raw: bytes) -> BagScan | InputError:
    """The scan of one raw message, or the InputError decoding it."""
    where = f"{path}: {connection.topic} message {index}"
    try:
        if log_time_ns != stamp_ns:
            raise InputError(f"{where}: log time {log_time_ns} ns disagrees with the bag's "
                             f"index ({stamp_ns} ns); the bag is damaged: repair it")
        message = _deserialize(reader, raw, connection, where)
        return BagScan(index, log_time_ns, _stamp_ns(message.header.stamp),
                       message.header.frame_id, _cloud(message, where),
                       hashlib.sha256(raw).hexdigest())
    except InputError as error:
        return error


def message_sha256s(path: str | os.PathLike, topic: str | None,
                    indices: list[int]) -> dict[int, str]:
    """The SHA-256 of the PointCloud2 messages ``indices`` of ``topic`` as stored, without
    decoding them; a message that cannot be read is left out."""
    path, wanted = Path(path), set(indices)
    if not wanted:
        return {}
    hashes = {}
    with _open(path) as reader:
        connections = _cloud_connections(reader, path, topic)
        stamps = _log_times(reader, path, connections)
        span = range(min(wanted), min(max(wanted) + 1, len(stamps)))
        with contextlib.suppress(InputError):
            for index, (_, _, raw) in _window(reader, path, connections, stamps, span):
                if index in wanted:
                    hashes[index] = hashlib.sha256(raw).hexdigest()
    return hashes


# --------------------------------------------------------------------------------------------
# Writing a cleaned bag
# --------------------------------------------------------------------------------------------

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
    """Yield the path where the writer creates the bag; on success it appears at ``dst``.

    The bag is written in a scratch folder beside ``dst`` (:func:`atomic_tree`) under the name
    it will have, so a ROS2 bag's metadata names its own storage file; a bare ROS2 storage file
    is taken out of the folder the writer makes around it.
    """
    _check_output(src, dst, replace)
    with atomic_tree(dst) as path:
        if src.is_dir() or fmt == ROSBAG1:
            yield path
        else:  # rosbags writes a ROS2 folder <stem>/ holding <stem><suffix>
            folder = path.with_name(dst.stem)
            yield folder
            os.replace(folder / dst.name, path)


def _ros1_writer(reader: AnyReader, path: Path) -> Ros1Writer:
    """A ROS1 writer at ``path`` compressing chunks as the source bag does."""
    writer = Ros1Writer(path)
    (bag,) = reader.readers
    names = {decompress: name for name, decompress in ros1_decompressors.items()}
    used = {names.get(chunk.decompressor, "none") for chunk in bag.chunks.values()} - {"none"}
    if used:
        writer.set_compression(Ros1Writer.CompressionFormat[min(used).upper()])
    return writer


def _ros2_writer(reader: AnyReader, src: Path, path: Path, fmt: str) -> Ros2Writer:
    """A ROS2 writer at ``path`` with the source's storage, version (8 or 9), compression and
    custom data."""
    info = _ros2_metadata(src) if src.is_dir() else {}
    writer = Ros2Writer(path, version=9 if int(info.get("version", 9)) >= 9 else 8,
                        storage_plugin=StoragePlugin.MCAP if fmt == ROSBAG2_MCAP
                        else StoragePlugin.SQLITE3)
    mode = str(info.get("compression_mode") or "").upper()
    if mode in ("FILE", "MESSAGE"):
        writer.set_compression(CompressionMode[mode], CompressionFormat.ZSTD)
    elif any(chunk.compression for storage in _ros2_storages(reader)
             if isinstance(storage, McapReader) for chunk in storage.chunks):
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


def write_cleaned_bag(src: str | os.PathLike, dst: str | os.PathLike, topic: str | None,
                      parts: Callable[[int], tuple[Cloud, Cloud] | None], replace: bool = False,
                      drop_failed: bool = False) -> Path:
    """Copy the bag ``src`` to ``dst`` (same format) with the scans of ``topic`` cleaned.

    Every message of every other topic is copied unchanged (raw bytes, connection, type,
    definition, log time). PointCloud2 message i of ``topic`` becomes ``clean`` and a message on
    ``<topic>/smoke`` holds ``smoke``, where ``(clean, smoke) = parts(i)`` must partition the
    scan's points; both keep the message's log time, header and field layout. ``parts(i)``
    None (a scan that failed) passes message i through unchanged, or leaves it out with
    ``drop_failed``. Written in a
    scratch folder beside ``dst`` and renamed at the end; an existing ROS2 bag folder is
    replaced only with ``replace``. Returns ``dst``.
    """
    src, dst = Path(src), Path(dst)
    fmt = bag_format(src)
    with _open(src) as reader:
        clouds = {connection.id for connection in _cloud_connections(reader, src, topic)}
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
                index = 0
                for connection, log_time_ns, raw in _messages(reader, src):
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
                    message = _deserialize(reader, raw, connection, where)
                    if len(clean) + len(smoke) != message.width * message.height:
                        raise OutputError(f"{where}: parts({number}) gave {len(clean)} clean and "
                                          f"{len(smoke)} smoke points for a scan of "
                                          f"{message.width * message.height}; they must "
                                          f"partition it")
                    for connections, cloud in ((copies, clean), (smokes, smoke)):
                        written = _message_with(message, cloud, where)
                        writer.write(connections[connection.id], log_time_ns,
                                     serialize(written, connection.msgtype))
    return dst


# --------------------------------------------------------------------------------------------
# Odometry and TF
# --------------------------------------------------------------------------------------------

def _frame(name: str) -> str:
    return name.lstrip("/")


def _matrices(translations: np.ndarray, rotations: Rotation) -> np.ndarray:
    """(M, 4, 4) homogeneous transforms [R t; 0 1]."""
    matrices = np.zeros((len(translations), 4, 4))
    matrices[:, :3, :3] = rotations.as_matrix().reshape(-1, 3, 3)
    matrices[:, :3, 3] = translations
    matrices[:, 3, 3] = 1.0
    return matrices


def _rotations(quaternions_xyzw: list, where: str) -> Rotation:
    try:
        return Rotation.from_quat(np.asarray(quaternions_xyzw, dtype=np.float64).reshape(-1, 4))
    except ValueError as error:
        raise InputError(f"{where}: invalid orientation ({_one_line(error)}); the bag holds a "
                         f"zero or non-finite quaternion") from None


@dataclass
class _Edge:
    """Transforms parent_T_child sampled at times_ns (sorted, unique); static: one sample."""

    parent: str
    static: bool
    times_ns: np.ndarray
    translations: np.ndarray
    rotations: Rotation

    def at(self, times_ns: np.ndarray) -> np.ndarray:
        """(len(times_ns), 4, 4): linear in translation and slerp in rotation between samples."""
        if self.static or len(self.times_ns) == 1:
            return np.repeat(_matrices(self.translations[-1:], self.rotations[-1:]),
                             len(times_ns), axis=0)
        since_s = (self.times_ns - self.times_ns[0]) / 1e9
        query_s = (times_ns - self.times_ns[0]) / 1e9
        translations = np.column_stack([np.interp(query_s, since_s, self.translations[:, axis])
                                        for axis in range(3)])
        return _matrices(translations, Slerp(since_s, self.rotations)(query_s))


def _transform_tree(reader: AnyReader, path: Path, static_only: bool) -> dict[str, _Edge]:
    """Child frame -> edge to its parent, from the TF topics (``*tf_static``: static)."""
    samples: dict[str, list] = {}
    parents: dict[str, tuple[str, bool]] = {}
    connections = [c for c in reader.connections if c.msgtype in TF_MESSAGES
                   and (c.topic.endswith("tf_static") or not static_only)]
    for connection, _, raw in _messages(reader, path, connections):
        static = connection.topic.endswith("tf_static")
        message = _deserialize(reader, raw, connection, f"{path}: {connection.topic}")
        for transform in message.transforms:
            parent, child = _frame(transform.header.frame_id), _frame(transform.child_frame_id)
            if parents.setdefault(child, (parent, static))[0] != parent:
                raise InputError(f"{path}: TF gives frame {child!r} two parents, "
                                 f"{parents[child][0]!r} and {parent!r}; a TF tree has one")
            t, q = transform.transform.translation, transform.transform.rotation
            samples.setdefault(child, []).append(
                (_stamp_ns(transform.header.stamp), (t.x, t.y, t.z), (q.x, q.y, q.z, q.w)))
    tree = {}
    for child, rows in samples.items():
        rows.sort(key=lambda row: row[0])  # stable: the first of equal stamps stays
        times = np.array([row[0] for row in rows], dtype=np.int64)
        keep = np.r_[True, np.diff(times) > 0]
        tree[child] = _Edge(parents[child][0], parents[child][1], times[keep],
                            np.array([row[1] for row in rows])[keep],
                            _rotations([row[2] for row in rows], f"{path}: TF {child}")[keep])
    return tree


def _chain(tree: dict[str, _Edge], frame: str, path: Path) -> list[_Edge]:
    """The edges from ``frame`` up to the root of its tree, ``frame``'s own first."""
    chain, seen = [], {frame}
    while frame in tree:
        chain.append(tree[frame])
        frame = tree[frame].parent
        if frame in seen:
            raise InputError(f"{path}: TF frames form a loop through {frame!r}; a TF tree has "
                             f"none")
        seen.add(frame)
    return chain


def _compose(chain: list[_Edge], times_ns: np.ndarray) -> np.ndarray:
    """(M, 4, 4) top_T_frame = E_top ... E_frame along ``chain`` (frame's edge first)."""
    poses = np.broadcast_to(np.eye(4), (len(times_ns), 4, 4))
    for edge in reversed(chain):
        poses = poses @ edge.at(times_ns)
    return poses


def _tf_poses(tree: dict[str, _Edge], frame: str,
              path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """root_T_frame at the stamps of the moving edges of ``frame``'s chain; None if none moves."""
    chain = _chain(tree, frame, path)
    moving = [edge for edge in chain if not edge.static]
    if not moving:
        return None
    first_ns = max(int(edge.times_ns[0]) for edge in moving)
    last_ns = min(int(edge.times_ns[-1]) for edge in moving)
    if first_ns > last_ns:
        raise InputError(f"{path}: the TF transforms above frame {frame!r} do not overlap in "
                         f"time; no pose of the sensor can be formed")
    times_ns = np.unique(np.concatenate([
        edge.times_ns[(edge.times_ns >= first_ns) & (edge.times_ns <= last_ns)]
        for edge in moving]))
    return times_ns / 1e9, _compose(chain, times_ns)


def _static_mount(tree: dict[str, _Edge], child: str, sensor: str,
                  path: Path) -> np.ndarray | None:
    """child_T_sensor from static TF edges, or None when they do not lead from sensor to child."""
    chain = []
    for edge in _chain(tree, sensor, path):
        if not edge.static:
            return None
        chain.append(edge)
        if edge.parent == child:
            return _compose(chain, np.zeros(1, np.int64))[0]
    return None


def _odometry(reader: AnyReader, path: Path,
              topic: str) -> tuple[np.ndarray, str, np.ndarray] | None:
    """(stamps ns, child frame, world_T_child) of an Odometry topic sorted by stamp; None if
    empty."""
    stamps, translations, quaternions, children = [], [], [], set()
    connections = [c for c in reader.connections if c.topic == topic]
    for connection, _, raw in _messages(reader, path, connections):
        message = _deserialize(reader, raw, connection, f"{path}: {topic}")
        pose = message.pose.pose
        stamps.append(_stamp_ns(message.header.stamp))
        translations.append((pose.position.x, pose.position.y, pose.position.z))
        quaternions.append((pose.orientation.x, pose.orientation.y, pose.orientation.z,
                            pose.orientation.w))
        children.add(_frame(message.child_frame_id))
    if not stamps:
        return None
    if len(children) > 1:
        raise InputError(f"{path}: {topic} gives poses of several frames ({', '.join(children)}); "
                         f"use an odometry topic of one frame")
    order = np.argsort(np.array(stamps, dtype=np.int64), kind="stable")
    rotations = _rotations(quaternions, f"{path}: {topic}")
    poses = _matrices(np.array(translations)[order], rotations[order])
    return np.array(stamps, dtype=np.int64)[order], children.pop(), poses


def _sensor_frame(reader: AnyReader, path: Path, cloud_topic: str | None) -> str:
    """The frame_id of the first PointCloud2 message on ``cloud_topic``."""
    connections = _cloud_connections(reader, path, cloud_topic)
    for connection, _, raw in _messages(reader, path, connections):
        message = _deserialize(reader, raw, connection, f"{path}: {connection.topic} message 0")
        return _frame(message.header.frame_id)
    raise InputError(f"{path}: {connections[0].topic} has no messages, so the sensor's frame "
                     f"is unknown")


def read_odometry(path: str | os.PathLike, topic: str | None = None, *,
                  cloud_topic: str | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(times_s (N,), poses (N, 4, 4)) of the sensor in the world, p_world = T p_sensor.

    From the nav_msgs/Odometry ``topic`` (None: the bag's only one), composed with the static TF
    from its child frame to the cloud's frame where the bag has it; without an odometry topic,
    from the TF chain above the frame of ``cloud_topic``'s scans (None: the only PointCloud2
    topic). None when the bag has no odometry and TF does not move the cloud's frame.
    """
    path = Path(path)
    with _open(path) as reader:
        odometry = sorted(name for name, info in reader.topics.items() if info.msgtype == ODOMETRY)
        if topic is not None and topic not in odometry:
            raise InputError(f"{path}: has no nav_msgs/Odometry topic {topic}; its odometry "
                             f"topics: {', '.join(odometry) or 'none'}")
        if topic is None and len(odometry) > 1:
            raise InputError(f"{path}: has {len(odometry)} odometry topics "
                             f"({', '.join(odometry)}); choose one")
        topic = topic or (odometry[0] if odometry else None)
        tree = _transform_tree(reader, path, static_only=topic is not None)
        if topic is None:
            if not any(not edge.static for edge in tree.values()):
                return None
            return _tf_poses(tree, _sensor_frame(reader, path, cloud_topic), path)
        found = _odometry(reader, path, topic)
        if found is None:
            return None
        stamps_ns, child, poses = found
        if any(edge.static for edge in tree.values()):
            mount = _static_mount(tree, child, _sensor_frame(reader, path, cloud_topic), path)
            if mount is not None:
                poses = poses @ mount
        return stamps_ns / 1e9, poses


__all__ = ["FORMATS", "BagScan", "bag_format", "choose_topic", "pointcloud_topics",
           "read_odometry", "read_scans", "scan_stamps", "write_cleaned_bag"]
