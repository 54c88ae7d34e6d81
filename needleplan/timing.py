"""Time parameterisation of a planned path with ruckig, and the resulting trajectory.

The platform follows the path exactly; only its speed along the path is chosen. ruckig
(offline state-to-state calculation only, never its cloud-backed intermediate waypoints)
time-parameterises the one-dimensional path parameter u in sections:

1. On a dense grid in u the joint derivatives theta'(u), theta''(u), theta'''(u) are
   evaluated (:func:`path_joint_derivatives`). With ``theta_dot = theta' u_dot``,
   ``theta_ddot = theta'' u_dot**2 + theta' u_ddot`` and
   ``theta_dddot = theta''' u_dot**3 + 3 theta'' u_dot u_ddot + theta' u_dddot``, bounds
   (V, A, J) on |u_dot|, |u_ddot|, |u_dddot| that respect every joint's velocity,
   acceleration and jerk limit follow at each grid point (:func:`parameter_limits`).
   The path parameter is first mapped to a timing parameter w(u) in which the bound on the
   speed is nearly uniform; two maps are tried (steps 2-3 in each) and the one with the
   faster first law is kept (:func:`_reparam_candidate`). Steps 2-5 work in w.
2. The grid is cut into sections with the smallest bounds of their points. Section
   boundaries are crossed at a constant speed (zero path acceleration); a backward and a
   forward pass choose the largest boundary speeds from which the neighbouring sections
   can still be reached, and sections whose boundary is not at cruise speed are merged so
   that no acceleration phase is cut in two.
3. ruckig computes the time-optimal jerk-limited motion of u through each section: the
   first law.
4. A section's bounds are worst cases over the section, so the motion usually stays well
   below the joint limits. A few rounds estimate each section's peak use of the velocity
   and of the acceleration/jerk limits from the grid derivatives and rescale its bounds
   towards 98 % of each (:func:`_grow_sections`); the fastest law estimated below 99.5 %
   is kept.
5. The sampled joint trajectory is checked against the limits with the exact chain rule,
   at the check rate and also at both ends and the middle of every constant-jerk piece
   and on both sides of every knot of the path (:func:`_check`): a short piece, or the
   stretch between a knot and the next sample, could otherwise exceed a limit between two
   samples. A section that exceeds a limit (possible between grid points) has its bounds
   scaled down and the time law is recomputed. Only a law that passes this check is
   returned.

Short moves take another way after step 3 (:func:`_minimum_time`): those whose timing
parameter ends at most ``REFINE_MAX_W_S`` (they would take at most that long at their speed
bound all along), or every move with ``minimum_time=True``. Each ruckig section runs with
the bounds of its tightest point and meets its neighbours at zero path acceleration, which
costs most where the start and stop phases are the whole move. So the first law starts a
minimum-time NLP (:mod:`needleplan.jerk_nlp`) whose constant-jerk pieces join at nodes in
w, with the limits at every node; the result is checked as in step 5, its excess removed by
tightening nodes or running it slower. Where the NLP fails, its law is not faster than the
first law or it still exceeds a limit after ``REFINE_SLOW_ROUNDS``, steps 4-5 follow from
the first law.

Units: radians and seconds; the path parameter u is dimensionless (one unit per knot span).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np

from . import kinematics as kin
from .errors import PlanningFailedError
from .jerk_nlp import DT_MIN, MinimumTimeFailed, MotionAtNodes, NodeDerivatives, minimum_time_nlp
from .jerk_pieces import chain_rule3, piece_state
from .path import DEGREE, Path, basis_matrix, span_coefficients, span_eval
from .robot import Robot
from .samples import Samples, sample_times

SAFETY = 0.97           # fraction of each joint limit the time law plans for
GRID_PER_SPAN = 48      # dense grid for the derivative bounds
_H_U = 1e-4             # finite-difference step in u for theta'' and theta'''
REPARAM_PER_SPAN = 1
SMOOTH_MIN_P = 6.0      # exponent of the smooth minimum of the speed caps
CRUISE_FLATTEN = 0.01   # a section bound within this of its boundary speeds is a cruise
SPEED_FRACTIONS = (1.0, 0.8, 0.6, 0.45, 0.3)  # speed bounds tried per section (of the largest)
SECTIONS_PER_SPAN = 0.5  # timing sections per knot span of the path
MIN_SECTIONS = 2        # a start and a stop section at least
REPARAM_ACCEL_SHARE = 0.4  # share of the acceleration budget the map w(u) may use
GROW_ROUNDS = 5         # rounds of rescaling sections to the limit share they use
GROW_TARGET = 0.98      # peak limit ratio a rescaled section aims for
GROW_ACCEPT = 0.995     # largest estimated peak ratio of a law kept for the exact check
GROW_GAIN = 0.5         # damping of upward rescaling (usage grows faster than the scale)
GROW_MAX = 2.0          # largest scale of a section's worst-case limits
GROW_SETTLED = 0.01     # rescaling stops when no factor differs from 1 by more than this
GROW_RATE_HZ = 250.0    # sampling rate of the usage estimate
CRUISE_SHARE = 0.5      # share of the acceleration and jerk budgets the cruise speed may use
REFINE_MAX_W_S = 1.0    # moves refined by default: at most this long at their speed bound
REFINE_PIECES = 30      # pieces of the minimum-time NLP (the path's knots among its nodes)
REFINE_SHARE = 0.995    # share of each limit the NLP plans for at its nodes
REFINE_TIGHTEN = 1.03   # exact limit ratio above which nodes are tightened and the NLP solved again
REFINE_SLOW_ROUNDS = 3  # rounds of slowing the refined law down to the exact limits
KNOT_OFFSET = 2 * _H_U  # one-sided derivatives at a knot, clear of the difference stencil


# ---------------------------------------------------------------------------------------
# Joint derivatives along the path
# ---------------------------------------------------------------------------------------
def chain3(d1: np.ndarray, d2: np.ndarray, d3: np.ndarray, s1: np.ndarray, s2: np.ndarray,
           s3: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`needleplan.jerk_pieces.chain_rule3` for arrays: the d's may carry a trailing
    coordinate axis, shape (G, m), against s's of shape (G,)."""
    if np.ndim(d1) > np.ndim(s1):
        s1, s2, s3 = s1[:, None], s2[:, None], s3[:, None]
    return chain_rule3(d1, d2, d3, s1, s2, s3)


def path_joint_derivatives(robot: Robot, path: Path, u: np.ndarray, mode: str) -> tuple[np.ndarray, ...]:
    """theta and its first three derivatives in u at parameters u, each (G, 3).

    The first derivative is exact, ``-B^-1 A q'(u)``; the second and third are central
    differences of it with step 1e-4: theta'' to ~1e-8 and theta''' to ~1e-6 of their largest
    values, where rounding dominates (on the seed path, against steps 2e-4 and 1e-3). At a
    knot, where the third derivative jumps, it is the average of its two one-sided values.
    """
    u = np.asarray(u, dtype=float)
    h = _H_U
    uc = np.clip(u, h, path.spans - h)
    ends = np.flatnonzero(uc != u)              # within h of an end: the stencil is shifted
    uu = np.concatenate([u, uc - h, uc + h, uc[ends]])
    theta, d1 = kin.joint_velocities(robot, path.evaluate(uu), path.evaluate(uu, 1), mode)
    n = u.size
    at_u, lo, hi = d1[:n], d1[n: 2 * n], d1[2 * n: 3 * n]
    mid = at_u.copy()
    mid[ends] = d1[3 * n:]
    d3 = (hi - 2.0 * mid + lo) / (h * h)
    d2 = (hi - lo) / (2.0 * h) + d3 * (u - uc)[:, None]
    return theta[: u.size], at_u, d2, d3


