"""`needleplan fk T1,T2,T3`: every assembly mode of the platform for given joint angles.

Each assembly is listed with its pose (x_mm, y_mm, phi_deg), its working mode and its
type-2 index. Joint angles that admit no assembly exit with code 3 (under ``--json`` the
JSON, with an empty ``poses`` list, is still printed on stdout).
"""

from __future__ import annotations

import argparse
from typing import Any

from needleplan.commands import common


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fk",
        help="forward kinematics: every assembly mode for joint angles",
        description="Forward kinematics of active joint angles T1,T2,T3 (deg): every assembly "
        "mode with its pose (mm, mm, deg), working mode and type-2 index. Exit 3 when the "
        "angles admit no assembly.",
    )
    p.add_argument("theta", metavar="T1,T2,T3", help="active joint angles, deg (e.g. -90,10,-45)")
    common.add_robot_option(p)
    common.add_json_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import math

    from needleplan.errors import AssemblyError, InputError
    from needleplan.kinematics import fk

    what = "joint angles T1,T2,T3 (deg)"
    theta_deg = common.numbers(args.theta, 3, what)
    if max(abs(t) for t in theta_deg) > 1e6:
        raise InputError(f"{what}: {args.theta.strip()!r} is out of range (|value| <= 1e6)")
    robot = common.load_robot(args.robot)
    assemblies = fk(robot, [math.radians(t) for t in theta_deg])
    report = fk_report(theta_deg, assemblies)
    refusal = None
    if not assemblies:
        from needleplan.kinematics import elbow_points

        t = ", ".join(f"{v:g}" for v in theta_deg)
        m = elbow_points(robot, [math.radians(v) for v in theta_deg])
        elbows = ", ".join(f"({x:.1f}, {y:.1f})" for x, y in m)
        l2 = ", ".join(f"{v:g}" for v in robot.distal_mm)
        refusal = AssemblyError(
            f"joint angles ({t}) deg admit no assembly: no platform placement puts every "
            f"platform joint at its distal length ({l2} mm) from its elbow (elbows at {elbows} mm)"
        )
    if args.json:
        doc = {**common.document("ok" if refusal is None else "refused", "fk"), **report}
        if refusal is not None:
            doc.update(error=type(refusal).__name__, reason=" ".join(str(refusal).split()), violations=[])
        common.emit_json(args, doc)
    else:
        print(format_table(report))
    if refusal is not None:
        raise refusal
    return 0


def fk_report(theta_deg: Any, assemblies: Any) -> dict[str, Any]:
    """The JSON document of one FK request (mm and degrees)."""
    return {
        "theta_deg": [float(t) for t in theta_deg],
        "poses": [
            {"x_mm": a.pose.x_mm, "y_mm": a.pose.y_mm, "phi_deg": a.pose.phi_deg,
             "mode": a.mode, "type2_index": a.type2_index}
            for a in assemblies
        ],
    }


def format_table(report: dict[str, Any]) -> str:
    """Text table of :func:`fk_report`'s document."""
    from needleplan.commands.ik import format_number

    t = ", ".join(format_number(v, ".2f") for v in report["theta_deg"])
    n = len(report["poses"])
    lines = [f"theta = ({t}) deg: {n} assembly mode{'' if n == 1 else 's'}"]
    if n:
        lines.append(f"{'#':>2}  {'x_mm':>9}  {'y_mm':>9}  {'phi_deg':>9}  {'mode':<4}  {'type2_index':>11}")
        for k, p in enumerate(report["poses"], 1):
            lines.append(f"{k:>2}  {format_number(p['x_mm'], '>9.2f')}  {format_number(p['y_mm'], '>9.2f')}  "
                         f"{format_number(p['phi_deg'], '>9.2f')}  {p['mode']:<4}  {format_number(p['type2_index'], '>11.4f')}")
    return "\n".join(lines)
