"""Minimum-time jerk-limited motion along a path: a fixed-size NLP (CasADi, IPOPT).

The timing parameter w runs from 0 to W along the path (see :mod:`needleplan.timing.reparam`).
K + 1 nodes ``0 = w_0 < ... < w_K = W`` are fixed; between two nodes the motion has a
constant jerk ``j_k`` for a time ``dt_k``. The variables are the piece durations dt (K,),
the speed v and acceleration a at every node (K + 1,) and the jerks j (K,)::

    minimise   sum(dt)
    subject to w_{k+1} - w_k = v_k dt_k + a_k dt_k**2 / 2 + j_k dt_k**3 / 6   (exact cubic)
               v_{k+1} = v_k + a_k dt_k + j_k dt_k**2 / 2
               a_{k+1} = a_k + j_k dt_k
               v_0 = a_0 = v_K = a_K = 0,  v_k >= 0,  dt_k >= DT_MIN T0
               and at every node, for every coordinate i with derivatives e1, e2, e3 in w
               there (the chain rule, :func:`~needleplan.timing.pieces.chain_rule3`):
               |e1 v|                      <= V_i     (a bound on v_k)
               |e2 v**2 + e1 a|            <= A_i
               |e3 v**3 + 3 e2 v a + e1 j| <= J_i     (the jerk of the piece before and after)
               and the same three in the middle (in time) of every piece, with e1, e2, e3
               interpolated linearly in w between the piece's nodes

Where the path's third derivative jumps (at its knots, where the caller puts nodes), the
jerk row of each side uses that side's e3. The limits hold at the nodes and (up to the
interpolation) the pieces' middles; the certify step checks the timed motion densely and
slows it where needed.

The problem is solved in units that make it O(1) whatever the move's size: w over its end
W and time over the guess's duration T0 (so a move of a micrometre converges as one of a
decimetre). The solver for a (K, m) is built once and shared between threads, one solve at
a time; IPOPT is stopped after MAX_ITER iterations (benchmarks/RESULTS.md gives the
iteration counts and times measured).

Units: seconds and units of w; limits in units of the coordinates per s, s**2, s**3.
"""

from __future__ import annotations

import threading
from typing import Any, NamedTuple

import numpy as np

from ..cache import BuildOnce
from ..solver_options import LEAN_LINEAR_SOLVES, QUIET
from .generator import NoProposal
from .pieces import chain_rule3, piece_state

DT_MIN = 1e-5          # shortest piece, as a share of the guess's duration: no piece collapses
MAX_ITER = 50          # IPOPT iterations


class MinimumTimeFailed(NoProposal):
    """The minimum-time NLP has no answer: IPOPT did not converge, or the data are not finite."""


class MotionAtNodes(NamedTuple):
    """A piecewise-constant-jerk motion through the nodes.

    Attributes
    ----------
    dt_s : ndarray, shape (K,)
        Piece durations.
    v, a : ndarray, shape (K + 1,)
        Speed and acceleration of w at the nodes (w per s, per s**2).
    jerk : ndarray, shape (K,)
        Constant jerk of w in each piece (w per s**3).
    """

    dt_s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    jerk: np.ndarray


class NodeDerivatives(NamedTuple):
    """Coordinate derivatives in w at the nodes.

    Attributes
    ----------
    w : ndarray, shape (K + 1,)
        The nodes, increasing from 0 to W.
    e1, e2 : ndarray, shape (K + 1, m)
        First and second derivatives of every coordinate in w.
    e3_before, e3_after : ndarray, shape (K + 1, m)
        Third derivative on the side of the piece before and after each node (equal except
        at a knot of the path).
    """

    w: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    e3_before: np.ndarray
    e3_after: np.ndarray