@dataclass(frozen=True)
class Limits:
    """Symmetric bounds on the first three time derivatives of m coordinates.

    Attributes
    ----------
    velocity, acceleration, jerk : ndarray, shape (m,)
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @classmethod
    def of_joints(cls, robot: Robot) -> Limits:
        """The robot's active-joint limits (rad/s, rad/s**2, rad/s**3)."""
        lim = robot.limits
        return cls(np.asarray(lim.max_velocity_rad_s), np.asarray(lim.max_acceleration_rad_s2),
                   np.asarray(lim.max_jerk_rad_s3))

    def concat(self, other: Limits) -> Limits:
        return Limits(np.concatenate([self.velocity, other.velocity]),
                      np.concatenate([self.acceleration, other.acceleration]),
                      np.concatenate([self.jerk, other.jerk]))

    def stacked(self) -> np.ndarray:
        """Shape (3, m): velocity, acceleration, jerk rows."""
        return np.stack([self.velocity, self.acceleration, self.jerk])


@dataclass(frozen=True)
class ExtraCoordinate:
    """A coordinate along the path with limits of its own (e.g. the needle tip's travel).

    Attributes
    ----------
    name : str
    derivatives : callable
        ``u (G,) -> (d1, d2, d3)``: first three derivatives in u, each shape (G,).
    limits : Limits
        Bounds with m = 1 (units of the coordinate per s, s**2, s**3).
    """

    name: str
    derivatives: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
    limits: Limits


def parameter_limits(limits: Limits, d1: np.ndarray, d2: np.ndarray, d3: np.ndarray,
                     scale: float = 1.0, velocity_only: bool = False, smooth: bool = True) -> np.ndarray:
    """Bound on |u_dot| per grid point, shape (G,), from coordinate derivatives (G, m).

    The cruise speed may use ``CRUISE_SHARE`` of each acceleration and jerk budget for the
    path-curvature terms; the rest is left for speeding up and slowing down.
    """
    v = SAFETY * scale * limits.velocity
    acc = SAFETY * scale * limits.acceleration
    jerk = SAFETY * scale * limits.jerk
    tiny = 1e-12
    a = np.maximum(np.abs(d1), tiny)
    b = np.maximum(np.abs(d2), tiny)
    c = np.maximum(np.abs(d3), tiny)
    caps = v / a if velocity_only else \
        np.concatenate([v / a, np.sqrt(CRUISE_SHARE * acc / b), np.cbrt(CRUISE_SHARE * jerk / c)], axis=1)
    # A smooth minimum (p-norm; below the true minimum): where the binding cap switches,
    # a kink in the bound would become a jerk spike after reparameterisation.
    m = np.min(caps, axis=1, keepdims=True)
    if not smooth:
        return m[:, 0]
    return m[:, 0] * np.sum((m / caps) ** SMOOTH_MIN_P, axis=1) ** (-1.0 / SMOOTH_MIN_P)


def _section_limits(limits: Limits, vel: float, a: np.ndarray, b: np.ndarray, c: np.ndarray,
                    scale: float) -> tuple[float, float]:
    """Largest (A, J) for a section whose speed is at most ``vel`` (a, b, c: (P, m))."""
    acc = SAFETY * scale * limits.acceleration
    jerk = SAFETY * scale * limits.jerk
    spare_jerk = jerk - c * vel ** 3
    amax = np.min(np.minimum((acc - b * vel ** 2) / a, 0.5 * spare_jerk / (3.0 * b * vel)))
    jmax = np.min((spare_jerk - 3.0 * b * vel * amax) / a)
    return float(amax), float(jmax)


# ---------------------------------------------------------------------------------------
# Reparameterisation u(w) that makes the speed bound nearly uniform
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Reparam:
    """A smooth monotone map w(u) (a clamped cubic B-spline in u) and its inverse.

    w approximates "time along the path at the speed bound": dw/du ~ 1 / V(u). In w the
    bound on the parameter speed is nearly constant, so one jerk-limited profile in w runs
    close to every joint's limit along the whole path instead of at the slowest point.

    Attributes
    ----------
    ctrl : ndarray, shape (n,)
        Control values of w(u), increasing, ``ctrl[0] = 0``.
    u_end : float
        End of the path parameter.
    """

    ctrl: np.ndarray
    u_end: float

    @property
    def _scale(self) -> float:
        return (self.ctrl.size - DEGREE) / self.u_end

    def w(self, u: np.ndarray, deriv: int = 0) -> np.ndarray:
        """w or its ``deriv``-th derivative in u at parameters ``u``."""
        x = np.atleast_1d(np.asarray(u, dtype=float)) * self._scale
        return span_eval(self._coefficients, x, deriv)[:, 0] * self._scale ** deriv

    @cached_property
    def _coefficients(self) -> np.ndarray:
        return span_coefficients(self.ctrl[:, None])

    @property
    def w_end(self) -> float:
        return float(self.ctrl[-1])

    @cached_property
    def _table(self) -> tuple[np.ndarray, np.ndarray]:
        u = np.linspace(0.0, self.u_end, 64 * (self.ctrl.size - DEGREE) + 1)
        return u, self.w(u)

    def invert(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """u(w) and du/dw, d2u/dw2, d3u/dw3 at ``w`` (table lookup, then Newton)."""
        wq = np.clip(np.asarray(w, dtype=float), 0.0, self.w_end)
        tu, tw = self._table
        u = np.interp(wq, tw, tu)
        for _ in range(2):   # from the 64-per-span table, two steps reach ~1e-15
            u = np.clip(u - (self.w(u) - wq) / self.w(u, 1), 0.0, self.u_end)
        uw, uww, uwww = self.inverse_derivatives(u)
        u = np.where(wq >= self.w_end, self.u_end, np.where(wq <= 0.0, 0.0, u))
        return u, uw, uww, uwww

    def inverse_derivatives(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """du/dw, d2u/dw2, d3u/dw3 of the inverse map at parameters ``u``, each (G,)."""
        w1, w2, w3 = self.w(u, 1), self.w(u, 2), self.w(u, 3)
        uw = 1.0 / w1
        return uw, -w2 * uw ** 3, (3.0 * w2 * w2 - w1 * w3) * uw ** 5


def acceleration_feasible(u: np.ndarray, speed_cap: np.ndarray, accel_cap: np.ndarray) -> np.ndarray:
    """The largest speed profile under ``speed_cap`` whose changes ``accel_cap`` allows.

    Forward and backward passes on ``v**2`` (``d(v**2)/du <= 2 a``), without stopping at
    the ends (ruckig starts and stops the motion): where the cap dips, the profile slows
    down ahead of the dip and speeds up after it, as a time-optimal motion would.
    """
    # v2[k] = min(cap2[k], v2[k-1] + s[k-1]) unrolls to min_j<=k (cap2[j] - S[j]) + S[k]
    # with S the running sum of s: a running minimum (and the same backwards).
    step = 2.0 * accel_cap[:-1] * np.diff(u)
    s_fwd = np.concatenate([[0.0], np.cumsum(step)])
    v2 = s_fwd + np.minimum.accumulate(speed_cap ** 2 - s_fwd)
    s_bwd = np.concatenate([np.cumsum(step[::-1])[::-1], [0.0]])
    v2 = s_bwd + np.minimum.accumulate((v2 - s_bwd)[::-1])[::-1]
    return np.sqrt(v2)


def fit_reparam(u: np.ndarray, speed_bound: np.ndarray, spans: int) -> Reparam:
    """Least-squares fit of w(u) to the integral of 1 / speed_bound (grid ``u``)."""
    inv = 1.0 / speed_bound
    target = np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * np.diff(u))])
    n = max(int(round(REPARAM_PER_SPAN * spans)), 1) + DEGREE
    x = u * (n - DEGREE) / u[-1]
    bm = basis_matrix(n, x)
    # clamped: ctrl[0] = w(0) = 0 exactly; solve for the rest
    ctrl_rest, *_ = np.linalg.lstsq(bm[:, 1:], target, rcond=None)
    ctrl = np.concatenate([[0.0], ctrl_rest])
    if not np.all(np.diff(ctrl) > 1e-9 * ctrl[-1]):
        ctrl = np.linspace(0.0, target[-1], n)        # fall back to a linear map
    return Reparam(ctrl, float(u[-1]))


