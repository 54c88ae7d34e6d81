"""`needleplan verify FILE.csv`: check a trajectory file with the independent verifier.

Exit 0 when the trajectory is valid (a summary on stdout), 3 when it breaks a constraint
(every reason on stderr, one line each), 2 when the file or the options are unreadable.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from needleplan.commands.common import (
    add_json_option,
    add_robot_option,
    document,
    emit_json,
    load_robot,
    mode_arg,
    percents,
)

if TYPE_CHECKING:
    from needleplan.robot import Robot
    from needleplan.verification import VerificationReport


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "verify",
        help="check a trajectory CSV against the robot's limits, margins and working mode",
        description=(
            "Check a trajectory CSV (t_s, x_mm, y_mm, phi_deg, theta1_deg..theta3_deg, optional "
            "dtheta*_deg_s and ddtheta*_deg_s2) with the independent verifier: loop closure, "
            "working mode, reach margins, type-2 index, joint limits, rest at both ends. "
            "Exit 0 valid, 3 invalid (every reason on stderr), 2 unreadable input."
        ),
    )
    p.add_argument("file", metavar="FILE.csv",
                   help="trajectory CSV (mm, degrees, seconds): a regular file of at most 64 MiB, 64 columns "
                        "and 4000000 values")
    add_robot_option(p)
    p.add_argument("--mode", metavar="MODE", default="auto",
                   help="expected working mode, e.g. '+-+' (default auto: the mode of the first sample)")
    p.add_argument("--moving-start", action="store_true",
                   help="the trajectory starts in motion (a stop): require rest at its end only")
    p.add_argument("--recovering-start", action="store_true",
                   help="the trajectory starts inside a margin: check the recovery rule (never more than 0.01 mm "
                   "or 1e-4 below the start's value, the required value once cleared) instead of the margins")
    add_json_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from needleplan.io import read_trajectory_csv
    from needleplan.verification import verify

    mode = mode_arg(args.mode)
    robot = load_robot(args.robot)
    samples = read_trajectory_csv(args.file.strip())
    report = verify(robot, samples, mode=mode, require_rest="end" if args.moving_start else True,
                    recover_start=args.recovering_start)
    if args.json:
        d = report.to_dict()
        d.pop("status")
        doc = {**document("ok" if report.ok else "refused", "verify"), "valid": report.ok, **d}
        if not report.ok:
            doc["reason"] = "; ".join(report.reasons)
        emit_json(args, doc)
    if report.ok:
        if not args.json:
            _summary(report, robot)
        return 0
    for reason in report.reasons:
        sys.stderr.write(f"needleplan verify: invalid: {reason}\n")
    return 3


def _summary(report: VerificationReport, robot: Robot) -> None:
    margins = ", ".join(f"{v:.2f}" for v in report.min_reach_margin_mm)
    lines = [
        f"valid: {report.samples} samples, {report.duration_s:.3f} s, mode {report.mode}",
        f"  smallest reach margin per leg: {margins} mm (required {robot.planning.reach_margin_mm:g} mm)",
        f"  smallest |type-2 index|: {report.min_abs_type2_index:.4f} (required {robot.planning.type2_min:g})",
        f"  largest loop-closure error: {report.max_closure_error_mm:.2g} mm",
        f"  peak % of limit (joints 1/2/3): velocity {percents(report.peak_velocity_ratio)}, acceleration "
        f"{percents(report.peak_acceleration_ratio)}, jerk {percents(report.peak_jerk_ratio)}",
    ]
    sys.stdout.write("\n".join(lines) + "\n")
