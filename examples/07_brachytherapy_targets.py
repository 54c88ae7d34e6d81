"""07: several targets from one stretch of skin, as in a brachytherapy session.

    python examples/07_brachytherapy_targets.py [OUTPUT_FOLDER]

Seed placement: a template of targets inside the prostate (here four points), one stretch
of accessible skin below them, and a structure the needles must miss (a keep-out circle,
e.g. the urethra, with 2 mm clearance). For every target the entry on the skin segment that
maximises the smallest margin of the whole insertion (leg reach, type-2 index, clearance)
is chosen by optimisation; the robot approaches from where the previous needle was
retracted, inserts and retracts. The first insertion chooses the working mode and the
others keep it: a parallel robot cannot change its working mode without passing a type-1
singularity. Each target gets its own joint trajectory (CSV and
JointTrajectory JSON) and path figure. OUTPUT_FOLDER defaults to $NEEDLEPLAN_OUT, else a
new temporary folder.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import needleplan as npl
from needleplan.plots import save_figure
from needleplan.plots.needle import plot_insertion_path

#: Targets (x mm, y mm), the skin segment and the keep-out circle (x, y, radius mm).
TARGETS_MM = [(-15.0, 45.0), (0.0, 55.0), (15.0, 45.0), (-25.0, 70.0)]
SKIN_MM = ((-80.0, -30.0), (80.0, -30.0))
AVOID = [(0.0, 25.0, 5.0)]


def output_folder() -> Path:
    """First argument, else $NEEDLEPLAN_OUT, else a new temporary folder."""
    given = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("NEEDLEPLAN_OUT")
    out = Path(given) if given else Path(tempfile.mkdtemp(prefix="needleplan_07_"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def main(out: Path) -> None:
    robot = npl.Robot.default()
    start = npl.Pose(0.0, 0.0, 0.0)
    mode = None                                           # the first insertion chooses the working mode
    total = 0.0
    print(f"skin segment ({SKIN_MM[0][0]:g}, {SKIN_MM[0][1]:g}) - ({SKIN_MM[1][0]:g}, {SKIN_MM[1][1]:g}) mm, "
          f"keep-out circle at ({AVOID[0][0]:g}, {AVOID[0][1]:g}) mm, radius {AVOID[0][2]:g} mm")
    print(f"{'#':>2}  {'target (mm)':>14}  {'entry (mm)':>16}  {'margin':>7}  {'runner-up at':>17}  "
          f"{'mode':>4}  {'depth':>6}  {'clear':>6}  {'time (s)':>8}")
    for k, target in enumerate(TARGETS_MM, start=1):
        result = npl.plan_insertion(robot, target, entry_segment=SKIN_MM, avoid=AVOID, start=start, retract=True,
                                    mode=mode)
        ch = result.entry_choice
        ru = f"{ch.runner_up.margin_mm:6.2f} ({100 * ch.runner_up.fraction:3.0f}%)" if ch.runner_up is not None \
            else f"{'-':>12}"
        ru = f"{ru:>17}"
        e = result.entry_mm
        print(f"{k:>2}  ({target[0]:5.1f}, {target[1]:5.1f})  ({e[0]:6.2f}, {e[1]:6.2f})  "
              f"{ch.chosen.margin_mm:7.2f}  {ru}  {result.mode:>4}  {result.depth_mm:6.2f}  "
              f"{result.min_clearance_mm:6.2f}  {result.duration_s:8.2f}")
        samples = result.samples(100.0)
        npl.write_csv(out / f"target{k}.csv", samples)
        npl.write_trajectory_json(out / f"target{k}.json", samples)
        save_figure(plot_insertion_path(result), str(out / f"target{k}.png"))
        start = result.goal                               # the next approach starts where this one ended,
        mode = result.mode                                # in the same working mode (it cannot change at rest)
        total += result.duration_s
    print(f"margins in mm (the smallest over the insertion line: reach beyond the 5 mm margin, type-2 index "
          f"scaled by the platform radius, clearance beyond 2 mm); session {total:.1f} s of motion")
    print(f"wrote target1..{len(TARGETS_MM)}.csv/.json/.png to {out}")


if __name__ == "__main__":
    main(output_folder())
