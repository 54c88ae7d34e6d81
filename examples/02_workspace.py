"""02: the workspace of the coursework robot, per orientation and in total, and where a working
mode can move freely.

    python examples/02_workspace.py [OUTPUT_FOLDER]

Prints the areas (mm^2) and writes four PNG figures into OUTPUT_FOLDER (default: the
current folder): workspace_phi0.png, workspaces_0_10.png, orientation_map.png and
type2_ppp_phi30.png.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

import needleplan as npl
from needleplan.plots import save_figure
from needleplan.plots.workspace import (
    plot_orientation,
    plot_orientation_map,
    plot_orientations,
    plot_type2,
)
from needleplan.workspace_analysis import orientation_workspace


def main(out: Path) -> None:
    robot = npl.Robot.default()

    # 1. One orientation on the coursework grid (-180..180 mm, 1 mm): the coursework report's figure 3.1.
    ws0 = npl.workspace(robot, phi_rad=0.0)
    print(f"phi = 0 deg: {ws0.area_mm2[0]:,.0f} mm^2 reachable "
          f"({np.count_nonzero(ws0.reachable[0])} cells of {ws0.step_mm:g} mm)")
    print(f"  largest reach margin {np.max(ws0.margin_mm):.1f} mm")

    # 2. Two orientations overlaid: the coursework report's figure 3.2.
    ws = npl.workspace(robot, phi_rad=np.radians([0.0, 10.0]))
    for phi, area in zip(ws.phi_rad, ws.area_mm2, strict=True):
        print(f"phi = {math.degrees(phi):4.0f} deg: {area:,.0f} mm^2")
    print(f"union of both: {ws.total_area_mm2:,.0f} mm^2")

    # 3. Total orientation workspace, -90..90 deg in 5 deg steps: the coursework report's figure 3.11.
    tot = orientation_workspace(robot)
    print(f"total orientation workspace ({tot.phi_rad.size} orientations): "
          f"{tot.total_area_mm2:,.0f} mm^2")
    j = i = int(np.argmin(np.abs(tot.x_mm)))
    print(f"  at the centre the platform turns {math.degrees(tot.phi_min_rad[j, i]):.0f} .. "
          f"{math.degrees(tot.phi_max_rad[j, i]):.0f} deg")

    # 4. A working mode: type-2 index, singularity loci and the singularity-free region.
    wm = npl.workspace(robot, phi_rad=math.radians(30.0), mode="+++")
    free = wm.singularity_free_area_mm2
    if free is None:                                            # given whenever a mode is
        raise RuntimeError("a workspace with a mode has a singularity-free area")
    print(f"mode +++ at phi = 30 deg: {free[0]:,.0f} mm^2 singularity-free "
          f"(index sign {wm.type2_sign:+d}, |index| >= {wm.type2_min:g}) of {wm.area_mm2[0]:,.0f} mm^2")

    out.mkdir(parents=True, exist_ok=True)
    save_figure(plot_orientation(ws0, 0.0, mode="+++"), str(out / "workspace_phi0.png"))
    save_figure(plot_orientations(ws), str(out / "workspaces_0_10.png"))
    save_figure(plot_orientation_map(tot), str(out / "orientation_map.png"))
    save_figure(plot_type2(wm, math.radians(30.0)), str(out / "type2_ppp_phi30.png"))
    print(f"figures written to {out.resolve()}")


if __name__ == "__main__":
    # output folder: first argument, else $NEEDLEPLAN_OUT, else a new temporary folder
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(os.environ.get("NEEDLEPLAN_OUT") or tempfile.mkdtemp()))
