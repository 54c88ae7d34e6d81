"""A small client of the public API, type-checked with ``mypy --strict`` in CI (.ci/run):
the types a planning tool sees through ``import needleplan as npl`` are real ones.

It is also run by tests/test_public_api.py, so it must work as well as type-check.
"""

from __future__ import annotations

import needleplan as npl


def plan_and_report(robot: npl.Robot, start: npl.Pose, goal: npl.Pose, mode: str | None) -> str:
    result: npl.PlanResult = npl.plan(robot, start, goal, mode)
    samples: npl.Samples = result.sample_rate(50.0)
    report: npl.VerificationReport = npl.verify(robot, samples, mode=result.mode, start=start, goal=goal)
    timing: tuple[npl.Candidate, ...] = result.timing
    trajectory: npl.Trajectory = result.trajectory
    law: npl.TimeLaw = trajectory.law
    path: npl.Path = result.path
    return (f"{result.mode} {result.duration_s:.3f} s, {len(samples)} samples, valid {report.ok}, "
            f"{len(timing)} timing candidates, {law.t0_s.size} pieces, {path.spans} spans")


def refusal_reason(robot: npl.Robot) -> str:
    try:
        npl.plan(robot, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(400, 0, 0))
    except npl.UnreachableError as exc:
        v: npl.Violation = exc.violations[0]
        return f"{v.constraint} leg {v.leg} by {v.amount:.1f} {v.unit}"
    return "planned"


def kinematics(robot: npl.Robot) -> list[str]:
    sol: npl.IKResult = npl.ik(robot, npl.Pose.from_deg(60, 60, 30))
    assemblies: list[npl.Assembly] = npl.fk(robot, sol.theta_for_mode("+++"))
    ws: npl.WorkspaceResult = npl.workspace(robot, phi_rad=0.0)
    return [a.mode for a in assemblies] + [f"{float(ws.area_mm2[0]):.0f}"]


def main() -> None:
    robot = npl.Robot.default()
    options = npl.PlanOptions(minimum_time=False)
    planner = npl.Planner(robot, options)
    print(plan_and_report(robot, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30), "+++"))
    print(planner.plan(npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(10, 0, 0), "+++").mode)
    print(refusal_reason(robot))
    print(kinematics(robot))


if __name__ == "__main__":
    main()
