"""Outputs shared by the commands that produce a trajectory (``plan``, ``insert``; later ``stop``
and ``session``): the ROS 2 options, the animation options, and one :class:`OutputSet` for
every file of the run.

Every option is checked before anything is planned (exit 2 on a bad one): joint names of
the wrong count, an ``--animate`` or ``--rosbag`` target that cannot be written, MP4 without
ffmpeg, a rosbag2 without the ``ros`` extra. No numpy or matplotlib at import time.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from needleplan.commands import common

if TYPE_CHECKING:
    from needleplan.io import OutputSet
    from needleplan.robot import Robot
    from needleplan.samples import Samples

#: The topic of ``--rosbag`` unless ``--rosbag-topic`` says otherwise (needleplan.io.DEFAULT_TOPIC).
DEFAULT_TOPIC = "/joint_trajectory_controller/joint_trajectory"
DEFAULT_FPS = 20.0
DEFAULT_SIZE = "640x640"


def add_ros_options(p: argparse.ArgumentParser) -> None:
    """``--joint-names``, ``--rosbag``, ``--rosbag-topic``."""
    p.add_argument("--joint-names", metavar="A,B,C",
                   help="joint names in --trajectory-json and --rosbag (default: the robot file's [robot] "
                        "joint_names, else theta1,theta2,theta3)")
    p.add_argument("--rosbag", metavar="DIR",
                   help="write a rosbag2 folder holding the trajectory as one trajectory_msgs/msg/JointTrajectory, "
                        "for ros2 bag play (needs the ros extra: pip install 'needleplan[ros]')")
    p.add_argument("--rosbag-topic", metavar="TOPIC", default=DEFAULT_TOPIC,
                   help=f"topic of --rosbag (default {DEFAULT_TOPIC})")


def add_animation_options(p: argparse.ArgumentParser) -> None:
    """``--animate``, ``--animate-fps``, ``--animate-size``."""
    p.add_argument("--animate", metavar="FILE.gif",
                   help="write an animation of the robot moving, with the time and the smallest margins so far "
                        "(.gif, or .mp4 when ffmpeg is installed)")
    p.add_argument("--animate-fps", metavar="FPS", default=f"{DEFAULT_FPS:g}",
                   help=f"frames per second of motion time (default {DEFAULT_FPS:g}, at most 60)")
    p.add_argument("--animate-size", metavar="WxH", default=DEFAULT_SIZE,
                   help=f"frame size in px (default {DEFAULT_SIZE})")


@dataclass(frozen=True)
class TrajectoryOutputs:
    """The checked ROS 2 and animation options of one run.

    Attributes
    ----------
    joint_names : three str or None
        From ``--joint-names``; None: the robot's.
    rosbag : str or None
    topic : str
    animate : str or None
    animate_format : str
        ".gif" or ".mp4".
    fps : float
    size_px : (int, int)
    """

    joint_names: tuple[str, str, str] | None
    rosbag: str | None
    topic: str
    animate: str | None
    animate_format: str
    fps: float
    size_px: tuple[int, int]

    def names(self, robot: Robot) -> tuple[str, str, str]:
        """The joint names of the messages: ``--joint-names``, else the robot's."""
        return self.joint_names if self.joint_names is not None else robot.joint_names

    def files(self) -> dict[str, str]:
        """The outputs by name, for the summaries and ``--json``."""
        return {k: v for k, v in (("rosbag", self.rosbag), ("animate", self.animate)) if v is not None}


def parse(args: argparse.Namespace, taken: dict[str, str]) -> TrajectoryOutputs:
    """Check the ROS 2 and animation options; ``taken`` (real path -> option) holds the run's
    other outputs, which these may not share (InputError)."""
    from needleplan.errors import InputError
    from needleplan.io import check_joint_names, check_topic

    names = None
    if args.joint_names is not None:
        names = check_joint_names([n.strip() for n in args.joint_names.strip().split(",")])
    topic = check_topic(args.rosbag_topic.strip())
    rosbag = None if args.rosbag is None else rosbag_folder(args.rosbag)
    animate, fmt = None, ".gif"
    fps = _fps(args.animate_fps)
    size = _size(args.animate_size)
    if args.animate is not None:
        from needleplan.plots.animation import check_format

        animate = common.output_path("--animate", args.animate, None)
        fmt = check_format(animate)
    for flag, path in (("--rosbag", rosbag), ("--animate", animate)):
        if path is None:
            continue
        key = os.path.realpath(path)
        if key in taken:
            raise InputError(f"{flag}: {path!r} is also the file of {taken[key]}")
        taken[key] = flag
    return TrajectoryOutputs(names, rosbag, topic, animate, fmt, fps, size)


