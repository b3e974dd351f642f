#!/usr/bin/env python
"""What finding a bag's scans costs: the log times of its PointCloud2 topic read through
rosbags' public API (``smokeclean.bags.scan_stamps``, which reads every message of the topic)
against the bag's own index (ROS1 index records, the sqlite3 ``timestamp`` column), read here
through rosbags' internals for the comparison only.

A bag of ``--messages`` scans of ``--points`` points (x y z intensity ring time, 22 bytes each)
is written in each format; each reading is timed as the median of ``--repeats`` runs, the bag in
the page cache.

    python scripts/bench_bag_stamps.py                 # 1000 scans of 30k points, 630 MB a bag
    python scripts/bench_bag_stamps.py --messages 200
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def write_bag(folder: Path, fmt: str, messages: int, points: int) -> Path:
    from rosbags.rosbag1 import Writer as Ros1Writer
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Ros2Writer
    from rosbags.typesys import Stores, get_typestore

    types = get_typestore(Stores.ROS1_NOETIC if fmt == "rosbag1" else Stores.ROS2_HUMBLE)
    layout = np.zeros(points, [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"),
                               ("ring", "<u2"), ("time", "<f4")])
    layout["x"] = np.random.default_rng(0).random(points)
    fields = [types.types["sensor_msgs/msg/PointField"](name=name, offset=offset,
                                                        datatype=datatype, count=1)
              for name, offset, datatype in (("x", 0, 7), ("y", 4, 7), ("z", 8, 7),
                                             ("intensity", 12, 7), ("ring", 16, 4),
                                             ("time", 18, 7))]
    msgtype = "sensor_msgs/msg/PointCloud2"
    if fmt == "rosbag1":
        path, writer, serialize = folder / "bag.bag", Ros1Writer(folder / "bag.bag"), \
            types.serialize_ros1
    else:
        plugin = StoragePlugin.MCAP if fmt == "rosbag2-mcap" else StoragePlugin.SQLITE3
        path, serialize = folder / fmt, types.serialize_cdr
        writer = Ros2Writer(path, version=9, storage_plugin=plugin)
    with writer:
        connection = writer.add_connection("/points", msgtype, typestore=types)
        for i in range(messages):
            stamp_ns = 1_700_000_000 * 10**9 + i * 10**8
            header = types.types["std_msgs/msg/Header"](
                stamp=types.types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9,
                                                                 nanosec=stamp_ns % 10**9),
                frame_id="velodyne", **({"seq": i} if fmt == "rosbag1" else {}))
            message = types.types[msgtype](header=header, height=1, width=points, fields=fields,
                                           is_bigendian=False, point_step=22,
                                           row_step=22 * points,
                                           data=layout.view(np.uint8).reshape(-1),
                                           is_dense=True)
            writer.write(connection, stamp_ns, serialize(message, msgtype))
    return path


def index_stamps(path: Path, fmt: str) -> np.ndarray | None:
    """The log times from the bag's index, through rosbags' internals (None: not measured)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        (bag,) = reader.readers
        if fmt == "rosbag1":
            ids = [c.id for c in reader.connections if c.topic == "/points"]
            return np.sort([entry.time for i in ids for entry in bag.indexes[i]])
        if fmt == "rosbag2-sqlite3":
            (storage,) = bag.storage.storages
            rows = storage.dbconn.execute(
                "SELECT messages.timestamp FROM messages JOIN topics ON messages.topic_id = "
                "topics.id WHERE topics.name = ? ORDER BY messages.timestamp", ("/points",))
            return np.array([row[0] for row in rows], dtype=np.int64)
    return None


def median_seconds(run, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=1000)
    parser.add_argument("--points", type=int, default=30000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)

    from smokeclean.bags import scan_stamps
    from smokeclean.tables import markdown_table

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in ("rosbag1", "rosbag2-sqlite3", "rosbag2-mcap"):
            folder = Path(tmp) / fmt
            folder.mkdir()
            path = write_bag(folder, fmt, args.messages, args.points)
            public = median_seconds(lambda path=path: scan_stamps(path, "/points"), args.repeats)
            index = index_stamps(path, fmt)
            if index is not None:
                assert index.tolist() == scan_stamps(path, "/points").tolist()
            indexed = median_seconds(lambda path=path, fmt=fmt: index_stamps(path, fmt),
                                     args.repeats) if index is not None else None
            size_mb = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()) / 1e6
            rows.append([fmt, f"{size_mb:.0f}", f"{public:.3f}",
                         "" if indexed is None else f"{indexed:.3f}"])
    print(f"Log times of {args.messages} PointCloud2 messages of {args.points} points, median "
          f"of {args.repeats} (seconds)\n")
    print(markdown_table(["format", "MB", "public API (scan_stamps)", "the bag's index"], rows,
                         [False, True, True, True]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
