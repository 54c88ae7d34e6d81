"""A free-end-time optimal-control reference over all paths in the working mode: how fast the
motion can be at all under the joint limits and needleplan's rules, whatever the path.

    minimise T  over the pose q(t) = (x, y, rho phi) (mm), its jerk piecewise constant on
    :data:`INTERVALS` equal intervals (the control), q, q_dot, q_ddot continuous,
    from the start to the goal at rest at both ends,
    and at every constraint point (every interval boundary and :data:`SUBPOINTS` points
    inside each):
      every joint's |theta_dot| <= v_max, |theta_ddot| <= a_max, |theta_dddot| <= j_max
      (the chain rule through the analytic IK in the working mode; the jerk on either side
      of a boundary; each limit times :data:`LIMIT_FACTOR`), every leg's reach margin
      >= ``robot.planning.reach_margin_mm`` and the type-2 index on the start's side with
      |index| >= ``robot.planning.type2_min`` (each plus a slack, :data:`REACH_SLACK_MM`,
      :data:`TYPE2_SLACK`).

Written as one CasADi SX problem per robot (:class:`Problem`, built once: the working mode
is a parameter, the start, goal and type-2 side are bounds) in normalised time tau = t / T
(the dynamics are then linear and T appears only in the limits: |theta'| <= v_max T,
|theta''| <= a_max T**2, |theta'''| <= j_max T**3, primes in tau), solved by IPOPT and
started from needleplan plans of the same request (their poses and derivatives at the
nodes). The joint derivatives follow the closed-form chain rule, cross-checked against the
Taylor expansion of theta(q(tau + e)) in e (:func:`chain_rule_gap`). The leg formulas are
needleplan's shared ones (:mod:`needleplan.kinematics.formulas`, with CasADi's operations);
the solution is judged by the independent verifier ``npl.verify`` on the exact
piecewise-cubic motion sampled at 1 kHz and at 100 Hz (numpy kinematics, joint derivatives
by :func:`needleplan.kinematics.joint_path_derivatives`).

It is a local optimum from those starts, and the limits are imposed at the constraint points
only (the samples in between are the verifier's business): a reference, not a bound.
Benchmark-only; needleplan never imports it, and it needs nothing beyond needleplan's own
dependencies (CasADi with IPOPT).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.kinematics.formulas import (
    elbow_cosine,
    platform_point,
    proximal_direction,
    type2_determinant,
)
from needleplan.samples import sample_times

#: Intervals of constant pose jerk.
INTERVALS = 40
#: Extra constraint points inside each interval (besides its two ends).
SUBPOINTS = 3
#: The joint limits the problem imposes, as a fraction of the robot's: the limits hold at
#: the constraint points only, and this leaves room for the samples between them.
LIMIT_FACTOR = 0.99
#: Likewise, the reach margin and the type-2 bound the problem imposes exceed the robot's by
#: these (mm; index units).
REACH_SLACK_MM = 0.5
TYPE2_SLACK = 0.02
#: Sampling rates (Hz) at which the verifier judges each solution; the first decides.
CHECK_RATES_HZ = (1000.0, 100.0)
#: IPOPT's iteration limit and tolerance.
MAX_ITER = 400
TOL = 1e-7
#: IPOPT's first barrier parameter: small, as the start (a plan) is feasible and near the
#: optimum (the default 0.1 lets the barrier of the thousands of limit rows outweigh the
#: duration, and IPOPT lengthens the motion)
MU_INIT = 1e-3
#: End pose within this of the request (mm, rho rad) is taken as the request (an equality
#: constraint of the problem, met to IPOPT's tolerance).
SNAP_MM = 1e-6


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
    all_solve_ms: float = math.nan                               # every guess's solve together

    @property
    def ok(self) -> bool:
        """Accepted by the verifier at the first of CHECK_RATES_HZ."""
        return bool(self.found and self.accepted.get(_rate_key(CHECK_RATES_HZ[0]), False))


def _rate_key(rate: float) -> str:
    return f"{rate:g} Hz"


def _legs(robot: npl.Robot, sigma: Any, q: Any) -> tuple[list[Any], list[Any], Any]:
    """Joint angles, squared base-to-platform distances (per leg) and the type-2 index at the
    symbolic pose ``q`` = (x, y, rho phi) and elbow branches ``sigma`` (3,), +1 or -1 (the
    working mode, symbolic so that one problem serves every mode)."""
    rho = robot.platform_rho_mm
    phi = q[2] / rho
    c, s = ca.cos(phi), ca.sin(phi)
    theta, dsq, u, e = [], [], [], []
    for i in range(3):
        bx, by = (float(v) for v in robot.platform_xy[i])
        px, py = platform_point(q[0], q[1], c, s, bx, by)
        tx, ty = px - float(robot.base_xy[i, 0]), py - float(robot.base_xy[i, 1])
        d_sq = tx * tx + ty * ty
        l1, l2 = float(robot.l1[i]), float(robot.l2[i])
        cpsi = elbow_cosine(d_sq, l1, l2)
        spsi = sigma[i] * ca.sqrt(ca.fmax(1.0 - cpsi * cpsi, 1e-12))
        ct, st = proximal_direction(tx, ty, cpsi, spsi, l1, l2, d_sq)
        theta.append(ca.atan2(st, ct))
        dsq.append(d_sq)
        mx, my = float(robot.base_xy[i, 0]) + l1 * ct, float(robot.base_xy[i, 1]) + l1 * st
        u.append(((px - mx) / l2, (py - my) / l2))
        e.append((px - q[0], py - q[1]))
    return theta, dsq, type2_determinant(u, e, rho)


def _dot(a: tuple[Any, Any], b: tuple[Any, Any]) -> Any:
    return a[0] * b[0] + a[1] * b[1]


def _functions(robot: npl.Robot) -> tuple[ca.Function, ca.Function]:
    """``node(q, q1, q2, sigma) -> (theta', theta'', d_sq, index)`` and ``jerk(q, q1, q2, q3,
    sigma) -> theta'''`` (primes: derivatives along the curve), by the closed-form chain rule
    of :func:`needleplan.kinematics.joint_path_derivatives` (differentiating each leg's
    closure ``t.t - 2 l1 t.e + l1**2 - l2**2 = 0``), written in CasADi. It is several times
    smaller than the Taylor form of :func:`_taylor_functions`, which cross-checks it
    (:func:`chain_rule_gap`)."""
    q, q1, q2, q3, sigma = (ca.SX.sym(n, 3) for n in ("q", "q1", "q2", "q3", "sigma"))
    rho = robot.platform_rho_mm
    phi, w1, w2, w3 = q[2] / rho, q1[2] / rho, q2[2] / rho, q3[2] / rho
    c, s = ca.cos(phi), ca.sin(phi)
    theta, dsq, idx = _legs(robot, sigma, q)
    d1, d2, d3 = [], [], []
    for i in range(3):
        bx, by = (float(v) for v in robot.platform_xy[i])
        r = (c * bx - s * by, s * bx + c * by)                 # Rot(phi) b_i
        rp = (-r[1], r[0])
        tx, ty = q[0] + r[0] - float(robot.base_xy[i, 0]), q[1] + r[1] - float(robot.base_xy[i, 1])
        t = (tx, ty)
        t1 = (q1[0] + w1 * rp[0], q1[1] + w1 * rp[1])
        t2 = (q2[0] + w2 * rp[0] - w1 ** 2 * r[0], q2[1] + w2 * rp[1] - w1 ** 2 * r[1])
        t3 = tuple(q3[k] + w3 * rp[k] - 3 * w1 * w2 * r[k] - w1 ** 3 * rp[k] for k in range(2))
        l1 = float(robot.l1[i])
        e = (ca.cos(theta[i]), ca.sin(theta[i]))
        ep = (-e[1], e[0])
        a, cc = _dot(t, e), _dot(t, ep)
        den = l1 * cc
        v = (_dot(t1, t) - l1 * _dot(t1, e)) / den
        acc = (_dot(t1, t1) + _dot(t, t2) - l1 * (_dot(t2, e) + 2 * v * _dot(t1, ep) - v ** 2 * a)) / den
        jk = (3 * _dot(t1, t2) + _dot(t, t3) - l1 * (_dot(t3, e) + 3 * v * _dot(t2, ep) + 3 * acc * _dot(t1, ep)
                                                    - 3 * v ** 2 * _dot(t1, e) - 3 * v * acc * a - v ** 3 * cc)) / den
        d1.append(v)
        d2.append(acc)
        d3.append(jk)
    node = ca.Function("node", [q, q1, q2, sigma], [ca.vertcat(*d1), ca.vertcat(*d2), ca.vertcat(*dsq), idx])
    jerk = ca.Function("jerk", [q, q1, q2, q3, sigma], [ca.vertcat(*d3)])
    return node, jerk


def _taylor_functions(robot: npl.Robot) -> tuple[ca.Function, ca.Function]:
    """The same functions as :func:`_functions` by the Taylor expansion of theta(q(tau + e))
    in e (nested derivatives in e at e = 0): exact, and independent of the closed form."""
    q, q1, q2, q3, sigma = (ca.SX.sym(n, 3) for n in ("q", "q1", "q2", "q3", "sigma"))
    eps = ca.SX.sym("e")
    theta, dsq, idx = _legs(robot, sigma, q + eps * q1 + eps ** 2 / 2 * q2 + eps ** 3 / 6 * q3)
    th = ca.vertcat(*theta)
    d1 = ca.jacobian(th, eps)
    d2 = ca.jacobian(d1, eps)
    d3 = ca.jacobian(d2, eps)
    at0 = [ca.substitute(x, eps, 0.0) for x in (d1, d2, d3, ca.vertcat(*dsq), idx)]
    node = ca.Function("node", [q, q1, q2, sigma], [at0[0], at0[1], at0[3], at0[4]])
    jerk = ca.Function("jerk", [q, q1, q2, q3, sigma], [at0[2]])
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


class Problem:
    """The free-end-time problem of one robot, built once (CasADi SX, IPOPT) and solved for
    any request: the start, goal and type-2 side enter as bounds, the working mode and the
    variables' scales (from each request's guess) as parameters.

    The variables are ``w = (T, x, u)`` scaled by ``p[:size]``: T (s), the states x
    (9, n + 1) (q, q', q'' in normalised time, mm and rho rad) and the jerks u (3, n),
    column-major; ``p[size:]`` are the elbow branches (3,).
    """

    def __init__(self, robot: npl.Robot, intervals: int = INTERVALS, subpoints: int = SUBPOINTS) -> None:
        t0 = time.perf_counter()
        self.robot, self.n = robot, intervals
        n, h = intervals, 1.0 / intervals
        node, jerk_fn = _functions(robot)
        self.size = 1 + 9 * (n + 1) + 3 * n
        ws, p = ca.SX.sym("w", self.size), ca.SX.sym("p", self.size + 3)
        sigma = p[self.size:]
        w = ws * p[:self.size]
        total = w[0]
        x = ca.reshape(w[1:1 + 9 * (n + 1)], 9, n + 1)
        u = ca.reshape(w[1 + 9 * (n + 1):], 3, n)
        q, q1, q2 = x[0:3, :], x[3:6, :], x[6:9, :]
        # exact integration of the piecewise-constant jerk, each row scaled like its state
        sx = p[1:1 + 9 * (n + 1)][:9]
        dyn = ca.vertcat(
            (q[:, 1:] - (q[:, :-1] + h * q1[:, :-1] + h ** 2 / 2 * q2[:, :-1] + h ** 3 / 6 * u)) / sx[0:3],
            (q1[:, 1:] - (q1[:, :-1] + h * q2[:, :-1] + h ** 2 / 2 * u)) / sx[3:6],
            (q2[:, 1:] - (q2[:, :-1] + h * u)) / sx[6:9])
        # points for velocity, acceleration, reach and type 2: the nodes and `subpoints`
        # inside each interval; for the jerk, each interval's points and both its ends
        inner = np.arange(1, subpoints + 1) / (subpoints + 1) * h
        pq, p1, p2 = [q], [q1], [q2]
        for s in inner:
            pq.append(q[:, :-1] + s * q1[:, :-1] + s ** 2 / 2 * q2[:, :-1] + s ** 3 / 6 * u)
            p1.append(q1[:, :-1] + s * q2[:, :-1] + s ** 2 / 2 * u)
            p2.append(q2[:, :-1] + s * u)
        cq, c1, c2 = (ca.horzcat(*v) for v in (pq, p1, p2))
        th1, th2, dsq, idx = node(cq, c1, c2, ca.repmat(sigma, 1, cq.shape[1]))
        jq = ca.horzcat(q[:, :-1], *pq[1:], q[:, 1:])
        j1 = ca.horzcat(q1[:, :-1], *p1[1:], q1[:, 1:])
        j2 = ca.horzcat(q2[:, :-1], *p2[1:], q2[:, 1:])
        ju = ca.repmat(u, 1, subpoints + 2)
        th3 = jerk_fn(jq, j1, j2, ju, ca.repmat(sigma, 1, jq.shape[1]))
        lim = robot.limits
        vmax, amax, jmax = (np.asarray(v, dtype=float) * LIMIT_FACTOR for v in (
            lim.max_velocity_rad_s, lim.max_acceleration_rad_s2, lim.max_jerk_rad_s3))
        # |theta^(k)| <= limit * T**k as two one-sided rows each, divided by the limit
        rows = []
        for d, lm, k in ((th1, vmax, 1), (th2, amax, 2), (th3, jmax, 3)):
            scaled = d / ca.repmat(ca.DM(lm), 1, d.shape[1])
            rows += [ca.vec(scaled) - total ** k, ca.vec(scaled) + total ** k]
        margin = robot.planning.reach_margin_mm + REACH_SLACK_MM
        lo = (np.abs(robot.l1 - robot.l2) + margin) ** 2
        hi = (robot.l1 + robot.l2 - margin) ** 2
        g = ca.vertcat(ca.vec(dyn), rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], ca.vec(dsq), ca.vec(idx))
        m1, m3 = th1.numel(), th3.numel()
        self.n_dyn, self.n_idx = dyn.numel(), idx.numel()
        inf = np.inf
        self.lbg = np.concatenate([np.zeros(self.n_dyn), np.full(m1, -inf), np.zeros(m1), np.full(m1, -inf),
                                   np.zeros(m1), np.full(m3, -inf), np.zeros(m3),
                                   np.tile(lo, dsq.shape[1])])
        self.ubg = np.concatenate([np.zeros(self.n_dyn), np.zeros(m1), np.full(m1, inf), np.zeros(m1),
                                   np.full(m1, inf), np.zeros(m3), np.full(m3, inf),
                                   np.tile(hi, dsq.shape[1])])
        self.solver = ca.nlpsol("reference", "ipopt", {"x": ws, "p": p, "f": total / p[0], "g": g},
                                {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes",
                                                                "max_iter": MAX_ITER, "tol": TOL,
                                                                "mu_init": MU_INIT}})
        self.build_ms = (time.perf_counter() - t0) * 1e3

    def solve(self, start: Any, goal: Any, mode: str, guess: npl.PlanResult) -> tuple[Solution, np.ndarray | None]:
        """One request in ``mode``, started from ``guess`` (a plan of it): the
        :class:`Solution` (not yet verified) and the solution's vector (T, then the states
        (9, n + 1) and the jerks (3, n), column-major), None when IPOPT failed."""
        robot, n = self.robot, self.n
        rho = robot.platform_rho_mm
        a, b = kin.as_pose(start, "start"), kin.as_pose(goal, "goal")
        scale = np.array([1.0, 1.0, rho])
        sign = float(np.sign(kin.type2_index(robot, a, mode)))
        total0, x0, u0 = _guess(guess, rho, n)
        w0 = np.concatenate([[total0], np.ravel(x0, "F"), np.ravel(u0, "F")])
        xs = np.maximum(np.max(np.abs(x0), axis=1), 1.0)
        us = np.maximum(np.max(np.abs(u0), axis=1), 1.0)
        p = np.concatenate([[total0], np.tile(xs, n + 1), np.tile(us, n)])
        lbx, ubx = np.full(self.size, -np.inf), np.full(self.size, np.inf)
        lbx[0] = 1e-3
        x_lo, x_hi = lbx[1:1 + 9 * (n + 1)].reshape(n + 1, 9), ubx[1:1 + 9 * (n + 1)].reshape(n + 1, 9)
        for row, pose in ((0, a), (n, b)):                 # at the pose, at rest
            x_lo[row] = x_hi[row] = np.concatenate([pose * scale, np.zeros(6)])
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        bound = robot.planning.type2_min + TYPE2_SLACK
        side = np.array([bound, np.inf]) if sign > 0 else np.array([-np.inf, -bound])
        lbg = np.concatenate([lbg, np.full(self.n_idx, side[0])])
        ubg = np.concatenate([ubg, np.full(self.n_idx, side[1])])
        t0 = time.perf_counter()
        out = self.solver(x0=w0 / p, p=np.concatenate([p, kin.parse_mode(mode)]), lbx=lbx / p, ubx=ubx / p,
                          lbg=lbg, ubg=ubg)
        solve_ms = (time.perf_counter() - t0) * 1e3
        stats = self.solver.stats()
        found = bool(stats.get("success", False))
        vec = np.ravel(out["x"]) * p if found else None
        sol = Solution(found, float(vec[0]) if vec is not None else math.nan, total0, self.build_ms, solve_ms,
                       int(stats.get("iter_count", -1)), str(stats.get("return_status", "")))
        return sol, vec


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


_PROBLEMS: dict[tuple[int, int], Problem] = {}


def problem(robot: npl.Robot, intervals: int = INTERVALS) -> Problem:
    """The :class:`Problem` of ``robot``, built on first use and kept."""
    key = (id(robot), intervals)
    if key not in _PROBLEMS:
        _PROBLEMS[key] = Problem(robot, intervals)
    return _PROBLEMS[key]


def reference(robot: npl.Robot, start: Any, goal: Any, mode: str, guesses: list[npl.PlanResult],
              intervals: int = INTERVALS) -> Solution:
    """The shortest of the solutions from each plan in ``guesses`` that the verifier accepts
    (else the shortest found), each checked at every rate of CHECK_RATES_HZ."""
    a, b = kin.as_pose(start, "start"), kin.as_pose(goal, "goal")
    sign = float(np.sign(kin.type2_index(robot, a, mode)))
    prob = problem(robot, intervals)
    best: Solution | None = None
    spent = 0.0
    for g in guesses:
        sol, vec = prob.solve(a, b, mode, g)
        spent += sol.solve_ms
        if vec is not None:
            for rate in CHECK_RATES_HZ:
                rep = npl.verify(robot, motion(robot, vec, a, b, mode, rate, intervals), mode=mode, start=a,
                                 goal=b, type2_side=sign)
                sol.accepted[_rate_key(rate)] = bool(rep.ok)
                sol.broken[_rate_key(rate)] = sorted({v.constraint for v in rep.violations})
        if best is None or (sol.ok, -sol.duration_s) > (best.ok, -best.duration_s):
            best = sol
    assert best is not None
    best.all_solve_ms = spent
    return best


def chain_rule_gap(robot: npl.Robot, points: int = 200, seed: int = 3) -> float:
    """Largest difference between the closed-form and the Taylor-form joint derivatives
    (first to third, relative to their magnitude plus one) over random poses and curve
    derivatives in every mode, at reachable poses (reach margins >= 5 mm)."""
    rng = np.random.default_rng(seed)
    closed, taylor = _functions(robot), _taylor_functions(robot)
    rho = robot.platform_rho_mm
    poses = rng.uniform([-100, -100, -0.8], [100, 100, 0.8], (4 * points, 3))
    poses = poses[np.min(kin.reach_margins(robot, poses), axis=1) >= 5.0][:points]   # away from type 1
    points = len(poses)
    q = poses * np.array([1.0, 1.0, rho])
    d = [rng.normal(0.0, 50.0, (points, 3)) for _ in range(3)]
    worst = 0.0
    for mode in kin.MODES:
        sig = np.tile(kin.parse_mode(mode).astype(float), (points, 1)).T
        args = [q.T, d[0].T, d[1].T, sig]
        jargs = [q.T, d[0].T, d[1].T, d[2].T, sig]
        got = [closed[0].map(points)(*args), taylor[0].map(points)(*args)]
        pairs = [(np.array(got[0][k]), np.array(got[1][k])) for k in (0, 1)]
        pairs.append((np.array(closed[1].map(points)(*jargs)), np.array(taylor[1].map(points)(*jargs))))
        for x, y in pairs:
            ok = np.isfinite(x) & np.isfinite(y)
            worst = max(worst, float(np.max(np.abs(x - y)[ok] / (np.abs(y[ok]) + 1.0))))
    return worst
