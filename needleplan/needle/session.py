"""Sessions: several targets in one working mode, each approach from where the previous needle
was retracted (a brachytherapy template, a biopsy series); mm, radians, seconds.

:func:`plan_session` chooses every target's entry (its own, on the given stretches of skin,
or on the body's outline), keeps one working mode throughout (the robot's, a given one, or
with ``mode="auto"`` the mode in which every target's line keeps the largest smallest
margin), orders the targets (``"given"``, or ``"fastest"``: the order with the least total
time, found exactly over every order, up to :data:`MAX_FASTEST` targets, by dynamic
programming on the approach times between the pre-insertion poses, planning only those that
their lower bounds do not rule out: :mod:`.ordering`) and plans, times and verifies every
task: approach, insertion, dwell and retraction.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..collision import as_scene
from ..errors import (
    InfeasibleError,
    InputError,
    NoFeasibleModeError,
    PlanningFailedError,
    Violation,
)
from ..planning import ModeSide, Planner, PlanOptions, PlanResult, get_planner, normalise_ends
from ..robot import Robot
from ..samples import Samples
from .geometry import DEFAULT_CLEARANCE_MM, DEFAULT_STANDOFF_MM, HOME_POSE, as_point, as_standoff
from .ordering import approach_lower_bound_s, lazy_fastest_order
from .result import InsertionResult
from .reverse import reversed_plan
from .stages import (
    Prepared,
    assemble,
    check_entry,
    check_skin,
    number_in,
    plan_around,
    prepare,
    resolve_mode,
    start_sides,
)
from .task import MAX_DWELL_S

ORDERS = ("given", "fastest")
#: Most targets ordered exactly by ``"fastest"`` (the dynamic programme grows as 2**n n**2).
MAX_FASTEST = 8
#: Most targets of a session.
MAX_TARGETS = 100


@dataclass(frozen=True)
class SessionTarget:
    """One target of a session.

    Attributes
    ----------
    target_mm : (x, y)
    name : str
        Shown in the summary and in the combined CSV's ``target`` column (default
        ``"target k"``).
    entry_mm : (x, y) or None
        A fixed entry (on the body's boundary within 0.5 mm); None: chosen.
    """

    target_mm: tuple[float, float]
    name: str = ""
    entry_mm: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        t = as_point(self.target_mm, "target")
        object.__setattr__(self, "target_mm", (float(t[0]), float(t[1])))
        if self.entry_mm is not None:
            e = as_point(self.entry_mm, "entry")
            object.__setattr__(self, "entry_mm", (float(e[0]), float(e[1])))
        if not isinstance(self.name, str) or len(self.name) > 100 or not self.name.isprintable() or \
                "," in self.name or self.name != self.name.strip():
            raise InputError(f"a target name must be printable text of at most 100 characters, without commas or "
                             f"surrounding spaces, got {self.name!r}")


def as_targets(targets: Any) -> tuple[SessionTarget, ...]:
    """Session targets from SessionTarget or (x_mm, y_mm) items, named ``"target k"`` when unnamed."""
    out = []
    try:
        items = list(targets)
    except TypeError:
        raise InputError(f"targets must be a sequence of (x_mm, y_mm) points, got {targets!r}") from None
    if not 1 <= len(items) <= MAX_TARGETS:
        raise InputError(f"a session needs 1 to {MAX_TARGETS} targets, got {len(items)}")
    for k, t in enumerate(items):
        st = t if isinstance(t, SessionTarget) else SessionTarget(tuple(as_point(t, f"target {k + 1}")))
        if not st.name:
            st = SessionTarget(st.target_mm, f"target {k + 1}", st.entry_mm)
        out.append(st)
    names = [t.name for t in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"target names must differ: {', '.join(dup)} appear more than once")
    return tuple(out)


@dataclass(frozen=True, eq=False)
class SessionResult:
    """A planned, verified session (mm, radians, seconds).

    Attributes
    ----------
    robot : Robot
    mode : str
        The one working mode of every phase.
    order : tuple of int
        Indices of the given targets in the order they are done.
    order_kind : str
        ``"given"`` or ``"fastest"``.
    targets : tuple of SessionTarget
        The targets in the order they are done.
    insertions : tuple of InsertionResult
        The tasks in that order; each starts where the previous one ended.
    approach_s : ndarray, shape (n + 1, n), or None
        For ``"fastest"``: the approach time from the start (row 0) and from every target's
        pre-insertion pose (row i + 1) to every target's, s (given order; inf: none could be
        planned; NaN: not planned, its lower bound ruled it out).
    plan_ms : float
    approach_bound_s : ndarray, shape (n + 1, n), or None
        The lower bounds of those times that ordered the search
        (:func:`needleplan.needle.ordering.approach_lower_bound_s`).
    """

    robot: Robot
    mode: str
    order: tuple[int, ...]
    order_kind: str
    targets: tuple[SessionTarget, ...]
    insertions: tuple[InsertionResult, ...]
    approach_s: np.ndarray | None
    plan_ms: float
    approach_bound_s: np.ndarray | None = None
    _cache: dict[float, Samples] = field(default_factory=dict, repr=False)

    @property
    def duration_s(self) -> float:
        """Duration of the whole session, s."""
        return float(sum(r.duration_s for r in self.insertions))

    @property
    def start_times_s(self) -> list[float]:
        """When each task starts, s."""
        return list(np.concatenate([[0.0], np.cumsum([r.duration_s for r in self.insertions])[:-1]]))

    def target_samples(self, k: int, rate_hz: float) -> Samples:
        """Task ``k`` (in the order done) sampled at ``rate_hz`` from its own start (joint
        angles continue the previous task's turns)."""
        return self.insertions[k].samples(rate_hz)

    def samples(self, rate_hz: float) -> Samples:
        """The whole session at ``rate_hz``, the tasks joined in time (each junction sample
        once, belonging to the task that ends there), with a ``target`` column of names."""
        key = float(rate_hz)
        if key in self._cache:
            return self._cache[key]
        parts = [self.target_samples(k, rate_hz) for k in range(len(self.insertions))]
        offset, t, keep, names = 0.0, [], [], []
        for k, s in enumerate(parts):
            sl = slice(0 if k == 0 else 1, None)
            t.append(s.t_s[sl] + offset)
            keep.append(sl)
            names += [self.targets[k].name] * (len(s) - sl.start)
            offset += s.duration_s

        def cat(attr: str) -> np.ndarray:
            return np.concatenate([getattr(s, attr)[sl] for s, sl in zip(parts, keep, strict=True)])

        extra = {c: np.concatenate([s.extra[c][sl] for s, sl in zip(parts, keep, strict=True)])
                 for c in parts[0].extra}
        extra["target"] = np.array(names, dtype=str)
        out = Samples(np.concatenate(t), cat("poses"), cat("theta_rad"), cat("dtheta_rad_s"), cat("ddtheta_rad_s2"),
                      cat("jerk_rad_s3"), extra)
        self._cache[key] = out
        return out

    def rows(self) -> list[dict[str, Any]]:
        """One JSON-ready row per task in the order done (mm, degrees, seconds)."""
        out = []
        for k, (t, r, t0) in enumerate(zip(self.targets, self.insertions, self.start_times_s, strict=True)):
            d = r.phase_durations_s
            out.append({
                "step": k + 1, "name": t.name, "index": self.order[k] + 1,
                "target_mm": [float(v) for v in r.target_mm], "entry_mm": [float(v) for v in r.entry_mm],
                "depth_mm": float(r.depth_mm), "needle_deg": math.degrees(r.direction_rad),
                "margin_mm": float(r.entry_choice.chosen.margin_mm),
                "closest_mm": None if r.closest is None else float(r.closest.margin_mm),
                "start_s": float(t0), "end_s": float(t0 + r.duration_s),
                "phases": [{"name": p["name"], "start_s": t0 + p["start_s"], "end_s": t0 + p["end_s"]}
                           for p in r.phase_list()],
                "approach_s": d["approach"], "insert_s": d["insert"], "dwell_s": d.get("dwell", 0.0),
                "retract_s": d.get("retract", 0.0)})
        return out

    def summary_table(self) -> str:
        """The session as an aligned text table."""
        head = (f"{'#':>2}  {'target':<12} {'at (mm)':>16}  {'entry (mm)':>18}  {'depth':>6}  {'needle':>7}  "
                f"{'margin':>6}  {'approach':>8}  {'insert':>7}  {'dwell':>6}  {'retract':>7}  {'start':>8}  {'end':>8}")
        lines = [head]
        for r in self.rows():
            lines.append(
                f"{r['step']:>2}  {r['name'][:12]:<12} ({r['target_mm'][0]:6.1f}, {r['target_mm'][1]:6.1f})  "
                f"({r['entry_mm'][0]:7.2f}, {r['entry_mm'][1]:7.2f})  {r['depth_mm']:6.1f}  {r['needle_deg']:7.1f}  "
                f"{r['margin_mm']:6.1f}  {r['approach_s']:8.2f}  {r['insert_s']:7.2f}  {r['dwell_s']:6.2f}  "
                f"{r['retract_s']:7.2f}  {r['start_s']:8.2f}  {r['end_s']:8.2f}")
        lines.append(f"total {self.duration_s:.2f} s in working mode {self.mode}, order {self.order_kind}; times in s, "
                     "lengths in mm, needle direction in deg")
        return "\n".join(lines)


def _prepare_target(robot: Robot, t: SessionTarget, skins: Sequence[Any], scene: Any, q0: np.ndarray,
                    standoff_mm: float, fixed: str | None, sides: list[ModeSide]) -> Prepared:
    """The target's line on the best of the given stretches of skin (or its own entry, or the outline)."""
    target = np.asarray(t.target_mm, dtype=float)
    if t.entry_mm is not None or not skins:
        return prepare(robot, target, t.entry_mm, None, scene, q0, standoff_mm, fixed, sides)
    best: Prepared | None = None
    first: InfeasibleError | None = None
    for seg in skins:
        try:
            p = prepare(robot, target, None, seg, scene, q0, standoff_mm, fixed, sides)
        except InfeasibleError as exc:
            first = first or exc
            continue
        if best is None or p.choice.chosen.margin_mm > best.choice.chosen.margin_mm:
            best = p
    if best is None:
        assert first is not None
        raise first
    return best


def _named(exc: InfeasibleError, name: str) -> InfeasibleError:
    return type(exc)(f"{name}: {exc}", exc.violations)


def _plan(planner: Planner, a: np.ndarray, prep: Prepared, mode: str) -> PlanResult | None:
    try:
        return plan_around(planner, a, prep.line.pre_pose, mode, prep.guard(a), prep.rules())
    except InfeasibleError:
        return None


def plan_session(robot: Robot, targets: Sequence[Any], *, body: Any = None, avoid: Sequence[Any] = (),
                 skin: Sequence[Any] = (), order: str = "given", mode: str | None = None, start: Any = None,
                 standoff_mm: float = DEFAULT_STANDOFF_MM, clearance_mm: float = DEFAULT_CLEARANCE_MM,
                 dwell_s: float = 0.0, verify_rate_hz: float = 250.0,
                 options: PlanOptions | None = None) -> SessionResult:
    """Plan, time and verify a session of insertions (each one retracted).

    Parameters
    ----------
    robot : Robot
    targets : sequence of SessionTarget or (x_mm, y_mm)
    body, avoid : the patient and the keep-outs (see :func:`plan_insertion`).
    skin : sequence of ((x1, y1), (x2, y2))
        Stretches of accessible skin; every target's entry is the best on any of them (none:
        on the body's outline; a target's own ``entry_mm`` wins).
    order : ``"given"`` or ``"fastest"``
        ``"fastest"``: the order with the least total time over every order (exact, at most
        :data:`MAX_FASTEST` targets).
    mode : str, optional
        None: the robot's working mode; a mode; or ``"auto"``: among the modes that serve
        every target, the one whose lines keep the largest smallest margin.
    start : Pose or (x_mm, y_mm, phi_rad), optional
        Where the session starts (default (0, 0, 0)).
    standoff_mm, clearance_mm, dwell_s, verify_rate_hz, options
        As for :func:`plan_insertion` (the dwell is at every target).

    Returns
    -------
    SessionResult

    Raises
    ------
    InputError
        Malformed input; ``"fastest"`` with more than :data:`MAX_FASTEST` targets.
    InfeasibleError
        A target no line serves (its name first), no mode serving every target, an
        approach that cannot be planned.
    """
    t_start = time.perf_counter()
    if not isinstance(robot, Robot):
        raise InputError(f"robot must be a needleplan.Robot, got {type(robot).__name__}")
    tgts = as_targets(targets)
    if order not in ORDERS:
        raise InputError(f"order must be one of {', '.join(ORDERS)}, got {order!r}")
    if order == "fastest" and len(tgts) > MAX_FASTEST:
        raise InputError(f"order 'fastest' is exact for at most {MAX_FASTEST} targets, got {len(tgts)}: use 'given' "
                         "or split the session")
    scene = as_scene(body, avoid, clearance_mm)
    skins = list(skin)
    if scene.body is None and not skins and any(t.entry_mm is None for t in tgts):
        raise InputError("without a body every target needs an entry or the session a stretch of skin")
    s_mm = as_standoff(standoff_mm)
    dwell = number_in(dwell_s, "dwell_s", 0.0, MAX_DWELL_S)
    for t in tgts:
        if t.entry_mm is not None:
            check_entry(scene, t.entry_mm)
    for seg in skins:
        check_skin(scene, seg)
    q0 = np.array(HOME_POSE) if start is None else normalise_ends(start, start)[0]
    fixed, _ = resolve_mode(robot, mode, q0)
    sides = start_sides(robot, scene, q0, fixed)
    preps, why = _choose_mode(robot, tgts, skins, scene, q0, s_mm, fixed, sides)
    if preps is None:
        if fixed is not None:
            raise why[fixed]
        raise NoFeasibleModeError("no working mode serves every target: " + "; ".join(
            f"{m}: {e}" for m, e in why.items()), tuple(Violation("mode", f"{m}: {e}") for m, e in why.items()))
    m = preps[0].modes[0]
    planner = get_planner(robot, options)
    plans: dict[tuple[int, int], PlanResult | None] = {}
    backwards: dict[tuple[int, int], PlanResult] = {}
    matrix = bounds = None
    idx = list(range(len(tgts)))
    if order == "fastest" and len(tgts) > 1:
        n = len(tgts)
        pre = [p.line.pre_pose for p in preps]
        b0 = np.array([approach_lower_bound_s(robot, q0, pre[j], m) for j in range(n)])
        b = np.array([[approach_lower_bound_s(robot, pre[i], pre[j], m) for j in range(n)] for i in range(n)])
        bounds = np.vstack([b0, b])

        def exact(i: int, j: int) -> float:
            if (i, j) in backwards:
                return backwards[(i, j)].duration_s
            if (i, j) not in plans:
                p = _plan(planner, q0 if i < 0 else pre[i], preps[j], m)
                plans[(i, j)] = p
                # with a body the rules of an approach do not depend on its direction: the way
                # back is the same motion run backwards (a skin line differs per target)
                if p is not None and i >= 0 and preps[i].skin is None and preps[j].skin is None:
                    backwards[(j, i)] = p
            p = plans[(i, j)]
            return math.inf if p is None else p.duration_s

        idx, total, matrix = lazy_fastest_order(b0, b, exact)
        if not math.isfinite(total):
            raise PlanningFailedError("no order of the targets has every approach planned")
    results: list[InsertionResult] = []
    at, prev, theta = q0, -1, None
    for j in idx:
        t0 = time.perf_counter()
        approach = plans.get((prev, j))
        if approach is None and (prev, j) in backwards:
            approach = reversed_plan(backwards[(prev, j)], planner.options.verify_rate_hz)
        if approach is None:
            approach = _plan(planner, at, preps[j], m)
        if approach is None:
            try:
                approach = plan_around(planner, at, preps[j].line.pre_pose, m, preps[j].guard(at), preps[j].rules())
            except InfeasibleError as exc:
                raise _named(exc, tgts[j].name) from None
        res = assemble(robot, preps[j], at, approach, retract=True, dwell_s=dwell, verify_rate_hz=verify_rate_hz,
                       minimum_time=planner.options.minimum_time, t_start=t0, start_theta_rad=theta, scaling=planner.options.scaling)
        results.append(res)
        theta = res.samples(verify_rate_hz).theta_rad[-1]
        at, prev = preps[j].line.pre_pose, j
    return SessionResult(robot, m, tuple(idx), order, tuple(tgts[j] for j in idx), tuple(results), matrix,
                         (time.perf_counter() - t_start) * 1e3, bounds)


def _choose_mode(robot: Robot, tgts: Sequence[SessionTarget], skins: Sequence[Any], scene: Any, q0: np.ndarray,
                 s_mm: float, fixed: str | None, sides: list[ModeSide]) \
        -> tuple[list[Prepared] | None, dict[str, InfeasibleError]]:
    """Every target's line in the one mode (fixed, or the best of ``sides``), or None and why."""
    best: tuple[float, list[Prepared]] | None = None
    why: dict[str, InfeasibleError] = {}
    for side in sides:
        preps: list[Prepared] = []
        for t in tgts:
            try:
                preps.append(_prepare_target(robot, t, skins, scene, q0, s_mm, fixed, [side]))
            except InfeasibleError as exc:
                why[side.mode] = _named(exc, t.name)
                break
        else:
            score = min(p.choice.chosen.margin_mm for p in preps)
            if best is None or score > best[0]:
                best = (score, preps)
    return (None if best is None else best[1]), why


__all__ = ["MAX_FASTEST", "ORDERS", "SessionResult", "SessionTarget", "as_targets", "plan_session"]
