"""ROS bags without ROS: PointCloud2 scans and poses in, cleaned bags out, through the
pure-Python ``rosbags`` package's public readers and writers.

Formats (:func:`bag_format`): ``rosbag1`` (a ROS1 ``.bag`` file, or the split files of one
recording), ``rosbag2-sqlite3`` and ``rosbag2-mcap`` (a ROS2 bag folder with ``metadata.yaml``,
or a bare ``.db3`` / ``.mcap`` storage file).

* :mod:`.codec`: PointCloud2 messages to Clouds and back;
* :mod:`.reader`: formats, topics, log times and the scans, each message on its own;
* :mod:`.writer`: the cleaned bags (kept and removed points), every other message copied;
* :mod:`.transforms`: the sensor's trajectory from odometry or TF.
"""

from smokeclean.bags.reader import (
    FORMATS,
    POINTCLOUD2,
    ROSBAG1,
    ROSBAG2_MCAP,
    ROSBAG2_SQLITE3,
    Bag,
    BagScan,
    bag_format,
    bag_name,
    bag_paths,
    choose_topic,
    message_sha256s,
    pointcloud_topics,
    read_each,
    read_scans,
    scan_stamps,
)
from smokeclean.bags.transforms import read_odometry
from smokeclean.bags.writer import write_cleaned_bag

__all__ = ["FORMATS", "POINTCLOUD2", "ROSBAG1", "ROSBAG2_MCAP", "ROSBAG2_SQLITE3",
           "Bag", "BagScan", "bag_format", "bag_name", "bag_paths",
           "choose_topic", "message_sha256s", "pointcloud_topics", "read_each", "read_odometry",
           "read_scans", "scan_stamps", "write_cleaned_bag"]
