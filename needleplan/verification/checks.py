"""The verifier's checks, one function each; every check returns its violations.

Each takes a :class:`Trace` (the samples as arrays, with what several checks share computed
once) and returns a list of :class:`~needleplan.errors.Violation`, at most one per
(constraint, leg): the worst amount, the first and the worst time in the message. Only
:mod:`needleplan.kinematics` evaluated on numpy arrays is used, never the planner's CasADi
model. Units: millimetres, radians and seconds in; messages in degrees.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from .. import kinematics
from ..errors import Violation
from ..robot import Robot
from .report import Tolerances


def when(t: float) -> str:
    """``t = 1.23 s`` for messages."""
    return f"t = {t:.6g} s"


def per_leg(constraint: str, bad: np.ndarray, amount: np.ndarray, unit: str,
            say: Callable[[int, int, int, float], str]) -> list[Violation]:
    """One violation per leg (column) with any ``bad`` sample: ``bad``, ``amount`` (N, 3);
    ``say(leg, first, worst, amount) -> sentence`` with row indices of the first and the
    worst bad sample."""
    if bad.size == 0 or not bad.any():
        return []
    out = []
    for j in np.flatnonzero(np.ascontiguousarray(bad.T).any(axis=1)):
        col = bad[:, j]
        first = int(np.argmax(col))
        a = np.where(col, amount[:, j], -np.inf)
        worst = int(np.argmax(a))
        out.append(Violation(constraint, say(int(j) + 1, first, worst, float(a[worst])), int(j) + 1,
                             float(a[worst]), unit))
    return out


def second_difference(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """2 * second divided difference (an acceleration), shape (K-2, 3)."""
    d1 = np.diff(y, axis=0) / np.diff(t)[:, None]
    return 2.0 * np.diff(d1, axis=0) / (t[2:] - t[:-2])[:, None]


def third_difference(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """6 * third divided difference (a jerk), shape (K-3, 3)."""
    d1 = np.diff(y, axis=0) / np.diff(t)[:, None]
    d2 = np.diff(d1, axis=0) / (t[2:] - t[:-2])[:, None]
    return 6.0 * np.diff(d2, axis=0) / (t[3:] - t[:-3])[:, None]


def column_max(x: np.ndarray) -> np.ndarray:
    """Column maxima of a (K, 3) array (a contiguous copy of the transpose reduces much
    faster than ``max(axis=0)`` on a C-ordered (K, 3) array)."""
    return np.ascontiguousarray(x.T).max(axis=1)


def peak(x: np.ndarray | None) -> np.ndarray:
    """Largest |x| per column, shape (3,) (zeros for none)."""
    if x is None or x.shape[0] == 0:
        return np.zeros(3)
    return column_max(np.abs(x))


def unwrap(a: np.ndarray) -> np.ndarray:
    """np.unwrap(a, axis=0) for a (K, 3) array of angles, computed along contiguous rows."""
    at = np.ascontiguousarray(a.T)
    d = np.diff(at, axis=1)
    corr = -2 * np.pi * np.round(d / (2 * np.pi))
    corr = np.where(np.abs(d) >= np.pi, corr, 0.0)
    out = at.copy()
    out[:, 1:] += np.cumsum(corr, axis=1)
    return np.ascontiguousarray(out.T)


#: The recovery rule's slacks (:func:`required_floor`): how far below its start value a margin
#: that starts inside the required one may fall, and how far past the required value it must
#: get before it keeps it (mm, and scale-free for the type-2 index).
RECOVERY_SLACK_MM = 0.01
RECOVERY_SLACK_TYPE2 = 1e-4


def required_floor(values: np.ndarray, required: float, slack: float) -> np.ndarray:
    """What each sample of a margin must keep under the recovery rule, shape of ``values``
    (K,) or (K, n) (one column per margin): a margin whose first value is below
    ``required + slack`` may fall to its first value less ``slack`` until it first clears
    ``required + slack``, and keeps ``required`` from then on; any other keeps ``required``."""
    v = np.asarray(values, dtype=float)
    col = v.reshape(v.shape[0], -1)
    floor = np.full(col.shape, float(required))
    for j in range(col.shape[1]):
        start = col[0, j]
        if start >= required + slack:
            continue
        cleared = np.flatnonzero(col[:, j] >= required + slack)
        k = int(cleared[0]) if cleared.size else col.shape[0]
        floor[:k, j] = start - slack
    return floor.reshape(v.shape)


@dataclass(frozen=True, eq=False)
class Trace:
    """A trajectory's samples as arrays, and what several checks share (computed once).

    Attributes
    ----------
    robot : Robot
    t : ndarray, shape (K,)
    q, theta : ndarray, shape (K, 3)
        Poses (x_mm, y_mm, phi_rad) and joint angles (rad).
    velocity, acceleration, jerk : ndarray, shape (K, 3), or None
        The given derivative columns.
    """

    robot: Robot
    t: np.ndarray
    q: np.ndarray
    theta: np.ndarray
    velocity: np.ndarray | None
    acceleration: np.ndarray | None
    jerk: np.ndarray | None

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    @cached_property
    def dt(self) -> np.ndarray:
        return np.diff(self.t)

    @cached_property
    def theta_unwrapped(self) -> np.ndarray:
        return unwrap(self.theta)

    @cached_property
    def mode_and_closure(self) -> tuple[np.ndarray, np.ndarray]:
        """Elbow angles psi and loop-closure errors, each (K, 3)."""
        return kinematics.working_mode_of(self.robot, self.q, self.theta)

    @cached_property
    def margins(self) -> np.ndarray:
        """Reach margin per leg, (K, 3), mm."""
        return kinematics.reach_margins(self.robot, self.q)

    @cached_property
    def type2(self) -> np.ndarray:
        """Type-2 index from the actual elbow points, (K,)."""
        p = kinematics.platform_points(self.robot, self.q)
        m = kinematics.elbow_points(self.robot, self.theta)
        return kinematics.type2_index_from_points(self.robot, p, m, self.q)

    @cached_property
    def derivatives(self) -> Derivatives:
        return Derivatives.of(self)


def check_closure(tr: Trace, tol: Tolerances) -> list[Violation]:
    """Every leg closes: the elbow from theta lies l2 from its platform point."""
    t, l2 = tr.t, tr.robot.l2
    err = np.abs(tr.mode_and_closure[1])
    return per_leg("closure", err > tol.closure_mm, err, "mm", lambda leg, f, w, a: (
        f"loop closure: leg {leg} does not close, its elbow is {a:.3g} mm off the distal length "
        f"{l2[leg - 1]:g} mm (tolerance {tol.closure_mm:g} mm), first at {when(t[f])}, worst at {when(t[w])}."))


def check_working_mode(tr: Trace, want_sign: np.ndarray, mode_txt: str) -> list[Violation]:
    """Every leg stays on the branch of ``want_sign`` (+-1 per leg)."""
    t, n = tr.t, tr.n
    psi = tr.mode_and_closure[0]
    wrong = np.sign(psi) != want_sign
    return per_leg("working_mode", wrong, np.degrees(np.abs(psi)), "deg", lambda leg, f, w, a: (
        f"working mode: leg {leg} is not on branch '{mode_txt[leg - 1]}' of mode {mode_txt} "
        f"(elbow angle psi = {math.degrees(psi[f, leg - 1]):.4g} deg at {when(t[f])}"
        f"{', the first sample' if f == 0 else ''}; {int(wrong[:, leg - 1].sum())} of {n} samples "
        f"on the wrong side)."))


def check_reach(tr: Trace, tol: Tolerances, recover: bool = False) -> list[Violation]:
    """Every leg keeps the robot's reach margin (or, ``recover``, the recovery rule of
    :func:`required_floor` from its first sample)."""
    t, margins = tr.t, tr.margins
    need = tr.robot.planning.reach_margin_mm
    floor = required_floor(margins, need, RECOVERY_SLACK_MM) if recover else np.full_like(margins, need)
    return per_leg("reach_margin", margins < floor - tol.bound_atol, floor - margins, "mm", lambda leg, f, w, a: (
        f"reach margin: leg {leg} comes within {margins[w, leg - 1]:.4g} mm of the edge of its reach, "
        f"{a:.3g} mm below the {floor[w, leg - 1]:.4g} mm it must keep there "
        f"(margin {need:g} mm{', recovering from the start' if recover else ''}), first at {when(t[f])}, "
        f"worst at {when(t[w])}."))


def check_type2(tr: Trace, tol: Tolerances, recover: bool = False, side: float | None = None) -> list[Violation]:
    """The type-2 index keeps the first sample's sign (``side`` when given) and its size
    stays >= type2_min (or, ``recover``, the recovery rule of :func:`required_floor`)."""
    t, idx = tr.t, tr.type2
    out = []
    sign0 = int(np.sign(idx[0]))
    if side is not None and sign0 != int(np.sign(side)):
        out.append(Violation("type2_side", f"type-2 side: the first sample's type-2 index {idx[0]:+.4g} is not on "
                             f"the {'+' if side > 0 else '-'} side the robot is assembled on.", None,
                             abs(float(idx[0])), ""))
    flipped = np.sign(idx) != sign0
    if flipped.any():
        k = int(np.argmax(flipped))
        s0 = "+" if sign0 > 0 else "-" if sign0 < 0 else "0"
        out.append(Violation("type2_side", f"type-2 singularity: the type-2 index changes sign (from {s0} at "
                             f"t = 0) at {when(t[k])}, index {idx[k]:.3g}: the motion crosses a parallel singularity.",
                             None, float(np.max(np.abs(idx[flipped]))), ""))
    absidx = np.abs(idx)
    t2min = tr.robot.planning.type2_min
    floor = required_floor(absidx, t2min, RECOVERY_SLACK_TYPE2) if recover else np.full_like(absidx, t2min)
    low = absidx < floor - tol.bound_atol
    if low.any():
        k = int(np.argmax(low))
        w = int(np.argmax(np.where(low, floor - absidx, -np.inf)))
        out.append(Violation("type2", f"type-2 margin: |type-2 index| drops to {absidx[w]:.4g}, "
                             f"{floor[w] - absidx[w]:.3g} below the {floor[w]:.4g} it must keep there (minimum "
                             f"{t2min:g}{', recovering from the start' if recover else ''}; near a parallel "
                             f"singularity), first at {when(t[k])}, worst at {when(t[w])}.", None,
                             float(floor[w] - absidx[w]), ""))
    return out


def check_joint_positions(tr: Trace, tol: Tolerances) -> list[Violation]:
    """Every joint with a range keeps its continuous angle inside it (the first sample's
    angle as given, turns included; the others unwrapped from it)."""
    lim = tr.robot.limits
    if not lim.has_position_limits:
        return []
    t = tr.t
    lo, hi = lim.position_bounds()
    th = tr.theta_unwrapped
    over = np.maximum(lo - th, th - hi)
    return per_leg("joint_position", over > tol.bound_atol, np.degrees(over), "deg", lambda leg, f, w, a: (
        f"joint position: joint {leg} reaches {math.degrees(th[w, leg - 1]):.4g} deg, {a:.3g} deg outside "
        f"its range [{math.degrees(lo[leg - 1]):g}, {math.degrees(hi[leg - 1]):g}] deg, first at {when(t[f])}, "
        f"worst at {when(t[w])}."))


def check_continuity(tr: Trace) -> list[Violation]:
    """Joint angles are continuous as given: no step of half a turn or more between
    samples (a wrapped angle, e.g. 179 deg then -179 deg, is a controller fault)."""
    if tr.n < 2:
        return []
    step = np.abs(np.diff(tr.theta, axis=0))
    bad = np.vstack([np.zeros((1, 3), dtype=bool), step >= np.pi])
    amount = np.vstack([np.zeros((1, 3)), np.degrees(step)])
    t = tr.t
    return per_leg("continuity", bad, amount, "deg", lambda leg, f, w, a: (
        f"continuity: joint {leg} jumps by {a:.4g} deg between samples at {when(t[w - 1])} and {when(t[w])} "
        f"(angles must be continuous, turns included, never wrapped), first at {when(t[f])}."))


def check_start_joints(tr: Trace, tol: Tolerances, want: np.ndarray) -> list[Violation]:
    """The first sample's joint angles are ``want`` (3,), turns included (a joint start)."""
    off = np.abs(tr.theta[0] - want)
    if float(np.max(off)) <= tol.pose_rad:
        return []
    j = int(np.argmax(off))
    return [Violation("start_joints", f"start joints: joint {j + 1} starts at {math.degrees(tr.theta[0, j]):.6g} deg, "
                      f"not at the encoders' {math.degrees(want[j]):.6g} deg (off by {math.degrees(off[j]):.3g} deg).",
                      j + 1, math.degrees(float(off[j])), "deg")]


