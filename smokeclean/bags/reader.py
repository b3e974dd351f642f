"""Reading bags through rosbags' public API (``AnyReader``): formats, topics, log times and the
PointCloud2 messages, each read and decoded on its own.

A bag is one path, or the files of one split ROS1 recording in order (``rosbag record
--split``), which rosbags reads as one. A topic's messages are numbered 0, 1, ... in the order
rosbags yields them, by log time; :func:`scan_stamps` reads those log times (the public API
gives them only with the messages, so this reads the topic once) and :func:`read_each` takes
them back so that a worker reads only the time window of its own messages.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import apsw
import numpy as np
import yaml
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_typestore

from smokeclean.bags.codec import decode, stamp_ns
from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, UnsupportedFormatError

ROSBAG1 = "rosbag1"
ROSBAG2_SQLITE3 = "rosbag2-sqlite3"
ROSBAG2_MCAP = "rosbag2-mcap"
FORMATS = (ROSBAG1, ROSBAG2_SQLITE3, ROSBAG2_MCAP)
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"

# Storage file suffix -> (format, the bytes such a file starts with). rosbags tells formats
# apart by these suffixes (case included), so outputs keep them.
FILE_FORMATS = {
    ".bag": (ROSBAG1, b"#ROSBAG V2.0\n"),
    ".db3": (ROSBAG2_SQLITE3, b"SQLite format 3\x00"),
    ".mcap": (ROSBAG2_MCAP, b"\x89MCAP0\r\n"),
}
_STORAGE_FORMATS = {"sqlite3": ROSBAG2_SQLITE3, "mcap": ROSBAG2_MCAP}
_REPAIR = {ROSBAG1: "rosbag reindex", ROSBAG2_SQLITE3: "ros2 bag reindex",
           ROSBAG2_MCAP: "mcap recover"}
_A_BAG = "give a ROS1 .bag file, a ROS2 bag folder (with metadata.yaml) or a ROS2 .mcap file"

# What rosbags and the libraries under it (apsw for sqlite3 storage) raise on a damaged or
# truncated bag.
DAMAGE = (AnyReaderError, Ros1ReaderError, Ros2ReaderError, SerdeError, TypesysError,
          apsw.Error, struct.error, EOFError, AssertionError, IndexError, KeyError, TypeError,
          ValueError, RuntimeError, OSError)
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's when PyYAML has it

# One bag, or the files of one split ROS1 recording in order.
Bag = Path | Sequence[Path]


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


def bag_paths(bag: Bag | str | os.PathLike) -> list[Path]:
    """The bag's paths: one, or the split files in order."""
    if isinstance(bag, (str, os.PathLike)):
        return [Path(bag)]
    return [Path(path) for path in bag]


def bag_name(bag: Bag) -> str:
    """How messages name the bag: its path, or the first split file's and how many follow."""
    paths = bag_paths(bag)
    return str(paths[0]) if len(paths) == 1 else f"{paths[0]} (+{len(paths) - 1} split files)"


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
        storage = ros2_metadata(path).get("storage_identifier")
        if storage not in _STORAGE_FORMATS:
            raise UnsupportedFormatError(f"{path}: ROS2 storage {storage!r} is not supported; "
                                         f"convert the bag to sqlite3 or mcap")
        return _STORAGE_FORMATS[storage]
    if not path.exists():
        raise InputError(f"{path}: no such file or folder; check the path")
    if path.suffix not in FILE_FORMATS:
        raise UnsupportedFormatError(f"{path}: not a bag (extension {path.suffix or 'none'!r}); "
                                     f"{_A_BAG}")
    fmt, magic = FILE_FORMATS[path.suffix]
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


def ros2_metadata(folder: Path) -> dict:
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
        raise InputError(f"{metadata_path}: not a rosbag2 metadata file ({one_line(error)}); "
                         f"{_A_BAG}") from None
    return info


def one_line(error: BaseException) -> str:
    lines = str(error).strip().splitlines()
    return lines[0] if lines else type(error).__name__


def damaged(bag: Bag, error: BaseException) -> InputError:
    """The one line for a bag rosbags cannot read, with how to repair it."""
    path = bag_paths(bag)[0]
    if path.suffix in FILE_FORMATS:
        fmt = FILE_FORMATS[path.suffix][0]
    else:
        fmt = ROSBAG2_MCAP if any(path.glob("*.mcap*")) else ROSBAG2_SQLITE3
    return InputError(f"{bag_name(bag)}: cannot read the bag ({one_line(error)}); it is damaged "
                      f"or truncated: repair it ({_REPAIR[fmt]}) or record it again")


@contextlib.contextmanager
def open_bag(bag: Bag) -> Iterator[AnyReader]:
    """An open AnyReader for the bag; a damaged bag gives one InputError line."""
    paths = bag_paths(bag)
    formats = {bag_format(path) for path in paths}
    if len(paths) > 1 and formats != {ROSBAG1}:
        raise InputError(f"{bag_name(bag)}: only ROS1 .bag files are read together as one split "
                         "recording; give the others one by one")
    # Used only by bags that store no message definitions (older ROS2 bags).
    fallback = get_typestore(Stores.ROS1_NOETIC if formats == {ROSBAG1} else Stores.LATEST)
    try:
        reader = AnyReader(paths, default_typestore=fallback)
        reader.open()
    except DAMAGE as error:
        raise damaged(bag, error) from None
    try:
        yield reader
    finally:
        reader.close()


