"""The time objective's NLP: the path and its time scale together, warm-started from a timed plan.

Decision variables: the interior control points of the path (as in :mod:`.path_nlp`) and
``lam``, the new duration as a fraction of the warm start's. The warm start's time law gives,
at ``K`` fixed path parameters ``u_k`` (ends included), the parameter's time derivatives
``(du, ddu, dddu)``; the new motion runs that law in u ``lam`` times as long, so that at
``u_k`` it has ``du / lam``, ``ddu / lam**2``, ``dddu / lam**3``. With the pose's u-derivatives
at ``u_k`` (constant B-spline basis matrices times the control points) the chain rule gives the
pose's time derivatives, and each leg's closure differentiated three times on the path NLP's
analytic IK (:func:`joint_rate_function`) gives the joints' velocities, accelerations and
jerks. These are bounded by the (scaled) joint limits at the samples, without a back-off:
the limits are enforced by the exact time law and its certification afterwards, and a
back-off only biases the proposal (the samples are dense where a rest-to-rest law needs them,
see :func:`sample_parameters`). Every row of the path NLP (reach margins, type-2 side, joint
ranges, step bounds, guard, collision slots) is kept with the bounds the planner gives it.
Objective: ``lam``, at most :data:`LAM_MAX` (the warm start is feasible up to the sampling of
its law).

The result is only a proposal: the planner runs the dense path check, times the path with
the law the NLP planned for (:class:`PlannedLaw`, certified and refined by the minimum-time
NLP) and runs the independent verification, and keeps it only when it is faster than
the warm start (:meth:`needleplan.planning.Planner.plan`). The law's shape in u stays the warm
start's, so a path far from it gains less than a free-time optimal-control problem would.

Units: millimetres, radians, seconds.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..cache import BuildOnce
from ..path import basis_matrix
from ..robot import Robot
from ..solver_options import LEAN_LINEAR_SOLVES, QUIET
from ..timing import Certified, Generator, NoProposal, Proposal, TimingProblem, Trajectory
from .path_nlp import NLPSize, casadi_ops, get_nlp, leg_terms

#: Samples of the joint rates per knot span (plus one: both ends are sampled).
SAMPLES_PER_SPAN = 2
#: More samples near each end (knot spans from it): a rest-to-rest law spends much of its
#: time there, speeding up and slowing down over little of the path.
END_SAMPLES = (0.02, 0.05, 0.1, 0.2, 0.3)
#: Samples this far before each interior knot: the path's third derivative jumps at a knot,
#: and the sample on the knot sees only the span to its right.
KNOT_LEFT = 1e-6
#: The shortest duration the NLP may propose, as a share of the warm start's.
LAM_MIN = 0.3
#: The longest: the warm start may break a bound at a sample by its law's tolerance.
LAM_MAX = 1.05
#: IPOPT's iteration limit: the solve refines a good start, and an unconverged iterate is
#: still a proposal (twice the iterations gained little on the benchmark's moves).
MAX_ITER = 20
#: Times at which the warm start's law is read to place its derivatives at the samples.
LAW_READINGS = 4000


@dataclass(frozen=True)
class TimeSolution:
    """Raw output of the time NLP.

    Attributes
    ----------
    control_points : ndarray, shape (n_ctrl, 3)
    lam : float
        Proposed duration / the warm start's (at most :data:`LAM_MAX`).
    success : bool
        The last iterate is finite and proposes a shorter motion (``lam < 1``), converged or
        not: the planner's dense check, exact time law and verification decide.
    status : str
    iterations : int
    solve_ms : float
    max_violation : float
        Largest constraint violation of the last iterate, scaled (the kinematic rows are
        ratios to the limits; the path rows relative to their largest bound, as in the path
        NLP's flag).
    """

    control_points: np.ndarray
    lam: float
    success: bool
    status: str
    iterations: int
    solve_ms: float
    max_violation: float


def sample_parameters(size: NLPSize) -> np.ndarray:
    """The path parameters at which the joint rates are bounded, shape (K,), increasing,
    both ends included: regular ones, more near the ends, and one just before each knot."""
    spans = float(size.spans)
    near = np.asarray(END_SAMPLES, dtype=float)
    knots = np.arange(1.0, spans) - KNOT_LEFT
    u = np.concatenate([np.linspace(0.0, spans, SAMPLES_PER_SPAN * size.spans + 1), near, spans - near, knots])
    return np.unique(np.round(u, 9))


def joint_rate_function(robot: Robot) -> Any:
    """CasADi function ``(q, dq, ddq, dddq, sigma) -> (dtheta, ddtheta, dddtheta)``: the joint
    angles' first three time derivatives (rad/s**k, each (3,)) for a pose q (mm, rad) and its
    time derivatives, in the branch signs sigma: each leg's closure differentiated three
    times (:func:`needleplan.kinematics.proximal_angle_derivatives`, the formula the numpy
    time law uses), on the path NLP's IK (:func:`.path_nlp.leg_terms`)."""
    import casadi as ca

    ops = casadi_ops()
    q, d1, d2, d3, sig = (ca.SX.sym(n, 3) for n in ("q", "dq", "ddq", "dddq", "sigma"))
    cphi, sphi = ops.cos(q[2]), ops.sin(q[2])
    terms = kin.rotation_terms(d1[2], d2[2], d3[2])
    lin = (d1[0], d1[1], d2[0], d2[1], d3[0], d3[1])
    rates: list[list[Any]] = [[], [], []]
    for i in range(3):
        px, py, _, ux, uy = leg_terms(robot, i, q[0], q[1], cphi, sphi, sig[i], ops)
        t = (px - robot.base_xy[i, 0], py - robot.base_xy[i, 1])
        dt = kin.platform_point_derivatives(px - q[0], py - q[1], lin, d1[2], d2[2], terms)
        for k, rate in enumerate(kin.proximal_angle_derivatives(t, (ux, uy), dt[0:2], dt[2:4], dt[4:6],
                                                                 float(robot.l1[i]))):
            rates[k].append(rate)
    return ca.Function("joint_rates", [q, d1, d2, d3, sig], [ca.vertcat(*r) for r in rates])


class TimeNLP:
    """The time NLP for one robot, path size and number of collision slots (thread-safe,
    one solve at a time; build once, see :func:`get_time_nlp`)."""

    def __init__(self, robot: Robot, size: NLPSize, slots: int = 0) -> None:
        import casadi as ca

        self.robot, self.size, self.slots = robot, size, int(slots)
        self._lock = threading.Lock()
        path_nlp = get_nlp(robot, size, slots)
        self._path_nlp = path_nlp
        n = size.n_ctrl
        self.u_samples = sample_parameters(size)
        k = self.u_samples.size
        z = ca.SX.sym("z", (n - 2) * 3)
        lam = ca.SX.sym("lam")
        n_par = path_nlp.parameters(np.zeros(3), np.zeros(3), np.ones(3), 1.0, None).size
        par = ca.SX.sym("p", n_par)
        law = ca.SX.sym("law", k, 3)                  # (du, ddu, dddu) at each sample
        g_path, _ = path_nlp.constraints(z, par)
        start, goal, sigma = par[0:3], par[3:6], par[6:9]
        q = ca.vertcat(start.T, ca.reshape(z, 3, n - 2).T, goal.T)          # (n, 3)
        qs = [ca.mtimes(ca.DM(basis_matrix(n, self.u_samples, d)), q) for d in range(4)]
        rates = joint_rate_function(robot)
        lim = robot.limits
        inv = [1.0 / np.asarray(v, dtype=float) for v in
               (lim.max_velocity_rad_s, lim.max_acceleration_rad_s2, lim.max_jerk_rad_s3)]
        rows: list[list[Any]] = [[], [], []]
        for j in range(k):
            du, ddu, dddu = law[j, 0] / lam, law[j, 1] / lam ** 2, law[j, 2] / lam ** 3
            p0, p1, p2, p3 = (qs[d][j, :].T for d in range(4))
            v = p1 * du
            a = p2 * du ** 2 + p1 * ddu
            jk = p3 * du ** 3 + 3.0 * p2 * du * ddu + p1 * dddu
            out = rates(p0, v, a, jk, sigma)
            for m in range(3):
                rows[m].append(out[m] * ca.DM(inv[m]))
        g_kin = ca.vertcat(*[ca.vertcat(*r) for r in rows])
        self._n_rows = tuple(3 * len(r) for r in rows)
        self._n_path = int(g_path.numel())
        self._n_kin = int(g_kin.numel())
        x = ca.vertcat(z, lam)
        opts: dict[str, Any] = {
            **QUIET, **LEAN_LINEAR_SOLVES,     # each iteration solves its linear system several times
            "ipopt.max_iter": MAX_ITER, "ipopt.tol": 1e-4, "ipopt.constr_viol_tol": 1e-7,
            "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 5,
            "ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-2,
            # the exact Hessian (IPOPT's default): with the joint rates in closed form it is
            # affordable, and within the same iterations it finds faster paths on hard moves
            # than a quasi-Newton one (the benchmark's peers and objective rows)
        }
        # common subexpressions merged first: the legs' rows and their derivatives share many,
        # and CasADi differentiates the graph it gets
        g = ca.cse(ca.vertcat(g_path, g_kin))
        self._solver = ca.nlpsol("time_nlp", "ipopt", {"x": x, "p": ca.vertcat(par, ca.vec(law)), "f": lam,
                                                       "g": g}, opts)

    def law_at_samples(self, trajectory: Trajectory) -> np.ndarray:
        """The warm start's (du, ddu, dddu) at the sample parameters, shape (K, 3) (1/s**k)."""
        t = np.linspace(0.0, trajectory.duration_s, LAW_READINGS + 1)
        u, du, ddu, dddu = trajectory.parameter(t)
        u = np.maximum.accumulate(u)
        keep = np.concatenate([[True], np.diff(u) > 0.0])
        return np.stack([np.interp(self.u_samples, u[keep], d[keep]) for d in (du, ddu, dddu)], axis=1)

    def solve(self, path_parameters: np.ndarray, path_bounds: tuple[np.ndarray, np.ndarray],
              initial_control_points: np.ndarray, law: np.ndarray, limit_share: np.ndarray) -> TimeSolution:
        """Solve from the warm start.

        Parameters
        ----------
        path_parameters : ndarray
            The path NLP's parameters (:meth:`PathNLP.parameters`).
        path_bounds : (lbg, ubg)
            The path NLP's constraint bounds (:meth:`PathNLP.bounds`).
        initial_control_points : ndarray, shape (n_ctrl, 3)
            The warm start's path (its end rows are the ends).
        law : ndarray, shape (K, 3)
            :meth:`law_at_samples` of the warm start.
        limit_share : ndarray, shape (3,)
            The velocity, acceleration and jerk scaling (each limit's share that may be used).
        """
        lbg_p, ubg_p = path_bounds
        share = np.repeat(np.asarray(limit_share, dtype=float), self._n_rows)
        lbg = np.concatenate([lbg_p, -share])
        ubg = np.concatenate([ubg_p, share])
        q0 = np.asarray(initial_control_points, dtype=float)
        x0 = np.concatenate([q0[1:-1].ravel(), [1.0]])
        lbx = np.concatenate([np.full(x0.size - 1, -np.inf), [LAM_MIN]])
        ubx = np.concatenate([np.full(x0.size - 1, np.inf), [LAM_MAX]])
        p = np.concatenate([path_parameters, np.asarray(law, dtype=float).ravel(order="F")])
        t0 = time.perf_counter()
        with self._lock:
            res = self._solver(x0=x0, p=p, lbg=lbg, ubg=ubg, lbx=lbx, ubx=ubx)
            stats = self._solver.stats()
        ms = (time.perf_counter() - t0) * 1e3
        x = np.asarray(res["x"]).ravel()
        g = np.asarray(res["g"]).ravel()
        scale = np.concatenate([np.full(self._n_path, max(1.0, float(np.max(np.abs(ubg_p[np.isfinite(ubg_p)]),
                                                                            initial=1.0)))),
                                np.ones(self._n_kin)])
        viol = float(np.max(np.concatenate([[0.0], (lbg - g) / scale, (g - ubg) / scale])))
        # an iterate short of convergence is still a proposal (the planner checks, times and
        # verifies it exactly), so only a finite one that runs faster counts
        ok = bool(np.all(np.isfinite(x))) and float(x[-1]) < 1.0
        q = np.vstack([q0[0], x[:-1].reshape(-1, 3), q0[-1]])
        return TimeSolution(q, float(x[-1]), ok, str(stats.get("return_status", "unknown")),
                            int(stats.get("iter_count", -1)), ms, viol)


class PlannedLaw(Generator):
    """The time law the NLP planned its path for: the warm start's, run ``lam`` times as long.

    The planner times the NLP's path with it alone when no speed scaling applies (a scaled
    warm start's law is not the full-speed one that a scaled timing starts from): the
    certify step checks it exactly like any other proposal and the minimum-time NLP
    refines it.
    """

    name = "time NLP's law"

    def __init__(self, warm: Trajectory, lam: float) -> None:
        self._reparam, self._law = warm.reparam, warm.law.slowed(lam)

    def propose(self, problem: TimingProblem, incumbent: Certified | None) -> Proposal:
        if abs(self._reparam.u_end - problem.path.spans) > 1e-9 * problem.path.spans:
            raise NoProposal(f"{self.name}: planned for a path of {self._reparam.u_end:g} knot spans, "
                             f"not {problem.path.spans}")
        return Proposal(self.name, self._reparam, self._law)


_TIME_NLPS: BuildOnce[tuple[Robot, NLPSize, int], TimeNLP] = BuildOnce(lambda key: TimeNLP(*key))


def get_time_nlp(robot: Robot, size: NLPSize, slots: int = 0) -> TimeNLP:
    """The cached time NLP for (robot, size, collision slots); built on first use (thread-safe)."""
    return _TIME_NLPS.get((robot, size, int(slots)))
