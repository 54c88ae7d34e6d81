"""One plan request, resolved, and what the planner checks of it before optimising: the
deadline, the start's continuous joint angles, a guard's and the obstacles' hold on the ends."""

from __future__ import annotations

import math
import time

import numpy as np

from .. import kinematics as kin
from ..collision import PathObstacles
from ..errors import CollisionError, DeadlineError, MarginError, Violation
from ..robot import Robot
from .diagnosis import ModeSide, fmt_pose
from .guards import HalfPlaneGuard
from .recovery import Floors
from .result import DEADLINE, Attempt, describe
from .start import Start


class Deadline:
    """The time a plan may take (``PlanOptions.deadline_s``), checked between its steps."""

    def __init__(self, limit_s: float | None, t0: float) -> None:
        self.limit_s, self.t0 = limit_s, t0

    def passed(self) -> bool:
        """True once the deadline has passed (never without one)."""
        return self.limit_s is not None and time.perf_counter() - self.t0 > self.limit_s

    def check(self, doing: str, attempts: list[Attempt]) -> None:
        """Raise DeadlineError when the deadline has passed, saying what was about to run and
        how the attempts so far went."""
        if not self.passed():
            return
        raise DeadlineError(f"no plan within {self.limit_s:g} s (stopped before {doing}); tried: "
                            f"{describe(attempts) or 'nothing finished'}", attempts=tuple(attempts))

    def skipped(self, mode: str, step: str) -> Attempt:
        """The record of ``step`` (e.g. "straight line") not tried: the deadline had passed."""
        return Attempt(mode, step, False, DEADLINE, math.nan, 0, 0.0,
                       f"not tried: the {self.limit_s:g} s deadline has passed")

    def stopped(self, mode: str, cost: float) -> Attempt:
        """The record of the search ended by the deadline, its best path (in ``mode``, of
        objective ``cost``) kept."""
        return Attempt(mode, "-", False, DEADLINE, cost, 0, 0.0, f"search stopped at the {self.limit_s:g} s "
                       "deadline; the best checked path so far is timed and returned")


class Request:
    """One plan request, resolved: the ends, the start's continuous joint angles and floors
    per candidate mode, the guard, the deadline and the obstacles."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, first: Start, floors: dict[str, Floors],
                 theta0: dict[str, np.ndarray], guard: HalfPlaneGuard | None, deadline: Deadline,
                 obstacles: PathObstacles | None = None) -> None:
        self.start, self.goal, self.first = start, goal, first
        self.floors, self.theta0, self.guard = floors, theta0, guard
        self.deadline, self.obstacles = deadline, obstacles

    def recovering(self, mode: str) -> bool:
        """True when the start lies inside a margin in ``mode`` (the recovery rule applies)."""
        return self.floors[mode].active


def continuous_start(robot: Robot, start: np.ndarray, mode: str, first: Start) -> np.ndarray:
    """The start's continuous joint angles in ``mode``: the encoders' for a joint start, else
    the IK's in (-pi, pi]."""
    if first.theta_rad is not None and first.mode == mode:
        return first.theta_rad
    return kin.joint_angles(robot, start, mode)


def check_guard_ends(guard: HalfPlaneGuard, s: np.ndarray, g: np.ndarray) -> None:
    """Refuse ends beyond the guard's line (MarginError with the amount, mm)."""
    for q, what in ((s, "start"), (g, "goal")):
        side = float(guard.side_mm(q))
        if side < -1e-9:
            msg = f"{what} {fmt_pose(q)}: the guarded point is beyond {guard.name} by {-side:.3f} mm"
            raise MarginError(msg, (Violation("guard", msg, None, -side, "mm"),))


def clear_ends(robot: Robot, obstacles: PathObstacles, s: np.ndarray, g: np.ndarray,
                candidates: list[ModeSide]) -> list[ModeSide]:
    """The candidate modes whose end poses keep clear of the obstacles (raises when none do)."""
    clear, why = [], []
    for side in candidates:
        v = obstacles.end_violations(robot, s, g, side.mode)
        if v:
            why += v
        else:
            clear.append(side)
    if not clear:
        raise CollisionError("; ".join(x.message for x in why), tuple(why))
    return clear
