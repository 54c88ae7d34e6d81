"""What a plan returns: the verified motion, its margins, and how it was found."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..kinematics import Pose
from ..path import Path
from ..robot import Robot
from ..samples import Samples
from ..timing import Candidate, Scaling, Trajectory
from ..verification import VerificationReport

#: ``Attempt.status`` of a step not taken, or a search ended, because the deadline had passed.
DEADLINE = "deadline"


@dataclass(frozen=True)
class Attempt:
    """One path NLP solve (or dense check): which mode, which initial guess, how it went.

    Attributes
    ----------
    mode, guess : str
    success : bool
    status : str
        IPOPT's return status, ``"rejected"`` (dense check), ``"skipped"`` (lower bound),
        ``"deadline"`` (a step not taken: the deadline had passed), or for the straight line
        and the time objective ``"kept"`` or ``"slower"``.
    cost : float
        Objective (mm**2), or the lower bound for a skipped mode.
    iterations : int
    solve_ms : float
    note : str
    """

    mode: str
    guess: str
    success: bool
    status: str
    cost: float
    iterations: int
    solve_ms: float
    note: str = ""


def describe(attempts: Sequence[Attempt]) -> str:
    """What was tried, for a refusal's message: "mode from guess: status (note); ..."."""
    return "; ".join(f"{a.mode} from {a.guess}: {a.status}{' (' + a.note + ')' if a.note else ''}" for a in attempts)


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A verified plan (millimetres, radians, seconds).

    Attributes
    ----------
    robot : Robot
    start, goal : Pose
        As planned (the goal's rotation is the equivalent nearest the start's).
    mode : str
        Working mode kept throughout, e.g. ``"+-+"``.
    path : Path
        The platform path (B-spline control points, shape (n, 3)).
    trajectory : Trajectory
        Timed motion; ``trajectory.sample(t)`` gives poses and joint states.
    cost : float
        Path NLP objective of the chosen path (mm**2, see :mod:`needleplan.planning.path_nlp`).
    mode_costs : dict of str to float
        Objective per working mode that was solved (modes skipped by the lower bound and
        failed modes are absent; see ``attempts``).
    min_reach_margin_mm : ndarray, shape (3,)
        Smallest reach margin of each leg over the path, mm.
    min_type2_index : float
        Smallest |type-2 index| over the path.
    path_length_mm : float
        Length travelled by the platform centre, mm.
    plan_ms, nlp_ms : float
        Wall time of the whole plan and of the NLP solves in it, ms.
    attempts : tuple of Attempt
        Every path NLP solve, in order.
    timing : tuple of Candidate
        Every time-law generator's outcome (:func:`needleplan.timing.time_parameterize`).
    verification : VerificationReport
        The independent check of the trajectory sampled at the verification rate.
    robot_mode : str
        The working mode the robot is assembled in (``robot.assembly.working_mode``);
        ``mode_differs`` says when the plan's is another.
    recovered : tuple of str
        The margins the start lay inside and the motion recovered (empty: none).
    scaling : Scaling
        The speed scaling the limits were met with (and verified at).
    objective : str
        ``PlanOptions.objective`` of the request: ``"smooth"`` or ``"time"``.
    smooth_duration_s : float
        Duration of the smooth objective's plan of the same request, s (NaN when not
        known, e.g. a result built by hand); for the time objective, the duration it beat,
        or ``duration_s`` when it kept that plan.
    kept_smooth : bool
        True when the result is the smooth objective's plan (always for ``"smooth"``; for
        ``"time"``: its path was not faster or failed a check).
    """

    robot: Robot
    start: Pose
    goal: Pose
    mode: str
    path: Path
    trajectory: Trajectory
    cost: float
    mode_costs: dict[str, float]
    min_reach_margin_mm: np.ndarray
    min_type2_index: float
    path_length_mm: float
    plan_ms: float
    nlp_ms: float
    attempts: tuple[Attempt, ...]
    timing: tuple[Candidate, ...]
    verification: VerificationReport
    robot_mode: str = "+++"
    recovered: tuple[str, ...] = ()
    scaling: Scaling = Scaling()
    objective: str = "smooth"
    smooth_duration_s: float = float("nan")
    kept_smooth: bool = True

    @property
    def deadline_reached(self) -> bool:
        """True when the planning deadline ended the search before it had tried everything: the
        plan is verified, but a better path may exist (see ``PlanOptions.deadline_s``). Every
        later step was skipped too, the time objective's among them."""
        return any(a.status == DEADLINE for a in self.attempts)

    @property
    def mode_differs(self) -> bool:
        """True when the plan's working mode is not the one the robot is assembled in."""
        return self.mode != self.robot_mode

    @property
    def start_theta_rad(self) -> np.ndarray:
        """Continuous joint angles at t = 0, shape (3,), rad (turns included)."""
        return self.trajectory.theta0_rad

    @property
    def end_theta_rad(self) -> np.ndarray:
        """Continuous joint angles at the end, shape (3,), rad (the next plan's start)."""
        return self.trajectory.end_theta_rad

    @property
    def duration_s(self) -> float:
        """Duration of the motion, s."""
        return self.trajectory.duration_s

    def sample(self, t_s: Any) -> Samples:
        """Trajectory samples at times ``t_s`` (s); see :meth:`Trajectory.sample`."""
        return self.trajectory.sample(np.asarray(t_s, dtype=float))

    def sample_rate(self, rate_hz: float) -> Samples:
        """Samples at ``rate_hz`` from 0 to the end time (last sample exactly at the end)."""
        return self.trajectory.sample_rate(rate_hz)
