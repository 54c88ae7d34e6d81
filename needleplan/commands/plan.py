"""`needleplan plan --from X,Y,PHI --to X,Y,PHI`: plan, time and verify one platform motion.

Poses in mm, mm, deg. The plan keeps one working mode (``--mode``, default the robot's own,
``[assembly] working_mode``; ``auto`` chooses the best of the modes feasible at both ends),
every leg's reach margin and the type-2 index margin, and the joints' ranges and velocity,
acceleration and jerk limits (scaled by ``--velocity-scaling`` etc.); it starts and ends at
rest. ``--from-joints`` starts from the encoders' angles; a start inside its margins is
planned out of them unless ``--strict-start``.

Outputs (only after the plan succeeded):

* a readable summary on stdout (or ``--json``);
* ``--out FILE.csv``: the trajectory sampled at ``--rate`` Hz (mm, degrees, seconds);
* ``--trajectory-json FILE.json``: a ROS 2 ``trajectory_msgs/msg/JointTrajectory`` (radians,
  seconds as ``{sec, nanosec}``), ``--rosbag DIR``: the same message in a rosbag2;
* ``--plot-joints / --plot-margins / --plot-path FILE.png``: figures; ``--animate FILE.gif``;
* ``--save-plan FILE.json``: the plan file that ``retime`` and ``stop`` read.

All files of a run are renamed into place together, once every one is complete
(:class:`needleplan.io.OutputSet`).

Exit codes: 0 planned; 2 malformed input (nothing planned, nothing written); 3 refused
(unreachable end pose, inside a margin, a type-2 singularity between start and goal, no
feasible mode, solver failed): the reason on stderr, no file written or changed. Under
``--json`` a refusal prints ``{"status": "refused", "reason": ...}`` on stdout (the CLI does).
"""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING, Any

from needleplan.commands import common, outputs

