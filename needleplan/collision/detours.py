"""Initial paths that go around the scene's obstacles, for the path NLP to start from.

The NLP's collision slots keep every part beyond a line at each collocation point, the
lines chosen from the current path. When the straight line sweeps a part through an obstacle
(a needle shaft moving sideways across a keep-out), those lines push it to the nearest side
at every point and the motion cannot pass: the way around (lifting the shaft over the
keep-out) is not a small change of the straight line. :func:`detour_guesses` offers such
ways: the straight line with its middle bent by a smooth bump in a few directions and sizes
(translation and rotation), each scored by the smallest rule margin at samples of it (with
the reach margins and the type-2 side kept); the best come first. Units: mm, radians.
"""

from __future__ import annotations

import numpy as np

from .. import kinematics as kin
from ..path import Path, straight_control_points
from ..robot import Robot
from .scene import Scene, pose_margins

#: Bump sizes of the translation (mm) and of the rotation (rad) tried.
SHIFTS_MM = (20.0, 40.0, 70.0)
TURNS_RAD = (0.12, 0.3)
#: Samples per candidate path.
SAMPLES = 96


def detour_guesses(robot: Robot, scene: Scene, start: np.ndarray, goal: np.ndarray, mode: str, n_ctrl: int,
                   phase: str = "approach", count: int = 3) -> list[np.ndarray]:
    """Control points (n_ctrl, 3) of up to ``count`` bent paths from start to goal that keep
    the reach margins and the start's type-2 side at their samples, best rule margin first
    (only those better than the straight line's)."""
    s, g = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    base = straight_control_points(s, g, n_ctrl)
    bump = np.sin(np.linspace(0.0, np.pi, n_ctrl))[:, None]             # 0 at the ends
    offsets = [np.zeros(3)]
    for r in SHIFTS_MM:
        for a in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
            offsets.append(np.array([r * np.cos(a), r * np.sin(a), 0.0]))
    for t in TURNS_RAD:
        offsets += [np.array([0.0, 0.0, t]), np.array([0.0, 0.0, -t])]
    cands = np.stack([base + bump * o for o in offsets])                 # (N, n_ctrl, 3)
    spans = n_ctrl - 3
    u = np.linspace(0.0, spans, SAMPLES)
    q = np.stack([Path(c).evaluate(u) for c in cands])                   # (N, S, 3)
    flat = q.reshape(-1, 3)
    reach = np.min(kin.reach_margins(robot, flat), axis=-1).reshape(q.shape[:2])
    sign = float(np.sign(kin.type2_index(robot, s, mode)))
    t2 = (sign * kin.type2_index(robot, flat, mode)).reshape(q.shape[:2])
    ok = np.all(reach > robot.planning.reach_margin_mm, axis=1) & np.all(t2 > robot.planning.type2_min, axis=1)
    score = np.full(len(cands), -np.inf)
    idx = np.flatnonzero(ok)
    if idx.size:
        m = pose_margins(robot, scene, q[idx].reshape(-1, 3), mode, phase, cap_mm=50.0)
        m = np.where(np.isnan(m), -np.inf, m)
        score[idx] = np.min(m.reshape(idx.size, SAMPLES, -1), axis=(1, 2)) if m.shape[-1] else 0.0
    order = [int(k) for k in np.argsort(-score, kind="stable") if k != 0 and score[k] > score[0]
             and np.isfinite(score[k])]
    return [cands[k] for k in order[:count]]
