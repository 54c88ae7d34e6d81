"""Robot description: geometry, joint limits, planning margins, assembly, collision shape and
needle.

Everything here is validated on construction and frozen, so a :class:`Robot` can be shared
between threads and used as a cache key. Lengths are millimetres, angles radians; the TOML
robot file (:mod:`needleplan.robot_file`, docs/conventions.md) uses millimetres and degrees
with the unit in every key.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError, RobotFileError
from .validate import in_range, per_leg, points3

Point = tuple[float, float]
Triple = tuple[float, float, float]

#: Coursework robot (report, section 2.1).
COURSEWORK_BASE_RADIUS_MM = 290.0
COURSEWORK_PLATFORM_RADIUS_MM = 130.0
COURSEWORK_PROXIMAL_MM = 170.0
COURSEWORK_DISTAL_MM = 130.0

#: Supported ranges (inclusive) of the robot's numbers, in the robot file's units. Outside
#: them the planner's arithmetic (or its memory) is not trusted, so they are refused.
LENGTH_RANGE_MM = (0.1, 1e4)
COORDINATE_RANGE_MM = (-1e4, 1e4)
VELOCITY_RANGE_DEG_S = (1e-2, 1e5)
ACCELERATION_RANGE_DEG_S2 = (1e-2, 1e6)
JERK_RANGE_DEG_S3 = (1e-1, 1e7)
JOINT_RANGE_DEG = (-1e5, 1e5)
NEEDLE_AXIS_RANGE_DEG = (-720.0, 720.0)
REACH_MARGIN_RANGE_MM = (0.0, 1e3)
TYPE2_MIN_RANGE = (1e-3, 5.0)
INSERTION_SPEED_RANGE_MM_S = (1e-3, 1e4)
INSERTION_ACCELERATION_RANGE_MM_S2 = (1e-3, 1e5)
INSERTION_JERK_RANGE_MM_S3 = (1e-2, 1e7)
CLEARANCE_RANGE_MM = (0.0, 1e3)
DEFAULT_JOINT_NAMES = ("theta1", "theta2", "theta3")
#: A range within this of [-pi, pi] (rad) is the full circle: no range (1e-9 deg).
_CIRCLE_TOL = math.radians(1e-9)


def coursework_layout(radius_mm: float) -> tuple[Point, Point, Point]:
    """Attachment points of the coursework layout: ``radius * (sin(120 i deg), cos(120 i deg))``.

    Parameters
    ----------
    radius_mm : float
        Circle radius in mm.

    Returns
    -------
    tuple of three (x_mm, y_mm) points, leg order 1, 2, 3.
    """
    pts = []
    for i in (1, 2, 3):
        a = math.radians(120.0 * i)
        pts.append((radius_mm * math.sin(a), radius_mm * math.cos(a)))
    return (pts[0], pts[1], pts[2])


def _check_triangle(key: str, pts: tuple[Point, Point, Point]) -> None:
    """Refuse coincident or collinear attachment points (the robot would be degenerate)."""
    p = np.asarray(pts, dtype=float)
    size = max(float(np.max(np.linalg.norm(p - p.mean(axis=0), axis=1))), 1e-300)
    for i in range(3):
        for j in range(i + 1, 3):
            if np.linalg.norm(p[i] - p[j]) <= 1e-6 * size:
                raise RobotFileError(key, f"points {i + 1} and {j + 1} coincide: {pts[i]} and {pts[j]}")
    u, v = p[1] - p[0], p[2] - p[0]
    if abs(u[0] * v[1] - u[1] * v[0]) <= 1e-6 * size * size:
        raise RobotFileError(key, f"points are collinear: {list(pts)}")


def _rad_range(key: str, values: Any, lo_deg: float, hi_deg: float) -> Triple:
    """Per-joint limits given in radians, checked against a range given in degrees."""
    lo, hi = math.radians(lo_deg), math.radians(hi_deg)
    v = per_leg(key, values, lambda k, x: in_range(k, x, lo, hi, unit_scale=180.0 / math.pi))
    return v


@dataclass(frozen=True)
class JointLimits:
    """Limits of the three active joints (per joint, radians and seconds).

    Attributes
    ----------
    max_velocity_rad_s, max_acceleration_rad_s2, max_jerk_rad_s3 : tuple of 3 floats
        Symmetric bounds on |theta_dot|, |theta_ddot|, |theta_dddot|.
    position_min_rad, position_max_rad : tuple of 3 floats or None
        Optional range of each joint's continuous angle (turns included, so a range may
        cross +-pi or span more than a turn); ``-inf`` / ``inf`` leave that side of that
        joint unlimited. Exactly [-pi, pi] (the full circle, as older robot files wrote a
        joint without a range) also means no range. None: no joint has a range.
    """

    max_velocity_rad_s: Triple = (math.radians(30.0),) * 3
    max_acceleration_rad_s2: Triple = (math.radians(120.0),) * 3
    max_jerk_rad_s3: Triple = (math.radians(1200.0),) * 3
    position_min_rad: Triple | None = None
    position_max_rad: Triple | None = None

    def __post_init__(self) -> None:
        for name, (lo, hi) in (("max_velocity_rad_s", VELOCITY_RANGE_DEG_S),
                               ("max_acceleration_rad_s2", ACCELERATION_RANGE_DEG_S2),
                               ("max_jerk_rad_s3", JERK_RANGE_DEG_S3)):
            object.__setattr__(self, name, _rad_range(f"limits.{name}", getattr(self, name), lo, hi))
        lo3, hi3 = self.position_min_rad, self.position_max_rad
        if (lo3 is None) != (hi3 is None):
            raise RobotFileError("limits.joint_min_deg", "joint_min_deg and joint_max_deg go together")
        if lo3 is None or hi3 is None:
            return
        a, b = math.radians(JOINT_RANGE_DEG[0]), math.radians(JOINT_RANGE_DEG[1])
        mins = per_leg("limits.joint_min_deg", lo3,
                       lambda k, x: in_range(k, x, a, b, unit_scale=180.0 / math.pi, allow=(-math.inf,)))
        maxs = per_leg("limits.joint_max_deg", hi3,
                       lambda k, x: in_range(k, x, a, b, unit_scale=180.0 / math.pi, allow=(math.inf,)))
        for i in range(3):
            if not mins[i] < maxs[i]:
                raise RobotFileError(f"limits.joint_min_deg[{i}]",
                                     f"need min < max, got [{math.degrees(mins[i]):g}, {math.degrees(maxs[i]):g}] deg")
        # the full circle is no range: stored as such, so equal robots compare (and hash) equal
        circle = [abs(lo + math.pi) <= _CIRCLE_TOL and abs(hi - math.pi) <= _CIRCLE_TOL
                  for lo, hi in zip(mins, maxs, strict=True)]
        mins = tuple(-math.inf if c else v for c, v in zip(circle, mins, strict=True))  # type: ignore[assignment]
        maxs = tuple(math.inf if c else v for c, v in zip(circle, maxs, strict=True))  # type: ignore[assignment]
        free = all(math.isinf(v) for v in (*mins, *maxs))
        object.__setattr__(self, "position_min_rad", None if free else mins)
        object.__setattr__(self, "position_max_rad", None if free else maxs)

    @property
    def has_position_limits(self) -> bool:
        """True when some joint has a finite bound on its continuous angle."""
        return any(self.position_limited(i) for i in range(3))

    def position_limited(self, joint: int) -> bool:
        """True when joint ``joint`` (0-based) has a range (a finite bound, not the full
        circle [-pi, pi])."""
        lo, hi = self.position_bounds()
        return bool(math.isfinite(lo[joint]) or math.isfinite(hi[joint]))

    def position_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) of the continuous joint angles, shape (3,) each, rad; +-inf where a
        joint has no range."""
        if self.position_min_rad is None or self.position_max_rad is None:
            return np.full(3, -np.inf), np.full(3, np.inf)
        return np.array(self.position_min_rad, dtype=float), np.array(self.position_max_rad, dtype=float)


