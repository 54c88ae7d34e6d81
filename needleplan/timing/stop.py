"""The fastest jerk-limited stop along a timed path, from its state at some instant.

A controller that must halt a running motion keeps the platform on its path: the timing
parameter w brakes from its state (w0, w_dot0, w_ddot0) at the stop instant to rest, with
position, velocity and acceleration continuous. In w the braking is the time-optimal
jerk-limited profile to zero speed (:func:`braking_law`): the acceleration goes from its
start value to ``-A`` at jerk ``J``, holds, and returns to zero as the speed reaches zero
(no hold when the speed is too low for it).

``A`` and ``J`` start from the worst-case bounds of the stopping stretch (the largest joint
derivatives along it, as for a ruckig section), then a few rounds rescale them towards the
share of the limits the stop really uses (estimated from the grid derivatives). The
fastest estimated stop is checked exactly (the certify step's check,
:func:`~needleplan.timing.certification.check`; a stop cannot be slowed down uniformly, that
would break the continuity at its start, so an excess shrinks its bounds instead). When no
stop passes, or braking would run past the path's end, the rest of the original motion is
the stop (it ends at rest and was certified). Units: seconds and w.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import kinematics as kin
from .certification import check, estimate_times, grid_in_w, ratios_on_grid
from .derivatives import Limits, TimingProblem
from .law import TimeLaw
from .pieces import piece_state
from .sections import section_limits
from .trajectory import Trajectory

#: Rounds of rescaling (A, J) towards the limit share the stop uses (estimated), the share
#: aimed at, the largest estimate accepted, and when the rescaling has settled.
ROUNDS = 6
TARGET = 0.98
ACCEPT = 0.995
SETTLED = 0.01
#: Exact checks of the chosen stop (each failure shrinks its bounds by what it exceeded).
CHECKS = 3


@dataclass(frozen=True, eq=False)
class Stop:
    """A stop along a timed path.

    Attributes
    ----------
    trajectory : Trajectory
        From the state at the stop instant (t = 0 here) to rest, on the same path.
    at_s : float
        The stop instant in the original motion's time, s.
    how : str
        ``"braking"`` (the braking profile) or ``"rest of the motion"``.
    """

    trajectory: Trajectory
    at_s: float
    how: str

    @property
    def duration_s(self) -> float:
        """Time from the stop instant to rest, s."""
        return self.trajectory.duration_s


def braking_law(w0: float, v0: float, a0: float, acc: float, jerk: float) -> TimeLaw:
    """The time-optimal profile of w from (w0, v0 >= 0, a0) to zero speed and acceleration
    with |w_ddot| <= max(acc, -a0) and |w_dddot| = jerk: one to three constant-jerk pieces.

    Raises
    ------
    ValueError
        The state cannot be stopped without reversing (decelerating so hard that even
        jerk ``jerk`` would take the speed below zero).
    """
    if v0 < 0.0 or acc <= 0.0 or jerk <= 0.0:
        raise ValueError("braking needs v0 >= 0 and positive bounds")
    if v0 == 0.0 and a0 == 0.0:
        return TimeLaw(np.zeros(1), np.array([w0]), np.zeros(1), np.zeros(1), np.zeros(1), 0.0, w0)
    lo = -max(acc, -a0)
    # the lowest acceleration a1 <= 0: with no hold, v0 + (a0**2 - a1**2) / (2J) - a1**2 / (2J) = 0
    # when ramping down from a0 (a1 <= a0); ramping up (a1 > a0) leaves v0 = a0**2 / (2J)
    if a0 < 0.0 and v0 < a0 * a0 / (2.0 * jerk) * (1.0 - 1e-12):
        raise ValueError("the state decelerates too hard to stop without reversing at this jerk")
    a1 = -math.sqrt(max(jerk * v0 + 0.5 * a0 * a0, 0.0))
    if a1 > a0:                               # already decelerating: ramp the acceleration up
        a1 = a0
    hold = 0.0
    if a1 < lo:                               # a hold at the bound
        a1 = lo
        dv1 = (a0 + a1) / 2.0 * abs(a1 - a0) / jerk
        dv3 = -a1 * a1 / (2.0 * jerk)
        hold = max(-(v0 + dv1 + dv3) / a1, 0.0)
    durations = [abs(a1 - a0) / jerk, hold, -a1 / jerk]
    jerks = [math.copysign(jerk, a1 - a0) if a1 != a0 else 0.0, 0.0, jerk]
    t0, w, v, a = [], [], [], []
    t, ws, vs, as_ = 0.0, w0, v0, a0
    for dt, j in zip(durations, jerks, strict=True):
        if dt <= 0.0:
            continue
        t0.append(t)
        w.append(ws)
        v.append(vs)
        a.append(as_)
        wn, vn, an = piece_state(np.array(ws), np.array(vs), np.array(as_), np.array(j), np.array(dt))
        t, ws, vs, as_ = t + dt, float(wn), max(float(vn), 0.0), float(an)
    keep = [j for dt, j in zip(durations, jerks, strict=True) if dt > 0.0]
    return TimeLaw(np.array(t0), np.array(w), np.array(v), np.array(a), np.array(keep), t, ws)


class StopModel:
    """What every stop of one trajectory shares (built once, reused by :func:`stop_along`).

    Parameters
    ----------
    traj : Trajectory
    limits : Limits, optional
        The joint limits to keep (default the robot's).
    check_rate_hz : float
        Rate of the exact check.
    """

    def __init__(self, traj: Trajectory, limits: Limits | None = None, check_rate_hz: float = 1000.0) -> None:
        self.traj = traj
        self.problem = TimingProblem.create(traj.robot, traj.path, traj.mode, limits=limits,
                                            check_rate_hz=check_rate_hz)

    @cached_property
    def grid(self) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """w and the joints' derivatives in w on the sided grid (:func:`grid_in_w`)."""
        return grid_in_w(self.problem, self.traj.reparam)

    @cached_property
    def _turns(self) -> tuple[np.ndarray, np.ndarray]:
        """The path parameter on the grid and the continuous joint angles there, counted
        from the trajectory's start."""
        u = self.problem.grid.u
        th = np.unwrap(kin.joint_angles(self.traj.robot, self.traj.path.evaluate(u), self.traj.mode), axis=0)
        return u, th + (self.traj.theta0_rad - th[0])

    def theta_at(self, t_s: float) -> np.ndarray:
        """The trajectory's continuous joint angles at time ``t_s``, shape (3,) (its IK,
        counted in turns from the nearest grid point)."""
        u = float(self.traj.parameter(np.array([t_s]))[0][0])
        th = kin.joint_angles(self.traj.robot, self.traj.path.evaluate(np.array([u]))[0], self.traj.mode)
        gu, gth = self._turns
        near = gth[int(np.argmin(np.abs(gu - u)))]
        return near + np.remainder(th - near + np.pi, 2 * np.pi) - np.pi

    def bounds(self, w_lo: float, w_hi: float, v_peak: float) -> tuple[float, float]:
        """Worst-case (A, J) in w over [w_lo, w_hi] (and the grid points either side) for
        speeds up to ``v_peak``."""
        w, e = self.grid
        k0 = max(int(np.searchsorted(w, w_lo, side="right")) - 1, 0)
        k1 = min(int(np.searchsorted(w, w_hi, side="left")) + 1, w.size)
        a, b, c = (np.max(np.abs(x[k0:k1]), axis=0, keepdims=True) * 1.02 + 1e-12 for x in e)
        return section_limits(self.problem.limits, v_peak, a, b, c, 1.0)

    def estimate(self, law: TimeLaw) -> np.ndarray:
        """Peak velocity, acceleration and jerk ratios of a stop law, estimated, shape (3,)."""
        w, e = self.grid
        return np.max(ratios_on_grid(w, e, self.problem.bound, law, estimate_times(law)), axis=1)


def stop_along(traj: Trajectory, at_s: float, limits: Limits | None = None,
               check_rate_hz: float = 1000.0, model: StopModel | None = None) -> Stop:
    """The fastest certified stop of ``traj`` from its state at ``at_s``.

    Parameters
    ----------
    traj : Trajectory
        A timed motion (its law from rest to rest).
    at_s : float
        Stop instant, s, in [0, duration].
    limits : Limits, optional
        The joint limits to keep (default the robot's; a scaled plan's scaled ones).
    check_rate_hz : float
        Rate of the exact check.
    model : StopModel, optional
        Built for ``traj`` (and these limits and rate) once, to reuse for several stops.

    Returns
    -------
    Stop
    """
    duration = traj.duration_s
    t = min(max(float(at_s), 0.0), duration)
    w0, v0, a0, _ = (float(x[0]) for x in traj.law.evaluate(np.array([t])))
    model = StopModel(traj, limits, check_rate_hz) if model is None else model
    problem = model.problem
    theta0 = model.theta_at(t) if t > 0.0 else traj.theta0_rad
    rest = _rest_of(traj, t, theta0)
    if v0 <= 0.0 and a0 == 0.0:
        return Stop(_with_law(traj, braking_law(w0, 0.0, 0.0, 1.0, 1.0), theta0), t, "braking")
    w_end = traj.law.w_end
    # worst-case bounds over the rest of the path, then over the first stop's own stretch
    acc, jerk = model.bounds(w0, w_end, v0)
    law = _braking(w0, v0, a0, acc, jerk)
    if law is not None and law.w_end <= w_end:
        acc, jerk = model.bounds(w0, law.w_end, max(float(np.max(law.v0)), v0))
    # rescale towards the share of the limits used, on estimates; then check exactly
    best: tuple[TimeLaw, float, float] | None = None
    for _ in range(ROUNDS):
        law = _braking(w0, v0, a0, acc, jerk)
        if law is None or law.w_end > w_end:
            break
        ratio = model.estimate(law)
        if float(np.max(ratio)) <= ACCEPT and (best is None or law.duration_s < best[0].duration_s):
            best = (law, acc, jerk)
        ga, gj = _growth(float(ratio[1])), _growth(float(ratio[2]))
        if max(abs(ga - 1.0), abs(gj - 1.0)) < SETTLED:
            break
        acc, jerk = acc * ga, jerk * gj
    for _ in range(CHECKS if best is not None else 0):
        assert best is not None
        law, acc, jerk = best
        cand = _with_law(traj, law, theta0)
        _, _, ratio = check(problem, cand.reparam, law, theta0)
        if float(np.max(ratio)) <= 1.0:
            if law.duration_s < rest.duration_s:
                return Stop(cand, t, "braking")
            break
        acc, jerk = acc * min(1.0, 0.995 / float(ratio[1])), jerk * min(1.0, 0.995 / float(ratio[2]))
        shrunk = _braking(w0, v0, a0, acc, jerk)
        if shrunk is None or shrunk.w_end > w_end:
            break
        best = (shrunk, acc, jerk)
    return Stop(rest, t, "rest of the motion")


def _braking(w0: float, v0: float, a0: float, acc: float, jerk: float) -> TimeLaw | None:
    """:func:`braking_law`, or None for bounds that are not positive and finite or a state
    it cannot stop."""
    if not (acc > 0.0 and jerk > 0.0 and math.isfinite(acc) and math.isfinite(jerk)):
        return None
    try:
        return braking_law(w0, v0, a0, acc, jerk)
    except ValueError:
        return None


def _growth(ratio: float) -> float:
    """Rescale factor of a bound whose peak use is ``ratio`` of its limit: towards
    ``TARGET``, damped upwards (use grows faster than the bound)."""
    g = TARGET / max(ratio, 1e-6)
    return g ** 0.5 if g > 1.0 else g


def _with_law(traj: Trajectory, law: TimeLaw, theta0: np.ndarray) -> Trajectory:
    return Trajectory(traj.robot, traj.path, traj.mode, traj.reparam, law, theta0)


def _rest_of(traj: Trajectory, t: float, theta0: np.ndarray) -> Trajectory:
    """The original motion from ``t`` on, as a law starting at 0."""
    law = traj.law
    k = int(law.piece_index(np.array([t]))[0])
    dt = t - float(law.t0_s[k])
    w, v, a = piece_state(law.w0[k:k + 1], law.v0[k:k + 1], law.a0[k:k + 1], law.jerk[k:k + 1], np.array([dt]))
    t0 = np.concatenate([[0.0], law.t0_s[k + 1:] - t])
    rest = TimeLaw(t0, np.concatenate([w, law.w0[k + 1:]]), np.concatenate([v, law.v0[k + 1:]]),
                   np.concatenate([a, law.a0[k + 1:]]), law.jerk[k:].copy(), law.duration_s - t, law.w_end)
    return _with_law(traj, rest, theta0)
