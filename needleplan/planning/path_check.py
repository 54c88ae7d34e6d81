"""The dense path check: every point of a path keeps the margins, not only samples of it.

The path is sampled so densely that no platform point moves more than
``travel_per_sample_mm`` between samples: the curve's speed is bounded by its derivative
control points (:meth:`~needleplan.path.Path.derivative_bounds`), and platform point i
moves at most ``|dp| + r_i |dphi|``. A leg's reach margin changes at most as fast as its
platform point moves (it is a distance), so on an interval between samples k and k+1 it is
at least ``(m_k + m_k+1 - travel) / 2``; that is what is checked. The type-2 index and the
joint angles get the same treatment with their rates of change estimated from the samples
(doubled, the index's over the neighbouring intervals); a guarded point (:mod:`~needleplan.planning.guards`) moves at most as its own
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
from ..verification import RECOVERY_SLACK_MM, RECOVERY_SLACK_TYPE2, required_floor
from .guards import HalfPlaneGuard

#: Fewest and most samples of a check.
MIN_SAMPLES, MAX_SAMPLES = 64, 200_000
#: Intervals either side whose changes bound an interval's change of the type-2 index.
LOCAL_RATE = 4
#: Travel from the start sampled finely when the path recovers from a start inside a margin, mm.
RECOVERY_FINE_MM = 2.0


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
    where_u : tuple of float
        Path parameter where each violation is worst, in the order of ``violations``.
    """

    ok: bool
    min_reach_margin_mm: np.ndarray
    min_abs_type2: float
    violations: tuple[Violation, ...]
    samples: int
    worst_u: float = math.nan
    where_u: tuple[float, ...] = ()


