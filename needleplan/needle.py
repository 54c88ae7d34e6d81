"""Needle geometry and insertion tasks, built on the planner and the time parameterisation.

The needle is fixed to the platform (``robot.needle``): its tip sits at ``tip_mm`` in the
platform frame and it points along ``axis_rad`` (platform frame). In the base frame, for a
platform pose q = (x, y, phi)::

    tip(q)       = p + Rot(phi) tip_mm           (mm)
    direction(q) = phi + axis_rad                (rad)

and :func:`pose_for_tip` inverts the pair. Every other formula here is written on these.

An insertion runs along the line from the entry point E (on the skin) through the target T.
With ``d = (T - E) / |T - E|`` the platform rotation is ``phi = atan2(d) - axis_rad``; the
*pre-insertion pose* puts the tip at ``E - standoff d``, the *final pose* puts it on T. The
task has up to three phases, each from rest to rest:

``approach``
    a planned motion (:func:`needleplan.planner.plan`) from the start pose to the
    pre-insertion pose, with everything a plan guarantees;
``insert``
    the platform translates at fixed rotation so the tip moves along the line to T (a
    straight path, checked at every point by :func:`needleplan.planner.check_path`),
    timed under the joint limits and the needle's own tip speed, acceleration and jerk
    limits (``robot.needle.insertion_*``);
``retract`` (on request)
    the insertion run backwards (the time reverse of the insertion, which meets the same
    symmetric limits), back to the pre-insertion pose.

Depth along the line is measured from E towards T in mm: the pre-insertion tip is at depth
``-standoff``, T at depth ``depth_mm``. Keep-out circles (structures to miss) must clear the
needle shaft inside the body, the segment E-T, by ``clearance_mm``.

Choosing the entry on a segment (:func:`choose_entry`) maximises the smallest margin of the
whole insertion line (see :func:`entry_objective`) by a bracket scan and golden-section
refinement of every local maximum.

Units: millimetres and radians in the library; the CLI speaks degrees.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import kinematics as kin
from .errors import (
    InfeasibleError,
    InputError,
    MarginError,
    NoFeasibleModeError,
    PlanningFailedError,
    SingularityError,
    UnreachableError,
    VerificationError,
    Violation,
)
from .kinematics import MODES, Pose
from .path import Path, straight_control_points
from .planner import (
    END_SLACK_MM,
    HalfPlane,
    PlanOptions,
    PlanResult,
    check_path,
    get_planner,
    normalise_ends,
    pose_violations,
)
from .robot import Robot
from .samples import Samples
from .timing import ExtraCoordinate, Limits, Trajectory, time_parameterize
from .verification import VerificationReport, check_samples

#: Distance of the pre-insertion tip before the entry point, mm.
DEFAULT_STANDOFF_MM = 10.0
#: Clearance the needle shaft keeps from every keep-out circle, mm.
DEFAULT_CLEARANCE_MM = 2.0
#: Start pose when none is given: the platform centred on the base, unrotated (mm, mm, rad).
HOME_POSE = (0.0, 0.0, 0.0)
#: Largest allowed distance of the tip from the line and of the axis from E, mm.
LINE_TOLERANCE_MM = 0.01
#: Phase names, in order (the CSV's ``phase`` column).
PHASES = ("approach", "insert", "retract")
#: Depth samples per line in the entry objective (type-2 index; reach is exact).
DEPTH_SAMPLES = 41
#: Entries of the bracket scan on a segment.
SCAN_POINTS = 64
#: Shortest insertion accepted, mm.
MIN_DEPTH_MM = 1e-3

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


class InsertionError(InfeasibleError):
    """An insertion request that has no answer for a needle-specific reason: every entry is
    blocked by a keep-out circle, the entry segment has zero length, or the target lies on
    the entry."""


# ---------------------------------------------------------------------------------------
# Needle geometry (the one place of the tip and direction formulas)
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
# Inputs: points, keep-out circles, the insertion line
# ---------------------------------------------------------------------------------------
def _point(value: Any, what: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be (x_mm, y_mm), got {value!r}") from None
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise InputError(f"{what} must be two finite numbers (x_mm, y_mm), got {value!r}")
    return a


@dataclass(frozen=True)
class KeepOut:
    """A circular structure the needle must miss.

    Attributes
    ----------
    centre_mm : (x, y)
    radius_mm : float, > 0
    """

    centre_mm: tuple[float, float]
    radius_mm: float

    def __post_init__(self) -> None:
        c = _point(self.centre_mm, "keep-out centre")
        r = self.radius_mm
        if isinstance(r, bool) or not isinstance(r, int | float | np.integer | np.floating) or \
                not math.isfinite(float(r)) or float(r) <= 0.0:
            raise InputError(f"keep-out radius must be a finite number > 0 mm, got {r!r}")
        object.__setattr__(self, "centre_mm", (float(c[0]), float(c[1])))
        object.__setattr__(self, "radius_mm", float(r))

    def describe(self, index: int) -> str:
        """``"circle 2 (centre (10, 40) mm, radius 8 mm)"`` (index 0-based in, 1-based out)."""
        return (f"circle {index + 1} (centre ({self.centre_mm[0]:g}, {self.centre_mm[1]:g}) mm, "
                f"radius {self.radius_mm:g} mm)")


def _keep_outs(avoid: Any) -> tuple[KeepOut, ...]:
    out = []
    for i, a in enumerate(avoid):
        if isinstance(a, KeepOut):
            out.append(a)
            continue
        try:
            x, y, r = a
        except (TypeError, ValueError):
            raise InputError(f"avoid[{i}] must be a KeepOut or (x_mm, y_mm, radius_mm), got {a!r}") from None
        out.append(KeepOut((x, y), r))
    return tuple(out)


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


def skin_half_plane(line: InsertionLine, segment_mm: np.ndarray | None) -> HalfPlane:
    """The outside of the skin, where the needle tip stays during the approach.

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
    return HalfPlane((float(n[0]), float(n[1])), float(n @ line.entry_mm), name)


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
    e = _point(entry_mm, "entry")
    t = _point(target_mm, "target")
    s = _standoff(standoff_mm)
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


def _standoff(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating) or \
            not math.isfinite(float(value)) or float(value) < 0.0:
        raise InputError(f"standoff must be a finite number >= 0 mm, got {value!r}")
    return float(value)


