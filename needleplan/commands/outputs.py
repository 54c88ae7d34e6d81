"""Outputs shared by the commands that produce a trajectory (``plan``, ``retime``, ``stop``,
``insert``): the file options and their validation, the ROS 2 options, the animation
options, the figures, and one :class:`OutputSet` for every file of the run.

Every option is checked before anything is planned (exit 2 on a bad one): joint names of
the wrong count, an ``--animate`` or ``--rosbag`` target that cannot be written, MP4 without
ffmpeg, a rosbag2 without the ``ros`` extra. No numpy or matplotlib at import time.
"""

from __future__ import annotations

import argparse
import math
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


#: option -> (attribute, required extension)
_OUTPUTS = (
    ("--out", "out", ".csv"),
    ("--trajectory-json", "trajectory_json", ".json"),
    ("--plot-joints", "plot_joints", ".png"),
    ("--plot-margins", "plot_margins", ".png"),
    ("--plot-path", "plot_path", ".png"),
    ("--save-plan", "save_plan", ".json"),
)




def add_output_options(p: argparse.ArgumentParser) -> None:
    """``--rate``, ``--out``, ``--trajectory-json``, the ROS 2 options, ``--json``, the plots,
    ``--save-plan`` and the animation options."""
    p.add_argument("--rate", metavar="HZ", default="100",
                   help=f"sampling rate of --out and --trajectory-json, Hz (default 100, at most {common.MAX_RATE_HZ:g}); "
                        f"lowered for a long motion to keep at most {common.MAX_ROWS} rows")
    p.add_argument("--out", metavar="FILE.csv", help="write the trajectory CSV (mm, deg, s) sampled at --rate")
    p.add_argument("--trajectory-json", metavar="FILE.json",
                   help="write a ROS 2 trajectory_msgs/msg/JointTrajectory as JSON (rad, s) sampled at --rate")
    add_ros_options(p)
    common.add_json_option(p)
    p.add_argument("--plot-joints", metavar="FILE.png",
                   help="figure: joint angle, velocity, acceleration and jerk over time with the limits")
    p.add_argument("--plot-margins", metavar="FILE.png",
                   help="figure: reach margins, type-2 index and joint-limit usage over time")
    p.add_argument("--plot-path", metavar="FILE.png",
                   help="figure: the platform path over the workspace, the robot at start and goal")
    p.add_argument("--save-plan", metavar="FILE.json",
                   help="write the plan file (versioned JSON: robot, mode, path, time law, scaling, start joint "
                   "angles) that retime and stop read")
    add_animation_options(p)


def output_paths(args: argparse.Namespace, seen: dict[str, str] | None = None) -> dict[str, str]:
    """Validated output paths by attribute name, before anything is planned.

    Each must end in its extension, its folder must exist and be writable, it must not be a
    folder itself, and no two outputs may share a file (``seen``: real path -> option).
    """
    from needleplan.errors import InputError

    out: dict[str, str] = {}
    seen = {} if seen is None else seen
    for flag, attr, ext in _OUTPUTS:
        value = getattr(args, attr)
        if value is None:
            continue
        path = common.output_path(flag, value, ext)
        key = os.path.realpath(path)
        if key in seen:
            raise InputError(f"{flag}: {path!r} is also the file of {seen[key]}")
        seen[key] = flag
        out[attr] = path
    return out


def render_figures(result: Any, paths: dict[str, str]) -> dict[str, Any]:
    """The figures asked for, drawn (a PlanResult or a Motion)."""
    if not any(k.startswith("plot_") for k in paths):
        return {}
    from needleplan.plots import trajectory as tp

    figs: dict[str, Any] = {}
    if "plot_path" in paths:
        figs["plot_path"] = tp.plot_path(result)
    if "plot_joints" in paths or "plot_margins" in paths:
        smooth = result.sample_rate(tp.PLOT_RATE_HZ)        # one sampling for both figures
        if "plot_joints" in paths:
            figs["plot_joints"] = tp.plot_joints(smooth, result.robot, mode=result.mode)
        if "plot_margins" in paths:
            figs["plot_margins"] = tp.plot_margins(smooth, result.robot, mode=result.mode)
    return figs


def check_outputs(args: argparse.Namespace) -> tuple[dict[str, str], TrajectoryOutputs]:
    """Every output option of :func:`add_output_options`, checked before anything is
    computed: the file paths by attribute, and the ROS 2 and animation options."""
    taken: dict[str, str] = {}
    paths = output_paths(args, taken)
    return paths, parse(args, taken)


