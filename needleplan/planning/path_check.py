"""The dense path check: every point of a path keeps the margins, not only samples of it.

The path is sampled so densely that no platform point moves more than
``travel_per_sample_mm`` between samples: the curve's speed is bounded by its derivative
control points (:meth:`~needleplan.path.Path.derivative_bounds`), and platform point i
moves at most ``|dp| + r_i |dphi|``. A leg's reach margin changes at most as fast as its
platform point moves (it is a distance), so on an interval between samples k and k+1 it is
at least ``(m_k + m_k+1 - travel) / 2``; that is what is checked. The type-2 index and the
joint angles get the same treatment with their rates of change estimated from the samples
(doubled); a guarded point (:mod:`~needleplan.planning.guards`) moves at most as its own
radius allows. A leg that keeps a positive margin cannot change branch.

Units: millimetres and radians (messages in degrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import kinematics as kin
from ..errors import Violation
from ..path import Path
from ..robot import Robot
from .guards import HalfPlaneGuard

#: Fewest and most samples of a check.
MIN_SAMPLES, MAX_SAMPLES = 64, 200_000


@dataclass(frozen=True)
class PathCheck:
    """Dense check of a path.

    Attributes
    ----------
    ok : bool
    min_reach_margin_mm : ndarray, shape (3,)
        Smallest reach margin of each leg at the samples, mm.
    min_abs_type2 : float
        Smallest |type-2 index| at the samples.
    violations : tuple of Violation
    samples : int
    worst_u : float
        Path parameter where the first violation is worst (NaN when ok).
    """

    ok: bool
    min_reach_margin_mm: np.ndarray
    min_abs_type2: float
    violations: tuple[Violation, ...]
    samples: int
    worst_u: float = math.nan


def check_path(robot: Robot, path: Path, mode: str, type2_sign: float,
               travel_per_sample_mm: float = 0.05, guard: HalfPlaneGuard | None = None) -> PathCheck:
    """Check every point of ``path`` in ``mode`` on the ``type2_sign`` side (see the module
    docstring)."""
    vxy, vrot = path.derivative_bounds(robot.platform_rho_mm)
    r_max = float(np.max(np.linalg.norm(robot.platform_xy, axis=1)))
    speed = vxy + vrot * r_max / robot.platform_rho_mm               # mm per unit u, bound
    n = int(min(max(math.ceil(path.spans * speed / travel_per_sample_mm), MIN_SAMPLES), MAX_SAMPLES))
    u = np.linspace(0.0, path.spans, n + 1)
    step = speed * path.spans / n                                     # mm per sample, bound
    q = path.evaluate(u)
    u_mid = 0.5 * (u[1:] + u[:-1])
    margins = kin.reach_margins(robot, q)                             # (G, 3)
    need = robot.planning.reach_margin_mm
    interval = 0.5 * (margins[1:] + margins[:-1] - step)
    bad: list[tuple[Violation, float]] = []
    for i in range(3):
        k = int(np.argmin(interval[:, i]))
        worst = float(interval[k, i])
        if worst < need - 1e-9:
            bad.append((Violation("reach_margin", f"path: leg {i + 1} reach margin can drop to {worst:.3f} mm "
                                  f"(below {need:g} mm by {need - worst:.3f} mm)", i + 1, need - worst, "mm"),
                        float(u_mid[k])))
    idx = kin.type2_index(robot, q, mode) * type2_sign
    rate = 2.0 * float(np.max(np.abs(np.diff(idx)), initial=0.0))
    t2_interval = 0.5 * (idx[1:] + idx[:-1] - rate)
    tmin = robot.planning.type2_min
    if not np.all(np.isfinite(idx)):
        k = int(np.argmax(~np.isfinite(idx)))
        bad.append((Violation("type2", "path: a leg cannot reach, the type-2 index is undefined", None, math.inf, ""),
                    float(u[k])))
    else:
        k = int(np.argmin(t2_interval)) if t2_interval.size else 0
        worst_t2 = float(t2_interval[k]) if t2_interval.size else float(idx[0])
        if worst_t2 < tmin - 1e-12:
            bad.append((Violation("type2", f"path: type-2 index can drop to {worst_t2:.4f} (below {tmin:g})",
                                  None, tmin - worst_t2, ""), float(u_mid[k]) if t2_interval.size else 0.0))
    lim = robot.limits
    if lim.has_position_limits:
        assert lim.position_min_rad is not None and lim.position_max_rad is not None
        th = np.unwrap(kin.joint_angles(robot, q, mode), axis=0)
        d = 2.0 * np.max(np.abs(np.diff(th, axis=0)), axis=0, initial=0.0)
        for i in range(3):
            lo, hi = lim.position_min_rad[i], lim.position_max_rad[i]
            over_at = np.maximum(lo - th[:, i], th[:, i] - hi)
            k = int(np.argmax(over_at))
            over = float(over_at[k] + d[i] / 2)
            if over > 1e-12:
                bad.append((Violation("joint_position", f"path: joint {i + 1} can leave its range by "
                                      f"{math.degrees(over):.4f} deg", i + 1, math.degrees(over), "deg"), float(u[k])))
    if guard is not None:
        # the point moves at most |dp| + |point| |dphi| per unit u: the same interval bound
        point_step = (vxy + vrot * float(np.hypot(*guard.point_mm)) / robot.platform_rho_mm) * path.spans / n
        side = guard.side_mm(q)
        worst_side = 0.5 * (side[1:] + side[:-1] - point_step)
        k = int(np.argmin(worst_side)) if worst_side.size else 0
        worst = float(worst_side[k]) if worst_side.size else float(side[0])
        if worst < -1e-9:
            bad.append((Violation("guard", f"path: the guarded point can cross {guard.name} by {-worst:.3f} mm",
                                  None, -worst, "mm"), float(u_mid[k]) if worst_side.size else 0.0))
    worst_u = bad[0][1] if bad else math.nan
    return PathCheck(not bad, np.min(margins, axis=0), float(np.min(np.abs(idx))), tuple(v for v, _ in bad),
                     n + 1, worst_u)