def check_start_state(tr: Trace, tol: Tolerances, other: Any) -> list[Violation]:
    """The first sample's velocities and accelerations are ``other``'s first sample's (a
    motion that takes over a moving state, such as a stop)."""
    out = []
    for name, mine, theirs, atol, unit in (
            ("velocity", tr.velocity, other.dtheta_rad_s, tol.rest_velocity_rad_s, "deg/s"),
            ("acceleration", tr.acceleration, other.ddtheta_rad_s2, tol.rest_acceleration_rad_s2, "deg/s^2")):
        if mine is None or theirs is None:
            out.append(Violation(f"start_{name}", f"start state: the {name} columns are missing", None, math.inf, unit))
            continue
        off = np.abs(mine[0] - np.asarray(theirs, dtype=float)[0])
        scale = np.maximum(np.abs(np.asarray(theirs, dtype=float)[0]), 1.0)
        j = int(np.argmax(off / scale))
        if off[j] > atol * scale[j]:
            out.append(Violation(f"start_{name}", f"start state: joint {j + 1} starts with {name} "
                                 f"{math.degrees(mine[0, j]):.6g} {unit}, not the {math.degrees(theirs[0, j]):.6g} "
                                 f"{unit} of the motion it takes over.", j + 1, math.degrees(float(off[j])), unit))
    return out


