"""ROS bags: every bag here is written in the test by rosbags itself, in all three formats."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag1.reader import decompressors as ros1_decompressors
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Reader as Ros2Reader
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from smokeclean import bags
from smokeclean.bags import ROSBAG1, ROSBAG2_MCAP, ROSBAG2_SQLITE3
from smokeclean.cloud import Cloud
from smokeclean.errors import InputError, MissingFieldError, OutputError

FORMATS = [ROSBAG1, ROSBAG2_SQLITE3, ROSBAG2_MCAP]
T0_NS = 1_700_000_000 * 10**9
POINTS = "/points"

# numpy type code -> PointField datatype
DATATYPES = {"i1": 1, "u1": 2, "i2": 3, "u2": 4, "i4": 5, "u4": 6, "f4": 7, "f8": 8}
# Every datatype, a count > 1 field, gaps between fields and a padded point_step (72 > 69).
RICH_LAYOUT = {"names": ["x", "y", "z", "intensity", "i8", "u8", "i16", "ring", "i32", "u32",
                         "time", "normal"],
               "formats": ["f4", "f4", "f4", "f4", "i1", "u1", "i2", "u2", "i4", "u4", "f8",
                           ("f4", (3,))],
               "offsets": [0, 4, 8, 16, 20, 21, 22, 24, 28, 32, 40, 57],
               "itemsize": 72}


def rich_points(count: int, seed: int, order: str = "<") -> np.ndarray:
    """Structured points in RICH_LAYOUT with every field holding distinct values (extremes too)."""
    rng = np.random.default_rng(seed)
    dtype = np.dtype({**RICH_LAYOUT, "formats": [
        (order + f[0], f[1]) if isinstance(f, tuple) else order + f
        for f in RICH_LAYOUT["formats"]]})
    points = np.zeros(count, dtype)
    for name in dtype.names:
        base = dtype.fields[name][0].base
        shape = (count, *dtype.fields[name][0].shape)
        if base.kind == "f":
            points[name] = rng.normal(0, 10, shape)
        else:
            info = np.iinfo(base)
            values = rng.integers(info.min, info.max, shape, endpoint=True,
                                  dtype=base.newbyteorder("="))
            values.flat[:2] = info.min, info.max
            points[name] = values
    points["intensity"] = rng.random(count)
    return points


@functools.cache
def typestore(ros1: bool):
    """One typestore per ROS version for the whole file (its serialisers are generated once)."""
    types = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:  # Noetic's store has no tf2_msgs
        types.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                          "tf2_msgs/msg/TFMessage"))
    return types


class Bag:
    """Builds messages with a format's typestore and writes them as a bag."""

    def __init__(self, fmt: str):
        self.fmt = fmt
        self.ros1 = fmt == ROSBAG1
        self.types = typestore(self.ros1)
        self.messages: list[tuple[str, str, int, object]] = []

    def type(self, name: str):
        return self.types.types[name]

    def header(self, stamp_ns: int, frame: str):
        stamp = self.type("builtin_interfaces/msg/Time")(sec=stamp_ns // 10**9,
                                                          nanosec=stamp_ns % 10**9)
        extra = {"seq": 7} if self.ros1 else {}
        return self.type("std_msgs/msg/Header")(stamp=stamp, frame_id=frame, **extra)

    def cloud(self, points: np.ndarray, stamp_ns: int, frame: str = "velodyne", height: int = 1,
              row_padding: int = 0):
        """A PointCloud2 message holding structured ``points`` (rows of len/height)."""
        point_field = self.type("sensor_msgs/msg/PointField")
        fields = []
        for name in points.dtype.names:
            dtype, offset = points.dtype.fields[name][:2]
            count = int(np.prod(dtype.shape)) if dtype.shape else 1
            fields.append(point_field(name=name, offset=offset, datatype=DATATYPES[
                dtype.base.str[1:]], count=count))
        width = len(points) // height
        rows = points.view(np.uint8).reshape(height, -1)
        data = np.hstack([rows, np.full((height, row_padding), 0xAB, np.uint8)]).reshape(-1)
        big = points.dtype.fields["x"][0].byteorder == ">"
        return self.type("sensor_msgs/msg/PointCloud2")(
            header=self.header(stamp_ns, frame), height=height, width=width, fields=fields,
            is_bigendian=big, point_step=points.dtype.itemsize,
            row_step=rows.shape[1] + row_padding, data=data, is_dense=False)

    def odometry(self, stamp_ns: int, translation, quaternion_xyzw, child: str = "base_link"):
        geometry = "geometry_msgs/msg/"
        pose = self.type(geometry + "Pose")(
            position=self.type(geometry + "Point")(*translation),
            orientation=self.type(geometry + "Quaternion")(*quaternion_xyzw))
        covariance = np.zeros(36)
        twist = self.type(geometry + "Twist")(self.type(geometry + "Vector3")(0, 0, 0),
                                               self.type(geometry + "Vector3")(0, 0, 0))
        return self.type("nav_msgs/msg/Odometry")(
            header=self.header(stamp_ns, "odom"), child_frame_id=child,
            pose=self.type(geometry + "PoseWithCovariance")(pose, covariance),
            twist=self.type(geometry + "TwistWithCovariance")(twist, covariance))

    def tf(self, *transforms):
        """A TFMessage of (stamp_ns, parent, child, translation, quaternion xyzw) tuples."""
        geometry = "geometry_msgs/msg/"
        stamped = [self.type(geometry + "TransformStamped")(
            header=self.header(stamp_ns, parent), child_frame_id=child,
            transform=self.type(geometry + "Transform")(
                self.type(geometry + "Vector3")(*translation),
                self.type(geometry + "Quaternion")(*quaternion)))
            for stamp_ns, parent, child, translation, quaternion in transforms]
        return self.type("tf2_msgs/msg/TFMessage")(transforms=stamped)

    def string(self, text: str):
        return self.type("std_msgs/msg/String")(data=text)

    def add(self, topic: str, log_time_ns: int, message) -> None:
        self.messages.append((topic, message.__msgtype__, log_time_ns, message))

    def write(self, folder: Path, name: str = "session", qos: list | None = None,
              compression: str | None = None, version: int = 9) -> Path:
        """The bag; ``compression``: a ROS1 chunk compression or a ROS2 compression mode."""
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / (f"{name}.bag" if self.ros1 else name)
        if self.ros1:
            writer = Ros1Writer(path)
            if compression:
                writer.set_compression(Ros1Writer.CompressionFormat[compression])
            serialize = self.types.serialize_ros1
        else:
            plugin = StoragePlugin.MCAP if self.fmt == ROSBAG2_MCAP else StoragePlugin.SQLITE3
            writer = Ros2Writer(path, version=version, storage_plugin=plugin)
            if compression:
                writer.set_compression(CompressionMode[compression], CompressionFormat.ZSTD)
            writer.set_custom_data("robot", "drone-3")
            serialize = self.types.serialize_cdr
        options = {} if self.ros1 or qos is None else {"offered_qos_profiles": qos}
        with writer:
            connections = {}
            for topic, msgtype, log_time_ns, message in self.messages:
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, msgtype,
                                                               typestore=self.types, **options)
                writer.write(connections[topic], log_time_ns, serialize(message, msgtype))
        return path