# ---------------------------------------------------------------------------------------
# Margins along insertion lines (vectorised over lines)
# ---------------------------------------------------------------------------------------
def _segment_distance(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points c from segments a-b (broadcast over leading axes), mm."""
    ab = b - a
    den = np.maximum(np.sum(ab * ab, axis=-1), 1e-300)
    s = np.clip(np.sum((c - a) * ab, axis=-1) / den, 0.0, 1.0)
    return np.linalg.norm(a + s[..., None] * ab - c, axis=-1)


@dataclass(frozen=True)
class EntryScores:
    """Margins of insertion lines, one value per line (all mm; larger is safer).

    Attributes
    ----------
    total_mm : ndarray, shape (K,)
        The objective: ``min(reach_mm, type2_mm, clearance_mm)``; -inf for a line of zero
        depth.
    reach_mm : ndarray, shape (K,)
        Smallest reach margin of any leg anywhere on the line minus ``reach_margin_mm``
        (exact: a platform point moves on a straight segment).
    type2_mm : ndarray, shape (K,)
        ``(sign |index| - type2_min) * rho`` at the depth samples, smallest over depth,
        best over the candidate modes (rho: the platform's mean radius; the sign is each
        mode's sign at the start, so a line on the other side of a singularity scores
        negative).
    clearance_mm : ndarray, shape (K,)
        Smallest distance of the segment E-T from a circle minus the radius and
        ``clearance_mm`` (+inf without circles).
    best_mode : list of str
        The candidate mode with the best ``type2_mm`` per line.
    """

    total_mm: np.ndarray
    reach_mm: np.ndarray
    type2_mm: np.ndarray
    clearance_mm: np.ndarray
    best_mode: list[str]


def entry_objective(robot: Robot, target_mm: Any, entries_mm: Any, *,
                    standoff_mm: float = DEFAULT_STANDOFF_MM, avoid: Sequence[Any] = (),
                    clearance_mm: float = DEFAULT_CLEARANCE_MM,
                    modes: Sequence[tuple[str, float]] = (("+++", 1.0),),
                    depth_samples: int = DEPTH_SAMPLES) -> EntryScores:
    """Margins of the insertion lines from each entry in ``entries_mm`` to the target.

    Parameters
    ----------
    target_mm : (2,)
    entries_mm : array_like, shape (K, 2)
    modes : sequence of (mode, sign)
        Candidate working modes and the sign of the type-2 index they must keep (the
        sign at the start pose).
    depth_samples : int
        Samples of the type-2 index along each line, from the pre-insertion tip to T.

    Returns
    -------
    EntryScores
    """
    t = _point(target_mm, "target")
    e = np.asarray(entries_mm, dtype=float).reshape(-1, 2)
    s = _standoff(standoff_mm)
    circles = _keep_outs(avoid)
    v = t - e
    depth = np.hypot(v[:, 0], v[:, 1])
    ok = depth >= MIN_DEPTH_MM
    d = v / np.where(ok, depth, 1.0)[:, None]
    d[~ok] = (1.0, 0.0)
    alpha = np.arctan2(d[:, 1], d[:, 0])
    phi = alpha - robot.needle.axis_rad
    c, sn = np.cos(phi), np.sin(phi)
    # platform points relative to the tip, (K, 3, 2): Rot(phi) (b_i - tip_mm)
    rel = robot.platform_xy - np.asarray(robot.needle.tip_mm)
    rx, ry = kin.platform_point(0.0, 0.0, c[:, None], sn[:, None], rel[:, 0], rel[:, 1])
    tip0 = e - s * d
    p0 = tip0[:, None, :] + np.stack([rx, ry], axis=-1)            # pre-insertion
    p1 = t[None, None, :] + np.stack([rx, ry], axis=-1)            # final
    base = robot.base_xy
    dmin = _segment_distance(base, p0, p1)                          # (K, 3)
    dmax = np.maximum(np.linalg.norm(p0 - base, axis=-1), np.linalg.norm(p1 - base, axis=-1))
    reach = np.min(np.minimum(robot.l1 + robot.l2 - dmax, dmin - np.abs(robot.l1 - robot.l2)), axis=1)
    reach = reach - robot.planning.reach_margin_mm
    # type-2 index at depth samples, one IK for all modes
    z = np.linspace(0.0, 1.0, max(int(depth_samples), 2))
    tips = tip0[:, None, :] + z[None, :, None] * (t - tip0)[:, None, :]      # (K, N, 2)
    q = pose_for_tip(robot, tips, np.broadcast_to(alpha[:, None], tips.shape[:2]))
    type2 = np.full(e.shape[0], -np.inf)
    best = ["" for _ in range(e.shape[0])]
    if modes:
        pp = kin.platform_points(robot, q)
        tt = pp - base
        th_p, th_m, *_ = kin.leg_ik(tt[..., 0], tt[..., 1], robot.l1, robot.l2)
        rho = robot.platform_rho_mm
        for mode, sign in modes:
            sg = kin.parse_mode(mode)
            th = np.where(sg > 0, th_p, th_m)
            idx = kin.type2_index_from_points(robot, pp, kin.elbow_points(robot, th), q)
            val = (sign * idx - robot.planning.type2_min) * rho
            val = np.where(np.isnan(val), np.inf, val)            # unreachable: the reach term says so
            worst = np.min(val, axis=1)
            better = worst > type2
            type2 = np.where(better, worst, type2)
            for k in np.flatnonzero(better):
                best[k] = mode
    clear = np.full(e.shape[0], np.inf)
    for circ in circles:
        dist = _segment_distance(np.asarray(circ.centre_mm), e, np.broadcast_to(t, e.shape))
        clear = np.minimum(clear, dist - circ.radius_mm - clearance_mm)
    total = np.minimum(np.minimum(reach, type2), clear)
    total = np.where(ok, total, -np.inf)
    return EntryScores(total, reach, type2, clear, best)


@dataclass(frozen=True)
class EntryCandidate:
    """One entry on a segment and its margins (mm).

    Attributes
    ----------
    fraction : float
        Position on the segment, 0 at its first end, 1 at its second.
    entry_mm : ndarray, shape (2,)
    margin_mm, reach_mm, type2_mm, clearance_mm : float
        The objective and its parts (see :class:`EntryScores`).
    mode : str
        Best candidate mode for the type-2 term.
    """

    fraction: float
    entry_mm: np.ndarray
    margin_mm: float
    reach_mm: float
    type2_mm: float
    clearance_mm: float
    mode: str

    def to_dict(self) -> dict[str, Any]:
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {"fraction": self.fraction, "entry_mm": [float(v) for v in self.entry_mm],
                "margin_mm": num(self.margin_mm), "reach_margin_mm": num(self.reach_mm),
                "type2_margin_mm": num(self.type2_mm), "clearance_margin_mm": num(self.clearance_mm)}


@dataclass(frozen=True)
class EntryChoice:
    """How the entry was chosen.

    Attributes
    ----------
    chosen : EntryCandidate
    runner_up : EntryCandidate or None
        The best local maximum of the objective in another basin (None when the
        objective has one maximum on the segment, or for a single entry point).
    segment_mm : ndarray, shape (2, 2) or None
        The entry segment (None for a single entry point).
    evaluations : int
        Objective evaluations (lines) the optimiser used.
    """

    chosen: EntryCandidate
    runner_up: EntryCandidate | None
    segment_mm: np.ndarray | None
    evaluations: int


def _candidate(robot: Robot, target: np.ndarray, seg: np.ndarray, lam: float, kw: dict[str, Any]) -> EntryCandidate:
    e = seg[0] + lam * (seg[1] - seg[0])
    sc = entry_objective(robot, target, e[None], **kw)
    return EntryCandidate(float(lam), e, float(sc.total_mm[0]), float(sc.reach_mm[0]), float(sc.type2_mm[0]),
                          float(sc.clearance_mm[0]), sc.best_mode[0])


def _golden_max(f: Any, lo: np.ndarray, hi: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Golden-section search for the maximum of f on each bracket [lo_k, hi_k] at once.

    ``f`` maps an array of fractions to an array of values. Returns the best fractions,
    their values and the number of evaluations.
    """
    a, b = lo.copy(), hi.copy()
    x1 = b - _GOLDEN * (b - a)
    x2 = a + _GOLDEN * (b - a)
    f1, f2 = f(x1), f(x2)
    n = 2 * a.size
    while np.max(b - a) > tol:
        left = f1 >= f2                          # the maximum is in [a, x2]
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        nx1 = np.where(left, b - _GOLDEN * (b - a), x2)
        nx2 = np.where(left, x1, a + _GOLDEN * (b - a))
        new = np.where(left, nx1, nx2)
        fn = f(new)
        n += a.size
        f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
        x1, x2 = nx1, nx2
    xs = np.stack([x1, x2])
    fs = np.stack([f1, f2])
    k = np.argmax(fs, axis=0)
    cols = np.arange(a.size)
    return xs[k, cols], fs[k, cols], n


def choose_entry(robot: Robot, target_mm: Any, segment_mm: Any, *, standoff_mm: float = DEFAULT_STANDOFF_MM,
                 avoid: Sequence[Any] = (), clearance_mm: float = DEFAULT_CLEARANCE_MM,
                 modes: Sequence[tuple[str, float]] = (("+++", 1.0),), tol: float = 1e-7) -> EntryChoice:
    """The entry on a segment that maximises :func:`entry_objective` (the smallest margin).

    Method: a bracket scan of ``SCAN_POINTS`` evenly spaced entries finds every local
    maximum (ends included); each is refined by golden-section search on the bracket of its
    two neighbours (all brackets at once, vectorised) down to ``tol`` of the segment. The
    best refined maximum is chosen (never worse than the best scanned entry); the best
    maximum of another basin is the runner-up.

    Parameters
    ----------
    segment_mm : array_like, shape (2, 2)
        The accessible skin: two end points, mm.

    Raises
    ------
    InsertionError
        The segment has zero length.
    """
    seg = np.asarray(segment_mm, dtype=float)
    if seg.shape != (2, 2) or not np.all(np.isfinite(seg)):
        raise InputError(f"entry segment must be two points ((x1, y1), (x2, y2)) in mm, got {segment_mm!r}")
    length = float(np.hypot(*(seg[1] - seg[0])))
    if length < MIN_DEPTH_MM:
        raise InsertionError(
            f"the entry segment from ({seg[0, 0]:g}, {seg[0, 1]:g}) to ({seg[1, 0]:g}, {seg[1, 1]:g}) mm has zero "
            f"length ({length:.3g} mm): give two distinct end points, or a single --entry point")
    target = _point(target_mm, "target")
    kw: dict[str, Any] = dict(standoff_mm=standoff_mm, avoid=_keep_outs(avoid), clearance_mm=clearance_mm,
                              modes=tuple(modes))

    def f(lam: np.ndarray) -> np.ndarray:
        e = seg[0] + np.asarray(lam)[:, None] * (seg[1] - seg[0])
        return entry_objective(robot, target, e, **kw).total_mm

    grid = np.linspace(0.0, 1.0, SCAN_POINTS)
    fg = f(grid)
    evals = grid.size
    # local maxima of the scan (plateaus: their first point), ends included
    pad = np.concatenate([[-np.inf], fg, [-np.inf]])
    peaks = [k for k in range(grid.size) if pad[k + 1] >= pad[k] and pad[k + 1] > pad[k + 2]
             and np.isfinite(fg[k])]
    if not peaks:
        peaks = [int(np.argmax(fg))]
    lo = np.array([grid[max(k - 1, 0)] for k in peaks])
    hi = np.array([grid[min(k + 1, grid.size - 1)] for k in peaks])
    xs, fs, n = _golden_max(f, lo, hi, tol)
    evals += n
    # a refined point never loses to its scan point
    for j, k in enumerate(peaks):
        if fg[k] >= fs[j]:
            xs[j], fs[j] = grid[k], fg[k]
    order = np.argsort(-fs, kind="stable")
    chosen = _candidate(robot, target, seg, float(xs[order[0]]), kw)
    runner = _candidate(robot, target, seg, float(xs[order[1]]), kw) if order.size > 1 else None
    return EntryChoice(chosen, runner, seg, evals + (2 if runner else 1))


# ---------------------------------------------------------------------------------------
# Diagnosis of a line (which leg, at what depth, by how much)
# ---------------------------------------------------------------------------------------
def _leg_ranges(robot: Robot, line: InsertionLine, need_mm: float) -> list[tuple[int, str, float, float, float]]:
    """Depth intervals where a leg's reach margin is below ``need_mm``.

    Returns ``[(leg, "too far" | "too close", depth_from, depth_to, worst_margin_mm)]``
    (exact: |P_i - B_i|**2 is a quadratic in depth).
    """
    z0, z1 = -line.standoff_mm, line.depth_mm
    phi = float(line.pre_pose[2])
    rel = robot.platform_xy - np.asarray(robot.needle.tip_mm)
    rx, ry = kin.platform_point(0.0, 0.0, math.cos(phi), math.sin(phi), rel[:, 0], rel[:, 1])
    out = []
    for i in range(3):
        w = line.entry_mm + np.array([rx[i], ry[i]]) - robot.base_xy[i]     # P_i - B_i at depth 0
        dd = line.direction
        bq, cq = float(w @ dd), float(w @ w)                                 # |w + z d|^2 = z^2 + 2 b z + c
        for kind, radius, outer in (("too far", robot.l1[i] + robot.l2[i] - need_mm, True),
                                    ("too close", abs(robot.l1[i] - robot.l2[i]) + need_mm, False)):
            disc = bq * bq - (cq - radius * radius)
            if outer:       # bad where |.| > radius: outside the roots
                parts = [(z0, z1)] if disc <= 0 else [(z0, min(z1, -bq - math.sqrt(disc))),
                                                     (max(z0, -bq + math.sqrt(disc)), z1)]
            else:           # bad where |.| < radius: between the roots
                parts = [] if disc <= 0 else [(max(z0, -bq - math.sqrt(disc)), min(z1, -bq + math.sqrt(disc)))]
            for a, b in parts:
                if b - a <= 1e-9 and not (a == b and disc <= 0):
                    continue
                zz = np.linspace(a, b, 65)
                dist = np.sqrt(np.maximum(zz * zz + 2 * bq * zz + cq, 0.0))
                m = kin.reach_margin(dist, robot.l1[i], robot.l2[i])
                out.append((i + 1, kind, float(a), float(b), float(np.min(m))))
    return out


def _type2_ranges(robot: Robot, line: InsertionLine, mode: str, sign: float) -> tuple[float, float, float, float] | None:
    """Depth range where ``sign * index < type2_min`` in ``mode``: (from, to, worst, at)."""
    z = np.linspace(-line.standoff_mm, line.depth_mm, 801)
    idx = sign * kin.type2_index(robot, line.poses_at_depth(robot, z), mode)
    bad = ~(idx >= robot.planning.type2_min)
    if not bad.any():
        return None
    k = np.flatnonzero(bad)
    w = int(k[np.argmin(np.nan_to_num(idx[k], nan=-np.inf))])
    return float(z[k[0]]), float(z[k[-1]]), float(idx[w]), float(z[w])


def _depth_txt(z: float) -> str:
    return f"{z:.1f} mm" if z >= -1e-9 else f"{z:.1f} mm (before the skin)"


def _line_refusal(robot: Robot, line: InsertionLine, modes: Sequence[tuple[str, float]], prefix: str) -> InfeasibleError | None:
    """The refusal for a line that breaks a reach or type-2 margin, or None when it keeps them."""
    where = (f"the insertion line from entry ({line.entry_mm[0]:.2f}, {line.entry_mm[1]:.2f}) to target "
             f"({line.target_mm[0]:g}, {line.target_mm[1]:g}) mm (depth {line.depth_mm:.2f} mm, needle at "
             f"{math.degrees(line.direction_rad):.1f} deg)")
    hard = _leg_ranges(robot, line, 0.0)
    if hard:
        parts = [f"leg {leg} is {kind} from depth {_depth_txt(a)} to {_depth_txt(b)} (by up to {-m:.2f} mm)"
                 for leg, kind, a, b, m in hard]
        v = tuple(Violation("reach", p, leg, -m, "mm") for p, (leg, _, _, _, m) in zip(parts, hard, strict=True))
        return UnreachableError(f"{prefix}{where} is out of reach: " + "; ".join(parts), v)
    need = robot.planning.reach_margin_mm
    soft = _leg_ranges(robot, line, need)
    if soft:
        parts = [f"leg {leg} reach margin drops to {m:.2f} mm (below {need:g} mm) from depth {_depth_txt(a)} to "
                 f"{_depth_txt(b)}, {'too far' if kind == 'too far' else 'too close'}" for leg, kind, a, b, m in soft]
        v = tuple(Violation("reach_margin", p, leg, need - m, "mm")
                  for p, (leg, _, _, _, m) in zip(parts, soft, strict=True))
        return MarginError(f"{prefix}{where} leaves the margins: " + "; ".join(parts), v)
    t2 = [(m, s, _type2_ranges(robot, line, m, s)) for m, s in modes]
    if t2 and all(r is not None for _, _, r in t2):
        parts, sides = [], []
        for m, s, r in t2:
            assert r is not None
            a, b, worst, at = r
            i_pre = float(kin.type2_index(robot, line.pre_pose, m))
            if s * i_pre < 0:
                sides.append(m)
                parts.append(f"mode {m}: the start (type-2 index sign {'+' if s > 0 else '-'}) and the pre-insertion "
                             f"pose (index {i_pre:+.3f}) are on opposite sides of a type-2 singularity")
                continue
            parts.append(f"mode {m}: type-2 index {worst * s:+.3f} at depth {_depth_txt(at)} (|index| must stay >= "
                         f"{robot.planning.type2_min:g} with sign {'+' if s > 0 else '-'}; bad from depth "
                         f"{_depth_txt(a)} to {_depth_txt(b)})")
        viol = tuple(Violation("type2_side" if m in sides else "type2", p) for (m, _, _), p in zip(t2, parts, strict=True))
        if len(sides) == len(t2):
            return SingularityError(f"{prefix}no continuous approach exists to the pre-insertion pose "
                                    f"({line.pre_pose[0]:.2f}, {line.pre_pose[1]:.2f}, "
                                    f"{math.degrees(line.pre_pose[2]):.2f} deg) of {where}: " + "; ".join(parts), viol)
        return MarginError(f"{prefix}{where} comes too near a parallel singularity in every candidate mode: "
                           + "; ".join(parts), viol)
    return None


def _blocked_refusal(line: InsertionLine, circles: Sequence[KeepOut], clearance_mm: float, prefix: str) -> InsertionError | None:
    bad = []
    for i, c in enumerate(circles):
        dist = float(_segment_distance(np.asarray(c.centre_mm), line.entry_mm, line.target_mm))
        short = c.radius_mm + clearance_mm - dist
        if short > 0:
            bad.append((i, c, dist - c.radius_mm, short))
    if not bad:
        return None
    parts = [f"{c.describe(i)} is {gap:.2f} mm from the shaft, {short:.2f} mm short of the {clearance_mm:g} mm clearance"
             if gap > 0 else f"{c.describe(i)} is crossed by the shaft ({-gap:.2f} mm deep; {short:.2f} mm short of the "
             f"{clearance_mm:g} mm clearance)" for i, c, gap, short in bad]
    return InsertionError(prefix + f"the needle from ({line.entry_mm[0]:.2f}, {line.entry_mm[1]:.2f}) to "
                          f"({line.target_mm[0]:g}, {line.target_mm[1]:g}) mm is blocked: " + "; ".join(parts),
                          tuple(Violation("keep_out", p, None, s, "mm") for p, (_, _, _, s) in zip(parts, bad, strict=True)))


# ---------------------------------------------------------------------------------------
# Retraction: the time reverse of the insertion
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReversedTrajectory:
    """The time reverse of a rest-to-rest trajectory (the limits are symmetric, so it
    meets them too): pose at t is the forward pose at ``T - t``; velocities and jerks change
    sign, accelerations do not.

    Attributes
    ----------
    forward : Trajectory
    """

    forward: Trajectory

    @property
    def duration_s(self) -> float:
        return self.forward.duration_s

    @property
    def mode(self) -> str:
        return self.forward.mode

    @property
    def path(self) -> Path:
        """The forward path reversed (same curve, parameter ``spans - u``)."""
        return Path(self.forward.path.control_points[::-1])

    def sample(self, t_s: np.ndarray) -> Samples:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        f = self.forward.sample(self.duration_s - t)
        assert f.dtheta_rad_s is not None and f.ddtheta_rad_s2 is not None and f.jerk_rad_s3 is not None
        return Samples(t, f.poses, f.theta_rad, -f.dtheta_rad_s, f.ddtheta_rad_s2, -f.jerk_rad_s3)

    def sample_rate(self, rate_hz: float) -> Samples:
        n = int(np.floor(self.duration_s * rate_hz + 1e-9))
        t = np.arange(n + 1) / rate_hz
        if t[-1] < self.duration_s - 1e-12:
            t = np.append(t, self.duration_s)
        else:
            t[-1] = self.duration_s
        return self.sample(t)

    def parameter(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """u = spans - u_f(T - t) and its time derivatives."""
        u, ud, udd, uddd = self.forward.parameter(self.duration_s - np.asarray(t_s, dtype=float))
        return self.forward.path.spans - u, ud, -udd, uddd


# ---------------------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class InsertionResult:
    """A verified insertion task (mm, radians, seconds).

    Attributes
    ----------
    robot : Robot
    start : Pose
    entry_mm, target_mm : ndarray, shape (2,)
    direction : ndarray, shape (2,)
        Unit vector E -> T.
    depth_mm, standoff_mm : float
    mode : str
        Working mode of every phase.
    pre_pose, final_pose : Pose
    approach : PlanResult
        The planned approach motion.
    insertion : Trajectory
        The timed insertion.
    retraction : ReversedTrajectory or None
        The retraction (the insertion's time reverse), when requested.
    entry_choice : EntryChoice
        The chosen entry and its margins, and the runner-up region (segments only).
    max_line_error_mm, max_axis_error_mm : float
        Largest distance of the tip from the line and of the needle axis from E over the
        insertion and retraction samples (verification rate), mm; both <= 0.01 mm.
    max_tip_speed_mm_s : float
        Largest tip speed along the line during insertion/retraction, mm/s.
    min_reach_margin_mm : ndarray, shape (3,)
        Smallest reach margin of each leg over the whole task, mm.
    min_type2_index : float
        Smallest |type-2 index| over the whole task.
    min_clearance_mm : float
        Smallest distance of the shaft E-T from a keep-out circle's edge, mm (+inf
        without circles).
    verification : VerificationReport
        The independent check of the whole trajectory sampled at ``verify_rate_hz``.
    verify_rate_hz : float
    plan_ms : float
        Wall time of :func:`plan_insertion`, ms.
    avoid : tuple of KeepOut
    clearance_mm : float
    skin : HalfPlane
        The outside of the skin (:func:`skin_half_plane`).
    approach_tip_guarded : bool
        True when the approach kept the needle tip outside the skin at every point; False
        when the start pose already had the tip beyond the skin line (then nothing could
        keep it out, and the caller should start from outside).
    start_tip_side_mm : float
        Signed distance of the start's needle tip from the skin line (negative: beyond it).
    """

    robot: Robot
    start: Pose
    entry_mm: np.ndarray
    target_mm: np.ndarray
    direction: np.ndarray
    depth_mm: float
    standoff_mm: float
    mode: str
    pre_pose: Pose
    final_pose: Pose
    approach: PlanResult
    insertion: Trajectory
    retraction: ReversedTrajectory | None
    entry_choice: EntryChoice
    max_line_error_mm: float
    max_axis_error_mm: float
    max_tip_speed_mm_s: float
    min_reach_margin_mm: np.ndarray
    min_type2_index: float
    min_clearance_mm: float
    verification: VerificationReport
    verify_rate_hz: float
    plan_ms: float
    avoid: tuple[KeepOut, ...] = ()
    clearance_mm: float = DEFAULT_CLEARANCE_MM
    skin: HalfPlane | None = None
    approach_tip_guarded: bool = False
    start_tip_side_mm: float = math.nan
    _cache: dict[float, Samples] = field(default_factory=dict, repr=False)

    @property
    def phases(self) -> dict[str, Any]:
        """Phase name -> PlanResult (approach) or trajectory (insert, retract)."""
        out: dict[str, Any] = {"approach": self.approach, "insert": self.insertion}
        if self.retraction is not None:
            out["retract"] = self.retraction
        return out

    @property
    def phase_durations_s(self) -> dict[str, float]:
        """Duration of each phase, s."""
        return {name: float(p.duration_s) for name, p in self.phases.items()}

    @property
    def duration_s(self) -> float:
        """Duration of the whole task, s."""
        return float(sum(self.phase_durations_s.values()))

    @property
    def goal(self) -> Pose:
        """Last pose: the pre-insertion pose after a retraction, else the final pose."""
        return self.pre_pose if self.retraction is not None else self.final_pose

    @property
    def direction_rad(self) -> float:
        """Needle direction in the base frame, rad."""
        return float(math.atan2(self.direction[1], self.direction[0]))

    def samples(self, rate_hz: float) -> Samples:
        """The whole task sampled at ``rate_hz`` (see :func:`concatenate_phases`)."""
        key = float(rate_hz)
        s = self._cache.get(key)
        if s is None:
            s = concatenate_phases(self.robot, list(self.phases.items()), rate_hz)
            self._cache[key] = s
        return s

    def sample_rate(self, rate_hz: float) -> Samples:
        """Same as :meth:`samples` (lets :func:`needleplan.io.write_csv` sample a result)."""
        return self.samples(rate_hz)


def concatenate_phases(robot: Robot, phases: Sequence[tuple[str, Any]], rate_hz: float) -> Samples:
    """Sample each phase at ``rate_hz`` from its own start and join them in time.

    Every phase starts and ends at rest, so at a junction the end of one phase and the
    start of the next are the same state; the junction sample is kept once and belongs to
    the phase that ends there (the first sample is ``approach``). Joint angles of a later
    phase are shifted by whole turns to continue the earlier one. Extra columns:
    ``tip_x_mm``, ``tip_y_mm``, ``needle_deg`` (needle direction in the base frame,
    ``phi_deg + axis_deg``) and ``phase``.
    """
    if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
    parts: list[Samples] = []
    names: list[str] = []
    offset = 0.0
    for k, (name, p) in enumerate(phases):
        s = p.sample_rate(rate_hz) if not isinstance(p, PlanResult) else p.trajectory.sample_rate(rate_hz)
        sl = slice(0 if k == 0 else 1, None)
        theta = s.theta_rad[sl]
        if parts:
            prev = parts[-1].theta_rad[-1]
            theta = theta + 2 * np.pi * np.round((prev - s.theta_rad[0]) / (2 * np.pi))
        assert s.dtheta_rad_s is not None and s.ddtheta_rad_s2 is not None and s.jerk_rad_s3 is not None
        parts.append(Samples(s.t_s[sl] + offset, s.poses[sl], theta, s.dtheta_rad_s[sl], s.ddtheta_rad_s2[sl],
                             s.jerk_rad_s3[sl]))
        names += [name] * (len(s) - sl.start)
        offset += float(s.t_s[-1])
    poses = np.concatenate([p.poses for p in parts])
    tip = tip_position(robot, poses)
    extra = {"tip_x_mm": tip[:, 0], "tip_y_mm": tip[:, 1],
             "needle_deg": np.degrees(needle_direction(robot, poses)), "phase": np.array(names, dtype=str)}

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(p, attr) for p in parts])

    return Samples(cat("t_s"), poses, cat("theta_rad"), cat("dtheta_rad_s"), cat("ddtheta_rad_s2"),
                   cat("jerk_rad_s3"), extra)


