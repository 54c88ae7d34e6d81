"""06: one needle insertion into a patient beyond the edge of the robot's base.

    python examples/06_single_insertion.py [OUTPUT_FOLDER]

The robot (examples/data/needle_robot.toml) is the coursework robot with a needle that
reaches out of the platform: its tip 215 mm below the platform centre, a 150 mm shaft, a
holder that keeps 10 mm from the skin, links modelled as capsules of radius 12 mm, assembled
in working mode +-+ (the elbows of legs 1 and 2 up, away from the patient). The patient lies
below the base's bottom edge (between B1 and B2): a body outline only the needle shaft may
enter, through its entry point, with the urethra (a keep-out circle) and the pubic arch (two
keep-out polygons) inside.

The entry is chosen on the whole body outline (the one that keeps every rule with the largest
margin); the robot approaches with its links, platform, holder and needle outside the body,
inserts at the needle's speed limit, holds 2 s and retracts. Prints the phases with their
start and end times, the margins and the closest approach, and writes the trajectory (CSV
with the needle columns, JointTrajectory JSON with the phases) and the path figure. Then it
asks for a deeper target in working mode +++ (the coursework robot's): refused, naming the
part that would enter the body and the modes in which every part stays out; and plans it
with ``mode="auto"``. OUTPUT_FOLDER defaults to $NEEDLEPLAN_OUT, else a new temporary folder.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
from pathlib import Path

import needleplan as npl
from needleplan.plots import save_figure
from needleplan.plots.needle import plot_insertion_path

DATA = Path(__file__).resolve().parent / "data"
#: The patient (mm, robot frame): a flat perineum on top, 105 mm beyond the base's bottom edge.
BODY_MM = [(-70, -250), (70, -250), (120, -265), (160, -300), (170, -350), (150, -410), (90, -455), (0, -470),
           (-90, -455), (-150, -410), (-170, -350), (-160, -300), (-120, -265)]
URETHRA = (0.0, -300.0, 4.0)                                  # keep-out circle (x, y, radius) mm
ARCH_LEFT = [(-75, -262), (-45, -262), (-40, -300), (-70, -310)]
ARCH_RIGHT = [(75, -262), (45, -262), (40, -300), (70, -310)]


def output_folder() -> Path:
    """First argument, else $NEEDLEPLAN_OUT, else a new temporary folder."""
    given = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("NEEDLEPLAN_OUT")
    out = Path(given) if given else Path(tempfile.mkdtemp(prefix="needleplan_06_"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def main(out: Path) -> None:
    robot = npl.Robot.from_toml(DATA / "needle_robot.toml")
    nd = robot.needle
    avoid = [URETHRA, npl.Polygon(tuple(ARCH_LEFT)), npl.Polygon(tuple(ARCH_RIGHT))]
    print(f"needle: tip {nd.tip_mm[1]:g} mm from the platform centre, shaft {nd.shaft_length_mm:g} mm, holder "
          f"clearance {nd.holder_clearance_mm:g} mm; links of radius {robot.collision.link_radius_mm:g} mm; "
          f"working mode {robot.assembly.working_mode}")
    target = (20.0, -285.0)
    result = npl.plan_insertion(robot, target, body=BODY_MM, avoid=avoid, retract=True, dwell_s=2.0)
    e = result.entry_mm
    print(f"target ({target[0]:g}, {target[1]:g}) mm: entry chosen on the body's outline at ({e[0]:.2f}, {e[1]:.2f}) "
          f"mm, depth {result.depth_mm:.2f} mm, needle at {math.degrees(result.direction_rad):.2f} deg, "
          f"working mode {result.mode}")
    for name, (t0, t1) in result.phase_times_s.items():
        print(f"  {name:<8} {t0:7.3f} s to {t1:7.3f} s")
    print(f"  total    {result.duration_s:7.3f} s (planned in {result.plan_ms:.0f} ms)")
    c = result.closest
    assert c is not None
    print(f"closest approach: {c.part} to {c.obstacle}: {c.distance_mm:.2f} mm at t = {c.time_s:.2f} s ({c.phase})")
    print(f"needle shaft to the keep-outs >= {result.min_clearance_mm:.2f} mm; tip off the line <= "
          f"{result.max_line_error_mm:.1e} mm; verified: {result.verification.ok}")
    samples = result.samples(100.0)
    csv_path, json_path, png_path = out / "insertion.csv", out / "insertion.json", out / "insertion.png"
    npl.write_csv(csv_path, samples)
    npl.write_trajectory_json(json_path, samples, robot.joint_names)   # exactly the ROS 2 message
    # the phases' times go with it as data of their own (the message has no place for them)
    (out / "insertion_phases.json").write_text(json.dumps(result.phase_list(), indent=2) + "\n")
    save_figure(plot_insertion_path(result), str(png_path))
    print(f"wrote {csv_path}, {json_path} and {png_path}")

    deeper = (-30.0, -330.0)
    try:
        npl.plan_insertion(robot, deeper, body=BODY_MM, avoid=avoid, retract=True, mode="+++")
    except npl.CollisionError as exc:
        print(f"target ({deeper[0]:g}, {deeper[1]:g}) mm in working mode +++: refused: {exc}")
    auto = npl.plan_insertion(robot, deeper, body=BODY_MM, avoid=avoid, retract=True, mode="auto")
    print(f"with mode auto: working mode {auto.mode}, {auto.duration_s:.2f} s, entry ({auto.entry_mm[0]:.2f}, "
          f"{auto.entry_mm[1]:.2f}) mm")


if __name__ == "__main__":
    main(output_folder())
