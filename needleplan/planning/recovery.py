"""Planning out of a margin: a start that lies inside its reach or type-2 margin (after a
manual move, say) but not past the hard limits.

The rule, per leg's reach margin and for the |type-2 index| whose start value is below the
required one plus a slack (``RECOVERY_SLACK_MM``, ``RECOVERY_SLACK_TYPE2``): along the path the value
never falls more than the slack below its start value, and from the moment it clears the
required value by the slack it keeps the required value to the goal (a value that starts
clear of it keeps it from the start). The NLP's bound on it
ramps from the start value to the required one over the first ``RAMP_SPANS`` knot spans;
the dense check and the verifier check the rule itself (:func:`required_floor`).
Units: millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import kinematics as kin
from ..robot import Robot
from ..verification import RECOVERY_SLACK_MM, RECOVERY_SLACK_TYPE2, required_floor

#: Knot spans over which the NLP's bounds ramp from the start's values to the required ones.
RAMP_SPANS = 2.0

__all__ = ["RAMP_SPANS", "Floors", "floors_at", "required_floor"]


@dataclass(frozen=True)
class Floors:
    """What a motion from a start must keep.

    Attributes
    ----------
    reach_mm : ndarray, shape (3,)
        Per leg, the floor of its reach margin until it reaches the required one, mm (the
        required margin itself for a leg that starts outside it).
    type2 : float
        Floor of the |type-2 index| until it reaches ``type2_min``.
    start_reach_mm : ndarray, shape (3,)
        The start's reach margins, mm.
    start_type2 : float
        The start's |type-2 index|.
    active : bool
        Some margin starts inside its required value plus the slack: the recovery rule
        applies.
    """

    reach_mm: np.ndarray
    type2: float
    start_reach_mm: np.ndarray
    start_type2: float
    active: bool = False

    def recovering(self, robot: Robot) -> list[str]:
        """One phrase per margin the start lies inside (empty: none)."""
        need, tmin = robot.planning.reach_margin_mm, robot.planning.type2_min
        out = [f"leg {i + 1} reach margin {self.start_reach_mm[i]:.3f} mm -> {need:g} mm"
               for i in range(3) if self.reach_mm[i] < need]
        if self.type2 < tmin:
            out.append(f"|type-2 index| {self.start_type2:.4f} -> {tmin:g}")
        return out


def floors_at(robot: Robot, start: np.ndarray, mode: str, recover: bool) -> Floors:
    """The floors of a motion from ``start`` in ``mode`` (the required margins when
    ``recover`` is False or the start keeps them)."""
    need, tmin = robot.planning.reach_margin_mm, robot.planning.type2_min
    m = kin.reach_margins(robot, start)
    t2 = abs(float(kin.type2_index(robot, start, mode)))
    inside = m < need + RECOVERY_SLACK_MM
    inside_t2 = t2 < tmin + RECOVERY_SLACK_TYPE2
    if not recover or not (inside.any() or inside_t2):
        return Floors(np.full(3, need), tmin, m, t2)
    reach = np.where(inside, m - RECOVERY_SLACK_MM, need)
    type2 = t2 - RECOVERY_SLACK_TYPE2 if inside_t2 else tmin
    return Floors(reach, type2, m, t2, True)
