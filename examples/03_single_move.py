"""03: plan one move of the coursework robot and write its joint trajectory.

    python examples/03_single_move.py [OUTPUT_FOLDER]

Plans the reference move from (0 mm, 0 mm, 0 deg) to (60 mm, 60 mm, 30 deg) in the best working
mode, prints what the planner guarantees (margins, limits, duration) and writes the
trajectory sampled at 100 Hz as a CSV (mm, degrees, seconds) and as a JointTrajectory-like
JSON (radians, seconds). OUTPUT_FOLDER defaults to $NEEDLEPLAN_OUT, else a new temporary
folder.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

import needleplan as npl


def output_folder() -> Path:
    """First argument, else $NEEDLEPLAN_OUT, else a new temporary folder."""
    given = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("NEEDLEPLAN_OUT")
    out = Path(given) if given else Path(tempfile.mkdtemp(prefix="needleplan_03_"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def main(out: Path) -> None:
    robot = npl.Robot.default()
    start = npl.Pose.from_deg(0.0, 0.0, 0.0)          # x mm, y mm, phi deg
    goal = npl.Pose.from_deg(60.0, 60.0, 30.0)

    result = npl.plan(robot, start, goal)             # mode=None: the best feasible mode
    print(f"move ({start.x_mm:g} mm, {start.y_mm:g} mm, {start.phi_deg:g} deg) -> "
          f"({goal.x_mm:g} mm, {goal.y_mm:g} mm, {goal.phi_deg:g} deg)")
    print(f"working mode {result.mode}; objective per mode solved (mm^2): "
          + ", ".join(f"{m} {c:.1f}" for m, c in sorted(result.mode_costs.items(), key=lambda kv: kv[1])))
    print(f"duration {result.duration_s:.3f} s, path length {result.path_length_mm:.2f} mm, "
          f"planned in {result.plan_ms:.0f} ms")
    margins = ", ".join(f"{m:.2f}" for m in result.min_reach_margin_mm)
    print(f"smallest reach margin per leg: {margins} mm (required {robot.planning.reach_margin_mm:g} mm)")
    print(f"smallest |type-2 index|: {result.min_type2_index:.4f} (required {robot.planning.type2_min:g})")
    rep = result.verification                         # the independent check of the plan
    print(f"verified: {rep.ok}; peak velocity per joint "
          + ", ".join(f"{100 * r:.0f}" for r in rep.peak_velocity_ratio) + " % of the limit "
          f"({math.degrees(robot.limits.max_velocity_rad_s[0]):g} deg/s)")

    samples = result.sample_rate(100.0)               # t = 0 .. duration, last row at the end
    th0, th1 = np.degrees(samples.theta_rad[0]), np.degrees(samples.theta_rad[-1])
    print("joint angles at the start: " + ", ".join(f"{v:.2f}" for v in th0) + " deg")
    print("joint angles at the goal:  " + ", ".join(f"{v:.2f}" for v in th1) + " deg")

    csv_path, json_path = out / "single_move.csv", out / "single_move.json"
    npl.write_csv(csv_path, samples)
    npl.write_trajectory_json(json_path, samples)
    print(f"wrote {csv_path} ({len(samples)} rows at 100 Hz) and {json_path}")


if __name__ == "__main__":
    main(output_folder())
