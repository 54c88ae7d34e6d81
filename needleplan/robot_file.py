"""The TOML robot file: reading it safely and mapping its tables to a :class:`~.robot.Robot`.

Tables and keys (millimetres and degrees, the unit in every key; docs/conventions.md):

- ``[robot]``: ``name``, ``joint_names`` (three strings);
- ``[geometry]`` (required): ``base_radius_mm`` or ``base_points_mm``, ``platform_radius_mm``
  or ``platform_points_mm``, ``proximal_mm``, ``distal_mm``;
- ``[limits]``: ``max_velocity_deg_s``, ``max_acceleration_deg_s2``, ``max_jerk_deg_s3``,
  ``joint_min_deg`` and ``joint_max_deg`` (continuous angles; ``-inf`` / ``inf`` for none);
- ``[planning]``: ``reach_margin_mm``, ``type2_min``;
- ``[assembly]``: ``working_mode``, ``type2_sign``;
- ``[collision]``: ``link_radius_mm``;
- ``[needle]``: ``tip_mm``, ``axis_deg``, ``length_mm``, ``holder_clearance_mm``,
  ``insertion_speed_mm_s``, ``insertion_acceleration_mm_s2``, ``insertion_jerk_mm_s3``.

Every number must lie in its supported range (the ``*_RANGE_*`` constants of
:mod:`needleplan.robot`); the message names the key and the range.
"""

from __future__ import annotations

import math
import os
import stat
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .errors import InputError, RobotFileError
from .robot import (
    ACCELERATION_RANGE_DEG_S2,
    JERK_RANGE_DEG_S3,
    JOINT_RANGE_DEG,
    LENGTH_RANGE_MM,
    NEEDLE_AXIS_RANGE_DEG,
    VELOCITY_RANGE_DEG_S,
    AssemblyConfig,
    CollisionModel,
    JointLimits,
    Needle,
    PlanningMargins,
    Robot,
    Triple,
    coursework_layout,
)
from .validate import in_range, per_leg

#: Largest robot file read, bytes (a robot file is a few hundred).
MAX_FILE_BYTES = 1 << 20

TABLES: dict[str, set[str]] = {
    "robot": {"name", "joint_names"},
    "geometry": {"base_radius_mm", "platform_radius_mm", "base_points_mm", "platform_points_mm",
                 "proximal_mm", "distal_mm"},
    "limits": {"max_velocity_deg_s", "max_acceleration_deg_s2", "max_jerk_deg_s3", "joint_min_deg", "joint_max_deg"},
    "planning": {"reach_margin_mm", "type2_min"},
    "assembly": {"working_mode", "type2_sign"},
    "collision": {"link_radius_mm"},
    "needle": {"tip_mm", "axis_deg", "length_mm", "holder_clearance_mm", "insertion_speed_mm_s",
               "insertion_acceleration_mm_s2", "insertion_jerk_mm_s3"},
}


