"""Needle geometry: tip and direction of the needle fixed to the platform, insertion lines and
the skin line used without a body (mm and radians). Keep-outs and the body are
:mod:`needleplan.collision` shapes."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..collision.scene import DEFAULT_CLEARANCE_MM
from ..collision.shapes import KeepOut, as_keep_outs, as_point
from ..errors import InputError, InsertionError
from ..path import Path, straight_control_points
from ..planning import HalfPlaneGuard
from ..robot import Robot

#: Distance of the pre-insertion tip before the entry point, mm.
DEFAULT_STANDOFF_MM = 10.0
#: Start pose when none is given: the platform centred on the base, unrotated (mm, mm, rad).
HOME_POSE = (0.0, 0.0, 0.0)
#: Largest allowed distance of the tip from the line and of the axis from E, mm.
LINE_TOLERANCE_MM = 0.01
#: Phase names, in order (the CSV's ``phase`` column).
PHASES = ("approach", "insert", "dwell", "retract")
#: Depth samples per line in the entry objective (type-2 index; reach is exact).
DEPTH_SAMPLES = 41
#: Entries of the bracket scan on a segment, and on a whole body outline.
SCAN_POINTS = 64
SCAN_POINTS_OUTLINE = 128
#: Shortest insertion accepted, mm.
MIN_DEPTH_MM = 1e-3


# ---------------------------------------------------------------------------------------
# Needle geometry (tip and direction over pose arrays; the point formula is kinematics.platform_point)
# ---------------------------------------------------------------------------------------
def tip_position(robot: Robot, poses: Any) -> np.ndarray:
    """Needle tip in the base frame, ``p + Rot(phi) tip_mm``.

    Parameters
    ----------
    poses : Pose or array_like, shape (..., 3)
        (x_mm, y_mm, phi_rad).

    Returns
    -------
    ndarray, shape (..., 2), mm.
    """
    q = kin.as_poses(poses)
    tx, ty = robot.needle.tip_mm
    x, y = kin.platform_point(q[..., 0], q[..., 1], np.cos(q[..., 2]), np.sin(q[..., 2]), tx, ty)
    return np.stack([x, y], axis=-1)


def needle_direction(robot: Robot, poses: Any) -> np.ndarray:
    """Direction the needle points in the base frame, ``phi + axis_rad``, shape (...), rad."""
    return kin.as_poses(poses)[..., 2] + robot.needle.axis_rad


def pose_for_tip(robot: Robot, tip_mm: Any, direction_rad: Any) -> np.ndarray:
    """The platform pose that puts the tip at ``tip_mm`` pointing along ``direction_rad``.

    Parameters
    ----------
    tip_mm : array_like, shape (..., 2)
    direction_rad : array_like, shape (...)

    Returns
    -------
    ndarray, shape (..., 3): (x_mm, y_mm, phi_rad) with phi = direction - axis_rad taken
    into (-pi, pi].
    """
    tip = np.asarray(tip_mm, dtype=float)
    phi = np.remainder(np.asarray(direction_rad, dtype=float) - robot.needle.axis_rad + np.pi, 2 * np.pi) - np.pi
    phi = np.where(phi <= -np.pi, phi + 2 * np.pi, phi)
    tx, ty = robot.needle.tip_mm
    ox, oy = kin.platform_point(0.0, 0.0, np.cos(phi), np.sin(phi), tx, ty)
    return np.stack([tip[..., 0] - ox, tip[..., 1] - oy, phi], axis=-1)


def line_errors(robot: Robot, poses: Any, entry_mm: Any, direction: Any) -> tuple[np.ndarray, np.ndarray]:
    """Distance of the tip from the insertion line and of the needle axis from E.

    Parameters
    ----------
    poses : array_like, shape (K, 3)
    entry_mm : (2,)
        Entry point E, mm.
    direction : (2,)
        Unit vector of the line, E towards T.

    Returns
    -------
    line_mm, axis_mm : ndarray, shape (K,)
        |(tip - E) x d| and the distance of E from the line through the tip along the
        needle's direction, mm.
    """
    e = np.asarray(entry_mm, dtype=float)
    d = np.asarray(direction, dtype=float)
    tip = tip_position(robot, poses)
    r = tip - e
    line = np.abs(r[..., 0] * d[1] - r[..., 1] * d[0])
    a = needle_direction(robot, poses)
    axis = np.abs(r[..., 0] * np.sin(a) - r[..., 1] * np.cos(a))
    return line, axis


# ---------------------------------------------------------------------------------------
# The insertion line
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class InsertionLine:
    """The line of one insertion, with its poses.

    Attributes
    ----------
    entry_mm, target_mm : ndarray, shape (2,)
    direction : ndarray, shape (2,)
        Unit vector E -> T.
    depth_mm : float
        |T - E|.
    standoff_mm : float
    pre_pose, final_pose : ndarray, shape (3,)
        Platform poses with the tip at E - standoff d and on T (mm, mm, rad).
    """

    entry_mm: np.ndarray
    target_mm: np.ndarray
    direction: np.ndarray
    depth_mm: float
    standoff_mm: float
    pre_pose: np.ndarray
    final_pose: np.ndarray

    @property
    def direction_rad(self) -> float:
        """Needle direction in the base frame, rad."""
        return float(math.atan2(self.direction[1], self.direction[0]))

    def poses_at_depth(self, robot: Robot, depth_mm: Any) -> np.ndarray:
        """Platform poses with the tip at the given depths (mm from E towards T), (..., 3)."""
        z = np.asarray(depth_mm, dtype=float)
        tip = self.entry_mm + z[..., None] * self.direction
        return pose_for_tip(robot, tip, np.full(z.shape, self.direction_rad))

    def path(self, reverse: bool = False) -> Path:
        """The straight path pre-insertion -> final (or back), exactly linear in u."""
        a, b = (self.final_pose, self.pre_pose) if reverse else (self.pre_pose, self.final_pose)
        return Path(straight_control_points(a, b, 4))


def skin_half_plane(robot: Robot, line: InsertionLine, segment_mm: np.ndarray | None) -> HalfPlaneGuard:
    """The outside of the skin, where the needle tip stays during the approach: a guard
    on the robot's needle tip.

    With an entry segment, the skin is the segment's line; with a single entry point it is
    taken as the line through E perpendicular to the needle. The allowed side is the one
    the needle comes from (opposite the target).
    """
    d = line.direction
    if segment_mm is not None:
        s = segment_mm[1] - segment_mm[0]
        n = np.array([-s[1], s[0]])
        if float(n @ d) > 0.0:
            n = -n
        name = "the skin line (the entry segment)"
    else:
        n = -d
        name = "the skin line (through the entry, across the needle)"
    return HalfPlaneGuard((float(n[0]), float(n[1])), float(n @ line.entry_mm), robot.needle.tip_mm, name)


def insertion_line(robot: Robot, entry_mm: Any, target_mm: Any,
                   standoff_mm: float = DEFAULT_STANDOFF_MM) -> InsertionLine:
    """The insertion line from ``entry_mm`` through ``target_mm`` (mm).

    Raises
    ------
    InputError
        Malformed points or standoff.
    InsertionError
        The target is at the entry (no line).
    """
    e = as_point(entry_mm, "entry")
    t = as_point(target_mm, "target")
    s = as_standoff(standoff_mm)
    v = t - e
    depth = float(np.hypot(v[0], v[1]))
    if depth < MIN_DEPTH_MM:
        raise InsertionError(f"the target ({t[0]:g}, {t[1]:g}) mm lies on the entry point: there is no "
                             f"insertion line (depth {depth:.3g} mm)")
    d = v / depth
    a = math.atan2(d[1], d[0])
    pre = pose_for_tip(robot, e - s * d, a)
    fin = pose_for_tip(robot, t, a)
    return InsertionLine(e, t, d, depth, s, pre, fin)


def as_standoff(value: Any) -> float:
    """A standoff: a finite number >= 0, mm (InputError otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating) or \
            not math.isfinite(float(value)) or float(value) < 0.0:
        raise InputError(f"standoff must be a finite number >= 0 mm, got {value!r}")
    return float(value)


__all__ = ["DEFAULT_CLEARANCE_MM", "DEFAULT_STANDOFF_MM", "DEPTH_SAMPLES", "HOME_POSE", "LINE_TOLERANCE_MM",
           "MIN_DEPTH_MM", "PHASES", "SCAN_POINTS", "SCAN_POINTS_OUTLINE", "InsertionLine", "KeepOut", "as_keep_outs",
           "as_point", "as_standoff", "insertion_line", "line_errors", "needle_direction", "pose_for_tip",
           "skin_half_plane", "tip_position"]
