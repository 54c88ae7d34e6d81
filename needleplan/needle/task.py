"""Planning a needle insertion end to end: approach, insertion, dwell, retraction, verification."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..collision import SceneRules, as_scene
from ..errors import CollisionError, InputError, PlanningFailedError
from ..kinematics import JointState
from ..planning import HalfPlaneGuard, Planner, PlanOptions, PlanResult, get_planner, normalise_ends
from ..planning.start import resolve_start
from ..robot import Robot
from .geometry import (
    DEFAULT_CLEARANCE_MM,
    DEFAULT_STANDOFF_MM,
    HOME_POSE,
    InsertionLine,
    as_point,
    as_standoff,
)
from .result import InsertionResult
from .stages import (
    assemble,
    check_entry,
    check_skin,
    number_in,
    plan_around,
    prepare,
    resolve_mode,
    start_sides,
)

#: Longest dwell accepted, s.
MAX_DWELL_S = 3600.0


def plan_insertion(robot: Robot, target: Any, entry: Any = None, entry_segment: Any = None,
                   avoid: Sequence[Any] = (), start: Any = None, *, body: Any = None,
                   standoff_mm: float = DEFAULT_STANDOFF_MM, clearance_mm: float = DEFAULT_CLEARANCE_MM,
                   retract: bool = False, dwell_s: float = 0.0, mode: str | None = None,
                   verify_rate_hz: float = 250.0, options: PlanOptions | None = None) -> InsertionResult:
    """Plan, time and verify a needle insertion: approach, insertion, dwell and retraction.

    Parameters
    ----------
    robot : Robot
        Its ``needle`` gives the tip, the axis, the shaft length, the holder's clearance and
        the insertion limits; ``collision`` the links' radius; ``assembly`` the working mode.
    target : (x_mm, y_mm)
        The lesion.
    entry : (x_mm, y_mm), optional
        The skin point the needle enters through (on the body's boundary within 0.5 mm).
    entry_segment : ((x1, y1), (x2, y2)), optional
        The accessible skin (along the body's boundary within 0.5 mm); the entry on it that
        maximises the smallest margin of the insertion is chosen (:func:`choose_entry`).
        At most one of ``entry`` and ``entry_segment``; with a body and neither, the entry is
        chosen on the whole boundary; without a body, exactly one.
    avoid : sequence of KeepOut, Polygon, (x_mm, y_mm, radius_mm) or lists of (x_mm, y_mm)
        Keep-outs: nothing enters them and the needle shaft keeps ``clearance_mm`` from them.
    start : Pose, (x_mm, y_mm, phi_rad) or JointState, optional
        Start pose; default :data:`HOME_POSE` (0, 0, 0). A joint state (the encoders'
        angles, turns included) starts the approach at exactly those angles, from the pose
        forward kinematics gives in ``mode`` (None: the robot's; not ``"auto"``), as
        :meth:`Planner.plan` does.
    body : Polygon or sequence of (x_mm, y_mm), optional
        The patient: only the needle shaft may enter it, through the entry point, while
        inserting, dwelling and retracting.
    standoff_mm : float
        Tip distance before E at the pre-insertion pose (>= 0).
    clearance_mm : float
        Clearance of the needle shaft from the keep-outs (>= 0).
    retract : bool
        Add the retraction back to the pre-insertion pose.
    dwell_s : float
        Hold at the target this long before retracting (or at the end), s (>= 0).
    mode : str, optional
        None: the robot's working mode (``robot.assembly``); a mode such as ``"+-+"``; or
        ``"auto"``: among the modes in which every rule holds for every phase, the one whose
        approach has the best objective.
    verify_rate_hz : float
        Rate of the final verification of the whole task and of the line-error check
        (default 250 Hz: the approach has been verified at 1 kHz by the planner already,
        and during insertion and retraction the tip moves at most 0.02 mm per sample).
    options : PlanOptions, optional
        Planner options of the approach.

    Returns
    -------
    InsertionResult

    Raises
    ------
    InputError
        Malformed input (points, keep-outs, body, standoff, clearance, dwell, mode, both
        entries, an entry off the body's boundary).
    UnreachableError, MarginError, SingularityError
        The target cannot be reached along an allowed line (which leg, at what depth), the
        line leaves the margins, or the start and the line are on opposite sides of a
        type-2 singularity.
    CollisionError
        A link, the platform or the holder would meet the body or a keep-out, or the needle
        would enter the body elsewhere than at the entry, before the approach or along the
        line (which part, which obstacle, by how much; the modes in which every part stays
        out).
    InsertionError
        Every entry is blocked by a keep-out; the entry segment has zero length; the target
        is on the entry.
    NoFeasibleModeError, PlanningFailedError
        No working mode serves every phase / the approach could not be planned.
    """
    t_start = time.perf_counter()
    if not isinstance(robot, Robot):
        raise InputError(f"robot must be a needleplan.Robot, got {type(robot).__name__}")
    if entry is not None and entry_segment is not None:
        raise InputError("give at most one of entry (a point) and entry_segment (two points)")
    tgt = as_point(target, "target")
    scene = as_scene(body, avoid, clearance_mm)
    if scene.body is None and entry is None and entry_segment is None:
        raise InputError("give an entry (a point) or an entry_segment (two points), or a body to choose the entry on")
    s_mm = as_standoff(standoff_mm)
    dwell = number_in(dwell_s, "dwell_s", 0.0, MAX_DWELL_S)
    if not (isinstance(verify_rate_hz, int | float) and np.isfinite(verify_rate_hz) and verify_rate_hz > 0):
        raise InputError(f"verify_rate_hz must be a finite number > 0, got {verify_rate_hz!r}")
    if entry is not None:
        check_entry(scene, entry)
    check_skin(scene, entry_segment)
    joint = resolve_start(robot, start, mode) if isinstance(start, JointState) else None
    if joint is not None:
        mode = joint.mode                 # the encoders' assembly fixes the working mode
        q0 = joint.pose
    else:
        q0 = np.array(HOME_POSE) if start is None else normalise_ends(start, start)[0]
    fixed, _ = resolve_mode(robot, mode, q0)
    sides = start_sides(robot, scene, q0, fixed)
    prep = prepare(robot, tgt, entry, entry_segment, scene, q0, s_mm, fixed, sides)
    planner = get_planner(robot, options)
    approach = best_approach(planner, q0, prep.line, prep.modes, fixed, prep.guard(q0), prep.rules(),
                             origin=start if joint is not None else None)
    return assemble(robot, prep, q0, approach, retract=retract, dwell_s=dwell, verify_rate_hz=verify_rate_hz,
                    minimum_time=planner.options.minimum_time, t_start=t_start, scaling=planner.options.scaling,
                    start_theta_rad=None if joint is None else joint.theta_rad)


def best_approach(planner: Planner, q0: np.ndarray, line: InsertionLine, line_ok: list[str], fixed: str | None,
                  guard: HalfPlaneGuard | None, rules: SceneRules | None, *,
                  origin: JointState | None = None) -> PlanResult:
    """The approach with the best objective among the modes that serve the line (raises
    when none can be planned); ``origin``: the joint state ``q0`` was resolved from, which the
    approach then starts at exactly."""
    approach: PlanResult | None = None
    failures: list[str] = []
    # the modes plan() would consider: with the same recovery rule as plan() (a start inside
    # a margin is planned out of it), so that "auto" cannot choose a mode the line refuses
    approach_modes = planner.diagnose(q0, line.pre_pose, recover=not planner.options.strict_start).modes
    if fixed is None and set(approach_modes) <= set(line_ok) and rules is None:
        r = planner.plan(q0 if origin is None else origin, line.pre_pose, "auto", guard=guard)
        if r.mode in line_ok:
            return r
    for m in line_ok:
        try:
            r = plan_around(planner, q0, line.pre_pose, m, guard, rules, origin=origin)
        except (PlanningFailedError, CollisionError) as exc:
            failures.append(f"{m}: {exc}")
            continue
        if approach is None or r.cost < approach.cost:
            approach = r
    if approach is None:
        raise PlanningFailedError("no approach to the pre-insertion pose could be planned: " + "; ".join(failures))
    return approach


__all__ = ["InsertionLine", "InsertionResult", "best_approach", "plan_insertion"]
