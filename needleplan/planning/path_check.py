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

Where an interval's bound on a reach margin or the type-2 index falls short while both its
samples keep the requirement, the bound, not the path, may be what fails (it is
conservative: e.g. where a path leaves a margin it started inside, the index clears the
required value by only the recovery slack): such an interval is split into
``REFINE_SPLIT`` and checked again the same way, up to ``REFINE_LEVELS`` times.

Units: millimetres and radians (messages in degrees).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .. import kinematics as kin
from ..arrays import sorted_unique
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
#: Shortfalls below these count as none (mm; type-2 index).
REACH_TOL_MM, TYPE2_TOL = 1e-9, 1e-12
#: Sub-intervals of an interval whose bound fails while its samples pass, and the most
#: times an interval is split (down to 1 / REFINE_SPLIT**REFINE_LEVELS of it).
REFINE_SPLIT, REFINE_LEVELS = 8, 3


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
        u = sorted_unique(np.concatenate([np.linspace(0.0, u_fine, k + 1), u[u > u_fine]]))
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
    short_all = req_i - interval                                      # (G - 1, 3)
    k_ref = np.flatnonzero(np.any(short_all > REACH_TOL_MM, axis=1)
                           & np.all(np.minimum(margins[1:], margins[:-1]) >= req_i, axis=1))
    if k_ref.size:
        short_all[k_ref] = refined_shortfall(
            u[k_ref], u[k_ref + 1], req_i[k_ref], np.zeros((k_ref.size, 3)),
            lambda uu: kin.reach_margins(robot, path.evaluate(uu)),
            lambda us, _v, _parent: np.repeat((speed * np.diff(us, axis=1))[:, :, None], 3, axis=2), REACH_TOL_MM)
    bad: list[tuple[Violation, float]] = []
    for i in range(3):
        short = short_all[:, i]
        k = int(np.argmax(short))
        worst = float(req_i[k, i] - short[k])
        if short[k] > REACH_TOL_MM:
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
        k_ref = np.flatnonzero((short_t2 > TYPE2_TOL) & (np.minimum(idx[1:], idx[:-1]) >= need_t2))
        if k_ref.size:
            short_t2[k_ref] = refined_shortfall(
                u[k_ref], u[k_ref + 1], need_t2[k_ref, None], rate[k_ref, None],
                lambda uu: (kin.type2_index(robot, path.evaluate(uu), mode) * type2_sign)[:, None],
                _index_variation, TYPE2_TOL)[:, 0]
        k = int(np.argmax(short_t2))
        if short_t2[k] > TYPE2_TOL:
            bad.append((Violation("type2", f"path: type-2 index can drop to {need_t2[k] - short_t2[k]:.4f} (below "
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
    """Largest value of ``x`` (..., G) within ``half`` places of each along the last axis,
    shape (..., G) (NaN-safe)."""
    edge = np.full((*x.shape[:-1], half), -np.inf)
    pad = np.concatenate([edge, x, edge], axis=-1)
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1, axis=-1)
    return np.max(win, axis=-1)


def _index_variation(us: np.ndarray, v: np.ndarray, parent: np.ndarray) -> np.ndarray:
    """Bound on the type-2 index's change over each sub-interval, (M, S, 1): twice its largest
    change over the sub-intervals within LOCAL_RATE (as on the samples), and at least the
    parent interval's bound shared out evenly (the steepest neighbour's rate, scaled)."""
    step = np.abs(np.diff(v[:, :, 0], axis=1))                        # (M, S)
    local = 2.0 * _sliding_max(step, LOCAL_RATE)
    return np.maximum(local, parent / step.shape[1])[:, :, None]


def refined_shortfall(lo: np.ndarray, hi: np.ndarray, need: np.ndarray, parent: np.ndarray,
                      values: Callable[[np.ndarray], np.ndarray],
                      variation: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                      tol: float) -> np.ndarray:
    """Largest shortfall of the interval bounds on [lo_k, hi_k], split and checked again.

    Each interval is split into ``REFINE_SPLIT`` sub-intervals with the values at their ends
    (``values(u)``, (N,) -> (N, C)) and the bound ``(v_j + v_j+1 - variation_j) / 2`` on each
    (``variation(u_sub (M, S + 1), v_sub (M, S + 1, C), parent (M, C))`` -> (M, S, C), the
    parent being the interval's own variation); a sub-interval whose bound still falls short
    of ``need`` (K, C) by more than ``tol`` while its two ends keep it is split again, up to
    ``REFINE_LEVELS`` times. Returns, per interval and column, the largest ``need - bound``
    over its final sub-intervals, shape (K, C).
    """
    out = np.full(need.shape, -np.inf)
    owner = np.arange(lo.size)
    frac = np.linspace(0.0, 1.0, REFINE_SPLIT + 1)
    for level in range(max(REFINE_LEVELS, 1)):
        us = lo[:, None] + (hi - lo)[:, None] * frac[None, :]             # (M, S + 1)
        v = values(us.ravel()).reshape(*us.shape, -1)                    # (M, S + 1, C)
        var = variation(us, v, parent)                                   # (M, S, C)
        short = need[:, None, :] - 0.5 * (v[:, 1:] + v[:, :-1] - var)    # (M, S, C)
        ends_keep = np.all(np.minimum(v[:, 1:], v[:, :-1]) >= need[:, None, :], axis=2)
        again = np.any(short > tol, axis=2) & ends_keep & (level < REFINE_LEVELS - 1)
        final = np.where(again[:, :, None], -np.inf, short)
        np.maximum.at(out, owner, np.max(final, axis=1))
        m, j = np.nonzero(again)
        if m.size == 0:
            break
        lo, hi, need, parent, owner = us[m, j], us[m, j + 1], need[m], var[m, j], owner[m]
    return out
