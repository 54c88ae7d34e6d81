"""The shared scalar formulas, written once for numpy arrays and CasADi symbols.

Each works element-wise; the ones that need a function beyond arithmetic take an ``ops``
namespace (:data:`NUMPY` here, CasADi's in the path NLP), so the numpy kinematics and the
NLP's constraints are built from the same code and cannot drift apart. Units: mm, radians.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

#: Element-wise operations for the shared formulas, numpy flavour.
NUMPY = SimpleNamespace(sin=np.sin, cos=np.cos, sqrt=np.sqrt, atan2=np.arctan2,
                        fmin=np.minimum, fmax=np.maximum, fabs=np.abs)


def platform_point(x: Any, y: Any, cos_phi: Any, sin_phi: Any, bx: Any, by: Any) -> tuple[Any, Any]:
    """P = p + Rot(phi) b: platform point in the base frame (mm)."""
    return x + cos_phi * bx - sin_phi * by, y + sin_phi * bx + cos_phi * by


def elbow_cosine(d_sq: Any, l1: Any, l2: Any) -> Any:
    """cos(psi) of a 2R leg whose ends are d apart (``d_sq`` = d**2, mm**2)."""
    return (d_sq - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)


def proximal_direction(tx: Any, ty: Any, cos_psi: Any, sin_psi: Any, l1: Any, l2: Any,
                       d_sq: Any) -> tuple[Any, Any]:
    """Unit vector (cos theta, sin theta) of the proximal link (the coursework report's atan2 arguments).

    ``(tx, ty) = P - B``; ``sin_psi`` carries the branch sign. The arguments of the coursework report's
    atan2 have norm d**2, so dividing by ``d_sq`` gives the unit vector without atan2.
    """
    k1 = l1 + l2 * cos_psi
    k2 = l2 * sin_psi
    return (k1 * tx + k2 * ty) / d_sq, (k1 * ty - k2 * tx) / d_sq


def rotation_terms(f1: Any, f2: Any, f3: Any) -> tuple[Any, Any, Any]:
    """The rotation's terms in a platform point's derivatives along a pose curve
    (:func:`platform_point_derivatives`), from phi's first three derivatives f1, f2, f3:
    ``(phi'**2, phi''' - phi'**3, 3 phi' phi'')``. Shared by the three legs."""
    f1_sq = f1 * f1
    return f1_sq, f3 - f1_sq * f1, 3.0 * f1 * f2


def platform_point_derivatives(rx: Any, ry: Any, lin: tuple[Any, Any, Any, Any, Any, Any], f1: Any, f2: Any,
                               terms: tuple[Any, Any, Any]) -> tuple[Any, Any, Any, Any, Any, Any]:
    """First three derivatives of a platform point P = p + r along a pose curve, r = Rot(phi) b.

    With r_perp = (-r_y, r_x): ``P' = p' + phi' r_perp``, ``P'' = p'' + phi'' r_perp - phi'**2 r``,
    ``P''' = p''' + (phi''' - phi'**3) r_perp - 3 phi' phi'' r``.

    Parameters
    ----------
    rx, ry :
        r, mm.
    lin :
        (x', y', x'', y'', x''', y'''): the pose's position derivatives.
    f1, f2 :
        phi', phi''.
    terms :
        :func:`rotation_terms` of the curve.

    Returns
    -------
    (P'x, P'y, P''x, P''y, P'''x, P'''y), in the units of ``lin``.
    """
    x1, y1, x2, y2, x3, y3 = lin
    f1_sq, k3, f12 = terms
    return (x1 - f1 * ry, y1 + f1 * rx, x2 - f2 * ry - f1_sq * rx, y2 + f2 * rx - f1_sq * ry,
            x3 - k3 * ry - f12 * rx, y3 + k3 * rx - f12 * ry)


def proximal_angle_derivatives(t: tuple[Any, Any], e: tuple[Any, Any], t1: tuple[Any, Any], t2: tuple[Any, Any],
                               t3: tuple[Any, Any], l1: Any) -> tuple[Any, Any, Any]:
    """The active joint angle's first three derivatives along a curve, exactly.

    With t = P - B and e = (cos theta, sin theta), e_perp = (-sin theta, cos theta), the leg
    keeps ``F = t.t - 2 l1 t.e + l1**2 - l2**2 = 0``. Differentiating F three times and
    solving for theta', theta'', theta''' (a = t.e, c = t.e_perp; ``l1 c`` is zero at a
    type-1 singularity)::

        l1 c theta'   = t'.t - l1 t'.e
        l1 c theta''  = t'.t' + t.t'' - l1 (t''.e + 2 theta' t'.e_perp - theta'**2 a)
        l1 c theta''' = 3 t'.t'' + t.t''' - l1 (t'''.e + 3 theta' t''.e_perp + 3 theta'' t'.e_perp
                         - 3 theta'**2 t'.e - 3 theta' theta'' a - theta'**3 c)

    Parameters
    ----------
    t, e :
        (x, y) of P - B (mm) and of the proximal link's unit direction.
    t1, t2, t3 :
        (x, y) of t's first three derivatives (:func:`platform_point_derivatives`).
    l1 :
        Proximal link length, mm.

    Returns
    -------
    theta1, theta2, theta3 :
        rad per unit of the curve's parameter (squared, cubed); inf or NaN at a type-1
        singularity.
    """
    (tx, ty), (ex, ey), (t1x, t1y), (t2x, t2y), (t3x, t3y) = t, e, t1, t2, t3
    a = tx * ex + ty * ey
    c = ty * ex - tx * ey                                      # t . e_perp
    den = l1 * c
    t1e, t1p = t1x * ex + t1y * ey, t1y * ex - t1x * ey
    t2p = t2y * ex - t2x * ey
    th1 = (t1x * tx + t1y * ty - l1 * t1e) / den
    th2 = (t1x * t1x + t1y * t1y + tx * t2x + ty * t2y
           - l1 * (t2x * ex + t2y * ey + th1 * (2.0 * t1p - th1 * a))) / den
    th3 = (3.0 * (t1x * t2x + t1y * t2y) + tx * t3x + ty * t3y
           - l1 * (t3x * ex + t3y * ey + 3.0 * (th1 * (t2p - th1 * t1e - th2 * a) + th2 * t1p)
                   - th1 * th1 * th1 * c)) / den
    return th1, th2, th3


def reach_terms(d: Any, l1: Any, l2: Any, ops: Any = NUMPY) -> tuple[Any, Any]:
    """How far a leg with base-to-platform distance d is inside its outer and its inner reach
    circle, mm: ``(l1 + l2 - d, d - |l1 - l2|)``; a negative term is out of reach."""
    return l1 + l2 - d, d - ops.fabs(l1 - l2)


def reach_radii(l1: Any, l2: Any, margin_mm: Any) -> tuple[Any, Any]:
    """The inner and outer radius, mm, between which a leg's base-to-platform distance
    keeps ``margin_mm`` of reach: ``(|l1 - l2| + m, l1 + l2 - m)`` (the inverse of
    :func:`reach_terms`)."""
    return abs(l1 - l2) + margin_mm, l1 + l2 - margin_mm


def reach_margin(d: Any, l1: Any, l2: Any, ops: Any = NUMPY) -> Any:
    """Reach margin of a leg, mm: the smaller of :func:`reach_terms`; negative: unreachable."""
    return ops.fmin(*reach_terms(d, l1, l2, ops))


def type2_determinant(u: Any, e: Any, rho: float) -> Any:
    """det of the rows ``[u_ix, u_iy, (e_i x u_i) / rho]`` for i = 1..3 (the type-2 index).

    ``u`` and ``e`` are sequences of three (x, y) pairs (element-wise arrays or symbols).
    """
    r = [(ux, uy, (ex * uy - ey * ux) / rho) for (ux, uy), (ex, ey) in zip(u, e, strict=True)]
    (a, b, c), (d, f, g), (h, i, j) = r
    return a * (f * j - g * i) - b * (d * j - g * h) + c * (d * i - f * h)


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """2-D cross product ``a_x b_y - a_y b_x`` over the last axis, shape (...)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
