"""A coarse grid of feasible poses per working mode, searched for detour initial guesses.

When the straight line between start and goal crosses a reach boundary or a type-2
singularity, a local optimiser started from it often stalls. This module marks the cells of
a (x, y, phi) grid where every leg keeps its reach margin (plus a buffer) and the type-2
index keeps a sign with room to spare, then finds a shortest 6-connected cell path between
the cells of start and goal by a vectorised breadth-first wavefront. The cell path, thinned
to its corners, is the planner's initial guess; the NLP then smooths and certifies it.

The grid covers the robot's own workspace: x and y over its base, and every orientation
(phi over the whole circle, the first and last layers neighbours), so a platform that works
turned by 180 deg is served as well as one near 0. A cell path that crosses +-180 deg is
unwrapped: its rotations run continuously from the start's. The grid of a
(robot, mode, sign) is built once and cached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import kinematics as kin
from ..cache import BuildOnce
from ..robot import Robot

_NEIGHBOURS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))
#: Orientation step of the grid, deg (a divisor of 360).
STEP_PHI_DEG = 5.0


@dataclass(frozen=True)
class FeasibilityGrid:
    """Feasible cells of one working mode on one side of the type-2 singularities.

    Attributes
    ----------
    x_mm, y_mm : ndarray, shape (nx,), (ny,)
    phi_rad : ndarray, shape (nphi,)
        The whole circle from -pi, in equal steps (periodic: the last layer neighbours the
        first).
    feasible : ndarray of bool, shape (nx, ny, nphi)
    """

    x_mm: np.ndarray
    y_mm: np.ndarray
    phi_rad: np.ndarray
    feasible: np.ndarray

    @property
    def _step_phi(self) -> float:
        return float(self.phi_rad[1] - self.phi_rad[0])

    def cell_of(self, q: np.ndarray) -> tuple[int, int, int]:
        """Nearest grid cell of a pose (x and y clamped to the grid, phi modulo a turn)."""
        ix = int(np.clip(np.rint((q[0] - self.x_mm[0]) / (self.x_mm[1] - self.x_mm[0])), 0, self.x_mm.size - 1))
        iy = int(np.clip(np.rint((q[1] - self.y_mm[0]) / (self.y_mm[1] - self.y_mm[0])), 0, self.y_mm.size - 1))
        ip = int(np.rint((q[2] - self.phi_rad[0]) / self._step_phi)) % self.phi_rad.size
        return ix, iy, ip

    def pose_of(self, cell: tuple[int, int, int]) -> np.ndarray:
        return np.array([self.x_mm[cell[0]], self.y_mm[cell[1]], self.phi_rad[cell[2]]])

    def nearest_feasible(self, q: np.ndarray, radius: int = 2) -> tuple[int, int, int] | None:
        """The feasible cell nearest to ``q`` within ``radius`` cells, or None."""
        c = self.cell_of(q)
        n = self.feasible.shape
        best, best_d = None, math.inf
        for dx in range(-radius, radius + 1):
            for dy in range(-radius, radius + 1):
                for dp in range(-radius, radius + 1):
                    k = (c[0] + dx, c[1] + dy, (c[2] + dp) % n[2])
                    if 0 <= k[0] < n[0] and 0 <= k[1] < n[1] and self.feasible[k]:
                        d = dx * dx + dy * dy + dp * dp
                        if d < best_d:
                            best, best_d = k, d
        return best


def build_grid(robot: Robot, mode: str, sign: float, cells_xy: int = 61, step_phi_deg: float = STEP_PHI_DEG,
               reach_extra_mm: float = 3.0, type2_extra: float = 0.08) -> FeasibilityGrid:
    """Mark the feasible cells of ``mode`` on the side ``sign`` of the type-2 singularities."""
    b = robot.base_xy
    centre = b.mean(axis=0)
    half = float(np.max(np.linalg.norm(b - centre, axis=1)))
    xs = np.linspace(centre[0] - half, centre[0] + half, cells_xy)
    ys = np.linspace(centre[1] - half, centre[1] + half, cells_xy)
    ph = np.radians(np.arange(-180.0, 180.0 - 1e-9, step_phi_deg))
    q = np.stack(np.meshgrid(xs, ys, ph, indexing="ij"), axis=-1).reshape(-1, 3)
    ok = np.min(kin.reach_margins(robot, q), axis=1) >= robot.planning.reach_margin_mm + reach_extra_mm
    idx = np.full(q.shape[0], -np.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        idx[ok] = sign * kin.type2_index(robot, q[ok], mode)
    ok &= idx >= robot.planning.type2_min + type2_extra
    return FeasibilityGrid(xs, ys, ph, ok.reshape(xs.size, ys.size, ph.size))


def _wavefront(feasible: np.ndarray, source: tuple[int, int, int], target: tuple[int, int, int]) -> np.ndarray | None:
    """Breadth-first distances from ``source`` (int32, -1 unreached) until ``target`` is hit;
    the third axis is periodic."""
    dist = np.full(feasible.shape, -1, dtype=np.int32)
    dist[source] = 0
    front = np.zeros(feasible.shape, dtype=bool)
    front[source] = True
    k = 0
    while front.any():
        if dist[target] >= 0:
            return dist
        k += 1
        grown = np.roll(front, 1, axis=2) | np.roll(front, -1, axis=2)
        grown[1:] |= front[:-1]
        grown[:-1] |= front[1:]
        grown[:, 1:] |= front[:, :-1]
        grown[:, :-1] |= front[:, 1:]
        front = grown & feasible & (dist < 0)
        dist[front] = k
    return dist if dist[target] >= 0 else None


def grid_path(grid: FeasibilityGrid, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """A corner polyline of poses from start to goal through feasible cells, shape (P, 3),
    rotations continuous from the start's, or None when the grid does not connect them."""
    a = grid.nearest_feasible(start)
    b = grid.nearest_feasible(goal)
    if a is None or b is None:
        return None
    dist = _wavefront(grid.feasible, a, b)
    if dist is None:
        return None
    cells = [b]
    c = b
    n = grid.feasible.shape
    while dist[c] > 0:
        for d in _NEIGHBOURS:
            k = (c[0] + d[0], c[1] + d[1], (c[2] + d[2]) % n[2])
            if 0 <= k[0] < n[0] and 0 <= k[1] < n[1] and dist[k] == dist[c] - 1:
                c = k
                break
        cells.append(c)
    cells.reverse()
    pts = np.array([grid.pose_of(cc) for cc in cells])
    # rotations continuous from the start's (the grid wraps at +-180 deg)
    pts[:, 2] = np.unwrap(np.concatenate([[start[2]], pts[:, 2]]))[1:]
    goal_phi = pts[-1, 2] + math.remainder(goal[2] - pts[-1, 2], 2 * math.pi)
    if abs(goal_phi - goal[2]) > 1e-9:
        return None          # the cell path turns the other way round than the goal asks
    # keep the corners (where the direction of travel changes)
    if len(pts) > 2:
        step = np.diff(pts, axis=0)
        turn = np.any(np.abs(step[1:] - step[:-1]) > 1e-9, axis=1)
        pts = np.vstack([pts[0], pts[1:-1][turn], pts[-1]])
    return np.vstack([start, pts, goal])


_GRIDS: BuildOnce[tuple[Robot, str, float], FeasibilityGrid] = BuildOnce(lambda key: build_grid(*key))


def cached_grid(robot: Robot, mode: str, sign: float) -> FeasibilityGrid:
    """The feasibility grid of (robot, mode, sign), built once (thread-safe)."""
    return _GRIDS.get((robot, mode, float(sign)))