def raw_messages(path: Path, topics=None) -> list[tuple]:
    """(topic, msgtype, definition, digest, log time, raw bytes) of every message, bag order."""
    with AnyReader([path]) as reader:
        return [(c.topic, c.msgtype, c.msgdef.data, c.digest, t, bytes(raw))
                for c, t, raw in reader.messages()
                if topics is None or c.topic in topics]


def assert_points_equal(cloud: Cloud, points: np.ndarray) -> None:
    assert list(cloud.fields) == list(points.dtype.names)
    for name in points.dtype.names:
        expected = points[name]
        assert cloud.fields[name].dtype == expected.dtype.newbyteorder("=")
        assert cloud.fields[name].dtype.isnative
        np.testing.assert_array_equal(cloud.fields[name], expected)


def sample_session(fmt: str, order: str = "<") -> tuple[Bag, list[np.ndarray]]:
    """Scan 0 organised 4 x 5 with NaN and (0,0,0) no-returns and padded rows, scans 1-4 of 30
    points (2 and 3 share a log time); an Odometry and a String topic in between."""
    bag = Bag(fmt)
    scans = [rich_points(20, 0, order)] + [rich_points(30, seed, order) for seed in (1, 2, 3, 4)]
    scans[0]["x"][[3, 7]] = np.nan
    for axis in "xyz":
        scans[0][axis][11] = 0.0
    log_times = [T0_NS + k * 100_000_000 for k in (0, 1, 2, 2, 3)]
    for index, (points, log_time) in enumerate(zip(scans, log_times)):
        if index == 0:
            bag.add(POINTS, log_time, bag.cloud(points, log_time - 5, height=4, row_padding=3))
        else:
            bag.add(POINTS, log_time, bag.cloud(points, log_time - 5))
        bag.add("/odom", log_time + 1, bag.odometry(log_time + 1, (index, 0, 0), (0, 0, 0, 1)))
        bag.add("/chatter", log_time + 2, bag.string(f"scan {index}"))
    return bag, scans


