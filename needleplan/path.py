"""The geometric path of the platform: a clamped uniform cubic B-spline in pose space.

A path is C2 (continuous pose, tangent and curvature), starts exactly at its first control
point and ends exactly at its last. Its parameter ``u`` runs from 0 to ``spans`` (one unit
per interior knot span). The planner optimises the control points; the time law maps time
to ``u``.

Why a B-spline: the curve and each of its derivatives is a fixed linear combination of the
control points, so the planner can put the constraints on curve points (collocation) with
constant basis matrices, and the derivative's control points ``3 (Q[j+1] - Q[j]) / span``
bound how fast the curve can move between collocation points (convex-hull property), which
the dense check in :mod:`needleplan.planning.path_check` uses to cover every point between samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from .errors import InputError

DEGREE = 3


def clamped_knots(n_ctrl: int) -> np.ndarray:
    """Knot vector of a clamped uniform cubic B-spline with ``n_ctrl`` control points.

    Returns
    -------
    ndarray, shape (n_ctrl + 4,): ``[0, 0, 0, 0, 1, ..., S - 1, S, S, S, S]``, S = n_ctrl - 3.
    """
    if n_ctrl < DEGREE + 1:
        raise InputError(f"a cubic B-spline needs at least 4 control points, got {n_ctrl}")
    spans = n_ctrl - DEGREE
    inner = np.arange(1, spans, dtype=float)
    return np.concatenate([np.zeros(DEGREE + 1), inner, np.full(DEGREE + 1, float(spans))])


def greville(n_ctrl: int) -> np.ndarray:
    """Greville abscissae, shape (n_ctrl,): control points placed on a line at these
    parameters reproduce that line with its parameter (used for straight initial guesses)."""
    t = clamped_knots(n_ctrl)
    return np.array([t[j + 1: j + 1 + DEGREE].mean() for j in range(n_ctrl)])


def basis_matrix(n_ctrl: int, u: np.ndarray, deriv: int = 0) -> np.ndarray:
    """B-spline basis (or its ``deriv``-th derivative in u) at parameters ``u``.

    Parameters
    ----------
    n_ctrl : int
    u : ndarray, shape (G,), values in [0, n_ctrl - 3]
    deriv : int, 0..3

    Returns
    -------
    ndarray, shape (G, n_ctrl): curve derivative = basis_matrix(...) @ control_points.
    """
    t = clamped_knots(n_ctrl)
    uu = np.clip(np.asarray(u, dtype=float), t[0], t[-1])
    # Degree 0: half-open spans, the last non-empty span closed at the end of the curve.
    n0 = len(t) - 1
    b = ((t[:n0] <= uu[:, None]) & (uu[:, None] < t[1:])).astype(float)
    last = np.flatnonzero(t[:n0] < t[1:])[-1]
    b[uu >= t[-1], last] = 1.0
    tables = [b]
    for p in range(1, DEGREE + 1):
        prev = tables[-1]
        n = len(t) - p - 1
        left_den = t[p: p + n] - t[:n]
        right_den = t[p + 1: p + 1 + n] - t[1: 1 + n]
        with np.errstate(divide="ignore", invalid="ignore"):
            left = np.where(left_den > 0, (uu[:, None] - t[:n]) / left_den, 0.0)
            right = np.where(right_den > 0, (t[p + 1: p + 1 + n] - uu[:, None]) / right_den, 0.0)
        tables.append(left * prev[:, :n] + right * prev[:, 1: n + 1])
    return _derivative(t, tables, DEGREE, deriv)


def _derivative(t: np.ndarray, tables: list[np.ndarray], p: int, k: int) -> np.ndarray:
    """k-th derivative of the degree-p basis from the lower-degree tables (de Boor)."""
    if k == 0:
        return tables[p]
    lower = _derivative(t, tables, p - 1, k - 1)
    n = len(t) - p - 1
    a = t[p: p + n] - t[:n]
    b = t[p + 1: p + 1 + n] - t[1: 1 + n]
    with np.errstate(divide="ignore", invalid="ignore"):
        ca = np.where(a > 0, p / a, 0.0)
        cb = np.where(b > 0, p / b, 0.0)
    return ca * lower[:, :n] - cb * lower[:, 1: n + 1]


@lru_cache(maxsize=64)
def _span_polynomials(n_ctrl: int) -> np.ndarray:
    """Power-basis coefficients of the four basis functions alive on each knot span.

    Returns
    -------
    ndarray, shape (spans, 4, 4): ``[k, b, p]`` is the coefficient of ``(u - k)**p`` in
    basis function ``k + b`` on span k (exact: a cubic through four of its values).
    """
    spans = n_ctrl - DEGREE
    local = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
    vander = np.vander(local, 4, increasing=True)                     # (4 points, 4 powers)
    out = np.empty((spans, 4, 4))
    for k in range(spans):
        b = basis_matrix(n_ctrl, k + local)[:, k: k + 4]                # (4 points, 4 functions)
        out[k] = np.linalg.solve(vander, b).T
    out.flags.writeable = False
    return out


def span_coefficients(ctrl: np.ndarray) -> np.ndarray:
    """Power-basis coefficients of a clamped uniform cubic B-spline on each knot span.

    Parameters
    ----------
    ctrl : ndarray, shape (n, D)

    Returns
    -------
    ndarray, shape (spans, 4, D): ``[k, p]`` is the coefficient of ``(u - k)**p`` on span k.
    """
    c = np.asarray(ctrl, dtype=float)
    poly = _span_polynomials(c.shape[0])
    idx = np.arange(poly.shape[0])[:, None] + np.arange(4)[None, :]
    return np.einsum("kbp,kbd->kpd", poly, c[idx])


# p! / (p - d)! : the factor of t**(p - d) in the d-th derivative of t**p
_FALLING = np.array([[1.0, 1.0, 1.0, 1.0], [0.0, 1.0, 2.0, 3.0], [0.0, 0.0, 2.0, 6.0], [0.0, 0.0, 0.0, 6.0]])


def span_eval(coef: np.ndarray, u: np.ndarray, deriv: int = 0) -> np.ndarray:
    """A spline given by :func:`span_coefficients` (or its ``deriv``-th derivative) at u.

    Parameters
    ----------
    coef : ndarray, shape (spans, 4, D)
    u : ndarray, shape (G,), values in [0, spans] (clamped)
    deriv : int

    Returns
    -------
    ndarray, shape (G, D)
    """
    return span_eval_all(coef, u, deriv)[deriv]


def span_eval_all(coef: np.ndarray, u: np.ndarray, order: int = DEGREE) -> list[np.ndarray]:
    """The spline and its derivatives up to ``order`` at u, sharing one span lookup.

    On a knot the span to its right is used (the right-sided third derivative; the first
    two are continuous).

    Returns
    -------
    list of ``order + 1`` arrays, shape (G, D): value, first derivative, ...
    """
    spans = coef.shape[0]
    x = np.clip(np.asarray(u, dtype=float), 0.0, float(spans))
    k = np.minimum(x.astype(np.intp), spans - 1)
    t = (x - k)[:, None]
    c = coef[k]                                                      # (G, 4, D)
    out = []
    for d in range(order + 1):
        if d > DEGREE:
            out.append(np.zeros((x.size, coef.shape[2])))
            continue
        acc = c[:, DEGREE] * _FALLING[d, DEGREE]
        for p in range(DEGREE - 1, d - 1, -1):                       # Horner in t
            acc = acc * t + c[:, p] * _FALLING[d, p]
        out.append(acc)
    return out


@lru_cache(maxsize=64)
def _cached_basis(n_ctrl: int, samples: int, deriv: int) -> np.ndarray:
    u = np.linspace(0.0, n_ctrl - DEGREE, samples)
    m = basis_matrix(n_ctrl, u, deriv)
    m.flags.writeable = False
    return m


def uniform_basis(n_ctrl: int, samples: int, deriv: int = 0) -> np.ndarray:
    """Basis matrix on ``samples`` evenly spaced parameters over the whole curve (cached)."""
    return _cached_basis(n_ctrl, samples, deriv)


@dataclass(frozen=True)
class Path:
    """A platform path in pose space.

    Attributes
    ----------
    control_points : ndarray, shape (n_ctrl, 3)
        (x_mm, y_mm, phi_rad) control points; the first is the start pose, the last the goal.
    """

    control_points: np.ndarray

    def __post_init__(self) -> None:
        q = np.array(self.control_points, dtype=float)
        if q.ndim != 2 or q.shape[1] != 3 or q.shape[0] < DEGREE + 1:
            raise InputError(f"control points must have shape (n >= 4, 3), got {q.shape}")
        q.flags.writeable = False
        object.__setattr__(self, "control_points", q)

    @property
    def spans(self) -> int:
        """Number of knot spans: the parameter runs over [0, spans]."""
        return self.control_points.shape[0] - DEGREE

    @property
    def start(self) -> np.ndarray:
        """Start pose, shape (3,)."""
        return self.control_points[0]

    @property
    def goal(self) -> np.ndarray:
        """Goal pose, shape (3,)."""
        return self.control_points[-1]

    @cached_property
    def _coefficients(self) -> np.ndarray:
        return span_coefficients(self.control_points)

    def evaluate(self, u: np.ndarray, deriv: int = 0) -> np.ndarray:
        """Pose (or its ``deriv``-th derivative in u) at parameters ``u``, shape (G, 3)."""
        return span_eval(self._coefficients, np.atleast_1d(u), deriv)

    def evaluate_all(self, u: np.ndarray, order: int = DEGREE) -> list[np.ndarray]:
        """Pose and its derivatives in u up to ``order`` at parameters ``u``, each (G, 3)
        (one span lookup; right-sided third derivative on a knot)."""
        return span_eval_all(self._coefficients, np.atleast_1d(u), order)

    def derivative_bounds(self, rho_mm: float) -> tuple[float, float]:
        """Upper bounds on |d(x, y)/du| (mm) and rho * |dphi/du| (mm) over the whole curve.

        The first derivative of a cubic B-spline is a quadratic B-spline whose control
        points are ``3 (Q[j+1] - Q[j]) / (t[j+4] - t[j+1])``; the curve's derivative lies in
        their convex hull, so their largest norms bound it.
        """
        q = self.control_points
        t = clamped_knots(q.shape[0])
        n = q.shape[0] - 1
        den = t[4: 4 + n] - t[1: 1 + n]
        dq = DEGREE * np.diff(q, axis=0) / den[:, None]
        return float(np.max(np.hypot(dq[:, 0], dq[:, 1]))), float(rho_mm * np.max(np.abs(dq[:, 2])))

    def length_mm(self, rho_mm: float, samples: int = 512) -> float:
        """Length of the path in pose space, mm, rotation counted as rho * |dphi|."""
        q = uniform_basis(self.control_points.shape[0], samples) @ self.control_points
        d = np.diff(q, axis=0)
        return float(np.sum(np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (rho_mm * d[:, 2]) ** 2)))

    def translation_length_mm(self, samples: int = 512) -> float:
        """Length of the path of the platform centre, mm."""
        q = uniform_basis(self.control_points.shape[0], samples) @ self.control_points
        d = np.diff(q[:, :2], axis=0)
        return float(np.sum(np.hypot(d[:, 0], d[:, 1])))


def straight_control_points(start: np.ndarray, goal: np.ndarray, n_ctrl: int) -> np.ndarray:
    """Control points of the straight line from start to goal, shape (n_ctrl, 3)."""
    g = greville(n_ctrl) / (n_ctrl - DEGREE)
    return start + g[:, None] * (goal - start)


def polyline_control_points(points: np.ndarray, n_ctrl: int) -> np.ndarray:
    """Control points that follow a polyline (shape (P, 3)) proportionally to its length,
    shape (n_ctrl, 3); used for detour initial guesses."""
    pts = np.asarray(points, dtype=float)
    seg = np.linalg.norm(np.diff(pts, axis=0) * [1.0, 1.0, 100.0], axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    g = greville(n_ctrl) / (n_ctrl - DEGREE) * cum[-1]
    return np.stack([np.interp(g, cum, pts[:, k]) for k in range(3)], axis=1)