def messages(reader: AnyReader, bag: Bag, connections: list[Connection] | None = None,
             start_ns: int | None = None,
             stop_ns: int | None = None) -> Iterator[tuple[Connection, int, bytes]]:
    """(connection, log time ns, raw bytes) on ``connections`` (None: all), damage as InputError."""
    if connections == []:  # rosbags reads every connection when given none
        return
    found = reader.messages(connections or (), start=start_ns, stop=stop_ns)
    while True:
        try:
            item = next(found)
        except StopIteration:
            return
        except DAMAGE as error:
            raise damaged(bag, error) from None
        yield item


def deserialize(reader: AnyReader, raw: bytes, connection: Connection, where: str) -> object:
    try:
        return reader.deserialize(raw, connection.msgtype)
    except DAMAGE as error:
        raise InputError(f"{where}: the message cannot be decoded ({one_line(error)}); "
                         f"the bag is damaged") from None


def _listing(topics: list[tuple[str, int]]) -> str:
    return ", ".join(f"{name} ({count} message{'s' * (count != 1)})" for name, count in topics)


def _pointcloud_topics(reader: AnyReader) -> list[tuple[str, int]]:
    return [(name, info.msgcount) for name, info in sorted(reader.topics.items())
            if info.msgtype == POINTCLOUD2]


def _choose_topic(reader: AnyReader, bag: Bag, topic: str | None) -> str:
    clouds, name = _pointcloud_topics(reader), bag_name(bag)
    if topic is not None:
        if dict(clouds).get(topic, 0) > 0:
            return topic
        if topic in dict(clouds):
            others = [(other, count) for other, count in clouds if count]
            raise InputError(f"{name}: its topic {topic} holds no messages; "
                             + (f"its PointCloud2 topics with messages are {_listing(others)}"
                                if others else "no PointCloud2 topic of it holds any"))
        types = {other: info.msgtype for other, info in reader.topics.items()}
        what = (f"its topic {topic} holds {types[topic]}, not PointCloud2" if topic in types
                else f"it has no topic {topic}")
        others = (f"its PointCloud2 topics are {_listing(clouds)}" if clouds
                  else "it has no PointCloud2 topic")
        raise InputError(f"{name}: {what}; {others}")
    if len(clouds) == 1:
        if clouds[0][1] == 0:
            raise InputError(f"{name}: its PointCloud2 topic {clouds[0][0]} holds no messages; "
                             "there is nothing to clean")
        return clouds[0][0]
    if not clouds:
        topics = ", ".join(f"{other} ({info.msgtype})"
                           for other, info in sorted(reader.topics.items()))
        raise InputError(f"{name}: has no sensor_msgs/PointCloud2 topic (its topics: "
                         f"{topics or 'none'}); record the LiDAR's PointCloud2 topic")
    raise InputError(f"{name}: has {len(clouds)} PointCloud2 topics, {_listing(clouds)}; "
                     f"choose one with --topic")


def cloud_connections(reader: AnyReader, bag: Bag, topic: str | None) -> list[Connection]:
    """The connections of ``topic`` (None: the bag's only PointCloud2 topic; see
    :func:`choose_topic`)."""
    topic = _choose_topic(reader, bag, topic)
    return [connection for connection in reader.connections if connection.topic == topic]


def pointcloud_topics(bag: Bag) -> list[tuple[str, int]]:
    """The bag's sensor_msgs/PointCloud2 topics with their message counts, sorted by name."""
    with open_bag(bag) as reader:
        return _pointcloud_topics(reader)


def choose_topic(bag: Bag, topic: str | None = None) -> str:
    """``topic`` if the bag has it as a PointCloud2 topic with messages, else the bag's only
    PointCloud2 topic.

    InputError (listing the PointCloud2 topics) when ``topic`` is absent, not PointCloud2 or
    holds no message, when there is none, and when ``topic`` is None and there are several.
    """
    with open_bag(bag) as reader:
        return _choose_topic(reader, bag, topic)


def _log_times(reader: AnyReader, bag: Bag, connections: list[Connection]) -> np.ndarray:
    """Log times (ns, int64) of the messages on ``connections``, in bag order. The split files
    of one recording must follow each other in time."""
    times, owners = [], []
    for connection, log_time_ns, _ in messages(reader, bag, connections):
        times.append(log_time_ns)
        owners.append(id(connection.owner))
    files = [id(r) for r in reader.readers]
    order = [files.index(owner) for owner in owners] if len(files) > 1 else []
    if any(later < earlier for earlier, later in zip(order, order[1:])):
        raise InputError(f"{bag_name(bag)}: these bags overlap in time, so they are not the split "
                         "files of one recording; give them as separate sessions")
    return np.array(times, dtype=np.int64)


