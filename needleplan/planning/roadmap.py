"""A coarse grid of feasible poses per working mode, searched for detour initial guesses.

When the straight line between start and goal crosses a reach boundary or a type-2
singularity, a local optimiser started from it often stalls. This module marks the cells of
a (x, y, phi) grid where every leg keeps its reach margin (plus a buffer) and the type-2
index keeps a sign with room to spare, then finds a shortest 6-connected cell path between
the cells of start and goal by a vectorised breadth-first wavefront. The cell path, thinned
to its corners, is the planner's initial guess; the NLP then smooths and certifies it.

The grid of a (robot, mode, sign) is built once (about 30 ms for the coursework robot, 2-core
benchmark machine) and cached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import kinematics as kin
from ..cache import BuildOnce
from ..robot import Robot

_NEIGHBOURS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


@dataclass(frozen=True)
class FeasibilityGrid:
    """Feasible cells of one working mode on one side of the type-2 singularities.

    Attributes
    ----------
    x_mm, y_mm : ndarray, shape (nx,), (ny,)
    phi_rad : ndarray, shape (nphi,)
    feasible : ndarray of bool, shape (nx, ny, nphi)
    """

    x_mm: np.ndarray
    y_mm: np.ndarray
    phi_rad: np.ndarray
    feasible: np.ndarray

    def cell_of(self, q: np.ndarray) -> tuple[int, int, int]:
        """Nearest grid cell of a pose (clamped to the grid)."""
        ix = int(np.clip(np.rint((q[0] - self.x_mm[0]) / (self.x_mm[1] - self.x_mm[0])), 0, self.x_mm.size - 1))
        iy = int(np.clip(np.rint((q[1] - self.y_mm[0]) / (self.y_mm[1] - self.y_mm[0])), 0, self.y_mm.size - 1))
        ip = int(np.clip(np.rint((q[2] - self.phi_rad[0]) / (self.phi_rad[1] - self.phi_rad[0])), 0,
                         self.phi_rad.size - 1))
        return ix, iy, ip

    def pose_of(self, cell: tuple[int, int, int]) -> np.ndarray:
        return np.array([self.x_mm[cell[0]], self.y_mm[cell[1]], self.phi_rad[cell[2]]])

    def nearest_feasible(self, q: np.ndarray, radius: int = 2) -> tuple[int, int, int] | None:
        """The feasible cell nearest to ``q`` within ``radius`` cells, or None."""
        c = self.cell_of(q)
        best, best_d = None, math.inf
        n = self.feasible.shape
        for dx in range(-radius, radius + 1):
            for dy in range(-radius, radius + 1):
                for dp in range(-radius, radius + 1):
                    k = (c[0] + dx, c[1] + dy, c[2] + dp)
                    if all(0 <= k[i] < n[i] for i in range(3)) and self.feasible[k]:
                        d = dx * dx + dy * dy + dp * dp
                        if d < best_d:
                            best, best_d = k, d
        return best


def build_grid(robot: Robot, mode: str, sign: float, cells_xy: int = 61, step_phi_deg: float = 5.0,
               reach_extra_mm: float = 3.0, type2_extra: float = 0.08) -> FeasibilityGrid:
    """Mark the feasible cells of ``mode`` on the side ``sign`` of the type-2 singularities."""
    b = robot.base_xy
    centre = b.mean(axis=0)
    half = float(np.max(np.linalg.norm(b - centre, axis=1)))
    xs = np.linspace(centre[0] - half, centre[0] + half, cells_xy)
    ys = np.linspace(centre[1] - half, centre[1] + half, cells_xy)
    ph = np.radians(np.arange(-90.0, 90.0 + 1e-9, step_phi_deg))
    q = np.stack(np.meshgrid(xs, ys, ph, indexing="ij"), axis=-1).reshape(-1, 3)
    ok = np.min(kin.reach_margins(robot, q), axis=1) >= robot.planning.reach_margin_mm + reach_extra_mm
    idx = np.full(q.shape[0], -np.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        idx[ok] = sign * kin.type2_index(robot, q[ok], mode)
    ok &= idx >= robot.planning.type2_min + type2_extra
    return FeasibilityGrid(xs, ys, ph, ok.reshape(xs.size, ys.size, ph.size))


def _wavefront(feasible: np.ndarray, source: tuple[int, int, int], target: tuple[int, int, int]) -> np.ndarray | None:
    """Breadth-first distances from ``source`` (int32, -1 unreached) until ``target`` is hit."""
    dist = np.full(feasible.shape, -1, dtype=np.int32)
    dist[source] = 0
    front = np.zeros(feasible.shape, dtype=bool)
    front[source] = True
    k = 0
    while front.any():
        if dist[target] >= 0:
            return dist
        k += 1
        grown = np.zeros_like(front)
        grown[1:] |= front[:-1]
        grown[:-1] |= front[1:]
        grown[:, 1:] |= front[:, :-1]
        grown[:, :-1] |= front[:, 1:]
        grown[:, :, 1:] |= front[:, :, :-1]
        grown[:, :, :-1] |= front[:, :, 1:]
        front = grown & feasible & (dist < 0)
        dist[front] = k
    return dist if dist[target] >= 0 else None


def grid_path(grid: FeasibilityGrid, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """A corner polyline of poses from start to goal through feasible cells, shape (P, 3),
    or None when the grid does not connect them."""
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
            k = (c[0] + d[0], c[1] + d[1], c[2] + d[2])
            if all(0 <= k[i] < n[i] for i in range(3)) and dist[k] == dist[c] - 1:
                c = k
                break
        cells.append(c)
    cells.reverse()
    pts = np.array([grid.pose_of(cc) for cc in cells])
    # keep the corners (where the direction of travel changes)
    if len(pts) > 2:
        step = np.diff(pts, axis=0)
        turn = np.any(np.abs(step[1:] - step[:-1]) > 1e-12, axis=1)
        pts = np.vstack([pts[0], pts[1:-1][turn], pts[-1]])
    return np.vstack([start, pts, goal])


_GRIDS: BuildOnce[tuple[Robot, str, float], FeasibilityGrid] = BuildOnce(lambda key: build_grid(*key))


def cached_grid(robot: Robot, mode: str, sign: float) -> FeasibilityGrid:
    """The feasibility grid of (robot, mode, sign), built once (thread-safe)."""
    return _GRIDS.get((robot, mode, float(sign)))
