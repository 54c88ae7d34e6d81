"""Generator: the phase-plane time-optimal law under velocity and acceleration limits,
box-filtered to a jerk limit.

1. On the problem's grid, x = u_dot**2 is bounded by a maximum velocity curve: every
   coordinate's velocity limit ``|d1| sqrt(x) <= V``, a share of its jerk limit for the
   motion along the path's curvature ``|d3| x**(3/2) <= JERK_CRUISE_SHARE J``, and
   acceleration feasibility: for every pair of coordinates, the interval of path
   accelerations u_ddot that keeps ``|d2 x + d1 u_ddot| <= A'`` is not empty, A' the share
   of step 4.
2. A backward pass finds, at each grid point, the largest x from which the end can still
   be reached at rest; a forward pass accelerates as hard as allowed within that set (the
   discretisation of TOPP-RA: constant u_ddot per grid interval, the acceleration limits
   imposed at its start). The result is the velocity-and-acceleration optimum for A'.
3. Its path acceleration jumps between intervals (infinite jerk). A moving average over
   a window tau (a box filter, as CNC controllers smooth a trapezoid into an S-curve)
   turns every jump into a constant-jerk ramp: the filtered law is exactly a sequence of
   constant-jerk pieces, longer by tau. tau is the shortest window for which each
   coordinate's acceleration changes by at most ``JERK_FILTER_SHARE J tau`` over any
   window (its jerk after filtering).
4. The acceleration share alpha trades the filter's window against the optimum's
   duration: a few shares are tried and the shortest ``T(alpha) + tau(alpha)`` proposed.
   Coordinate i may use ``min(A_i, alpha s J_i)`` with ``s = max_i(A_i / J_i)``: a share of
   the time constant A / J, which sets the window, rather than of each limit: at a given
   time constant, raising one coordinate's limit takes no acceleration from the others
   (the shares at which a coordinate's own ratio is reached are tried too).

The law moves w = u (:meth:`~needleplan.timing.reparam.Reparam.identity`). It is near
the optimum when the jerk limit is generous (tau small) and on long moves; on short moves
dominated by the jerk limit the ruckig sections and the minimum-time NLP do better.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..arrays import sorted_unique
from .derivatives import KNOT_OFFSET
from .generator import Generator, NoProposal, Proposal
from .law import TimeLaw
from .reparam import Reparam

if TYPE_CHECKING:
    from .certification import Certified
    from .derivatives import TimingProblem

#: Acceleration shares alpha (of each limit) scanned for a move the jerk limit dominates,
#: and the number of parabolic refinements of the best.
ALPHA_SCAN = (0.25, 0.1, 0.04, 0.015)
REFINE_STEPS = 2
#: Share of each velocity limit planned for.
VELOCITY_SHARE = 0.995
#: Share of each jerk limit the motion along the path's curvature may use.
JERK_CRUISE_SHARE = 0.5
#: Share of each jerk limit the filter's ramps may use.
JERK_FILTER_SHARE = 0.9
#: Largest number of bisection steps for the filter's window, and its relative precision.
TAU_STEPS = 10
TAU_RTOL = 2e-3
#: Grid points per knot span of the path.
PER_SPAN = 16
_TINY = 1e-300


def velocity_caps(d1: np.ndarray, d3: np.ndarray, v: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Largest x = u_dot**2 per grid point from the velocity limits and the curvature share
    of the jerk limits, shape (G,); inputs (G, m) and (m,)."""
    with np.errstate(over="ignore"):        # a coordinate that does not move caps nothing
        xv = np.min((v / np.maximum(np.abs(d1), _TINY)) ** 2, axis=1)
        xj = np.min((JERK_CRUISE_SHARE * j / np.maximum(np.abs(d3), _TINY)) ** (2.0 / 3.0), axis=1)
    return np.minimum(xv, xj)


