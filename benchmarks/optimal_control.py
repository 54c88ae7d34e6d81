"""A free-end-time optimal-control reference over all paths in the working mode: how fast the
motion can be at all under the joint limits and needleplan's rules, whatever the path.

    minimise T  over the pose q(t) = (x, y, rho phi) (mm), its jerk piecewise constant on
    :data:`INTERVALS` equal intervals (the control), q, q_dot, q_ddot continuous,
    from the start to the goal at rest at both ends,
    and at every node (every interval boundary and :data:`SUBPOINTS` points inside each):
      every joint's |theta_dot| <= v_max, |theta_ddot| <= a_max, |theta_dddot| <= j_max
      (the chain rule through the analytic IK in the working mode; the jerk on either side
      of a boundary), every leg's reach margin >= ``robot.planning.reach_margin_mm`` and
      the type-2 index on the start's side with |index| >= ``robot.planning.type2_min``.

Written with CasADi's Opti in normalised time tau = t / T (the dynamics are then linear
and T appears only in the limits: |theta'| <= v_max T, |theta''| <= a_max T**2,
|theta'''| <= j_max T**3, primes in tau), solved by IPOPT and started from a needleplan plan
of the same request (its poses and their derivatives at the nodes). The joint derivatives
come from the Taylor expansion of theta(q(tau + e)) in e, so the chain rule is exact. The
leg formulas are needleplan's shared ones (:mod:`needleplan.kinematics.formulas`, with
CasADi's operations); the solution is judged by the independent verifier ``npl.verify``
on the exact piecewise-cubic motion sampled at 100 Hz and at 1 kHz (numpy kinematics, joint
derivatives by :func:`needleplan.kinematics.joint_path_derivatives`).

It is a local optimum from that start, and the limits are imposed at the nodes only (the
samples in between are the verifier's business): a reference, not a bound. Benchmark-only;
needleplan never imports it, and it needs nothing beyond needleplan's own dependencies.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.errors import InfeasibleError
from needleplan.kinematics.formulas import elbow_cosine, platform_point, proximal_direction, type2_determinant
from needleplan.samples import sample_times

#: Intervals of constant pose jerk.
INTERVALS = 40
#: Extra constraint points inside each interval (besides its two ends).
SUBPOINTS = 1
#: Sampling rates (Hz) at which the verifier judges each solution; the first decides.
CHECK_RATES_HZ = (100.0, 1000.0)
#: IPOPT's iteration limit and tolerance.
MAX_ITER = 3000
TOL = 1e-8
#: End pose within this of the request (mm, rho rad) is taken as the request (an equality
#: constraint of the problem, met to IPOPT's tolerance).
SNAP_MM = 1e-6
CASADI_OPS = SimpleNamespace(sin=ca.sin, cos=ca.cos, sqrt=ca.sqrt, atan2=ca.atan2, fmin=ca.fmin,
                             fmax=ca.fmax, fabs=ca.fabs)


@dataclass
class Solution:
    """One request's reference: the solve and the verifier's judgement (times ms, s)."""

    found: bool
    duration_s: float
    guess_duration_s: float
    build_ms: float
    solve_ms: float
    iterations: int
    status: str
    accepted: dict[str, bool] = field(default_factory=dict)     # rate -> npl.verify ok
    broken: dict[str, list[str]] = field(default_factory=dict)  # rate -> constraints broken

    @property
    def ok(self) -> bool:
        """Accepted by the verifier at the first of CHECK_RATES_HZ."""
        return bool(self.found and self.accepted.get(_rate_key(CHECK_RATES_HZ[0]), False))


def _rate_key(rate: float) -> str:
    return f"{rate:g} Hz"


def _legs(robot: npl.Robot, mode: str, q: Any) -> tuple[list[Any], list[Any], Any]:
    """Joint angles, squared base-to-platform distances (per leg) and the type-2 index at the
    symbolic pose ``q`` = (x, y, rho phi)."""
    rho = robot.platform_rho_mm
    phi = q[2] / rho
    c, s = ca.cos(phi), ca.sin(phi)
    sigma = kin.parse_mode(mode)
    theta, dsq, u, e = [], [], [], []
    for i in range(3):
        bx, by = (float(v) for v in robot.platform_xy[i])
        px, py = platform_point(q[0], q[1], c, s, bx, by)
        tx, ty = px - float(robot.base_xy[i, 0]), py - float(robot.base_xy[i, 1])
        d_sq = tx * tx + ty * ty
        l1, l2 = float(robot.l1[i]), float(robot.l2[i])
        cpsi = elbow_cosine(d_sq, l1, l2)
        spsi = float(sigma[i]) * ca.sqrt(ca.fmax(1.0 - cpsi * cpsi, 1e-12))
        ct, st = proximal_direction(tx, ty, cpsi, spsi, l1, l2, d_sq)
        theta.append(ca.atan2(st, ct))
        dsq.append(d_sq)
        mx, my = float(robot.base_xy[i, 0]) + l1 * ct, float(robot.base_xy[i, 1]) + l1 * st
        u.append(((px - mx) / l2, (py - my) / l2))
        e.append((px - q[0], py - q[1]))
    return theta, dsq, type2_determinant(u, e, rho)


def _functions(robot: npl.Robot, mode: str) -> tuple[ca.Function, ca.Function]:
    """``node(q, q1, q2) -> (theta', theta'', d_sq, index)`` and ``jerk(q, q1, q2, q3) ->
    theta'''`` (primes: derivatives along the curve, by the Taylor expansion in e)."""
    q, q1, q2, q3 = (ca.SX.sym(n, 3) for n in ("q", "q1", "q2", "q3"))
    eps = ca.SX.sym("e")
    theta, dsq, idx = _legs(robot, mode, q + eps * q1 + eps ** 2 / 2 * q2 + eps ** 3 / 6 * q3)
    th = ca.vertcat(*theta)
    d1 = ca.jacobian(th, eps)
    d2 = ca.jacobian(d1, eps)
    d3 = ca.jacobian(d2, eps)
    at0 = [ca.substitute(x, eps, 0.0) for x in (d1, d2, d3, ca.vertcat(*dsq), idx)]
    node = ca.Function("node", [q, q1, q2], [at0[0], at0[1], at0[3], at0[4]])
    jerk = ca.Function("jerk", [q, q1, q2, q3], [at0[2]])
    return node, jerk


def _guess(r: npl.PlanResult, rho: float, n: int) -> tuple[float, np.ndarray, np.ndarray]:
    """The plan at the nodes in normalised time: T, states (9, n + 1) and jerks (3, n)."""
    total = r.duration_s
    smp = r.sample_rate(1000.0)
    t = np.asarray(smp.t_s)
    q = np.asarray(smp.poses) * np.array([1.0, 1.0, rho])
    d = [q]
    for _ in range(2):
        d.append(np.gradient(d[-1], t, axis=0))
    tau = np.linspace(0.0, 1.0, n + 1) * total
    x = np.vstack([np.stack([np.interp(tau, t, d[k][:, i]) for i in range(3)]) * total ** k for k in range(3)])
    x[3:, 0] = x[3:, -1] = 0.0
    jerk = np.diff(x[6:9], axis=1) * n
    return total, x, jerk


def solve(robot: npl.Robot, start: Any, goal: Any, mode: str, guess: npl.PlanResult,
          intervals: int = INTERVALS, subpoints: int = SUBPOINTS) -> tuple[Solution, np.ndarray | None]:
    """The free-end-time problem for one request, started from ``guess`` (a plan of it):
    the :class:`Solution` (not yet verified) and the solution's vector (T, then the states
    (9, intervals + 1) and jerks (3, intervals) flattened), None when IPOPT failed."""
    t0 = time.perf_counter()
    rho = robot.platform_rho_mm
    a, b = kin.as_pose(start, "start"), kin.as_pose(goal, "goal")
    scale = np.array([1.0, 1.0, rho])
    sign = float(np.sign(kin.type2_index(robot, a, mode)))
    node, jerk_fn = _functions(robot, mode)
    n, h = intervals, 1.0 / intervals
    lim = robot.limits
    vmax, amax, jmax = (np.asarray(v) for v in (lim.max_velocity_rad_s, lim.max_acceleration_rad_s2,
                                                 lim.max_jerk_rad_s3))
    total0, x0, u0 = _guess(guess, rho, n)
    opti = ca.Opti()
    total = opti.variable()
    x = opti.variable(9, n + 1)                  # q, q', q'' (primes in tau) at the nodes
    u = opti.variable(3, n)                      # q''' on each interval
    opti.set_linear_scale(x, np.repeat(np.maximum(np.max(np.abs(x0), axis=1), 1.0)[:, None], n + 1, axis=1))
    opti.set_linear_scale(u, np.repeat(np.maximum(np.max(np.abs(u0), axis=1), 1.0)[:, None], n, axis=1))
    q, q1, q2 = x[0:3, :], x[3:6, :], x[6:9, :]
    opti.subject_to(q[:, 1:] == q[:, :-1] + h * q1[:, :-1] + h ** 2 / 2 * q2[:, :-1] + h ** 3 / 6 * u)
    opti.subject_to(q1[:, 1:] == q1[:, :-1] + h * q2[:, :-1] + h ** 2 / 2 * u)
    opti.subject_to(q2[:, 1:] == q2[:, :-1] + h * u)
    opti.subject_to(q[:, 0] == a * scale)
    opti.subject_to(q[:, n] == b * scale)
    opti.subject_to(x[3:9, 0] == 0)
    opti.subject_to(x[3:9, n] == 0)
    opti.subject_to(total >= 1e-3)
    # constraint points: the nodes and SUBPOINTS inside each interval, each with the jerk of
    # the intervals it touches
    pts_q, pts_1, pts_2, pts_u = [], [], [], []
    for k in range(n):
        for f in np.arange(subpoints + 1) / (subpoints + 1):
            s = f * h
            pts_q.append(q[:, k] + s * q1[:, k] + s ** 2 / 2 * q2[:, k] + s ** 3 / 6 * u[:, k])
            pts_1.append(q1[:, k] + s * q2[:, k] + s ** 2 / 2 * u[:, k])
            pts_2.append(q2[:, k] + s * u[:, k])
            pts_u.append(u[:, k])
            if f == 0.0 and k > 0:                      # a node: also the jerk on its left
                pts_q.append(q[:, k])
                pts_1.append(q1[:, k])
                pts_2.append(q2[:, k])
                pts_u.append(u[:, k - 1])
    pts_q.append(q[:, n])
    pts_1.append(q1[:, n])
    pts_2.append(q2[:, n])
    pts_u.append(u[:, n - 1])
    m = len(pts_q)
    cq, c1, c2, cu = (ca.horzcat(*p) for p in (pts_q, pts_1, pts_2, pts_u))
    th1, th2, dsq, idx = node.map(m)(cq, c1, c2)
    th3 = jerk_fn.map(m)(cq, c1, c2, cu)
    lo = (np.abs(robot.l1 - robot.l2) + robot.planning.reach_margin_mm) ** 2
    hi = (robot.l1 + robot.l2 - robot.planning.reach_margin_mm) ** 2
    for i in range(3):
        opti.subject_to(opti.bounded(lo[i], dsq[i, :], hi[i]))
        opti.subject_to(opti.bounded(-vmax[i] * total, th1[i, :], vmax[i] * total))
        opti.subject_to(opti.bounded(-amax[i] * total ** 2, th2[i, :], amax[i] * total ** 2))
        opti.subject_to(opti.bounded(-jmax[i] * total ** 3, th3[i, :], jmax[i] * total ** 3))
    opti.subject_to(sign * idx >= robot.planning.type2_min)
    opti.minimize(total)
    opti.set_initial(total, total0)
    opti.set_initial(x, x0)
    opti.set_initial(u, u0)
    opti.solver("ipopt", {"print_time": False},
                {"print_level": 0, "sb": "yes", "max_iter": MAX_ITER, "tol": TOL})
    build_ms = (time.perf_counter() - t0) * 1e3
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        found, stats, vec = True, sol.stats(), np.concatenate([[sol.value(total)], np.ravel(sol.value(x), "F"),
                                                               np.ravel(sol.value(u), "F")])
    except RuntimeError:
        found, stats, vec = False, opti.stats(), None
    solve_ms = (time.perf_counter() - t0) * 1e3
    out = Solution(found, float(vec[0]) if vec is not None else math.nan, total0, build_ms, solve_ms,
                   int(stats.get("iter_count", -1)), str(stats.get("return_status", "")))
    return out, vec


def motion(robot: npl.Robot, vec: np.ndarray, start: Any, goal: Any, mode: str, rate_hz: float,
           intervals: int = INTERVALS) -> npl.Samples:
    """The solution's exact piecewise-cubic motion sampled at ``rate_hz``, with its joint
    angles and their derivatives by needleplan's numpy kinematics."""
    n, h = intervals, 1.0 / intervals
    total = float(vec[0])
    x = vec[1:1 + 9 * (n + 1)].reshape(n + 1, 9).T
    u = vec[1 + 9 * (n + 1):].reshape(n, 3).T
    a, b = kin.as_pose(start, "start"), kin.as_pose(goal, "goal")
    rho = robot.platform_rho_mm
    t = sample_times(total, rate_hz)
    tau = t / total
    k = np.minimum((tau / h).astype(int), n - 1)
    s = (tau - k * h)[:, None]
    qk, q1k, q2k, uk = x[0:3, k].T, x[3:6, k].T, x[6:9, k].T, u[:, k].T
    q = qk + s * q1k + s ** 2 / 2 * q2k + s ** 3 / 6 * uk
    d1 = (q1k + s * q2k + s ** 2 / 2 * uk) / total
    d2 = (q2k + s * uk) / total ** 2
    d3 = uk / total ** 3
    unscale = np.array([1.0, 1.0, 1.0 / rho])
    q, d1, d2, d3 = (v * unscale for v in (q, d1, d2, d3))
    for row, want in ((0, a), (-1, b)):
        off = np.abs(q[row] - want) * np.array([1.0, 1.0, rho])
        if np.max(off) <= SNAP_MM:
            q[row] = want
    theta, th1, th2, th3 = kin.joint_path_derivatives(robot, q, d1, d2, d3, mode)
    theta = np.unwrap(theta, axis=0)
    return npl.Samples(t, q, theta, th1, th2, th3)


def reference(robot: npl.Robot, start: Any, goal: Any, mode: str, guesses: list[npl.PlanResult],
              intervals: int = INTERVALS) -> Solution:
    """The shortest of the solutions from each plan in ``guesses`` that the verifier accepts
    (else the shortest found), each checked at every rate of CHECK_RATES_HZ."""
    a, b = kin.as_pose(start, "start"), kin.as_pose(goal, "goal")
    sign = float(np.sign(kin.type2_index(robot, a, mode)))
    best: Solution | None = None
    for g in guesses:
        sol, vec = solve(robot, a, b, mode, g, intervals)
        if vec is not None:
            for rate in CHECK_RATES_HZ:
                rep = npl.verify(robot, motion(robot, vec, a, b, mode, rate, intervals), mode=mode, start=a,
                                 goal=b, type2_side=sign)
                sol.accepted[_rate_key(rate)] = bool(rep.ok)
                sol.broken[_rate_key(rate)] = sorted({v.constraint for v in rep.violations})
        if best is None or (sol.ok, -sol.duration_s) > (best.ok, -best.duration_s):
            best = sol
    assert best is not None
    return best


def has_objective() -> bool:
    """Whether this needleplan's PlanOptions has an ``objective`` field."""
    return "objective" in {f.name for f in dataclasses.fields(npl.PlanOptions)}


def plan_or_none(robot: npl.Robot, start: Any, goal: Any, mode: str,
                 options: npl.PlanOptions | None) -> npl.PlanResult | None:
    """needleplan's plan of the request with ``options``, None when it refuses."""
    try:
        return npl.plan(robot, start, goal, mode=mode, options=options)
    except InfeasibleError:
        return None