@pytest.fixture(params=FORMATS)
def fmt(request) -> str:
    return request.param


def test_bag_format_and_non_bags(tmp_path, fmt):
    bag, _ = sample_session(fmt)
    path = bag.write(tmp_path)
    assert bags.bag_format(path) == fmt
    not_a_bag = tmp_path / "folder"
    not_a_bag.mkdir()
    (tmp_path / "folder.bag").mkdir()
    (tmp_path / "garbage.bag").write_bytes(b"hello world, not a bag at all")
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "scan.pcd").write_text("VERSION .7\n")
    for bad, message in [(not_a_bag, "without metadata.yaml"), (tmp_path / "garbage.bag",
                                                                 "does not start with"),
                         (tmp_path / "empty.mcap", "empty"), (tmp_path / "scan.pcd", "not a bag"),
                         (tmp_path / "missing.bag", "no such file"),
                         (tmp_path / "folder.bag", "folder named .bag")]:
        with pytest.raises(InputError, match=message) as error:
            bags.pointcloud_topics(bad)
        assert "\n" not in str(error.value)


@pytest.mark.parametrize(("fmt", "order"), [(fmt, "<") for fmt in FORMATS] + [(ROSBAG1, ">")])
def test_read_scans_every_field_layout_and_grid(tmp_path, fmt, order):
    bag, scans = sample_session(fmt, order)
    path = bag.write(tmp_path)
    assert bags.pointcloud_topics(path) == [(POINTS, 5)]
    read = list(bags.read_scans(path, POINTS))
    assert [scan.index for scan in read] == [0, 1, 2, 3, 4]
    for scan, points, (_, _, log_time, _) in zip(read, scans, bag.messages[::3]):
        assert_points_equal(scan.cloud, points)
        assert scan.log_time_ns == log_time
        assert scan.header_stamp_ns == log_time - 5
        assert scan.frame_id == "velodyne"
    organised = read[0].cloud
    assert (organised.width, organised.height) == (5, 4)
    assert np.isnan(organised.fields["x"][[3, 7]]).all()
    assert organised.positions[11].tolist() == [0.0, 0.0, 0.0]
    assert organised.fields["normal"].shape == (20, 3)
    assert (read[1].cloud.width, read[1].cloud.height) == (None, None)


def test_chunks_concatenate_to_the_whole_and_stamps_come_from_the_index(tmp_path, fmt):
    bag, _ = sample_session(fmt)
    bag.messages.reverse()  # written last to first: the bags' indexes are not in log order
    path = bag.write(tmp_path)
    stamps = bags.scan_stamps(path, POINTS)
    assert stamps.dtype == np.int64
    assert stamps.tolist() == [t for topic, _, _, _, t, _ in raw_messages(path) if topic == POINTS]
    whole = list(bags.read_scans(path, POINTS))
    for bounds in ([(0, 2), (2, 3), (3, None)], [(None, 1), (1, 10)]):  # 2 | 3: a tie
        chunks = [scan for start, stop in bounds
                  for scan in bags.read_scans(path, POINTS, start, stop)]
        assert [scan.index for scan in chunks] == [0, 1, 2, 3, 4]
        for a, b in zip(chunks, whole):
            assert (a.log_time_ns, a.header_stamp_ns) == (b.log_time_ns, b.header_stamp_ns)
            for name in b.cloud.fields:
                np.testing.assert_array_equal(a.cloud.fields[name], b.cloud.fields[name])
    assert list(bags.read_scans(path, POINTS, 5, 9)) == []


def test_chunks_given_the_stamps_read_and_decode_only_their_messages(tmp_path, fmt,
                                                                     monkeypatch):
    bag, _ = sample_session(fmt)
    path = bag.write(tmp_path)
    stamps = bags.scan_stamps(path, POINTS)
    assert stamps.tolist() == [t for topic, _, _, _, t, _ in raw_messages(path)
                               if topic == POINTS]
    read, decoded = [], []
    messages, deserialize = AnyReader.messages, AnyReader.deserialize

    def reading(reader, connections=(), start=None, stop=None):
        for item in messages(reader, connections, start=start, stop=stop):
            read.append(item[1])
            yield item

    monkeypatch.setattr(AnyReader, "messages", reading)
    monkeypatch.setattr(AnyReader, "deserialize", lambda reader, raw, msgtype: decoded.append(
        msgtype) or deserialize(reader, raw, msgtype))
    assert [scan.index for scan in bags.read_scans(path, POINTS, 3, 5, stamps)] == [3, 4]
    assert decoded == [bags.POINTCLOUD2] * 2
    # the window of scans 3 and 4 (scan 2 shares scan 3's log time)
    assert read == [stamps[2], stamps[3], stamps[4]]


