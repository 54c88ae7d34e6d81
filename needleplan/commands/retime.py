"""`needleplan retime PLAN.json [scalings]`: time a saved plan's path again, at another speed.

The path is not re-planned: only the time law changes (``--velocity-scaling`` etc. are
relative to the robot's full limits). The result is verified like every plan and written
like ``plan``'s outputs (``--out``, ``--trajectory-json``, ``--json``, plots,
``--save-plan``). Exit 0 re-timed; 2 a malformed, corrupted, newer or foreign plan file or a
bad option (nothing written); 3 refused.
"""

from __future__ import annotations

import argparse

from needleplan.commands import common, outputs


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "retime",
        help="re-time a saved plan (--save-plan) at another speed, without re-planning its path",
        description="Time the path of a plan file again under the robot's limits times the scaling factors "
                    "(each in (0, 1], relative to the full limits; 0.5 / 0.25 / 0.125 is exactly twice as long). "
                    "Exit 0 done, 2 malformed input or plan file (nothing written), 3 refused.",
    )
    p.add_argument("plan", metavar="PLAN.json", help="a plan file written by --save-plan")
    common.add_scaling_options(p)
    p.add_argument("--robot", metavar="FILE", help="robot file the plan must have been made for (refused otherwise)")
    outputs.add_output_options(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from needleplan.motion import retime
    from needleplan.plan_file import load_plan
    from needleplan.timing import Scaling

    kw = common.scaling_args(args)
    scaling = Scaling(kw["velocity_scaling"], kw["acceleration_scaling"], kw["jerk_scaling"])
    rate = common.rate_arg(args.rate)
    paths, topts = outputs.check_outputs(args)
    robot = common.load_robot(args.robot) if args.robot is not None else None
    motion = load_plan(args.plan.strip(), robot)
    result = retime(motion, scaling)
    outputs.emit_motion(args, result, rate, paths, topts,
                        f"re-timed: {motion.duration_s:.3f} s -> {result.duration_s:.3f} s "
                        f"({result.duration_s / motion.duration_s if motion.duration_s else 1.0:.4g} times)")
    return 0
