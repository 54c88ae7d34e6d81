"""The collision constraint of the path NLP, written once for numpy arrays and CasADi symbols.

A *slot* keeps one vertex of the robot on the far side of a line from an obstacle::

    X = a_1 M_1 + a_2 M_2 + a_3 M_3 + f (p + Rot(phi) b)        (an elbow, or a platform point)
    n . X - c >= lower

with the slot's nine numbers ``(a_1, a_2, a_3, f, b_x, b_y, n_x, n_y, c)`` and ``lower`` given at
solve time (:mod:`.slots` chooses them). Units: mm, radians.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..kinematics import platform_point

#: Numbers per slot: a_1, a_2, a_3, f, b_x, b_y, n_x, n_y, c.
SLOT_WIDTH = 9


def slot_point(slot: Sequence[Any], elbows: Sequence[tuple[Any, Any]], x: Any, y: Any, cos_phi: Any,
               sin_phi: Any) -> tuple[Any, Any]:
    """The slot's vertex X in the base frame, mm (``slot``: its nine numbers, element-wise)."""
    a1, a2, a3, f, bx, by = slot[0], slot[1], slot[2], slot[3], slot[4], slot[5]
    px, py = platform_point(x, y, cos_phi, sin_phi, bx, by)
    (m1x, m1y), (m2x, m2y), (m3x, m3y) = elbows
    return a1 * m1x + a2 * m2x + a3 * m3x + f * px, a1 * m1y + a2 * m2y + a3 * m3y + f * py


def slot_residual(slot: Sequence[Any], elbows: Sequence[tuple[Any, Any]], x: Any, y: Any, cos_phi: Any,
                  sin_phi: Any) -> Any:
    """``n . X - c``: how far the slot's vertex is beyond its line, mm (negative: on the
    obstacle's side)."""
    px, py = slot_point(slot, elbows, x, y, cos_phi, sin_phi)
    return slot[6] * px + slot[7] * py - slot[8]
