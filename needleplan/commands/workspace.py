"""`needleplan workspace`: reachable area on a grid, per orientation and in total.

Orientations: ``--phi`` (repeatable, or several values / comma-separated) and ``--range
FROM:TO:STEP`` (both ends included) are merged; neither given means phi = 0. The total
area is the area of the union over the orientations. With ``--mode`` each orientation
also reports the singularity-free area of that working mode. ``--plot`` writes one PNG:
the margin map (one orientation, no mode), the type-2 map (one orientation with a mode),
the overlay of workspaces (several ``--phi``) or the orientation map (``--range``).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from needleplan.commands.common import add_json_option, add_robot_option, numbers, output_path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "workspace",
        help="reachable area on a grid, per orientation and in total (mm, deg)",
        description="Constant-orientation and total orientation workspace of the robot on a "
                    "square grid of platform positions (the coursework report's method, vectorised).",
    )
    p.add_argument("--phi", metavar="DEG", action="extend", nargs="+", default=[],
                   help="platform rotation(s), deg; repeatable, or several values or 'A,B,C' "
                        "(default: 0 unless --range is given); |phi| <= 720")
    p.add_argument("--range", metavar="FROM:TO:STEP", dest="phi_range",
                   help="orientation sweep in deg, both ends included, e.g. -90:90:5 (|phi| <= 720)")
    p.add_argument("--grid", metavar="MIN:MAX:STEP", default="-180:180:1",
                   help="grid of x and y, mm (default -180:180:1, the coursework grid); |MIN|, |MAX| <= 1e6, "
                        "STEP >= 0.001, at most 1001 x 1001 cells, and at most 2e7 cells over all orientations")
    p.add_argument("--mode", metavar="MODE",
                   help="working mode such as '+-+': also the singularity-free area per orientation")
    add_robot_option(p)
    p.add_argument("--plot", metavar="FILE.png", help="write a PNG figure (atomically)")
    add_json_option(p)
    p.set_defaults(run=run)


def _range3(text: str, what: str) -> tuple[float, float, float]:
    a, b, h = numbers(text, 3, what, sep=":")
    return a, b, h


def _orientations_deg(args: argparse.Namespace) -> list[float]:
    from needleplan.errors import InputError
    from needleplan.workspace_analysis import MAX_CELLS, inclusive_range

    out: list[float] = []
    for item in args.phi:
        for part in item.strip().split(","):
            (v,) = numbers(part, 1, "--phi DEG")
            if abs(v) > 720.0:
                raise InputError(f"--phi: {v:g} deg is out of range (|phi| <= 720 deg)")
            out.append(v)
    if args.phi_range is not None:
        a, b, h = _range3(args.phi_range, "--range FROM:TO:STEP (deg)")
        if max(abs(a), abs(b)) > 720.0:
            raise InputError(f"--range: {args.phi_range.strip()!r} is out of range (|phi| <= 720 deg)")
        out.extend(float(v) for v in inclusive_range(a, b, h, what="--range FROM:TO:STEP (deg)",
                                                     max_count=MAX_CELLS))
    if not out:
        out = [0.0]
    return out


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from needleplan.commands.common import document, emit_json, load_robot, mode_arg
    from needleplan.errors import InputError
    from needleplan.workspace_analysis import (
        MAX_CELLS,
        check_grid,
        inclusive_range,
        summary,
        workspace,
    )

    lo, hi, step = _range3(args.grid, "--grid MIN:MAX:STEP (mm)")
    if max(abs(lo), abs(hi)) > 1e6:
        raise InputError(f"--grid: {args.grid.strip()!r} is out of range (|value| <= 1e6 mm)")
    axis = inclusive_range(lo, hi, step, what="--grid MIN:MAX:STEP (mm)", max_count=MAX_CELLS)
    check_grid(step, axis.size, "--grid MIN:MAX:STEP (mm)")
    phis_deg = _orientations_deg(args)
    nphi = np.unique(np.round(phis_deg, 9)).size
    cells = nphi * axis.size * axis.size
    if cells > MAX_CELLS:
        raise InputError(f"{nphi} orientations x {axis.size} x {axis.size} cells = {cells} exceeds "
                         f"{MAX_CELLS}; use a coarser --grid or fewer orientations")
    mode = mode_arg(args.mode, allow_auto=False) if args.mode is not None else None
    plot = output_path("--plot", args.plot, ".png") if args.plot is not None else None
    robot = load_robot(args.robot)

    res = workspace(robot, np.radians(phis_deg), grid=(lo, hi, step), mode=mode)
    if plot is not None:
        _plot(res, plot, several_phi=len(args.phi) > 0 and args.phi_range is None)
    out = summary(res)
    if args.json:
        emit_json(args, {**document("ok", "workspace"), **out})
    else:
        sys.stdout.write(_text(out))
    return 0


def _plot(res: Any, path: str, several_phi: bool) -> None:
    from needleplan.plots.figures import save_figure
    from needleplan.plots.workspace import plot_orientation, plot_orientation_map, plot_orientations

    if res.phi_rad.size == 1:
        field = "type2" if res.mode is not None else "margin"
        fig = plot_orientation(res, float(res.phi_rad[0]), field=field)
    elif several_phi:
        fig = plot_orientations(res)
    else:
        fig = plot_orientation_map(res)
    save_figure(fig, path)


def _text(out: dict[str, Any]) -> str:
    g = out["grid"]
    n = int(round((g["max_mm"] - g["min_mm"]) / g["step_mm"])) + 1
    lines = [f"grid: x and y from {g['min_mm']:g} to {g['max_mm']:g} mm in {g['step_mm']:g} mm steps "
             f"({n} x {n} cells)"]
    mode = out.get("mode")
    head = f"{'phi (deg)':>10}  {'area (mm^2)':>12}  {'cells':>7}"
    if mode is not None:
        head += f"  {'singularity-free (mm^2), ' + mode:>30}"
    lines.append(head)
    for o in out["orientations"]:
        row = f"{_fmt_deg(o['phi_deg']):>10}  {o['area_mm2']:>12,.0f}  {o['cells']:>7}"
        if mode is not None:
            row += f"  {o['singularity_free_area_mm2']:>30,.0f}"
        lines.append(row)
    if len(out["orientations"]) > 1:
        lines.append(f"total (union of {len(out['orientations'])} orientations): "
                     f"{out['total_area_mm2']:,.0f} mm^2 ({out['total_cells']} cells)")
    else:
        lines.append(f"total: {out['total_area_mm2']:,.0f} mm^2")
    if mode is not None:
        sign = "+" if out["type2_sign"] > 0 else "-"
        lines.append(f"singularity-free: mode {mode}, type-2 index sign {sign}, "
                     f"|index| >= {out['type2_min']:g}")
    return "\n".join(lines) + "\n"


def _fmt_deg(v: float) -> str:
    return f"{v:g}" if math.isclose(v, round(v), abs_tol=1e-9) else f"{v:.4g}"