# ---------------------------------------------------------------------------------------
# Planning an insertion
# ---------------------------------------------------------------------------------------
def _tip_extra(robot: Robot, line: InsertionLine) -> ExtraCoordinate:
    """The tip's travel along the line as a coordinate with the needle's limits."""
    travel = line.depth_mm + line.standoff_mm          # per unit u (the path has one span)
    n = robot.needle

    def derivatives(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.full(np.shape(u), travel), np.zeros(np.shape(u)), np.zeros(np.shape(u))

    return ExtraCoordinate("tip", derivatives, Limits(np.array([n.insertion_speed_mm_s]),
                                                      np.array([n.insertion_acceleration_mm_s2]),
                                                      np.array([n.insertion_jerk_mm_s3])))


def _tip_motion(traj: Any, travel: float, rate_hz: float) -> tuple[float, float, float]:
    """Peak tip speed, acceleration and jerk along the line (exact chain rule), mm/s^k."""
    t = np.linspace(0.0, traj.duration_s, max(int(traj.duration_s * rate_hz), 2) + 1)
    _, ud, udd, uddd = traj.parameter(t)
    return (float(np.max(np.abs(ud))) * travel, float(np.max(np.abs(udd))) * travel,
            float(np.max(np.abs(uddd))) * travel)


def _start_modes(robot: Robot, start: np.ndarray, mode: str | None) -> list[tuple[str, float]]:
    """Candidate (mode, type-2 sign at the start) pairs; raises when the start is bad."""
    v = pose_violations(robot, start, "start", None)
    if v:
        cls = UnreachableError if v[0].constraint == "reach" else MarginError
        raise cls("; ".join(x.message for x in v), tuple(v))
    cands = [mode] if mode is not None else list(MODES)
    out = []
    why = []
    for m in cands:
        vm = pose_violations(robot, start, "start", m)
        if vm:
            why.append(vm[0])
            continue
        out.append((m, float(np.sign(kin.type2_index(robot, start, m)))))
    if not out:
        if mode is not None:
            raise MarginError("; ".join(x.message for x in why), tuple(why))
        raise NoFeasibleModeError("no working mode is feasible at the start: " + "; ".join(x.message for x in why),
                                  tuple(why))
    return out


def plan_insertion(robot: Robot, target: Any, entry: Any = None, entry_segment: Any = None,
                   avoid: Sequence[Any] = (), start: Any = None, *, standoff_mm: float = DEFAULT_STANDOFF_MM,
                   clearance_mm: float = DEFAULT_CLEARANCE_MM, retract: bool = False, mode: str | None = None,
                   verify_rate_hz: float = 250.0, options: PlanOptions | None = None) -> InsertionResult:
    """Plan, time and verify a needle insertion: approach, insertion and (optionally) retraction.

    Parameters
    ----------
    robot : Robot
        Its ``needle`` gives the tip, the axis and the insertion limits.
    target : (x_mm, y_mm)
        The lesion.
    entry : (x_mm, y_mm), optional
        The skin point the needle enters through. Exactly one of ``entry`` and
        ``entry_segment``.
    entry_segment : ((x1, y1), (x2, y2)), optional
        The accessible skin; the entry on it that maximises the smallest margin of the
        insertion is chosen (:func:`choose_entry`).
    avoid : sequence of KeepOut or (x_mm, y_mm, radius_mm)
        Keep-out circles the shaft E-T clears by ``clearance_mm``.
    start : Pose or (x_mm, y_mm, phi_rad), optional
        Start pose; default :data:`HOME_POSE` (0, 0, 0).
    standoff_mm : float
        Tip distance before E at the pre-insertion pose (>= 0).
    clearance_mm : float
        Clearance from the keep-out circles (>= 0).
    retract : bool
        Add the retraction back to the pre-insertion pose.
    mode : str, optional
        Working mode such as ``"+-+"``; None or ``"auto"``: among the modes feasible for
        the approach *and* the insertion line, the one whose approach has the best
        objective.
    verify_rate_hz : float
        Rate of the final verification of the whole task and of the line-error check
        (default 250 Hz: the approach has been verified at 1 kHz by the planner already,
        and during insertion and retraction the tip moves at most 0.02 mm per sample).
    options : PlanOptions, optional
        Planner options of the approach.

    Returns
    -------
    InsertionResult

    Raises
    ------
    InputError
        Malformed input (points, circles, standoff, clearance, mode, both or neither entry).
    UnreachableError
        The target cannot be reached along any allowed line (which leg, at what depth).
    MarginError
        The insertion line leaves the margins (which leg or mode, at what depth).
    SingularityError
        Start and pre-insertion pose are on opposite sides of a type-2 singularity.
    InsertionError
        Every entry is blocked by a keep-out circle (which circle, by how much); the entry
        segment has zero length; the target is on the entry.
    NoFeasibleModeError, PlanningFailedError
        No working mode serves every phase / the approach could not be planned.
    """
    t_start = time.perf_counter()
    if not isinstance(robot, Robot):
        raise InputError(f"robot must be a needleplan.Robot, got {type(robot).__name__}")
    if (entry is None) == (entry_segment is None):
        raise InputError("give exactly one of entry (a point) and entry_segment (two points)")
    tgt = _point(target, "target")
    circles = _keep_outs(avoid)
    s_mm = _standoff(standoff_mm)
    if isinstance(clearance_mm, bool) or not isinstance(clearance_mm, int | float) or \
            not math.isfinite(clearance_mm) or clearance_mm < 0:
        raise InputError(f"clearance_mm must be a finite number >= 0, got {clearance_mm!r}")
    if mode == "auto":
        mode = None
    if mode is not None:
        kin.parse_mode(mode)
    if not (isinstance(verify_rate_hz, int | float) and math.isfinite(verify_rate_hz) and verify_rate_hz > 0):
        raise InputError(f"verify_rate_hz must be a finite number > 0, got {verify_rate_hz!r}")
    q0 = np.array(HOME_POSE) if start is None else normalise_ends(start, start)[0]
    start_modes = _start_modes(robot, q0, mode)
    kw: dict[str, Any] = dict(standoff_mm=s_mm, avoid=circles, clearance_mm=clearance_mm, modes=start_modes)

    # -- the entry ---------------------------------------------------------------------
    if entry is not None:
        e = _point(entry, "entry")
        seg = None
        line = insertion_line(robot, e, tgt, s_mm)
        sc = entry_objective(robot, tgt, e[None], **kw)
        cand = EntryCandidate(0.0, e, float(sc.total_mm[0]), float(sc.reach_mm[0]), float(sc.type2_mm[0]),
                              float(sc.clearance_mm[0]), sc.best_mode[0])
        choice = EntryChoice(cand, None, None, 1)
        prefix = ""
    else:
        choice = choose_entry(robot, tgt, entry_segment, **kw)
        seg = choice.segment_mm
        assert seg is not None
        line = insertion_line(robot, choice.chosen.entry_mm, tgt, s_mm)
        prefix = "every entry on the segment is refused; the best one: "
        if choice.chosen.margin_mm < 0:
            _segment_refusal(robot, tgt, seg, kw, choice, circles, clearance_mm)
    blocked = _blocked_refusal(line, circles, clearance_mm, prefix)
    if blocked is not None:
        raise blocked
    refusal = _line_refusal(robot, line, start_modes, prefix)
    if refusal is not None:
        raise refusal

    # -- modes that serve every phase --------------------------------------------------
    ins_path = line.path()
    why: dict[str, str] = {}
    line_ok: list[str] = []
    planner = get_planner(robot, options or PlanOptions())
    for m, sign in start_modes:
        v = pose_violations(robot, line.pre_pose, "pre-insertion pose", m) + \
            pose_violations(robot, line.final_pose, "final pose", m)
        if v:
            why[m] = v[0].message
            continue
        i0 = float(kin.type2_index(robot, q0, m))
        i1 = float(kin.type2_index(robot, line.pre_pose, m))
        if i0 * i1 < 0:
            why[m] = (f"start and pre-insertion pose are on opposite sides of a type-2 singularity in working mode "
                      f"{m} (type-2 index {i0:+.4f} at the start, {i1:+.4f} at the pre-insertion pose)")
            continue
        chk = check_path(robot, ins_path, m, sign)
        if not chk.ok:
            why[m] = "insertion line: " + chk.violations[0].message
            continue
        line_ok.append(m)
    if not line_ok:
        if mode is not None:
            msg = why[mode]
            if "opposite sides" in msg:
                others = [m for m, _ in _start_modes(robot, q0, None)
                          if kin.type2_index(robot, q0, m) * kin.type2_index(robot, line.pre_pose, m) > 0]
                hint = f" Working modes without that crossing: {', '.join(others)}." if others else ""
                raise SingularityError(msg + ": no continuous approach exists in this mode." + hint,
                                       (Violation("type2_side", msg),))
            raise MarginError(msg, (Violation("mode", msg),))
        raise NoFeasibleModeError("no working mode serves the approach and the insertion: "
                                  + "; ".join(f"{m}: {r}" for m, r in why.items()),
                                  tuple(Violation("mode", f"{m}: {r}") for m, r in why.items()))

    # -- the approach: best objective among the modes that work for every phase ----------
    # Keep the needle tip outside the skin on the way, when the start has it outside.
    skin = skin_half_plane(line, seg)
    start_side = float(skin.side_mm(robot, q0))
    guard = None
    if start_side >= 0.0:
        # A tip exactly on the line (the default home with an entry at the origin, or no
        # standoff) cannot be certified to stay off it; allow it END_SLACK_MM beyond.
        ends = min(start_side, float(skin.side_mm(robot, line.pre_pose)))
        allowance = max(0.0, END_SLACK_MM - ends)
        guard = HalfPlane(skin.normal, skin.offset_mm - allowance, skin.name)
    approach_modes, _ = planner.feasible_modes(q0, line.pre_pose)
    approach: PlanResult | None = None
    failures: list[str] = []
    if mode is None and set(approach_modes) <= set(line_ok):
        approach = planner.plan(q0, line.pre_pose, None, tip_half_plane=guard)
    else:
        for m in line_ok:
            try:
                r = planner.plan(q0, line.pre_pose, m, tip_half_plane=guard)
            except PlanningFailedError as exc:
                failures.append(f"{m}: {exc}")
                continue
            if approach is None or r.cost < approach.cost:
                approach = r
    if approach is None:
        raise PlanningFailedError("no approach to the pre-insertion pose could be planned: " + "; ".join(failures))
    m = approach.mode
    sign = float(np.sign(kin.type2_index(robot, line.pre_pose, m)))

    # -- insertion (and retraction) -----------------------------------------------------
    extra = [_tip_extra(robot, line)]
    try:
        ins = time_parameterize(robot, ins_path, m, extra=extra, check_rate_hz=250.0)
    except PlanningFailedError:
        ins = time_parameterize(robot, ins_path, m, extra=extra)
    travel = line.depth_mm + line.standoff_mm
    nd = robot.needle
    peak = _tip_motion(ins, travel, verify_rate_hz)
    if peak[0] > nd.insertion_speed_mm_s * (1 + 1e-9) or peak[1] > nd.insertion_acceleration_mm_s2 * (1 + 1e-9) \
            or peak[2] > nd.insertion_jerk_mm_s3 * (1 + 1e-9):
        ins = time_parameterize(robot, ins_path, m, extra=extra)
        peak = _tip_motion(ins, travel, verify_rate_hz)
    ret = ReversedTrajectory(ins) if retract else None

    # -- the whole task, verified ---------------------------------------------------------
    phases: list[tuple[str, Any]] = [("approach", approach), ("insert", ins)]
    if ret is not None:
        phases.append(("retract", ret))
    smp = concatenate_phases(robot, phases, verify_rate_hz)
    goal = line.pre_pose if ret is not None else line.final_pose
    g = q0 + np.array([goal[0] - q0[0], goal[1] - q0[1], math.remainder(goal[2] - q0[2], 2 * math.pi)])
    report = check_samples(robot, smp, mode=m, start=q0, goal=g)
    on_line = smp.extra["phase"] != "approach"
    on_line[np.searchsorted(smp.t_s, approach.duration_s - 1e-12)] = True      # the pre-insertion sample
    lerr, aerr = line_errors(robot, smp.poses[on_line], line.entry_mm, line.direction)
    max_l, max_a = float(np.max(lerr)), float(np.max(aerr))
    if max_l > LINE_TOLERANCE_MM or max_a > LINE_TOLERANCE_MM:
        raise VerificationError(f"internal error: the tip leaves the insertion line by {max_l:.3g} mm and the axis "
                                f"misses the entry by {max_a:.3g} mm (tolerance {LINE_TOLERANCE_MM} mm)",
                                (Violation("line", "tip or axis off the insertion line", None, max(max_l, max_a), "mm"),))
    tip_bad = [(what, p, lim) for what, p, lim in zip(("speed", "acceleration", "jerk"), peak,
                                                       (nd.insertion_speed_mm_s, nd.insertion_acceleration_mm_s2,
                                                        nd.insertion_jerk_mm_s3), strict=True)
               if p > lim * (1 + 1e-9)]
    if tip_bad:
        raise VerificationError("the insertion breaks the needle's limits: " + "; ".join(
            f"tip {w} {p:.4g} over {lim:g}" for w, p, lim in tip_bad))
    clear = np.inf
    for c in circles:
        clear = min(clear, float(_segment_distance(np.asarray(c.centre_mm), line.entry_mm, line.target_mm)) - c.radius_mm)
    return InsertionResult(
        robot=robot, start=Pose(*q0), entry_mm=line.entry_mm, target_mm=line.target_mm, direction=line.direction,
        depth_mm=line.depth_mm, standoff_mm=s_mm, mode=m, pre_pose=Pose(*line.pre_pose),
        final_pose=Pose(*line.final_pose), approach=approach, insertion=ins, retraction=ret, entry_choice=choice,
        max_line_error_mm=max_l, max_axis_error_mm=max_a, max_tip_speed_mm_s=peak[0],
        min_reach_margin_mm=np.array(report.min_reach_margin_mm), min_type2_index=float(report.min_abs_type2_index),
        min_clearance_mm=clear, verification=report, verify_rate_hz=float(verify_rate_hz),
        plan_ms=(time.perf_counter() - t_start) * 1e3, avoid=circles, clearance_mm=float(clearance_mm),
        skin=skin, approach_tip_guarded=guard is not None, start_tip_side_mm=start_side,
    )


def _segment_refusal(robot: Robot, target: np.ndarray, seg: np.ndarray, kw: dict[str, Any], choice: EntryChoice,
                     circles: Sequence[KeepOut], clearance_mm: float) -> None:
    """Raise the refusal of an entry segment on which no line keeps every margin.

    Keep-out blocking is reported when no entry clears every circle; else the line of the
    best entry is diagnosed (reach, then margins, then type-2).
    """
    lam = np.linspace(0.0, 1.0, 1001)
    e = seg[0] + lam[:, None] * (seg[1] - seg[0])
    sc = entry_objective(robot, target, e, **kw)
    what = (f"no entry on the segment from ({seg[0, 0]:g}, {seg[0, 1]:g}) to ({seg[1, 0]:g}, {seg[1, 1]:g}) mm "
            f"serves target ({target[0]:g}, {target[1]:g}) mm")
    if circles and np.max(sc.clearance_mm) < 0:
        parts = []
        for i, c in enumerate(circles):
            d = _segment_distance(np.asarray(c.centre_mm), e, np.broadcast_to(target, e.shape)) - c.radius_mm - clearance_mm
            hit = d < 0
            if hit.any():
                k = np.flatnonzero(hit)
                parts.append(f"{c.describe(i)} blocks the entries from {100 * lam[k[0]]:.0f}% to {100 * lam[k[-1]]:.0f}% "
                             f"of the segment (short of the {clearance_mm:g} mm clearance by up to {-np.min(d):.2f} mm)")
        kbest = int(np.argmax(sc.clearance_mm))
        raise InsertionError(f"{what}: every entry is blocked by a keep-out circle: " + "; ".join(parts)
                             + f"; the least blocked entry ({e[kbest, 0]:.2f}, {e[kbest, 1]:.2f}) mm still misses the "
                             f"clearance by {-sc.clearance_mm[kbest]:.2f} mm",
                             tuple(Violation("keep_out", p) for p in parts))
    best = insertion_line(robot, choice.chosen.entry_mm, target, kw["standoff_mm"])
    if np.max(sc.reach_mm + robot.planning.reach_margin_mm) < 0:
        kr = int(np.argmax(sc.reach_mm))
        best = insertion_line(robot, e[kr], target, kw["standoff_mm"])
        ref = _line_refusal(robot, best, kw["modes"], f"{what}: the target is unreachable along every insertion line; "
                            "the best one: ")
    else:
        blocked = _blocked_refusal(best, circles, clearance_mm, f"{what}; the best entry: ")
        if blocked is not None:
            raise blocked
        ref = _line_refusal(robot, best, kw["modes"], f"{what}; the best entry: ")
    if ref is None:     # pragma: no cover - the objective is negative, so some margin is broken
        ref = MarginError(f"{what}: the best smallest margin is {choice.chosen.margin_mm:.2f} mm")
    raise ref


__all__ = ["DEFAULT_CLEARANCE_MM", "DEFAULT_STANDOFF_MM", "EntryCandidate", "EntryChoice", "EntryScores",
           "HOME_POSE", "InsertionError", "InsertionLine", "InsertionResult", "KeepOut", "LINE_TOLERANCE_MM",
           "PHASES", "ReversedTrajectory", "choose_entry", "concatenate_phases", "entry_objective",
           "insertion_line", "line_errors", "needle_direction", "plan_insertion", "pose_for_tip", "tip_position"]