def check_path(robot: Robot, path: Path, mode: str, type2_sign: float,
               travel_per_sample_mm: float = 0.05, guard: HalfPlaneGuard | None = None, *,
               start_theta_rad: np.ndarray | None = None, recover: bool = False) -> PathCheck:
    """Check every point of ``path`` in ``mode`` on the ``type2_sign`` side (see the module
    docstring).

    ``start_theta_rad``: the start's continuous joint angles, from which the joint ranges
    are checked (default: in (-pi, pi]). ``recover``: the path starts inside a margin and
    must keep the recovery rule (:func:`needleplan.verification.required_floor`) instead."""
    vxy, vrot = path.derivative_bounds(robot.platform_rho_mm)
    r_max = float(np.max(np.linalg.norm(robot.platform_xy, axis=1)))
    speed = vxy + vrot * r_max / robot.platform_rho_mm               # mm per unit u, bound
    n = int(min(max(math.ceil(path.spans * speed / travel_per_sample_mm), MIN_SAMPLES), MAX_SAMPLES))
    u = np.linspace(0.0, path.spans, n + 1)
    if recover:
        # the rule allows the start's value less a slack (0.01 mm, 1e-4 of the type-2
        # index): near the start, samples fine enough that the bound between them stays
        # within it (the first RECOVERY_FINE_MM of travel)
        fine = RECOVERY_SLACK_MM / 5.0
        u_fine = min(RECOVERY_FINE_MM / max(speed, 1e-12), float(path.spans))
        k = int(min(max(math.ceil(u_fine * speed / fine), 1), MAX_SAMPLES))
        u = np.unique(np.concatenate([np.linspace(0.0, u_fine, k + 1), u[u > u_fine]]))
    du = np.diff(u)
    step = speed * du                                                 # mm per interval, bound
    q = path.evaluate(u)
    u_mid = 0.5 * (u[1:] + u[:-1])
    margins = kin.reach_margins(robot, q)                             # (G, 3)
    need = robot.planning.reach_margin_mm
    interval = 0.5 * (margins[1:] + margins[:-1] - step[:, None])
    # what each interval must keep: the smaller requirement of its two ends
    req = required_floor(margins, need, RECOVERY_SLACK_MM) if recover else np.full_like(margins, need)
    req_i = np.minimum(req[1:], req[:-1])
    bad: list[tuple[Violation, float]] = []
    for i in range(3):
        short = req_i[:, i] - interval[:, i]
        k = int(np.argmax(short))
        worst = float(interval[k, i])
        if short[k] > 1e-9:
            bad.append((Violation("reach_margin", f"path: leg {i + 1} reach margin can drop to {worst:.3f} mm "
                                  f"(below {req_i[k, i]:.4g} mm by {short[k]:.3f} mm)", i + 1, float(short[k]), "mm"),
                        float(u_mid[k])))
    idx = kin.type2_index(robot, q, mode) * type2_sign
    # its change over an interval, bounded by twice the largest change over the intervals
    # within LOCAL_RATE of it (the index is smooth away from the singularity)
    step_t2 = np.abs(np.diff(idx))
    rate = 2.0 * _sliding_max(step_t2, LOCAL_RATE) if step_t2.size else step_t2
    t2_interval = 0.5 * (idx[1:] + idx[:-1] - rate)
    tmin = robot.planning.type2_min
    if not np.all(np.isfinite(idx)):
        k = int(np.argmax(~np.isfinite(idx)))
        bad.append((Violation("type2", "path: a leg cannot reach, the type-2 index is undefined", None, math.inf, ""),
                    float(u[k])))
    elif t2_interval.size:
        t2_req = required_floor(idx, tmin, RECOVERY_SLACK_TYPE2) if recover else np.full_like(idx, tmin)
        need_t2 = np.minimum(t2_req[1:], t2_req[:-1])
        short_t2 = need_t2 - t2_interval
        k = int(np.argmax(short_t2))
        if short_t2[k] > 1e-12:
            bad.append((Violation("type2", f"path: type-2 index can drop to {t2_interval[k]:.4f} (below "
                                  f"{need_t2[k]:.4g})", None, float(short_t2[k]), ""), float(u_mid[k])))
    lim = robot.limits
    if lim.has_position_limits:
        th = np.unwrap(kin.joint_angles(robot, q, mode), axis=0)
        if start_theta_rad is not None:
            th = th + (np.asarray(start_theta_rad, dtype=float) - th[0])
        d = 2.0 * np.max(np.abs(np.diff(th, axis=0)), axis=0, initial=0.0)
        lo_all, hi_all = lim.position_bounds()
        for i in range(3):
            lo, hi = lo_all[i], hi_all[i]
            over_at = np.maximum(lo - th[:, i], th[:, i] - hi)
            k = int(np.argmax(over_at))
            over = float(over_at[k] + d[i] / 2)
            if over > 1e-12:
                bad.append((Violation("joint_position", f"path: joint {i + 1} can leave its range by "
                                      f"{math.degrees(over):.4f} deg", i + 1, math.degrees(over), "deg"), float(u[k])))
    if guard is not None:
        # the point moves at most |dp| + |point| |dphi| per unit u: the same interval bound
        point_step = (vxy + vrot * float(np.hypot(*guard.point_mm)) / robot.platform_rho_mm) * du
        side = guard.side_mm(q)
        worst_side = 0.5 * (side[1:] + side[:-1] - point_step)
        k = int(np.argmin(worst_side)) if worst_side.size else 0
        worst = float(worst_side[k]) if worst_side.size else float(side[0])
        if worst < -1e-9:
            bad.append((Violation("guard", f"path: the guarded point can cross {guard.name} by {-worst:.3f} mm",
                                  None, -worst, "mm"), float(u_mid[k]) if worst_side.size else 0.0))
    worst_u = bad[0][1] if bad else math.nan
    return PathCheck(not bad, np.min(margins, axis=0), float(np.min(np.abs(idx))), tuple(v for v, _ in bad),
                     int(u.size), worst_u, tuple(w for _, w in bad))


def _sliding_max(x: np.ndarray, half: int) -> np.ndarray:
    """Largest value of ``x`` (G,) within ``half`` places of each, shape (G,) (NaN-safe)."""
    pad = np.concatenate([np.full(half, -np.inf), x, np.full(half, -np.inf)])
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1)
    return np.max(win, axis=1)
