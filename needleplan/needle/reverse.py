"""The time reverse of a planned motion, as a plan of its own (mm, radians, seconds).

A rest-to-rest motion run backwards meets the same symmetric joint limits, keeps the same
margins and, for rules that do not depend on the direction of travel (the scene's approach
rules), the same clearances. A session uses it so that the approach between two targets
is planned once for both directions. The reverse is exact:

* the path: the control points in reverse order (a clamped uniform B-spline traced back);
* the timing parameter: ``w'(u) = W - w(S - u)``, control values ``W - ctrl[::-1]``;
* the time law: ``w'(t) = W - w(T - t)``, each constant-jerk piece run backwards from its
  end state (w, v, a) as ``(W - w, v, -a)`` with the same jerk.

The reversed plan is verified again, independently, before it is returned.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..kinematics import Pose
from ..path import Path
from ..planning import PlanResult
from ..timing import Reparam, TimeLaw, Trajectory
from ..timing.pieces import piece_state
from ..verification import check_samples


def reversed_law(law: TimeLaw) -> TimeLaw:
    """``w'(t) = W - w(T - t)`` as constant-jerk pieces."""
    dt = law.piece_durations
    w1, v1, a1 = piece_state(law.w0, law.v0, law.a0, law.jerk, dt)        # each piece's end state
    return TimeLaw.from_pieces(dt[::-1], (law.w_end - w1)[::-1], v1[::-1], (-a1)[::-1], law.jerk[::-1].copy(),
                               law.w_end)


def reversed_trajectory(traj: Trajectory) -> Trajectory:
    """The trajectory run backwards (a :class:`~needleplan.timing.Trajectory` of the reversed path)."""
    rp = traj.reparam
    back = Reparam(rp.w_end - rp.ctrl[::-1], rp.u_end)
    return Trajectory(traj.robot, Path(traj.path.control_points[::-1].copy()), traj.mode, back,
                      reversed_law(traj.law))


def reversed_plan(plan: PlanResult, verify_rate_hz: float = 1000.0) -> PlanResult:
    """The plan's motion run backwards, from its goal to its start, verified.

    Raises
    ------
    VerificationError
        The reversed samples fail the independent check (a bug, never expected).
    """
    traj = reversed_trajectory(plan.trajectory)
    samples = traj.sample_rate(verify_rate_hz)
    start, goal = np.asarray(plan.goal.as_array()), np.asarray(plan.start.as_array())
    report = check_samples(plan.robot, samples, mode=plan.mode, start=start, goal=goal)
    return replace(plan, start=Pose(*start), goal=Pose(*goal), path=traj.path, trajectory=traj, verification=report,
                   attempts=(), timing=(), plan_ms=0.0, nlp_ms=0.0)
