"""06: one needle insertion: approach, insertion along the line, retraction.

    python examples/06_single_insertion.py [OUTPUT_FOLDER]

The needle of the coursework robot sits at the platform centre and points along the platform's
y axis (the robot file's [needle] table). The target (a lesion) is at (10, 40) mm and the
needle enters the skin at (0, 0) mm, so the platform turns to align the needle with the
line, stops 10 mm before the entry (the pre-insertion pose), inserts at the needle's speed
limit (5 mm/s) and retracts. Prints the phases, the margins and the line accuracy and
writes the trajectory (CSV with the needle columns, JointTrajectory JSON) and the path
figure. OUTPUT_FOLDER defaults to $NEEDLEPLAN_OUT, else a new temporary folder.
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
    out = Path(given) if given else Path(tempfile.mkdtemp(prefix="needleplan_06_"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def main(out: Path) -> None:
    robot = npl.Robot.default()
    target_mm, entry_mm = (10.0, 40.0), (0.0, 0.0)

    result = npl.plan_insertion(robot, target_mm, entry=entry_mm, retract=True)   # start: (0, 0, 0)
    print(f"insertion from entry ({entry_mm[0]:g}, {entry_mm[1]:g}) mm to target ({target_mm[0]:g}, "
          f"{target_mm[1]:g}) mm: depth {result.depth_mm:.2f} mm, needle at {math.degrees(result.direction_rad):.2f} deg")
    pre = result.pre_pose
    print(f"pre-insertion pose ({pre.x_mm:.2f} mm, {pre.y_mm:.2f} mm, {pre.phi_deg:.2f} deg), "
          f"standoff {result.standoff_mm:g} mm; working mode {result.mode}")
    for name, d in result.phase_durations_s.items():
        print(f"  {name:<8} {d:7.3f} s")
    print(f"  total    {result.duration_s:7.3f} s (planned in {result.plan_ms:.0f} ms)")
    print(f"tip speed <= {result.max_tip_speed_mm_s:.3f} mm/s (limit {robot.needle.insertion_speed_mm_s:g}); "
          f"tip off the line <= {result.max_line_error_mm:.1e} mm, axis off the entry <= "
          f"{result.max_axis_error_mm:.1e} mm")
    print("smallest reach margin per leg: " + ", ".join(f"{m:.2f}" for m in result.min_reach_margin_mm)
          + f" mm; smallest |type-2 index| {result.min_type2_index:.3f}; verified: {result.verification.ok}")

    samples = result.samples(100.0)                      # one clock per phase, junctions shared
    insert = samples.extra["phase"] == "insert"
    print(f"{len(samples)} samples at 100 Hz, {int(insert.sum())} of them inserting; joint angles at the target: "
          + ", ".join(f"{v:.2f}" for v in np.degrees(samples.theta_rad[np.flatnonzero(insert)[-1]])) + " deg")
    csv_path, json_path, png_path = out / "insertion.csv", out / "insertion.json", out / "insertion.png"
    npl.write_csv(csv_path, samples)
    npl.write_trajectory_json(json_path, samples)
    from needleplan.plots import save_figure
    from needleplan.plots.needle import plot_insertion_path

    save_figure(plot_insertion_path(result), str(png_path))
    print(f"wrote {csv_path}, {json_path} and {png_path}")


if __name__ == "__main__":
    main(output_folder())
