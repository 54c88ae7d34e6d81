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
