"""`needleplan ik X,Y,PHI`: both inverse-kinematics solutions of every leg (mm, degrees).

The table follows the coursework report (section 2.3): per leg, solution 1 (branch '+', psi > 0) and
solution 2 (branch '-'), theta and psi in degrees, plus the leg's reach margin in mm.
An unreachable pose exits with code 3 and says which leg, too far or too close, by how
many mm; under ``--json`` the JSON is still printed on stdout.
"""

from __future__ import annotations

import argparse
from typing import Any

from needleplan.commands import common


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ik",
        help="inverse kinematics: both solutions of every leg at a pose",
        description="Inverse kinematics of a pose X,Y,PHI (mm, mm, deg): theta and psi (deg) of "
        "both solutions of every leg and the leg's reach margin (mm). Exit 3 when a leg "
        "cannot reach the pose.",
    )
    p.add_argument("pose", metavar="X,Y,PHI", help="platform pose: x_mm,y_mm,phi_deg (e.g. -30,20,-10)")
    common.add_robot_option(p)
    common.add_json_option(p)
    p.add_argument("--plot", metavar="FILE.png",
                   help="draw the robot with both solutions of every leg to a PNG file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import math

    from needleplan.errors import UnreachableError, Violation
    from needleplan.kinematics import ik, unreachable_legs

    pose = common.pose_arg(args.pose)
    as_given = common.numbers(args.pose, 3, "pose")          # echo the numbers as written
    plot_path = common.output_path("--plot", args.plot, ".png") if args.plot is not None else None
    robot = common.load_robot(args.robot)
    sol = ik(robot, pose)
    report = ik_report(pose, sol, phi_deg=as_given[2])

    bad = unreachable_legs(robot, pose)
    refusal = None
    if bad:
        viol = tuple(
            Violation("reach", f"leg {leg} is {how} by {by:.2f} mm", leg, by, "mm") for leg, how, by in bad
        )
        hint = "; ".join(
            f"P{leg} must come {'closer to' if how == 'too far' else 'farther from'} B{leg}" for leg, how, _ in bad
        )
        note = f" ({hint}{'; no plot written' if plot_path is not None else ''})"
        refusal = UnreachableError(
            f"pose x = {pose.x_mm:g} mm, y = {pose.y_mm:g} mm, phi = {math.degrees(pose.phi_rad):g} deg "
            f"is unreachable: {'; '.join(v.message for v in viol)}{note}",
            viol,
        )
    elif plot_path is not None:
        from needleplan.plots.figures import save_figure
        from needleplan.plots.robot import draw_robot

        save_figure(draw_robot(robot, pose), plot_path)

    if args.json:
        doc = {**common.document("ok" if refusal is None else "refused", "ik"), **report}
        if refusal is not None:
            doc.update(error=type(refusal).__name__, reason=" ".join(str(refusal).split()),
                       violations=[common.violation_dict(v) for v in refusal.violations])
        common.emit_json(args, doc)
    else:
        print(format_table(report))
    if refusal is not None:
        raise refusal
    return 0


def ik_report(pose: Any, sol: Any, phi_deg: float | None = None) -> dict[str, Any]:
    """The JSON document of one pose's IK (mm and degrees; ``solutions`` None when a leg
    cannot reach). ``phi_deg`` overrides ``pose.phi_deg`` (to echo the input exactly)."""
    import numpy as np

    legs = []
    for i in range(3):
        ok = bool(sol.reachable[i])
        solutions = None
        if ok:
            solutions = {
                b: {"theta_deg": float(np.degrees(sol.theta_rad[i, j])),
                    "psi_deg": float(np.degrees(sol.psi_rad[i, j]))}
                for j, b in enumerate("+-")
            }
        legs.append({"leg": i + 1, "reachable": ok, "margin_mm": float(sol.margin_mm[i]),
                     "solutions": solutions})
    return {
        "pose": {"x_mm": pose.x_mm, "y_mm": pose.y_mm,
                 "phi_deg": pose.phi_deg if phi_deg is None else float(phi_deg)},
        "reachable": all(leg["reachable"] for leg in legs),
        "legs": legs,
    }


def format_number(value: float, spec: str) -> str:
    """Format a number; a value that rounds to zero prints without a minus sign."""
    text = format(value, spec)
    return text.replace("-", " ") if float(text) == 0.0 and "-" in text else text


def format_table(report: dict[str, Any]) -> str:
    """Seed-style text table of :func:`ik_report`'s document."""
    p = report["pose"]
    state = "reachable" if report["reachable"] else "UNREACHABLE"
    lines = [
        f"pose: x = {format_number(p['x_mm'], '.2f').strip()} mm, y = {format_number(p['y_mm'], '.2f').strip()} mm, "
        f"phi = {format_number(p['phi_deg'], '.2f').strip()} deg ({state})",
        f"{'leg':>3}  {'margin_mm':>9}  {'solution':<16}  {'theta_deg':>9}  {'psi_deg':>9}",
    ]
    names = {"+": "1 (+, red)", "-": "2 (-, pink)"}
    for leg in report["legs"]:
        head = f"{leg['leg']:>3}  {format_number(leg['margin_mm'], '>9.2f')}  "
        if leg["solutions"] is None:
            lines.append(head + "unreachable")
            continue
        for j, b in enumerate("+-"):
            s = leg["solutions"][b]
            lead = head if j == 0 else " " * len(head)
            lines.append(f"{lead}{names[b]:<16}  {format_number(s['theta_deg'], '>9.2f')}  {format_number(s['psi_deg'], '>9.2f')}")
    return "\n".join(lines)
