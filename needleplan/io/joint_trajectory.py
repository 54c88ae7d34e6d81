"""ROS 2 ``trajectory_msgs/msg/JointTrajectory`` as JSON: exactly the message's fields.

The document is the message in the usual message-to-JSON form (field names as keys,
nested messages as objects, ``builtin_interfaces`` times as ``{"sec", "nanosec"}``)::

    {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
     "joint_names": ["theta1", "theta2", "theta3"],
     "points": [{"positions": [rad x3], "velocities": [rad/s x3],
                 "accelerations": [rad/s^2 x3], "effort": [],
                 "time_from_start": {"sec": 0, "nanosec": 10000000}}, ...]}

Positions are the trajectory's continuous joint angles as the library gives them (turns
included, never wrapped into (-pi, pi]; angles that another tool wrapped are unwrapped). Missing velocities or accelerations, and the
effort, are empty lists: the message's way of saying "not given". A header stamp of zero
tells a ``joint_trajectory_controller`` to start at once. Nothing else is in the file (the
run's summary is the command's ``--json``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import InputError
from ..samples import Samples
from .atomic import write_all

#: The message type, as ROS 2 names it.
MESSAGE_TYPE = "trajectory_msgs/msg/JointTrajectory"
#: Joint names when neither the caller nor the robot gives any.
DEFAULT_JOINT_NAMES = ("theta1", "theta2", "theta3")
_NS_PER_S = 1_000_000_000
#: Largest time a ``builtin_interfaces/Duration`` holds (its ``sec`` is an int32), s.
MAX_TIME_S = float(2**31 - 1)


def ros_time(t_s: float) -> dict[str, int]:
    """Seconds to ``{"sec", "nanosec"}`` (rounded to the nearest nanosecond, 0 <= nanosec <
    1e9, as ``builtin_interfaces`` requires).

    Raises
    ------
    InputError
        A negative, non-finite or too large time.
    """
    t = float(t_s)
    if not (math.isfinite(t) and 0.0 <= t <= MAX_TIME_S):
        raise InputError(f"time {t_s!r} s cannot be a ROS 2 time (finite, 0 .. {MAX_TIME_S:g} s)")
    sec, nanosec = divmod(round(t * _NS_PER_S), _NS_PER_S)
    return {"sec": int(sec), "nanosec": int(nanosec)}


def check_joint_names(names: Sequence[str]) -> tuple[str, str, str]:
    """Three distinct, non-empty, printable names without surrounding spaces (InputError
    otherwise); a str is refused (it is not a list of names)."""
    if isinstance(names, str) or not isinstance(names, Sequence):
        raise InputError(f"joint names: expected a list of 3 names, got {names!r}")
    out = [n for n in names]
    if len(out) != 3:
        raise InputError(f"joint names: expected 3 names (one per active joint), got {len(out)}: {list(out)!r}")
    for n in out:
        if not isinstance(n, str) or not n or n != n.strip() or not n.isprintable() or len(n) > 100:
            raise InputError(f"joint names: {n!r} is not a name (non-empty, printable, at most 100 "
                             "characters, no surrounding spaces)")
    if len(set(out)) != 3:
        raise InputError(f"joint names: the 3 names must differ, got {list(out)!r}")
    return (out[0], out[1], out[2])


def _column(a: np.ndarray | None, what: str) -> list[list[float]] | None:
    if a is None:
        return None
    v = np.asarray(a, dtype=float)
    if not np.all(np.isfinite(v)):
        raise InputError(f"{what} have NaN or inf values; refusing to write them")
    rows: list[list[float]] = v.tolist()
    return rows


def trajectory_message(samples: Samples, joint_names: Sequence[str] = DEFAULT_JOINT_NAMES, *,
                       frame_id: str = "", stamp_s: float = 0.0) -> dict[str, Any]:
    """The JointTrajectory message of ``samples`` as a JSON-ready dict.

    Parameters
    ----------
    samples : Samples
        The trajectory (rad, rad/s, rad/s^2, s); time stamps from 0, increasing.
    joint_names : three str
        Names of the active joints, leg order (a robot's ``joint_names``).
    frame_id : str
        ``header.frame_id`` (empty by default: joint trajectories need no frame).
    stamp_s : float
        ``header.stamp``, s (0: start when received).

    Returns
    -------
    dict
        Exactly the fields of ``trajectory_msgs/msg/JointTrajectory``.

    Raises
    ------
    InputError
        Not Samples, bad joint names, non-finite values, times that are not increasing.
    """
    if not isinstance(samples, Samples):
        raise InputError(f"expected Samples, got {type(samples).__name__}")
    names = check_joint_names(joint_names)
    if not isinstance(frame_id, str) or not frame_id.isprintable():
        raise InputError(f"frame_id must be a printable string, got {frame_id!r}")
    t = np.asarray(samples.t_s, dtype=float)
    if not np.all(np.isfinite(t)):
        raise InputError("t_s has NaN or inf values; refusing to write them")
    if np.any(np.diff(t) <= 0.0):
        raise InputError("t_s must increase from sample to sample")
    times = [ros_time(x) for x in t.tolist()]
    ns = [x["sec"] * _NS_PER_S + x["nanosec"] for x in times]
    # a point less than 1 ns before the next one (the end time may follow the last regular
    # sample that closely) would share its stamp: the later one, the exact end, is kept
    keep = [k for k in range(len(ns)) if k == len(ns) - 1 or ns[k] < ns[k + 1]]
    # continuous already; a jump of more than pi between two points (angles wrapped by another
    # tool) is taken as a wrap, so that a follower never sees a jump of 2 pi
    pos = _column(np.unwrap(np.asarray(samples.theta_rad, dtype=float), axis=0), "positions")
    vel = _column(samples.dtheta_rad_s, "velocities")
    acc = _column(samples.ddtheta_rad_s2, "accelerations")
    assert pos is not None
    points = [{"positions": pos[k], "velocities": [] if vel is None else vel[k],
               "accelerations": [] if acc is None else acc[k], "effort": [],
               "time_from_start": times[k]} for k in keep]
    return {"header": {"stamp": ros_time(stamp_s), "frame_id": frame_id}, "joint_names": list(names),
            "points": points}


def trajectory_json_text(samples: Samples, joint_names: Sequence[str] = DEFAULT_JOINT_NAMES, *,
                         frame_id: str = "") -> str:
    """The file :func:`write_trajectory_json` writes, as a string (deterministic; one point
    per line)."""
    msg = trajectory_message(samples, joint_names, frame_id=frame_id)
    head = [f"  {json.dumps(k)}: {json.dumps(msg[k], allow_nan=False)}," for k in ("header", "joint_names")]
    points = ",\n".join("    " + json.dumps(p, allow_nan=False) for p in msg["points"])
    return "{\n" + "\n".join(head) + '\n  "points": [\n' + points + "\n  ]\n}\n"


def write_trajectory_json(path: str | os.PathLike[str], samples: Samples,
                          joint_names: Sequence[str] = DEFAULT_JOINT_NAMES, *, frame_id: str = "") -> None:
    """Write the JointTrajectory message of ``samples`` as JSON, atomically.

    See :func:`trajectory_message` for the fields and units (rad, rad/s, rad/s^2; times as
    ``{"sec", "nanosec"}``).

    Raises
    ------
    InputError
        Bad joint names, non-finite values, unwritable folder.
    """
    write_all(path, trajectory_json_text(samples, joint_names, frame_id=frame_id))