if TYPE_CHECKING:
    from needleplan.planning import PlanResult
    from needleplan.robot import Robot
    from needleplan.samples import Samples


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="plan a time-optimal, verified platform motion between two poses",
        description=(
            "Plan a platform motion from one pose to another (X,Y,PHI in mm, mm, deg) in one working "
            "mode, keeping the reach and type-2 margins and the joint velocity, acceleration and "
            "jerk limits; starts and ends at rest. Prints a summary (or --json) and optionally "
            "writes the sampled trajectory (CSV, JointTrajectory JSON) and figures. "
            "Exit 0 planned, 2 malformed input, 3 refused (the reason on stderr; no file written)."
        ),
    )
    common.add_start_options(p)
    p.add_argument("--to", dest="goal", metavar="X,Y,PHI", required=True,
                   help="goal pose x_mm,y_mm,phi_deg")
    p.add_argument("--mode", metavar="MODE", default=None,
                   help="working mode such as '+-+' (branch of legs 1, 2, 3); default: the robot's own "
                   "([assembly] working_mode, +++ for the coursework robot); 'auto': the best mode feasible at "
                   "both ends (a robot cannot change mode by itself: the summary says when it differs)")
    common.add_planning_options(p)
    common.add_robot_option(p)
    outputs.add_output_options(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from needleplan.planning import plan

    start = common.start_arg(args)
    goal = common.pose_arg(args.goal, "--to X,Y,PHI (mm, mm, deg)")
    mode = common.planning_mode_arg(args.mode)
    options = common.plan_options(args)
    rate = common.rate_arg(args.rate)
    paths, topts = outputs.check_outputs(args)
    robot = common.load_robot(args.robot)
    result = plan(robot, start, goal, mode, options=options)

    rate = common.output_rate(result.duration_s, rate)     # a long plan: sparser, not millions of rows
    samples = result.sample_rate(rate)
    figures = outputs.render_figures(result, paths)   # render everything before writing
    files = outputs.write_outputs(paths, samples, figures, result, topts)
    chosen = "robot" if mode is None else "auto" if mode == "auto" else "given"
    if args.json:
        common.emit_json(args, report(result, samples, rate, chosen=chosen, files=files))
    else:
        print(summary(result, samples, rate, chosen=chosen, files=files))
    return 0


def _pose_dict(q: Any) -> dict[str, float]:
    # rounded to 1e-9 so that the degree -> radian -> degree round trip prints as typed
    return {"x_mm": round(float(q[0]), 9), "y_mm": round(float(q[1]), 9),
            "phi_deg": round(math.degrees(float(q[2])), 9)}


def report(result: PlanResult, samples: Samples, rate_hz: float, *, chosen: str,
           files: dict[str, str]) -> dict[str, Any]:
    """The ``--json`` document (mm, degrees, seconds); ``chosen``: how the mode was chosen
    (``"robot"``: the robot's own, ``"given"``, ``"auto"``)."""
    import numpy as np

    v = result.verification
    margins = [float(m) for m in result.min_reach_margin_mm]
    return {
        **common.document("ok", "plan"),
        "mode": result.mode,
        "mode_chosen": chosen,
        "robot_mode": result.robot_mode,
        "mode_differs": bool(result.mode_differs),
        "recovered": list(result.recovered),
        "scaling": {"velocity": result.scaling.velocity, "acceleration": result.scaling.acceleration,
                    "jerk": result.scaling.jerk},
        "duration_s": float(result.duration_s),
        "objective": result.objective,
        "smooth_duration_s": float(result.smooth_duration_s),
        "kept_smooth": bool(result.kept_smooth),
        "deadline_reached": bool(result.deadline_reached),
        "path_length_mm": float(result.path_length_mm),
        "min_reach_margin_mm": margins,                  # per leg, as PlanResult.min_reach_margin_mm
        "min_type2_index": float(result.min_type2_index),
        "plan_ms": float(result.plan_ms),
        "nlp_ms": float(result.nlp_ms),
        "samples": len(samples),
        "rate_hz": rate_hz,
        "start": _pose_dict(result.start.as_array()),
        "goal": _pose_dict(result.goal.as_array()),
        "start_theta_deg": [float(x) for x in np.degrees(samples.theta_rad[0])],
        "end_theta_deg": [float(x) for x in np.degrees(samples.theta_rad[-1])],
        "peak_velocity_ratio": [float(x) for x in v.peak_velocity_ratio],
        "peak_acceleration_ratio": [float(x) for x in v.peak_acceleration_ratio],
        "peak_jerk_ratio": [float(x) for x in v.peak_jerk_ratio],
        "mode_costs": {m: float(c) for m, c in result.mode_costs.items()},
        "files": dict(files),
    }


def _objective_line(result: PlanResult) -> str:
    if result.kept_smooth and result.deadline_reached:
        return "  objective time: kept the smooth plan (not tried: the deadline had passed)"
    if result.kept_smooth:
        return "  objective time: kept the smooth plan (no faster path passed every check)"
    return f"  objective time: {result.smooth_duration_s:.3f} s with the smooth objective"


def _deg3(a: Any) -> str:
    import numpy as np

    return ", ".join(f"{float(x):.2f}" for x in np.degrees(a))


def _pose_text(q: Any) -> str:
    x, y, phi = (round(float(v), 9) + 0.0 for v in (q[0], q[1], math.degrees(q[2])))    # no "-0.00"
    return f"x = {x:.2f} mm, y = {y:.2f} mm, phi = {phi:.2f} deg"


def summary(result: PlanResult, samples: Samples, rate_hz: float, *, chosen: str,
            files: dict[str, str]) -> str:
    """The readable summary printed without ``--json`` (``chosen`` as for :func:`report`)."""
    robot: Robot = result.robot
    v = result.verification

    how = {"robot": "the robot's", "given": "given"}.get(chosen, "auto")
    if chosen == "auto":
        solved = ", ".join(f"{m} {c:.1f}" for m, c in sorted(result.mode_costs.items(), key=lambda kv: kv[1]))
        how = f"auto; objective (mm^2) of the modes solved: {solved}" if solved else "auto"
    margins = ", ".join(f"{m:.2f}" for m in result.min_reach_margin_mm)
    solves = sum(1 for a in result.attempts if a.iterations > 0)
    lines = [
        f"planned: mode {result.mode} ({how})",
        *([f"  NOTE: the robot is assembled in mode {result.robot_mode}; this plan is for mode {result.mode}, "
           f"which the robot cannot reach without being reassembled"] if result.mode_differs else []),
        *([f"  recovered from a start inside its margins: {'; '.join(result.recovered)}"] if result.recovered else []),
        *(["  NOTE: the search stopped at the planning deadline; this plan is verified, but a better path "
           "may exist"] if result.deadline_reached else []),
        *([f"  speed scaling: velocity {result.scaling.velocity:g}, acceleration {result.scaling.acceleration:g}, "
           f"jerk {result.scaling.jerk:g}"] if not result.scaling.is_identity else []),
        f"  start: {_pose_text(result.start.as_array())}",
        f"  goal:  {_pose_text(result.goal.as_array())}",
        f"  duration: {result.duration_s:.3f} s, path length: {result.path_length_mm:.2f} mm",
        *([_objective_line(result)] if result.objective != "smooth" else []),
        f"  smallest reach margin per leg: {margins} mm (required {robot.planning.reach_margin_mm:g} mm)",
        f"  smallest |type-2 index|: {result.min_type2_index:.4f} (required {robot.planning.type2_min:g})",
        f"  peak % of limit (joints 1/2/3): velocity {common.percents(v.peak_velocity_ratio)}, acceleration "
        f"{common.percents(v.peak_acceleration_ratio)}, jerk {common.percents(v.peak_jerk_ratio)}",
        f"  start joint angles: theta = ({_deg3(samples.theta_rad[0])}) deg",
        f"  end joint angles:   theta = ({_deg3(samples.theta_rad[-1])}) deg",
        f"  plan time: {result.plan_ms:.1f} ms ({solves} NLP solve{'s' if solves != 1 else ''}, "
        f"{result.nlp_ms:.1f} ms)",
    ]
    names = {"out": f"trajectory CSV, {len(samples)} rows at {rate_hz:g} Hz",
             "trajectory_json": f"JointTrajectory JSON, {len(samples)} points at {rate_hz:g} Hz",
             "plot_joints": "joint profiles figure", "plot_margins": "margins figure",
             "plot_path": "path figure", "save_plan": "plan file: retime and stop read it",
             "rosbag": "rosbag2 with the JointTrajectory", "animate": "animation"}
    for attr, path in files.items():
        lines.append(f"  wrote {path} ({names[attr]})")
    return "\n".join(lines)