def read_text_file(path: str | Path, what: str, max_bytes: int = MAX_FILE_BYTES, encoding: str = "utf-8") -> str:
    """The text of a regular file of at most ``max_bytes`` (``encoding``: ``"utf-8"``, or
    ``"utf-8-sig"`` to drop a byte-order mark). Every file the library and the CLI read goes
    through here.

    Devices, FIFOs and directories are refused without opening them (``/dev/zero`` never
    ends, a FIFO blocks); the size is checked before reading and while reading (a file that
    grows meanwhile).

    Raises
    ------
    InputError
        Missing, not a regular file, too large, unreadable or not UTF-8.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{what} not found: {p}") from None
    except OSError as exc:
        raise InputError(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what} {p} is not a regular file")
    if st.st_size > max_bytes:
        raise InputError(f"{what} {p} is too large ({st.st_size} bytes; at most {max_bytes})")
    try:
        with open(p, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise InputError(f"{what} {p} is too large (more than {max_bytes} bytes)")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise InputError(f"{what} {p} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def read_robot_file(path: str | Path) -> Robot:
    """Read a robot file.

    Raises
    ------
    InputError
        The file is missing, not a regular file, too large, unreadable or not TOML.
    RobotFileError
        A key is unknown, missing or has a bad value; the message names it.
    """
    return robot_from_tables(read_toml_file(path, "robot file"))


def read_toml_file(path: str | Path, what: str) -> dict[str, Any]:
    """The tables of a TOML file read by :func:`read_text_file` (InputError: unreadable, not
    TOML, nested too deeply)."""
    text = read_text_file(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{what} {path} is not valid TOML: {exc}") from None
    except ValueError as exc:                   # an integer of more than 4300 digits
        raise InputError(f"{what} {path}: {exc}") from None
    except RecursionError:
        raise InputError(f"{what} {path} nests too deeply") from None


def robot_from_tables(data: Mapping[str, Any]) -> Robot:
    """Build a robot from the parsed robot-file tables (mm and degrees).

    Raises
    ------
    RobotFileError
        A table or key is unknown, missing or has a bad value; the message names it.
    """
    if not isinstance(data, Mapping):
        raise RobotFileError("robot file", "expected tables")
    _known("", data, set(TABLES))
    if "geometry" not in data:
        raise RobotFileError("geometry", "missing required table [geometry]")
    t = {name: _table(name, data.get(name, {})) for name in TABLES}
    for name, keys in TABLES.items():
        _known(name, t[name], keys)
    g = t["geometry"]
    for key in ("proximal_mm", "distal_mm"):
        if key not in g:
            raise RobotFileError(f"geometry.{key}", "missing required key")
    rb = t["robot"]
    names = rb.get("joint_names", Robot.__dataclass_fields__["joint_names"].default)
    if not isinstance(names, list | tuple):
        raise RobotFileError("robot.joint_names", f"expected a list of 3 names, got {type(names).__name__}")
    return Robot(
        base_points_mm=_layout(g, "base"),
        platform_points_mm=_layout(g, "platform"),
        proximal_mm=per_leg("geometry.proximal_mm", g["proximal_mm"], _length),
        distal_mm=per_leg("geometry.distal_mm", g["distal_mm"], _length),
        limits=_limits(t["limits"]),
        planning=PlanningMargins(**{k: t["planning"][k] for k in t["planning"]}),
        needle=_needle(t["needle"]),
        assembly=AssemblyConfig(**{k: t["assembly"][k] for k in t["assembly"]}),
        collision=CollisionModel(**{k: t["collision"][k] for k in t["collision"]}),
        name=rb.get("name", ""),
        joint_names=tuple(names),
    )


def robot_tables(robot: Robot) -> dict[str, Any]:
    """The robot-file tables (mm and degrees) that :func:`robot_from_tables` reads back."""
    lim_ = robot.limits
    lim: dict[str, Any] = {
        "max_velocity_deg_s": [math.degrees(v) for v in lim_.max_velocity_rad_s],
        "max_acceleration_deg_s2": [math.degrees(v) for v in lim_.max_acceleration_rad_s2],
        "max_jerk_deg_s3": [math.degrees(v) for v in lim_.max_jerk_rad_s3],
    }
    if lim_.position_min_rad is not None and lim_.position_max_rad is not None:
        lim["joint_min_deg"] = [math.degrees(v) for v in lim_.position_min_rad]
        lim["joint_max_deg"] = [math.degrees(v) for v in lim_.position_max_rad]
    nd = robot.needle
    needle: dict[str, Any] = {
        "tip_mm": list(nd.tip_mm),
        "axis_deg": math.degrees(nd.axis_rad),
        "holder_clearance_mm": nd.holder_clearance_mm,
        "insertion_speed_mm_s": nd.insertion_speed_mm_s,
        "insertion_acceleration_mm_s2": nd.insertion_acceleration_mm_s2,
        "insertion_jerk_mm_s3": nd.insertion_jerk_mm_s3,
    }
    if nd.length_mm is not None:
        needle["length_mm"] = nd.length_mm
    return {
        "robot": {"name": robot.name, "joint_names": list(robot.joint_names)},
        "geometry": {
            "base_points_mm": [list(p) for p in robot.base_points_mm],
            "platform_points_mm": [list(p) for p in robot.platform_points_mm],
            "proximal_mm": list(robot.proximal_mm),
            "distal_mm": list(robot.distal_mm),
        },
        "limits": lim,
        "planning": {"reach_margin_mm": robot.planning.reach_margin_mm, "type2_min": robot.planning.type2_min},
        "assembly": {"working_mode": robot.assembly.working_mode, "type2_sign": robot.assembly.type2_sign},
        "collision": {"link_radius_mm": robot.collision.link_radius_mm},
        "needle": needle,
    }


def _length(key: str, value: Any) -> float:
    return in_range(key, value, *LENGTH_RANGE_MM)


def _limits(lim: Mapping[str, Any]) -> JointLimits:
    d = JointLimits()

    def rad3(key: str, default: Triple, rng: tuple[float, float]) -> Triple:
        if key not in lim:
            return default
        deg = per_leg(f"limits.{key}", lim[key], lambda k, x: in_range(k, x, *rng))
        return (math.radians(deg[0]), math.radians(deg[1]), math.radians(deg[2]))

    def bound3(key: str, allow: float) -> Triple | None:
        if key not in lim:
            return None
        deg = per_leg(f"limits.{key}", lim[key], lambda k, x: in_range(k, x, *JOINT_RANGE_DEG, allow=(allow,)))
        return (math.radians(deg[0]), math.radians(deg[1]), math.radians(deg[2]))

    return JointLimits(
        max_velocity_rad_s=rad3("max_velocity_deg_s", d.max_velocity_rad_s, VELOCITY_RANGE_DEG_S),
        max_acceleration_rad_s2=rad3("max_acceleration_deg_s2", d.max_acceleration_rad_s2, ACCELERATION_RANGE_DEG_S2),
        max_jerk_rad_s3=rad3("max_jerk_deg_s3", d.max_jerk_rad_s3, JERK_RANGE_DEG_S3),
        position_min_rad=bound3("joint_min_deg", -math.inf),
        position_max_rad=bound3("joint_max_deg", math.inf),
    )


def _needle(nd: Mapping[str, Any]) -> Needle:
    kw = {k: nd[k] for k in nd if k != "axis_deg"}
    if "axis_deg" in nd:
        kw["axis_rad"] = math.radians(in_range("needle.axis_deg", nd["axis_deg"], *NEEDLE_AXIS_RANGE_DEG))
    return Needle(**kw)


def _table(key: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise RobotFileError(key, f"expected a table, got {type(value).__name__}")
    return value


def _known(prefix: str, table: Mapping[str, Any], allowed: set[str]) -> None:
    for k in table:
        if k not in allowed:
            name = f"{prefix}.{k}" if prefix else k
            raise RobotFileError(name, f"unknown key (allowed: {', '.join(sorted(allowed))})")


def _layout(g: Mapping[str, Any], which: str) -> Any:
    rkey, pkey = f"{which}_radius_mm", f"{which}_points_mm"
    if rkey in g and pkey in g:
        raise RobotFileError(f"geometry.{pkey}", f"give either {rkey} or {pkey}, not both")
    if rkey in g:
        return coursework_layout(in_range(f"geometry.{rkey}", g[rkey], *LENGTH_RANGE_MM))
    if pkey in g:
        return g[pkey]
    raise RobotFileError(f"geometry.{rkey}", f"missing required key ({rkey} or {pkey})")
