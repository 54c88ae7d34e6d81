"""Why an insertion cannot be done: which leg fails at what depth, which keep-out blocks, which
part of the robot meets the body or a keep-out, and in which working modes none does."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .. import kinematics as kin
from ..collision import Scene, describe_margin, pose_margins
from ..collision.parts import SHAFT
from ..errors import (
    CollisionError,
    InfeasibleError,
    InsertionError,
    MarginError,
    SingularityError,
    UnreachableError,
    Violation,
)
from ..kinematics import MODES
from ..planning.diagnosis import fmt_pose, mode_violations, pose_violations
from ..robot import Robot
from .geometry import InsertionLine, insertion_line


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


def blocked_refusal(robot: Robot, line: InsertionLine, scene: Scene, prefix: str) -> InsertionError | None:
    """The refusal for a needle shaft (swept from the pre-insertion holder to the target) that
    misses a keep-out by less than the scene's clearance, or None."""
    from .line_rules import segment_margins

    clearance_mm = scene.clearance_mm
    first = 1 if scene.body is not None else 0
    holder = line.entry_mm - (line.standoff_mm + robot.needle.shaft_length_mm) * line.direction
    bad = []
    for i, c in enumerate(scene.keep_outs):
        gap = float(segment_margins(scene, holder[None], line.target_mm[None], [first + i])[0, 0])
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


# ---------------------------------------------------------------------------------------
# Collisions: which part meets which obstacle, where, in which modes every part stays out
# ---------------------------------------------------------------------------------------
def _hits(robot: Robot, scene: Scene, m: np.ndarray, phase: str) -> list[tuple[int, int, float, str, int]]:
    """The broken rules of margins (9, O): ``(part, obstacle, amount, sentence, leg)``, worst
    first; a leg whose two links enter an obstacle by the same amount is named by its elbow."""
    from ..collision.parts import DISTAL, PROXIMAL

    out = []
    for i, o in zip(*np.nonzero(m < -1e-9), strict=True):
        i, o = int(i), int(o)
        if i in DISTAL and abs(m[i, o] - m[i - 3, o]) < 1e-6:
            continue                                        # said with its proximal link: the elbow
        what = describe_margin(robot, scene, i, o, float(m[i, o]), phase)
        leg = i % 3 + 1 if i < 6 else 0
        if i in PROXIMAL and abs(m[i, o] - m[i + 3, o]) < 1e-6:
            what = (f"leg {leg} elbow (its links of radius {robot.collision.link_radius_mm:g} mm) enters "
                    f"{scene.obstacle_name(o)} by {-float(m[i, o]):.2f} mm")
        out.append((i, o, -float(m[i, o]), what, leg))
    return sorted(out, key=lambda h: -h[2])


def start_collisions(robot: Robot, scene: Scene, start: np.ndarray, mode: str) -> list[Violation]:
    """The approach rules the start pose breaks in ``mode`` (a part in the body or a
    keep-out, the needle in the body)."""
    if scene.empty:
        return []
    m = pose_margins(robot, scene, np.asarray(start, dtype=float)[None], mode, "approach")[0]
    return [Violation("collision", f"at the start pose {fmt_pose(start)} {what} in working mode {mode}",
                      leg or None, amount, "mm") for _, _, amount, what, leg in _hits(robot, scene, m, "approach")]


def line_collision(robot: Robot, scene: Scene, line: InsertionLine, mode: str, prefix: str = "",
                   samples: int = 401) -> CollisionError | None:
    """The refusal for a line along which a link, the platform or the holder meets the body or
    a keep-out in ``mode`` (the worst depth of each part and obstacle), or None."""
    if scene.empty:
        return None
    z = np.linspace(-line.standoff_mm, line.depth_mm, samples)
    m = pose_margins(robot, scene, line.poses_at_depth(robot, z), mode, "line")
    m[:, SHAFT] = np.inf                  # the shaft's rules are the skin and keep-out checks
    if not np.any(m < 0):
        return None
    worst = np.argmin(m, axis=0)                                           # (9, O) depth index
    low = np.min(m, axis=0)
    viol = []
    for i, o, amount, what, leg in _hits(robot, scene, low, "line"):
        said = f"{what} at depth {_depth_txt(float(z[worst[i, o]]))}"
        viol.append(Violation("collision", said, leg or None, amount, "mm"))
    return CollisionError(f"{prefix}on the insertion line in working mode {mode}: "
                          + "; ".join(v.message for v in viol), tuple(viol))


def modes_clear(robot: Robot, scene: Scene, start: np.ndarray, target: np.ndarray | None = None,
                entry: np.ndarray | None = None, standoff_mm: float = 0.0) -> list[str]:
    """The working modes in which the start pose is feasible and every part stays out of the
    body and the keep-outs at the start (and along the line from ``entry`` to ``target``)."""
    from .entry import entry_objective

    out: list[str] = []
    if pose_violations(robot, start, "start"):
        return out
    idx = kin.type2_indices(robot, start, list(MODES))
    for k, mode in enumerate(MODES):
        if mode_violations(robot, start, "start", mode, float(idx[k])) or start_collisions(robot, scene, start, mode):
            continue
        if target is not None and entry is not None:
            sc = entry_objective(robot, target, np.asarray(entry, dtype=float)[None], standoff_mm=standoff_mm,
                                 scene=scene, modes=[(mode, float(np.sign(idx[k])))])
            if not min(sc.parts_mm[0], sc.type2_mm[0], sc.reach_mm[0]) >= 0:
                continue
            line = insertion_line(robot, entry, target, standoff_mm)
            if line_collision(robot, scene, line, mode, samples=101) is not None:
                continue
        out.append(mode)
    return out


def with_modes(exc: InfeasibleError, modes: Sequence[str]) -> InfeasibleError:
    """The same refusal, its message ending with the modes in which every part stays out."""
    tail = (f"; working modes in which every part stays out: {', '.join(modes)}" if modes
            else "; no working mode keeps every part out")
    return type(exc)(str(exc) + tail, exc.violations)
