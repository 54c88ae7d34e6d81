"""An independent connectivity search: is there any motion between two poses in one working
mode that keeps every margin? Used to judge the planner's refusals (a refusal of a move it
connects is a feasible move refused).

A breadth-first search over a fine (x, y, phi) grid around the two poses (``STEP_MM``,
``STEP_DEG``), whose cells are feasible when every leg keeps its reach margin and the type-2
index keeps the start's side with ``|index| >= type2_min`` (no buffer); 6-connected. The start
and the goal join the nearest feasible cells within two cells. Written from the definitions
(numpy kinematics), not from the planner's roadmap; deliberately optimistic (cells, not the
segments between them, are checked), so it may call a move connected that is not quite.
"""

from __future__ import annotations

import math

import numpy as np

from needleplan import kinematics as kin
from needleplan.robot import Robot

STEP_MM = 2.5
STEP_DEG = 2.5
PAD_MM = 120.0
PAD_DEG = 90.0


def connected(robot: Robot, start: np.ndarray, goal: np.ndarray, mode: str, sign: float) -> bool:
    """Whether the search connects ``start`` to ``goal`` in ``mode`` on ``sign``'s side."""
    lo = np.minimum(start[:2], goal[:2]) - PAD_MM
    hi = np.maximum(start[:2], goal[:2]) + PAD_MM
    g_phi = start[2] + math.remainder(goal[2] - start[2], 2 * math.pi)
    plo, phi_hi = min(start[2], g_phi) - math.radians(PAD_DEG), max(start[2], g_phi) + math.radians(PAD_DEG)
    xs = np.arange(lo[0], hi[0] + 1e-9, STEP_MM)
    ys = np.arange(lo[1], hi[1] + 1e-9, STEP_MM)
    ps = np.arange(plo, phi_hi + 1e-12, math.radians(STEP_DEG))
    q = np.stack(np.meshgrid(xs, ys, ps, indexing="ij"), axis=-1).reshape(-1, 3)
    ok = np.min(kin.reach_margins(robot, q), axis=1) >= robot.planning.reach_margin_mm
    idx = np.full(q.shape[0], -np.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        idx[ok] = sign * kin.type2_index(robot, q[ok], mode)
    ok &= idx >= robot.planning.type2_min
    feasible = ok.reshape(xs.size, ys.size, ps.size)

    def cell(p: np.ndarray) -> tuple[int, int, int]:
        return (int(round((p[0] - xs[0]) / STEP_MM)), int(round((p[1] - ys[0]) / STEP_MM)),
                int(round((p[2] - ps[0]) / math.radians(STEP_DEG))))

    def near(p: np.ndarray) -> list[tuple[int, int, int]]:
        c = cell(p)
        out = []
        for dx in range(-2, 3):
            for dy in range(-2, 3):
                for dp in range(-2, 3):
                    k = (c[0] + dx, c[1] + dy, c[2] + dp)
                    if all(0 <= k[i] < feasible.shape[i] for i in range(3)) and feasible[k]:
                        out.append(k)
        return out

    a, b = near(start), near(np.array([goal[0], goal[1], g_phi]))
    if not a or not b:
        return False
    reached = np.zeros_like(feasible)
    front = np.zeros_like(feasible)
    for k in a:
        front[k] = True
    reached |= front
    target = np.zeros_like(feasible)
    for k in b:
        target[k] = True
    while front.any():
        if (reached & target).any():
            return True
        grown = np.zeros_like(front)
        grown[1:] |= front[:-1]
        grown[:-1] |= front[1:]
        grown[:, 1:] |= front[:, :-1]
        grown[:, :-1] |= front[:, 1:]
        grown[:, :, 1:] |= front[:, :, :-1]
        grown[:, :, :-1] |= front[:, :, 1:]
        front = grown & feasible & ~reached
        reached |= front
    return bool((reached & target).any())
