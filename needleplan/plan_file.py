"""Plan files: a motion saved as versioned JSON, to re-time, stop or send later.

A plan file (``schema`` ``"needleplan.plan"``, ``schema_version`` 1) holds everything that
defines a :class:`~needleplan.motion.Motion` exactly: the robot's tables and their
fingerprint, the working mode, the continuous joint angles at the start, the path's
control points, the timing parameter's control values, the time law's pieces, the speed
scaling and the checks the motion keeps (recovery, type-2 side). Floats are written
exactly (shortest repr), infinite joint bounds as the strings ``"inf"`` / ``"-inf"``.

Loading refuses (InputError, one line) a file that is not a regular file or is too large,
is not JSON, is of another or a newer schema, misses a key or has a value of the wrong
type or shape, whose robot does not match its fingerprint or the robot given, or whose
motion fails the independent verification (a corrupted or hand-edited file).
"""

from __future__ import annotations

import json
import math
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from . import __version__
from .errors import InputError, NeedlePlanError, VerificationError
from .io import atomic_write_text
from .motion import KINDS, Motion, as_motion, verify_motion
from .path import Path
from .robot import Robot
from .robot_file import read_text_file
from .timing import Reparam, Scaling, TimeLaw, Trajectory

SCHEMA = "needleplan.plan"
SCHEMA_VERSION = 1
#: Largest plan file read, bytes.
MAX_PLAN_BYTES = 64 << 20
#: Largest path coordinate and rotation a plan file may hold (far outside any robot's reach).
MAX_COORDINATE_MM = 1e5
MAX_ROTATION_RAD = 1e3


def plan_document(motion: Motion) -> dict[str, Any]:
    """The JSON document of a motion (see the module docstring)."""
    traj = motion.trajectory
    law = traj.law
    return {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "needleplan_version": __version__,
        "kind": motion.kind,
        "robot": {k: _encode(v) if k == "limits" else v for k, v in motion.robot.to_dict().items()},
        "robot_fingerprint": motion.robot.fingerprint,
        "mode": traj.mode,
        "type2_side": motion.type2_side,
        "recover_start": motion.recover_start,
        "scaling": {"velocity": motion.scaling.velocity, "acceleration": motion.scaling.acceleration,
                    "jerk": motion.scaling.jerk},
        "start_offset_s": motion.start_offset_s,
        "verify_rate_hz": motion.verify_rate_hz,
        "start_theta_rad": [float(x) for x in traj.theta0_rad],
        "path": {"control_points": traj.path.control_points.tolist()},
        "reparam": {"ctrl": traj.reparam.ctrl.tolist(), "u_end": float(traj.reparam.u_end)},
        "law": {"t0_s": law.t0_s.tolist(), "w0": law.w0.tolist(), "v0": law.v0.tolist(), "a0": law.a0.tolist(),
                "jerk": law.jerk.tolist(), "duration_s": float(law.duration_s), "w_end": float(law.w_end)},
        "duration_s": float(motion.duration_s),
    }


def plan_text(motion: Motion | Any) -> str:
    """The plan file's text of a motion (or a PlanResult): one line of JSON.

    Raises
    ------
    InputError
        Not a motion or a plan.
    """
    return json.dumps(plan_document(as_motion(motion)), allow_nan=False, separators=(",", ":")) + "\n"


def save_plan(motion: Motion | Any, path: str | FilePath) -> None:
    """Write a motion (or a PlanResult) as a plan file, atomically.

    Raises
    ------
    InputError
        Not a motion or a plan.
    """
    text = plan_text(motion)

    def write(f: Any) -> None:
        f.write(text)

    atomic_write_text(path, write)


def load_plan(path: str | FilePath, robot: Robot | None = None) -> Motion:
    """Read a plan file and verify its motion again.

    Parameters
    ----------
    path : str or path
    robot : Robot, optional
        The robot the plan must be for (refused when the file's is another).

    Raises
    ------
    InputError
        See the module docstring; the message says what is wrong.
    """
    text = read_text_file(path, "plan file", MAX_PLAN_BYTES)
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as exc:   # JSONDecodeError, an integer of 4300+ digits, deep nesting
        raise InputError(f"plan file {path} is not valid JSON: {exc}") from None
    try:
        return motion_from_document(doc, robot)
    except InputError as exc:
        raise InputError(f"plan file {path}: {exc}") from None


