"""The independent check of a sampled trajectory (numpy kinematics only, never the NLP).

Every plan is checked here before it is returned: a :class:`~needleplan.samples.Samples`
trajectory passes only when, at every sample,

* the arrays are finite and the time stamps start at 0 and strictly increase;
* every leg closes: the elbow M_i computed from theta_i lies l2 from the platform point P_i;
* every leg stays on one branch (the working mode never changes);
* every reach margin is at least ``robot.planning.reach_margin_mm`` and the type-2 index
  keeps its sign and ``|index| >= robot.planning.type2_min`` (or, for a motion that
  recovers from a start inside them, the recovery rule);
* the joint angles are continuous (never wrapped); their continuous values (when limited),
  velocities, accelerations and jerks respect ``robot.limits``; given velocity and
  acceleration columns agree with the positions;
* the first and last samples equal the requested start and goal, at rest (a stop: the
  last).

The check uses :mod:`needleplan.kinematics` evaluated on numpy arrays, so a mistake in the
planner's CasADi model cannot hide itself. Each check is one function of
:mod:`.checks` returning its :class:`~needleplan.errors.Violation` records, at most one per
(constraint, leg), carrying the worst amount and the first time it happened.

Units: the API takes millimetres, radians and seconds; the messages speak degrees.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import kinematics
from ..errors import InputError, Violation
from ..kinematics import Pose
from ..robot import Robot
from ..samples import Samples
from .checks import (
    Trace,
    check_closure,
    check_consistency,
    check_continuity,
    check_end,
    check_joint_positions,
    check_limits,
    check_reach,
    check_rest,
    check_start_joints,
    check_start_state,
    check_type2,
    check_working_mode,
    column_max,
    peak,
    when,
)
from .report import Tolerances, VerificationReport, readonly


def verify(
    robot: Robot,
    samples: Samples,
    *,
    mode: str | None = None,
    start: Pose | Any | None = None,
    goal: Pose | Any | None = None,
    require_rest: bool | str = True,
    tolerances: Tolerances | None = None,
    recover_start: bool = False,
    type2_side: float | None = None,
    start_theta_rad: Any | None = None,
    limits_scaling: Any | None = None,
    start_state: Samples | None = None,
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
    require_rest : bool or str
        Velocity and acceleration must be zero at the first and last sample (True), at the
        last only (``"end"``, e.g. a stop that starts in motion), or nowhere (False).
    tolerances : Tolerances, optional
        Numerical tolerances; the defaults suit files written by :mod:`needleplan.io`.
    recover_start : bool
        The motion starts inside a margin and recovers: each margin that starts inside it
        must never fall more than a slack (0.01 mm, 1e-4) below its first value and, once
        it clears the required value by that slack, keep the required value (see
        :func:`~needleplan.verification.checks.required_floor`).
    type2_side : float, optional
        +1 or -1: the side of the type-2 singularity the motion must be on.
    start_theta_rad : array_like (3,), optional
        The first sample's joint angles exactly (turns included), e.g. the encoders'.
    limits_scaling : Scaling, optional
        Check the velocity, acceleration and jerk limits multiplied by these factors (a
        plan made with speed scaling).
    start_state : Samples, optional
        A motion that starts moving (a stop): the first sample's joint velocities and
        accelerations must equal this one's first sample's (the state it takes over).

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
    factors = (1.0, 1.0, 1.0)
    if limits_scaling is not None:
        factors = (float(limits_scaling.velocity), float(limits_scaling.acceleration), float(limits_scaling.jerk))
        if not all(0.0 < f <= 1.0 for f in factors):
            raise InputError(f"limits_scaling factors must be in (0, 1], got {factors}")
    if require_rest not in (True, False, "end"):
        raise InputError(f"require_rest must be True, False or 'end', got {require_rest!r}")
    start_th = None
    if start_theta_rad is not None:
        start_th = np.asarray(start_theta_rad, dtype=float)
        if start_th.shape != (3,) or not np.all(np.isfinite(start_th)):
            raise InputError(f"start_theta_rad must be 3 finite angles, got {start_theta_rad!r}")
    start_q = kinematics.as_pose(start, "start") if start is not None else None
    goal_q = kinematics.as_pose(goal, "goal") if goal is not None else None

    def given(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else np.asarray(a, dtype=float)

    tr = Trace(robot, np.asarray(samples.t_s, dtype=float), np.asarray(samples.poses, dtype=float),
               np.asarray(samples.theta_rad, dtype=float), given(samples.dtheta_rad_s),
               given(samples.ddtheta_rad_s2), given(samples.jerk_rad_s3))
    n = tr.n
    duration = float(tr.t[-1]) if n else math.nan
    mode_txt = mode if mode is not None else "???"
    structure = check_structure(tr)
    if structure:
        return VerificationReport(False, tuple(structure), n, duration, mode_txt)
    if want_sign is None:
        want_sign = np.sign(tr.mode_and_closure[0][0])
        mode_txt = "".join("+" if s > 0 else "-" if s < 0 else "?" for s in want_sign)
    violations = [*check_closure(tr, tol), *check_working_mode(tr, want_sign, mode_txt),
                  *check_reach(tr, tol, recover_start), *check_type2(tr, tol, recover_start, type2_side),
                  *check_joint_positions(tr, tol), *check_continuity(tr), *check_limits(tr, tol, factors),
                  *check_consistency(tr, tol)]
    if start_th is not None:
        violations += check_start_joints(tr, tol, start_th)
    if start_state is not None:
        violations += check_start_state(tr, tol, start_state)
    for what, want, k in (("start", start_q, 0), ("goal", goal_q, n - 1)):
        if want is not None:
            violations += check_end(tr, tol, what, want, k)
    if require_rest:
        violations += check_rest(tr, tol, ends=("end",) if require_rest == "end" else ("start", "end"))
    lim, d = robot.limits, tr.derivatives
    derivatives = ", ".join(f"{what} {'given' if g is not None else 'finite differences'}"
                            for what, g in (("velocity", tr.velocity), ("acceleration", tr.acceleration)))
    return VerificationReport(
        ok=not violations,
        violations=tuple(violations),
        samples=n,
        duration_s=duration,
        mode=mode_txt,
        min_reach_margin_mm=readonly(-column_max(-tr.margins)),
        min_abs_type2_index=float(np.min(np.abs(tr.type2))),
        type2_sign=int(np.sign(tr.type2[0])),
        max_closure_error_mm=float(np.max(np.abs(tr.mode_and_closure[1]))),
        peak_velocity_ratio=readonly(peak(d.vel) / np.array(lim.max_velocity_rad_s) / factors[0]),
        peak_acceleration_ratio=readonly(peak(d.acc) / np.array(lim.max_acceleration_rad_s2) / factors[1]),
        peak_jerk_ratio=readonly(peak(d.jerk) / np.array(lim.max_jerk_rad_s3) / factors[2]),
        derivatives=derivatives,
    )


def check_structure(tr: Trace) -> list[Violation]:
    """Finite arrays; time stamps that start at 0 and strictly increase (nothing else is
    checked when this fails)."""
    out: list[Violation] = []
    t, n = tr.t, tr.n
    arrays = {"t_s": t, "poses": tr.q, "theta_rad": tr.theta, "dtheta_rad_s": tr.velocity,
              "ddtheta_rad_s2": tr.acceleration, "jerk_rad_s3": tr.jerk}
    for name, a in arrays.items():
        if a is None:
            continue
        finite = np.isfinite(a)
        if not finite.all():
            row = int(np.argmax(~finite.reshape(n, -1).all(axis=1)))
            out.append(Violation("samples", f"samples: {name} has {int((~finite).sum())} non-finite value(s) "
                                 f"(NaN or inf), first at sample {row}.", None, float((~finite).sum()), "values"))
    if np.isfinite(t[0]) and abs(t[0]) > 1e-12:
        out.append(Violation("samples", f"samples: time must start at 0, the first sample is at "
                             f"{when(float(t[0]))}.", None, abs(float(t[0])), "s"))
    dt = np.diff(t)
    if n > 1 and not np.all(dt > 0):
        k = int(np.argmax(~(dt > 0)))
        out.append(Violation("samples", f"samples: time must strictly increase, sample {k + 1} "
                             f"({when(float(t[k + 1]))}) does not come after sample {k} ({when(float(t[k]))}).",
                             None, float(-np.nanmin(dt)), "s"))
    return out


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
