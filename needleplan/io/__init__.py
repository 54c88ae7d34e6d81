"""Files in and out: the trajectory CSV, the ROS 2 JointTrajectory JSON and rosbag2, and
atomic writes (one file, or every file of one run together).

* :mod:`.atomic`: a temporary beside the target, renamed onto it when complete;
* :mod:`.output_set`: the files of one run renamed into place together;
* :mod:`.trajectory_csv`: the CSV (mm, degrees, seconds);
* :mod:`.joint_trajectory`: ``trajectory_msgs/msg/JointTrajectory`` as JSON (rad, s);
* :mod:`.rosbag`: that message in a rosbag2 (the ``ros`` extra).
"""

from __future__ import annotations

from .atomic import atomic_path, atomic_write_bytes, atomic_write_text
from .joint_trajectory import (
    DEFAULT_JOINT_NAMES,
    check_joint_names,
    ros_time,
    trajectory_json_text,
    trajectory_message,
    write_trajectory_json,
)
from .output_set import OutputSet
from .rosbag import DEFAULT_TOPIC, check_topic, write_rosbag
from .trajectory_csv import (
    ACCELERATION_COLUMNS,
    BASE_COLUMNS,
    STANDARD_COLUMNS,
    VELOCITY_COLUMNS,
    read_trajectory_csv,
    samples_to_csv_text,
    write_csv,
)

__all__ = [
    "ACCELERATION_COLUMNS", "BASE_COLUMNS", "DEFAULT_JOINT_NAMES", "DEFAULT_TOPIC", "OutputSet",
    "STANDARD_COLUMNS", "VELOCITY_COLUMNS", "atomic_path", "atomic_write_bytes", "atomic_write_text",
    "check_joint_names", "check_topic", "read_trajectory_csv", "ros_time", "samples_to_csv_text",
    "trajectory_json_text", "trajectory_message", "write_csv", "write_rosbag", "write_trajectory_json",
]
