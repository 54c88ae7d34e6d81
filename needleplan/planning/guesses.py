"""Initial guesses of the path NLP, in the order they are tried (made only when needed).

A given previous solution comes first. The straight line comes next when it is nearly
feasible; when it crosses a type-2 singularity or leaves the reach by more than a few mm, a
shortest path over the feasibility grid (:mod:`~needleplan.planning.roadmap`) goes first
instead. Detours via well-conditioned hub poses (:func:`hubs`) come last.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np

from .. import kinematics as kin
from ..path import Path, polyline_control_points, straight_control_points
from ..robot import Robot
from . import roadmap
from .path_check import check_path

#: A straight line whose only violations are reach margins short by less than this (mm) is
#: tried first.
NEARLY_FEASIBLE_MM = 5.0
#: Orientation step of the hub candidates, how many are kept, and how far (deg) beyond the
#: move's rotations a hub's may lie.
HUB_STEP_DEG = 10.0
MAX_HUB_CANDIDATES = 400
HUB_REACH_DEG = 60.0


def hubs(robot: Robot, mode: str, sign: float) -> np.ndarray:
    """Well-conditioned poses in ``mode`` on ``sign``'s side, best first, over the robot's
    whole workspace (every orientation), shape (H, 3) (mm, mm, rad): each has the largest
    clearance (reach margin, 50 times the type-2 index's excess) of its orientation's
    spread-out poses. :func:`pick_hubs` chooses among them for a request."""
    b = robot.base_xy
    span = float(np.max(np.linalg.norm(b - b.mean(axis=0), axis=1)))
    c = b.mean(axis=0)
    xs = np.linspace(-0.6 * span, 0.6 * span, 25) + c[0]
    ys = np.linspace(-0.6 * span, 0.6 * span, 25) + c[1]
    ph = np.radians(np.arange(-180.0, 180.0, HUB_STEP_DEG))
    grid = np.stack(np.meshgrid(xs, ys, ph, indexing="ij"), axis=-1).reshape(-1, 3)
    m = np.min(kin.reach_margins(robot, grid), axis=1) - robot.planning.reach_margin_mm
    with np.errstate(invalid="ignore"):
        t2 = sign * kin.type2_index(robot, grid, mode) - robot.planning.type2_min
    score = np.minimum(m, 50.0 * t2)
    ok = np.isfinite(score) & (score > 0)
    cand, sc = grid[ok], score[ok]
    order = np.argsort(-sc)
    return cand[order][:MAX_HUB_CANDIDATES].reshape(-1, 3)


def pick_hubs(candidates: np.ndarray, start: np.ndarray, goal: np.ndarray, span_mm: float,
              count: int = 8) -> np.ndarray:
    """Up to ``count`` spread-out hubs (best first) whose rotation lies within
    ``HUB_REACH_DEG`` of the start's or the goal's (or between them), shape (H, 3)."""
    if candidates.size == 0:
        return candidates.reshape(0, 3)
    lo, hi = min(start[2], goal[2]), max(start[2], goal[2])
    phi = candidates[:, 2]
    # the equivalent of each hub's rotation nearest the middle of the move's rotations
    mid = 0.5 * (lo + hi)
    near = mid + np.remainder(phi - mid + np.pi, 2 * np.pi) - np.pi
    reach = math.radians(HUB_REACH_DEG)
    inside = (near >= lo - reach) & (near <= hi + reach)
    chosen: list[np.ndarray] = []
    for k in np.flatnonzero(inside):
        p = np.array([candidates[k, 0], candidates[k, 1], near[k]])
        if all(np.hypot(*(p[:2] - o[:2])) > 0.25 * span_mm for o in chosen):
            chosen.append(p)
        if len(chosen) >= count:
            break
    return np.array(chosen).reshape(-1, 3)


#: Names of the guesses from the feasibility grid and via a detour pose (the latter with the pose).
GRID_GUESS = "grid search"
DETOUR_GUESS = "detour via"


def initial_guesses(robot: Robot, start: np.ndarray, goal: np.ndarray, mode: str, sign: float, n_ctrl: int,
                    hub_poses: Callable[[], np.ndarray], max_hubs: int,
                    previous: Path | None = None) -> Iterator[tuple[str, np.ndarray]]:
    """(name, control points (n_ctrl, 3)) of each initial guess, in order (see the module
    docstring); ``hub_poses()``: the candidates of :func:`hubs`, picked by :func:`pick_hubs`
    (called only when the detours are reached)."""
    if previous is not None and previous.control_points.shape[0] == n_ctrl:
        q = previous.control_points.copy()
        g = np.linspace(0.0, 1.0, n_ctrl)[:, None]
        yield "previous solution", q + (1 - g) * (start - q[0]) + g * (goal - q[-1])
    straight = straight_control_points(start, goal, n_ctrl)
    line = check_path(robot, Path(straight), mode, sign, travel_per_sample_mm=1.0)
    nearly = all(v.constraint == "reach_margin" and v.amount < NEARLY_FEASIBLE_MM for v in line.violations)
    if nearly:
        yield "straight line", straight
    grid = roadmap.grid_path(roadmap.cached_grid(robot, mode, sign), start, goal)
    if grid is not None:
        yield GRID_GUESS, polyline_control_points(grid, n_ctrl)
    if not nearly:
        yield "straight line", straight
    b = robot.base_xy
    picked = pick_hubs(hub_poses(), start, goal, float(np.max(np.linalg.norm(b - b.mean(axis=0), axis=1))))
    if picked.size:
        w = np.array([1.0, 1.0, robot.platform_rho_mm])
        detour = np.linalg.norm((picked - start) * w, axis=1) + np.linalg.norm((goal - picked) * w, axis=1)
        for k in np.argsort(detour)[:max_hubs]:
            h = picked[k]
            yield (f"{DETOUR_GUESS} ({h[0]:.0f}, {h[1]:.0f}, {math.degrees(h[2]):.0f} deg)",
                   polyline_control_points(np.stack([start, h, goal]), n_ctrl))
