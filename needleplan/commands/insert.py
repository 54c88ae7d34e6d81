"""`needleplan insert`: plan a needle insertion (approach, insertion, dwell, retraction).

The target and the entry (one skin point, a stretch of skin, or with ``--body`` and neither
the body's whole boundary, on which the entry with the largest smallest margin is chosen)
define the insertion line. The body (``--body``) only the needle shaft may enter, through
the entry; nothing enters a keep-out (``--avoid`` circles, ``--avoid-polygon``), the shaft
keeps ``--clearance`` from them. Every input and output path is checked before any planning;
files are written only after the whole task was planned and verified, all renamed into
place together once every one is complete.
Exit 2: malformed input; exit 3: a refusal that says which leg, part, keep-out or mode and
where (under ``--json`` the CLI prints a ``{"status": "refused", ...}`` document on stdout).

Units: mm and degrees on the command line and in the files; the ROS 2 JointTrajectory JSON
is in radians and seconds.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from needleplan.commands import common, outputs

DEFAULT_RATE_HZ = 100.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "insert",
        help="plan a needle insertion: approach, insertion along the line, dwell, retraction",
        description="Plan a needle insertion to --target through --entry (or the best entry on "
                    "--entry-segment, or on the whole --body boundary), with every part of the robot out "
                    "of the --body and the keep-outs: an approach to the pre-insertion pose (the tip "
                    "--standoff mm before the entry, on the line), the insertion at the needle's speed "
                    "limit, --dwell seconds at the target, and with --retract the way back. mm and degrees.",
    )
    p.add_argument("--target", metavar="X,Y", required=True, help="target (lesion), mm")
    p.add_argument("--body", metavar="X1,Y1:X2,Y2:...",
                   help="the patient, a polygon in mm (robot frame): only the needle shaft may enter it, "
                        "through the entry; its boundary is the skin")
    p.add_argument("--entry", metavar="X,Y", help="entry point on the skin (on the body's boundary within 0.5 mm), mm")
    p.add_argument("--entry-segment", metavar="X1,Y1:X2,Y2",
                   help="accessible skin from (X1,Y1) to (X2,Y2), mm: the entry is chosen on it (along the "
                        "body's boundary within 0.5 mm); with --body and neither option, on the whole boundary")
    p.add_argument("--avoid", metavar="X,Y,R", action="append", default=[],
                   help="keep-out circle, centre and radius in mm (repeatable)")
    p.add_argument("--avoid-polygon", metavar="X1,Y1:X2,Y2:...", action="append", default=[],
                   help="keep-out polygon in mm (repeatable)")
    p.add_argument("--clearance", metavar="MM", default="2",
                   help="clearance of the needle shaft from every keep-out, mm (default 2)")
    common.add_start_options(p, required=False, default="0,0,0 (the platform centred, unrotated)")
    p.add_argument("--standoff", metavar="MM", default="10",
                   help="tip distance before the entry at the pre-insertion pose, mm (default 10)")
    p.add_argument("--retract", action="store_true", help="retract the needle to the pre-insertion pose")
    p.add_argument("--dwell", metavar="S", default="0",
                   help="hold at the target this long before retracting, s (default 0)")
    p.add_argument("--mode", metavar="MODE",
                   help="working mode such as '+-+', or 'auto': the best mode in which every rule holds for every "
                        "phase (default: the robot's working mode, robot file [assembly])")
    common.add_robot_option(p)
    common.add_planning_options(p)
    p.add_argument("--rate", metavar="HZ", default=str(DEFAULT_RATE_HZ),
                   help=f"sampling rate of the written trajectory, Hz (default {DEFAULT_RATE_HZ:g}, at most "
                        f"{common.MAX_RATE_HZ:g}); lowered for a long insertion to keep at most {common.MAX_ROWS} rows")
    p.add_argument("--out", metavar="FILE.csv", help="write the trajectory CSV (plan columns, then "
                   "tip_x_mm, tip_y_mm, needle_deg, phase)")
    p.add_argument("--trajectory-json", metavar="FILE",
                   help="write a ROS 2 trajectory_msgs/msg/JointTrajectory as JSON (rad, s)")
    outputs.add_ros_options(p)
    common.add_json_option(p)
    p.add_argument("--plot-joints", metavar="FILE.png", help="joint angles, velocities, accelerations and jerks over time")
    p.add_argument("--plot-margins", metavar="FILE.png", help="reach margins, type-2 index and limit use over time")
    p.add_argument("--plot-path", metavar="FILE.png",
                   help="body, skin, keep-outs, needle line, entry, target, the motion and the robot at its "
                        "closest approach")
    outputs.add_animation_options(p)
    p.set_defaults(run=run)


def _output(value: str | None, what: str, suffix: str | None, seen: dict[str, str]) -> str | None:
    from needleplan.errors import InputError

    if value is None:
        return None
    path = common.output_path(what, value, suffix)
    key = os.path.realpath(path)
    if key in seen:
        raise InputError(f"{what}: {path} is also the file of {seen[key]}")
    seen[key] = what
    return path


def _nonneg(text: str, what: str) -> float:
    from needleplan.errors import InputError

    (v,) = common.numbers(text, 1, what)
    if v < 0:
        raise InputError(f"{what}: must be >= 0, got {text.strip()!r}")
    if v > 1e6:
        raise InputError(f"{what}: {text.strip()!r} is out of range (<= 1e6)")
    return v


def _point(text: str, what: str) -> tuple[float, float]:
    from needleplan.errors import InputError

    x, y = common.numbers(text, 2, what)
    if max(abs(x), abs(y)) > 1e6:
        raise InputError(f"{what}: {text.strip()!r} is out of range (|value| <= 1e6 mm)")
    return x, y


def _points(text: str, what: str, least: int) -> list[tuple[float, float]]:
    """'X1,Y1:X2,Y2:...' to at least ``least`` points (mm)."""
    from needleplan.errors import InputError

    parts = text.strip().split(":")
    if len(parts) < least:
        raise InputError(f"{what}: expected at least {least} points X,Y separated by ':', got {text.strip()!r}")
    return [_point(q, what) for q in parts]


def parse_request(args: argparse.Namespace) -> dict[str, Any]:
    """Validate every input and output of the command; the keyword arguments of
    :func:`needleplan.needle.plan_insertion` plus the output settings."""

    from needleplan.errors import InputError

    target = _point(args.target, "--target X,Y (mm)")
    if args.entry is not None and args.entry_segment is not None:
        raise InputError("give at most one of --entry X,Y and --entry-segment X1,Y1:X2,Y2")
    if args.body is None and args.entry is None and args.entry_segment is None:
        raise InputError("give --entry X,Y or --entry-segment X1,Y1:X2,Y2 (or --body to choose the entry on its boundary)")
    entry = _point(args.entry, "--entry X,Y (mm)") if args.entry is not None else None
    segment = None
    if args.entry_segment is not None:
        pts = _points(args.entry_segment, "--entry-segment X1,Y1:X2,Y2 (mm)", 2)
        if len(pts) != 2:
            raise InputError(f"--entry-segment: expected X1,Y1:X2,Y2 (two points separated by ':'), got "
                             f"{args.entry_segment.strip()!r}")
        segment = (pts[0], pts[1])
    body = _points(args.body, "--body X1,Y1:X2,Y2:... (mm)", 3) if args.body is not None else None
    avoid: list[Any] = []
    for text in args.avoid:
        x, y, r = common.numbers(text, 3, "--avoid X,Y,R (mm)")
        if r <= 0:
            raise InputError(f"--avoid: the radius must be > 0 mm, got {text.strip()!r}")
        if max(abs(x), abs(y), r) > 1e6:
            raise InputError(f"--avoid: {text.strip()!r} is out of range (|value| <= 1e6 mm)")
        avoid.append((x, y, r))
    for text in args.avoid_polygon:
        avoid.append(_points(text, "--avoid-polygon X1,Y1:X2,Y2:... (mm)", 3))
    start = common.start_arg(args)
    standoff = _nonneg(args.standoff, "--standoff MM")
    clearance = _nonneg(args.clearance, "--clearance MM")
    dwell = _nonneg(args.dwell, "--dwell S")
    if dwell > 3600:
        raise InputError(f"--dwell: at most 3600 s, got {args.dwell.strip()!r}")
    mode = None if args.mode is None else ("auto" if args.mode.strip() == "auto"
                                           else common.mode_arg(args.mode, allow_auto=False))
    rate = common.rate_arg(args.rate)
    seen: dict[str, str] = {}
    files = {
        "out": _output(args.out, "--out", None, seen),
        "trajectory_json": _output(args.trajectory_json, "--trajectory-json", None, seen),
        "plot_joints": _output(args.plot_joints, "--plot-joints", ".png", seen),
        "plot_margins": _output(args.plot_margins, "--plot-margins", ".png", seen),
        "plot_path": _output(args.plot_path, "--plot-path", ".png", seen),
    }
    if body is not None:
        from needleplan.collision import as_polygon

        as_polygon(body, "--body")                     # malformed polygons are input errors
    return {"target": target, "entry": entry, "entry_segment": segment, "avoid": avoid, "start": start,
            "body": body, "standoff_mm": standoff, "clearance_mm": clearance, "retract": bool(args.retract),
            "dwell_s": dwell, "mode": mode, "rate_hz": rate, "outputs": files, "trajectory_outputs": outputs.parse(args, seen),
            "options": common.plan_options(args)}


def run(args: argparse.Namespace) -> int:
    from needleplan.needle import plan_insertion
    from needleplan.verification import check_samples

    req = parse_request(args)
    robot = common.load_robot(args.robot)
    res = plan_insertion(robot, req["target"], entry=req["entry"], entry_segment=req["entry_segment"],
                         avoid=req["avoid"], start=req["start"], body=req["body"], standoff_mm=req["standoff_mm"],
                         clearance_mm=req["clearance_mm"], retract=req["retract"], dwell_s=req["dwell_s"],
                         mode=req["mode"], options=req["options"])
    samples = res.samples(common.output_rate(res.duration_s, req["rate_hz"]))
    check_samples(robot, samples, mode=res.mode, start=res.start, goal=res.goal)   # the rows as written
    topts = req["trajectory_outputs"]
    report = insertion_report(res, samples)
    report["files"] = {**{k: v for k, v in req["outputs"].items() if v is not None}, **topts.files()}
    _write_outputs(res, samples, req["outputs"], topts)
    if args.json:
        common.emit_json(args, report)
    else:
        sys.stdout.write(format_summary(res, report, {**req["outputs"], **topts.files()}))
    return 0


def insertion_report(res: Any, samples: Any) -> dict[str, Any]:
    """The ``--json`` document (mm, degrees, seconds). The line and axis errors are the
    largest over the verification samples and the written samples."""
    import math

    import numpy as np

    from needleplan.needle import line_errors

    on = samples.extra["phase"] != "approach"
    lerr, aerr = line_errors(res.robot, samples.poses[on], res.entry_mm, res.direction) if on.any() else (
        np.zeros(1), np.zeros(1))

    def num(x: float) -> float | None:
        return float(x) if math.isfinite(float(x)) else None

    ch = res.entry_choice
    return {
        **common.document("ok", "insert"),
        "entry_mm": [float(v) for v in res.entry_mm],
        "target_mm": [float(v) for v in res.target_mm],
        "depth_mm": float(res.depth_mm),
        "mode": res.mode,
        "robot_mode": res.robot.assembly.working_mode,
        "duration_s": float(res.duration_s),
        "phase_durations_s": res.phase_durations_s,
        "phases": res.phase_list(),
        "max_line_error_mm": max(float(res.max_line_error_mm), float(np.max(lerr))),
        "min_reach_margin_mm": [float(v) for v in res.min_reach_margin_mm],   # per leg, as the library
        "min_type2_index": float(res.min_type2_index),
        "min_clearance_mm": num(res.min_clearance_mm),
        "max_axis_error_mm": max(float(res.max_axis_error_mm), float(np.max(aerr))),
        "max_tip_speed_mm_s": float(res.max_tip_speed_mm_s),
        "body": res.scene.body is not None,
        "keep_outs": len(res.scene.keep_outs),
        "closest": None if res.closest is None else res.closest.to_dict(),
        "needle_deg": math.degrees(res.direction_rad),
        "standoff_mm": float(res.standoff_mm),
        "dwell_s": 0.0 if res.dwell is None else float(res.dwell.duration_s),
        "start": {"x_mm": res.start.x_mm, "y_mm": res.start.y_mm, "phi_deg": res.start.phi_deg},
        "pre_insertion": {"x_mm": res.pre_pose.x_mm, "y_mm": res.pre_pose.y_mm, "phi_deg": res.pre_pose.phi_deg},
        "final": {"x_mm": res.final_pose.x_mm, "y_mm": res.final_pose.y_mm, "phi_deg": res.final_pose.phi_deg},
        "entry_choice": None if ch.skin is None else {
            "chosen": ch.chosen.to_dict(),
            "runner_up": None if ch.runner_up is None else ch.runner_up.to_dict(),
            "evaluations": ch.evaluations,
            "on": ch.skin.describe(),
        },
        "samples": len(samples),
    }


def _write_outputs(res: Any, samples: Any, out: dict[str, str | None], topts: outputs.TrajectoryOutputs) -> None:
    """Write every file of the run into one OutputSet: all renamed into place together once
    every one is complete, so a failure anywhere leaves every output untouched."""
    from needleplan.io import OutputSet
    from needleplan.plots.figures import png_bytes

    figures: list[tuple[Any, str]] = []
    if any(out[k] is not None for k in ("plot_joints", "plot_margins", "plot_path")):
        from needleplan.plots import needle as plots

        if out["plot_joints"] is not None:
            figures.append((plots.plot_insertion_joints(res, samples), out["plot_joints"]))
        if out["plot_margins"] is not None:
            figures.append((plots.plot_insertion_margins(res, samples), out["plot_margins"]))
        if out["plot_path"] is not None:
            figures.append((plots.plot_insertion_path(res), out["plot_path"]))
    paths = {k: v for k, v in out.items() if v is not None}

    def animate(tmp: Any) -> None:
        from needleplan.plots.animation import render_animation

        seg = res.entry_choice.segment_mm
        render_animation(res.robot, res.samples(outputs.animation_rate_hz(topts)), tmp, mode=res.mode,
                         fps=topts.fps, size_px=topts.size_px, keep_outs=[k for k in res.avoid if hasattr(k, 'radius_mm')],
                         body=None if res.scene.body is None else res.scene.body.points_mm, skin_mm=seg,
                         line_mm=(res.entry_mm, res.target_mm), fmt=topts.animate_format)

    with OutputSet() as files:
        outputs.write_trajectory_files(files, paths, samples, res.robot, topts, animate)
        for fig, path in figures:
            files.add_bytes(path, png_bytes(fig))


def format_summary(res: Any, report: dict[str, Any], out: dict[str, str | None]) -> str:
    """The readable summary printed without ``--json``."""
    e, t = report["entry_mm"], report["target_mm"]
    mode = report["mode"] + ("" if report["mode"] == report["robot_mode"] else
                             f" (the robot's working mode is {report['robot_mode']})")
    lines = [
        f"insertion: entry ({e[0]:.2f}, {e[1]:.2f}) mm -> target ({t[0]:.2f}, {t[1]:.2f}) mm, depth "
        f"{report['depth_mm']:.2f} mm, needle at {report['needle_deg']:.2f} deg, standoff {report['standoff_mm']:g} mm",
        f"working mode {mode}; duration {report['duration_s']:.3f} s",
        "phases: " + ", ".join(f"{p['name']} {p['start_s']:.3f}-{p['end_s']:.3f} s" for p in report["phases"]),
        f"line error <= {report['max_line_error_mm']:.2g} mm, axis through the entry within "
        f"{report['max_axis_error_mm']:.2g} mm; tip speed <= {report['max_tip_speed_mm_s']:.3f} mm/s",
        f"margins: reach >= {min(report['min_reach_margin_mm']):.2f} mm, |type-2 index| >= {report['min_type2_index']:.3f}"
        + (f", needle shaft to the keep-outs >= {report['min_clearance_mm']:.2f} mm"
           if report["min_clearance_mm"] is not None else ""),
    ]
    c = report["closest"]
    if c is not None:
        lines.append(f"closest approach: {c['part']} to {c['obstacle']}, {c['distance_mm']:.2f} mm ({c['margin_mm']:.2f} "
                     f"mm beyond its rule) at t = {c['time_s']:.3f} s ({c['phase']})")
    if report["body"]:
        lines.append("the needle entered the body only through the entry; no part of the robot touched the body or a "
                     "keep-out")
    else:
        lines.append("approach: the needle tip stayed outside the skin line")
    ch = report["entry_choice"]
    if ch is not None:
        c = ch["chosen"]
        lines.append(f"entry chosen on {ch['on']} at {100 * c['fraction']:.1f}%: smallest margin {c['margin_mm']:.2f} "
                     f"mm ({ch['evaluations']} evaluations)")
        r = ch["runner_up"]
        if r is not None:
            ok = "feasible" if r["feasible"] else "infeasible"
            lines.append(f"runner-up region at {100 * r['fraction']:.1f}% (({r['entry_mm'][0]:.2f}, "
                         f"{r['entry_mm'][1]:.2f}) mm): smallest margin {r['margin_mm']:.2f} mm ({ok})")
        else:
            lines.append("runner-up region: none (the margin has one maximum)")
    for key, what in (("out", "trajectory CSV"), ("trajectory_json", "trajectory JSON"),
                      ("plot_joints", "joint plot"), ("plot_margins", "margin plot"), ("plot_path", "path plot"),
                      ("rosbag", "rosbag2"), ("animate", "animation")):
        if out.get(key) is not None:
            lines.append(f"wrote {what}: {out[key]}")
    return "\n".join(lines) + "\n"