def rosbag_folder(value: str) -> str:
    """A ``--rosbag`` folder: new, or a previous rosbag2 (it holds ``metadata.yaml``) to
    replace; its parent must exist and be writable; the ``ros`` extra must be installed."""
    from needleplan.errors import InputError
    from needleplan.io.rosbag import rosbags_available

    path = value.strip().rstrip("/") or value.strip()
    if not path or not os.path.basename(path):
        raise InputError(f"--rosbag: expected a folder name, got {value!r}")
    parent = os.path.dirname(path) or "."
    if not os.path.isdir(parent):
        raise InputError(f"--rosbag: cannot write {path!r}: folder {parent!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"--rosbag: cannot write {path!r}: folder {parent!r} is not writable")
    if os.path.lexists(path) and not (os.path.isdir(path) and not os.path.islink(path)
                                      and os.path.isfile(os.path.join(path, "metadata.yaml"))):
        raise InputError(f"--rosbag: {path!r} exists and is not a rosbag2 folder (no metadata.yaml); "
                         "give a new folder name")
    if not rosbags_available():
        raise InputError("--rosbag needs the rosbags library: pip install 'needleplan[ros]'")
    return path


def _fps(text: str) -> float:
    from needleplan.plots.animation import FPS_RANGE

    (v,) = common.numbers(text, 1, "--animate-fps FPS")
    if not FPS_RANGE[0] <= v <= FPS_RANGE[1]:
        from needleplan.errors import InputError

        raise InputError(f"--animate-fps: must be in [{FPS_RANGE[0]:g}, {FPS_RANGE[1]:g}] frames/s, got {text.strip()!r}")
    return v


def _size(text: str) -> tuple[int, int]:
    from needleplan.errors import InputError
    from needleplan.plots.animation import SIZE_RANGE_PX

    parts = text.strip().lower().split("x")
    lo, hi = SIZE_RANGE_PX
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise InputError(f"--animate-size: expected WIDTHxHEIGHT in px such as {DEFAULT_SIZE}, got {text.strip()!r}")
    w, h = (int(p) for p in parts)
    if not (lo <= w <= hi and lo <= h <= hi):
        raise InputError(f"--animate-size: width and height must be in [{lo}, {hi}] px, got {text.strip()!r}")
    return w, h


def animation_rate_hz(opts: TrajectoryOutputs) -> float:
    """Sampling rate of the animation's samples, Hz: a few per frame, so that the smallest
    margins "so far" see the motion between frames too."""
    return max(4.0 * opts.fps, 100.0)


def write_trajectory_files(out: OutputSet, paths: dict[str, str], samples: Samples, robot: Robot,
                           opts: TrajectoryOutputs, animate: Callable[[Any], Any] | None) -> None:
    """Write the CSV (``paths["out"]``), the JointTrajectory JSON (``paths["trajectory_json"]``),
    the rosbag2 and the animation (``animate(temporary_path)``) into ``out``."""
    from needleplan.io import samples_to_csv_text, trajectory_json_text

    names = opts.names(robot)
    if "out" in paths:
        out.add_text(paths["out"], samples_to_csv_text(samples))
    if "trajectory_json" in paths:
        out.add_text(paths["trajectory_json"], trajectory_json_text(samples, names))
    if opts.rosbag is not None:
        from needleplan.io import trajectory_message
        from needleplan.io.rosbag import write_bag_folder

        message = trajectory_message(samples, names)
        out.add_folder(opts.rosbag, lambda tmp: write_bag_folder(tmp, message, opts.topic))
    if opts.animate is not None and animate is not None:
        out.add_file(opts.animate, animate)
