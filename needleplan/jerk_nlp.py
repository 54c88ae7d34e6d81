"""Minimum-time jerk-limited motion along a path: a fixed-size NLP (CasADi, IPOPT).

The timing parameter w runs from 0 to W along the path (see :mod:`needleplan.timing`).
K + 1 nodes ``0 = w_0 < ... < w_K = W`` are fixed; between two nodes the motion has a
constant jerk ``j_k`` for a time ``dt_k``. The variables are the piece durations dt (K,),
the speed v and acceleration a at every node (K + 1,) and the jerks j (K,)::

    minimise   sum(dt)
    subject to w_{k+1} - w_k = v_k dt_k + a_k dt_k**2 / 2 + j_k dt_k**3 / 6   (exact cubic)
               v_{k+1} = v_k + a_k dt_k + j_k dt_k**2 / 2
               a_{k+1} = a_k + j_k dt_k
               v_0 = a_0 = v_K = a_K = 0,  v_k >= 0,  dt_k >= DT_MIN_S
               and at every node, for every coordinate i with derivatives e1, e2, e3 in w
               there (the chain rule of timing.chain3):
               |e1 v|                      <= V_i     (a bound on v_k)
               |e2 v**2 + e1 a|            <= A_i
               |e3 v**3 + 3 e2 v a + e1 j| <= J_i     (the jerk of the piece before and after)

Where the path's third derivative jumps (at its knots, where the caller puts nodes), the
jerk row of each side uses that side's e3. The limits hold at the nodes only; the caller
checks the timed motion densely and tightens nodes or slows time where needed.

The solver for a (K, m) is built once (~0.2 s for K = 30, m = 3) and shared between
threads, one solve at a time. From a first law that meets the limits, IPOPT takes 12-16
iterations (~7 ms for K = 30, m = 3 on the 2-core benchmark machine).

Units: seconds and units of w; limits in units of the coordinates per s, s**2, s**3.
"""

from __future__ import annotations

import threading
from typing import Any, NamedTuple

import numpy as np

from .cache import BuildOnce

DT_MIN_S = 1e-5        # shortest piece: keeps the jerk rows finite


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
        e1, e2, e3b, e3a, acc, jerk = (ca.SX.sym(n, k_n + 1, m)
                                       for n in ("e1", "e2", "e3b", "e3a", "A", "J"))
        rows: list[Any] = []
        for k in range(k_n):
            h = dt[k]
            rows += [v[k] * h + a[k] * h ** 2 / 2 + j[k] * h ** 3 / 6 - (w[k + 1] - w[k]),
                     v[k] + a[k] * h + j[k] * h ** 2 / 2 - v[k + 1],
                     a[k] + j[k] * h - a[k + 1]]
        self._n_eq = len(rows)
        for k in range(k_n + 1):
            for i in range(m):
                curv = 3.0 * e2[k, i] * v[k] * a[k]
                rows.append((e2[k, i] * v[k] ** 2 + e1[k, i] * a[k]) / acc[k, i])
                if k > 0:
                    rows.append((e3b[k, i] * v[k] ** 3 + curv + e1[k, i] * j[k - 1]) / jerk[k, i])
                if k < k_n:
                    rows.append((e3a[k, i] * v[k] ** 3 + curv + e1[k, i] * j[k]) / jerk[k, i])
        g = ca.vertcat(*rows)
        self._lbg = np.concatenate([np.zeros(self._n_eq), -np.ones(g.numel() - self._n_eq)])
        self._ubg = np.concatenate([np.zeros(self._n_eq), np.ones(g.numel() - self._n_eq)])
        x = ca.vertcat(dt, v, a, j)
        p = ca.vertcat(w, *(ca.vec(s) for s in (e1, e2, e3b, e3a, acc, jerk)))
        opts: dict[str, Any] = {
            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.max_iter": 100,
            # the first law is feasible, so a small monotone barrier suffices; feasibility is
            # tight so that the pieces join up to rounding (the law is checked to 1e-9)
            "ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-3, "ipopt.tol": 1e-4,
            "ipopt.constr_viol_tol": 1e-10,
        }
        self._solver = ca.nlpsol("minimum_time", "ipopt", {"x": x, "p": p, "f": ca.sum1(dt), "g": g}, opts)
        self._lock = threading.Lock()

    def solve(self, nodes: NodeDerivatives, limits: np.ndarray, guess: MotionAtNodes) -> MotionAtNodes | None:
        """Minimum-time motion through ``nodes``; None when IPOPT does not converge.

        Parameters
        ----------
        nodes : NodeDerivatives with K + 1 nodes and m coordinates.
        limits : ndarray, shape (3, K + 1, m)
            Velocity, acceleration and jerk limits of every coordinate at every node.
        guess : MotionAtNodes
            Initial guess (speeds above the velocity bound are lowered to it).
        """
        k_n = self.pieces
        if nodes.e1.shape != (k_n + 1, self.coordinates) or limits.shape != (3, k_n + 1, self.coordinates):
            raise ValueError("node data do not match the NLP's size")
        v_cap = np.min(limits[0] / np.maximum(np.abs(nodes.e1), 1e-300), axis=1)
        v_cap[0] = v_cap[-1] = 0.0
        inf = np.full(k_n, np.inf)
        lbx = np.concatenate([np.full(k_n, DT_MIN_S), np.zeros(k_n + 1), [0.0], -inf[1:], [0.0], -inf])
        ubx = np.concatenate([inf, v_cap, [0.0], inf[1:], [0.0], inf])
        x0 = np.concatenate([np.maximum(guess.dt_s, DT_MIN_S), np.minimum(guess.v, v_cap), guess.a, guess.jerk])
        p = np.concatenate([nodes.w] + [np.ravel(s, order="F") for s in
                                        (nodes.e1, nodes.e2, nodes.e3_before, nodes.e3_after, limits[1], limits[2])])
        with self._lock:
            sol = self._solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg)
            ok = bool(self._solver.stats()["success"])
        x = np.asarray(sol["x"]).ravel()
        if not ok or not np.all(np.isfinite(x)):
            return None
        return MotionAtNodes(x[:k_n], x[k_n:2 * k_n + 1], x[2 * k_n + 1:3 * k_n + 2], x[3 * k_n + 2:])


_NLPS: BuildOnce[tuple[int, int], MinimumTimeNLP] = BuildOnce(lambda key: MinimumTimeNLP(*key))


def minimum_time_nlp(pieces: int, coordinates: int) -> MinimumTimeNLP:
    """The cached NLP for (pieces, coordinates); built on first use (thread-safe)."""
    return _NLPS.get((pieces, coordinates))
