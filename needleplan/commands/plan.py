"""`needleplan plan --from X,Y,PHI --to X,Y,PHI`: plan, time and verify one platform motion.

Poses in mm, mm, deg. The plan keeps one working mode (``--mode``, default ``auto``: the
best of the modes feasible at both ends), every leg's reach margin and the type-2 index
margin, and the joints' velocity, acceleration and jerk limits; it starts and ends at rest.

Outputs (each written atomically, only after the plan succeeded):

* a readable summary on stdout (or ``--json``);
* ``--out FILE.csv``: the trajectory sampled at ``--rate`` Hz (mm, degrees, seconds);
* ``--trajectory-json FILE.json``: a ROS 2 ``trajectory_msgs/msg/JointTrajectory`` (radians,
  seconds as ``{sec, nanosec}``), ``--rosbag DIR``: the same message in a rosbag2;
* ``--plot-joints / --plot-margins / --plot-path FILE.png``: figures; ``--animate FILE.gif``.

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
import os
from typing import TYPE_CHECKING, Any

from needleplan.commands import common, outputs

if TYPE_CHECKING:
    from needleplan.planning import PlanResult
    from needleplan.robot import Robot
    from needleplan.samples import Samples


#: option -> (attribute, required extension)
_OUTPUTS = (
    ("--out", "out", ".csv"),
    ("--trajectory-json", "trajectory_json", ".json"),
    ("--plot-joints", "plot_joints", ".png"),
    ("--plot-margins", "plot_margins", ".png"),
    ("--plot-path", "plot_path", ".png"),
)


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
    p.add_argument("--from", dest="start", metavar="X,Y,PHI", required=True,
                   help="start pose x_mm,y_mm,phi_deg (e.g. --from -30,0,-10 or --from=-30,0,-10)")
    p.add_argument("--to", dest="goal", metavar="X,Y,PHI", required=True,
                   help="goal pose x_mm,y_mm,phi_deg")
    p.add_argument("--mode", metavar="MODE", default="auto",
                   help="working mode such as '+-+' (branch of legs 1, 2, 3), or 'auto' (default): "
                   "the best mode feasible at both ends")
    common.add_robot_option(p)
    p.add_argument("--rate", metavar="HZ", default="100",
                   help=f"sampling rate of --out and --trajectory-json, Hz (default 100, at most {common.MAX_RATE_HZ:g})")
    p.add_argument("--out", metavar="FILE.csv", help="write the trajectory CSV (mm, deg, s) sampled at --rate")
    p.add_argument("--trajectory-json", metavar="FILE.json",
                   help="write a ROS 2 trajectory_msgs/msg/JointTrajectory as JSON (rad, s) sampled at --rate")
    outputs.add_ros_options(p)
    common.add_json_option(p)
    p.add_argument("--plot-joints", metavar="FILE.png",
                   help="figure: joint angle, velocity, acceleration and jerk over time with the limits")
    p.add_argument("--plot-margins", metavar="FILE.png",
                   help="figure: reach margins, type-2 index and joint-limit usage over time")
    p.add_argument("--plot-path", metavar="FILE.png",
                   help="figure: the platform path over the workspace, the robot at start and goal")
    outputs.add_animation_options(p)
    p.set_defaults(run=run)


def output_paths(args: argparse.Namespace, seen: dict[str, str] | None = None) -> dict[str, str]:
    """Validated output paths by attribute name, before anything is planned.

    Each must end in its extension, its folder must exist and be writable, it must not be a
    folder itself, and no two outputs may share a file (``seen``: real path -> option).
    """
    from needleplan.errors import InputError

    out: dict[str, str] = {}
    seen = {} if seen is None else seen
    for flag, attr, ext in _OUTPUTS:
        value = getattr(args, attr)
        if value is None:
            continue
        path = common.output_path(flag, value, ext)
        key = os.path.realpath(path)
        if key in seen:
            raise InputError(f"{flag}: {path!r} is also the file of {seen[key]}")
        seen[key] = flag
        out[attr] = path
    return out


def run(args: argparse.Namespace) -> int:
    from needleplan.planning import plan

    start = common.pose_arg(args.start, "--from X,Y,PHI (mm, mm, deg)")
    goal = common.pose_arg(args.goal, "--to X,Y,PHI (mm, mm, deg)")
    mode = common.mode_arg(args.mode)
    rate = common.rate_arg(args.rate)
    taken: dict[str, str] = {}
    paths = output_paths(args, taken)
    topts = outputs.parse(args, taken)
    robot = common.load_robot(args.robot)
    result = plan(robot, start, goal, mode)

    samples = result.sample_rate(rate)
    figures = _figures(result, paths)
    _write(paths, samples, figures, result, topts)
    files = {**paths, **topts.files()}
    if args.json:
        common.emit_json(args, report(result, samples, rate, auto=mode is None, files=files))
    else:
        print(summary(result, samples, rate, auto=mode is None, files=files))
    return 0


def _figures(result: PlanResult, paths: dict[str, str]) -> dict[str, Any]:
    if not any(k.startswith("plot_") for k in paths):
        return {}
    from needleplan.plots import trajectory as tp

    figs: dict[str, Any] = {}
    if "plot_path" in paths:
        figs["plot_path"] = tp.plot_path(result)
    if "plot_joints" in paths or "plot_margins" in paths:
        smooth = result.sample_rate(tp.PLOT_RATE_HZ)        # one sampling for both figures
        if "plot_joints" in paths:
            figs["plot_joints"] = tp.plot_joints(smooth, result.robot, mode=result.mode)
        if "plot_margins" in paths:
            figs["plot_margins"] = tp.plot_margins(smooth, result.robot, mode=result.mode)
    return figs


def _write(paths: dict[str, str], samples: Samples, figures: dict[str, Any], result: PlanResult,
           topts: outputs.TrajectoryOutputs) -> None:
    """Write every file of the run into one OutputSet: each to a temporary, all renamed into
    place once every one is complete (a failure anywhere leaves every output untouched)."""
    from needleplan.io import OutputSet
    from needleplan.plots.figures import png_bytes

    def animate(tmp: Any) -> None:
        from needleplan.plots.animation import render_animation

        render_animation(result.robot, result.sample_rate(outputs.animation_rate_hz(topts)), tmp,
                         mode=result.mode, fps=topts.fps, size_px=topts.size_px, fmt=topts.animate_format)

    with OutputSet() as out:
        outputs.write_trajectory_files(out, paths, samples, result.robot, topts, animate)
        for attr, fig in figures.items():
            out.add_bytes(paths[attr], png_bytes(fig))


def _pose_dict(q: Any) -> dict[str, float]:
    # rounded to 1e-9 so that the degree -> radian -> degree round trip prints as typed
    return {"x_mm": round(float(q[0]), 9), "y_mm": round(float(q[1]), 9),
            "phi_deg": round(math.degrees(float(q[2])), 9)}


def report(result: PlanResult, samples: Samples, rate_hz: float, *, auto: bool,
           files: dict[str, str]) -> dict[str, Any]:
    """The ``--json`` document (mm, degrees, seconds)."""
    import numpy as np

    v = result.verification
    margins = [float(m) for m in result.min_reach_margin_mm]
    return {
        **common.document("ok", "plan"),
        "mode": result.mode,
        "mode_chosen": "auto" if auto else "given",
        "duration_s": float(result.duration_s),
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


def _deg3(a: Any) -> str:
    import numpy as np

    return ", ".join(f"{float(x):.2f}" for x in np.degrees(a))


def _pose_text(q: Any) -> str:
    return f"x = {q[0]:.2f} mm, y = {q[1]:.2f} mm, phi = {math.degrees(q[2]):.2f} deg"


def summary(result: PlanResult, samples: Samples, rate_hz: float, *, auto: bool,
            files: dict[str, str]) -> str:
    """The readable summary printed without ``--json``."""
    robot: Robot = result.robot
    v = result.verification

    how = "given"
    if auto:
        solved = ", ".join(f"{m} {c:.1f}" for m, c in sorted(result.mode_costs.items(), key=lambda kv: kv[1]))
        how = f"auto; objective (mm^2) of the modes solved: {solved}" if solved else "auto"
    margins = ", ".join(f"{m:.2f}" for m in result.min_reach_margin_mm)
    solves = sum(1 for a in result.attempts if a.status != "skipped")
    lines = [
        f"planned: mode {result.mode} ({how})",
        f"  start: {_pose_text(result.start.as_array())}",
        f"  goal:  {_pose_text(result.goal.as_array())}",
        f"  duration: {result.duration_s:.3f} s, path length: {result.path_length_mm:.2f} mm",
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
             "plot_path": "path figure", "rosbag": "rosbag2 with the JointTrajectory",
             "animate": "animation"}
    for attr, path in files.items():
        lines.append(f"  wrote {path} ({names[attr]})")
    return "\n".join(lines)