@dataclass(frozen=True)
class PlanningMargins:
    """Safety margins every planned motion keeps.

    Attributes
    ----------
    reach_margin_mm : float
        Smallest allowed reach margin of every leg, mm (docs/conventions.md: 5).
    type2_min : float
        Smallest allowed |type-2 index| (scale-free; docs/conventions.md: 0.2).
    """

    reach_margin_mm: float = 5.0
    type2_min: float = 0.2

    def __post_init__(self) -> None:
        object.__setattr__(self, "reach_margin_mm",
                           in_range("planning.reach_margin_mm", self.reach_margin_mm, *REACH_MARGIN_RANGE_MM))
        lo, hi = TYPE2_MIN_RANGE
        object.__setattr__(self, "type2_min", in_range("planning.type2_min", self.type2_min, lo, hi))


@dataclass(frozen=True)
class AssemblyConfig:
    """How the robot is assembled: the branch it cannot leave without being taken apart.

    Attributes
    ----------
    working_mode : str
        Elbow branch of every leg, e.g. ``"+++"`` (docs/conventions.md, working modes); what
        ``plan`` and ``insert`` use unless told otherwise.
    type2_sign : float
        +1 or -1: the side of the type-2 singularity the platform is on.
    """

    working_mode: str = "+++"
    type2_sign: float = 1.0

    def __post_init__(self) -> None:
        m = self.working_mode
        if not isinstance(m, str) or len(m) != 3 or set(m) - {"+", "-"}:
            raise RobotFileError("assembly.working_mode", f"expected three signs such as \"+-+\", got {m!r}")
        s = self.type2_sign
        if isinstance(s, bool) or not isinstance(s, int | float) or s not in (1, -1):   # no float(): 400 digits
            raise RobotFileError("assembly.type2_sign", f"expected +1 or -1, got {s!r}")
        object.__setattr__(self, "type2_sign", float(s))