def motion_from_document(doc: Any, robot: Robot | None = None) -> Motion:
    """The motion of a plan document (:func:`plan_document`), verified.

    Raises
    ------
    InputError
        As :func:`load_plan`.
    """
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise InputError(f"not a needleplan plan (expected \"schema\": \"{SCHEMA}\")")
    version = doc.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise InputError("schema_version must be an integer")
    if version > SCHEMA_VERSION:
        raise InputError(f"schema version {version} is newer than this needleplan reads ({SCHEMA_VERSION}); "
                         f"upgrade needleplan")
    if version < 1:
        raise InputError(f"unknown schema version {version}")
    known = {"schema", "schema_version", "needleplan_version", "kind", "robot", "robot_fingerprint", "mode",
             "type2_side", "recover_start", "scaling", "start_offset_s", "verify_rate_hz", "start_theta_rad", "path",
             "reparam", "law", "duration_s"}
    extra = sorted(set(doc) - known)
    if extra:
        raise InputError(f"unknown key {extra[0]!r}")
    tables = _get(doc, "robot", dict)
    try:
        own = Robot.from_dict({k: _decode(v) if k == "limits" else v for k, v in tables.items()})
    except NeedlePlanError as exc:
        raise InputError(f"robot: {exc}") from None
    if own.fingerprint != _get(doc, "robot_fingerprint", str):
        raise InputError("its robot does not match its fingerprint (the file was changed)")
    if robot is not None and robot.fingerprint != own.fingerprint:
        raise InputError(f"it was made for another robot (fingerprint {own.fingerprint}, this robot's "
                         f"{robot.fingerprint})")
    kind = _get(doc, "kind", str)
    if kind not in KINDS:
        raise InputError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    mode = _get(doc, "mode", str)
    from .kinematics import parse_mode
    parse_mode(mode)
    side = doc.get("type2_side")
    if side not in (None, 1, -1, 1.0, -1.0) or isinstance(side, bool):
        raise InputError(f"type2_side must be 1, -1 or null, got {side!r}")
    recover = _get(doc, "recover_start", bool)
    sc = _get(doc, "scaling", dict)
    scaling = Scaling(*(_number(sc, k) for k in ("velocity", "acceleration", "jerk")))
    offset = _number(doc, "start_offset_s")
    rate = _number(doc, "verify_rate_hz")
    if not 1000.0 <= rate <= 100_000.0:
        raise InputError(f"verify_rate_hz must be in [1000, 100000], got {rate:g}")
    theta0 = _array(doc, "start_theta_rad", (3,))
    cp = _array(_get(doc, "path", dict), "control_points", (-1, 3))
    if cp.shape[0] < 4 or cp.shape[0] > 10_000:
        raise InputError("path.control_points must have 4 to 10000 rows")
    if float(np.max(np.abs(cp[:, :2]))) > MAX_COORDINATE_MM or float(np.max(np.abs(cp[:, 2]))) > MAX_ROTATION_RAD:
        raise InputError(f"path.control_points must lie within {MAX_COORDINATE_MM:g} mm and {MAX_ROTATION_RAD:g} rad")
    rp = _get(doc, "reparam", dict)
    ctrl = _array(rp, "ctrl", (-1,))
    if ctrl.size < 4 or ctrl.size > 100_000 or np.any(np.diff(ctrl) < 0):
        raise InputError("reparam.ctrl must be 4 to 100000 non-decreasing values")
    law_d = _get(doc, "law", dict)
    cols = [_array(law_d, k, (-1,)) for k in ("t0_s", "w0", "v0", "a0", "jerk")]
    if len({c.size for c in cols}) != 1 or not 1 <= cols[0].size <= 1_000_000:
        raise InputError("law: t0_s, w0, v0, a0 and jerk must have one length (1 to 1000000)")
    law = TimeLaw(cols[0], cols[1], cols[2], cols[3], cols[4], _number(law_d, "duration_s"), _number(law_d, "w_end"))
    if not law.joins_up(rtol=1e-7, from_rest=kind != "stop") or np.any(np.diff(law.t0_s) < 0):
        raise InputError("its time law's pieces do not join up (the file was changed)")
    try:
        with np.errstate(all="ignore"):
            return _rebuilt(own, kind, mode, side, recover, scaling, offset, rate, theta0, cp, ctrl,
                            _number(rp, "u_end"), law)
    except VerificationError as exc:
        raise InputError(f"its motion fails verification (the file was changed?): {exc}") from None
    except NeedlePlanError as exc:
        raise InputError(f"its motion cannot be rebuilt: {exc}") from None


def _rebuilt(own: Robot, kind: str, mode: str, side: Any, recover: bool, scaling: Scaling, offset: float,
             rate: float, theta0: np.ndarray, cp: np.ndarray, ctrl: np.ndarray, u_end: float,
             law: TimeLaw) -> Motion:
    """The motion of a checked document, verified (raises VerificationError)."""
    traj = Trajectory(own, Path(cp), mode, Reparam(ctrl, u_end), law, theta0)
    moving = traj.sample(np.zeros(1)) if kind == "stop" else None
    report = verify_motion(own, traj, scaling, recover_start=recover, type2_side=None if side is None
                               else float(side), moving_start=moving, rate_hz=rate)
    return Motion(own, traj, scaling, kind, recover, None if side is None else float(side), offset, report, rate)


def _get(d: dict[str, Any], key: str, typ: type) -> Any:
    if key not in d:
        raise InputError(f"missing key {key!r}")
    v = d[key]
    if not isinstance(v, typ) or (typ is not bool and isinstance(v, bool)):
        raise InputError(f"{key} must be a {typ.__name__}, got {type(v).__name__}")
    return v


def _number(d: dict[str, Any], key: str) -> float:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
        raise InputError(f"{key} must be a finite number, got {v!r}")
    return float(v)


def _array(d: dict[str, Any], key: str, shape: tuple[int, ...]) -> np.ndarray:
    if key not in d:
        raise InputError(f"missing key {key!r}")
    try:
        a = np.asarray(d[key], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{key} must be an array of numbers") from None
    if a.ndim != len(shape) or any(s not in (-1, n) for s, n in zip(shape, a.shape, strict=True)):
        raise InputError(f"{key} has shape {a.shape}, expected {tuple('n' if s < 0 else s for s in shape)}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{key} must be finite")
    return a


def _encode(x: Any) -> Any:
    """Robot tables with infinite floats as strings (JSON has no infinity)."""
    if isinstance(x, dict):
        return {k: _encode(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_encode(v) for v in x]
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def _decode(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _decode(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_decode(v) for v in x]
    if x in ("inf", "-inf"):
        return math.inf if x == "inf" else -math.inf
    return x
