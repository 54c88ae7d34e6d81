"""Why an insertion line cannot be used: which leg fails at what depth, which circle blocks."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .. import kinematics as kin
from ..errors import (
    InfeasibleError,
    InsertionError,
    MarginError,
    SingularityError,
    UnreachableError,
    Violation,
)
from ..robot import Robot
from .geometry import InsertionLine, KeepOut


# ---------------------------------------------------------------------------------------
# Diagnosis of a line (which leg, at what depth, by how much)
# ---------------------------------------------------------------------------------------
def _leg_ranges(robot: Robot, line: InsertionLine, need_mm: float) -> list[tuple[int, str, float, float, float]]:
    """Depth intervals where a leg's reach margin is below ``need_mm``.

    Returns ``[(leg, "too far" | "too close", depth_from, depth_to, worst_margin_mm)]``
    (exact: |P_i - B_i|**2 is a quadratic in depth).
    """
    z0, z1 = -line.standoff_mm, line.depth_mm
    phi = float(line.pre_pose[2])
    rel = robot.platform_xy - np.asarray(robot.needle.tip_mm)
    rx, ry = kin.platform_point(0.0, 0.0, math.cos(phi), math.sin(phi), rel[:, 0], rel[:, 1])
    out = []
    for i in range(3):
        w = line.entry_mm + np.array([rx[i], ry[i]]) - robot.base_xy[i]     # P_i - B_i at depth 0
        dd = line.direction
        bq, cq = float(w @ dd), float(w @ w)                                 # |w + z d|^2 = z^2 + 2 b z + c
        inner_mm, outer_mm = kin.reach_radii(robot.l1[i], robot.l2[i], need_mm)
        for kind, radius, outer in (("too far", outer_mm, True), ("too close", inner_mm, False)):
            disc = bq * bq - (cq - radius * radius)
            if outer:       # bad where |.| > radius: outside the roots
                parts = [(z0, z1)] if disc <= 0 else [(z0, min(z1, -bq - math.sqrt(disc))),
                                                     (max(z0, -bq + math.sqrt(disc)), z1)]
            else:           # bad where |.| < radius: between the roots
                parts = [] if disc <= 0 else [(max(z0, -bq - math.sqrt(disc)), min(z1, -bq + math.sqrt(disc)))]
            for a, b in parts:
                if b - a <= 1e-9 and not (a == b and disc <= 0):
                    continue
                zz = np.linspace(a, b, 65)
                dist = np.sqrt(np.maximum(zz * zz + 2 * bq * zz + cq, 0.0))
                m = kin.reach_margin(dist, robot.l1[i], robot.l2[i])
                out.append((i + 1, kind, float(a), float(b), float(np.min(m))))
    return out


def _type2_ranges(robot: Robot, line: InsertionLine, mode: str, sign: float) -> tuple[float, float, float, float] | None:
    """Depth range where ``sign * index < type2_min`` in ``mode``: (from, to, worst, at)."""
    z = np.linspace(-line.standoff_mm, line.depth_mm, 801)
    idx = sign * kin.type2_index(robot, line.poses_at_depth(robot, z), mode)
    bad = ~(idx >= robot.planning.type2_min)
    if not bad.any():
        return None
    k = np.flatnonzero(bad)
    w = int(k[np.argmin(np.nan_to_num(idx[k], nan=-np.inf))])
    return float(z[k[0]]), float(z[k[-1]]), float(idx[w]), float(z[w])


def _depth_txt(z: float) -> str:
    return f"{z:.1f} mm" if z >= -1e-9 else f"{z:.1f} mm (before the skin)"


def line_refusal(robot: Robot, line: InsertionLine, modes: Sequence[tuple[str, float]], prefix: str) -> InfeasibleError | None:
    """The refusal for a line that breaks a reach or type-2 margin, or None when it keeps them.

    ``modes``: the candidate (mode, type-2 sign at the start) pairs.
    """
    where = (f"the insertion line from entry ({line.entry_mm[0]:.2f}, {line.entry_mm[1]:.2f}) to target "
             f"({line.target_mm[0]:g}, {line.target_mm[1]:g}) mm (depth {line.depth_mm:.2f} mm, needle at "
             f"{math.degrees(line.direction_rad):.1f} deg)")
    hard = _leg_ranges(robot, line, 0.0)
    if hard:
        parts = [f"leg {leg} is {kind} from depth {_depth_txt(a)} to {_depth_txt(b)} (by up to {-m:.2f} mm)"
                 for leg, kind, a, b, m in hard]
        v = tuple(Violation("reach", p, leg, -m, "mm") for p, (leg, _, _, _, m) in zip(parts, hard, strict=True))
        return UnreachableError(f"{prefix}{where} is out of reach: " + "; ".join(parts), v)
    need = robot.planning.reach_margin_mm
    soft = _leg_ranges(robot, line, need)
    if soft:
        parts = [f"leg {leg} reach margin drops to {m:.2f} mm (below {need:g} mm) from depth {_depth_txt(a)} to "
                 f"{_depth_txt(b)}, {'too far' if kind == 'too far' else 'too close'}" for leg, kind, a, b, m in soft]
        v = tuple(Violation("reach_margin", p, leg, need - m, "mm")
                  for p, (leg, _, _, _, m) in zip(parts, soft, strict=True))
        return MarginError(f"{prefix}{where} leaves the margins: " + "; ".join(parts), v)
    t2 = [(m, s, _type2_ranges(robot, line, m, s)) for m, s in modes]
    if t2 and all(r is not None for _, _, r in t2):
        parts, sides = [], []
        for m, s, r in t2:
            assert r is not None
            a, b, worst, at = r
            i_pre = float(kin.type2_index(robot, line.pre_pose, m))
            if s * i_pre < 0:
                sides.append(m)
                parts.append(f"mode {m}: the start (type-2 index sign {'+' if s > 0 else '-'}) and the pre-insertion "
                             f"pose (index {i_pre:+.3f}) are on opposite sides of a type-2 singularity")
                continue
            parts.append(f"mode {m}: type-2 index {worst * s:+.3f} at depth {_depth_txt(at)} (|index| must stay >= "
                         f"{robot.planning.type2_min:g} with sign {'+' if s > 0 else '-'}; bad from depth "
                         f"{_depth_txt(a)} to {_depth_txt(b)})")
        viol = tuple(Violation("type2_side" if m in sides else "type2", p) for (m, _, _), p in zip(t2, parts, strict=True))
        if len(sides) == len(t2):
            return SingularityError(f"{prefix}no continuous approach exists to the pre-insertion pose "
                                    f"({line.pre_pose[0]:.2f}, {line.pre_pose[1]:.2f}, "
                                    f"{math.degrees(line.pre_pose[2]):.2f} deg) of {where}: " + "; ".join(parts), viol)
        return MarginError(f"{prefix}{where} comes too near a parallel singularity in every candidate mode: "
                           + "; ".join(parts), viol)
    return None


def blocked_refusal(line: InsertionLine, circles: Sequence[KeepOut], clearance_mm: float, prefix: str) -> InsertionError | None:
    """The refusal for a shaft that misses a keep-out circle by less than ``clearance_mm``,
    or None."""
    bad = []
    for i, c in enumerate(circles):
        gap = float(c.gap_mm(line.entry_mm, line.target_mm))
        short = clearance_mm - gap
        if short > 0:
            bad.append((i, c, gap, short))
    if not bad:
        return None
    parts = [f"{c.describe(i)} is {gap:.2f} mm from the shaft, {short:.2f} mm short of the {clearance_mm:g} mm clearance"
             if gap > 0 else f"{c.describe(i)} is crossed by the shaft ({-gap:.2f} mm deep; {short:.2f} mm short of the "
             f"{clearance_mm:g} mm clearance)" for i, c, gap, short in bad]
    return InsertionError(prefix + f"the needle from ({line.entry_mm[0]:.2f}, {line.entry_mm[1]:.2f}) to "
                          f"({line.target_mm[0]:g}, {line.target_mm[1]:g}) mm is blocked: " + "; ".join(parts),
                          tuple(Violation("keep_out", p, None, s, "mm") for p, (_, _, _, s) in zip(parts, bad, strict=True)))