@dataclass(frozen=True)
class CollisionModel:
    """The robot's shape for collision checks.

    Attributes
    ----------
    link_radius_mm : float
        Proximal and distal links are capsules of this radius around their axes, mm.
    """

    link_radius_mm: float = 10.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "link_radius_mm",
                           in_range("collision.link_radius_mm", self.link_radius_mm, *CLEARANCE_RANGE_MM))


@dataclass(frozen=True)
class Needle:
    """The needle fixed to the platform.

    Attributes
    ----------
    tip_mm : (x, y)
        Needle tip in the platform frame, mm.
    axis_rad : float
        Direction the needle points in the platform frame, radians (default pi/2).
    length_mm : float or None
        Shaft length from the tip back along the axis to the holder, mm. None: the holder
        sits where the axis passes closest to the platform centre (length
        ``max(0, tip . axis)``).
    holder_clearance_mm : float
        How far the holder stays outside a body, mm.
    insertion_speed_mm_s, insertion_acceleration_mm_s2, insertion_jerk_mm_s3 : float
        Limits of the tip's motion along the insertion line.
    """

    tip_mm: Point = (0.0, 0.0)
    axis_rad: float = math.pi / 2
    insertion_speed_mm_s: float = 5.0
    insertion_acceleration_mm_s2: float = 20.0
    insertion_jerk_mm_s3: float = 200.0
    length_mm: float | None = None
    holder_clearance_mm: float = 10.0

    def __post_init__(self) -> None:
        tip = points3("needle.tip_mm", [self.tip_mm], COORDINATE_RANGE_MM, count=1)[0]
        object.__setattr__(self, "tip_mm", tip)
        lo, hi = (math.radians(a) for a in NEEDLE_AXIS_RANGE_DEG)
        object.__setattr__(self, "axis_rad", in_range("needle.axis_deg", self.axis_rad, lo, hi,
                                                      unit_scale=180.0 / math.pi))
        for name, (lo, hi) in (("insertion_speed_mm_s", INSERTION_SPEED_RANGE_MM_S),
                               ("insertion_acceleration_mm_s2", INSERTION_ACCELERATION_RANGE_MM_S2),
                               ("insertion_jerk_mm_s3", INSERTION_JERK_RANGE_MM_S3)):
            object.__setattr__(self, name, in_range(f"needle.{name}", getattr(self, name), lo, hi))
        if self.length_mm is not None:
            object.__setattr__(self, "length_mm", in_range("needle.length_mm", self.length_mm, 0.0, LENGTH_RANGE_MM[1]))
        object.__setattr__(self, "holder_clearance_mm",
                           in_range("needle.holder_clearance_mm", self.holder_clearance_mm, *CLEARANCE_RANGE_MM))

    @property
    def axis_xy(self) -> np.ndarray:
        """Unit vector of the needle axis in the platform frame, shape (2,)."""
        return np.array([math.cos(self.axis_rad), math.sin(self.axis_rad)])

    @property
    def shaft_length_mm(self) -> float:
        """Tip to holder along the axis, mm (``length_mm``, or its default)."""
        if self.length_mm is not None:
            return self.length_mm
        return max(0.0, float(np.asarray(self.tip_mm) @ self.axis_xy))

    @property
    def holder_mm(self) -> Point:
        """The holder (back end of the shaft) in the platform frame, mm."""
        h = np.asarray(self.tip_mm) - self.shaft_length_mm * self.axis_xy
        return (float(h[0]), float(h[1]))