def smoke_by_intensity(scans: list[Cloud]):
    """masks(i): scan 0 kept whole (the full organised grid), the others split at 0.4."""
    def masks(index: int) -> np.ndarray:
        cloud = scans[index]
        return np.zeros(len(cloud), bool) if index == 0 else cloud.fields["intensity"] < 0.4
    return masks


def outputs(folder: Path, name: str) -> tuple[Path, Path]:
    return folder / "clean" / name, folder / "smoke" / name


def test_write_cleaned_bag_round_trip(tmp_path, fmt):
    order = ">" if fmt == ROSBAG2_MCAP else "<"  # one big-endian source
    bag, _ = sample_session(fmt, order)
    qos = [Qos(QosHistory.KEEP_LAST, 5, QosReliability.BEST_EFFORT, QosDurability.VOLATILE,
               QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)]
    src = bag.write(tmp_path / "in", qos=qos)
    original = list(bags.read_scans(src, POINTS))
    masks = smoke_by_intensity([scan.cloud for scan in original])
    clean_dst, smoke_dst = outputs(tmp_path / "out", src.name)
    assert bags.write_cleaned_bag(src, clean_dst, smoke_dst, POINTS, masks) == [clean_dst,
                                                                                smoke_dst]
    for dst in (clean_dst, smoke_dst):
        assert bags.bag_format(dst) == fmt
        assert sorted(p.name for p in dst.parent.iterdir()) == [dst.name]  # no temporary
        assert bags.pointcloud_topics(dst) == [(POINTS, 5)]
    clean = list(bags.read_scans(clean_dst, POINTS))
    smoke = list(bags.read_scans(smoke_dst, POINTS))
    for index, (kept, removed, before) in enumerate(zip(clean, smoke, original)):
        mask = masks(index)
        for got, expected in ((kept, before.cloud.select(~mask)),
                              (removed, before.cloud.select(mask))):
            assert (got.log_time_ns, got.header_stamp_ns, got.frame_id) == (
                before.log_time_ns, before.header_stamp_ns, before.frame_id)
            assert list(got.cloud.fields) == list(expected.fields)
            for name, values in expected.fields.items():
                np.testing.assert_array_equal(got.cloud.fields[name], values)
                assert got.cloud.fields[name].dtype == values.dtype
        assert len(removed.cloud) == int((before.cloud.fields["intensity"] < 0.4).sum()) * (
            index > 0)
    assert (clean[0].cloud.width, clean[0].cloud.height) == (5, 4)  # the full grid stays a grid

    layout = bag.messages[0][3]
    others = {"/odom", "/chatter"}
    written = []
    for dst in (clean_dst, smoke_dst):
        with AnyReader([dst]) as reader:
            copied = []
            for c, log_time_ns, raw in reader.messages():
                if c.topic in others:
                    copied.append((c.topic, c.msgtype, c.msgdef.data, c.digest, log_time_ns,
                                   raw))
                else:
                    written.append(reader.deserialize(raw, c.msgtype))
            if fmt != ROSBAG1:
                assert all(c.ext.offered_qos_profiles == qos for c in reader.connections)
        assert copied == raw_messages(src, others) and len(copied) == 10

    def fields(message) -> list[tuple]:
        return [(f.name, f.offset, f.datatype, f.count) for f in message.fields]

    for message in written:
        assert (fields(message), message.point_step, message.is_bigendian) == (
            fields(layout), layout.point_step, order == ">")
        assert message.row_step == message.width * message.point_step
        x = message.data.view(np.dtype({"names": ["x"], "formats": [order + "f4"],
                                        "offsets": [0], "itemsize": message.point_step}))["x"]
        assert message.is_dense == bool(np.isfinite(x).all())
    assert [m.height for m in written[:5]] == [4, 1, 1, 1, 1]
    assert [m.is_dense for m in written[:2]] == [False, True]


