"""A rosbag2 holding one JointTrajectory message, for ``ros2 bag play`` to send to a controller.

Needs the ``ros`` extra (``pip install 'needleplan[ros]'``: the pure-Python ``rosbags``
library, no ROS installation). The bag is a folder: sqlite3 storage, rosbag2 metadata
version 8 (the older of the two versions rosbags writes), one connection on ``topic`` with CDR-serialised
``trajectory_msgs/msg/JointTrajectory``, the same message as :func:`trajectory_message`.
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path
from typing import Any, Literal

from ..errors import InputError
from .joint_trajectory import MESSAGE_TYPE, trajectory_message

#: Where a ``joint_trajectory_controller`` named ``joint_trajectory_controller`` listens.
DEFAULT_TOPIC = "/joint_trajectory_controller/joint_trajectory"
#: rosbag2 metadata version written.
BAG_VERSION: Literal[8] = 8
_TOKEN = r"[A-Za-z_][A-Za-z0-9_]*"
_TOPIC = re.compile(rf"^/{_TOKEN}(/{_TOKEN})*$")


def check_topic(topic: str) -> str:
    """A fully qualified ROS 2 topic name such as ``/arm/joint_trajectory`` (InputError
    otherwise: tokens of letters, digits and underscores, not starting with a digit,
    separated by single slashes, no trailing slash)."""
    if not isinstance(topic, str) or not _TOPIC.match(topic):
        raise InputError(f"topic {topic!r} is not a ROS 2 topic name (e.g. {DEFAULT_TOPIC}: tokens of letters, "
                         "digits and '_', each not starting with a digit, after single '/')")
    return topic


def rosbags_available() -> bool:
    """True when the ``rosbags`` library (the ``ros`` extra) is installed."""
    import importlib.util

    return importlib.util.find_spec("rosbags") is not None


def _typestore() -> Any:
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise InputError("writing a rosbag2 needs the rosbags library: pip install 'needleplan[ros]'") from None
    return get_typestore(Stores.ROS2_HUMBLE)


def ros_message(typestore: Any, message: dict[str, Any]) -> Any:
    """The rosbags message object of a :func:`trajectory_message` dict."""
    import numpy as np

    types = typestore.types
    header_t, time_t = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    point_t, duration_t = types["trajectory_msgs/msg/JointTrajectoryPoint"], types["builtin_interfaces/msg/Duration"]
    h = message["header"]
    points = [point_t(positions=np.array(p["positions"], dtype=np.float64),
                      velocities=np.array(p["velocities"], dtype=np.float64),
                      accelerations=np.array(p["accelerations"], dtype=np.float64),
                      effort=np.array(p["effort"], dtype=np.float64),
                      time_from_start=duration_t(**p["time_from_start"])) for p in message["points"]]
    return types[MESSAGE_TYPE](header=header_t(stamp=time_t(**h["stamp"]), frame_id=h["frame_id"]),
                               joint_names=list(message["joint_names"]), points=points)


def write_bag_folder(folder: str | os.PathLike[str], message: dict[str, Any], topic: str = DEFAULT_TOPIC,
                     timestamp_ns: int | None = None) -> None:
    """Write a new rosbag2 folder (it must not exist) holding ``message`` on ``topic``.

    ``timestamp_ns``: the recording time of the message (default now).
    """
    from rosbags.rosbag2 import Writer

    typestore = _typestore()
    data = typestore.serialize_cdr(ros_message(typestore, message), MESSAGE_TYPE)
    stamp = time.time_ns() if timestamp_ns is None else int(timestamp_ns)
    with Writer(Path(folder), version=BAG_VERSION) as writer:
        conn = writer.add_connection(check_topic(topic), MESSAGE_TYPE, typestore=typestore)
        writer.write(conn, stamp, data)


def write_rosbag(path: str | os.PathLike[str], samples: Any, joint_names: Any = ("theta1", "theta2", "theta3"),
                 *, topic: str = DEFAULT_TOPIC, frame_id: str = "") -> None:
    """Write ``samples`` as one JointTrajectory message in a rosbag2 folder, atomically.

    Parameters
    ----------
    path : str or path-like
        The bag folder; a previous bag there is replaced only once the new one is complete.
    samples : Samples
        The trajectory (see :func:`~needleplan.io.trajectory_message`).
    joint_names : three str
    topic : str
        Fully qualified topic (default :data:`DEFAULT_TOPIC`).
    frame_id : str

    Raises
    ------
    InputError
        rosbags not installed, bad topic or joint names, unwritable folder.
    """
    from .output_set import OutputSet

    message = trajectory_message(samples, joint_names, frame_id=frame_id)
    check_topic(topic)
    with OutputSet() as out:
        out.add_folder(path, lambda tmp: write_bag_folder(tmp, message, topic))