def write_outputs(paths: dict[str, str], samples: Samples, figures: dict[str, Any], motion: Any,
                  topts: TrajectoryOutputs) -> dict[str, str]:
    """Write every file of the run into one OutputSet: each to a temporary, all renamed into
    place once every one is complete (a failure anywhere leaves every output untouched).
    ``motion``: a PlanResult or a Motion (what the animation draws and ``--save-plan``
    saves). Returns every file written by option name."""
    from needleplan.io import OutputSet
    from needleplan.plots.figures import png_bytes

    def animate(tmp: Any) -> None:
        from needleplan.plots.animation import render_animation

        render_animation(motion.robot, motion.sample_rate(animation_rate_hz(topts)), tmp,
                         mode=motion.mode, fps=topts.fps, size_px=topts.size_px, fmt=topts.animate_format)

    with OutputSet() as out:
        write_trajectory_files(out, paths, samples, motion.robot, topts, animate)
        for attr, fig in figures.items():
            out.add_bytes(paths[attr], png_bytes(fig))
        if "save_plan" in paths:
            from needleplan.plan_file import plan_text

            out.add_text(paths["save_plan"], plan_text(motion))
    return {**paths, **topts.files()}


def motion_report(motion: Any, samples: Samples, rate_hz: float, files: dict[str, str]) -> dict[str, Any]:
    """The ``--json`` document of a re-timed or stopped motion (mm, degrees, seconds)."""
    import numpy as np

    v = motion.verification
    start, goal = motion.start.as_array(), motion.goal.as_array()
    return {
        **common.document("ok", motion.kind if motion.kind != "retime" else "retime"),
        "kind": motion.kind,
        "mode": motion.mode,
        "robot_mode": motion.robot_mode,
        "mode_differs": motion.mode != motion.robot_mode,
        "duration_s": float(motion.duration_s),
        "start_offset_s": float(motion.start_offset_s),
        "scaling": {"velocity": motion.scaling.velocity, "acceleration": motion.scaling.acceleration,
                    "jerk": motion.scaling.jerk},
        "min_reach_margin_mm": [float(m) for m in v.min_reach_margin_mm],
        "min_type2_index": float(v.min_abs_type2_index),
        "samples": len(samples),
        "rate_hz": rate_hz,
        "start": {"x_mm": float(start[0]), "y_mm": float(start[1]), "phi_deg": math.degrees(float(start[2]))},
        "end": {"x_mm": float(goal[0]), "y_mm": float(goal[1]), "phi_deg": math.degrees(float(goal[2]))},
        "start_theta_deg": [float(x) for x in np.degrees(samples.theta_rad[0])],
        "end_theta_deg": [float(x) for x in np.degrees(samples.theta_rad[-1])],
        "peak_velocity_ratio": [float(x) for x in v.peak_velocity_ratio],
        "peak_acceleration_ratio": [float(x) for x in v.peak_acceleration_ratio],
        "peak_jerk_ratio": [float(x) for x in v.peak_jerk_ratio],
        "files": dict(files),
    }


def motion_summary(motion: Any, samples: Samples, files: dict[str, str], headline: str) -> str:
    """The readable summary of a re-timed or stopped motion."""
    import numpy as np

    v = motion.verification
    sc = motion.scaling

    def deg3(a: Any) -> str:
        return ", ".join(f"{float(x):.2f}" for x in np.degrees(a))

    lines = [
        headline,
        f"  mode {motion.mode}, duration {motion.duration_s:.3f} s",
        f"  speed scaling: velocity {sc.velocity:g}, acceleration {sc.acceleration:g}, jerk {sc.jerk:g}",
        f"  smallest reach margin per leg: {', '.join(f'{m:.2f}' for m in v.min_reach_margin_mm)} mm; "
        f"smallest |type-2 index|: {v.min_abs_type2_index:.4f}",
        f"  peak % of the (scaled) limits (joints 1/2/3): velocity {common.percents(v.peak_velocity_ratio)}, "
        f"acceleration {common.percents(v.peak_acceleration_ratio)}, jerk {common.percents(v.peak_jerk_ratio)}",
        f"  start joint angles: theta = ({deg3(samples.theta_rad[0])}) deg",
        f"  end joint angles:   theta = ({deg3(samples.theta_rad[-1])}) deg",
    ]
    for attr, path in files.items():
        lines.append(f"  wrote {path} ({attr.replace('_', ' ')})")
    return "\n".join(lines)


def emit_motion(args: Any, result: Any, rate_hz: float, paths: dict[str, str], topts: TrajectoryOutputs,
                headline: str) -> None:
    """Write a motion's outputs (``retime``, ``stop``) and print its ``--json`` report or its
    summary under ``headline``. ``rate_hz``: the asked rate (lowered for a long motion)."""
    rate = common.output_rate(result.duration_s, rate_hz)     # a long motion: sparser, not millions of rows
    samples = result.sample_rate(rate)
    figures = render_figures(result, paths)
    files = write_outputs(paths, samples, figures, result, topts)
    if args.json:
        common.emit_json(args, motion_report(result, samples, rate, files))
    else:
        print(motion_summary(result, samples, files, headline))
