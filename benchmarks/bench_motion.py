"""What a controller does with a plan, timed: stop, retime, and a start from the encoders.

Run:  python benchmarks/bench_motion.py [--repeats 30] [--json out.json]

* stop: the reference move's plan saved and loaded back (``load_plan``), then
  ``stop(plan, T)`` at ``repeats`` instants spread over the motion; warm median (the plan's
  shared stop model is built by the first stop, which is not counted) and max;
* retime: ``retime(plan, Scaling(0.5, 0.25, 0.125))`` (a pure time scaling: exact), warm
  median; and ``Scaling(0.5, 1, 1)`` (velocity only: timed afresh too), warm median;
* ``--from-joints``: plan() of the reference move from the encoders' angles
  (``JointState``) against plan() from the pose, warm medians measured alternately in the
  same process; the difference is what the joint start adds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

import numpy as np

import needleplan as npl
from needleplan import kinematics as kin

START, GOAL = npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)


def _ms(f) -> float:  # type: ignore[no-untyped-def]
    t = time.perf_counter()
    f()
    return (time.perf_counter() - t) * 1e3


def measure(repeats: int = 30) -> dict[str, float]:
    robot = npl.Robot.default()
    res = npl.plan(robot, START, GOAL)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "plan.json")
        npl.save_plan(res, path)
        load_ms = _ms(lambda: npl.load_plan(path))
        plan = npl.load_plan(path)
    at = np.linspace(0.02, 0.98, repeats) * plan.duration_s
    npl.stop(plan, float(at[0]))                                  # builds the shared stop model
    stops = [_ms(lambda t=float(t): npl.stop(plan, t)) for t in at]
    uniform, velocity = npl.Scaling(0.5, 0.25, 0.125), npl.Scaling(0.5, 1.0, 1.0)
    npl.retime(plan, uniform)
    npl.retime(plan, velocity)
    retime_uniform = [_ms(lambda: npl.retime(plan, uniform)) for _ in range(repeats)]
    retime_velocity = [_ms(lambda: npl.retime(plan, velocity)) for _ in range(max(repeats // 3, 3))]
    joints = npl.JointState(tuple(kin.joint_angles(robot, START, "+++") + [2 * np.pi, 0.0, 0.0]))
    npl.plan(robot, joints, GOAL)
    from_pose, from_joints = [], []
    for _ in range(repeats):                                      # alternate, so drift hits both
        from_pose.append(_ms(lambda: npl.plan(robot, START, GOAL)))
        from_joints.append(_ms(lambda: npl.plan(robot, joints, GOAL)))
    return {
        "repeats": repeats,
        "load_ms": load_ms,
        "stop_median_ms": statistics.median(stops),
        "stop_max_ms": max(stops),
        "retime_uniform_median_ms": statistics.median(retime_uniform),
        "retime_velocity_median_ms": statistics.median(retime_velocity),
        "plan_from_pose_median_ms": statistics.median(from_pose),
        "plan_from_joints_median_ms": statistics.median(from_joints),
        "from_joints_adds_ms": statistics.median(from_joints) - statistics.median(from_pose),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--json", metavar="FILE")
    a = ap.parse_args()
    f = measure(a.repeats)
    for k, v in f.items():
        print(f"{k:30s} {v:.3f}" if isinstance(v, float) else f"{k:30s} {v}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(f, fh, indent=2)


if __name__ == "__main__":
    sys.exit(main())
