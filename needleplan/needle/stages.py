"""The stages of an insertion plan, shared by single insertions and sessions: the working
modes the start and the line allow, the line's refusals, the line prepared for an approach,
and the insertion, dwell and retraction assembled and verified around an approach."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..collision import PART_NAMES, Scene, SceneRules, certify_path, contact, pose_margins
from ..collision.detours import detour_guesses
from ..collision.parts import SHAFT
from ..errors import (
    CollisionError,
    InputError,
    MarginError,
    NoFeasibleModeError,
    PlanningFailedError,
    SingularityError,
    VerificationError,
    Violation,
)
from ..kinematics import MODES, JointState, Pose
from ..path import Path
from ..planning import HalfPlaneGuard, ModeSide, Planner, PlanResult, check_path, normalise_ends
from ..planning.diagnosis import (
    END_SLACK_MM,
    mode_violations,
    opposite_sides_message,
    pose_refusal,
    pose_violations,
)
from ..robot import Robot
from ..timing import ExtraCoordinate, Limits, ReversedTrajectory, Scaling, time_parameterize
from ..verification import check_samples
from ..verification.scene_checks import check_scene
from .diagnosis import (
    blocked_refusal,
    line_collision,
    line_refusal,
    modes_clear,
    start_collisions,
    with_modes,
)
from .entry import EntryChoice, candidate_at, choose_entry, entry_objective
from .geometry import (
    LINE_TOLERANCE_MM,
    InsertionLine,
    as_point,
    insertion_line,
    line_errors,
    skin_half_plane,
)
from .line_rules import LineFrames, describe_skin, line_terms
from .refusals import refuse_best_entry
from .result import Closest, Dwell, InsertionResult, concatenate_phases
from .skin import Skin, as_segment, snap_entry

#: Rule margins above this are not computed exactly in the task's summary, mm; the summary's
#: samples are this far apart in platform travel (rotation scaled by this radius), mm.
SUMMARY_CAP_MM = 50.0
SUMMARY_STEP_MM = 0.5
SUMMARY_RHO_MM = 200.0


# ---------------------------------------------------------------------------------------
# Phases on the line
# ---------------------------------------------------------------------------------------
def _tip_extra(robot: Robot, line: InsertionLine) -> ExtraCoordinate:
    """The tip's travel along the line as a coordinate with the needle's limits."""
    travel = line.depth_mm + line.standoff_mm          # per unit u (the path has one span)
    n = robot.needle

    def derivatives(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.full(np.shape(u), travel), np.zeros(np.shape(u)), np.zeros(np.shape(u))

    return ExtraCoordinate("tip", derivatives, Limits(np.array([n.insertion_speed_mm_s]),
                                                      np.array([n.insertion_acceleration_mm_s2]),
                                                      np.array([n.insertion_jerk_mm_s3])))


def _tip_over(peak: tuple[float, float, float], robot: Robot) -> list[tuple[str, float, float]]:
    """The tip's (quantity, peak, limit) over the needle's limits, from :func:`_tip_motion`."""
    nd = robot.needle
    limits = (nd.insertion_speed_mm_s, nd.insertion_acceleration_mm_s2, nd.insertion_jerk_mm_s3)
    return [(what, p, lim) for what, p, lim in zip(("speed", "acceleration", "jerk"), peak, limits, strict=True)
            if p > lim * (1 + 1e-9)]


def _tip_motion(traj: Any, travel: float, rate_hz: float) -> tuple[float, float, float]:
    """Peak tip speed, acceleration and jerk along the line (exact chain rule), mm/s^k."""
    t = np.linspace(0.0, traj.duration_s, max(int(traj.duration_s * rate_hz), 2) + 1)
    _, ud, udd, uddd = traj.parameter(t)
    return (float(np.max(np.abs(ud))) * travel, float(np.max(np.abs(udd))) * travel,
            float(np.max(np.abs(uddd))) * travel)


# ---------------------------------------------------------------------------------------
# Working modes
# ---------------------------------------------------------------------------------------
def start_modes(robot: Robot, start: np.ndarray, mode: str | None) -> list[ModeSide]:
    """The working modes (``mode``, or every mode) feasible at the start, with the start's
    type-2 side in each; raises when the start is bad."""
    v = pose_violations(robot, start, "start")
    if v:
        raise pose_refusal(v)
    cands = [mode] if mode is not None else list(MODES)
    idx = kin.type2_indices(robot, start, cands)
    out: list[ModeSide] = []
    why: list[Violation] = []
    for k, m in enumerate(cands):
        vm = mode_violations(robot, start, "start", m, float(idx[k]))
        if vm:
            why.append(vm[0])
            continue
        out.append(ModeSide(m, float(np.sign(idx[k])), float(idx[k])))
    if not out:
        if mode is not None:
            raise MarginError("; ".join(x.message for x in why), tuple(why))
        raise NoFeasibleModeError("no working mode is feasible at the start: " + "; ".join(x.message for x in why),
                                  tuple(why))
    return out


def resolve_mode(robot: Robot, mode: str | None, q0: np.ndarray) -> tuple[str | None, bool]:
    """(mode or None for auto, whether it is the robot's own); the robot's own mode must find
    the start on the robot's side of the type-2 singularity."""
    if mode == "auto":
        return None, False
    own = mode is None
    m = robot.assembly.working_mode if own else mode
    assert m is not None
    kin.parse_mode(m)
    if own:
        idx = float(kin.type2_index(robot, q0, m))
        if np.isfinite(idx) and idx * robot.assembly.type2_sign < 0:
            raise SingularityError(
                f"the start pose {Pose(*q0)} has type-2 index {idx:+.4f} in the robot's working mode {m}, but the robot "
                f"is assembled on the {'+' if robot.assembly.type2_sign > 0 else '-'} side (robot file [assembly] "
                "type2_sign): the robot cannot be in that pose; give the mode (--mode) or a start on its side",
                (Violation("type2_side", "start on the other side of the robot's assembly"),))
    return m, own


def line_modes(robot: Robot, scene: Scene, line: InsertionLine, sides: list[ModeSide]) \
        -> tuple[list[str], dict[str, Violation]]:
    """The start's modes that also serve the insertion line (both its ends feasible, the
    pre-insertion pose on the start's type-2 side, the whole line checked densely, every part
    clear of the body and the keep-outs at every point), and the first reason for each that
    does not."""
    ends = ((line.pre_pose, "pre-insertion pose"), (line.final_pose, "final pose"))
    common = [v for q, what in ends for v in pose_violations(robot, q, what)]
    idx = kin.type2_indices(robot, np.stack([line.pre_pose, line.final_pose]), [c.mode for c in sides])
    path = line.path()
    ok: list[str] = []
    why: dict[str, Violation] = {}
    for k, side in enumerate(sides):
        i_pre, i_fin = float(idx[0, k]), float(idx[1, k])
        v = common or (mode_violations(robot, line.pre_pose, ends[0][1], side.mode, i_pre)
                       + mode_violations(robot, line.final_pose, ends[1][1], side.mode, i_fin))
        if v:
            why[side.mode] = v[0]
            continue
        if side.index * i_pre < 0:
            why[side.mode] = Violation("type2_side", opposite_sides_message(
                side.mode, side.index, i_pre, "the start", "the pre-insertion pose"))
            continue
        chk = check_path(robot, path, side.mode, side.sign)
        if not chk.ok:
            why[side.mode] = Violation("mode", "insertion line: " + chk.violations[0].message)
            continue
        hit = certify_path(robot, scene, path, side.mode, "line") if not scene.empty else None
        if hit is not None and not hit.ok:
            ref = line_collision(robot, scene, line, side.mode)
            msg = str(ref) if ref is not None else hit.violations[0].message
            why[side.mode] = Violation("collision", msg, None, hit.violations[0].amount, "mm")
            continue
        ok.append(side.mode)
    return ok, why


def number_in(value: Any, what: str, lo: float, hi: float) -> float:
    """A finite number in [lo, hi] (InputError naming ``what``)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating) or \
            not math.isfinite(float(value)) or not lo <= float(value) <= hi:
        raise InputError(f"{what} must be a finite number in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def refuse_line(robot: Robot, scene: Scene, line: InsertionLine, pairs: list[tuple[str, float]], prefix: str,
                 q0: np.ndarray) -> None:
    """Raise the refusal of a line that breaks a rule for every candidate mode (keep-outs,
    reach and type-2 margins, the skin)."""
    blocked = blocked_refusal(robot, line, scene, prefix)
    if blocked is not None:
        raise blocked
    refusal = line_refusal(robot, line, pairs, prefix)
    if refusal is not None:
        raise refusal
    if scene.body is not None:
        terms = line_terms(robot, scene, LineFrames.of(robot, line.target_mm, line.entry_mm[None], line.standoff_mm),
                           [])
        says = describe_skin(robot, terms, 0, line.depth_mm)
        if says:
            v = tuple(Violation("skin", s) for s in says)
            raise CollisionError(prefix + f"the insertion line from entry ({line.entry_mm[0]:.2f}, "
                                 f"{line.entry_mm[1]:.2f}) to target ({line.target_mm[0]:g}, {line.target_mm[1]:g}) "
                                 "mm: " + "; ".join(says), v)


def no_line_mode(robot: Robot, scene: Scene, line: InsertionLine, q0: np.ndarray, fixed: str | None,
                  why: dict[str, Violation]) -> Exception:
    """The refusal when no candidate mode serves the line."""
    if fixed is not None:
        v = why[fixed]
        if v.constraint == "type2_side":
            others = [c.mode for c in start_modes(robot, q0, None)
                      if c.index * float(kin.type2_index(robot, line.pre_pose, c.mode)) > 0]
            hint = f" Working modes without that crossing: {', '.join(others)}." if others else ""
            return SingularityError(v.message + hint, (v,))
        if v.constraint == "collision":
            return with_modes(CollisionError(v.message, (v,)),
                              modes_clear(robot, scene, q0, line.target_mm, line.entry_mm, line.standoff_mm))
        return MarginError(v.message, (v,))
    viol = tuple(Violation(r.constraint if r.constraint == "collision" else "mode", f"{m}: {r.message}")
                 for m, r in why.items())
    cls = CollisionError if all(r.constraint == "collision" for r in why.values()) else NoFeasibleModeError
    return cls("no working mode serves the approach and the insertion: "
               + "; ".join(f"{m}: {r.message}" for m, r in why.items()), viol)


def _summary_samples(smp: Any, step_mm: float) -> np.ndarray:
    """Indices of samples at most about ``step_mm`` of platform travel apart (every phase's
    first and last sample included)."""
    q = smp.poses
    w = np.array([1.0, 1.0, SUMMARY_RHO_MM])
    travel = np.concatenate([[0.0], np.cumsum(np.max(np.abs(np.diff(q, axis=0)) * w, axis=1))])
    keep = np.unique(np.floor(travel / step_mm), return_index=True)[1]
    phase = smp.extra["phase"]
    edges = np.flatnonzero(phase[1:] != phase[:-1])
    return np.unique(np.concatenate([keep, edges, edges + 1, [0, len(q) - 1]]))


def rule_summary(robot: Robot, scene: Scene, smp: Any, mode: str) -> tuple[np.ndarray, Closest | None]:
    """The smallest margin of every rule over the task and the closest approach, at samples
    :data:`SUMMARY_STEP_MM` of travel apart (lower bounds above :data:`SUMMARY_CAP_MM`); the
    certified checks and the verifier cover every instant, this is the report."""
    n_obs = len(scene.obstacles)
    if n_obs == 0:
        return np.zeros((len(PART_NAMES), 0)), None
    idx = _summary_samples(smp, SUMMARY_STEP_MM)
    phase = smp.extra["phase"][idx]
    poses = smp.poses[idx]
    m = np.empty((idx.size, len(PART_NAMES), n_obs))
    app = phase == "approach"
    for which, sel in (("approach", app), ("line", ~app)):
        if sel.any():
            m[sel] = pose_margins(robot, scene, poses[sel], mode, which, cap_mm=SUMMARY_CAP_MM)
    m = np.where(np.isfinite(m), m, np.inf)
    margins = np.min(m, axis=0)
    if scene.body is not None:
        # the needle comes to the skin and enters it by design: the closest approach is the robot's
        # (and the shaft's to the keep-outs)
        m[:, SHAFT, 0] = np.inf
    k, i, o = np.unravel_index(int(np.argmin(m)), m.shape)
    if not np.isfinite(m[k, i, o]):
        return margins, None
    which = "approach" if app[k] else "line"
    c = contact(robot, scene, poses[k], mode, int(i), int(o), which)
    closest = Closest(PART_NAMES[i], scene.obstacle_name(int(o)), int(i), int(o), float(m[k, i, o]),
                      c.distance_mm, float(smp.t_s[idx[k]]), str(phase[k]), Pose(*poses[k]), c.part_point,
                      c.obstacle_point)
    return margins, closest




# ---------------------------------------------------------------------------------------
# The line, prepared for an approach
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Prepared:
    """An insertion line that every rule allows, waiting for its approach.

    Attributes
    ----------
    line : InsertionLine
    choice : EntryChoice
    modes : list of str
        The working modes that serve the start and the line.
    sides : list of ModeSide
        The start's type-2 side in each candidate mode.
    scene : Scene
    skin : HalfPlaneGuard or None
        Without a body, the outside of the skin line (the tip's side during the approach).
    """

    line: InsertionLine
    choice: EntryChoice
    modes: list[str]
    sides: list[ModeSide]
    scene: Scene
    skin: HalfPlaneGuard | None

    def rules(self) -> SceneRules | None:
        """The approach's obstacle constraints (the task's own check covers its samples)."""
        return None if self.scene.empty else SceneRules(self.scene, verify_samples=False)

    def guard(self, start: np.ndarray) -> HalfPlaneGuard | None:
        """Without a body: the skin line as the approach's guard from ``start`` (refuses a
        start whose needle tip is beyond it)."""
        if self.skin is None:
            return None
        side = float(self.skin.side_mm(start))
        if side < -1e-9:
            msg = (f"the start pose {Pose(*start)} has the needle tip {-side:.2f} mm beyond {self.skin.name}: an "
                   "approach from there cannot keep the tip outside the patient; start with the tip outside, or give "
                   "the body")
            raise CollisionError(msg, (Violation("skin", msg, None, -side, "mm"),))
        ends = min(side, float(self.skin.side_mm(self.line.pre_pose)))
        return self.skin.relaxed(max(0.0, END_SLACK_MM - ends))


def check_entry(scene: Scene, entry: Any) -> np.ndarray:
    """A given entry, moved onto the body's boundary when there is a body (InputError when it
    lies farther from it than the tolerance)."""
    return snap_entry(scene.body, entry) if scene.body is not None else as_point(entry, "entry")


def check_skin(scene: Scene, segment: Any) -> None:
    """Refuse (InputError) an entry segment that is malformed or does not run along the body."""
    if segment is not None:
        Skin(as_segment(segment), scene.body)


def plan_around(planner: Planner, start: np.ndarray, goal: np.ndarray, mode: str, guard: HalfPlaneGuard | None,
                rules: SceneRules | None, *, origin: JointState | None = None) -> PlanResult:
    """:meth:`Planner.plan` with the scene's rules; when it fails, again from paths bent around
    the obstacles (:func:`needleplan.collision.detours.detour_guesses`), best first.
    ``origin``: the joint state ``start`` was resolved from (the plans start at its angles)."""
    begin: np.ndarray | JointState = start if origin is None else origin
    try:
        return planner.plan(begin, goal, mode, guard=guard, obstacles=rules)
    except PlanningFailedError as exc:
        if rules is None:
            raise
        first = exc
    for ctrl in detour_guesses(planner.robot, rules.scene, start, goal, mode, planner.options.size.n_ctrl,
                               rules.phase):
        try:
            return planner.plan(begin, goal, mode, initial_path=Path(ctrl), guard=guard, obstacles=rules)
        except PlanningFailedError:
            continue
    raise first


def start_sides(robot: Robot, scene: Scene, q0: np.ndarray, fixed: str | None) -> list[ModeSide]:
    """The candidate modes at the start whose every part is clear of the scene (raises when
    none is, with the modes in which every part is)."""
    sides = start_modes(robot, q0, fixed)
    hits = {c.mode: start_collisions(robot, scene, q0, c.mode) for c in sides}
    if all(hits.values()):
        first = [v for c in sides for v in hits[c.mode]]
        raise with_modes(CollisionError("; ".join(v.message for v in first), tuple(first)),
                         modes_clear(robot, scene, q0))
    return [c for c in sides if not hits[c.mode]]


def prepare(robot: Robot, target: np.ndarray, entry: Any, segment: Any, scene: Scene, q0: np.ndarray,
            standoff_mm: float, fixed: str | None, sides: list[ModeSide]) -> Prepared:
    """Choose the entry (given, on a segment, or on the body's outline), refuse a line that
    breaks a rule, and find the modes that serve the start and the line."""
    pairs = [(c.mode, c.sign) for c in sides]
    if entry is not None:
        e = check_entry(scene, entry)
        sc = entry_objective(robot, target, e[None], standoff_mm=standoff_mm, scene=scene, modes=pairs)
        choice = EntryChoice(candidate_at(sc, 0, 0.0, e), None, None, 1)
        prefix = ""
    else:
        choice = choose_entry(robot, target, segment, standoff_mm=standoff_mm, scene=scene, modes=pairs)
        if choice.chosen.margin_mm < 0:
            refuse_best_entry(robot, target, scene, choice, standoff_mm, pairs, q0)
        prefix = f"every entry on {choice.skin.describe() if choice.skin else 'the skin'} is refused; the best one: "
    line = insertion_line(robot, choice.chosen.entry_mm, target, standoff_mm)
    refuse_line(robot, scene, line, pairs, prefix, q0)
    ok, why = line_modes(robot, scene, line, sides)
    if not ok:
        raise no_line_mode(robot, scene, line, q0, fixed, why)
    skin = skin_half_plane(robot, line, choice.segment_mm) if scene.body is None else None
    return Prepared(line, choice, ok, sides, scene, skin)


def assemble(robot: Robot, prep: Prepared, q0: np.ndarray, approach: PlanResult, *, retract: bool, dwell_s: float,
             verify_rate_hz: float, minimum_time: bool | None, t_start: float,
             start_theta_rad: np.ndarray | None = None, scaling: Scaling | None = None) -> InsertionResult:
    """Time the insertion (and dwell and retraction) after ``approach``, verify the whole
    task (kinematics, the line, the needle's limits, the scene's rules) and return it.
    ``scaling``: the speed scaling of the approach, applied to the line too (the needle
    tip's limits included)."""
    line, scene = prep.line, prep.scene
    m = approach.mode
    extra = [_tip_extra(robot, line)]
    travel = line.depth_mm + line.standoff_mm
    ins_path = line.path()
    # The line is timed with its limits certified at 250 Hz (a straight line at a bounded
    # tip speed), at the default rate when the tip check below disagrees.
    ins = time_parameterize(robot, ins_path, m, extra=extra, check_rate_hz=250.0, minimum_time=minimum_time,
                            scaling=scaling).trajectory
    peak = _tip_motion(ins, travel, verify_rate_hz)
    if _tip_over(peak, robot):
        ins = time_parameterize(robot, ins_path, m, extra=extra, minimum_time=minimum_time,
                                scaling=scaling).trajectory
        peak = _tip_motion(ins, travel, verify_rate_hz)
    hold = Dwell(robot, line.final_pose.copy(), m, dwell_s) if dwell_s > 0 else None
    ret = ReversedTrajectory(ins) if retract else None
    phases: list[tuple[str, Any]] = [("approach", approach), ("insert", ins)]
    phases += [("dwell", hold)] if hold is not None else []
    phases += [("retract", ret)] if ret is not None else []
    smp = concatenate_phases(robot, phases, verify_rate_hz, start_theta_rad)
    goal = line.pre_pose if ret is not None else line.final_pose
    report = check_samples(robot, smp, mode=m, start=q0, goal=normalise_ends(q0, goal)[1],
                           recover_start=bool(approach.recovered))
    on_line = smp.extra["phase"] != "approach"
    on_line[np.searchsorted(smp.t_s, approach.duration_s - 1e-12)] = True      # the pre-insertion sample
    lerr, aerr = line_errors(robot, smp.poses[on_line], line.entry_mm, line.direction)
    max_l, max_a = float(np.max(lerr)), float(np.max(aerr))
    if max_l > LINE_TOLERANCE_MM or max_a > LINE_TOLERANCE_MM:
        raise VerificationError(f"internal error: the tip leaves the insertion line by {max_l:.3g} mm and the axis "
                                f"misses the entry by {max_a:.3g} mm (tolerance {LINE_TOLERANCE_MM} mm)",
                                (Violation("line", "tip or axis off the insertion line", None, max(max_l, max_a), "mm"),))
    tip_bad = _tip_over(peak, robot)
    if tip_bad:
        raise VerificationError("the insertion breaks the needle's limits: " + "; ".join(
            f"tip {w} {p:.4g} over {lim:g}" for w, p, lim in tip_bad))
    bad = check_scene(robot, smp, scene, line.entry_mm)
    if bad:
        raise VerificationError("the insertion fails the patient's rules: " + " ".join(v.message for v in bad),
                                tuple(bad))
    margins, closest = rule_summary(robot, scene, smp, m)
    first = 1 if scene.body is not None else 0
    clear = float(np.min(margins[SHAFT, first:]) + scene.clearance_mm) if scene.keep_outs else math.inf
    return InsertionResult(
        robot=robot, start=Pose(*q0), entry_mm=line.entry_mm, target_mm=line.target_mm, direction=line.direction,
        depth_mm=line.depth_mm, standoff_mm=line.standoff_mm, mode=m, pre_pose=Pose(*line.pre_pose),
        final_pose=Pose(*line.final_pose), approach=approach, insertion=ins, retraction=ret,
        entry_choice=prep.choice, max_line_error_mm=max_l, max_axis_error_mm=max_a, max_tip_speed_mm_s=peak[0],
        min_reach_margin_mm=np.array(report.min_reach_margin_mm), min_type2_index=float(report.min_abs_type2_index),
        min_clearance_mm=clear, verification=report, verify_rate_hz=float(verify_rate_hz),
        plan_ms=(time.perf_counter() - t_start) * 1e3, avoid=scene.keep_outs, clearance_mm=scene.clearance_mm,
        skin=prep.skin, scene=scene, dwell=hold, rule_margins_mm=margins, closest=closest,
        start_theta_rad=None if start_theta_rad is None else np.asarray(start_theta_rad, dtype=float),
        _cache={float(verify_rate_hz): smp},
    )
