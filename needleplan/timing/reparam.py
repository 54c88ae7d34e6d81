"""The timing parameter w(u): a smooth monotone map of the path parameter.

A time law moves w, not the path parameter u directly. A generator may choose w so that
its own bounds become nearly uniform along the path (the ruckig sections do: dw/du ~ 1/V(u)
with V a bound on the speed of u), or take w = u (:meth:`Reparam.identity`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..path import DEGREE, basis_matrix, span_coefficients, span_eval_all


@dataclass(frozen=True)
class Reparam:
    """w(u) as a clamped uniform cubic B-spline in u, increasing, with its inverse.

    Attributes
    ----------
    ctrl : ndarray, shape (n,), n >= 4
        Control values of w(u), increasing, ``ctrl[0] = 0``.
    u_end : float
        End of the path parameter (the path's number of knot spans).
    """

    ctrl: np.ndarray
    u_end: float

    @classmethod
    def identity(cls, u_end: float) -> Reparam:
        """w = u (one span with control values at its Greville abscissae)."""
        return cls(np.linspace(0.0, float(u_end), DEGREE + 1), float(u_end))

    @cached_property
    def is_identity(self) -> bool:
        """True for w = u (:meth:`identity`), whose evaluation is skipped."""
        return self.ctrl.size == DEGREE + 1 and bool(np.all(self.ctrl == np.linspace(0.0, self.u_end, DEGREE + 1)))

    @property
    def _scale(self) -> float:
        return (self.ctrl.size - DEGREE) / self.u_end

    @cached_property
    def _coefficients(self) -> np.ndarray:
        return span_coefficients(self.ctrl[:, None])

    def w(self, u: np.ndarray, deriv: int = 0) -> np.ndarray:
        """w or its ``deriv``-th derivative in u at parameters ``u``, shape (G,)."""
        return self.w_all(u, deriv)[deriv]

    def w_all(self, u: np.ndarray, order: int) -> list[np.ndarray]:
        """w and its derivatives in u up to ``order`` at parameters ``u`` (one span lookup),
        each (G,)."""
        uu = np.atleast_1d(np.asarray(u, dtype=float))
        if self.is_identity:
            return [np.clip(uu, 0.0, self.u_end)] + [np.full(uu.shape, 1.0 if d == 1 else 0.0)
                                                      for d in range(1, order + 1)]
        vals = span_eval_all(self._coefficients, uu * self._scale, order)
        return [v[:, 0] * self._scale ** d for d, v in enumerate(vals)]

    @property
    def w_end(self) -> float:
        """w at the end of the path."""
        return float(self.ctrl[-1])

    @cached_property
    def _table(self) -> tuple[np.ndarray, np.ndarray]:
        u = np.linspace(0.0, self.u_end, 64 * (self.ctrl.size - DEGREE) + 1)
        return u, self.w(u)

    def invert(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """u(w) and du/dw, d2u/dw2, d3u/dw3 at ``w`` (table lookup, then Newton), each (G,)."""
        wq = np.clip(np.asarray(w, dtype=float), 0.0, self.w_end)
        if self.is_identity:
            one = np.ones(wq.shape)
            return wq, one, 0.0 * one, 0.0 * one
        tu, tw = self._table
        u = np.interp(wq, tw, tu)
        for _ in range(2):   # from the 64-per-span table, two steps reach ~1e-15
            w0, w1 = self.w_all(u, 1)
            u = np.clip(u - (w0 - wq) / w1, 0.0, self.u_end)
        uw, uww, uwww = self.inverse_derivatives(u)
        u = np.where(wq >= self.w_end, self.u_end, np.where(wq <= 0.0, 0.0, u))
        return u, uw, uww, uwww

    def inverse_derivatives(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """du/dw, d2u/dw2, d3u/dw3 of the inverse map at parameters ``u``, each (G,)."""
        _, w1, w2, w3 = self.w_all(u, 3)
        uw = 1.0 / w1
        return uw, -w2 * uw ** 3, (3.0 * w2 * w2 - w1 * w3) * uw ** 5


def acceleration_feasible(u: np.ndarray, speed_cap: np.ndarray, accel_cap: np.ndarray) -> np.ndarray:
    """The largest speed profile under ``speed_cap`` whose changes ``accel_cap`` allows.

    Forward and backward passes on ``v**2`` (``d(v**2)/du <= 2 a``), without stopping at
    the ends: where the cap dips, the profile slows down ahead of the dip and speeds up
    after it, as a time-optimal motion would. Shapes (G,).
    """
    # v2[k] = min(cap2[k], v2[k-1] + s[k-1]) unrolls to min_j<=k (cap2[j] - S[j]) + S[k]
    # with S the running sum of s: a running minimum (and the same backwards).
    step = 2.0 * accel_cap[:-1] * np.diff(u)
    s_fwd = np.concatenate([[0.0], np.cumsum(step)])
    v2 = s_fwd + np.minimum.accumulate(speed_cap ** 2 - s_fwd)
    s_bwd = np.concatenate([np.cumsum(step[::-1])[::-1], [0.0]])
    v2 = s_bwd + np.minimum.accumulate((v2 - s_bwd)[::-1])[::-1]
    return np.sqrt(np.maximum(v2, 0.0))


def fit_reparam(u: np.ndarray, speed_bound: np.ndarray, spans: int, per_span: float = 1.0) -> Reparam:
    """Least-squares fit of w(u) to the integral of ``1 / speed_bound`` on the grid ``u``
    (``per_span`` control values per knot span of the path); a linear map where the fit
    is not increasing."""
    inv = 1.0 / speed_bound
    target = np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * np.diff(u))])
    n = max(int(round(per_span * spans)), 1) + DEGREE
    x = u * (n - DEGREE) / u[-1]
    bm = basis_matrix(n, x)
    # clamped: ctrl[0] = w(0) = 0 exactly; solve for the rest
    ctrl_rest, *_ = np.linalg.lstsq(bm[:, 1:], target, rcond=None)
    ctrl = np.concatenate([[0.0], ctrl_rest])
    if not np.all(np.diff(ctrl) > 1e-9 * ctrl[-1]):
        ctrl = np.linspace(0.0, target[-1], n)
    return Reparam(ctrl, float(u[-1]))