def scan_stamps(bag: Bag, topic: str | None = None) -> np.ndarray:
    """Log times (ns, int64) of the PointCloud2 messages on ``topic``, in bag order."""
    with open_bag(bag) as reader:
        return _log_times(reader, bag, cloud_connections(reader, bag, topic))


def read_scans(bag: Bag, topic: str | None = None, start: int | None = None,
               stop: int | None = None, stamps: np.ndarray | None = None) -> Iterator[BagScan]:
    """The PointCloud2 messages [start, stop) of ``topic`` (indices in bag order, a slice); the
    first message that cannot be read or decoded raises its InputError (:func:`read_each`)."""
    for _, scan in read_each(bag, topic, start, stop, stamps):
        if isinstance(scan, InputError):
            raise scan
        yield scan


def read_each(bag: Bag, topic: str | None = None, start: int | None = None,
              stop: int | None = None,
              stamps: np.ndarray | None = None) -> Iterator[tuple[int, BagScan | InputError]]:
    """(index, scan or the InputError reading it) for each PointCloud2 message [start, stop) of
    ``topic``: each message is read and decoded on its own, so a damaged one fails alone.

    ``stamps``: the topic's log times (:func:`scan_stamps`), read here when not given. Reads
    only the log-time window that holds the messages and deserialises only them, so workers can
    read chunks of one bag independently. Where the bag's storage breaks down inside the window
    (a damaged chunk), the messages not yet read are read one by one. A bag that cannot be
    opened, or a bad topic, raises on first iteration.
    """
    with open_bag(bag) as reader:
        connections = cloud_connections(reader, bag, topic)
        if stamps is None:
            stamps = _log_times(reader, bag, connections)
        wanted = range(len(stamps))[start:stop]
        pending = list(wanted)
        try:
            for index, item in _window(reader, bag, connections, stamps, wanted):
                pending.remove(index)
                yield index, _decoded(reader, bag, index, stamps[index], *item)
        except InputError:
            pass
        for index in pending:  # one at a time, past the damage
            where = f"{bag_name(bag)}: {connections[0].topic} message {index}"
            try:
                found = list(_window(reader, bag, connections, stamps, range(index, index + 1)))
                if not found:
                    raise InputError(f"{where}: missing from the bag; it is damaged: repair it")
                yield index, _decoded(reader, bag, index, stamps[index], *found[0][1])
            except InputError as error:
                text = str(error)
                reason = text.removeprefix(f"{bag_name(bag)}: ")
                yield index, InputError(text if text.startswith(where) else f"{where}: {reason}")


def _window(reader: AnyReader, bag: Bag, connections: list[Connection], stamps: np.ndarray,
            wanted: range) -> Iterator[tuple[int, tuple[Connection, int, bytes]]]:
    """(index, (connection, log time ns, raw bytes)) of the messages ``wanted``, read as one
    log-time window; damage to the storage raises InputError."""
    if not wanted:
        return
    chosen = stamps[wanted.start:wanted.stop]
    first_ns, end_ns = int(chosen.min()), int(chosen.max()) + 1
    in_window = np.flatnonzero((stamps >= first_ns) & (stamps < end_ns)).tolist()
    window = messages(reader, bag, connections, first_ns, end_ns)
    for index, item in zip(in_window, window):
        if index >= wanted.stop:
            return
        if index >= wanted.start:
            yield index, item


def _decoded(reader: AnyReader, bag: Bag, index: int, log_time_ns: int, connection: Connection,
             read_time_ns: int, raw: bytes) -> BagScan | InputError:
    """The scan of one raw message, or the InputError decoding it."""
    where = f"{bag_name(bag)}: {connection.topic} message {index}"
    try:
        if read_time_ns != log_time_ns:
            raise InputError(f"{where}: log time {read_time_ns} ns where the bag's order has "
                             f"{log_time_ns} ns; the bag changed while being read: read it again")
        message = deserialize(reader, raw, connection, where)
        return BagScan(index, read_time_ns, stamp_ns(message.header.stamp),
                       message.header.frame_id, decode(message, where),
                       hashlib.sha256(raw).hexdigest())
    except InputError as error:
        return error


def message_sha256s(bag: Bag, topic: str | None, indices: list[int],
                    stamps: np.ndarray | None = None) -> dict[int, str]:
    """The SHA-256 of the PointCloud2 messages ``indices`` of ``topic`` as stored, without
    decoding them; a message that cannot be read is left out."""
    wanted = set(indices)
    if not wanted:
        return {}
    hashes = {}
    with open_bag(bag) as reader:
        connections = cloud_connections(reader, bag, topic)
        if stamps is None:
            stamps = _log_times(reader, bag, connections)
        span = range(min(wanted), min(max(wanted) + 1, len(stamps)))
        with contextlib.suppress(InputError):
            for index, (_, _, raw) in _window(reader, bag, connections, stamps, span):
                if index in wanted:
                    hashes[index] = hashlib.sha256(raw).hexdigest()
    return hashes