@pytest.mark.parametrize(("fmt", "compression"), [(ROSBAG1, "LZ4"), (ROSBAG1, "BZ2"),
                                                   (ROSBAG2_SQLITE3, "MESSAGE"),
                                                   (ROSBAG2_MCAP, "STORAGE"),
                                                   (ROSBAG2_MCAP, "FILE")])
def test_compression_version_and_custom_data_carried_over(tmp_path, fmt, compression):
    bag, _ = sample_session(fmt)
    src = bag.write(tmp_path, compression=compression, version=8)
    scans = [scan.cloud for scan in bags.read_scans(src, POINTS)]
    for dst in bags.write_cleaned_bag(src, *outputs(tmp_path / "out", src.name), POINTS,
                                      smoke_by_intensity(scans)):
        assert raw_messages(dst, {"/odom", "/chatter"}) == raw_messages(src, {"/odom",
                                                                              "/chatter"})
        if fmt == ROSBAG1:
            with Ros1Reader(dst) as reader:
                used = {chunk.decompressor for chunk in reader.chunks.values()}
            assert used == {ros1_decompressors[compression.lower()]}
            continue
        info = yaml.safe_load((dst / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert (info["version"], info["custom_data"]) == (8, {"robot": "drone-3"})
        storage = src.name + (".db3" if fmt == ROSBAG2_SQLITE3 else ".mcap")
        zipped = ".zstd" if compression == "FILE" else ""
        assert info["relative_file_paths"] == [storage + zipped]  # its own name, not hidden
        mode = "" if compression == "STORAGE" else compression.lower()
        assert (info["compression_mode"], info["compression_format"]) == (mode,
                                                                          "zstd" * bool(mode))
        if compression == "STORAGE":
            with Ros2Reader(dst) as reader:
                chunks = [chunk for storage in reader.storage.storages
                          for chunk in storage.chunks]
            assert {chunk.compression for chunk in chunks} == {"zstd"}


@pytest.mark.parametrize("suffix", [".mcap", ".db3"])
def test_bare_ros2_storage_file(tmp_path, suffix):
    bag, scans = sample_session(ROSBAG2_MCAP if suffix == ".mcap" else ROSBAG2_SQLITE3)
    bare = tmp_path / f"drive{suffix}"
    (bag.write(tmp_path) / f"session{suffix}").rename(bare)
    assert bags.bag_format(bare) == bag.fmt
    assert_points_equal(next(bags.read_scans(bare, POINTS, 4)).cloud, scans[4])
    clouds = [scan.cloud for scan in bags.read_scans(bare, POINTS)]
    for dst in bags.write_cleaned_bag(bare, *outputs(tmp_path / "out", bare.name), POINTS,
                                      smoke_by_intensity(clouds)):
        assert dst.is_file() and sorted(p.name for p in dst.parent.iterdir()) == [dst.name]
        assert bags.pointcloud_topics(dst) == [(POINTS, 5)]
        assert raw_messages(dst, {"/odom", "/chatter"}) == raw_messages(bare, {"/odom",
                                                                               "/chatter"})


def test_write_cleaned_bag_refuses_and_leaves_nothing(tmp_path, fmt):
    bag, _ = sample_session(fmt)
    src = bag.write(tmp_path)
    scans = [scan.cloud for scan in bags.read_scans(src, POINTS)]
    masks = smoke_by_intensity(scans)
    with pytest.raises(OutputError, match="input bag"):
        bags.write_cleaned_bag(src, src, tmp_path / "smoke" / src.name, POINTS, masks)
    wrong = tmp_path / ("clean.mcap" if fmt == ROSBAG1 else "clean.bag")
    with pytest.raises(OutputError):
        bags.write_cleaned_bag(src, wrong, tmp_path / "smoke" / wrong.name, POINTS, masks)

    def failing(index: int):
        if index == 3:
            raise RuntimeError("worker died")
        return masks(index)

    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="worker died"):
        bags.write_cleaned_bag(src, *outputs(out, src.name), POINTS, failing)
    assert [p for p in out.rglob("*") if not p.is_dir()] == []

    with pytest.raises(OutputError, match="a mask of 3 points for a scan of 20"):
        bags.write_cleaned_bag(src, *outputs(out, src.name), POINTS,
                               lambda i: np.zeros(3, bool))
    assert [p for p in out.rglob("*") if not p.is_dir()] == []

    bags.write_cleaned_bag(src, *outputs(out, src.name), POINTS, masks)
    if fmt != ROSBAG1:
        with pytest.raises(OutputError, match="exists"):
            bags.write_cleaned_bag(src, *outputs(out, src.name), POINTS, masks)


def test_a_failed_scan_is_passed_through_or_left_out(tmp_path, fmt):
    bag, _ = sample_session(fmt)
    src = bag.write(tmp_path)
    scans = [scan.cloud for scan in bags.read_scans(src, POINTS)]
    masks = smoke_by_intensity(scans)
    source = [m for m in raw_messages(src) if m[0] == POINTS]
    for drop in (False, True):
        clean, smoke = bags.write_cleaned_bag(src, *outputs(tmp_path / f"out{drop}", src.name),
                                              POINTS, lambda i: None if i == 2 else masks(i),
                                              drop_failed=drop)
        written = [m for m in raw_messages(clean) if m[0] == POINTS]
        assert len(written) == 4 if drop else written[2] == source[2] and len(written) == 5
        assert len(list(bags.read_scans(smoke, POINTS))) == 4


def test_ros1_topic_with_two_publishers(tmp_path):
    bag = Bag(ROSBAG1)
    scans = [rich_points(6, seed) for seed in range(4)]
    path = tmp_path / "two.bag"
    with Ros1Writer(path) as writer:
        publishers = [writer.add_connection(POINTS, bags.POINTCLOUD2, typestore=bag.types,
                                            callerid=name) for name in ("/a", "/b")]
        for index in (1, 0, 3, 2):  # /a logs scans 1 and 3, /b scans 0 and 2
            message = bag.cloud(scans[index], T0_NS + index)
            writer.write(publishers[index % 2 == 0], T0_NS + index,
                         bag.types.serialize_ros1(message, bags.POINTCLOUD2))
    assert bags.scan_stamps(path, POINTS).tolist() == [T0_NS + i for i in range(4)]
    for index, points in enumerate(scans):
        assert_points_equal(next(bags.read_scans(path, POINTS, index)).cloud, points)
    clean, smoke = bags.write_cleaned_bag(path, *outputs(tmp_path / "out", "two.bag"), POINTS,
                                          lambda i: np.arange(6) >= i)
    assert [len(scan.cloud) for scan in bags.read_scans(clean, POINTS)] == [0, 1, 2, 3]
    assert [len(scan.cloud) for scan in bags.read_scans(smoke, POINTS)] == [6, 5, 4, 3]
    for dst in (clean, smoke):
        with AnyReader([dst]) as reader:
            callers = sorted((c.topic, c.ext.callerid) for c in reader.connections)
        assert callers == [(POINTS, "/a"), (POINTS, "/b")]


def test_topic_choice(tmp_path):
    bag = Bag(ROSBAG2_MCAP)
    points = rich_points(3, 0)
    for topic in ("/front", "/rear", "/rear"):
        bag.add(topic, T0_NS, bag.cloud(points, T0_NS))
    bag.add("/odom", T0_NS, bag.odometry(T0_NS, (0, 0, 0), (0, 0, 0, 1)))
    path = bag.write(tmp_path)
    assert bags.pointcloud_topics(path) == [("/front", 1), ("/rear", 2)]
    assert bags.choose_topic(path, "/rear") == "/rear"
    cases = [(None, (r"2 PointCloud2 topics, /front \(1 message\), /rear \(2 messages\); "
                     r"choose one with --topic")),
             ("/side", "no topic /side; its PointCloud2 topics are /front"),
             ("/odom", "holds nav_msgs/msg/Odometry, not PointCloud2")]
    for topic, message in cases:
        with pytest.raises(InputError, match=message):
            bags.choose_topic(path, topic)
    with pytest.raises(InputError, match="2 PointCloud2 topics"):
        list(bags.read_scans(path))

    only_odometry = Bag(ROSBAG1)
    only_odometry.add("/odom", T0_NS, only_odometry.odometry(T0_NS, (0, 0, 0), (0, 0, 0, 1)))
    with pytest.raises(InputError, match="has no sensor_msgs/PointCloud2 topic"):
        bags.choose_topic(only_odometry.write(tmp_path))


def test_message_without_xyz_and_malformed_layout(tmp_path):
    bag = Bag(ROSBAG2_SQLITE3)
    no_z = np.zeros(4, [("x", "<f4"), ("y", "<f4"), ("intensity", "<f4")])
    bag.add(POINTS, T0_NS, bag.cloud(no_z, T0_NS))
    truncated = bag.cloud(rich_points(4, 0), T0_NS + 1)
    truncated.data = truncated.data[:-10]
    bag.add(POINTS, T0_NS + 1, truncated)
    path = bag.write(tmp_path)
    with pytest.raises(MissingFieldError, match="no 'z' field .* /points message 0"):
        list(bags.read_scans(path, POINTS, 0, 1))
    with pytest.raises(InputError, match="message 1: 278 data bytes .* truncated"):
        list(bags.read_scans(path, POINTS, 1))


@pytest.mark.parametrize("how", ["truncate", "scribble"])
def test_damaged_bag_gives_one_line(tmp_path, fmt, how):
    bag, _ = sample_session(fmt)
    path = bag.write(tmp_path)
    storage = path if path.is_file() else next(path.glob("*.db3"), None) or next(path.glob(
        "*.mcap"))
    data = bytearray(storage.read_bytes())
    if how == "truncate":
        data = data[: len(data) // 2]
    else:  # keep the magic, overwrite the rest
        data[16:] = bytes(len(data) - 16)
    storage.write_bytes(bytes(data))
    with pytest.raises(InputError) as error:
        list(bags.read_scans(path, POINTS))
    assert "\n" not in str(error.value)
    assert str(path) in str(error.value)


def rotation_z(degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def quaternion_z(degrees: float) -> tuple:
    return 0.0, 0.0, np.sin(np.radians(degrees) / 2), np.cos(np.radians(degrees) / 2)


def pose(rotation: np.ndarray, translation) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = rotation, translation
    return matrix


def test_odometry_topic_with_static_mount(tmp_path, fmt):
    bag = Bag(fmt)  # logged in the opposite order of their stamps
    bag.add("/odom", T0_NS + 10**9, bag.odometry(T0_NS + 2 * 10**9, (0, 0, 0), (0, 0, 0, 1)))
    bag.add("/odom", T0_NS + 2 * 10**9, bag.odometry(T0_NS + 10**9, (1, 2, 3), quaternion_z(90)))
    bag.add(POINTS, T0_NS, bag.cloud(rich_points(3, 0), T0_NS, frame="velodyne"))
    trajectory = bags.read_odometry(bag.write(tmp_path / "plain"))
    times_s, poses = trajectory.times_s, trajectory.poses
    np.testing.assert_allclose(times_s, T0_NS / 1e9 + np.array([1.0, 2.0]))
    expected = [[[0, -1, 0, 1], [1, 0, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]], np.eye(4)]
    np.testing.assert_allclose(poses, expected, atol=1e-12)

    # base_link -> velodyne: 0.5 m forward, 0.25 m up, upside down (180 deg about x); a moving
    # TF that disagrees with the odometry does not count when there is an odometry topic
    bag.add("/tf_static", T0_NS, bag.tf((T0_NS, "base_link", "velodyne", (0.5, 0, 0.25),
                                         (1, 0, 0, 0))))
    for stamp_ns in (T0_NS, T0_NS + 3 * 10**9):
        bag.add("/tf", stamp_ns, bag.tf((stamp_ns, "odom", "base_link", (9, 9, 9), (0, 0, 0, 1))))
    poses = bags.read_odometry(bag.write(tmp_path / "mounted"), "/odom").poses
    expected = [[[0, 1, 0, 1], [1, 0, 0, 2.5], [0, 0, -1, 3.25], [0, 0, 0, 1]],
                [[1, 0, 0, 0.5], [0, -1, 0, 0], [0, 0, -1, 0.25], [0, 0, 0, 1]]]
    np.testing.assert_allclose(poses, expected, atol=1e-12)
    with pytest.raises(InputError, match="no nav_msgs/Odometry topic /gps"):
        bags.read_odometry(tmp_path / "mounted" / ("session.bag" if fmt == ROSBAG1
                                                     else "session"), "/gps")


def test_odometry_from_tf_chain(tmp_path, fmt):
    bag = Bag(fmt)
    second = 10**9
    bag.add("/tf_static", T0_NS, bag.tf((T0_NS, "base_link", "velodyne", (0, 0, 1), (0, 0, 0, 1))))
    # odom -> base_link from -1 s, before map -> odom starts: only [0, 2] s gives poses
    bag.add("/tf", T0_NS - second, bag.tf((T0_NS - second, "odom", "base_link", (5, 5, 5),
                                           (0, 0, 0, 1))))
    bag.add("/tf", T0_NS, bag.tf((T0_NS, "map", "odom", (0, 0, 0), (0, 0, 0, 1)),
                                 (T0_NS, "odom", "base_link", (0, 0, 0), (0, 0, 0, 1))))
    bag.add("/tf", T0_NS + second, bag.tf((T0_NS + second, "/odom", "/base_link", (1, 0, 0),
                                           quaternion_z(90))))
    bag.add("/tf", T0_NS + 2 * second, bag.tf(
        (T0_NS + 2 * second, "map", "odom", (2, 0, 0), quaternion_z(90)),
        (T0_NS + 2 * second, "odom", "base_link", (2, 0, 0), (0, 0, 0, 1))))
    bag.add(POINTS, T0_NS, bag.cloud(rich_points(3, 0), T0_NS, frame="/velodyne"))
    trajectory = bags.read_odometry(bag.write(tmp_path))
    times_s, poses = trajectory.times_s, trajectory.poses
    np.testing.assert_allclose(times_s, T0_NS / 1e9 + np.array([0.0, 1.0, 2.0]))
    half = np.sqrt(0.5)
    expected = [pose(np.eye(3), (0, 0, 1)),
                # map->odom halfway: 1 m along x, 45 deg; odom->base_link: 1 m along x, 90 deg
                pose(rotation_z(135), (1 + half, half, 1)),
                pose(rotation_z(90), (2, 2, 1))]
    np.testing.assert_allclose(poses, expected, atol=1e-9)


def test_odometry_with_repeated_stamps_gives_one_pose_a_stamp(tmp_path):
    """Two odometry messages of one stamp gave a NaN velocity."""
    bag = Bag(ROSBAG1)
    # the third message repeats the second's stamp
    for k, (seconds, x) in enumerate(((0, 0.0), (1, 0.5), (1, 9.0), (3, 1.0))):
        bag.add("/odom", T0_NS + k, bag.odometry(T0_NS + seconds * 10**9, (x, 0, 0),
                                                 (0, 0, 0, 1)))
    bag.add(POINTS, T0_NS, bag.cloud(rich_points(3, 0), T0_NS))
    trajectory = bags.read_odometry(bag.write(tmp_path))
    np.testing.assert_allclose(trajectory.times_s - T0_NS / 1e9, [0, 1, 3])
    np.testing.assert_allclose(trajectory.positions_m[:, 0], [0.0, 0.5, 1.0])


def test_no_pose_source_gives_none(tmp_path):
    bag = Bag(ROSBAG2_SQLITE3)
    bag.add(POINTS, T0_NS, bag.cloud(rich_points(3, 0), T0_NS))
    bag.add("/tf_static", T0_NS, bag.tf((T0_NS, "base_link", "velodyne", (0, 0, 1),
                                         (0, 0, 0, 1))))
    assert bags.read_odometry(bag.write(tmp_path)) is None


def test_each_message_is_read_and_decoded_on_its_own(tmp_path):
    """A message that cannot be decoded and a damaged chunk fail only their own messages."""
    from rosbags.rosbag1 import Reader as Ros1Reader

    bag = Bag(ROSBAG1)
    scans = [rich_points(12000, seed) for seed in range(6)]
    for index, points in enumerate(scans):
        message = bag.cloud(points, T0_NS + index)
        if index == 5:
            message.data = message.data[:-10]
        bag.add(POINTS, T0_NS + index, message)
    path = bag.write(tmp_path, compression="BZ2")
    stamps = bags.scan_stamps(path, POINTS)  # as a session found them, before the damage
    with Ros1Reader(path) as reader:  # chunks of two messages
        second_chunk = reader.chunk_infos[1].pos
    data = bytearray(path.read_bytes())
    data[second_chunk + 20000:second_chunk + 20100] = bytes(100)  # inside its compressed data
    path.write_bytes(bytes(data))
    read = dict(bags.read_each(path, POINTS, stamps=stamps))
    assert sorted(read) == list(range(6))
    for index in (0, 1, 4):
        assert_points_equal(read[index].cloud, scans[index])
    for index in (2, 3):
        assert isinstance(read[index], InputError)
        assert str(read[index]).startswith(f"{path}: {POINTS} message {index}: cannot read")
    assert isinstance(read[5], InputError) and "message 5: " in str(read[5])
    assert "truncated" in str(read[5])
    assert [index for index, _ in bags.read_each(path, POINTS, 3, 5, stamps)] == [3, 4]
    with pytest.raises(InputError, match="damaged or truncated: repair it") as error:
        bags.scan_stamps(path, POINTS)  # the log times come with the messages
    assert "\n" not in str(error.value)