# ---------------------------------------------------------------------------------------
# Piecewise-constant-jerk time law
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TimeLaw:
    """w(t) as constant-jerk pieces (ruckig's profiles, or the minimum-time NLP's); w is the
    timing parameter (the fields named u hold w).

    Attributes
    ----------
    t0_s, u0, v0, a0, jerk : ndarray, shape (P,)
        Start time, position, velocity, acceleration and the constant jerk of each piece.
    duration_s : float
    u_end : float
        Final parameter value.
    """

    t0_s: np.ndarray
    u0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    jerk: np.ndarray
    duration_s: float
    u_end: float

    @classmethod
    def from_pieces(cls, dt_s: np.ndarray, u0: np.ndarray, v0: np.ndarray, a0: np.ndarray, jerk: np.ndarray,
                    u_end: float) -> TimeLaw:
        """The law of consecutive pieces of durations ``dt_s`` (P,) starting at t = 0."""
        dt = np.asarray(dt_s, dtype=float)
        return cls(np.concatenate([[0.0], np.cumsum(dt)[:-1]]), np.asarray(u0, dtype=float),
                   np.asarray(v0, dtype=float), np.asarray(a0, dtype=float), np.asarray(jerk, dtype=float),
                   float(np.sum(dt)), float(u_end))

    @property
    def piece_durations(self) -> np.ndarray:
        """Duration of each piece, s, shape (P,)."""
        return np.diff(np.append(self.t0_s, self.duration_s))

    def piece_index(self, t_s: np.ndarray) -> np.ndarray:
        """Index of the piece running at each time of ``t_s`` (clamped to the first and last)."""
        return np.clip(np.searchsorted(self.t0_s, t_s, side="right") - 1, 0, self.t0_s.size - 1)

    def evaluate(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """w, w_dot, w_ddot, w_dddot at times ``t_s`` (clamped to [0, duration])."""
        t = np.clip(np.asarray(t_s, dtype=float), 0.0, self.duration_s)
        k = self.piece_index(t)
        j = self.jerk[k]
        u, ud, udd = piece_state(self.u0[k], self.v0[k], self.a0[k], j, t - self.t0_s[k])
        u = np.clip(u, 0.0, self.u_end)
        u = np.where(t >= self.duration_s, self.u_end, np.where(t <= 0.0, 0.0, u))
        ud = np.where((t >= self.duration_s) | (t <= 0.0), 0.0, ud)
        udd = np.where((t >= self.duration_s) | (t <= 0.0), 0.0, udd)
        j = np.where((t >= self.duration_s) | (t <= 0.0), 0.0, j)
        return u, ud, udd, j.astype(float)

    def slowed(self, factor: float) -> TimeLaw:
        """The same motion run ``factor`` (>= 1) times slower: every time derivative of w of
        order n is divided by factor**n, so each joint's velocity, acceleration and jerk at a
        point of the path are too (the chain rule is homogeneous in time)."""
        c = float(factor)
        return TimeLaw(self.t0_s * c, self.u0, self.v0 / c, self.a0 / c ** 2, self.jerk / c ** 3,
                       self.duration_s * c, self.u_end)

    def min_speed(self) -> float:
        """Smallest speed of w over the law (each piece's speed is a quadratic in time)."""
        dt = self.piece_durations
        j, a, v = self.jerk, self.a0, self.v0
        with np.errstate(divide="ignore", invalid="ignore"):
            t_min = np.where(j != 0.0, -a / j, -1.0)
        inside = (t_min > 0.0) & (t_min < dt)
        v_min = np.where(inside, piece_state(self.u0, v, a, j, t_min)[1], np.inf)
        v_end = piece_state(self.u0, v, a, j, dt)[1]
        return float(min(np.min(v), np.min(v_end), np.min(v_min)))


def _ruckig_section(u_a: float, u_b: float, v_a: float, v_b: float, vmax: float, amax: float,
                    jmax: float) -> tuple[list[tuple[float, float, float, float, float]], float]:
    """Time-optimal jerk-limited motion of u from (u_a, v_a, 0) to (u_b, v_b, 0).

    Returns the constant-jerk pieces (duration, u0, v0, a0, jerk) and the duration.
    Uses ruckig's offline calculation (no intermediate waypoints).
    """
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    otg = Ruckig(1)
    inp = InputParameter(1)
    inp.current_position = [u_a]
    inp.current_velocity = [v_a]
    inp.current_acceleration = [0.0]
    inp.target_position = [u_b]
    inp.target_velocity = [v_b]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [vmax]
    inp.max_acceleration = [amax]
    inp.max_jerk = [jmax]
    traj = Trajectory(1)
    res = otg.calculate(inp, traj)
    if res not in (Result.Working, Result.Finished):
        raise PlanningFailedError(f"ruckig could not time the path section [{u_a:.3f}, {u_b:.3f}]: {res}")
    prof = traj.profiles[0][0]
    if prof.brake.duration > 0.0:
        raise PlanningFailedError("ruckig needed a brake pre-trajectory: section start state exceeds its limits")
    ext = traj.position_extrema[0]
    span = max(u_b - u_a, 1e-12)
    if ext.min < u_a - 1e-9 * span or ext.max > u_b + 1e-9 * span:
        raise _Overshoot()
    pieces = []
    for k in range(7):
        if prof.t[k] > 0.0:
            pieces.append((prof.t[k], prof.p[k], prof.v[k], prof.a[k], prof.j[k]))
    return pieces, float(traj.duration)


class _Overshoot(Exception):
    """A section's boundary speeds cannot be met without moving backwards."""


def _flatten_cruise(v: list[float], lims: list[tuple[float, float, float, float]], slack: float) -> list[float]:
    """Boundary speeds that differ by less than CRUISE_FLATTEN (relative) become equal.

    Crossing a boundary at a hair's different speed makes ruckig run a tiny jerk pulse at
    full jerk; on a cruise those pulses are chatter for the hardware and gain nothing. The
    lowered speeds stay reachable: the speed passes run again with them as caps.
    """
    n = len(lims)
    w = list(v)
    for k in range(1, n - 1):
        if abs(w[k + 1] - w[k]) <= CRUISE_FLATTEN * max(w[k], w[k + 1]):
            w[k] = w[k + 1] = min(w[k], w[k + 1])
    for k in range(n - 2, 0, -1):
        if abs(w[k + 1] - w[k]) <= CRUISE_FLATTEN * max(w[k], w[k + 1]):
            w[k] = w[k + 1] = min(w[k], w[k + 1])
    return _speed_passes(w, lims, slack)


def _speed_passes(caps: list[float], lims: list[tuple[float, float, float, float]], slack: float) -> list[float]:
    """The largest boundary speeds under ``caps`` that every section can connect.

    Backward first (what can still slow down in time), then forward (what can be reached):
    the ramp distance is symmetric in its two speeds, so after this order every section can
    go from its start speed to its end speed. ``slack`` plans for sections that much
    (relative) shorter than they are, room for rounding in ruckig.
    """
    v = list(caps)
    n = len(lims)
    for k in range(n - 1, -1, -1):
        vm, am, jm, length = lims[k]
        v[k] = min(v[k], _reachable_speed(v[k + 1], length * (1.0 - slack), vm, am, jm))
    for k in range(n):
        vm, am, jm, length = lims[k]
        v[k + 1] = min(v[k + 1], _reachable_speed(v[k], length * (1.0 - slack), vm, am, jm))
    return v


def _ramp_distance(v0: float, v1: float, amax: float, jmax: float) -> float:
    """Distance to change speed from v0 to v1 with zero start/end acceleration (S-curve)."""
    dv = abs(v1 - v0)
    t = dv / amax + amax / jmax if dv >= amax * amax / jmax else 2.0 * np.sqrt(dv / jmax)
    return 0.5 * (v0 + v1) * t


def _reachable_speed(v0: float, length: float, vcap: float, amax: float, jmax: float) -> float:
    """Largest v1 <= vcap reachable from v0 within ``length`` (closed form of the ramp).

    Short ramps (dv < A**2 / J) never reach full acceleration: with x = sqrt(dv / J) the
    distance is (2 v0 + J x**2) x, a cubic with one real root. Longer ramps add a phase at
    full acceleration: the distance is quadratic in dv.
    """
    if _ramp_distance(v0, vcap, amax, jmax) <= length:
        return vcap
    knee = amax * amax / jmax
    if length <= _ramp_distance(v0, v0 + knee, amax, jmax):
        p, q = 2.0 * v0 / jmax, -length / jmax
        r = np.sqrt(q * q / 4.0 + p ** 3 / 27.0)
        x = float(np.cbrt(-q / 2.0 + r) + np.cbrt(-q / 2.0 - r))
        dv = jmax * x * x
    else:
        b = 2.0 * v0 + knee
        c = 2.0 * v0 * knee - 2.0 * amax * length
        dv = 0.5 * (-b + np.sqrt(b * b - 4.0 * c))
    return float(min(v0 + max(dv, 0.0), vcap))


@dataclass
class _Section:
    i0: int      # first grid index
    i1: int      # last grid index (inclusive)
    scale: float = 1.0    # of every limit
    vscale: float = 1.0   # of the velocity limit, on top of ``scale``


@dataclass
class _Grid:
    """Coordinate derivatives in the timing parameter on a grid, with per-section peaks.

    Attributes
    ----------
    w : ndarray, shape (G,)
        Grid of the timing parameter.
    e1, e2, e3 : ndarray, shape (G, m)
        First three derivatives of every coordinate in w.
    """

    w: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    e3: np.ndarray
    _peaks: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)

    def peaks(self, s: _Section) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Largest |first, second, third derivative| per coordinate over the section and
        its neighbouring grid points (2 % added), each shape (1, m)."""
        key = (s.i0, s.i1)
        if key not in self._peaks:
            sl = slice(max(s.i0 - 1, 0), min(s.i1 + 2, self.w.size))
            self._peaks[key] = tuple(np.max(np.abs(d[sl]), axis=0, keepdims=True) * 1.02 + 1e-12
                                     for d in (self.e1, self.e2, self.e3))
        return self._peaks[key]


def _plan_sections(limits: Limits, grid: _Grid, sections: list[_Section], merge_ends: bool = True,
                   slack: float = 1e-4) -> TimeLaw:
    """Limits per section, boundary speeds, merging, then ruckig per section."""
    cache: dict[tuple[int, int, float, float], tuple[float, float, float, float]] = {}
    u = grid.w
    section_arrays = grid.peaks

    def section_limits(s: _Section) -> tuple[float, float, float, float]:
        key = (s.i0, s.i1, s.scale, s.vscale)
        if key not in cache:
            a, b, c = section_arrays(s)
            lim = Limits(limits.velocity * s.vscale, limits.acceleration, limits.jerk)
            vmax = float(parameter_limits(lim, a, b, c, s.scale, smooth=False)[0])
            amax, jmax = _section_limits(limits, vmax, a, b, c, s.scale)
            cache[key] = (vmax, amax, jmax, float(u[s.i1] - u[s.i0]))
        return cache[key]

    while True:
        lims = [section_limits(s) for s in sections]
        n = len(sections)
        cap = [0.0] + [min(lims[k - 1][0], lims[k][0]) for k in range(1, n)] + [0.0]
        v = _speed_passes(cap, lims, slack)
        # The start and stop phases accelerate hard: a section boundary inside them (where
        # the boundary speed is below its cap) would force the acceleration back to zero
        # mid-ramp, so merge those sections. Between them, boundaries below the cap cost
        # little (the speed cap changes slowly) and are kept.
        if merge_ends and n > 1 and v[1] < 0.999 * cap[1]:
            k = 1
        elif merge_ends and n > 1 and v[n - 1] < 0.999 * cap[n - 1]:
            k = n - 1
        else:
            break
        a_, b_ = sections[k - 1], sections[k]
        sections[k - 1:k + 1] = [_Section(a_.i0, b_.i1, min(a_.scale, b_.scale), min(a_.vscale, b_.vscale))]
    v = _flatten_cruise(v, lims, slack)
    pieces: list[tuple[float, float, float, float, float]] = []
    v_start = 0.0
    for k, s in enumerate(sections):
        vm, am, jm, _ = lims[k]
        v0, target = min(v_start, vm), min(v[k + 1], vm)
        a, b, c = section_arrays(s)
        # A section that never reaches its speed bound (a short move, a start or a stop)
        # wastes the acceleration and jerk budget reserved for cruising at that speed: a
        # lower bound leaves more of both. Take the fastest of a few.
        best: tuple[list[tuple[float, float, float, float, float]], float, float] | None = None
        for frac in SPEED_FRACTIONS:
            vc = vm * frac
            if frac < 1.0 and vc < max(v0, target) * (1.0 + 1e-9):
                break
            if frac == 1.0 and vm < (1.0 + CRUISE_FLATTEN) * max(v0, target):
                # A bound a hair above the boundary speeds would have ruckig speed up and
                # slow down again in full-jerk pulses for nothing: cruise instead.
                vc = max(v0, target)
            ac, jc = (am, jm) if frac == 1.0 else _section_limits(limits, vc, a, b, c, s.scale)
            if ac <= 0.0 or jc <= 0.0:
                continue
            try:
                ps, d = _ruckig_section(float(u[s.i0]), float(u[s.i1]), v0, target, vc, ac, jc)
            except _Overshoot:
                continue
            if best is None or d < best[1]:
                best = (ps, d, target)
        if best is None:
            # the speed passes left too little slack for rounding: the caller retries with more
            raise _Overshoot()
        v_start = best[2]
        pieces.extend(best[0])
    arr = np.array(pieces)
    return TimeLaw.from_pieces(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], float(u[-1]))


# ---------------------------------------------------------------------------------------
# Trajectory
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Trajectory:
    """A timed platform and joint trajectory that follows ``path`` exactly.

    Attributes
    ----------
    robot : Robot
    path : Path
    mode : str
        Working mode kept throughout.
    reparam : Reparam
        w(u), the timing parameter along the path.
    law : TimeLaw
        w(t).
    """

    robot: Robot
    path: Path
    mode: str
    reparam: Reparam
    law: TimeLaw

    @property
    def duration_s(self) -> float:
        """Duration, s."""
        return self.law.duration_s

    @cached_property
    def _theta0(self) -> np.ndarray:
        return kin.joint_angles(self.robot, self.path.start, self.mode)

    def sample(self, t_s: np.ndarray) -> Samples:
        """Poses, joint angles, velocities, accelerations and jerks at times ``t_s``.

        Parameters
        ----------
        t_s : array_like, shape (K,), s (clamped to [0, duration]; must be increasing for
            the joint angles to be unwrapped continuously).

        Returns
        -------
        Samples (radians; joint angles continuous, starting in (-pi, pi]).
        """
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        u, ud, udd, uddd = self.parameter(t)
        theta, d1, d2, d3 = path_joint_derivatives(self.robot, self.path, u, self.mode)
        poses = self.path.evaluate(u)
        theta = _continuous(theta, self._theta0)
        vel, acc, jerk = chain3(d1, d2, d3, ud, udd, uddd)
        return Samples(t, poses, theta, vel, acc, jerk)

    def parameter(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Path parameter u and its first three time derivatives at times ``t_s``."""
        w, wd, wdd, wddd = self.law.evaluate(t_s)
        u, uw, uww, uwww = self.reparam.invert(w)
        return (u, *chain3(uw, uww, uwww, wd, wdd, wddd))

    def sample_rate(self, rate_hz: float) -> Samples:
        """Samples at ``rate_hz`` from t = 0, the last sample exactly at the end time."""
        return self.sample(sample_times(self.duration_s, rate_hz))


