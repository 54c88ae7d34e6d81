"""Planning a needle insertion end to end: approach, insertion, retraction, verification."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..errors import (
    InputError,
    InsertionError,
    MarginError,
    NoFeasibleModeError,
    PlanningFailedError,
    SingularityError,
    VerificationError,
    Violation,
)
from ..kinematics import MODES, Pose
from ..planning import (
    HalfPlaneGuard,
    ModeSide,
    PlanOptions,
    PlanResult,
    check_path,
    get_planner,
    normalise_ends,
)
from ..planning.diagnosis import (
    END_SLACK_MM,
    mode_violations,
    opposite_sides_message,
    pose_refusal,
    pose_violations,
)
from ..robot import Robot
from ..samples import MAX_SAMPLES, Samples
from ..timing import ExtraCoordinate, Limits, ReversedTrajectory, Trajectory, time_parameterize
from ..verification import VerificationReport, check_samples
from .diagnosis import blocked_refusal, line_refusal
from .entry import EntryCandidate, EntryChoice, choose_entry, entry_objective
from .geometry import (
    DEFAULT_CLEARANCE_MM,
    DEFAULT_STANDOFF_MM,
    HOME_POSE,
    LINE_TOLERANCE_MM,
    InsertionLine,
    KeepOut,
    as_keep_outs,
    as_point,
    as_standoff,
    insertion_line,
    line_errors,
    needle_direction,
    skin_half_plane,
    tip_position,
)


# ---------------------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class InsertionResult:
    """A verified insertion task (mm, radians, seconds).

    Attributes
    ----------
    robot : Robot
    start : Pose
    entry_mm, target_mm : ndarray, shape (2,)
    direction : ndarray, shape (2,)
        Unit vector E -> T.
    depth_mm, standoff_mm : float
    mode : str
        Working mode of every phase.
    pre_pose, final_pose : Pose
    approach : PlanResult
        The planned approach motion.
    insertion : Trajectory
        The timed insertion.
    retraction : ReversedTrajectory or None
        The retraction (the insertion's time reverse), when requested.
    entry_choice : EntryChoice
        The chosen entry and its margins, and the runner-up region (segments only).
    max_line_error_mm, max_axis_error_mm : float
        Largest distance of the tip from the line and of the needle axis from E over the
        insertion and retraction samples (verification rate), mm; both <= 0.01 mm.
    max_tip_speed_mm_s : float
        Largest tip speed along the line during insertion/retraction, mm/s.
    min_reach_margin_mm : ndarray, shape (3,)
        Smallest reach margin of each leg over the whole task, mm.
    min_type2_index : float
        Smallest |type-2 index| over the whole task.
    min_clearance_mm : float
        Smallest distance of the shaft E-T from a keep-out circle's edge, mm (+inf
        without circles).
    verification : VerificationReport
        The independent check of the whole trajectory sampled at ``verify_rate_hz``.
    verify_rate_hz : float
    plan_ms : float
        Wall time of :func:`plan_insertion`, ms.
    avoid : tuple of KeepOut
    clearance_mm : float
    skin : HalfPlaneGuard
        The outside of the skin (:func:`skin_half_plane`).
    approach_tip_guarded : bool
        True when the approach kept the needle tip outside the skin at every point; False
        when the start pose already had the tip beyond the skin line (then nothing could
        keep it out, and the caller should start from outside).
    start_tip_side_mm : float
        Signed distance of the start's needle tip from the skin line (negative: beyond it).
    """

    robot: Robot
    start: Pose
    entry_mm: np.ndarray
    target_mm: np.ndarray
    direction: np.ndarray
    depth_mm: float
    standoff_mm: float
    mode: str
    pre_pose: Pose
    final_pose: Pose
    approach: PlanResult
    insertion: Trajectory
    retraction: ReversedTrajectory | None
    entry_choice: EntryChoice
    max_line_error_mm: float
    max_axis_error_mm: float
    max_tip_speed_mm_s: float
    min_reach_margin_mm: np.ndarray
    min_type2_index: float
    min_clearance_mm: float
    verification: VerificationReport
    verify_rate_hz: float
    plan_ms: float
    avoid: tuple[KeepOut, ...] = ()
    clearance_mm: float = DEFAULT_CLEARANCE_MM
    skin: HalfPlaneGuard | None = None
    approach_tip_guarded: bool = False
    start_tip_side_mm: float = math.nan
    _cache: dict[float, Samples] = field(default_factory=dict, repr=False)

    @property
    def phases(self) -> dict[str, Any]:
        """Phase name -> PlanResult (approach) or trajectory (insert, retract)."""
        out: dict[str, Any] = {"approach": self.approach, "insert": self.insertion}
        if self.retraction is not None:
            out["retract"] = self.retraction
        return out

    @property
    def phase_durations_s(self) -> dict[str, float]:
        """Duration of each phase, s."""
        return {name: float(p.duration_s) for name, p in self.phases.items()}

    @property
    def duration_s(self) -> float:
        """Duration of the whole task, s."""
        return float(sum(self.phase_durations_s.values()))

    @property
    def goal(self) -> Pose:
        """Last pose: the pre-insertion pose after a retraction, else the final pose."""
        return self.pre_pose if self.retraction is not None else self.final_pose

    @property
    def direction_rad(self) -> float:
        """Needle direction in the base frame, rad."""
        return float(math.atan2(self.direction[1], self.direction[0]))

    def samples(self, rate_hz: float) -> Samples:
        """The whole task sampled at ``rate_hz`` (see :func:`concatenate_phases`)."""
        key = float(rate_hz)
        s = self._cache.get(key)
        if s is None:
            s = concatenate_phases(self.robot, list(self.phases.items()), rate_hz)
            self._cache[key] = s
        return s

    def sample_rate(self, rate_hz: float) -> Samples:
        """Same as :meth:`samples` (lets :func:`needleplan.io.write_csv` sample a result)."""
        return self.samples(rate_hz)


def concatenate_phases(robot: Robot, phases: Sequence[tuple[str, Any]], rate_hz: float) -> Samples:
    """Sample each phase at ``rate_hz`` from its own start and join them in time.

    Every phase starts and ends at rest, so at a junction the end of one phase and the
    start of the next are the same state; the junction sample is kept once and belongs to
    the phase that ends there (the first sample is ``approach``). Joint angles of a later
    phase are shifted by whole turns to continue the earlier one. Extra columns:
    ``tip_x_mm``, ``tip_y_mm``, ``needle_deg`` (needle direction in the base frame,
    ``phi_deg + axis_deg``) and ``phase``.
    """
    if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
    parts: list[Samples] = []
    names: list[str] = []
    offset = 0.0
    for k, (name, p) in enumerate(phases):
        s = p.sample_rate(rate_hz)
        sl = slice(0 if k == 0 else 1, None)
        theta = s.theta_rad[sl]
        if parts:
            prev = parts[-1].theta_rad[-1]
            theta = theta + 2 * np.pi * np.round((prev - s.theta_rad[0]) / (2 * np.pi))
        assert s.dtheta_rad_s is not None and s.ddtheta_rad_s2 is not None and s.jerk_rad_s3 is not None
        parts.append(Samples(s.t_s[sl] + offset, s.poses[sl], theta, s.dtheta_rad_s[sl], s.ddtheta_rad_s2[sl],
                             s.jerk_rad_s3[sl]))
        names += [name] * (len(s) - sl.start)
        offset += float(s.t_s[-1])
    poses = np.concatenate([p.poses for p in parts])
    tip = tip_position(robot, poses)
    extra = {"tip_x_mm": tip[:, 0], "tip_y_mm": tip[:, 1],
             "needle_deg": np.degrees(needle_direction(robot, poses)), "phase": np.array(names, dtype=str)}

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(p, attr) for p in parts])

    return Samples(cat("t_s"), poses, cat("theta_rad"), cat("dtheta_rad_s"), cat("ddtheta_rad_s2"),
                   cat("jerk_rad_s3"), extra)


# ---------------------------------------------------------------------------------------
# Planning an insertion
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
    t = np.linspace(0.0, traj.duration_s, min(max(int(traj.duration_s * rate_hz), 2), MAX_SAMPLES) + 1)
    _, ud, udd, uddd = traj.parameter(t)
    return (float(np.max(np.abs(ud))) * travel, float(np.max(np.abs(udd))) * travel,
            float(np.max(np.abs(uddd))) * travel)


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


def _line_modes(robot: Robot, line: InsertionLine, ins_path: Any,
                sides: list[ModeSide]) -> tuple[list[str], dict[str, Violation]]:
    """The start's modes that also serve the insertion line (both its ends feasible, the
    pre-insertion pose on the start's type-2 side, the whole line checked densely), and
    the first reason for each that does not."""
    ends = ((line.pre_pose, "pre-insertion pose"), (line.final_pose, "final pose"))
    common = [v for q, what in ends for v in pose_violations(robot, q, what)]
    idx = kin.type2_indices(robot, np.stack([line.pre_pose, line.final_pose]), [c.mode for c in sides])
    ok: list[str] = []
    why: dict[str, Violation] = {}
    for k, side in enumerate(sides):
        i_pre, i_fin = float(idx[0, k]), float(idx[1, k])
        v = common or (mode_violations(robot, line.pre_pose, ends[0][1], side.mode, i_pre)
                       + mode_violations(robot, line.final_pose, ends[1][1], side.mode, i_fin))
        if v:
            why[side.mode] = v[0]
        elif side.index * i_pre < 0:
            why[side.mode] = Violation("type2_side", opposite_sides_message(
                side.mode, side.index, i_pre, "the start", "the pre-insertion pose"))
        else:
            chk = check_path(robot, ins_path, side.mode, side.sign)
            if chk.ok:
                ok.append(side.mode)
            else:
                why[side.mode] = Violation("mode", "insertion line: " + chk.violations[0].message)
    return ok, why


def plan_insertion(robot: Robot, target: Any, entry: Any = None, entry_segment: Any = None,
                   avoid: Sequence[Any] = (), start: Any = None, *, standoff_mm: float = DEFAULT_STANDOFF_MM,
                   clearance_mm: float = DEFAULT_CLEARANCE_MM, retract: bool = False, mode: str | None = None,
                   verify_rate_hz: float = 250.0, options: PlanOptions | None = None) -> InsertionResult:
    """Plan, time and verify a needle insertion: approach, insertion and (optionally) retraction.

    Parameters
    ----------
    robot : Robot
        Its ``needle`` gives the tip, the axis and the insertion limits.
    target : (x_mm, y_mm)
        The lesion.
    entry : (x_mm, y_mm), optional
        The skin point the needle enters through. Exactly one of ``entry`` and
        ``entry_segment``.
    entry_segment : ((x1, y1), (x2, y2)), optional
        The accessible skin; the entry on it that maximises the smallest margin of the
        insertion is chosen (:func:`choose_entry`).
    avoid : sequence of KeepOut or (x_mm, y_mm, radius_mm)
        Keep-out circles the shaft E-T clears by ``clearance_mm``.
    start : Pose or (x_mm, y_mm, phi_rad), optional
        Start pose; default :data:`HOME_POSE` (0, 0, 0).
    standoff_mm : float
        Tip distance before E at the pre-insertion pose (>= 0).
    clearance_mm : float
        Clearance from the keep-out circles (>= 0).
    retract : bool
        Add the retraction back to the pre-insertion pose.
    mode : str, optional
        Working mode such as ``"+-+"``; None or ``"auto"``: among the modes feasible for
        the approach *and* the insertion line, the one whose approach has the best
        objective.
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
        Malformed input (points, circles, standoff, clearance, mode, both or neither entry).
    UnreachableError
        The target cannot be reached along any allowed line (which leg, at what depth).
    MarginError
        The insertion line leaves the margins (which leg or mode, at what depth).
    SingularityError
        Start and pre-insertion pose are on opposite sides of a type-2 singularity.
    InsertionError
        Every entry is blocked by a keep-out circle (which circle, by how much); the entry
        segment has zero length; the target is on the entry.
    NoFeasibleModeError, PlanningFailedError
        No working mode serves every phase / the approach could not be planned.
    """
    t_start = time.perf_counter()
    if not isinstance(robot, Robot):
        raise InputError(f"robot must be a needleplan.Robot, got {type(robot).__name__}")
    if (entry is None) == (entry_segment is None):
        raise InputError("give exactly one of entry (a point) and entry_segment (two points)")
    tgt = as_point(target, "target")
    circles = as_keep_outs(avoid)
    s_mm = as_standoff(standoff_mm)
    if isinstance(clearance_mm, bool) or not isinstance(clearance_mm, int | float) or \
            not math.isfinite(clearance_mm) or clearance_mm < 0:
        raise InputError(f"clearance_mm must be a finite number >= 0, got {clearance_mm!r}")
    if mode == "auto":
        mode = None
    if mode is not None:
        kin.parse_mode(mode)
    if not (isinstance(verify_rate_hz, int | float) and math.isfinite(verify_rate_hz) and verify_rate_hz > 0):
        raise InputError(f"verify_rate_hz must be a finite number > 0, got {verify_rate_hz!r}")
    q0 = np.array(HOME_POSE) if start is None else normalise_ends(start, start)[0]
    sides = start_modes(robot, q0, mode)
    pairs = [(c.mode, c.sign) for c in sides]
    kw: dict[str, Any] = dict(standoff_mm=s_mm, avoid=circles, clearance_mm=clearance_mm, modes=pairs)

    # -- the entry ---------------------------------------------------------------------
    if entry is not None:
        e = as_point(entry, "entry")
        seg = None
        line = insertion_line(robot, e, tgt, s_mm)
        sc = entry_objective(robot, tgt, e[None], **kw)
        cand = EntryCandidate(0.0, e, float(sc.total_mm[0]), float(sc.reach_mm[0]), float(sc.type2_mm[0]),
                              float(sc.clearance_mm[0]), sc.best_mode[0])
        choice = EntryChoice(cand, None, None, 1)
        prefix = ""
    else:
        choice = choose_entry(robot, tgt, entry_segment, **kw)
        seg = choice.segment_mm
        assert seg is not None
        line = insertion_line(robot, choice.chosen.entry_mm, tgt, s_mm)
        prefix = "every entry on the segment is refused; the best one: "
        if choice.chosen.margin_mm < 0:
            _segment_refusal(robot, tgt, seg, kw, choice, circles, clearance_mm)
    blocked = blocked_refusal(line, circles, clearance_mm, prefix)
    if blocked is not None:
        raise blocked
    refusal = line_refusal(robot, line, pairs, prefix)
    if refusal is not None:
        raise refusal

    # -- modes that serve every phase --------------------------------------------------
    ins_path = line.path()
    planner = get_planner(robot, options)
    line_ok, why = _line_modes(robot, line, ins_path, sides)
    if not line_ok:
        if mode is not None:
            v = why[mode]
            if v.constraint == "type2_side":
                others = [c.mode for c in start_modes(robot, q0, None)
                          if c.index * float(kin.type2_index(robot, line.pre_pose, c.mode)) > 0]
                hint = f" Working modes without that crossing: {', '.join(others)}." if others else ""
                raise SingularityError(v.message + hint, (v,))
            raise MarginError(v.message, (v,))
        raise NoFeasibleModeError("no working mode serves the approach and the insertion: "
                                  + "; ".join(f"{m}: {r.message}" for m, r in why.items()),
                                  tuple(Violation("mode", f"{m}: {r.message}") for m, r in why.items()))

    # -- the approach: best objective among the modes that work for every phase ----------
    # Keep the needle tip outside the skin on the way, when the start has it outside.
    skin = skin_half_plane(robot, line, seg)
    start_side = float(skin.side_mm(q0))
    guard = None
    if start_side >= 0.0:
        # A tip exactly on the line (the default home with an entry at the origin, or no
        # standoff) cannot be certified to stay off it; allow it END_SLACK_MM beyond.
        ends = min(start_side, float(skin.side_mm(line.pre_pose)))
        guard = skin.relaxed(max(0.0, END_SLACK_MM - ends))
    approach_modes = planner.diagnose(q0, line.pre_pose).modes
    approach: PlanResult | None = None
    failures: list[str] = []
    if mode is None and set(approach_modes) <= set(line_ok):
        approach = planner.plan(q0, line.pre_pose, "auto", guard=guard)
    else:
        for m in line_ok:
            try:
                r = planner.plan(q0, line.pre_pose, m, guard=guard)
            except PlanningFailedError as exc:
                failures.append(f"{m}: {exc}")
                continue
            if approach is None or r.cost < approach.cost:
                approach = r
    if approach is None:
        raise PlanningFailedError("no approach to the pre-insertion pose could be planned: " + "; ".join(failures))
    m = approach.mode

    # -- insertion (and retraction) -----------------------------------------------------
    extra = [_tip_extra(robot, line)]
    travel = line.depth_mm + line.standoff_mm
    # The line is timed with its limits certified at 250 Hz (a straight line at a bounded
    # tip speed), at the default rate when the tip check below disagrees.
    ins = time_parameterize(robot, ins_path, m, extra=extra, check_rate_hz=250.0,
                            minimum_time=planner.options.minimum_time).trajectory
    peak = _tip_motion(ins, travel, verify_rate_hz)
    if _tip_over(peak, robot):
        ins = time_parameterize(robot, ins_path, m, extra=extra, minimum_time=planner.options.minimum_time).trajectory
        peak = _tip_motion(ins, travel, verify_rate_hz)
    ret = ReversedTrajectory(ins) if retract else None

    # -- the whole task, verified ---------------------------------------------------------
    phases: list[tuple[str, Any]] = [("approach", approach), ("insert", ins)]
    if ret is not None:
        phases.append(("retract", ret))
    smp = concatenate_phases(robot, phases, verify_rate_hz)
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
    clear = min((float(c.gap_mm(line.entry_mm, line.target_mm)) for c in circles), default=np.inf)
    return InsertionResult(
        robot=robot, start=Pose(*q0), entry_mm=line.entry_mm, target_mm=line.target_mm, direction=line.direction,
        depth_mm=line.depth_mm, standoff_mm=s_mm, mode=m, pre_pose=Pose(*line.pre_pose),
        final_pose=Pose(*line.final_pose), approach=approach, insertion=ins, retraction=ret, entry_choice=choice,
        max_line_error_mm=max_l, max_axis_error_mm=max_a, max_tip_speed_mm_s=peak[0],
        min_reach_margin_mm=np.array(report.min_reach_margin_mm), min_type2_index=float(report.min_abs_type2_index),
        min_clearance_mm=clear, verification=report, verify_rate_hz=float(verify_rate_hz),
        plan_ms=(time.perf_counter() - t_start) * 1e3, avoid=circles, clearance_mm=float(clearance_mm),
        skin=skin, approach_tip_guarded=guard is not None, start_tip_side_mm=start_side,
    )


def _segment_refusal(robot: Robot, target: np.ndarray, seg: np.ndarray, kw: dict[str, Any], choice: EntryChoice,
                     circles: Sequence[KeepOut], clearance_mm: float) -> None:
    """Raise the refusal of an entry segment on which no line keeps every margin.

    Keep-out blocking is reported when no entry clears every circle; else the line of the
    best entry is diagnosed (reach, then margins, then type-2).
    """
    lam = np.linspace(0.0, 1.0, 1001)
    e = seg[0] + lam[:, None] * (seg[1] - seg[0])
    sc = entry_objective(robot, target, e, **kw)
    what = (f"no entry on the segment from ({seg[0, 0]:g}, {seg[0, 1]:g}) to ({seg[1, 0]:g}, {seg[1, 1]:g}) mm "
            f"serves target ({target[0]:g}, {target[1]:g}) mm")
    if circles and np.max(sc.clearance_mm) < 0:
        parts = []
        for i, c in enumerate(circles):
            d = c.gap_mm(e, np.broadcast_to(target, e.shape)) - clearance_mm
            hit = d < 0
            if hit.any():
                k = np.flatnonzero(hit)
                parts.append(f"{c.describe(i)} blocks the entries from {100 * lam[k[0]]:.0f}% to {100 * lam[k[-1]]:.0f}% "
                             f"of the segment (short of the {clearance_mm:g} mm clearance by up to {-np.min(d):.2f} mm)")
        kbest = int(np.argmax(sc.clearance_mm))
        raise InsertionError(f"{what}: every entry is blocked by a keep-out circle: " + "; ".join(parts)
                             + f"; the least blocked entry ({e[kbest, 0]:.2f}, {e[kbest, 1]:.2f}) mm still misses the "
                             f"clearance by {-sc.clearance_mm[kbest]:.2f} mm",
                             tuple(Violation("keep_out", p) for p in parts))
    best = insertion_line(robot, choice.chosen.entry_mm, target, kw["standoff_mm"])
    if np.max(sc.reach_mm + robot.planning.reach_margin_mm) < 0:
        kr = int(np.argmax(sc.reach_mm))
        best = insertion_line(robot, e[kr], target, kw["standoff_mm"])
        ref = line_refusal(robot, best, kw["modes"], f"{what}: the target is unreachable along every insertion line; "
                            "the best one: ")
    else:
        blocked = blocked_refusal(best, circles, clearance_mm, f"{what}; the best entry: ")
        if blocked is not None:
            raise blocked
        ref = line_refusal(robot, best, kw["modes"], f"{what}; the best entry: ")
    if ref is None:     # pragma: no cover - the objective is negative, so some margin is broken
        ref = MarginError(f"{what}: the best smallest margin is {choice.chosen.margin_mm:.2f} mm")
    raise ref

