"""04: a sequence of moves through waypoints, joined into one joint trajectory.

    python examples/04_sequence.py [OUTPUT_FOLDER]

Every move is planned in the robot's own working mode, from the joint angles the previous
one ended at (``npl.JointState``, as a controller reports them): the joint angles count
turns across the whole sequence, never wrapped. The moves start and end at rest, so they
join smoothly: the combined trajectory is sampled on one 100 Hz clock, checked with the
independent verifier and written as CSV and JointTrajectory JSON. OUTPUT_FOLDER defaults to $NEEDLEPLAN_OUT, else a
new temporary folder.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np

import needleplan as npl
from needleplan.samples import Samples, sample_times

#: Waypoints (x mm, y mm, phi deg).
WAYPOINTS_DEG = [(0.0, 0.0, 0.0), (60.0, 60.0, 30.0), (-20.0, 50.0, 10.0), (-40.0, -30.0, -15.0),
                 (0.0, 0.0, 0.0)]
RATE_HZ = 100.0


def output_folder() -> Path:
    """First argument, else $NEEDLEPLAN_OUT, else a new temporary folder."""
    given = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("NEEDLEPLAN_OUT")
    out = Path(given) if given else Path(tempfile.mkdtemp(prefix="needleplan_04_"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def join(results: list[npl.PlanResult], rate_hz: float) -> Samples:
    """One trajectory: the moves back to back, sampled at ``rate_hz`` on one clock (each
    move starts at the joint angles the previous one ended at, so no turn is added here)."""
    ends = np.cumsum([r.duration_s for r in results])
    t = sample_times(float(ends[-1]), rate_hz)
    which = np.minimum(np.searchsorted(ends, t, side="left"), len(results) - 1)
    parts = [r.sample(t[which == k] - (ends[k - 1] if k else 0.0)) for k, r in enumerate(results)]

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(p, name) for p in parts])

    return Samples(t, cat("poses"), cat("theta_rad"), cat("dtheta_rad_s"), cat("ddtheta_rad_s2"),
                   cat("jerk_rad_s3"))


def main(out: Path) -> None:
    robot = npl.Robot.default()
    planner = npl.Planner(robot)                     # the NLP is built once, reused by every move
    poses = [npl.Pose.from_deg(*w) for w in WAYPOINTS_DEG]
    results: list[npl.PlanResult] = []
    start: npl.Pose | npl.JointState = poses[0]
    for k, (a, b) in enumerate(zip(poses[:-1], poses[1:], strict=True)):
        r = planner.plan(start, b)                   # the robot's own working mode
        start = npl.JointState(tuple(r.end_theta_rad))   # where the encoders will read next
        results.append(r)
        print(f"move {k + 1}: ({a.x_mm:g}, {a.y_mm:g} mm, {a.phi_deg:g} deg) -> "
              f"({b.x_mm:g}, {b.y_mm:g} mm, {b.phi_deg:g} deg): {r.duration_s:.3f} s, "
              f"{r.path_length_mm:.1f} mm, mode {r.mode}, smallest margin {min(r.min_reach_margin_mm):.1f} mm, "
              f"planned in {r.plan_ms:.0f} ms")
    total = sum(r.duration_s for r in results)
    mode = robot.assembly.working_mode
    print(f"{len(results)} moves in working mode {mode}: {total:.3f} s in total")

    samples = join(results, RATE_HZ)
    report = npl.verify(robot, samples, mode=mode, start=poses[0], goal=poses[-1])
    print(f"joined trajectory: {len(samples)} samples at {RATE_HZ:g} Hz, {samples.duration_s:.3f} s, "
          f"verified: {report.ok}" + ("" if report.ok else " (" + "; ".join(report.reasons) + ")"))
    csv_path, json_path = out / "sequence.csv", out / "sequence.json"
    npl.write_csv(csv_path, samples)
    npl.write_trajectory_json(json_path, samples)
    print(f"wrote {csv_path} and {json_path}")
    if not report.ok:
        raise SystemExit(1)


if __name__ == "__main__":
    main(output_folder())