@dataclass(frozen=True)
class Robot:
    """A planar 3-RRR parallel robot.

    Attributes
    ----------
    base_points_mm : three (x, y)
        Active joint positions B_i in the base frame, mm.
    platform_points_mm : three (x, y)
        Platform joint positions b_i in the platform frame, mm.
    proximal_mm, distal_mm : three floats
        Link lengths l1 (B_i to elbow M_i) and l2 (M_i to P_i) per leg, mm.
    limits : JointLimits
    planning : PlanningMargins
    needle : Needle
    assembly : AssemblyConfig
        The working mode and type-2 side it is assembled in.
    collision : CollisionModel
    name : str
        Free text (robot file ``[robot] name``).
    joint_names : three str
        Names of the active joints in trajectory messages.
    """

    base_points_mm: tuple[Point, Point, Point]
    platform_points_mm: tuple[Point, Point, Point]
    proximal_mm: Triple
    distal_mm: Triple
    limits: JointLimits = field(default_factory=JointLimits)
    planning: PlanningMargins = field(default_factory=PlanningMargins)
    needle: Needle = field(default_factory=Needle)
    assembly: AssemblyConfig = field(default_factory=AssemblyConfig)
    collision: CollisionModel = field(default_factory=CollisionModel)
    name: str = ""
    joint_names: tuple[str, str, str] = DEFAULT_JOINT_NAMES

    def __post_init__(self) -> None:
        for key in ("base_points_mm", "platform_points_mm"):
            pts = points3(f"geometry.{key}", getattr(self, key), COORDINATE_RANGE_MM)
            _check_triangle(f"geometry.{key}", pts)
            object.__setattr__(self, key, pts)
        for key in ("proximal_mm", "distal_mm"):
            object.__setattr__(self, key, per_leg(f"geometry.{key}", getattr(self, key),
                                                  lambda k, x: in_range(k, x, *LENGTH_RANGE_MM)))
        for key, typ in (("limits", JointLimits), ("planning", PlanningMargins), ("needle", Needle),
                         ("assembly", AssemblyConfig), ("collision", CollisionModel)):
            if not isinstance(getattr(self, key), typ):
                raise InputError(f"Robot.{key} must be a {typ.__name__}")
        if not isinstance(self.name, str) or len(self.name) > 200:
            raise RobotFileError("robot.name", "expected a string of at most 200 characters")
        names = self.joint_names
        if (isinstance(names, str) or not isinstance(names, tuple | list) or len(names) != 3
                or not all(isinstance(n, str) and 0 < len(n) <= 100 and n.isprintable() for n in names)
                or len(set(names)) != 3):
            raise RobotFileError("robot.joint_names", f"expected 3 distinct non-empty names, got {names!r}")
        object.__setattr__(self, "joint_names", tuple(names))

    # -- numpy views (computed once per instance) ------------------------------------------
    @cached_property
    def base_xy(self) -> np.ndarray:
        """Base points B_i, shape (3, 2), mm."""
        return _readonly(np.array(self.base_points_mm, dtype=float))

    @cached_property
    def platform_xy(self) -> np.ndarray:
        """Platform points b_i in the platform frame, shape (3, 2), mm."""
        return _readonly(np.array(self.platform_points_mm, dtype=float))

    @cached_property
    def l1(self) -> np.ndarray:
        """Proximal lengths, shape (3,), mm."""
        return _readonly(np.array(self.proximal_mm, dtype=float))

    @cached_property
    def l2(self) -> np.ndarray:
        """Distal lengths, shape (3,), mm."""
        return _readonly(np.array(self.distal_mm, dtype=float))

    @cached_property
    def platform_rho_mm(self) -> float:
        """Mean distance of the platform points from CP, mm (the type-2 index's length scale)."""
        return float(np.mean(np.linalg.norm(self.platform_xy, axis=1)))

    @cached_property
    def fingerprint(self) -> str:
        """A short hash of everything that shapes a plan (the robot-file tables but the name
        and the joint names): plan files made for one robot are refused by another."""
        tables = self.to_dict()
        tables.pop("robot", None)
        text = json.dumps(tables, sort_keys=True, allow_nan=True, separators=(",", ":"))
        import hashlib  # here: its import is a noticeable part of the CLI's start

        return hashlib.sha256(text.encode()).hexdigest()[:16]

    # -- constructors ---------------------------------------------------------------------
    @classmethod
    def default(cls) -> Robot:
        """The coursework robot: base radius 290 mm, platform radius 130 mm, l1 = 170, l2 = 130 mm."""
        return cls(
            base_points_mm=coursework_layout(COURSEWORK_BASE_RADIUS_MM),
            platform_points_mm=coursework_layout(COURSEWORK_PLATFORM_RADIUS_MM),
            proximal_mm=(COURSEWORK_PROXIMAL_MM,) * 3,
            distal_mm=(COURSEWORK_DISTAL_MM,) * 3,
        )

    @classmethod
    def from_toml(cls, path: str | Path) -> Robot:
        """Read a robot file (docs/conventions.md, "Robot file"); see
        :func:`needleplan.robot_file.read_robot_file`."""
        from .robot_file import read_robot_file
        return read_robot_file(path)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Robot:
        """Build a robot from the parsed robot-file tables (mm and degrees); see
        :func:`needleplan.robot_file.robot_from_tables`."""
        from .robot_file import robot_from_tables
        return robot_from_tables(data)

    def to_dict(self) -> dict[str, Any]:
        """The robot-file tables (mm and degrees) that :meth:`from_dict` reads back."""
        from .robot_file import robot_tables
        return robot_tables(self)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a
