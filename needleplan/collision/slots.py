"""Choosing the path NLP's collision slots (:mod:`.formulas`) along a path iterate.

At every collocation pose of the current path each part is measured against each convex
obstacle piece (:func:`~needleplan.collision.geometry.convex_distance`). For the pairs
closer than ``near_mm`` to breaking their rule, the line that separates them is fixed: its
normal runs from the piece to the part (the axis of least overlap when they overlap), and
it touches the piece. Every moving vertex of the part must then stay beyond that line by
its radius plus what the rule requires. Both shapes are convex, so a part beyond the line
misses the piece: the slots are a safe (conservative) form of the rules that is linear in
the vertices, and smooth. The planner chooses them again from every new solution, so the
lines follow the motion. Units: mm.
"""

from __future__ import annotations

import numpy as np

from ..robot import Robot
from .formulas import SLOT_WIDTH
from .parts import N_PARTS, part_cores, vertex_kinds
from .scene import Scene, piece_margins

#: Slots per collocation point of the collision-aware path NLP.
SLOTS_PER_POINT = 12
#: Pairs within this distance of breaking their rule get slots, mm.
NEAR_MM = 40.0


def vertex_specs(robot: Robot) -> list[np.ndarray]:
    """Per part, the first six slot numbers ``(a_1, a_2, a_3, f, b_x, b_y)`` of each of its
    moving vertices, shape (k, 6) each."""
    out = []
    for kinds in vertex_kinds(robot):
        rows = []
        for kind, where in kinds:
            if kind == "elbow":
                assert isinstance(where, int)
                a = [0.0, 0.0, 0.0]
                a[where] = 1.0
                rows.append(a + [0.0, 0.0, 0.0])
            else:
                assert isinstance(where, tuple)
                rows.append([0.0, 0.0, 0.0, 1.0, where[0], where[1]])
        out.append(np.array(rows, dtype=float))
    return out


def slot_table(robot: Robot, scene: Scene, poses: np.ndarray, mode: str, phase: str, extra_mm: np.ndarray,
               relax_mm: np.ndarray | None = None, slots: int = SLOTS_PER_POINT,
               near_mm: float = NEAR_MM) -> tuple[np.ndarray, np.ndarray]:
    """The slots at collocation poses (C, 3) in ``mode``.

    Parameters
    ----------
    extra_mm : ndarray, shape (C,)
        Buffer added to every slot's bound at each point (tapers to 0 at the path's ends).
    relax_mm : ndarray, shape (9, O), optional
        Allowance of each rule (see :func:`needleplan.collision.scene.core_margins`).

    Returns
    -------
    params : ndarray, shape (C, slots, 9)
        The slots' numbers (unused slots are zeros).
    lower : ndarray, shape (C, slots)
        Their lower bounds, mm; ``-inf`` for unused slots.
    """
    q = np.asarray(poses, dtype=float).reshape(-1, 3)
    n_c = q.shape[0]
    params = np.zeros((n_c, slots, SLOT_WIDTH))
    lower = np.full((n_c, slots), -np.inf)
    pcs = scene.pieces
    if not scene.obstacles or slots == 0:
        return params, lower
    cores = part_cores(robot, q, mode)                                         # (C, 9, 3, 2)
    margin, normal, bound = piece_margins(robot, scene, cores, phase, near_mm, relax_mm)
    margin = np.where(np.isfinite(margin), margin, np.inf)
    # the line touches the piece (its radius included); the vertices keep the rest of the bound
    support = np.max(normal[..., 0, None] * pcs.vertices[None, None, :, :, 0]
                     + normal[..., 1, None] * pcs.vertices[None, None, :, :, 1], axis=-1) + pcs.radius[None, None]
    specs = vertex_specs(robot)
    for c in range(n_c):
        flat = margin[c].ravel()
        order = np.argsort(flat, kind="stable")
        s = 0
        for k in order:
            if flat[k] >= near_mm or s >= slots:
                break
            i, j = divmod(int(k), pcs.vertices.shape[0])
            if i >= N_PARTS:        # pragma: no cover - defensive
                break
            rows = specs[i]
            take = min(rows.shape[0], slots - s)
            params[c, s:s + take, :6] = rows[:take]
            params[c, s:s + take, 6:8] = normal[c, i, j]
            params[c, s:s + take, 8] = support[c, i, j]
            lower[c, s:s + take] = bound[i, j] - pcs.radius[j] + extra_mm[c]
            s += take
    return params, lower
