"""The CasADi NLP that plans a platform path: built once per (robot, size), solved many times.

Decision variables: the interior control points Q[1..n-2] of a clamped cubic B-spline
(:mod:`needleplan.path`); Q[0] and Q[n-1] are the start and goal (parameters). The poses at
the collocation points are variables too, tied to the control points by linear equalities
(``c = B Q``): each nonlinear row below then depends on three variables, which keeps the
derivatives sparse (faster to build and to evaluate). The problem is the same; IPOPT's steps
are scaled differently, so on a hard request it may end in another local optimum. The analytic
IK of :mod:`needleplan.kinematics` gives the constraints at ``M`` collocation points per
knot span (the end points excluded: they are checked before any optimisation):

* reach: ``(|l1 - l2| + m)**2 <= d_i**2 <= (l1 + l2 - m)**2`` per leg, m the reach margin
  plus a small buffer (the bounds are numbers given at solve time, so margins need no
  rebuild);
* working mode: the branch signs sigma_i are parameters; ``sin(psi_i) = sigma_i sqrt(...)``
  fixes the elbow branch, and with the reach margin > 0 no leg can reach psi = 0 or 180 deg,
  so the mode cannot change;
* type-2: ``s * index >= type2_min + buffer`` with s the start's sign (a parameter);
* joint ranges (only when the robot has them): the angle from the start's joint angle (a
  parameter), ``atan2(c x u, c . u)``, lies within the range less the start's angle (numbers
  at solve time; continuous while a limited joint turns less than half a turn from its
  start, which the bounds enforce);
* a guard (optional, :mod:`~needleplan.planning.guards`, e.g. the needle tip outside the
  skin during an approach): ``n . P >= c`` for a platform point P, with the point (platform
  frame), n and c parameters, switched off by an infinite bound;
* step: each derivative control point ``3 (Q[j+1] - Q[j])`` has |d(x, y)| <= h_xy and
  rho |d phi| <= h_rot (numbers at solve time). This bounds how far the platform points
  travel between collocation points, so the margins between them follow from the
  margins at them (see :mod:`needleplan.planning.path_check`);
* collision slots (optional, ``slots`` per collocation point, :mod:`needleplan.collision.formulas`):
  ``n . X - c >= lower`` for a vertex X of the robot (an elbow or a platform point) and a
  line that separates it from an obstacle, all given at solve time (unused slots have
  ``lower = -inf``).

No NaN can reach the solver: square roots are of ``max(., eps)`` or of sums of squares
plus eps, and no division is by a quantity that can vanish.

Objective (all terms in mm**2; the rotation is scaled by rho, the platform radius):

* ``W_LENGTH * sum |dQ|**2``: short paths and evenly spread control points;
* ``W_SMOOTH * sum |d2Q|**2``: low curvature;
* ``W_JOINT * sum (l1 |du_theta|)**2`` over collocation points: small joint motion (elbow
  displacement);
* ``W_REACH * sum max(0, m_soft - margin)**2`` with m_soft = margin + REACH_SOFT_MM, and
  ``W_TYPE2 * sum max(0, t_soft - s * index)**2`` with t_soft = type2_min + TYPE2_SOFT:
  clearance from the reach boundaries and from type-2 singularities where it is cheap.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..arrays import sorted_unique
from ..cache import BuildOnce
from ..collision.formulas import SLOT_WIDTH, slot_residual
from ..path import DEGREE, basis_matrix, clamped_knots
from ..robot import Robot
from ..solver_options import QUIET
from .guards import HalfPlaneGuard

W_LENGTH = 1.0
W_SMOOTH = 2.0
W_JOINT = 0.5
W_REACH = 0.2
REACH_SOFT_MM = 10.0
W_TYPE2 = 2000.0
TYPE2_SOFT = 0.3

EPS_SQRT = 1e-9
#: IPOPT's iteration limit: a converging solve takes a few dozen, so more only lengthens the
#: failures that the next initial guess replaces (benchmarks/tail.py measures the spread).
MAX_ITER = 150
N_PARAMS = 18
#: A limited joint stays this far inside half a turn from its start (the atan2 row wraps there).
HALF_TURN_GUARD_RAD = 0.05


#: Extra collocation points near each end (as fractions of a knot span from it): a path that
#: starts close to a margin may dip between the fixed end and the first regular point.
END_POINTS = (0.1, 0.25)


@dataclass(frozen=True)
class NLPSize:
    """Discretisation: ``n_ctrl`` control points, ``colloc_per_span`` collocation points per
    knot span (and ``END_POINTS`` more near each end)."""

    n_ctrl: int = 10
    colloc_per_span: int = 2

    @property
    def spans(self) -> int:
        return self.n_ctrl - DEGREE

    def is_end_point(self, u: float) -> bool:
        """Whether collocation parameter ``u`` is one of the extra points near an end."""
        return any(abs(u - e) < 1e-12 or abs(u - (self.spans - e)) < 1e-12 for e in END_POINTS)

    def collocation_u(self) -> np.ndarray:
        """Collocation parameters, shape (C,), increasing, end points excluded."""
        m = self.spans * self.colloc_per_span
        regular = np.linspace(0.0, self.spans, m + 1)[1:-1]
        near = np.array(END_POINTS, dtype=float)
        return sorted_unique(np.concatenate([near, regular, self.spans - near]))


@dataclass(frozen=True)
class NLPSolution:
    """Raw solver output.

    Attributes
    ----------
    control_points : ndarray, shape (n_ctrl, 3)
    cost : float
    success : bool
        The last iterate is finite and no constraint is violated by more than 1e-6 times
        the largest finite bound: the squared outer reach radius less the margin (about
        8.7e4 mm² for the coursework robot), or the step bound of a long move when that is larger,
        so about 0.1 or more in rows of other units such as the type-2 index; the dense path
        check, not this flag, decides whether a path is used.
    status : str
        IPOPT return status.
    iterations : int
    solve_ms : float
    max_violation : float
        Largest constraint violation (in the constraint's units).
    """

    control_points: np.ndarray
    cost: float
    success: bool
    status: str
    iterations: int
    solve_ms: float
    max_violation: float


def _soft_hinge_sq(x: Any, width: float, ops: Any) -> Any:
    """A smooth ``max(0, x)**2``: ``((x + sqrt(x**2 + width**2)) / 2)**2``.

    A plain squared hinge has a jump in its second derivative, which stalls IPOPT's
    Newton steps on long detours; this one is smooth and differs by at most width**2 / 4.
    """
    return ((x + ops.sqrt(x * x + width * width)) / 2.0) ** 2


def leg_terms(robot: Robot, i: int, x: Any, y: Any, cos_phi: Any, sin_phi: Any, sigma: Any,
              ops: Any) -> tuple[Any, Any, Any, Any, Any]:
    """Leg ``i``'s analytic IK in NaN-free form (CasADi symbols or numbers): its platform
    point (px, py) mm, the squared base-to-platform distance d_sq mm**2 and the proximal
    link's unit direction (ux, uy) in the branch of sign ``sigma`` (the joint angle is
    ``atan2(uy, ux)``)."""
    l1, l2 = robot.l1[i], robot.l2[i]
    px, py = kin.platform_point(x, y, cos_phi, sin_phi, robot.platform_xy[i, 0], robot.platform_xy[i, 1])
    tx, ty = px - robot.base_xy[i, 0], py - robot.base_xy[i, 1]
    d_sq = tx * tx + ty * ty
    cpsi = kin.elbow_cosine(d_sq, l1, l2)
    spsi = sigma * ops.sqrt(ops.fmax(1.0 - cpsi * cpsi, EPS_SQRT))
    ux, uy = kin.proximal_direction(tx, ty, cpsi, spsi, l1, l2, d_sq + EPS_SQRT)
    return px, py, d_sq, ux, uy


def _point_function(robot: Robot, limited: list[bool], slots: int) -> Any:
    """The rows and cost terms of one collocation pose, as a CasADi function
    ``(pose (3), p[6:N_PARAMS], slot numbers (slots * SLOT_WIDTH)) -> (d_sq (3), type-2 row,
    joint rows (one per limited joint), guard row, slot rows (slots), clearance cost, the
    proximal directions (6))``; p as :meth:`PathNLP.parameters` (here without the ends: the
    branch signs, the type-2 side, the guard and the start's joint angles)."""
    import casadi as ca

    ops = casadi_ops()
    pose = ca.SX.sym("pose", 3)
    prm = ca.SX.sym("prm", N_PARAMS - 6)       # p without the ends
    slot_par = ca.SX.sym("slot", slots * SLOT_WIDTH)
    x, y, phi = pose[0], pose[1], pose[2]
    sigma, t2sign = prm[0:3], prm[3]
    plane_n, plane_c, guard_pt = prm[4:6], prm[6], prm[7:9]
    ref_c, ref_s = ca.cos(prm[9:12]), ca.sin(prm[9:12])
    l1, l2 = robot.l1, robot.l2
    m_soft = robot.planning.reach_margin_mm + REACH_SOFT_MM
    t_soft = robot.planning.type2_min + TYPE2_SOFT
    cphi, sphi = ops.cos(phi), ops.sin(phi)
    u_dist, e_vec, dirs, elbows, d_sqs, joint = [], [], [], [], [], []
    clear: Any = 0
    for i in range(3):
        px, py, d_sq, ux, uy = leg_terms(robot, i, x, y, cphi, sphi, sigma[i], ops)
        dirs += [ux, uy]
        mx, my = robot.base_xy[i, 0] + l1[i] * ux, robot.base_xy[i, 1] + l1[i] * uy
        elbows.append((mx, my))
        u_dist.append(((px - mx) / l2[i], (py - my) / l2[i]))
        e_vec.append((px - x, py - y))
        d_sqs.append(d_sq)
        d = ops.sqrt(d_sq + EPS_SQRT)
        outer, inner = kin.reach_terms(d, l1[i], l2[i], ops)
        clear += _soft_hinge_sq(m_soft - outer, 1.0, ops) + _soft_hinge_sq(m_soft - inner, 1.0, ops)
        if limited[i]:
            cm, sm = ref_c[i], ref_s[i]
            joint.append(ops.atan2(cm * uy - sm * ux, cm * ux + sm * uy))
    gx, gy = kin.platform_point(x, y, cphi, sphi, guard_pt[0], guard_pt[1])
    guard = plane_n[0] * gx + plane_n[1] * gy - plane_c
    idx = kin.type2_determinant(u_dist, e_vec, robot.platform_rho_mm)
    clear += (W_TYPE2 / W_REACH) * _soft_hinge_sq(t_soft - t2sign * idx, 0.02, ops)
    rows = [slot_residual([slot_par[j * SLOT_WIDTH + w] for w in range(SLOT_WIDTH)], elbows, x, y, cphi, sphi)
            for j in range(slots)]
    return ca.Function("point", [pose, prm, slot_par],
                       [ca.vertcat(*d_sqs), t2sign * idx, ca.vertcat(*joint), guard, ca.vertcat(*rows), clear,
                        ca.vertcat(*dirs)])


def _directions_function(robot: Robot) -> Any:
    """The proximal links' unit directions at a pose, as a CasADi function
    ``(pose (3), sigma (3)) -> (6,)``."""
    import casadi as ca

    ops = casadi_ops()
    pose, sigma = ca.SX.sym("pose", 3), ca.SX.sym("sigma", 3)
    cphi, sphi = ops.cos(pose[2]), ops.sin(pose[2])
    dirs = []
    for i in range(3):
        _, _, _, ux, uy = leg_terms(robot, i, pose[0], pose[1], cphi, sphi, sigma[i], ops)
        dirs += [ux, uy]
    return ca.Function("directions", [pose, sigma], [ca.vertcat(*dirs)])


def casadi_ops() -> SimpleNamespace:
    import casadi as ca

    return SimpleNamespace(sin=ca.sin, cos=ca.cos, sqrt=ca.sqrt, atan2=ca.atan2,
                           fmin=ca.fmin, fmax=ca.fmax, fabs=ca.fabs)


class PathNLP:
    """The path NLP for one robot and one size; thread-safe (one solve at a time).

    Parameters
    ----------
    robot : Robot
    size : NLPSize
    slots : int
        Collision slots per collocation point (0: none).
    """

    def __init__(self, robot: Robot, size: NLPSize = NLPSize(), slots: int = 0) -> None:
        import casadi as ca

        self.robot = robot
        self.size = size
        self.slots = int(slots)
        self._lock = threading.Lock()
        n = size.n_ctrl
        rho = robot.platform_rho_mm
        self._rho = rho

        z = ca.SX.sym("z", (n - 2) * 3)
        # start(3), goal(3), sigma(3), type-2 sign(1), guard normal(2), offset(1), point(2),
        # start joint angles(3)
        par = ca.SX.sym("p", N_PARAMS)
        start, goal, sigma = par[0:3], par[3:6], par[6:9]
        u_c = size.collocation_u()
        ncol = u_c.size
        n_slot_par = ncol * self.slots * SLOT_WIDTH
        slot_par = ca.SX.sym("s", n_slot_par)
        rows = [start.T] + [z[3 * j: 3 * j + 3].T for j in range(n - 2)] + [goal.T]
        q = ca.vertcat(*rows)             # (n, 3)
        # The collocation poses are variables of their own, tied to the control points by
        # linear equalities: every nonlinear row then depends on one pose (three variables),
        # so the derivatives CasADi builds and IPOPT evaluates are sparse; written in the
        # control points, each row would depend on twelve and the Hessian be dense.
        cvar = ca.SX.sym("c", ncol * 3)
        c = ca.reshape(cvar, 3, ncol).T   # (C, 3) collocation poses
        c_of_q = ca.mtimes(ca.DM(basis_matrix(n, u_c)), q)
        limited = [robot.limits.position_limited(i) for i in range(3)]
        point = _point_function(robot, limited, self.slots)
        ends = _directions_function(robot)

        g_reach: list[Any] = []
        g_guard: list[Any] = []
        g_t2: list[Any] = []
        g_joint: list[Any] = []
        g_slot: list[Any] = []
        cost_joint: Any = 0
        cost_clear: Any = 0
        l1 = robot.l1
        # start, collocation points, goal: the joint-motion term runs over all of them,
        # the constraints over the collocation points only (the ends are fixed).
        # the extra end points constrain only: the objective sees the regular points, so that
        # they do not reshape the path
        prev_dir: Any = ends(start, sigma)
        for k in range(ncol + 1):
            if k == ncol:
                dirs = ends(goal, sigma)
            else:
                sp = slot_par[k * self.slots * SLOT_WIDTH: (k + 1) * self.slots * SLOT_WIDTH]
                d_sq, t2, joint, guard_row, slot_rows, clear, dirs = point(c[k, :].T, par[6:N_PARAMS], sp)
                g_reach.append(d_sq)
                g_t2.append(t2)
                g_guard.append(guard_row)
                if any(limited):
                    g_joint.append(joint)
                if self.slots:
                    g_slot.append(slot_rows)
                if size.is_end_point(float(u_c[k])):
                    continue
                cost_clear += clear
            for i in range(3):
                cost_joint += (l1[i] ** 2) * ((dirs[2 * i] - prev_dir[2 * i]) ** 2
                                              + (dirs[2 * i + 1] - prev_dir[2 * i + 1]) ** 2)
            prev_dir = dirs

        # Derivative control points dq_j = 3 (Q[j+1] - Q[j]) / den_j, den_j = t[j+4] - t[j+1],
        # bound the curve's speed (the step constraints). The length term weighs them by
        # den_j: its minimum spaces the control points in proportion to den_j (Greville
        # spacing), i.e. a path whose speed in u is even, ends included.
        knots = clamped_knots(n)
        den_np = knots[4: 4 + n - 1] - knots[1: n]
        den = ca.DM(den_np)
        scale = ca.DM([[1.0, 1.0, rho]])
        dq = (q[1:, :] - q[:-1, :]) * ca.repmat(scale, n - 1, 1) * ca.repmat(DEGREE / den, 1, 3)
        d2q = dq[1:, :] - dq[:-1, :]
        length = ca.sum1(ca.sum2(dq * dq) * den)
        cost = (W_LENGTH * length + W_SMOOTH * ca.sumsqr(d2q)) / DEGREE ** 2 \
            + W_JOINT * cost_joint + W_REACH * cost_clear
        g_step_xy = dq[:, 0] ** 2 + dq[:, 1] ** 2
        g_step_rot = dq[:, 2] ** 2
        g = ca.vertcat(*g_reach, *g_t2, *g_joint, g_step_xy, g_step_rot, *g_guard, *g_slot)
        self._n_joint = sum(limited) * ncol
        self._limited = np.array(limited)
        self._n_guard = ncol
        self._n_step = n - 1
        self._n_slot_par = n_slot_par
        self._n_tie = 3 * ncol
        par = ca.vertcat(par, slot_par)
        opts: dict[str, Any] = {
            **QUIET,
            # tol is on the scaled KKT error: 1e-4 ends one iteration earlier than 1e-6 with the
            # same objective to 1e-10 here; feasibility keeps its own, tight tolerance
            "ipopt.max_iter": MAX_ITER, "ipopt.tol": 1e-4, "ipopt.constr_viol_tol": 1e-7,
            "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 5,
            # monotone barrier from a small mu: the initial guesses are good (often feasible),
            # so there is little to gain from starting far inside (fewer iterations than
            # IPOPT's adaptive default on the benchmark's moves, as many planned)
            "ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-2,
        }
        tie = cvar - ca.reshape(c_of_q.T, ncol * 3, 1)
        self._solver = ca.nlpsol("path_nlp", "ipopt", {"x": ca.vertcat(z, cvar), "p": par, "f": cost,
                                                         "g": ca.vertcat(g, tie)}, opts)
        lifted = ca.Function("g_lifted", [z, cvar, par], [g, cost])
        self._colloc = ca.Function("colloc", [z, par], [ca.reshape(c_of_q.T, ncol * 3, 1)])
        zs, ps = ca.SX.sym("z", z.numel()), ca.SX.sym("p", par.numel())
        g_z, cost_z = lifted(zs, self._colloc(zs, ps), ps)
        self._g_fun = ca.Function("g", [zs, ps], [g_z, cost_z])

    @property
    def constraints(self) -> Any:
        """The CasADi function ``(z, p) -> (g, cost)`` of the constraint rows (in the order
        :meth:`bounds` gives) and the objective; ``z`` the interior control points
        flattened, ``p`` :meth:`parameters` (other NLPs over the same path compose it)."""
        return self._g_fun

    # -----------------------------------------------------------------------------------
    def bounds(self, reach_margin_mm: float, reach_buffer_mm: float, type2_min: float,
               type2_buffer: float, joint_buffer_rad: float, step_xy_mm: float,
               step_rot_mm: float, guard: bool = False, *, start_theta_rad: np.ndarray | None = None,
               reach_floor_mm: np.ndarray | None = None, type2_floor: float | None = None,
               ramp_spans: float = 1.0, extra_reach_mm: np.ndarray | None = None,
               extra_type2: np.ndarray | None = None,
               slot_lower: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Constraint bounds (lbg, ubg) for given margins; buffers taper to 0 at the ends
        (the end points themselves are fixed and checked separately).

        ``start_theta_rad`` (3,): the start's continuous joint angles (the joint ranges are
        relative to them; needed when the robot has ranges). ``reach_floor_mm`` (3,) and
        ``type2_floor``: a start inside its margins (:mod:`.recovery`): the bounds ramp from
        these to the required ones over the first ``ramp_spans`` knot spans.
        ``extra_reach_mm``, ``extra_type2`` (C,): more buffer at each collocation point (a
        local tightening where the dense check failed), tapered like the buffers.
        ``slot_lower``: the collision slots' lower bounds, shape (C * slots,) (None: every
        slot off)."""
        r = self.robot
        u_c = self.size.collocation_u()
        taper = np.minimum(1.0, np.minimum(u_c, self.size.spans - u_c))    # 0 at ends, 1 a span in
        ramp = np.minimum(1.0, u_c / ramp_spans)[:, None]                    # (C, 1): 0 at the start
        more_r = np.zeros(u_c.size) if extra_reach_mm is None else np.asarray(extra_reach_mm, dtype=float)
        more_t = np.zeros(u_c.size) if extra_type2 is None else np.asarray(extra_type2, dtype=float)
        # a local buffer reaches its full size a quarter span from an end (the regular buffers
        # a span): where the dense check failed near an end, it must bite there
        steep = np.minimum(1.0, 4.0 * np.minimum(u_c, self.size.spans - u_c))
        m = np.broadcast_to((reach_margin_mm + reach_buffer_mm * taper + more_r * steep)[:, None], (u_c.size, 3))
        if reach_floor_mm is not None:
            floor = np.minimum(np.asarray(reach_floor_mm, dtype=float)[None, :], m)
            m = floor + (m - floor) * ramp
        inner, outer = kin.reach_radii(r.l1[None, :], r.l2[None, :], m)   # (C, 3)
        lo, hi = inner ** 2, np.maximum(outer, 0.0) ** 2
        t2 = type2_min + type2_buffer * taper + more_t * steep
        if type2_floor is not None:
            t2f = min(type2_floor, type2_min)
            t2 = t2f + (t2 - t2f) * ramp[:, 0]
        lbg = [lo.ravel(), t2]
        ubg = [hi.ravel(), np.full(t2.shape, np.inf)]
        if self._n_joint:
            if start_theta_rad is None:
                raise ValueError("the robot has joint ranges: give start_theta_rad")
            jlo, jhi = r.limits.position_bounds()
            ref = np.asarray(start_theta_rad, dtype=float)
            half = np.pi - HALF_TURN_GUARD_RAD
            rel_lo = np.maximum(jlo - ref, -half)[self._limited]
            rel_hi = np.minimum(jhi - ref, half)[self._limited]
            buf = joint_buffer_rad * taper[:, None]
            mid = (rel_lo + rel_hi)[None, :] / 2.0          # a range narrower than twice the buffer
            lbg.append(np.minimum(rel_lo[None, :] + buf, mid).ravel())
            ubg.append(np.maximum(rel_hi[None, :] - buf, mid).ravel())
        lbg += [np.full(self._n_step, -np.inf), np.full(self._n_step, -np.inf)]   # one-sided: 0 is degenerate
        ubg += [np.full(self._n_step, step_xy_mm ** 2), np.full(self._n_step, step_rot_mm ** 2)]
        # guard n . P >= c: off (-inf) unless a guard is given
        lbg.append(reach_buffer_mm * taper if guard else np.full(self._n_guard, -np.inf))
        ubg.append(np.full(self._n_guard, np.inf))
        n_slot = self._n_slot_par // SLOT_WIDTH
        lbg.append(np.full(n_slot, -np.inf) if slot_lower is None else np.asarray(slot_lower, dtype=float))
        ubg.append(np.full(n_slot, np.inf))
        return np.concatenate(lbg), np.concatenate(ubg)

    def solve(self, start: np.ndarray, goal: np.ndarray, sigma: np.ndarray, type2_sign: float,
              initial_control_points: np.ndarray, bounds: tuple[np.ndarray, np.ndarray],
              guard: HalfPlaneGuard | None = None, start_theta_rad: np.ndarray | None = None,
              slot_params: np.ndarray | None = None) -> NLPSolution:
        """Solve from an initial guess (shape (n_ctrl, 3); its end rows are ignored).

        ``guard`` is kept when the bounds were made with ``guard=True`` (ignored otherwise).
        ``start_theta_rad``: the start's continuous joint angles, the reference of the
        joint-range rows (the same as given to :meth:`bounds`); ``slot_params`` are the
        collision slots' numbers, shape (C * slots * 9,).
        """
        par = self.parameters(start, goal, sigma, type2_sign, guard, start_theta_rad, slot_params)
        x0 = np.asarray(initial_control_points, dtype=float)[1:-1].ravel()
        lbg, ubg = bounds
        if np.any(np.isnan(lbg) | np.isnan(ubg) | (lbg > ubg) | (lbg == np.inf) | (ubg == -np.inf)) \
                or not np.all(np.isfinite(x0)):
            # bounds no path can meet (never expected): a failed solve, not a solver error
            return NLPSolution(np.asarray(initial_control_points, dtype=float), float("inf"), False,
                               "ill-posed bounds", 0, 0.0, float("inf"))
        t0 = time.perf_counter()
        with self._lock:
            w0 = np.concatenate([x0, np.asarray(self._colloc(x0, par)).ravel()])
            tie = np.zeros(self._n_tie)
            res = self._solver(x0=w0, p=par, lbg=np.concatenate([lbg, tie]), ubg=np.concatenate([ubg, tie]))
            stats = self._solver.stats()
        ms = (time.perf_counter() - t0) * 1e3
        z = np.asarray(res["x"]).ravel()[: x0.size]
        g = np.asarray(self._g_fun(z, par)[0]).ravel()
        viol = float(np.max(np.concatenate([[0.0], lbg - g, g - ubg])))
        status = str(stats.get("return_status", "unknown"))
        # A primal-feasible last iterate is a usable path even when IPOPT stopped before
        # proving optimality (iteration limit, tiny steps): the dense check decides.
        ok = bool(np.all(np.isfinite(z))) and \
            viol <= 1e-6 * max(1.0, float(np.max(np.abs(ubg[np.isfinite(ubg)]), initial=1.0)))
        q = np.vstack([start, z.reshape(-1, 3), goal])
        return NLPSolution(q, float(res["f"]), ok, status, int(stats.get("iter_count", -1)), ms, viol)

    def cost_lower_bound(self, start: np.ndarray, goal: np.ndarray, mode: str) -> float:
        """A lower bound on the objective of any path from start to goal in ``mode``.

        The length term is at least ``|W (goal - start)|**2 / sum(den_j)`` (Cauchy-Schwarz
        over the derivative control points), the joint term at least
        ``sum_i l1_i**2 |u_i(goal) - u_i(start)|**2 / (C + 1)``; the others are >= 0. Used to
        skip working modes that cannot beat the best plan found so far.
        """
        n = self.size.n_ctrl
        knots = clamped_knots(n)
        den = knots[4: 4 + n - 1] - knots[1: n]
        w = np.array([1.0, 1.0, self._rho])
        length = W_LENGTH * float(np.sum(((goal - start) * w) ** 2)) / float(np.sum(den))
        th = kin.joint_angles(self.robot, np.stack([start, goal]), mode)
        chord_sq = 2.0 - 2.0 * np.cos(th[1] - th[0])       # |u(goal) - u(start)|**2
        regular = sum(not self.size.is_end_point(float(u)) for u in self.size.collocation_u())
        joint = W_JOINT * float(np.sum(self.robot.l1 ** 2 * chord_sq)) / (regular + 1)
        return length + joint

    def parameters(self, start: np.ndarray, goal: np.ndarray, sigma: np.ndarray, type2_sign: float,
                   guard: HalfPlaneGuard | None, start_theta_rad: np.ndarray | None = None,
                   slot_params: np.ndarray | None = None) -> np.ndarray:
        """The parameter vector of a solve (the ends, the branch signs, the type-2 side, the
        guard, the start's joint angles, the collision slots), shape (N_PARAMS + slots,)."""
        g = (0.0, 0.0, 0.0, 0.0, 0.0) if guard is None else (*guard.normal, guard.offset_mm, *guard.point_mm)
        ref = np.zeros(3) if start_theta_rad is None else np.asarray(start_theta_rad, dtype=float)
        slots = np.zeros(self._n_slot_par) if slot_params is None else np.asarray(slot_params, dtype=float).ravel()
        return np.concatenate([start, goal, sigma, [type2_sign], g, ref, slots])

    def evaluate(self, control_points: np.ndarray, start: np.ndarray, goal: np.ndarray,
                 sigma: np.ndarray, type2_sign: float, guard: HalfPlaneGuard | None = None,
                 start_theta_rad: np.ndarray | None = None,
                 slot_params: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Constraint values and cost at given control points (for tests and diagnosis)."""
        par = self.parameters(start, goal, sigma, type2_sign, guard, start_theta_rad, slot_params)
        g, f = self._g_fun(np.asarray(control_points, dtype=float)[1:-1].ravel(), par)
        return np.asarray(g).ravel(), float(f)


_NLPS: BuildOnce[tuple[Robot, NLPSize, int], PathNLP] = BuildOnce(lambda key: PathNLP(*key))


def get_nlp(robot: Robot, size: NLPSize = NLPSize(), slots: int = 0) -> PathNLP:
    """The cached NLP for (robot, size, collision slots); built on first use (thread-safe)."""
    return _NLPS.get((robot, size, int(slots)))