class MinimumTimeNLP:
    """The NLP above for K pieces and m coordinates; thread-safe (one solve at a time)."""

    def __init__(self, pieces: int, coordinates: int) -> None:
        import casadi as ca

        k_n, m = pieces, coordinates
        self.pieces, self.coordinates = k_n, m
        dt, v, a, j = (ca.SX.sym(n, s) for n, s in (("dt", k_n), ("v", k_n + 1), ("a", k_n + 1), ("j", k_n)))
        w = ca.SX.sym("w", k_n + 1)
        e1, e2, e3b, e3a, vel, acc, jerk = (ca.SX.sym(n, k_n + 1, m)
                                            for n in ("e1", "e2", "e3b", "e3a", "V", "A", "J"))
        rows: list[Any] = []
        for k in range(k_n):
            end = piece_state(w[k], v[k], a[k], j[k], dt[k])
            rows += [end[0] - w[k + 1], end[1] - v[k + 1], end[2] - a[k + 1]]
        n_eq = len(rows)
        for k in range(k_n + 1):
            for i in range(m):
                sides = ([(e3b, j[k - 1])] if k > 0 else []) + ([(e3a, j[k])] if k < k_n else [])
                for n, (e3, jk) in enumerate(sides):
                    _, joint_acc, joint_jerk = chain_rule3(e1[k, i], e2[k, i], e3[k, i], v[k], a[k], jk)
                    if n == 0:
                        rows.append(joint_acc / acc[k, i])
                    rows.append(joint_jerk / jerk[k, i])
        # the middle of every piece, its coordinate derivatives interpolated between the nodes
        for k in range(k_n):
            w_m, v_m, a_m = piece_state(w[k], v[k], a[k], j[k], dt[k] / 2.0)
            lam = (w_m - w[k]) / (w[k + 1] - w[k])
            for i in range(m):
                d1 = (1 - lam) * e1[k, i] + lam * e1[k + 1, i]
                d2 = (1 - lam) * e2[k, i] + lam * e2[k + 1, i]
                d3 = (1 - lam) * e3a[k, i] + lam * e3b[k + 1, i]
                joint_vel, joint_acc, joint_jerk = chain_rule3(d1, d2, d3, v_m, a_m, j[k])
                rows += [joint_vel / vel[k, i], joint_acc / acc[k, i], joint_jerk / jerk[k, i]]
        g = ca.vertcat(*rows)
        self._lbg = np.concatenate([np.zeros(n_eq), -np.ones(g.numel() - n_eq)])
        self._ubg = np.concatenate([np.zeros(n_eq), np.ones(g.numel() - n_eq)])
        x = ca.vertcat(dt, v, a, j)
        p = ca.vertcat(w, *(ca.vec(s) for s in (e1, e2, e3b, e3a, vel, acc, jerk)))
        opts: dict[str, Any] = {
            **QUIET, **LEAN_LINEAR_SOLVES, "ipopt.max_iter": MAX_ITER,
            "show_eval_warnings": False, "calc_lam_p": False,
            # the first law is feasible, so a small monotone barrier suffices; feasibility is
            # tight so that the pieces join up to rounding (the law is checked to 1e-9)
            "ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-4, "ipopt.tol": 1e-4,
            "ipopt.constr_viol_tol": 1e-10,
            # solved in O(1) units (LEAN_LINEAR_SOLVES), where the least-squares estimate of the
            # first multipliers also only costs time
            "ipopt.constr_mult_init_max": 0,
        }
        self._solver = ca.nlpsol("minimum_time", "ipopt", {"x": x, "p": p, "f": ca.sum1(dt), "g": g}, opts)
        self._lock = threading.Lock()

    def solve(self, nodes: NodeDerivatives, limits: np.ndarray, guess: MotionAtNodes) -> MotionAtNodes:
        """Minimum-time motion through ``nodes``.

        Parameters
        ----------
        nodes : NodeDerivatives with K + 1 nodes (increasing, from 0) and m coordinates.
        limits : ndarray, shape (3, K + 1, m)
            Velocity, acceleration and jerk limits of every coordinate at every node.
        guess : MotionAtNodes
            Initial guess; its duration sets the time unit, its speeds are lowered to the
            velocity bound and its pieces lengthened to the shortest allowed.

        Raises ValueError when the arrays do not match the NLP's size, MinimumTimeFailed when
        they are not finite or IPOPT does not converge.
        """
        k_n, m = self.pieces, self.coordinates
        shapes = [(nodes.w, (k_n + 1,)), (limits, (3, k_n + 1, m)), (guess.dt_s, (k_n,)), (guess.v, (k_n + 1,)),
                  (guess.a, (k_n + 1,)), (guess.jerk, (k_n,))]
        shapes += [(e, (k_n + 1, m)) for e in (nodes.e1, nodes.e2, nodes.e3_before, nodes.e3_after)]
        if any(np.shape(x) != shape for x, shape in shapes):
            raise ValueError(f"node data do not match the NLP's size ({k_n} pieces, {m} coordinates)")
        w_end, t_end = float(nodes.w[-1]), float(np.sum(guess.dt_s))
        if not (w_end > 0.0 and t_end > 0.0 and all(np.all(np.isfinite(x)) for x, _ in shapes)):
            raise MinimumTimeFailed("minimum-time NLP: node data or guess not finite, or of no length")
        # units: w / w_end and t / t_end, so that every variable and row is of order one
        e1, e2 = nodes.e1 * w_end, nodes.e2 * w_end ** 2
        e3b, e3a = nodes.e3_before * w_end ** 3, nodes.e3_after * w_end ** 3
        lim = limits * np.array([t_end, t_end ** 2, t_end ** 3])[:, None, None]
        v_scale, a_scale, j_scale = w_end / t_end, w_end / t_end ** 2, w_end / t_end ** 3
        v_cap = np.min(lim[0] / np.maximum(np.abs(e1), 1e-300), axis=1)
        v_cap[0] = v_cap[-1] = 0.0
        inf = np.full(k_n, np.inf)
        lbx = np.concatenate([np.full(k_n, DT_MIN), np.zeros(k_n + 1), [0.0], -inf[1:], [0.0], -inf])
        ubx = np.concatenate([inf, v_cap, [0.0], inf[1:], [0.0], inf])
        x0 = np.concatenate([np.maximum(guess.dt_s / t_end, DT_MIN), np.minimum(guess.v / v_scale, v_cap),
                             guess.a / a_scale, guess.jerk / j_scale])
        p = np.concatenate([nodes.w / w_end] + [np.ravel(s, order="F") for s in (e1, e2, e3b, e3a, lim[0], lim[1],
                                                                                   lim[2])])
        with self._lock:
            sol = self._solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg)
            stats = self._solver.stats()
        x = np.asarray(sol["x"]).ravel()
        if not stats["success"] or not np.all(np.isfinite(x)):
            raise MinimumTimeFailed(f"minimum-time NLP: IPOPT did not converge ({stats['return_status']})")
        return MotionAtNodes(x[:k_n] * t_end, x[k_n:2 * k_n + 1] * v_scale, x[2 * k_n + 1:3 * k_n + 2] * a_scale,
                             x[3 * k_n + 2:] * j_scale)


_NLPS: BuildOnce[tuple[int, int], MinimumTimeNLP] = BuildOnce(lambda key: MinimumTimeNLP(*key))


def minimum_time_nlp(pieces: int, coordinates: int) -> MinimumTimeNLP:
    """The cached NLP for (pieces, coordinates); built on first use (thread-safe)."""
    return _NLPS.get((pieces, coordinates))