def _continuous(theta: np.ndarray, theta0: np.ndarray) -> np.ndarray:
    """Unwrap joint angles along time, anchored at the start's angles in (-pi, pi]."""
    if theta.shape[0] == 0:
        return theta
    first = theta0 + np.remainder(theta[0] - theta0 + np.pi, 2 * np.pi) - np.pi
    out = np.unwrap(np.vstack([first, theta]), axis=0)[1:]
    return out


def _coordinate_derivatives(robot: Robot, path: Path, mode: str, extra: Sequence[ExtraCoordinate],
                            u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First three derivatives in u of the joints and the extra coordinates at parameters
    ``u`` (G,), each shape (G, 3 + len(extra))."""
    _, d1, d2, d3 = path_joint_derivatives(robot, path, u, mode)
    for ex in extra:
        x1, x2, x3 = ex.derivatives(u)
        d1, d2, d3 = (np.column_stack([d, x]) for d, x in ((d1, x1), (d2, x2), (d3, x3)))
    return d1, d2, d3


def time_parameterize(robot: Robot, path: Path, mode: str, *, extra: Sequence[ExtraCoordinate] = (),
                      max_rounds: int = 6, check_rate_hz: float = 1000.0,
                      minimum_time: bool | None = None) -> Trajectory:
    """Time the path under the joints' velocity, acceleration and jerk limits.

    Parameters
    ----------
    robot, path, mode :
        The path is followed exactly in ``mode``.
    extra : sequence of ExtraCoordinate
        More coordinates with limits of their own (e.g. the needle tip speed).
    check_rate_hz : float
        Rate at which the result is checked against the limits (exact chain rule).
    minimum_time : bool or None
        Refine the sectioned ruckig law by the minimum-time NLP (:func:`_minimum_time`);
        without it (or where it fails) the sections are rescaled (:func:`_grow_sections`).
        None (the default): only moves that would take at most ``REFINE_MAX_W_S`` at their
        speed bound all along. Those are the moves the start and stop phases dominate,
        where the sectioned law is furthest from the jerk-limited optimum (up to 1.5x it
        in the benchmark); on the benchmark's 21 longer moves it is within 1.17x (median
        1.04x), and the NLP with its checks (about 10 ms more on the seed move) would not fit
        the seed move's 30 ms plan budget.

    Starts and ends at rest. Raises PlanningFailedError when the limits cannot be met.
    """
    return timed_samples(robot, path, mode, extra=extra, max_rounds=max_rounds,
                         check_rate_hz=check_rate_hz, minimum_time=minimum_time)[0]


def timed_samples(robot: Robot, path: Path, mode: str, *, extra: Sequence[ExtraCoordinate] = (),
                  max_rounds: int = 6, check_rate_hz: float = 1000.0,
                  minimum_time: bool | None = None) -> tuple[Trajectory, Samples]:
    """:func:`time_parameterize`, also returning the samples (at ``check_rate_hz``, as
    :meth:`Trajectory.sample_rate`) on which the limits were checked."""
    if float(np.max(np.ptp(path.control_points, axis=0))) < 1e-12:
        # start equals goal: the robot holds still (zero duration, one sample)
        still = TimeLaw(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), 0.0, float(path.spans))
        traj = Trajectory(robot, path, mode, Reparam(np.linspace(0.0, 1.0, DEGREE + 1), float(path.spans)), still)
        return traj, traj.sample_rate(check_rate_hz)
    g = max(GRID_PER_SPAN * path.spans, 16)
    u = np.linspace(0.0, path.spans, g + 1)
    d1, d2, d3 = _coordinate_derivatives(robot, path, mode, extra, u)
    limits = Limits.of_joints(robot)
    for ex in extra:
        limits = limits.concat(ex.limits)
    if not (np.all(np.isfinite(d1)) and np.all(np.isfinite(d2)) and np.all(np.isfinite(d3))):
        raise PlanningFailedError("the path passes a singular configuration (infinite joint rates)")
    bound = limits.stacked()                                              # (3, m)
    # Two maps w(u) are timed and the faster first law is refined (see _reparam_candidate).
    best = min((_reparam_candidate(limits, u, d1, d2, d3, path.spans, velocity_only)
                for velocity_only in (False, True)), key=lambda c: c.law.duration_s)
    if minimum_time is None:
        minimum_time = best.law.u_end <= REFINE_MAX_W_S
    if minimum_time:
        try:
            return _minimum_time(robot, path, mode, extra, best, bound, check_rate_hz)
        except _NoRefinement:
            pass
    reparam, grid, sections, merge = best.reparam, best.grid, best.sections, best.merge
    w = grid.w
    law = _grow_sections(limits, grid, sections, merge, bound, best.law, best.timed)
    for round_ in range(max_rounds):
        if round_ > 0:
            law = _plan_with_slack(limits, grid, sections, merge)[0]
        checked = _check(robot, path, mode, extra, reparam, law, bound, check_rate_hz)
        t = checked.t_ratio_s
        ratio = np.max(checked.ratio, axis=0)                              # (K,)
        if np.max(ratio) <= 1.0:
            return checked.traj, checked.samples
        # scale down every section in which a limit was exceeded
        w_bad = law.evaluate(t[ratio > 1.0])[0]
        for s in sections:
            inside = (w_bad >= w[s.i0]) & (w_bad <= w[s.i1])
            if np.any(inside):
                worst = float(np.max(ratio[ratio > 1.0][inside]))
                s.scale *= 0.97 / worst
    raise PlanningFailedError(
        f"time parameterisation did not meet the joint limits after {max_rounds} rounds")


class _Candidate(NamedTuple):
    """A timing parameter with its grid, its sections, the merge flag and the first law
    timed in it (with the sections it was timed in, after merging)."""

    reparam: Reparam
    grid: _Grid
    sections: list[_Section]
    merge: bool
    law: TimeLaw
    timed: list[_Section]


def _reparam_candidate(limits: Limits, u: np.ndarray, d1: np.ndarray, d2: np.ndarray, d3: np.ndarray,
                       spans: int, velocity_only: bool) -> _Candidate:
    """A timing parameter w(u), its grid, its sections and the first law timed in it.

    w follows the speed bound along the path (dw/du ~ 1 / V(u)), made acceleration-feasible
    so that following it at constant speed in w uses at most REPARAM_ACCEL_SHARE of the
    acceleration budget. With ``velocity_only`` the bound is the joint velocity limits
    alone: w is then nearly proportional to the angle of the joint that moves fastest, so
    a constant jerk in w is a constant jerk of that joint -- what a short move, which never
    reaches a cruise speed, needs. Otherwise the curvature terms lower the bound where the
    path bends, which long moves need.

    Merging the start and stop sections usually helps; where one of them has much tighter
    limits than the rest it does not: both are timed, the faster is returned with its flag.

    Parameters
    ----------
    u : ndarray, shape (G,)
        Grid of the path parameter over [0, spans].
    d1, d2, d3 : ndarray, shape (G, m)
        First three derivatives in u of every coordinate with limits (joints, extras).
    """
    acc_u = REPARAM_ACCEL_SHARE * SAFETY * np.min(limits.acceleration / np.maximum(np.abs(d1), 1e-12), axis=1)
    cap = parameter_limits(limits, d1, d2, d3, velocity_only=velocity_only)
    reparam = fit_reparam(u, acceleration_feasible(u, cap, acc_u), spans)
    w = reparam.w(u)
    grid = _Grid(w, *chain3(d1, d2, d3, *reparam.inverse_derivatives(u)))
    g = u.size - 1
    n_sec = max(int(SECTIONS_PER_SPAN * spans), MIN_SECTIONS)
    edges = np.searchsorted(w, np.linspace(0.0, w[-1], n_sec + 1)).clip(0, g)
    edges[0], edges[-1] = 0, g
    edges = np.unique(edges)
    sections = [_Section(int(edges[k]), int(edges[k + 1])) for k in range(edges.size - 1)]
    merged = _plan_with_slack(limits, grid, sections, True)
    if len(merged[1]) == len(sections):      # nothing was merged: the same law either way
        return _Candidate(reparam, grid, sections, True, *merged)
    unmerged = _plan_with_slack(limits, grid, sections, False)
    if unmerged[0].duration_s < merged[0].duration_s:
        return _Candidate(reparam, grid, sections, False, *unmerged)
    return _Candidate(reparam, grid, sections, True, *merged)


def _grow_sections(limits: Limits, grid: _Grid, sections: list[_Section], merge: bool,
                   bound: np.ndarray, law: TimeLaw, timed: list[_Section]) -> TimeLaw:
    """Rescale each section's limits towards the share of the joint limits it really uses.

    A section's bounds are worst cases over the section (largest derivatives, top speed),
    so the motion timed with them (``law``) usually stays well below every joint limit.
    Each round estimates each section's peak velocity and acceleration-or-jerk usage (limit
    ratios) from the grid derivatives, scales the section's limits towards ``GROW_TARGET``
    of each, and times the path again. The sections are left with the scales of the
    fastest law whose estimate stays below ``GROW_ACCEPT``, and that law is returned; the
    exact check at the sampling rate follows in the caller, which scales sections down
    where needed.
    """
    w = grid.w
    initial = law
    best: tuple[TimeLaw, list[tuple[float, float]]] | None = None
    for round_ in range(GROW_ROUNDS + 1):
        if round_ > 0:
            law, timed = _plan_with_slack(limits, grid, sections, merge)
        w_t, r_v, r_aj = _grid_ratio(law, grid, bound)
        peak = max(float(np.max(r_v)), float(np.max(r_aj)))
        if peak <= GROW_ACCEPT and (best is None or law.duration_s < best[0].duration_s):
            best = (law, [(s.scale, s.vscale) for s in sections])
        if round_ == GROW_ROUNDS:
            break
        settled = True
        for m in timed:        # usage per timed (merged) section, applied to its members
            inside = (w_t >= w[m.i0]) & (w_t <= w[m.i1])
            if not np.any(inside):
                continue
            g_v, g_aj = (_growth(float(np.max(r[inside]))) for r in (r_v, r_aj))
            settled &= max(abs(g_v - 1.0), abs(g_aj - 1.0)) < GROW_SETTLED
            for s in sections:
                if m.i0 <= s.i0 and s.i1 <= m.i1:
                    # absolute caps: a cruise uses little of its acceleration budget, and an
                    # unbounded scale would let a later speed change use all of it at once
                    v_total = min(s.scale * s.vscale * g_v, GROW_MAX)
                    s.scale = min(s.scale * g_aj, GROW_MAX)
                    s.vscale = v_total / s.scale
        if settled:
            break
    if best is None:          # no estimate below GROW_ACCEPT: back to the worst-case bounds
        for s in sections:
            s.scale = s.vscale = 1.0
        return initial
    for s, (scale, vscale) in zip(sections, best[1], strict=True):
        s.scale, s.vscale = scale, vscale
    return best[0]


def _growth(usage: float) -> float:
    """Scale factor for a section whose peak limit ratio is ``usage``: damped upwards
    (a section's usage grows faster than its scale), undamped downwards."""
    g = GROW_TARGET / max(usage, 1e-6)
    return float(g ** GROW_GAIN if g > 1.0 else g)


def _grid_ratio(law: TimeLaw, grid: _Grid, bound: np.ndarray,
                rate_hz: float = GROW_RATE_HZ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Estimated limit ratios of ``law`` at ``rate_hz``, from the grid's coordinate
    derivatives in w interpolated linearly. Returns w at the samples, the velocity ratio
    and the acceleration-or-jerk ratio, each (K,)."""
    w_t, wd, wdd, wddd = law.evaluate(sample_times(law.duration_s, rate_hz))
    w = grid.w
    k = np.clip(np.searchsorted(w, w_t), 1, w.size - 1)
    f = ((w_t - w[k - 1]) / (w[k] - w[k - 1]))[:, None]
    d1, d2, d3 = ((1.0 - f) * e[k - 1] + f * e[k] for e in (grid.e1, grid.e2, grid.e3))
    return (w_t, *_usage(*chain3(d1, d2, d3, wd, wdd, wddd), bound))


def _ratios(vel: np.ndarray, acc: np.ndarray, jerk: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Largest |velocity|, |acceleration| and |jerk| / limit over the coordinates at each
    sample, shape (3, K), from derivatives (K, m) and ``bound`` (3, m)."""
    return np.stack([np.max(np.abs(d) / b, axis=1) for d, b in zip((vel, acc, jerk), bound, strict=True)])


def _usage(vel: np.ndarray, acc: np.ndarray, jerk: np.ndarray, bound: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Largest |velocity| / limit and largest |acceleration or jerk| / limit over the
    coordinates at each sample, each (K,), from derivatives (K, m) and ``bound`` (3, m)."""
    r = _ratios(vel, acc, jerk, bound)
    return r[0], np.maximum(r[1], r[2])


# ---------------------------------------------------------------------------------------
# Minimum-time refinement
# ---------------------------------------------------------------------------------------
def _minimum_time(robot: Robot, path: Path, mode: str, extra: Sequence[ExtraCoordinate], cand: _Candidate,
                  bound: np.ndarray, check_rate_hz: float) -> tuple[Trajectory, Samples]:
    """The minimum-time jerk-limited law through nodes in w (:mod:`needleplan.jerk_nlp`),
    started from the candidate's first law, checked exactly (:func:`_check`).

    The NLP keeps the limits at its nodes only. Where the exact check finds a limit
    exceeded by more than ``REFINE_TIGHTEN`` (a limit ratio), the nodes of those pieces are
    tightened by the excess and the NLP is solved once more; of the two, the law that is
    shorter once slowed to the limits is kept. A remaining excess is removed by running the
    law slower (:meth:`TimeLaw.slowed`), which scales every joint's velocity, acceleration
    and jerk down exactly. Returns the trajectory with its check samples.

    Raises _NoRefinement (the caller then rescales the ruckig sections) when the NLP fails,
    its law does not join up or would move backwards, it is not faster than the first law,
    or it still exceeds a limit after ``REFINE_SLOW_ROUNDS`` slow-downs.
    """
    nodes = _refine_nodes(robot, path, mode, extra, cand)
    nlp = minimum_time_nlp(REFINE_PIECES, bound.shape[1])
    share = np.full((3, REFINE_PIECES + 1), REFINE_SHARE)
    guess = _motion_at(cand.law, nodes.w)
    best: _Checked | None = None
    for _ in range(2):
        try:
            sol = nlp.solve(nodes, share[:, :, None] * bound[:, None, :], guess)
        except MinimumTimeFailed:
            break
        law = TimeLaw.from_pieces(sol.dt_s, nodes.w[:-1], sol.v[:-1], sol.a[:-1], sol.jerk, nodes.w[-1])
        # tightening only lengthens a law: one that is not faster than the first law is done
        if not _joins_up(law) or law.min_speed() < -1e-9 * float(np.max(sol.v)) \
                or law.duration_s >= cand.law.duration_s:
            break
        checked = _check(robot, path, mode, extra, cand.reparam, law, bound, check_rate_hz)
        if best is None or checked.slowed_s < best.slowed_s:
            best = checked
        if np.max(checked.ratio) <= REFINE_TIGHTEN:
            break
        piece = law.piece_index(checked.t_ratio_s)
        for kind in range(3):
            worst = np.ones(REFINE_PIECES)
            np.maximum.at(worst, piece, checked.ratio[kind])
            # a node takes the tighter of its two pieces' factors
            share[kind] *= np.minimum(np.append(1.0 / worst, 1.0), np.insert(1.0 / worst, 0, 1.0))
        guess = sol
    if best is None:
        raise _NoRefinement()
    checked = best
    for _ in range(REFINE_SLOW_ROUNDS):
        slow = _slowdown(checked.ratio)
        if slow <= 1.0:
            break
        checked = _check(robot, path, mode, extra, cand.reparam, checked.traj.law.slowed(slow * (1.0 + 1e-3)),
                         bound, check_rate_hz)
    if _slowdown(checked.ratio) > 1.0 or checked.traj.law.duration_s >= cand.law.duration_s:
        raise _NoRefinement()
    return checked.traj, checked.samples


class _NoRefinement(Exception):
    """The minimum-time law is not used for this path (see :func:`_minimum_time`)."""


class _Checked(NamedTuple):
    """A trajectory, the samples it was checked on, the limit ratios (3, N: velocity,
    acceleration, jerk) and the times (N,) they were found at."""

    traj: Trajectory
    samples: Samples
    ratio: np.ndarray
    t_ratio_s: np.ndarray

    @property
    def slowed_s(self) -> float:
        """Duration once slowed down to the limits, s."""
        return self.traj.duration_s * _slowdown(self.ratio)


def _check(robot: Robot, path: Path, mode: str, extra: Sequence[ExtraCoordinate], reparam: Reparam,
           law: TimeLaw, bound: np.ndarray, rate_hz: float) -> _Checked:
    """The law's limit ratios by the exact chain rule: at ``rate_hz``, at both ends and the
    middle of every constant-jerk piece, and on both sides of every interior knot of the
    path (:func:`_knot_side_times`).

    Between two samples a piece shorter than the sampling interval (ruckig's jerk phases
    can be, as can the NLP's pieces on tiny moves), or the stretch between a knot, where
    the joints' jerk jumps, and the next sample, could otherwise exceed a limit unseen.
    """
    traj = Trajectory(robot, path, mode, reparam, law)
    smp = traj.sample_rate(rate_hz)
    t_more = np.sort(np.concatenate([
        (law.t0_s[:, None] + law.piece_durations[:, None] * np.array([1e-9, 0.5, 1.0 - 1e-9])).ravel(),
        _knot_side_times(law, reparam, path.spans)]))
    ratio = np.hstack([_limit_ratios(traj, smp, extra, bound), _limit_ratios(traj, traj.sample(t_more), extra, bound)])
    return _Checked(traj, smp, ratio, np.concatenate([smp.t_s, t_more]))


def _knot_side_times(law: TimeLaw, reparam: Reparam, spans: int) -> np.ndarray:
    """Times at which the path parameter passes KNOT_OFFSET before and after each interior
    knot: bisection on the cubic of the piece that passes it.

    The joints' jerk jumps at a knot, and a sample within the differences' stencil of it
    sees a blend of the two sides: a stretch between a knot and the next sample can exceed
    a limit unseen (the differences of the sampled accelerations would see it).
    """
    knots = np.arange(1.0, float(spans))
    target = reparam.w(np.concatenate([knots - KNOT_OFFSET, knots + KNOT_OFFSET]))
    k = np.clip(np.searchsorted(law.u0, target, side="right") - 1, 0, law.u0.size - 1)
    lo, hi = np.zeros(target.size), law.piece_durations[k]
    for _ in range(40):                 # 2**-40 of a piece
        mid = 0.5 * (lo + hi)
        below = piece_state(law.u0[k], law.v0[k], law.a0[k], law.jerk[k], mid)[0] < target
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return law.t0_s[k] + 0.5 * (lo + hi)


def _slowdown(ratio: np.ndarray) -> float:
    """Smallest time scale (>= 1) that brings limit ratios (3, K) of velocity, acceleration
    and jerk to 1: they fall as its first, second and third power."""
    return max(1.0, float(np.max(ratio[0])), float(np.sqrt(np.max(ratio[1]))), float(np.cbrt(np.max(ratio[2]))))


def _refine_nodes(robot: Robot, path: Path, mode: str, extra: Sequence[ExtraCoordinate],
                  cand: _Candidate) -> NodeDerivatives:
    """Nodes of the minimum-time NLP with the coordinate derivatives in w there.

    Every interior knot of the path is a node (the path's third derivative, so the joints'
    jerk, jumps there; each side gets its own) when there are at most REFINE_PIECES // 2 of
    them. The other nodes (all, on a path with more knots) are evenly spaced in the time of
    the first law, which puts them close together where the motion is slow or changes fast.
    """
    law, reparam = cand.law, cand.reparam
    knots_u = np.arange(1.0, float(path.spans))
    if knots_u.size > REFINE_PIECES // 2:
        knots_u = knots_u[:0]
    w_knots = reparam.w(knots_u)
    w_time = law.evaluate(np.linspace(0.0, law.duration_s, REFINE_PIECES - knots_u.size + 1))[0]
    w_time[0], w_time[-1] = 0.0, law.u_end
    # a time node next to a knot would leave a piece of no length: move it halfway to the
    # next node on its other side
    for wk in w_knots:
        k = int(np.argmin(np.abs(w_time - wk)))
        if 0 < k < w_time.size - 1 and abs(w_time[k] - wk) < 1e-3 * (w_time[k + 1] - w_time[k - 1]):
            w_time[k] = 0.5 * (w_time[k + 1] + wk) if w_time[k] >= wk else 0.5 * (w_time[k - 1] + wk)
    order = np.argsort(np.concatenate([w_time, w_knots]), kind="stable")
    w = np.concatenate([w_time, w_knots])[order]
    at_knot = np.concatenate([np.zeros(w_time.size, bool), np.ones(knots_u.size, bool)])[order]
    u = reparam.invert(w)[0]
    u[at_knot] = knots_u            # in order: the knots are increasing, and so is w
    n, k = u.size, knots_u.size
    # one pass: the nodes, then each knot's two sides
    e1, e2, e3 = _w_derivatives(robot, path, mode, extra, reparam,
                                np.concatenate([u, knots_u - KNOT_OFFSET, knots_u + KNOT_OFFSET]))
    e3_before, e3_after = e3[:n].copy(), e3[:n].copy()
    e3_before[at_knot], e3_after[at_knot] = e3[n:n + k], e3[n + k:]
    return NodeDerivatives(w, e1[:n], e2[:n], e3_before, e3_after)


def _w_derivatives(robot: Robot, path: Path, mode: str, extra: Sequence[ExtraCoordinate], reparam: Reparam,
                   u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First three derivatives in w of every coordinate at parameters ``u``, each (G, m)."""
    d1, d2, d3 = _coordinate_derivatives(robot, path, mode, extra, u)
    return chain3(d1, d2, d3, *reparam.inverse_derivatives(u))


def _motion_at(law: TimeLaw, w_nodes: np.ndarray) -> MotionAtNodes:
    """The motion of ``law`` through the nodes: times by interpolation of w(t) (increasing)."""
    t_dense = np.linspace(0.0, law.duration_s, 2049)
    t = np.interp(w_nodes, law.evaluate(t_dense)[0], t_dense)
    t[0], t[-1] = 0.0, law.duration_s
    _, v, a, _ = law.evaluate(t)
    dt = np.maximum(np.diff(t), DT_MIN * law.duration_s)
    return MotionAtNodes(dt, v, a, np.diff(a) / dt)


def _plan_with_slack(limits: Limits, grid: _Grid, sections: list[_Section],
                     merge_ends: bool) -> tuple[TimeLaw, list[_Section]]:
    """:func:`_plan_sections` with growing slack in the speed passes until ruckig meets
    every section's target exactly; the law is checked to be continuous and to end at rest.
    Returns the law and the sections it was timed in (after merging)."""
    for slack in (1e-4, 1e-3, 1e-2, 5e-2):
        timed = [_Section(s.i0, s.i1, s.scale, s.vscale) for s in sections]
        try:
            law = _plan_sections(limits, grid, timed, merge_ends=merge_ends, slack=slack)
        except _Overshoot:
            continue
        _check_law(law)
        return law, timed
    raise PlanningFailedError("ruckig: no monotone motion through a path section")


def _check_law(law: TimeLaw) -> None:
    """The pieces join up (position, speed, acceleration) and the motion ends at rest at the end."""
    if not _joins_up(law):
        raise PlanningFailedError("internal: the time law does not join up or does not end at rest")


def _joins_up(law: TimeLaw) -> bool:
    """Whether the pieces join up (position, speed, acceleration) to 1e-9 of their scale and
    the motion ends at rest at the end."""
    a, v, u = law.a0, law.v0, law.u0
    u_end, v_end, a_end = piece_state(u, v, a, law.jerk, law.piece_durations)
    scale_u, scale_v = max(law.u_end, 1e-12), max(float(np.max(np.abs(v))), 1e-12)
    scale_a = max(float(np.max(np.abs(a))), 1e-12)
    ok = (np.all(np.abs(u_end[:-1] - u[1:]) <= 1e-9 * scale_u + 1e-12)
          and np.all(np.abs(v_end[:-1] - v[1:]) <= 1e-9 * scale_v + 1e-12)
          and np.all(np.abs(a_end[:-1] - a[1:]) <= 1e-9 * scale_a + 1e-12)
          and abs(u_end[-1] - law.u_end) <= 1e-9 * scale_u + 1e-12
          and abs(v_end[-1]) <= 1e-9 * scale_v + 1e-12 and abs(a_end[-1]) <= 1e-9 * scale_a + 1e-12)
    return bool(ok)


def _limit_ratios(traj: Trajectory, smp: Samples, extra: Sequence[ExtraCoordinate],
                  bound: np.ndarray) -> np.ndarray:
    """Largest |velocity|, |acceleration| and |jerk| / limit over all coordinates at each
    sample, shape (3, K)."""
    t = smp.t_s
    assert smp.dtheta_rad_s is not None and smp.ddtheta_rad_s2 is not None and smp.jerk_rad_s3 is not None
    vel, acc, jerk = [smp.dtheta_rad_s], [smp.ddtheta_rad_s2], [smp.jerk_rad_s3]
    if extra:
        u, ud, udd, uddd = traj.parameter(t)
        for ex in extra:
            xv, xa, xj = chain3(*ex.derivatives(u), ud, udd, uddd)
            vel.append(xv[:, None])
            acc.append(xa[:, None])
            jerk.append(xj[:, None])
    return _ratios(np.hstack(vel), np.hstack(acc), np.hstack(jerk), bound)
