"""`needleplan stop PLAN.json --at T`: the fastest jerk-limited stop of a saved plan at time T.

The platform stays on the plan's path; from the plan's state at T (position, velocity and
acceleration continuous) it brakes to rest under the plan's (scaled) limits. The stop's
time starts at T (``start_offset_s`` in ``--json``). Verified like every plan; outputs as
``plan``'s. Exit 0 done; 2 a malformed, corrupted, newer or foreign plan file, or ``--at``
outside the plan (nothing written); 3 refused.
"""

from __future__ import annotations

import argparse

from needleplan.commands import common, outputs


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "stop",
        help="the fastest jerk-limited stop along a saved plan's path from its state at a time",
        description="Stop a plan file's motion at --at T s: brake along the same path from its state at T to rest "
                    "(position, velocity and acceleration continuous), within its limits. "
                    "Exit 0 done, 2 malformed input or plan file (nothing written), 3 refused.",
    )
    p.add_argument("plan", metavar="PLAN.json", help="a plan file written by --save-plan")
    p.add_argument("--at", metavar="T", required=True, help="the stop time, s, within the plan (0 to its duration)")
    p.add_argument("--robot", metavar="FILE", help="robot file the plan must have been made for (refused otherwise)")
    outputs.add_output_options(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import math

    from needleplan.errors import InputError
    from needleplan.motion import stop
    from needleplan.plan_file import load_plan

    text = args.at.strip()
    try:
        at = float(text)
    except ValueError:
        raise InputError(f"--at: {text!r} is not a number (s)") from None
    if not math.isfinite(at):
        raise InputError(f"--at: must be a finite number of seconds, got {text!r}")
    rate = common.rate_arg(args.rate)
    paths, topts = outputs.check_outputs(args)
    robot = common.load_robot(args.robot) if args.robot is not None else None
    motion = load_plan(args.plan.strip(), robot)
    if not 0.0 <= at <= motion.duration_s:
        raise InputError(f"--at: {at:g} s is outside the plan (0 to {motion.duration_s:.6g} s)")
    result = stop(motion, at)
    outputs.emit_motion(args, result, rate, paths, topts,
                        f"stopped: at t = {at:g} s of {motion.duration_s:.3f} s, at rest "
                        f"{result.duration_s:.3f} s later")
    return 0
