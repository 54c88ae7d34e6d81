"""The independent check of a sampled trajectory (numpy kinematics only, never the NLP).

Every plan is checked here before it is returned: a :class:`~needleplan.samples.Samples`
trajectory passes only when, at every sample,

* the arrays are finite and the time stamps start at 0 and strictly increase;
* every leg closes: the elbow M_i computed from theta_i lies l2 from the platform point P_i;
* every leg stays on one branch (the working mode never changes);
* every reach margin is at least ``robot.planning.reach_margin_mm``;
* the type-2 index keeps its sign and ``|index| >= robot.planning.type2_min``;
* the joint positions (when limited), velocities, accelerations and jerks respect
  ``robot.limits``; given velocity and acceleration columns agree with the positions;
* the first and last samples equal the requested start and goal, at rest.

The check uses :mod:`needleplan.kinematics` evaluated on numpy arrays, so a mistake in the
planner's CasADi model cannot hide itself. Broken constraints come back as
:class:`~needleplan.errors.Violation` records, at most one per (constraint, leg), carrying
the worst amount and the first time it happened.

Units: the API takes millimetres, radians and seconds; the messages speak degrees.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import kinematics
from .errors import InputError, VerificationError, Violation
from .kinematics import Pose
from .robot import Robot
from .samples import Samples

__all__ = ["VerificationReport", "Tolerances", "verify", "check_samples"]

_NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances of the verifier (mm, radians, seconds).

    Attributes
    ----------
    closure_mm : float
        Largest allowed loop-closure error ``| |P_i - M_i| - l2_i |``, mm.
    limit_rtol : float
        Relative slack on every limit (velocity, acceleration, jerk), e.g. 1e-9.
    bound_atol : float
        Absolute slack on reach margin (mm), type-2 index and joint position (rad).
    pose_mm, pose_rad : float
        Largest allowed difference between the first/last sample and the requested
        start/goal: position (mm) and rotation (rad, wrap-aware).
    rest_velocity_rad_s, rest_acceleration_rad_s2 : float
        |velocity| and |acceleration| that count as rest at the first and last sample.
    consistency_position_rad : float
        Absolute slack when given velocities are integrated (trapezoid rule) and compared
        with the position change of each interval, rad. The rule's own error,
        ``J dt**3 / 12`` with J the jerk bound, is added to it.
    consistency_velocity_rad_s : float
        Same for given accelerations against the velocity change, rad/s (the rule's error
        ``J dt**2 / 4`` is added).
    """

    closure_mm: float = 1e-6
    limit_rtol: float = 1e-9
    bound_atol: float = 1e-9
    pose_mm: float = 1e-9
    pose_rad: float = 1e-9
    rest_velocity_rad_s: float = 1e-6
    rest_acceleration_rad_s2: float = 1e-5
    consistency_position_rad: float = 1e-8
    consistency_velocity_rad_s: float = 1e-6

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (v >= 0 and math.isfinite(v)):
                raise InputError(f"Tolerances.{name} must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, float(v))


def _ro(a: Any) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class VerificationReport:
    """Result of :func:`verify`.

    Attributes
    ----------
    ok : bool
        True when no constraint is broken.
    violations : tuple of Violation
        Every broken constraint, at most one record per (constraint, leg): the worst
        amount and the first time. Empty when ``ok``.
    samples : int
        Number of samples K.
    duration_s : float
        Time of the last sample, s.
    mode : str
        Working mode checked ('+'/'-' per leg; '?' where a leg sits on psi = 0 at t = 0).
    min_reach_margin_mm : ndarray, shape (3,)
        Smallest reach margin of each leg over the trajectory, mm.
    min_abs_type2_index : float
        Smallest |type-2 index| over the trajectory.
    type2_sign : int
        Sign of the type-2 index at the first sample (+1, -1, or 0 at a singularity).
    max_closure_error_mm : float
        Largest loop-closure error over all legs and samples, mm.
    peak_velocity_ratio, peak_acceleration_ratio, peak_jerk_ratio : ndarray, shape (3,)
        Largest |value| / limit of each joint (1.0 is at the limit).
    derivatives : str
        ``"given"`` when velocities (and accelerations) came with the samples,
        ``"finite differences"`` when the verifier computed them, or a mix.

    The float fields are NaN when the samples were too malformed to evaluate. Reports
    compare by identity (they hold arrays); compare ``ok`` and ``violations`` instead.
    """

    ok: bool
    violations: tuple[Violation, ...]
    samples: int
    duration_s: float
    mode: str
    min_reach_margin_mm: np.ndarray = field(default_factory=lambda: _ro(_NAN3))
    min_abs_type2_index: float = math.nan
    type2_sign: int = 0
    max_closure_error_mm: float = math.nan
    peak_velocity_ratio: np.ndarray = field(default_factory=lambda: _ro(_NAN3))
    peak_acceleration_ratio: np.ndarray = field(default_factory=lambda: _ro(_NAN3))
    peak_jerk_ratio: np.ndarray = field(default_factory=lambda: _ro(_NAN3))
    derivatives: str = ""

    @property
    def reasons(self) -> list[str]:
        """One sentence per violation."""
        return [v.message for v in self.violations]

    def raise_if_invalid(self) -> None:
        """Raise :class:`~needleplan.errors.VerificationError` listing every reason.

        Raises
        ------
        VerificationError
            ``violations`` carries the records; the message joins all of their sentences.
        """
        if self.ok:
            return
        n = len(self.violations)
        head = f"trajectory failed verification ({n} violation{'s' if n != 1 else ''})"
        raise VerificationError(head + ": " + " ".join(self.reasons), self.violations)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (mm, degrees where angles appear in the messages)."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(float(x)) else None

        return {
            "status": "valid" if self.ok else "invalid",
            "reasons": self.reasons,
            "samples": self.samples,
            "duration_s": num(self.duration_s),
            "mode": self.mode,
            "min_reach_margin_mm": [num(v) for v in self.min_reach_margin_mm],
            "min_type2_index": num(self.min_abs_type2_index),
            "type2_sign": self.type2_sign,
            "max_closure_error_mm": num(self.max_closure_error_mm),
            "peak_velocity_ratio": [num(v) for v in self.peak_velocity_ratio],
            "peak_acceleration_ratio": [num(v) for v in self.peak_acceleration_ratio],
            "peak_jerk_ratio": [num(v) for v in self.peak_jerk_ratio],
            "derivatives": self.derivatives,
            "violations": [
                {"constraint": v.constraint, "leg": v.leg, "amount": num(v.amount), "unit": v.unit,
                 "message": v.message}
                for v in self.violations
            ],
        }


# ---------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------
def _t(t: float) -> str:
    return f"t = {t:.6g} s"


class _Collector:
    """Turns boolean masks over samples into at most one Violation per (constraint, leg)."""

    def __init__(self) -> None:
        self.items: list[Violation] = []

    def add(self, constraint: str, message: str, leg: int | None, amount: float, unit: str) -> None:
        self.items.append(Violation(constraint, message, leg, float(amount), unit))

    def per_leg(
        self,
        constraint: str,
        bad: np.ndarray,
        amount: np.ndarray,
        times: np.ndarray,
        unit: str,
        say: Callable[[int, int, int, float], str],
    ) -> None:
        """bad, amount: shape (N, 3); ``say(leg, first, worst, amount) -> sentence``.

        ``first`` and ``worst`` are row indices into ``times``.
        """
        if bad.size == 0 or not bad.any():
            return
        for j in np.flatnonzero(np.ascontiguousarray(bad.T).any(axis=1)):
            col = bad[:, j]
            first = int(np.argmax(col))
            a = np.where(col, amount[:, j], -np.inf)
            worst = int(np.argmax(a))
            self.add(constraint, say(int(j) + 1, first, worst, float(a[worst])), int(j) + 1,
                     float(a[worst]), unit)


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles to (-pi, pi]."""
    return np.pi - np.remainder(np.pi - a, 2 * np.pi)


def _dd2(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """2 * second divided difference (an acceleration), shape (K-2, 3)."""
    d1 = np.diff(y, axis=0) / np.diff(t)[:, None]
    return 2.0 * np.diff(d1, axis=0) / (t[2:] - t[:-2])[:, None]


def _dd3(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """6 * third divided difference (a jerk), shape (K-3, 3)."""
    d1 = np.diff(y, axis=0) / np.diff(t)[:, None]
    d2 = np.diff(d1, axis=0) / (t[2:] - t[:-2])[:, None]
    return 6.0 * np.diff(d2, axis=0) / (t[3:] - t[:-3])[:, None]


def _colmax(x: np.ndarray) -> np.ndarray:
    """Column maxima of a (K, 3) array (a contiguous copy of the transpose reduces ~15x
    faster than ``max(axis=0)`` on a C-ordered (K, 3) array)."""
    return np.ascontiguousarray(x.T).max(axis=1)


def _peak(x: np.ndarray | None) -> np.ndarray:
    if x is None or x.shape[0] == 0:
        return np.zeros(3)
    return _colmax(np.abs(x))


def _unwrap(a: np.ndarray) -> np.ndarray:
    """np.unwrap(a, axis=0) for a (K, 3) array of angles, computed along contiguous rows."""
    at = np.ascontiguousarray(a.T)
    d = np.diff(at, axis=1)
    corr = -2 * np.pi * np.round(d / (2 * np.pi))
    corr = np.where(np.abs(d) >= np.pi, corr, 0.0)
    out = at.copy()
    out[:, 1:] += np.cumsum(corr, axis=1)
    return np.ascontiguousarray(out.T)


# ---------------------------------------------------------------------------------------
# the verifier
# ---------------------------------------------------------------------------------------
def verify(
    robot: Robot,
    samples: Samples,
    *,
    mode: str | None = None,
    start: Pose | Any | None = None,
    goal: Pose | Any | None = None,
    require_rest: bool = True,
    tolerances: Tolerances | None = None,
) -> VerificationReport:
    """Check a sampled trajectory against the robot's kinematics, margins and limits.

    Parameters
    ----------
    robot : Robot
        Geometry, ``limits`` and ``planning`` margins to check against.
    samples : Samples
        t_s (K,), poses (K, 3) as (x_mm, y_mm, phi_rad), theta_rad (K, 3); optional
        dtheta_rad_s, ddtheta_rad_s2, jerk_rad_s3 (K, 3). Missing derivatives are
        computed by divided differences of theta (wrap-aware), which never exceed the
        true peak, so a correct trajectory cannot fail for want of derivative columns.
    mode : str, optional
        Expected working mode such as ``"+-+"``; default: the mode of the first sample.
    start, goal : Pose or array_like (3,), optional
        Requested first and last pose (mm, mm, rad); compared with 1e-9 tolerance.
    require_rest : bool
        Velocity and acceleration must be zero at the first and last sample.
    tolerances : Tolerances, optional
        Numerical tolerances; the defaults suit files written by :mod:`needleplan.io`.

    Returns
    -------
    VerificationReport
        ``ok`` plus every violation and the smallest margins. Never raises for a bad
        trajectory (use :meth:`VerificationReport.raise_if_invalid` or
        :func:`check_samples`).

    Raises
    ------
    InputError
        ``mode``, ``start``, ``goal`` or ``tolerances`` are malformed.
    """
    tol = tolerances if tolerances is not None else Tolerances()
    if not isinstance(tol, Tolerances):
        raise InputError("tolerances must be a Tolerances instance")
    if not isinstance(robot, Robot):
        raise InputError(f"robot must be a Robot, got {type(robot).__name__}")
    if not isinstance(samples, Samples):
        raise InputError(f"samples must be a Samples, got {type(samples).__name__}")
    want_sign = kinematics.parse_mode(mode) if mode is not None else None
    start_q = kinematics.as_pose(start, "start") if start is not None else None
    goal_q = kinematics.as_pose(goal, "goal") if goal is not None else None

    out = _Collector()
    t = np.asarray(samples.t_s, dtype=float)
    q = np.asarray(samples.poses, dtype=float)
    th = np.asarray(samples.theta_rad, dtype=float)
    n = int(t.shape[0])
    duration = float(t[-1]) if n else math.nan

    # -- structure ---------------------------------------------------------------------
    arrays = {"t_s": t, "poses": q, "theta_rad": th}
    for name in ("dtheta_rad_s", "ddtheta_rad_s2", "jerk_rad_s3"):
        v = getattr(samples, name)
        if v is not None:
            arrays[name] = np.asarray(v, dtype=float)
    for name, a in arrays.items():
        finite = np.isfinite(a)
        if not finite.all():
            row = int(np.argmax(~finite.reshape(n, -1).all(axis=1)))
            out.add("samples", f"samples: {name} has {int((~finite).sum())} non-finite value(s) (NaN or inf), "
                    f"first at sample {row}.", None, float((~finite).sum()), "values")
    if np.isfinite(t[0]) and abs(t[0]) > 1e-12:
        out.add("samples", f"samples: time must start at 0, the first sample is at {_t(float(t[0]))}.",
                None, abs(float(t[0])), "s")
    dt = np.diff(t)
    if n > 1 and not np.all(dt > 0):
        k = int(np.argmax(~(dt > 0)))
        out.add("samples", f"samples: time must strictly increase, sample {k + 1} ({_t(float(t[k + 1]))}) "
                f"does not come after sample {k} ({_t(float(t[k]))}).", None, float(-np.nanmin(dt)), "s")
    mode_txt = mode if mode is not None else "???"
    if out.items:
        return VerificationReport(False, tuple(out.items), n, duration, mode_txt)

    # -- loop closure and working mode ---------------------------------------------------
    psi, closure = kinematics.working_mode_of(robot, q, th)
    abs_closure = np.abs(closure)
    out.per_leg(
        "closure", abs_closure > tol.closure_mm, abs_closure, t, "mm",
        lambda leg, f, w, a: (
            f"loop closure: leg {leg} does not close, its elbow is {a:.3g} mm off the distal "
            f"length {robot.l2[leg - 1]:g} mm (tolerance {tol.closure_mm:g} mm), first at "
            f"{_t(t[f])}, worst at {_t(t[w])}."),
    )
    branch = np.sign(psi)
    if want_sign is None:
        want_sign = branch[0]
        mode_txt = "".join("+" if s > 0 else "-" if s < 0 else "?" for s in want_sign)
    wrong = branch != want_sign
    out.per_leg(
        "working_mode", wrong, np.degrees(np.abs(psi)), t, "deg",
        lambda leg, f, w, a: (
            f"working mode: leg {leg} is not on branch '{mode_txt[leg - 1]}' of mode {mode_txt} "
            f"(elbow angle psi = {math.degrees(psi[f, leg - 1]):.4g} deg at {_t(t[f])}"
            f"{', the first sample' if f == 0 else ''}; {int(wrong[:, leg - 1].sum())} of {n} samples "
            f"on the wrong side)."),
    )

    # -- reach margins ---------------------------------------------------------------------
    margins = kinematics.reach_margins(robot, q)
    need = robot.planning.reach_margin_mm
    out.per_leg(
        "reach_margin", margins < need - tol.bound_atol, need - margins, t, "mm",
        lambda leg, f, w, a: (
            f"reach margin: leg {leg} comes within {margins[w, leg - 1]:.4g} mm of the edge of its "
            f"reach, {a:.3g} mm inside the {need:g} mm margin, first at {_t(t[f])}, worst at {_t(t[w])}."),
    )

    # -- type-2 index (from the actual elbow points) --------------------------------------------
    p = kinematics.platform_points(robot, q)
    m = kinematics.elbow_points(robot, th)
    idx = kinematics.type2_index_from_points(robot, p, m, q)
    sign0 = int(np.sign(idx[0]))
    flipped = np.sign(idx) != sign0
    if flipped.any():
        k = int(np.argmax(flipped))
        side = "+" if sign0 > 0 else "-" if sign0 < 0 else "0"
        out.add("type2_side", f"type-2 singularity: the type-2 index changes sign (from {side} at t = 0) at "
                f"{_t(t[k])}, index {idx[k]:.3g}: the motion crosses a parallel singularity.",
                None, float(np.max(np.abs(idx[flipped]))), "")
    absidx = np.abs(idx)
    t2min = robot.planning.type2_min
    low = absidx < t2min - tol.bound_atol
    if low.any():
        k = int(np.argmax(low))
        w = int(np.argmin(absidx))
        out.add("type2", f"type-2 margin: |type-2 index| drops to {absidx[w]:.4g}, {t2min - absidx[w]:.3g} below "
                f"the minimum {t2min:g} (near a parallel singularity), first at {_t(t[k])}, worst at {_t(t[w])}.",
                None, float(t2min - absidx[w]), "")

    # -- joint positions ---------------------------------------------------------------------
    lim = robot.limits
    if lim.has_position_limits and lim.position_min_rad is not None and lim.position_max_rad is not None:
        lo = np.array(lim.position_min_rad)
        hi = np.array(lim.position_max_rad)
        w_th = _wrap(th)
        over = np.maximum(lo - w_th, w_th - hi)
        out.per_leg(
            "joint_position", over > tol.bound_atol, np.degrees(over), t, "deg",
            lambda leg, f, w, a: (
                f"joint position: joint {leg} reaches {math.degrees(w_th[w, leg - 1]):.4g} deg, {a:.3g} deg "
                f"outside its range [{math.degrees(lo[leg - 1]):g}, {math.degrees(hi[leg - 1]):g}] deg, "
                f"first at {_t(t[f])}, worst at {_t(t[w])}."),
        )

    # -- velocity, acceleration, jerk -------------------------------------------------------------
    vmax = np.array(lim.max_velocity_rad_s)
    amax = np.array(lim.max_acceleration_rad_s2)
    jmax = np.array(lim.max_jerk_rad_s3)
    thu = _unwrap(th)
    v_given = arrays.get("dtheta_rad_s")
    a_given = arrays.get("ddtheta_rad_s2")
    j_given = arrays.get("jerk_rad_s3")
    t_mid = (t[1:] + t[:-1]) / 2 if n > 1 else t[:0]

    # velocity: at the samples (given) or per interval (mean value over it)
    if v_given is not None:
        vel, t_vel = v_given, t
    else:
        vel, t_vel = np.diff(thu, axis=0) / dt[:, None], t_mid
    # acceleration
    if a_given is not None:
        acc, t_acc = a_given, t
    elif v_given is not None:
        acc, t_acc = np.diff(v_given, axis=0) / dt[:, None], t_mid
    else:
        acc, t_acc = (_dd2(thu, t), t[1:-1]) if n > 2 else (np.zeros((0, 3)), t[:0])
    # jerk (given jerk is checked as well as the differences of the acceleration)
    if a_given is not None:
        jerk, t_jerk = np.diff(a_given, axis=0) / dt[:, None], t_mid
    elif v_given is not None:
        jerk, t_jerk = (_dd2(v_given, t), t[1:-1]) if n > 2 else (np.zeros((0, 3)), t[:0])
    else:
        jerk, t_jerk = (_dd3(thu, t), (t[3:] + t[:-3]) / 2) if n > 3 else (np.zeros((0, 3)), t[:0])
    if j_given is not None:
        jerk = np.concatenate([jerk, j_given])
        t_jerk = np.concatenate([t_jerk, t])
    derivatives = ", ".join(
        f"{what} {'given' if g is not None else 'finite differences'}"
        for what, g in (("velocity", v_given), ("acceleration", a_given))
    )

    def limit_check(name: str, x: np.ndarray, tx: np.ndarray, bound: np.ndarray, unit: str) -> np.ndarray:
        ax = np.abs(x)
        out.per_leg(
            name, ax > bound * (1.0 + tol.limit_rtol), np.degrees(ax - bound), tx, unit,
            lambda leg, f, w, a: (
                f"{name} limit: joint {leg} reaches {math.degrees(ax[w, leg - 1]):.4g} {unit}, {a:.3g} {unit} "
                f"({100 * a / math.degrees(bound[leg - 1]):.3g}%) over its {math.degrees(bound[leg - 1]):.4g} {unit} "
                f"limit, first at {_t(tx[f])}, worst at {_t(tx[w])}."),
        )
        return _peak(x) / bound

    v_ratio = limit_check("velocity", vel, t_vel, vmax, "deg/s")
    a_ratio = limit_check("acceleration", acc, t_acc, amax, "deg/s^2")
    j_ratio = limit_check("jerk", jerk, t_jerk, jmax, "deg/s^3")

    # jerk bound for the quadrature error: the limit, or the observed peak if larger
    j_eff = np.maximum(jmax, _peak(jerk))
    if v_given is not None and n > 1:
        # theta[k+1] - theta[k] vs trapezoid of v; error <= J dt^3 / 12
        err = np.abs(np.diff(thu, axis=0) - (v_given[1:] + v_given[:-1]) / 2 * dt[:, None])
        allow = j_eff * (dt[:, None] ** 3) / 12 * 1.5 + tol.consistency_position_rad
        out.per_leg(
            "velocity_consistency", err > allow, np.degrees(err), t[:-1], "deg",
            lambda leg, f, w, a: (
                f"velocity consistency: the velocities of joint {leg} do not match its positions, "
                f"their integral misses the position change by {a:.3g} deg "
                f"(allowed {math.degrees(allow[w, leg - 1]):.2g} deg) between {_t(t[w])} and the next "
                f"sample, first at {_t(t[f])}."),
        )
    if a_given is not None and n > 1:
        if v_given is not None:
            # v[k+1] - v[k] vs trapezoid of a; error <= J dt^2 / 4 (jerk may jump)
            err = np.abs(np.diff(v_given, axis=0) - (a_given[1:] + a_given[:-1]) / 2 * dt[:, None])
            allow = j_eff * (dt[:, None] ** 2) / 4 * 1.5 + tol.consistency_velocity_rad_s
            t_err = t[:-1]
        elif n > 2:
            # 2 * second divided difference = a(xi) for some xi in [t[k-1], t[k+1]]
            err = np.abs(_dd2(thu, t) - a_given[1:-1])
            span = np.maximum(dt[1:], dt[:-1])[:, None]
            allow = j_eff * span * 1.5 + 4 * tol.consistency_position_rad / span**2
            t_err = t[1:-1]
        else:
            err = allow = np.zeros((0, 3))
            t_err = t[:0]
        out.per_leg(
            "acceleration_consistency", err > allow, np.degrees(err), t_err, "deg/s",
            lambda leg, f, w, a: (
                f"acceleration consistency: the accelerations of joint {leg} do not match its "
                f"{'velocities' if v_given is not None else 'positions'} (off by {a:.3g} "
                f"{'deg/s' if v_given is not None else 'deg/s^2'}) near {_t(t_err[w])}, first at {_t(t_err[f])}."),
        )

    # -- start, goal, rest ----------------------------------------------------------------------
    for what, want, k in (("start", start_q, 0), ("goal", goal_q, n - 1)):
        if want is None:
            continue
        dxy = float(np.max(np.abs(q[k, :2] - want[:2])))
        dphi = abs(math.remainder(float(q[k, 2] - want[2]), 2 * math.pi))
        if dxy > tol.pose_mm or dphi > tol.pose_rad:
            which = "first" if k == 0 else "last"
            out.add(what, f"{what}: the {which} sample ({q[k, 0]:.6g} mm, {q[k, 1]:.6g} mm, "
                    f"{math.degrees(q[k, 2]):.6g} deg) is not the requested {what} ({want[0]:.6g} mm, "
                    f"{want[1]:.6g} mm, {math.degrees(want[2]):.6g} deg): off by {dxy:.3g} mm and "
                    f"{math.degrees(dphi):.3g} deg.", None, max(dxy, dphi * robot.platform_rho_mm), "mm")
    if require_rest and n > 1:
        _check_rest(out, tol, t, dt, thu, v_given, a_given, j_eff)

    violations = tuple(out.items)
    return VerificationReport(
        ok=not violations,
        violations=violations,
        samples=n,
        duration_s=duration,
        mode=mode_txt,
        min_reach_margin_mm=_ro(-_colmax(-margins)),
        min_abs_type2_index=float(np.min(absidx)),
        type2_sign=sign0,
        max_closure_error_mm=float(np.max(abs_closure)),
        peak_velocity_ratio=_ro(v_ratio),
        peak_acceleration_ratio=_ro(a_ratio),
        peak_jerk_ratio=_ro(j_ratio),
        derivatives=derivatives,
    )


def _check_rest(out: _Collector, tol: Tolerances, t: np.ndarray, dt: np.ndarray, thu: np.ndarray,
                v_given: np.ndarray | None, a_given: np.ndarray | None, j_eff: np.ndarray) -> None:
    """Velocity and acceleration zero at both ends (one record per quantity and joint).

    Given values must be within the rest tolerances; values estimated by differences may
    also carry what a jerk-limited start from rest produces within the first interval.
    """
    n = t.shape[0]
    # quantity -> list of (end name, sample index, estimate (3,), allowance (3,))
    found: dict[str, list[tuple[str, int, np.ndarray, np.ndarray]]] = {"velocity": [], "acceleration": []}
    for name, k, sl in (("start", 0, slice(0, 3)), ("end", n - 1, slice(-3, None))):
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
            a = _dd2(th3, t3)[0]
            a_allow = j_eff * (2 * h0 + h1) / 3 * 1.5 + tol.rest_acceleration_rad_s2
        else:
            a, a_allow = np.zeros(3), np.full(3, np.inf)
        found["velocity"].append((name, k, v, v_allow))
        found["acceleration"].append((name, k, a, a_allow))
    for quantity, unit in (("velocity", "deg/s"), ("acceleration", "deg/s^2")):
        for j in range(3):
            bad = [(end, k, float(x[j])) for end, k, x, allow in found[quantity] if abs(x[j]) > allow[j]]
            if not bad:
                continue
            worst = max(abs(b[2]) for b in bad)
            where = " and ".join(f"{math.degrees(b[2]):.3g} {unit} at the {b[0]} ({_t(t[b[1]])})" for b in bad)
            out.add(f"rest_{quantity}", f"rest: joint {j + 1} is not at rest, its {quantity} is {where}.",
                    j + 1, math.degrees(worst), unit)


def check_samples(robot: Robot, samples: Samples, **kw: Any) -> VerificationReport:
    """:func:`verify`, then raise if anything is broken; returns the (valid) report.

    Raises
    ------
    VerificationError
        The trajectory breaks a constraint; ``violations`` lists every reason.
    """
    report = verify(robot, samples, **kw)
    report.raise_if_invalid()
    return report
