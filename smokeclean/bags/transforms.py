"""The sensor's poses from a bag: a nav_msgs/Odometry topic or the TF tree.

Poses are sensor-to-world 4x4 matrices T with p_world = T p_sensor, at header stamps (s). From
a nav_msgs/Odometry topic: the pose of its ``child_frame_id``, times the static TF
(``/tf_static``) from that frame to the cloud's frame when the bag has one. Otherwise from TF:
the chain of transforms from the cloud's frame up to the root of its tree, at the stamps of the
moving (``/tf``) transforms in it; where the chain has several moving transforms, each is
interpolated (linear in translation, slerp in rotation) at the stamps of the others, over the
time they all cover. Frame names are compared without a leading ``/``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation, Slerp

from smokeclean.bags.codec import stamp_ns
from smokeclean.bags.reader import (
    Bag,
    bag_name,
    cloud_connections,
    deserialize,
    messages,
    one_line,
    open_bag,
)
from smokeclean.errors import InputError
from smokeclean.trajectories import Trajectory

ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")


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
        raise InputError(f"{where}: invalid orientation ({one_line(error)}); the bag holds a "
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


def _transform_tree(reader: AnyReader, path: str, static_only: bool) -> dict[str, _Edge]:
    """Child frame -> edge to its parent, from the TF topics (``*tf_static``: static)."""
    samples: dict[str, list] = {}
    parents: dict[str, tuple[str, bool]] = {}
    connections = [c for c in reader.connections if c.msgtype in TF_MESSAGES
                   and (c.topic.endswith("tf_static") or not static_only)]
    for connection, _, raw in messages(reader, path, connections):
        static = connection.topic.endswith("tf_static")
        message = deserialize(reader, raw, connection, f"{path}: {connection.topic}")
        for transform in message.transforms:
            parent, child = _frame(transform.header.frame_id), _frame(transform.child_frame_id)
            if parents.setdefault(child, (parent, static))[0] != parent:
                raise InputError(f"{path}: TF gives frame {child!r} two parents, "
                                 f"{parents[child][0]!r} and {parent!r}; a TF tree has one")
            t, q = transform.transform.translation, transform.transform.rotation
            samples.setdefault(child, []).append(
                (stamp_ns(transform.header.stamp), (t.x, t.y, t.z), (q.x, q.y, q.z, q.w)))
    tree = {}
    for child, rows in samples.items():
        rows.sort(key=lambda row: row[0])  # stable: the first of equal stamps stays
        times = np.array([row[0] for row in rows], dtype=np.int64)
        keep = np.r_[True, np.diff(times) > 0]
        tree[child] = _Edge(parents[child][0], parents[child][1], times[keep],
                            np.array([row[1] for row in rows])[keep],
                            _rotations([row[2] for row in rows], f"{path}: TF {child}")[keep])
    return tree


def _chain(tree: dict[str, _Edge], frame: str, path: str) -> list[_Edge]:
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
              path: str) -> tuple[np.ndarray, np.ndarray] | None:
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
                  path: str) -> np.ndarray | None:
    """child_T_sensor from static TF edges, or None when they do not lead from sensor to child."""
    chain = []
    for edge in _chain(tree, sensor, path):
        if not edge.static:
            return None
        chain.append(edge)
        if edge.parent == child:
            return _compose(chain, np.zeros(1, np.int64))[0]
    return None


def _odometry(reader: AnyReader, path: str,
              topic: str) -> tuple[np.ndarray, str, np.ndarray] | None:
    """(stamps ns, child frame, world_T_child) of an Odometry topic sorted by stamp, one pose a
    stamp (the first logged of equal stamps); None if empty."""
    stamps, translations, quaternions, children = [], [], [], set()
    connections = [c for c in reader.connections if c.topic == topic]
    for connection, _, raw in messages(reader, path, connections):
        message = deserialize(reader, raw, connection, f"{path}: {topic}")
        pose = message.pose.pose
        stamps.append(stamp_ns(message.header.stamp))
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
    times = np.array(stamps, dtype=np.int64)[order]
    order = order[np.r_[True, np.diff(times) > 0]]  # of equal stamps the first stays, as in TF
    rotations = _rotations(quaternions, f"{path}: {topic}")
    poses = _matrices(np.array(translations)[order], rotations[order])
    return np.array(stamps, dtype=np.int64)[order], children.pop(), poses


def _sensor_frame(reader: AnyReader, path: str, cloud_topic: str | None) -> str:
    """The frame_id of the first PointCloud2 message on ``cloud_topic``."""
    connections = cloud_connections(reader, path, cloud_topic)
    for connection, _, raw in messages(reader, path, connections):
        message = deserialize(reader, raw, connection, f"{path}: {connection.topic} message 0")
        return _frame(message.header.frame_id)
    raise InputError(f"{path}: {connections[0].topic} has no messages, so the sensor's frame "
                     f"is unknown")


def read_odometry(bag: Bag, topic: str | None = None, *,
                  cloud_topic: str | None = None) -> Trajectory | None:
    """The sensor's trajectory in the world (p_world = T p_sensor, at header stamps).

    From the nav_msgs/Odometry ``topic`` (None: the bag's only one), composed with the static TF
    from its child frame to the cloud's frame where the bag has it; without an odometry topic,
    from the TF chain above the frame of ``cloud_topic``'s scans (None: the only PointCloud2
    topic). None when the bag has no odometry and TF does not move the cloud's frame.
    """
    path = bag_name(bag)
    with open_bag(bag) as reader:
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
            found = _tf_poses(tree, _sensor_frame(reader, path, cloud_topic), path)
            return None if found is None else Trajectory(found[1], found[0])
        found = _odometry(reader, path, topic)
        if found is None:
            return None
        stamps_ns, child, poses = found
        if any(edge.static for edge in tree.values()):
            mount = _static_mount(tree, child, _sensor_frame(reader, path, cloud_topic), path)
            if mount is not None:
                poses = poses @ mount
        return Trajectory(poses, stamps_ns / 1e9)
