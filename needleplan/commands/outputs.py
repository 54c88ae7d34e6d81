"""Output files shared by the commands that produce a motion (plan, retime, stop): the
options, their validation before anything is computed, the figures, the writes."""

from __future__ import annotations

import argparse
import math
import os
from typing import TYPE_CHECKING, Any

from needleplan.commands import common

if TYPE_CHECKING:
    from needleplan.samples import Samples


#: option -> (attribute, required extension)
_OUTPUTS = (
    ("--out", "out", ".csv"),
    ("--trajectory-json", "trajectory_json", ".json"),
    ("--plot-joints", "plot_joints", ".png"),
    ("--plot-margins", "plot_margins", ".png"),
    ("--plot-path", "plot_path", ".png"),
    ("--save-plan", "save_plan", ".json"),
)




def add_output_options(p: argparse.ArgumentParser) -> None:
    """``--rate``, ``--out``, ``--trajectory-json``, ``--json``, the plots and ``--save-plan``."""
    p.add_argument("--rate", metavar="HZ", default="100",
                   help=f"sampling rate of --out and --trajectory-json, Hz (default 100, at most {common.MAX_RATE_HZ:g}); "
                        f"lowered for a long motion to keep at most {common.MAX_ROWS} rows")
    p.add_argument("--out", metavar="FILE.csv", help="write the trajectory CSV (mm, deg, s) sampled at --rate")
    p.add_argument("--trajectory-json", metavar="FILE.json",
                   help="write a JointTrajectory-like JSON (rad, s) sampled at --rate")
    common.add_json_option(p)
    p.add_argument("--plot-joints", metavar="FILE.png",
                   help="figure: joint angle, velocity, acceleration and jerk over time with the limits")
    p.add_argument("--plot-margins", metavar="FILE.png",
                   help="figure: reach margins, type-2 index and joint-limit usage over time")
    p.add_argument("--plot-path", metavar="FILE.png",
                   help="figure: the platform path over the workspace, the robot at start and goal")
    p.add_argument("--save-plan", metavar="FILE.json",
                   help="write the plan file (versioned JSON: robot, mode, path, time law, scaling, start joint "
                   "angles) that retime and stop read")


def output_paths(args: argparse.Namespace) -> dict[str, str]:
    """Validated output paths by attribute name, before anything is planned.

    Each must end in its extension, its folder must exist and be writable, it must not be a
    folder itself, and no two outputs may share a file.
    """
    from needleplan.errors import InputError

    out: dict[str, str] = {}
    seen: dict[str, str] = {}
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


def violation_json(v: Any) -> dict[str, Any]:
    amount = float(v.amount)
    return {"constraint": v.constraint, "leg": v.leg, "amount": amount if math.isfinite(amount) else None,
            "unit": v.unit, "message": v.message}


def render_figures(result: Any, paths: dict[str, str]) -> dict[str, Any]:
    """The figures asked for, drawn (a PlanResult or a Motion)."""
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


def write_outputs(paths: dict[str, str], samples: Samples, figures: dict[str, Any], motion: Any = None) -> None:
    """Render the figures to PNG bytes, then write every file (each atomically): a failure
    while drawing leaves every output untouched. ``motion``: what ``--save-plan`` saves."""
    from needleplan.io import write_csv, write_trajectory_json
    from needleplan.plots.figures import png_bytes, write_png

    pngs = {attr: png_bytes(fig) for attr, fig in figures.items()}
    if "save_plan" in paths:
        from needleplan.plan_file import save_plan

        save_plan(motion, paths["save_plan"])
    if "out" in paths:
        write_csv(paths["out"], samples)
    if "trajectory_json" in paths:
        write_trajectory_json(paths["trajectory_json"], samples)
    for attr, data in pngs.items():
        write_png(data, paths[attr])




def motion_report(motion: Any, samples: Samples, rate_hz: float, files: dict[str, str]) -> dict[str, Any]:
    """The ``--json`` document of a re-timed or stopped motion (mm, degrees, seconds)."""
    import numpy as np

    v = motion.verification
    start, goal = motion.start.as_array(), motion.goal.as_array()
    return {
        "status": "ok",
        "kind": motion.kind,
        "mode": motion.mode,
        "robot_mode": motion.robot_mode,
        "mode_differs": motion.mode != motion.robot_mode,
        "duration_s": float(motion.duration_s),
        "start_offset_s": float(motion.start_offset_s),
        "scaling": {"velocity": motion.scaling.velocity, "acceleration": motion.scaling.acceleration,
                    "jerk": motion.scaling.jerk},
        "min_reach_margin_per_leg_mm": [float(m) for m in v.min_reach_margin_mm],
        "min_type2_index": float(v.min_abs_type2_index),
        "samples": len(samples),
        "rate_hz": rate_hz,
        "start": {"x_mm": float(start[0]), "y_mm": float(start[1]), "phi_deg": math.degrees(float(start[2]))},
        "end": {"x_mm": float(goal[0]), "y_mm": float(goal[1]), "phi_deg": math.degrees(float(goal[2]))},
        "start_theta_deg": [float(x) for x in np.degrees(samples.theta_rad[0])],
        "end_theta_deg": [float(x) for x in np.degrees(samples.theta_rad[-1])],
        "peak_velocity_ratio": [float(x) for x in v.peak_velocity_ratio],
        "peak_acceleration_ratio": [float(x) for x in v.peak_acceleration_ratio],
        "peak_jerk_ratio": [float(x) for x in v.peak_jerk_ratio],
        "files": dict(files),
    }


def motion_summary(motion: Any, samples: Samples, files: dict[str, str], headline: str) -> str:
    """The readable summary of a re-timed or stopped motion."""
    import numpy as np

    v = motion.verification
    sc = motion.scaling

    def deg3(a: Any) -> str:
        return ", ".join(f"{float(x):.2f}" for x in np.degrees(a))

    lines = [
        headline,
        f"  mode {motion.mode}, duration {motion.duration_s:.3f} s",
        f"  speed scaling: velocity {sc.velocity:g}, acceleration {sc.acceleration:g}, jerk {sc.jerk:g}",
        f"  smallest reach margin per leg: {', '.join(f'{m:.2f}' for m in v.min_reach_margin_mm)} mm; "
        f"smallest |type-2 index|: {v.min_abs_type2_index:.4f}",
        f"  peak % of the (scaled) limits (joints 1/2/3): velocity {common.percents(v.peak_velocity_ratio)}, "
        f"acceleration {common.percents(v.peak_acceleration_ratio)}, jerk {common.percents(v.peak_jerk_ratio)}",
        f"  start joint angles: theta = ({deg3(samples.theta_rad[0])}) deg",
        f"  end joint angles:   theta = ({deg3(samples.theta_rad[-1])}) deg",
    ]
    for attr, path in files.items():
        lines.append(f"  wrote {path} ({attr.replace('_', ' ')})")
    return "\n".join(lines)
