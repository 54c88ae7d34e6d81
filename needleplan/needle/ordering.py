"""The fastest order of a session's targets, exactly, planning as few approaches as it can.

The order with the least total time minimises the sum of the approach times (a task's
insertion, dwell and retraction do not depend on the order). :func:`fastest_order` solves
that exactly for a matrix of approach times (Held-Karp dynamic programming over subsets,
2**n n**2 steps). :func:`lazy_fastest_order` does not plan every approach first: it starts
from lower bounds of the approach times (:func:`approach_lower_bound_s`: the time-optimal
rest-to-rest motion of the joint that has the farthest to turn, under its velocity,
acceleration and jerk limits alone, which no path and no time law can beat), solves, plans
the approaches of the best order that are still bounds, and repeats until the best order is
planned throughout. Every other order then costs at least its bound, which is at least that
order's time: the result is exact. Units: radians, seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .. import kinematics as kin
from ..robot import Robot


def fastest_order(cost0: np.ndarray, cost: np.ndarray) -> tuple[list[int], float]:
    """The order of visiting every target once with the least total cost (Held-Karp).

    Parameters
    ----------
    cost0 : ndarray, shape (n,)
        Cost of going from the start to each target.
    cost : ndarray, shape (n, n)
        Cost from target i to target j (inf: impossible).

    Returns
    -------
    order, total : list of int, float (inf when no order is possible)
    """
    n = cost0.size
    full = (1 << n) - 1
    best = np.full((1 << n, n), np.inf)
    back = np.full((1 << n, n), -1, dtype=int)
    for j in range(n):
        best[1 << j, j] = cost0[j]
    for mask in range(1, full + 1):
        for j in range(n):
            if not mask & (1 << j) or not np.isfinite(best[mask, j]):
                continue
            for k in range(n):
                if mask & (1 << k):
                    continue
                m2 = mask | (1 << k)
                c = best[mask, j] + cost[j, k]
                if c < best[m2, k]:
                    best[m2, k], back[m2, k] = c, j
    last = int(np.argmin(best[full]))
    total = float(best[full, last])
    if not np.isfinite(total):
        return list(range(n)), math.inf
    order, mask = [last], full
    while back[mask, order[-1]] >= 0:
        prev = int(back[mask, order[-1]])
        mask &= ~(1 << order[-1])
        order.append(prev)
    return order[::-1], total


def rest_to_rest_time_s(distance: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray) -> np.ndarray:
    """A lower bound of the rest-to-rest time over ``distance`` with |v|, |a|, |j| bounded:
    the largest of the velocity-and-acceleration optimum (a trapezoid or a triangle) and
    the jerk-only optimum ``(32 d / J)**(1/3)``, each a relaxation of the three limits
    together. Shapes broadcast; s."""
    d = np.abs(np.asarray(distance, dtype=float))
    tri = 2.0 * np.sqrt(d / a_max)                                   # never reaches v_max
    trap = d / v_max + v_max / a_max
    t_va = np.where(d <= v_max * v_max / a_max, tri, trap)
    t_j = np.cbrt(32.0 * d / j_max)
    return np.maximum(t_va, t_j)


def approach_lower_bound_s(robot: Robot, a: np.ndarray, b: np.ndarray, mode: str) -> float:
    """No motion from pose ``a`` to pose ``b`` in ``mode`` takes less than this, s: every
    joint turns at least its angle's wrapped difference, rest to rest."""
    th = kin.joint_angles(robot, np.stack([np.asarray(a, dtype=float), np.asarray(b, dtype=float)]), mode)
    d = np.abs(np.remainder(th[1] - th[0] + np.pi, 2 * np.pi) - np.pi)
    lim = robot.limits
    t = rest_to_rest_time_s(d, np.array(lim.max_velocity_rad_s), np.array(lim.max_acceleration_rad_s2),
                            np.array(lim.max_jerk_rad_s3))
    return float(np.max(np.where(np.isfinite(t), t, 0.0)))


def lazy_fastest_order(bound0: np.ndarray, bound: np.ndarray,
                       exact: Callable[[int, int], float]) -> tuple[list[int], float, np.ndarray]:
    """The exact fastest order, calling ``exact(i, j)`` (the approach time from target i, -1
    for the start, to target j; inf when none) only for legs of orders that could be best.

    ``bound0`` (n,) and ``bound`` (n, n) are lower bounds of those times. ``exact`` may know
    more than it was asked (both directions of a pair): it is asked again only for legs whose
    value is still a bound. Returns the order, its time and the (n + 1, n) matrix of times,
    NaN where only a bound was needed.
    """
    n = bound0.size
    cost = np.vstack([bound0, bound]).astype(float)          # row 0: from the start
    known = np.zeros(cost.shape, dtype=bool)
    np.fill_diagonal(known[1:], True)
    cost[1:][np.eye(n, dtype=bool)] = np.inf
    while True:
        order, total = fastest_order(cost[0], cost[1:])
        if not math.isfinite(total):
            break
        legs = [(-1, order[0])] + [(order[k], order[k + 1]) for k in range(n - 1)]
        todo = [(i, j) for i, j in legs if not known[i + 1, j]]
        if not todo:
            break
        for i, j in todo:
            cost[i + 1, j] = exact(i, j)
            known[i + 1, j] = True
    out = np.where(known, cost, np.nan)
    out[1:][np.eye(n, dtype=bool)] = np.inf
    return order, total, out