@dataclass(frozen=True, eq=False)
class Derivatives:
    """Velocities, accelerations and jerks to check, with the times they are at: the given
    columns where there are some, else divided differences of theta (which never exceed
    the true peak). A given jerk is checked as well as the differences of the acceleration.
    """

    vel: np.ndarray
    t_vel: np.ndarray
    acc: np.ndarray
    t_acc: np.ndarray
    jerk: np.ndarray
    t_jerk: np.ndarray

    @classmethod
    def of(cls, tr: Trace) -> Derivatives:
        t, dt, n, thu = tr.t, tr.dt, tr.n, tr.theta_unwrapped
        v, a, j = tr.velocity, tr.acceleration, tr.jerk
        none, t_none = np.zeros((0, 3)), t[:0]
        t_mid = (t[1:] + t[:-1]) / 2 if n > 1 else t[:0]
        vel, t_vel = (v, t) if v is not None else (np.diff(thu, axis=0) / dt[:, None], t_mid)
        if a is not None:
            acc, t_acc = a, t
        elif v is not None:
            acc, t_acc = np.diff(v, axis=0) / dt[:, None], t_mid
        else:
            acc, t_acc = (second_difference(thu, t), t[1:-1]) if n > 2 else (none, t_none)
        if a is not None:
            jerk, t_jerk = np.diff(a, axis=0) / dt[:, None], t_mid
        elif v is not None:
            jerk, t_jerk = (second_difference(v, t), t[1:-1]) if n > 2 else (none, t_none)
        else:
            jerk, t_jerk = (third_difference(thu, t), (t[3:] + t[:-3]) / 2) if n > 3 else (none, t_none)
        if j is not None:
            jerk, t_jerk = np.concatenate([jerk, j]), np.concatenate([t_jerk, t])
        return cls(vel, t_vel, acc, t_acc, jerk, t_jerk)

    def jerk_bound(self, robot: Robot) -> np.ndarray:
        """The jerk limit, or the observed peak if larger (bounds the quadrature errors), (3,)."""
        return np.maximum(np.array(robot.limits.max_jerk_rad_s3), peak(self.jerk))


