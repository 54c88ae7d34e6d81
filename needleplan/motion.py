"""A verified motion as the controller runs it, and what it can do to one: run it at another
speed (:func:`retime`) or stop it along its path (:func:`stop`).

:class:`Motion` is what a plan file holds (:mod:`needleplan.plan_file`): the robot, the
timed path in one working mode, the continuous joint angles it starts from and the speed
scaling it keeps. ``Motion.of(plan_result)`` wraps a fresh plan; :func:`retime` and
:func:`stop` return new motions, each checked by the independent verifier before it is
returned. Units: millimetres, radians, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InputError
from .kinematics import Pose
from .path import Path
from .robot import Robot
from .samples import Samples
from .timing import Limits, Scaling, Trajectory, time_parameterize
from .timing.stop import StopModel, stop_along
from .verification import VerificationReport, check_samples

if TYPE_CHECKING:
    from .planning import PlanResult

#: What produced a motion.
KINDS = ("plan", "retime", "stop")


@dataclass(frozen=True, eq=False)
class Motion:
    """A verified, timed motion along a path.

    Attributes
    ----------
    robot : Robot
    trajectory : Trajectory
        The timed path; ``trajectory.theta0_rad`` are the continuous joint angles at t = 0.
    scaling : Scaling
        The speed scaling its limits were met with.
    kind : str
        ``"plan"``, ``"retime"`` or ``"stop"``.
    recover_start : bool
        The path starts inside a margin and keeps the recovery rule (see
        :mod:`needleplan.planning.recovery`).
    type2_side : float or None
        The type-2 side it keeps (+1 or -1) when the mode is the robot's own.
    start_offset_s : float
        Time of the original motion at which this one starts (a stop's instant), s.
    verification : VerificationReport
        The independent check of the motion sampled at ``verify_rate_hz``.
    verify_rate_hz : float
    """

    robot: Robot
    trajectory: Trajectory
    scaling: Scaling
    kind: str
    recover_start: bool
    type2_side: float | None
    start_offset_s: float
    verification: VerificationReport
    verify_rate_hz: float = 1000.0
    _stops: dict[str, StopModel] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def of(cls, result: PlanResult) -> Motion:
        """The motion of a plan (already verified by the planner)."""
        own = result.mode == result.robot_mode
        return cls(result.robot, result.trajectory, result.scaling, "plan", bool(result.recovered),
                   result.robot.assembly.type2_sign if own else None, 0.0, result.verification)

    # -- what plots and outputs read -------------------------------------------------------
    @property
    def mode(self) -> str:
        """Working mode kept throughout."""
        return self.trajectory.mode

    @property
    def path(self) -> Path:
        """The platform path."""
        return self.trajectory.path

    @property
    def duration_s(self) -> float:
        """Duration, s."""
        return self.trajectory.duration_s

    @property
    def start_theta_rad(self) -> np.ndarray:
        """Continuous joint angles at t = 0, shape (3,), rad."""
        return self.trajectory.theta0_rad

    @cached_property
    def _ends(self) -> Samples:
        return self.trajectory.sample(np.array([0.0, self.duration_s]))

    @property
    def start(self) -> Pose:
        """The pose at t = 0."""
        return Pose(*self._ends.poses[0])

    @property
    def goal(self) -> Pose:
        """The pose at the end."""
        return Pose(*self._ends.poses[-1])

    @property
    def robot_mode(self) -> str:
        """The working mode the robot is assembled in."""
        return self.robot.assembly.working_mode

    @property
    def path_length_mm(self) -> float:
        """Length the platform centre travels, mm."""
        return self.path.translation_length_mm()

    def sample(self, t_s: Any) -> Samples:
        """Samples at times ``t_s`` (s); see :meth:`Trajectory.sample`."""
        return self.trajectory.sample(np.asarray(t_s, dtype=float))

    def sample_rate(self, rate_hz: float) -> Samples:
        """Samples at ``rate_hz`` from 0 to the end time (last sample exactly at the end)."""
        return self.trajectory.sample_rate(rate_hz)

    def limits(self) -> Limits:
        """The joint limits it keeps (the robot's, scaled)."""
        return self.scaling.apply(Limits.of_joints(self.robot))

    def stop_model(self) -> StopModel:
        """The shared part of every stop of this motion (built on first use)."""
        if "model" not in self._stops:
            self._stops["model"] = StopModel(self.trajectory, self.limits(), self.verify_rate_hz)
        return self._stops["model"]


def verify_motion(robot: Robot, traj: Trajectory, scaling: Scaling, *, recover_start: bool,
                  type2_side: float | None, moving_start: Samples | None = None,
                  rate_hz: float = 1000.0) -> VerificationReport:
    """The independent check of a motion (raises VerificationError when it fails).

    ``moving_start``: for a stop, the original motion's sample at the stop instant, whose
    pose, joint angles, velocities and accelerations the stop must start with.
    """
    smp = traj.sample_rate(rate_hz)
    kw: dict[str, Any] = {"mode": traj.mode, "limits_scaling": scaling, "recover_start": recover_start,
                          "type2_side": type2_side, "start_theta_rad": traj.theta0_rad}
    if moving_start is not None:
        kw.update(start=moving_start.poses[0], require_rest="end", start_state=moving_start)
    return check_samples(robot, smp, **kw)


def as_motion(m: Motion | PlanResult) -> Motion:
    """A Motion, or the motion of a PlanResult (InputError for anything else)."""
    if isinstance(m, Motion):
        return m
    from .planning import PlanResult

    if isinstance(m, PlanResult):
        return Motion.of(m)
    raise InputError(f"expected a Motion or a PlanResult, got {type(m).__name__}")


def retime(motion: Motion | PlanResult, scaling: Scaling | None = None, *,
           minimum_time: bool | None = None, verify_rate_hz: float = 1000.0) -> Motion:
    """The same path timed again under the robot's limits times ``scaling`` (relative to the
    full limits, not to the motion's own scaling); nothing is re-planned.

    The motion's own law run uniformly slower (or faster) always meets the new limits; for
    a scaling that is a pure time scaling of the old one (0.5 / 0.25 / 0.125 from full
    speed: twice the duration, exactly) that is the answer, otherwise the path is also
    timed afresh under the new limits and the faster kept.

    Raises
    ------
    InputError
        Not a motion, or a stop (a stop starts in motion; retime the plan it stopped).
    VerificationError
        The re-timed motion fails the independent check (never expected).
    """
    m = as_motion(motion)
    if m.kind == "stop":
        raise InputError("a stop starts in motion and cannot be re-timed; re-time the plan it stops")
    sc = Scaling() if scaling is None else scaling
    if not isinstance(sc, Scaling):
        raise InputError(f"scaling must be a Scaling, got {type(sc).__name__}")
    # the motion's own law run c times slower meets the new limits exactly when
    # c >= (old/new), (old/new)**(1/2), (old/new)**(1/3) for velocity, acceleration, jerk
    old = m.scaling
    c = max(old.velocity / sc.velocity, math.sqrt(old.acceleration / sc.acceleration),
            math.cbrt(old.jerk / sc.jerk))
    best = m.trajectory if m.duration_s == 0.0 else replace(m.trajectory, law=m.trajectory.law.slowed(c))
    uniform = all(abs(o / (n * c ** k) - 1.0) <= 1e-9 for o, n, k in (
        (old.velocity, sc.velocity, 1), (old.acceleration, sc.acceleration, 2), (old.jerk, sc.jerk, 3)))
    if not uniform:
        timing = time_parameterize(m.robot, m.path, m.mode, check_rate_hz=verify_rate_hz,
                                   minimum_time=minimum_time, start_theta_rad=m.trajectory.theta0_rad, scaling=sc)
        if timing.duration_s < best.duration_s:
            best = timing.trajectory
    rep = verify_motion(m.robot, best, sc, recover_start=m.recover_start, type2_side=m.type2_side,
                        rate_hz=verify_rate_hz)
    return Motion(m.robot, best, sc, "retime", m.recover_start, m.type2_side, 0.0, rep, verify_rate_hz)


def stop(motion: Motion | PlanResult, at_s: float, *, verify_rate_hz: float = 1000.0) -> Motion:
    """The fastest jerk-limited stop along the motion's path from its state at ``at_s``
    (position, velocity and acceleration continuous), ending at rest, under the motion's
    own (scaled) limits (:func:`needleplan.timing.stop.stop_along`).

    The returned motion's time starts at the stop instant (``start_offset_s`` says when that
    was in the original).

    Raises
    ------
    InputError
        ``at_s`` not a finite number within [0, duration].
    VerificationError
        The stop fails the independent check (never expected).
    """
    m = as_motion(motion)
    if isinstance(at_s, bool) or not isinstance(at_s, int | float) or not math.isfinite(float(at_s)):
        raise InputError(f"the stop time must be a finite number of seconds, got {at_s!r}")
    t = float(at_s)
    if not -1e-12 <= t <= m.duration_s + 1e-12:
        raise InputError(f"the stop time {t:g} s is outside the motion (0 to {m.duration_s:.6g} s)")
    t = min(max(t, 0.0), m.duration_s)
    model = m.stop_model()
    st = stop_along(m.trajectory, t, model=model)
    here = m.trajectory.sample(np.array([t]))
    here = Samples(here.t_s * 0.0, here.poses, model.theta_at(t)[None, :] if t > 0 else m.start_theta_rad[None, :],
                   here.dtheta_rad_s, here.ddtheta_rad_s2, here.jerk_rad_s3)
    rep = verify_motion(m.robot, st.trajectory, m.scaling, recover_start=m.recover_start,
                        type2_side=m.type2_side, moving_start=here, rate_hz=verify_rate_hz)
    return Motion(m.robot, st.trajectory, m.scaling, "stop", m.recover_start, m.type2_side,
                  m.start_offset_s + t, rep, verify_rate_hz)