def acceleration_bounds(d1: np.ndarray, d2: np.ndarray,
                        acc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bounds on u_ddot from ``|d2 x + d1 u_ddot| <= acc`` per row at x = u_dot**2:
    ``lo + slope x <= u_ddot <= hi + slope x``; inputs (R, m), outputs (R, m). A coordinate
    that does not move (d1 = 0) gives a very steep pair, which the pairwise feasibility cap
    turns into ``x <= acc / |d2|``."""
    s = np.where(d1 < 0.0, -1.0, 1.0)
    a = np.maximum(np.abs(d1), 1e-12)
    return -acc / a, -(d2 * s) / a, acc / a


def interval_bounds(u: np.ndarray, d1: np.ndarray, d2: np.ndarray,
                    acc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The acceleration bounds of each grid interval in the state at its start, shape
    (G-1, 2m): every coordinate's limit at the interval's start and at its end.

    On interval k the path acceleration u_ddot is constant and ``x_{k+1} = x_k + 2 du
    u_ddot``, so the end's ``d2' x_{k+1} + d1' u_ddot`` is ``d2' x_k + (d1' + 2 du d2')
    u_ddot``: linear in (x_k, u_ddot) as the start's is (TOPP-RA's "interpolation"
    discretisation, which keeps the limits at both ends of every interval).
    """
    h = 2.0 * np.diff(u)[:, None]
    start = acceleration_bounds(d1[:-1], d2[:-1], acc)
    end = acceleration_bounds(d1[1:] + h * d2[1:], d2[1:], acc)
    lo, slope, hi = (np.concatenate([a, b], axis=1) for a, b in zip(start, end, strict=True))
    return lo, slope, hi


def acceleration_cap(lo: np.ndarray, slope: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Largest x per row at which every pair's interval is non-empty, shape (R,):
    ``lo_i + slope_i x <= hi_j + slope_j x`` for all coordinates i, j."""
    coef = slope[:, :, None] - slope[:, None, :]
    rhs = hi[:, None, :] - lo[:, :, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        cap = np.where(coef > 0.0, rhs / np.where(coef > 0.0, coef, 1.0), np.inf)
    return np.min(cap.reshape(cap.shape[0], -1), axis=1)


def optimal_speed_loop(u: np.ndarray, cap: np.ndarray, lo: np.ndarray, slope: np.ndarray,
                       hi: np.ndarray) -> np.ndarray:
    """The time-optimal x = u_dot**2 on the grid (G,): backward pass (largest x from which
    the end can be reached at rest), then forward pass (hardest acceleration within it).

    ``cap`` (G,) bounds x at every grid point; ``lo``, ``slope``, ``hi`` (G-1, M) bound the
    constant path acceleration of each interval in the state at its start
    (:func:`interval_bounds`).

    The reference implementation, one grid point at a time in plain Python; see
    :func:`optimal_speed` for the vectorised one.
    """
    n = u.size
    h2 = (2.0 * np.diff(u)).tolist()
    lo_l, sl_l, hi_l, cap_l = lo.tolist(), slope.tolist(), hi.tolist(), cap.tolist()
    reach = [0.0] * n
    nxt = 0.0
    for k in range(n - 2, 0, -1):
        x, h = cap_l[k], h2[k]
        for c, b in zip(lo_l[k], sl_l[k], strict=True):
            den = 1.0 + h * b
            if den > 0.0:
                y = (nxt - h * c) / den
                if y < x:
                    x = y
        x = max(x, 0.0)
        reach[k] = x
        nxt = x
    out = [0.0] * n
    x = 0.0
    for k in range(n - 2):
        h = h2[k]
        up = min(c + b * x for c, b in zip(hi_l[k], sl_l[k], strict=True))
        x = min(max(x + h * up, 0.0), reach[k + 1])
        out[k + 1] = x
    return np.array(out)


def _min_affine_backward(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """X with X[-1] = c[-1] and X[k] = min(c[k], a[k] X[k+1] + b[k]) (a > 0), in closed form:
    X[k] = (min_{m >= k} (L[m] c[m] + S[m]) - S[k]) / L[k], with L[k] the product of a[:k]
    and S[m] the sum of L[i] b[i] for i < m."""
    lg = np.concatenate([[0.0], np.cumsum(np.log(a))])
    big = np.exp(lg - lg.max())                       # L up to a common factor
    s = np.concatenate([[0.0], np.cumsum(big[:-1] * b)])
    inner = np.minimum.accumulate((big * c + s)[::-1])[::-1]
    return (inner - s) / big


def _min_affine_forward(x0: float, c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x[1:] with x[0] = x0 and x[k+1] = min(c[k], a[k] x[k] + b[k]) (a > 0; c, a, b of
    one length), in closed form: x[k] = L[k] (min_{m <= k} (c'[m] / L[m] - T[m]) + T[k]),
    with L[k] the product of a[:k], T[k] the sum of b[i] / L[i+1] for i < k and
    c' = (x0, c)."""
    lg = np.concatenate([[0.0], np.cumsum(np.log(a))])
    big = np.exp(lg - lg.min())
    t = np.concatenate([[0.0], np.cumsum(b / big[1:])])
    cc = np.concatenate([[x0], c])
    return (big * (np.minimum.accumulate(cc / big - t) + t))[1:]


def _choose(maps_a: np.ndarray, maps_b: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the map (a, b) with the smallest value at ``at`` (rows of (K, m) maps)."""
    j = np.argmin(maps_a * at[:, None] + maps_b, axis=1)
    rows = np.arange(j.size)
    return maps_a[rows, j], maps_b[rows, j]


def _backward_pass(c: np.ndarray, inv: np.ndarray, off: np.ndarray) -> np.ndarray | None:
    """X[k] = min(c[k], min_j(inv X[k+1] + off)), X[-1] = c[-1]; None when the choice of
    maps does not settle (the caller runs the loop)."""
    reach = c.copy()
    for _ in range(8):
        a, b = _choose(inv, off, reach[1:])
        if np.any(a <= 0.0) or not np.all(np.isfinite(b)):
            return None
        new = _min_affine_backward(c, a, b)
        if np.array_equal(new, reach):
            break
        reach = new
    exact = np.minimum(c[:-1], np.min(inv * reach[1:, None] + off, axis=1))
    return reach if np.allclose(exact, reach[:-1], rtol=1e-9, atol=0.0) else None


def _forward_pass(reach: np.ndarray, fa: np.ndarray, fb: np.ndarray) -> np.ndarray | None:
    """x[k+1] = min(reach[k+1], max(0, min_j(fa x[k] + fb))), x[0] = reach[0]: closed form
    between the rows that have a decreasing map, one step at a time across those; None when
    the choice of maps does not settle."""
    n = reach.size
    x = reach.copy()
    breaks = [int(k) for k in np.flatnonzero(np.any(fa <= 0.0, axis=1))] + [n - 1]
    k0 = 0
    for k1 in breaks:
        if k1 > k0:                                  # rows k0 .. k1-1 are increasing maps
            est = reach[k0:k1].copy()
            est[0] = x[k0]
            for _ in range(8):
                a, b = _choose(fa[k0:k1], fb[k0:k1], est)
                seg = np.maximum(_min_affine_forward(float(x[k0]), reach[k0 + 1:k1 + 1], a, b), 0.0)
                new = np.concatenate([[x[k0]], seg[:-1]])
                if np.array_equal(new, est):
                    break
                est = new
            x[k0 + 1:k1 + 1] = seg
        if k1 < n - 1:                               # one step across a decreasing map
            x[k1 + 1] = min(reach[k1 + 1], max(0.0, float(np.min(fa[k1] * x[k1] + fb[k1]))))
            k0 = k1 + 1
    exact = np.minimum(reach[1:], np.maximum(np.min(fa * x[:-1, None] + fb, axis=1), 0.0))
    return x if np.allclose(exact, x[1:], rtol=1e-9, atol=0.0) else None


def optimal_speed(u: np.ndarray, cap: np.ndarray, lo: np.ndarray, slope: np.ndarray,
                  hi: np.ndarray) -> np.ndarray:
    """:func:`optimal_speed_loop`, vectorised.

    Each pass is a recursion ``X[k] = min(cap[k], min_j f_jk(X[k+1]))`` of affine maps f.
    With one map chosen per grid point it has a closed form (running products and a running
    minimum) where the maps increase; the choice is refined until every chosen map is the
    smallest at the result, which then solves the recursion exactly (checked). Where it
    does not settle, the loop runs instead.
    """
    n = u.size
    if n < 3:
        return optimal_speed_loop(u, cap, lo, slope, hi)
    h = 2.0 * np.diff(u)[:, None]                         # (G-1, 1)
    den = 1.0 + h * slope
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # backward maps X -> (X - h lo) / den; a map with den <= 0 bounds nothing
        inv = np.where(den > 0.0, 1.0 / np.where(den > 0.0, den, 1.0), 0.0)
        off = np.where(den > 0.0, -h * lo * inv, np.inf)
        c = np.concatenate([[0.0], cap[1:-1], [0.0]])
        reach = _backward_pass(c, inv, off)
        x = None if reach is None else _forward_pass(np.maximum(reach, 0.0), den, h * hi)
    return optimal_speed_loop(u, cap, lo, slope, hi) if x is None else x


class ConstantAcceleration:
    """The law of the phase-plane solution: constant u_ddot on every grid interval.

    Attributes (P = G - 1 intervals)
    ----------
    dt : ndarray, shape (P,)
    u0, v0, acc : ndarray, shape (P,)
        u, u_dot and the constant u_ddot on each interval.
    u_end : float
    """

    def __init__(self, u: np.ndarray, x: np.ndarray) -> None:
        v = np.sqrt(np.maximum(x, 0.0))
        if np.any(v[1:-1] <= 0.0):
            raise NoProposal("phase plane: the speed bound reaches zero inside the path")
        self.dt = 2.0 * np.diff(u) / (v[1:] + v[:-1])
        self.u0, self.v0 = u[:-1], v[:-1]
        self.v1 = v[1:]
        self.acc = (v[1:] - v[:-1]) / self.dt
        self.u_end = float(u[-1])
        # The filter differences states and integrals over windows far shorter than a long
        # motion: kept in long double, they do not cancel to noise (slow velocity limits
        # with fast jerk limits).
        h = self.dt.astype(np.longdouble)
        self._t0 = np.concatenate([[0.0], np.cumsum(h)])
        self.t0 = self._t0.astype(float)
        self.duration_s = float(self.t0[-1])
        self._int = np.concatenate([[0.0], np.cumsum(self.u0 * h + self.v0 * h ** 2 / 2 + self.acc * h ** 3 / 6)])

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(integral of u from 0, u, u_dot, u_ddot) at times t, at rest at 0 before the start
        and at u_end after the end."""
        end = self._t0[-1]
        tc = np.clip(t, 0.0, end)
        k = np.clip(np.searchsorted(self._t0, tc, side="right") - 1, 0, self.dt.size - 1)
        s = tc - self._t0[k]
        u0, v0, a = self.u0[k], self.v0[k], self.acc[k]
        after, before = t > end, t < 0.0
        integral = np.where(after, self._int[-1] + self.u_end * (t - end),
                            np.where(before, 0.0, self._int[k] + s * (u0 + s * (v0 / 2 + s * a / 6))))
        pos = np.where(after, self.u_end, np.where(before, 0.0, u0 + s * (v0 + s * a / 2)))
        vel = np.where(after | before, 0.0, v0 + a * s)
        acc = np.where(after | before | (t >= end), 0.0, a)
        return integral, pos, vel, acc

    def filtered(self, tau: float) -> TimeLaw:
        """The law averaged over a window tau: constant-jerk pieces (exact)."""
        b = sorted_unique(np.concatenate([self._t0, self._t0 + tau]))
        i1, p1, v1, _ = self.at(b[:-1])
        i0, p0, v0, _ = self.at(b[:-1] - tau)
        mid = 0.5 * (b[1:] + b[:-1])
        a1, a0 = self.at(mid)[3], self.at(mid - tau)[3]
        return TimeLaw.from_pieces(np.diff(b), (i1 - i0) / tau, (p1 - p0) / tau, (v1 - v0) / tau,
                                   (a1 - a0) / tau, self.u_end)


def filter_window(law: ConstantAcceleration, d1: np.ndarray, d2: np.ndarray, jerk: np.ndarray) -> float:
    """The shortest window tau over which no coordinate's acceleration changes by more than
    ``JERK_FILTER_SHARE J tau`` (geometric bisection between sure bounds).

    Each coordinate's acceleration ``d1 u_ddot + d2 u_dot**2`` is taken linear over each
    interval (its end values), so the largest change over a window is found where either
    end of the window is at an interval boundary (both sides of it).
    """
    budget = JERK_FILTER_SHARE * jerk
    acc_start = (d1[:-1] * law.acc[:, None] + d2[:-1] * (law.v0 ** 2)[:, None]) / budget
    acc_end = (d1[1:] * law.acc[:, None] + d2[1:] * (law.v1 ** 2)[:, None]) / budget
    t0, total = law.t0, law.duration_s
    eps = 1e-9 * total
    edges = np.concatenate([t0 + eps, t0 - eps])
    # the accelerations as one polyline per coordinate: each interval's end values, joined
    # by near-vertical steps, and zero outside the motion
    xp = np.concatenate([[-2 * eps], np.column_stack([t0[:-1] + eps, t0[1:] - eps]).ravel(), [total + 2 * eps]])
    fp = np.concatenate([np.zeros((1, jerk.size)), np.stack([acc_start, acc_end], axis=1).reshape(-1, jerk.size),
                         np.zeros((1, jerk.size))])

    columns = np.ascontiguousarray(fp.T)             # one polyline per row, as np.interp reads it

    def acc_at(t: np.ndarray) -> np.ndarray:
        """Accelerations / budget at times t (K,), shape (m, K); zero outside the motion."""
        out = np.empty((columns.shape[0], t.size))
        for i, col in enumerate(columns):
            out[i] = np.interp(t, xp, col, left=0.0, right=0.0)
        return out

    at_edges = acc_at(edges)
    both = np.tile(at_edges, 2)                      # the edges' values, for t - tau and t + tau

    def fits(tau: float) -> bool:
        return bool(np.max(np.abs(acc_at(np.concatenate([edges - tau, edges + tau])) - both)) <= tau)

    peak = float(np.max(np.abs(at_edges)))
    jump = float(np.max(np.maximum(np.abs(acc_start[0]), np.abs(acc_end[-1]))))
    lo, hi = max(jump, 1e-9 * total), max(2.0 * peak, 2e-9 * total)   # hi always fits
    if fits(lo):
        return lo
    for _ in range(TAU_STEPS):
        if hi <= lo * (1.0 + TAU_RTOL):
            break
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
    return hi


class PhasePlane(Generator):
    """Phase-plane optimum (velocity and acceleration limits) with a box filter for jerk."""

    name = "phase plane"

    def propose(self, problem: TimingProblem, incumbent: Certified | None) -> Proposal:
        lim = problem.limits
        spans = problem.path.spans
        u = np.linspace(0.0, float(spans), PER_SPAN * spans + 1)
        d1, d2, d3 = problem.derivatives(u)
        # the path's third derivative jumps at its knots (grid points): both sides count,
        # and between grid points the larger neighbour
        d3_left = problem.derivatives(np.arange(1.0, float(spans)) - KNOT_OFFSET)[2]
        d3_abs = np.abs(d3)
        d3_abs[PER_SPAN::PER_SPAN][: spans - 1] = np.maximum(d3_abs[PER_SPAN::PER_SPAN][: spans - 1], np.abs(d3_left))
        d3_abs = np.maximum(d3_abs, np.maximum(np.vstack([d3_abs[1:], d3_abs[-1:]]), np.vstack([d3_abs[:1], d3_abs[:-1]])))
        vcap = velocity_caps(d1, d3_abs, VELOCITY_SHARE * lim.velocity, lim.jerk)
        bounds = _ShareBounds(u, d1, d2, lim.acceleration, lim.jerk)
        tried: dict[float, tuple[ConstantAcceleration, float]] = {}

        def evaluate(alpha: float) -> tuple[float, float]:
            """(T(alpha), tau(alpha)), s; (inf, inf) where the phase plane fails."""
            if alpha not in tried:
                lo, slope, hi, acap = bounds(alpha)
                cap = np.append(np.minimum(vcap[:-1], acap), 0.0)
                try:
                    law = ConstantAcceleration(u, optimal_speed(u, cap, lo, slope, hi))
                except NoProposal:
                    return math.inf, math.inf
                tried[alpha] = (law, filter_window(law, d1, d2, lim.jerk))
            law, tau = tried[alpha]
            return law.duration_s, tau

        best_alpha = choose_alpha(evaluate, bounds.breakpoints)
        if best_alpha not in tried:
            raise NoProposal("phase plane: the speed bound reaches zero inside the path")
        law, tau = tried[best_alpha]
        # The filter averages the speed over its window, which lifts it above the cap where
        # the cap dips: time again under the cap eroded by the distance a window covers.
        eroded = erode(u, vcap, np.append(law.v0, 0.0) * tau / 2.0)
        if np.any(eroded < vcap * (1.0 - 1e-6)):
            lo, slope, hi, acap = bounds(best_alpha)
            cap = np.append(np.minimum(eroded[:-1], acap), 0.0)
            try:
                again = ConstantAcceleration(u, optimal_speed(u, cap, lo, slope, hi))
                law, tau = again, filter_window(again, d1, d2, lim.jerk)
            except NoProposal:
                pass
        return Proposal(self.name, Reparam.identity(law.u_end), law.filtered(tau))


class _ShareBounds:
    """The acceleration bounds of each grid interval (:func:`interval_bounds`) and their
    pairwise cap (:func:`acceleration_cap`) for an acceleration share alpha.

    Coordinate i may use ``min(A_i, alpha s J_i)``, with ``s = max_i(A_i / J_i)`` (s): a
    share of the time constant rather than of each limit. The filter's window grows with
    every coordinate's ``acceleration / J_i``, so the coordinate with the largest ratio sets
    it; with a share of each limit, raising one coordinate's acceleration limit would force
    a smaller share on all the others and make the move slower. Where every ratio is the
    same this is alpha A, and the bounds at alpha 1 are scaled.
    """

    def __init__(self, u: np.ndarray, d1: np.ndarray, d2: np.ndarray, acc: np.ndarray, jerk: np.ndarray) -> None:
        self._u, self._d1, self._d2, self._acc = u, d1, d2, acc
        self._per_share = jerk * float(np.max(acc / jerk))
        self._full = self._bounds(acc)
        self._uniform = bool(np.allclose(self._per_share, acc, rtol=1e-12, atol=0.0))

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """The shares below 1 at which one more coordinate's full limit comes into use,
        ``(A_i / J_i) / s``: where a coordinate's limit was raised, the share that gave the
        others their old bounds is one of them."""
        shares = sorted_unique(np.round(self._acc / self._per_share, 12))
        return tuple(float(a) for a in shares if a < 1.0 - 1e-9)

    def _bounds(self, acc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        lo, slope, hi = interval_bounds(self._u, self._d1, self._d2, acc)
        return lo, slope, hi, acceleration_cap(lo, slope, hi)

    def __call__(self, alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lo, slope, hi, cap) for share alpha in (0, 1]; shapes as :func:`interval_bounds`
        and (G-1,)."""
        if alpha >= 1.0:
            return self._full
        if self._uniform:       # every bound and the cap scale with alpha
            lo, slope, hi, cap = self._full
            return alpha * lo, slope, alpha * hi, alpha * cap
        return self._bounds(np.minimum(self._acc, alpha * self._per_share))


def erode(u: np.ndarray, cap: np.ndarray, half_width: np.ndarray) -> np.ndarray:
    """Each grid point's cap lowered to the smallest cap within ``half_width`` (in u) of it,
    shape (G,)."""
    near = np.abs(u[None, :] - u[:, None]) <= half_width[:, None]
    return np.min(np.where(near, cap[None, :], np.inf), axis=1)


def choose_alpha(evaluate: Callable[[float], tuple[float, float]], also: Sequence[float] = ()) -> float:
    """The acceleration share alpha with the shortest T(alpha) + tau(alpha).

    ``evaluate(alpha)`` gives the phase-plane duration T and the filter window tau: T falls
    and tau grows with alpha. Alpha 1 and 1/2 are tried first; where 1/2 is better (a move
    the jerk limit dominates), a coarse scan of ``ALPHA_SCAN`` follows, since the total can
    have several local minima there. A parabola in log(alpha) through the best and its two
    neighbours then refines the choice, ``REFINE_STEPS`` times (halfway down instead where
    the best begins a plateau of equal totals). The shares in ``also`` are tried first too.
    """
    totals: dict[float, float] = {}

    def total(alpha: float) -> float:
        if alpha not in totals:
            t, tau = evaluate(alpha)
            totals[alpha] = t + tau
        return totals[alpha]

    for a in also:
        total(a)
    if total(0.5) <= total(1.0):     # equal: no coordinate used its full share, look further down
        for a in ALPHA_SCAN:
            total(a)
    for _ in range(REFINE_STEPS):
        ordered = sorted(totals)
        k = ordered.index(_best(totals))
        if k == 0 or k == len(ordered) - 1:
            lo, hi = ordered[max(k - 1, 0)], ordered[min(k + 1, len(ordered) - 1)]
            guess = math.sqrt(lo * hi) if lo != hi else lo       # halfway to the neighbour
        elif totals[ordered[k + 1]] <= totals[ordered[k]] * (1.0 + 1e-9):
            # the best is where a plateau begins (no share binds above it): the optimum is
            # below, where the parabola cannot see it
            guess = math.sqrt(ordered[k - 1] * ordered[k])
        else:
            x = np.log(ordered[k - 1: k + 2])
            y = np.array([totals[v] for v in ordered[k - 1: k + 2]])
            den = (x[1] - x[0]) * (y[1] - y[2]) - (x[1] - x[2]) * (y[1] - y[0])
            if den == 0.0:
                break
            step = ((x[1] - x[0]) ** 2 * (y[1] - y[2]) - (x[1] - x[2]) ** 2 * (y[1] - y[0])) / (2.0 * den)
            guess = float(np.exp(min(max(x[1] - step, x[0]), x[2])))
        if any(abs(guess / v - 1.0) < 1e-3 for v in totals):
            break
        total(guess)
    return _best(totals)


def _best(totals: dict[float, float]) -> float:
    """The smallest share whose total is the shortest (to 1e-9)."""
    low = min(totals.values())
    return min(a for a, t in totals.items() if t <= low * (1.0 + 1e-9))
