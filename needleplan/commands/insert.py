"""`needleplan insert`: plan a needle insertion (approach, insertion, optional retraction).

The target and the entry (one skin point, or a stretch of skin from which the entry with the
largest smallest margin is chosen) define the insertion line; keep-out circles must clear the
needle shaft between entry and target. Every input and output path is checked before any
planning; files are written only after the whole task was planned and verified, all
renamed into place together once every one is complete. Exit 2: malformed input; exit 3: a
refusal that says which leg, circle or mode and where on the line (under ``--json`` the CLI
prints a ``{"status": "refused", ...}`` document on stdout).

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
        help="plan a needle insertion: approach, insertion along the line, optional retraction",
        description="Plan a needle insertion to --target through --entry (or the best entry on "
                    "--entry-segment), missing the --avoid circles: an approach to the pre-insertion "
                    "pose (the tip --standoff mm before the entry, on the line), the insertion at the "
                    "needle's speed limit, and with --retract the way back. mm and degrees.",
    )
    p.add_argument("--target", metavar="X,Y", required=True, help="target (lesion), mm")
    p.add_argument("--entry", metavar="X,Y", help="entry point on the skin, mm")
    p.add_argument("--entry-segment", metavar="X1,Y1:X2,Y2",
                   help="accessible skin from (X1,Y1) to (X2,Y2), mm: the entry is chosen on it")
    p.add_argument("--avoid", metavar="X,Y,R", action="append", default=[],
                   help="keep-out circle, centre and radius in mm (repeatable)")
    p.add_argument("--clearance", metavar="MM", default="2",
                   help="clearance of the needle shaft from every keep-out circle, mm (default 2)")
    p.add_argument("--from", dest="start", metavar="X,Y,PHI",
                   help="start pose, mm, mm, deg (default 0,0,0: the platform centred, unrotated)")
    p.add_argument("--standoff", metavar="MM", default="10",
                   help="tip distance before the entry at the pre-insertion pose, mm (default 10)")
    p.add_argument("--retract", action="store_true", help="retract the needle to the pre-insertion pose")
    p.add_argument("--mode", metavar="MODE", default="auto",
                   help="working mode such as '+-+', or 'auto' (default): the best mode that serves every phase")
    common.add_robot_option(p)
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
                   help="skin segment, keep-out circles, needle line, entry, target and the motion")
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


def parse_request(args: argparse.Namespace) -> dict[str, Any]:
    """Validate every input and output of the command; the keyword arguments of
    :func:`needleplan.needle.plan_insertion` plus the output settings."""

    from needleplan.errors import InputError

    target = _point(args.target, "--target X,Y (mm)")
    if (args.entry is None) == (args.entry_segment is None):
        raise InputError("give exactly one of --entry X,Y and --entry-segment X1,Y1:X2,Y2")
    entry = _point(args.entry, "--entry X,Y (mm)") if args.entry is not None else None
    segment = None
    if args.entry_segment is not None:
        parts = args.entry_segment.strip().split(":")
        if len(parts) != 2:
            raise InputError(f"--entry-segment: expected X1,Y1:X2,Y2 (two points separated by ':'), got "
                             f"{args.entry_segment.strip()!r}")
        segment = (_point(parts[0], "--entry-segment X1,Y1:X2,Y2 (mm)"),
                   _point(parts[1], "--entry-segment X1,Y1:X2,Y2 (mm)"))
    avoid = []
    for text in args.avoid:
        x, y, r = common.numbers(text, 3, "--avoid X,Y,R (mm)")
        if r <= 0:
            raise InputError(f"--avoid: the radius must be > 0 mm, got {text.strip()!r}")
        if max(abs(x), abs(y), r) > 1e6:
            raise InputError(f"--avoid: {text.strip()!r} is out of range (|value| <= 1e6 mm)")
        avoid.append((x, y, r))
    start = common.pose_arg(args.start, "--from X,Y,PHI (mm, mm, deg)") if args.start is not None else None
    standoff = _nonneg(args.standoff, "--standoff MM")
    clearance = _nonneg(args.clearance, "--clearance MM")
    mode = common.mode_arg(args.mode)
    rate = common.rate_arg(args.rate)
    seen: dict[str, str] = {}
    files = {
        "out": _output(args.out, "--out", None, seen),
        "trajectory_json": _output(args.trajectory_json, "--trajectory-json", None, seen),
        "plot_joints": _output(args.plot_joints, "--plot-joints", ".png", seen),
        "plot_margins": _output(args.plot_margins, "--plot-margins", ".png", seen),
        "plot_path": _output(args.plot_path, "--plot-path", ".png", seen),
    }
    return {"target": target, "entry": entry, "entry_segment": segment, "avoid": avoid, "start": start,
            "standoff_mm": standoff, "clearance_mm": clearance, "retract": bool(args.retract), "mode": mode,
            "rate_hz": rate, "outputs": files, "trajectory_outputs": outputs.parse(args, seen)}


def run(args: argparse.Namespace) -> int:
    from needleplan.needle import plan_insertion
    from needleplan.verification import check_samples

    req = parse_request(args)
    robot = common.load_robot(args.robot)
    res = plan_insertion(robot, req["target"], entry=req["entry"], entry_segment=req["entry_segment"],
                         avoid=req["avoid"], start=req["start"], standoff_mm=req["standoff_mm"],
                         clearance_mm=req["clearance_mm"], retract=req["retract"], mode=req["mode"])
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
        "duration_s": float(res.duration_s),
        "phase_durations_s": res.phase_durations_s,
        "max_line_error_mm": max(float(res.max_line_error_mm), float(np.max(lerr))),
        "min_reach_margin_mm": [float(v) for v in res.min_reach_margin_mm],   # per leg, as the library
        "min_type2_index": float(res.min_type2_index),
        "min_clearance_mm": num(res.min_clearance_mm),
        "max_axis_error_mm": max(float(res.max_axis_error_mm), float(np.max(aerr))),
        "max_tip_speed_mm_s": float(res.max_tip_speed_mm_s),
        "approach_tip_guarded": bool(res.approach_tip_guarded),
        "start_tip_side_mm": float(res.start_tip_side_mm),
        "needle_deg": math.degrees(res.direction_rad),
        "standoff_mm": float(res.standoff_mm),
        "start": {"x_mm": res.start.x_mm, "y_mm": res.start.y_mm, "phi_deg": res.start.phi_deg},
        "pre_insertion": {"x_mm": res.pre_pose.x_mm, "y_mm": res.pre_pose.y_mm, "phi_deg": res.pre_pose.phi_deg},
        "final": {"x_mm": res.final_pose.x_mm, "y_mm": res.final_pose.y_mm, "phi_deg": res.final_pose.phi_deg},
        "entry_choice": None if ch.segment_mm is None else {
            "chosen": ch.chosen.to_dict(),
            "runner_up": None if ch.runner_up is None else ch.runner_up.to_dict(),
            "evaluations": ch.evaluations,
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
                         fps=topts.fps, size_px=topts.size_px, keep_outs=res.avoid, skin_mm=seg,
                         line_mm=(res.entry_mm, res.target_mm), fmt=topts.animate_format)

    with OutputSet() as files:
        outputs.write_trajectory_files(files, paths, samples, res.robot, topts, animate)
        for fig, path in figures:
            files.add_bytes(path, png_bytes(fig))


def format_summary(res: Any, report: dict[str, Any], out: dict[str, str | None]) -> str:
    """The readable summary printed without ``--json``."""
    e, t = report["entry_mm"], report["target_mm"]
    d = report["phase_durations_s"]
    lines = [
        f"insertion: entry ({e[0]:.2f}, {e[1]:.2f}) mm -> target ({t[0]:.2f}, {t[1]:.2f}) mm, depth "
        f"{report['depth_mm']:.2f} mm, needle at {report['needle_deg']:.2f} deg, standoff {report['standoff_mm']:g} mm",
        f"working mode {report['mode']}; duration {report['duration_s']:.3f} s ("
        + ", ".join(f"{k} {v:.3f} s" for k, v in d.items()) + ")",
        f"line error <= {report['max_line_error_mm']:.2g} mm, axis through the entry within "
        f"{report['max_axis_error_mm']:.2g} mm; tip speed <= {report['max_tip_speed_mm_s']:.3f} mm/s",
        f"margins: reach >= {min(report['min_reach_margin_mm']):.2f} mm, |type-2 index| >= {report['min_type2_index']:.3f}"
        + (f", keep-out clearance {report['min_clearance_mm']:.2f} mm" if report["min_clearance_mm"] is not None
           else ""),
    ]
    if report["approach_tip_guarded"]:
        lines.append("approach: the needle tip stayed outside the skin line")
    else:
        lines.append(f"approach: NOT guarded: the start pose has the needle tip "
                     f"{-report['start_tip_side_mm']:.2f} mm beyond the skin line; start from outside to keep it out")
    ch = report["entry_choice"]
    if ch is not None:
        c = ch["chosen"]
        lines.append(f"entry chosen at {100 * c['fraction']:.1f}% of the segment: smallest margin {c['margin_mm']:.2f} mm"
                     f" ({ch['evaluations']} evaluations)")
        r = ch["runner_up"]
        if r is not None:
            lines.append(f"runner-up region at {100 * r['fraction']:.1f}% (({r['entry_mm'][0]:.2f}, "
                         f"{r['entry_mm'][1]:.2f}) mm): smallest margin {r['margin_mm']:.2f} mm")
        else:
            lines.append("runner-up region: none (the margin has one maximum on the segment)")
    for key, what in (("out", "trajectory CSV"), ("trajectory_json", "trajectory JSON"),
                      ("plot_joints", "joint plot"), ("plot_margins", "margin plot"), ("plot_path", "path plot"),
                      ("rosbag", "rosbag2"), ("animate", "animation")):
        if out.get(key) is not None:
            lines.append(f"wrote {what}: {out[key]}")
    return "\n".join(lines) + "\n"
