"""Refusing a stretch of skin on which no entry keeps every rule: which rule binds, for
which part or keep-out, by how much (mm)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NoReturn

import numpy as np

from ..collision import Scene
from ..errors import CollisionError, InfeasibleError, InsertionError, MarginError, Violation
from ..robot import Robot
from .diagnosis import blocked_refusal, line_collision, line_refusal, modes_clear, with_modes
from .entry import REACH_SKIP_MM, EntryChoice, entry_objective
from .geometry import insertion_line
from .line_rules import LineFrames, describe_skin, segment_margins

#: Entries of the scan that explains a refusal.
EXPLAIN_POINTS = 1001


def refuse_best_entry(robot: Robot, target: np.ndarray, scene: Scene, choice: EntryChoice, standoff_mm: float,
                      pairs: Sequence[tuple[str, float]], start: np.ndarray) -> NoReturn:
    """Raise the refusal of a stretch of skin on which no line keeps every rule.

    Keep-outs that block every entry are reported first, then a target out of reach along
    every line; else the rule that binds at the best entry: a keep-out, the reach or type-2
    margins, the skin, or a part of the robot (with the modes in which every part stays out).
    """
    skin = choice.skin
    assert skin is not None
    lam = np.linspace(0.0, 1.0, EXPLAIN_POINTS, endpoint=not skin.closed)
    e = skin.points(lam)
    sc = entry_objective(robot, target, e, standoff_mm=standoff_mm, scene=scene, modes=pairs)
    what = f"no entry on {skin.describe()} serves target ({target[0]:g}, {target[1]:g}) mm"
    first = 1 if scene.body is not None else 0
    scored = sc.reach_mm >= -REACH_SKIP_MM                 # the lines whose every term was evaluated
    if scene.keep_outs and scored.any() and np.max(sc.clearance_mm[scored]) < 0:
        fr = LineFrames.of(robot, target, e, standoff_mm)
        parts = []
        for i, c in enumerate(scene.keep_outs):
            d: np.ndarray = segment_margins(scene, fr.holder_pre, np.broadcast_to(target, e.shape), [first + i])[:, 0] \
                - scene.clearance_mm
            blocked = d < 0
            if blocked.any():
                ks = np.flatnonzero(blocked)
                parts.append(f"{c.describe(i)} blocks the entries from {100 * lam[ks[0]]:.0f}% to {100 * lam[ks[-1]]:.0f}% "
                             f"of the skin (short of the {scene.clearance_mm:g} mm clearance by up to {-np.min(d):.2f} mm)")
        kbest = int(np.argmax(np.where(scored, sc.clearance_mm, -np.inf)))
        raise InsertionError(f"{what}: every entry is blocked by a keep-out: " + "; ".join(parts)
                             + f"; the least blocked entry ({e[kbest, 0]:.2f}, {e[kbest, 1]:.2f}) mm still misses the "
                             f"clearance by {-sc.clearance_mm[kbest]:.2f} mm",
                             tuple(Violation("keep_out", p) for p in parts))
    if np.max(sc.reach_mm + robot.planning.reach_margin_mm) < 0:
        kr = int(np.argmax(sc.reach_mm))
        far = line_refusal(robot, insertion_line(robot, e[kr], target, standoff_mm), pairs,
                           f"{what}: the target is unreachable along every insertion line; the best one: ")
        if far is not None:
            raise far
    k = int(np.argmax(sc.total_mm))
    line = insertion_line(robot, e[k], target, standoff_mm)
    prefix = f"{what}; the best entry: "
    terms = {"clearance": sc.clearance_mm[k], "reach": sc.reach_mm[k], "type2": sc.type2_mm[k],
             "skin": sc.skin_mm[k], "parts": sc.parts_mm[k]}
    ref: InfeasibleError | None = None
    for name in sorted(terms, key=lambda n: terms[n]):
        if terms[name] >= 0:
            break
        if name == "clearance":
            ref = blocked_refusal(robot, line, scene, prefix)
        elif name in ("reach", "type2"):
            ref = line_refusal(robot, line, pairs, prefix)
        elif name == "skin":
            one = LineFrames.of(robot, target, e[k:k + 1], standoff_mm)
            from .line_rules import line_terms

            says = describe_skin(robot, line_terms(robot, scene, one, []), 0, line.depth_mm)
            if says:
                ref = CollisionError(prefix + f"entry ({e[k, 0]:.2f}, {e[k, 1]:.2f}) mm: " + "; ".join(says),
                                     tuple(Violation("skin", s) for s in says))
        else:
            mode = sc.best_mode[k] or (pairs[0][0] if pairs else "+++")
            met = line_collision(robot, scene, line, mode, prefix)
            if met is not None:
                ref = with_modes(met, modes_clear(robot, scene, start, target, e[k], standoff_mm))
        if ref is not None:
            raise ref
    raise MarginError(f"{what}: the best smallest margin is {choice.chosen.margin_mm:.2f} mm")
