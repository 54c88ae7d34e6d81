"""Robot description: geometry, joint limits, planning margins and needle, with TOML loading.

Everything here is validated on construction and frozen, so a :class:`Robot` can be shared
between threads and used as a cache key. Lengths are millimetres, angles radians; the TOML
robot file (see docs/conventions.md) uses millimetres and degrees with the unit in every key.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError, RobotFileError

Point = tuple[float, float]
Triple = tuple[float, float, float]

#: Seed robot (coursework report, section 2.1).
COURSEWORK_BASE_RADIUS_MM = 290.0
COURSEWORK_PLATFORM_RADIUS_MM = 130.0
COURSEWORK_PROXIMAL_MM = 170.0
COURSEWORK_DISTAL_MM = 130.0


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


def _finite(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise RobotFileError(key, f"expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise RobotFileError(key, f"expected a finite number, got {value!r}")
    return v


def _positive(key: str, value: Any) -> float:
    v = _finite(key, value)
    if v <= 0.0:
        raise RobotFileError(key, f"must be > 0, got {value!r}")
    return v


def _per_leg(key: str, value: Any, check: Any = _positive) -> Triple:
    """One number for all legs, or a list of three."""
    if isinstance(value, Sequence) and not isinstance(value, str):
        if len(value) != 3:
            raise RobotFileError(key, f"expected one number or a list of 3, got {len(value)} values")
        a, b, c = (check(f"{key}[{i}]", v) for i, v in enumerate(value))
        return (a, b, c)
    v = check(key, value)
    return (v, v, v)


def _points(key: str, value: Any) -> tuple[Point, Point, Point]:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 3:
        raise RobotFileError(key, f"expected 3 points [[x, y], [x, y], [x, y]], got {value!r}")
    pts = []
    for i, p in enumerate(value):
        if not isinstance(p, Sequence) or isinstance(p, str) or len(p) != 2:
            raise RobotFileError(f"{key}[{i}]", f"expected a point [x, y], got {p!r}")
        pts.append((_finite(f"{key}[{i}][0]", p[0]), _finite(f"{key}[{i}][1]", p[1])))
    _check_triangle(key, pts)
    return (pts[0], pts[1], pts[2])


def _check_triangle(key: str, pts: Sequence[Point]) -> None:
    """Refuse coincident or collinear attachment points (the robot would be degenerate)."""
    p = np.asarray(pts, dtype=float)
    size = max(float(np.max(np.linalg.norm(p - p.mean(axis=0), axis=1))), 1e-300)
    for i in range(3):
        for j in range(i + 1, 3):
            if np.linalg.norm(p[i] - p[j]) <= 1e-9 * size or np.linalg.norm(p[i] - p[j]) == 0.0:
                raise RobotFileError(key, f"points {i + 1} and {j + 1} coincide: {pts[i]} and {pts[j]}")
    u, v = p[1] - p[0], p[2] - p[0]
    area2 = abs(u[0] * v[1] - u[1] * v[0])
    if area2 <= 1e-6 * size * size:
        raise RobotFileError(key, f"points are collinear: {list(pts)}")


@dataclass(frozen=True)
class JointLimits:
    """Limits of the three active joints (per joint, radians and seconds).

    Attributes
    ----------
    max_velocity_rad_s, max_acceleration_rad_s2, max_jerk_rad_s3 : tuple of 3 floats
        Symmetric bounds on |theta_dot|, |theta_ddot|, |theta_dddot|.
    position_min_rad, position_max_rad : tuple of 3 floats or None
        Optional position range of each joint within (-pi, pi].
    """

    max_velocity_rad_s: Triple = (math.radians(30.0),) * 3
    max_acceleration_rad_s2: Triple = (math.radians(120.0),) * 3
    max_jerk_rad_s3: Triple = (math.radians(1200.0),) * 3
    position_min_rad: Triple | None = None
    position_max_rad: Triple | None = None

    def __post_init__(self) -> None:
        for name in ("max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3"):
            object.__setattr__(self, name, _per_leg(f"limits.{name}", getattr(self, name)))
        lo, hi = self.position_min_rad, self.position_max_rad
        if (lo is None) != (hi is None):
            raise RobotFileError("limits.joint_min_deg", "joint_min_deg and joint_max_deg go together")
        if lo is not None and hi is not None:
            lo3 = _per_leg("limits.joint_min_deg", lo, _finite)
            hi3 = _per_leg("limits.joint_max_deg", hi, _finite)
            for i in range(3):
                if not (-math.pi - 1e-12 <= lo3[i] < hi3[i] <= math.pi + 1e-12):
                    raise RobotFileError(
                        f"limits.joint_min_deg[{i}]",
                        f"need -180 <= min < max <= 180 deg, got [{math.degrees(lo3[i]):g}, "
                        f"{math.degrees(hi3[i]):g}]",
                    )
            object.__setattr__(self, "position_min_rad", lo3)
            object.__setattr__(self, "position_max_rad", hi3)

    @property
    def has_position_limits(self) -> bool:
        """True when a position range is set (and narrower than the full circle)."""
        if self.position_min_rad is None or self.position_max_rad is None:
            return False
        return any(h - lo < 2 * math.pi - 1e-9 for lo, h in zip(self.position_min_rad, self.position_max_rad, strict=True))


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
        m = _finite("planning.reach_margin_mm", self.reach_margin_mm)
        if m < 0:
            raise RobotFileError("planning.reach_margin_mm", f"must be >= 0, got {m:g}")
        t = _finite("planning.type2_min", self.type2_min)
        if not 0 < t < 10:
            raise RobotFileError("planning.type2_min", f"must be in (0, 10), got {t:g}")
        object.__setattr__(self, "reach_margin_mm", m)
        object.__setattr__(self, "type2_min", t)


@dataclass(frozen=True)
class Needle:
    """The needle fixed to the platform.

    Attributes
    ----------
    tip_mm : (x, y)
        Needle tip in the platform frame, mm.
    axis_rad : float
        Direction the needle points in the platform frame, radians (default pi/2).
    insertion_speed_mm_s, insertion_acceleration_mm_s2, insertion_jerk_mm_s3 : float
        Limits of the tip's motion along the insertion line.
    """

    tip_mm: Point = (0.0, 0.0)
    axis_rad: float = math.pi / 2
    insertion_speed_mm_s: float = 5.0
    insertion_acceleration_mm_s2: float = 20.0
    insertion_jerk_mm_s3: float = 200.0

    def __post_init__(self) -> None:
        tip = self.tip_mm
        if not isinstance(tip, Sequence) or isinstance(tip, str) or len(tip) != 2:
            raise RobotFileError("needle.tip_mm", f"expected [x, y], got {tip!r}")
        object.__setattr__(self, "tip_mm", (_finite("needle.tip_mm[0]", tip[0]), _finite("needle.tip_mm[1]", tip[1])))
        object.__setattr__(self, "axis_rad", _finite("needle.axis_deg", self.axis_rad))
        for name in ("insertion_speed_mm_s", "insertion_acceleration_mm_s2", "insertion_jerk_mm_s3"):
            object.__setattr__(self, name, _positive(f"needle.{name}", getattr(self, name)))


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
    """

    base_points_mm: tuple[Point, Point, Point]
    platform_points_mm: tuple[Point, Point, Point]
    proximal_mm: Triple
    distal_mm: Triple
    limits: JointLimits = field(default_factory=JointLimits)
    planning: PlanningMargins = field(default_factory=PlanningMargins)
    needle: Needle = field(default_factory=Needle)

    def __post_init__(self) -> None:
        object.__setattr__(self, "base_points_mm", _points("geometry.base_points_mm", self.base_points_mm))
        object.__setattr__(
            self, "platform_points_mm", _points("geometry.platform_points_mm", self.platform_points_mm)
        )
        object.__setattr__(self, "proximal_mm", _per_leg("geometry.proximal_mm", self.proximal_mm))
        object.__setattr__(self, "distal_mm", _per_leg("geometry.distal_mm", self.distal_mm))
        for name, typ in (("limits", JointLimits), ("planning", PlanningMargins), ("needle", Needle)):
            if not isinstance(getattr(self, name), typ):
                raise InputError(f"Robot.{name} must be a {typ.__name__}")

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
        """Read a robot file (docs/conventions.md, "Robot file").

        Raises
        ------
        InputError
            The file is missing or unreadable.
        RobotFileError
            A key is unknown, missing or has a bad value; the message names it.
        """
        p = Path(path)
        try:
            text = p.read_bytes().decode("utf-8")
        except FileNotFoundError:
            raise InputError(f"robot file not found: {p}") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"cannot read robot file {p}: {exc}") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"robot file {p} is not valid TOML: {exc}") from None
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Robot:
        """Build a robot from the parsed robot-file tables (mm and degrees)."""
        _known("", data, {"geometry", "limits", "planning", "needle"})
        if "geometry" not in data:
            raise RobotFileError("geometry", "missing required table [geometry]")
        g = _table("geometry", data["geometry"])
        _known("geometry", g, {"base_radius_mm", "platform_radius_mm", "base_points_mm",
                               "platform_points_mm", "proximal_mm", "distal_mm"})
        base = _layout(g, "base")
        platform = _layout(g, "platform")
        for key in ("proximal_mm", "distal_mm"):
            if key not in g:
                raise RobotFileError(f"geometry.{key}", "missing required key")
        lim = _table("limits", data.get("limits", {}))
        _known("limits", lim, {"max_velocity_deg_s", "max_acceleration_deg_s2", "max_jerk_deg_s3",
                               "joint_min_deg", "joint_max_deg"})
        d = JointLimits()

        def rad3(key: str, default: Triple) -> Triple:
            if key not in lim:
                return default
            return tuple(math.radians(v) for v in _per_leg(f"limits.{key}", lim[key]))  # type: ignore[return-value]

        def deg3(key: str) -> Triple | None:
            if key not in lim:
                return None
            return tuple(math.radians(v) for v in _per_leg(f"limits.{key}", lim[key], _finite))  # type: ignore[return-value]

        limits = JointLimits(
            max_velocity_rad_s=rad3("max_velocity_deg_s", d.max_velocity_rad_s),
            max_acceleration_rad_s2=rad3("max_acceleration_deg_s2", d.max_acceleration_rad_s2),
            max_jerk_rad_s3=rad3("max_jerk_deg_s3", d.max_jerk_rad_s3),
            position_min_rad=deg3("joint_min_deg"),
            position_max_rad=deg3("joint_max_deg"),
        )
        pl = _table("planning", data.get("planning", {}))
        _known("planning", pl, {"reach_margin_mm", "type2_min"})
        planning = PlanningMargins(
            reach_margin_mm=pl.get("reach_margin_mm", PlanningMargins.reach_margin_mm),
            type2_min=pl.get("type2_min", PlanningMargins.type2_min),
        )
        nd = _table("needle", data.get("needle", {}))
        _known("needle", nd, {"tip_mm", "axis_deg", "insertion_speed_mm_s",
                              "insertion_acceleration_mm_s2", "insertion_jerk_mm_s3"})
        n0 = Needle()
        needle = Needle(
            tip_mm=nd.get("tip_mm", n0.tip_mm),
            axis_rad=math.radians(_finite("needle.axis_deg", nd["axis_deg"])) if "axis_deg" in nd else n0.axis_rad,
            insertion_speed_mm_s=nd.get("insertion_speed_mm_s", n0.insertion_speed_mm_s),
            insertion_acceleration_mm_s2=nd.get("insertion_acceleration_mm_s2", n0.insertion_acceleration_mm_s2),
            insertion_jerk_mm_s3=nd.get("insertion_jerk_mm_s3", n0.insertion_jerk_mm_s3),
        )
        return cls(
            base_points_mm=base,
            platform_points_mm=platform,
            proximal_mm=_per_leg("geometry.proximal_mm", g["proximal_mm"]),
            distal_mm=_per_leg("geometry.distal_mm", g["distal_mm"]),
            limits=limits,
            planning=planning,
            needle=needle,
        )

    def to_dict(self) -> dict[str, Any]:
        """The robot-file tables (mm and degrees) that :meth:`from_dict` reads back."""
        lim: dict[str, Any] = {
            "max_velocity_deg_s": [math.degrees(v) for v in self.limits.max_velocity_rad_s],
            "max_acceleration_deg_s2": [math.degrees(v) for v in self.limits.max_acceleration_rad_s2],
            "max_jerk_deg_s3": [math.degrees(v) for v in self.limits.max_jerk_rad_s3],
        }
        if self.limits.position_min_rad is not None and self.limits.position_max_rad is not None:
            lim["joint_min_deg"] = [math.degrees(v) for v in self.limits.position_min_rad]
            lim["joint_max_deg"] = [math.degrees(v) for v in self.limits.position_max_rad]
        return {
            "geometry": {
                "base_points_mm": [list(p) for p in self.base_points_mm],
                "platform_points_mm": [list(p) for p in self.platform_points_mm],
                "proximal_mm": list(self.proximal_mm),
                "distal_mm": list(self.distal_mm),
            },
            "limits": lim,
            "planning": {"reach_margin_mm": self.planning.reach_margin_mm, "type2_min": self.planning.type2_min},
            "needle": {
                "tip_mm": list(self.needle.tip_mm),
                "axis_deg": math.degrees(self.needle.axis_rad),
                "insertion_speed_mm_s": self.needle.insertion_speed_mm_s,
                "insertion_acceleration_mm_s2": self.needle.insertion_acceleration_mm_s2,
                "insertion_jerk_mm_s3": self.needle.insertion_jerk_mm_s3,
            },
        }


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _table(key: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise RobotFileError(key, f"expected a table, got {value!r}")
    return value


def _known(prefix: str, table: Mapping[str, Any], allowed: set[str]) -> None:
    for k in table:
        if k not in allowed:
            name = f"{prefix}.{k}" if prefix else k
            raise RobotFileError(name, f"unknown key (allowed: {', '.join(sorted(allowed))})")


def _layout(g: Mapping[str, Any], which: str) -> tuple[Point, Point, Point]:
    rkey, pkey = f"{which}_radius_mm", f"{which}_points_mm"
    if rkey in g and pkey in g:
        raise RobotFileError(f"geometry.{pkey}", f"give either {rkey} or {pkey}, not both")
    if rkey in g:
        return coursework_layout(_positive(f"geometry.{rkey}", g[rkey]))
    if pkey in g:
        return _points(f"geometry.{pkey}", g[pkey])
    raise RobotFileError(f"geometry.{rkey}", f"missing required key ({rkey} or {pkey})")