def check_limit(name: str, x: np.ndarray, tx: np.ndarray, bound: np.ndarray, unit: str,
                tol: Tolerances) -> list[Violation]:
    """|x| (K, 3) at times ``tx`` within ``bound`` (3,) (rad-based; messages in degrees)."""
    ax = np.abs(x)
    return per_leg(name, ax > bound * (1.0 + tol.limit_rtol), np.degrees(ax - bound), unit, lambda leg, f, w, a: (
        f"{name} limit: joint {leg} reaches {math.degrees(ax[w, leg - 1]):.4g} {unit}, {a:.3g} {unit} "
        f"({100 * a / math.degrees(bound[leg - 1]):.3g}%) over its {math.degrees(bound[leg - 1]):.4g} {unit} "
        f"limit, first at {when(tx[f])}, worst at {when(tx[w])}."))


def check_limits(tr: Trace, tol: Tolerances, factors: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> list[Violation]:
    """Joint velocity, acceleration and jerk within the robot's limits, each multiplied by
    its factor of ``factors`` (a speed scaling)."""
    lim, d = tr.robot.limits, tr.derivatives
    fv, fa, fj = factors
    return (check_limit("velocity", d.vel, d.t_vel, np.array(lim.max_velocity_rad_s) * fv, "deg/s", tol)
            + check_limit("acceleration", d.acc, d.t_acc, np.array(lim.max_acceleration_rad_s2) * fa, "deg/s^2", tol)
            + check_limit("jerk", d.jerk, d.t_jerk, np.array(lim.max_jerk_rad_s3) * fj, "deg/s^3", tol))


def check_consistency(tr: Trace, tol: Tolerances) -> list[Violation]:
    """Given velocities integrate to the position changes, given accelerations to the
    velocity changes (or match the positions' second differences), within the trapezoid
    rule's own error for the jerk bound."""
    t, dt, n, thu = tr.t, tr.dt, tr.n, tr.theta_unwrapped
    v, a = tr.velocity, tr.acceleration
    j_eff = tr.derivatives.jerk_bound(tr.robot)
    out: list[Violation] = []
    if v is not None and n > 1:
        # theta[k+1] - theta[k] against the trapezoid of v; error <= J dt^3 / 12
        err = np.abs(np.diff(thu, axis=0) - (v[1:] + v[:-1]) / 2 * dt[:, None])
        allow = j_eff * (dt[:, None] ** 3) / 12 * 1.5 + tol.consistency_position_rad
        out += per_leg("velocity_consistency", err > allow, np.degrees(err), "deg", lambda leg, f, w, x: (
            f"velocity consistency: the velocities of joint {leg} do not match its positions, their integral "
            f"misses the position change by {x:.3g} deg (allowed {math.degrees(allow[w, leg - 1]):.2g} deg) "
            f"between {when(t[w])} and the next sample, first at {when(t[f])}."))
    if a is not None and n > 1:
        if v is not None:
            # v[k+1] - v[k] against the trapezoid of a; error <= J dt^2 / 4 (jerk may jump)
            err = np.abs(np.diff(v, axis=0) - (a[1:] + a[:-1]) / 2 * dt[:, None])
            allow = j_eff * (dt[:, None] ** 2) / 4 * 1.5 + tol.consistency_velocity_rad_s
            t_err = t[:-1]
        elif n > 2:
            # 2 * second divided difference = a(xi) for some xi in [t[k-1], t[k+1]]
            err = np.abs(second_difference(thu, t) - a[1:-1])
            span = np.maximum(dt[1:], dt[:-1])[:, None]
            allow = j_eff * span * 1.5 + 4 * tol.consistency_position_rad / span ** 2
            t_err = t[1:-1]
        else:
            err = allow = np.zeros((0, 3))
            t_err = t[:0]
        what, unit = ("velocities", "deg/s") if v is not None else ("positions", "deg/s^2")
        out += per_leg("acceleration_consistency", err > allow, np.degrees(err), "deg/s", lambda leg, f, w, x: (
            f"acceleration consistency: the accelerations of joint {leg} do not match its {what} (off by "
            f"{x:.3g} {unit}) near {when(t_err[w])}, first at {when(t_err[f])}."))
    return out


def check_end(tr: Trace, tol: Tolerances, what: str, want: np.ndarray, k: int) -> list[Violation]:
    """Sample ``k`` is the requested pose ``want`` (rotation compared modulo whole turns)."""
    q = tr.q
    dxy = float(np.max(np.abs(q[k, :2] - want[:2])))
    dphi = abs(math.remainder(float(q[k, 2] - want[2]), 2 * math.pi))
    if dxy <= tol.pose_mm and dphi <= tol.pose_rad:
        return []
    which = "first" if k == 0 else "last"
    return [Violation(what, f"{what}: the {which} sample ({q[k, 0]:.6g} mm, {q[k, 1]:.6g} mm, "
                      f"{math.degrees(q[k, 2]):.6g} deg) is not the requested {what} ({want[0]:.6g} mm, "
                      f"{want[1]:.6g} mm, {math.degrees(want[2]):.6g} deg): off by {dxy:.3g} mm and "
                      f"{math.degrees(dphi):.3g} deg.", None, max(dxy, dphi * tr.robot.platform_rho_mm), "mm")]


def check_rest(tr: Trace, tol: Tolerances, ends: tuple[str, ...] = ("start", "end")) -> list[Violation]:
    """Velocity and acceleration zero at ``ends`` (one record per quantity and joint).

    Given values must be within the rest tolerances; values estimated by differences may
    also carry what a jerk-limited start from rest produces within the first interval.
    """
    t, dt, n, thu = tr.t, tr.dt, tr.n, tr.theta_unwrapped
    v_given, a_given = tr.velocity, tr.acceleration
    if n < 2:
        return []
    j_eff = tr.derivatives.jerk_bound(tr.robot)
    # quantity -> list of (end name, sample index, estimate (3,), allowance (3,))
    found: dict[str, list[tuple[str, int, np.ndarray, np.ndarray]]] = {"velocity": [], "acceleration": []}
    for name, k, sl in (("start", 0, slice(0, 3)), ("end", n - 1, slice(-3, None))):
        if name not in ends:
            continue
        h0 = float(dt[0] if k == 0 else dt[-1])
        h1 = float(dt[1] if k == 0 else dt[-2]) if n > 2 else h0
        th3, t3 = thu[sl], t[sl]
        if v_given is not None:
            v, v_allow = v_given[k], np.full(3, tol.rest_velocity_rad_s)
        else:  # mean velocity of the end interval: J h^2 / 6 from rest with jerk J
            v = (th3[1] - th3[0] if k == 0 else th3[-1] - th3[-2]) / h0
            v_allow = j_eff * h0 * h0 / 6 * 1.5 + tol.rest_velocity_rad_s
        if a_given is not None:
            a, a_allow = a_given[k], np.full(3, tol.rest_acceleration_rad_s2)
        elif v_given is not None:  # mean acceleration of the end interval: J h / 2
            a = (v_given[1] - v_given[0] if k == 0 else v_given[-1] - v_given[-2]) / h0
            a_allow = j_eff * h0 / 2 * 1.5 + tol.rest_acceleration_rad_s2
        elif n > 2:  # 2 * second divided difference: J (2 h0 + h1) / 3
            a = second_difference(th3, t3)[0]
            a_allow = j_eff * (2 * h0 + h1) / 3 * 1.5 + tol.rest_acceleration_rad_s2
        else:
            a, a_allow = np.zeros(3), np.full(3, np.inf)
        found["velocity"].append((name, k, v, v_allow))
        found["acceleration"].append((name, k, a, a_allow))
    out = []
    for quantity, unit in (("velocity", "deg/s"), ("acceleration", "deg/s^2")):
        for j in range(3):
            bad = [(end, k, float(x[j])) for end, k, x, allow in found[quantity] if abs(x[j]) > allow[j]]
            if not bad:
                continue
            worst = max(abs(b[2]) for b in bad)
            where = " and ".join(f"{math.degrees(b[2]):.3g} {unit} at the {b[0]} ({when(t[b[1]])})" for b in bad)
            out.append(Violation(f"rest_{quantity}", f"rest: joint {j + 1} is not at rest, its {quantity} is {where}.",
                                 j + 1, math.degrees(worst), unit))
    return out
