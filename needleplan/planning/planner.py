"""Plan a platform motion end to end: diagnose, optimise the path, time it, verify it.

``plan(robot, start, goal, mode=None)`` is the one-call entry; :class:`Planner` is the
reusable object behind it (its NLP is built once per robot and cached). The flow:

1. the ends (:mod:`.diagnosis`): reach and margins, then the working modes in which both
   ends are feasible on one side of every type-2 singularity;
2. the candidate modes, in the order of a lower bound on the objective, breadth first (one
   NLP solve per mode and pass; a mode whose bound cannot beat the best checked plan is
   dropped): the path NLP (:mod:`.path_nlp`) from each initial guess (:mod:`.guesses`) in
   turn, each converged solution put to the dense path check (:mod:`.path_check`) and
   re-solved, tightened where it fails; a solution still rejected passes the mode on to
   its next guess;
3. the best checked path is timed (:func:`needleplan.timing.time_parameterize`) and the
   timed trajectory verified independently (:func:`needleplan.verification.verify`).

A request that cannot be met raises an :class:`~needleplan.errors.InfeasibleError`
subclass that says which constraint, which leg and by how much. Units: millimetres and
radians in, seconds for time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace

import numpy as np

from .. import kinematics as kin
from ..cache import BuildOnce
from ..collision import PathObstacles
from ..errors import (
    InputError,
    PlanningFailedError,
    VerificationError,
)
from ..kinematics import MODES, JointState, Pose, PoseLike
from ..path import Path, straight_control_points
from ..robot import Robot
from ..timing import Generator, time_parameterize
from ..timing.minimum_time import build_nlp as build_minimum_time_nlp
from ..timing.parameterize import SHORT_MOVE_S
from ..verification import check_samples
from . import roadmap
from .diagnosis import (
    EndsDiagnosis,
    ModeSide,
    diagnose_ends,
    mode_refusal,
    normalise_ends,
    pose_refusal,
    pose_violations,
)
from .guards import HalfPlaneGuard
from .guesses import DETOUR_GUESS, GRID_GUESS, hubs, initial_guesses
from .options import PlanOptions
from .path_check import PathCheck, check_path
from .path_nlp import NLPSolution, PathNLP, get_nlp
from .recovery import RAMP_SPANS, floors_at
from .request import Deadline, Request, check_guard_ends, clear_ends, continuous_start
from .result import Attempt, PlanResult, describe
from .search import search_modes
from .start import resolve_start
from .time_nlp import PlannedLaw, get_time_nlp

#: After a dense check fails: re-solves with a local buffer around each failure (how many,
#: and the buffer's width in knot spans), then with every buffer grown by these factors.
LOCAL_TIGHTENINGS = 3
LOCAL_WIDTH_SPANS = 0.6
RESOLVE_GROWTH = (3.0, 10.0)
#: With obstacles: the first re-solves only move the collision slots to the last solution.
OBSTACLE_GROWTH = (1.0, 1.0, 3.0, 10.0)
#: The straight line replaces the NLP's path when its reach margins and |type-2 index| stay
#: this far above the required values (and it is not slower): room to spare.
STRAIGHT_SLACK_MM = 2.0
STRAIGHT_SLACK_TYPE2 = 0.05
#: Rounds of the time objective's NLP, each from the last round's timed plan.
TIME_ROUNDS = 1
#: A proposal that gains less than this share is not timed (the exact law seldom gains more
#: than the NLP proposes, and timing it costs as much as a plan).
TIME_MIN_GAIN = 0.005
#: A path at most this much longer than the straight line (in pose space) counts as straight.
STRAIGHT_TOLERANCE = 0.01


class Planner:
    """Plans motions for one robot; build once, call :meth:`plan` many times (thread-safe).

    Parameters
    ----------
    robot : Robot
    options : PlanOptions
    """

    def __init__(self, robot: Robot, options: PlanOptions | None = None) -> None:
        if not isinstance(robot, Robot):
            raise InputError(f"robot must be a needleplan.Robot, got {type(robot).__name__}")
        options = PlanOptions() if options is None else options
        if not isinstance(options, PlanOptions):
            raise InputError(f"options must be a PlanOptions, got {type(options).__name__}")
        self.robot = robot
        self.options = options
        self._hubs: BuildOnce[tuple[str, float], np.ndarray] = BuildOnce(lambda key: hubs(robot, *key))

    @property
    def nlp(self) -> PathNLP:
        """The cached path NLP (built on first use)."""
        return get_nlp(self.robot, self.options.size)

    def warm_up(self, modes: tuple[str, ...] = MODES) -> None:
        """Build now what plans would build on first use: the path NLP, and per working mode
        and type-2 side the feasibility grid and the detour hubs (a planner in service pays
        this once, at start-up, instead of in its first plans); the time law's minimum-time
        NLP; with the time objective, its NLP too."""
        _ = self.nlp
        build_minimum_time_nlp()
        if self.options.objective == "time":
            get_time_nlp(self.robot, self.options.size)
        for mode in modes:
            for sign in (1.0, -1.0):
                roadmap.cached_grid(self.robot, mode, sign)
                self._hubs.get((mode, sign))

    def nlp_for(self, obstacles: PathObstacles | None) -> PathNLP:
        """The cached path NLP with the collision slots ``obstacles`` need (built on first use)."""
        if obstacles is None:
            return self.nlp
        return get_nlp(self.robot, self.options.size, obstacles.slots_per_point)

    def diagnose(self, start: np.ndarray, goal: np.ndarray, *, start_theta: np.ndarray | None = None,
                 recover: bool = False) -> EndsDiagnosis:
        """The modes in which both ends are feasible, and why the others are not (raises
        for an end that no mode can serve: out of reach or inside a reach margin).

        ``start_theta``: the start's continuous joint angles (a joint start); ``recover``:
        the start may lie inside its margins (see :mod:`.recovery`). In the robot's own
        working mode the start must be on its type-2 side (``robot.assembly``)."""
        for q, what, rec in ((start, "start", recover), (goal, "goal", False)):
            v = pose_violations(self.robot, q, what, recover=rec)
            if v:
                raise pose_refusal(v)
        a = self.robot.assembly
        return diagnose_ends(self.robot, start, goal, start_theta=start_theta, recover=recover,
                             sides={a.working_mode: a.type2_sign})

    # -----------------------------------------------------------------------------------
    def plan(self, start: PoseLike | JointState, goal: PoseLike, mode: str | None = None, *,
             initial_path: Path | None = None, guard: HalfPlaneGuard | None = None,
             obstacles: PathObstacles | None = None) -> PlanResult:
        """Plan, time and verify a motion from ``start`` to ``goal``.

        Parameters
        ----------
        start : Pose, array_like (x_mm, y_mm, phi_rad) or JointState
            A joint state (the encoders' angles, turns included) starts the trajectory at
            exactly those angles, from the pose forward kinematics gives in the working mode
            on the robot's type-2 side (:mod:`.start`).
        goal : Pose or array_like (x_mm, y_mm, phi_rad)
        mode : str or None
            Working mode such as ``"+-+"``; None: the robot's own
            (``robot.assembly.working_mode``); ``"auto"``: among the modes in which both
            ends are feasible, the one whose plan has the best objective (the result's
            ``mode_differs`` says when that is not the robot's). Modes are tried breadth
            first, one NLP solve each per pass; once one has planned, a mode whose lower
            bound cannot beat it is dropped, and so are the detour guesses of a mode whose
            feasibility grid connects nothing.
        initial_path : Path, optional
            A previous solution to warm start from (same NLP size), tried first.
        guard : HalfPlaneGuard, optional
            Keep a platform point on one side of a line over the whole motion (e.g. the
            needle tip outside the skin on the way to an insertion); both ends must already
            be on that side.
        obstacles : PathObstacles, optional
            Parts of the robot that must keep clear of obstacles over the whole motion (a
            body, keep-outs; :mod:`needleplan.collision`); both ends must already be clear.

        Returns
        -------
        PlanResult

        Raises
        ------
        InputError
            Malformed poses, joint state or mode.
        AssemblyError
            A joint start that no assembly closes, or none or several in the mode.
        UnreachableError, MarginError
            An end pose is unreachable or inside a margin (a start inside its margins is
            planned out of them unless ``options.strict_start``), or a joint starts outside
            its range (which leg, by how much).
        SingularityError
            Start and goal lie on opposite sides of a type-2 singularity in ``mode``, or the
            start is not on the robot's type-2 side.
        NoFeasibleModeError
            ``mode`` is auto and no working mode is feasible at both ends.
        CollisionError
            An end pose puts a part into an obstacle in every candidate mode.
        PlanningFailedError
            The optimiser found no feasible path (the message lists what was tried).
        DeadlineError
            A PlanningFailedError: ``options.deadline_s`` passed before any path had passed
            the dense check (after that, the deadline ends the search and the best checked
            path is returned, ``PlanResult.deadline_reached``).
        """
        t0 = time.perf_counter()
        if mode is not None and mode != "auto":
            kin.parse_mode(mode)
        first = resolve_start(self.robot, start, mode)
        if mode is None:
            mode = self.robot.assembly.working_mode if first.mode is None else first.mode
        s, g = normalise_ends(first.pose, goal)
        recover = not self.options.strict_start
        diag = self.diagnose(s, g, start_theta=first.theta_rad, recover=recover)
        if guard is not None:
            check_guard_ends(guard, s, g)
        if mode != "auto":
            side = diag.side(mode)
            if side is None:
                raise mode_refusal(diag, mode, diag.modes)
            candidates = [side]
        else:
            if not diag.feasible:
                raise mode_refusal(diag, None, [])
            candidates = list(diag.feasible)
        if obstacles is not None:
            candidates = clear_ends(self.robot, obstacles, s, g, candidates)
        req = Request(s, g, first, {c.mode: floors_at(self.robot, s, c.mode, recover) for c in candidates},
                       {c.mode: continuous_start(self.robot, s, c.mode, first) for c in candidates}, guard,
                       Deadline(self.options.deadline_s, t0), obstacles)
        if float(np.max(np.abs(g - s))) < 1e-12:
            still = max(candidates, key=lambda c: abs(c.index))
            return self._finish(req, still, np.tile(s, (self.options.size.n_ctrl, 1)), 0.0, {}, [], None, t0)
        nlp = self.nlp_for(obstacles)
        order = sorted(((nlp.cost_lower_bound(s, g, c.mode), c) for c in candidates), key=lambda x: x[0])
        attempts: list[Attempt] = []
        mode_costs: dict[str, float] = {}
        best = search_modes(order, lambda side, settled: self._solutions(req, side, initial_path, attempts,
                                                                        settled),
                            lambda side, sol: self._checked(req, side, sol, attempts), attempts, mode_costs,
                            req.deadline)
        if best is None:
            raise PlanningFailedError(f"no feasible path found in working mode(s) "
                                      f"{', '.join(c.mode for c in candidates)}; tried: {describe(attempts)}",
                                      attempts=tuple(attempts))
        sol, side, chk = best
        result = self._finish(req, side, sol.control_points, sol.cost, mode_costs, attempts, chk, t0)
        result = self._straight_if_faster(req, side, result, attempts, t0)
        if self.options.objective == "time":
            result = self._faster(req, side, result, attempts, t0)
        return replace(result, plan_ms=(time.perf_counter() - t0) * 1e3, attempts=tuple(attempts),
                       nlp_ms=sum(a.solve_ms for a in attempts))

    # -----------------------------------------------------------------------------------
    def _straight_if_faster(self, req: Request, side: ModeSide, best: PlanResult, attempts: list[Attempt],
                            t0: float) -> PlanResult:
        """The straight line instead of the NLP's path where it keeps every margin with
        room to spare (:data:`STRAIGHT_SLACK_MM`, :data:`STRAIGHT_SLACK_TYPE2` above the
        required values at every sample of the dense check, every other rule kept), the
        NLP's path is longer by more than :data:`STRAIGHT_TOLERANCE`, and it is not slower: the soft clearance and joint-motion terms of the path NLP may bend a
        short move whose straight line is clear. Only for short moves (each joint's travel
        along the line at its velocity limit within ``SHORT_MOVE_S``): timing a second path
        costs as much as the rest of a plan, and on longer moves the NLP's path is the faster
        (the reference move: benchmarks/bench_objective.py)."""
        if req.deadline.passed():
            attempts.append(req.deadline.skipped(side.mode, "straight line"))
            return best
        rho = self.robot.platform_rho_mm
        line = straight_control_points(req.start, req.goal, self.options.size.n_ctrl)
        if req.recovering(side.mode) or best.path.length_mm(rho) <= (1.0 + STRAIGHT_TOLERANCE) * \
                Path(line).length_mm(rho):
            return best                   # already (nearly) straight: nothing to gain
        th = np.unwrap(kin.joint_angles(self.robot, Path(line).evaluate(np.linspace(0.0, self.options.size.spans,
                                                                                    65)), side.mode), axis=0)
        speed = np.asarray(self.robot.limits.max_velocity_rad_s) * self.options.scaling.velocity
        if float(np.max(np.sum(np.abs(np.diff(th, axis=0)), axis=0) / speed)) > SHORT_MOVE_S:
            return best
        chk = self._check(req, side, line)
        plan = self.robot.planning
        roomy = chk.ok and float(np.min(chk.min_reach_margin_mm)) >= plan.reach_margin_mm + STRAIGHT_SLACK_MM \
            and chk.min_abs_type2 >= plan.type2_min + STRAIGHT_SLACK_TYPE2
        if roomy and req.obstacles is not None:
            roomy = not req.obstacles.path_violations(self.robot, Path(line), side.mode)
        if not roomy:
            return best
        nlp = self.nlp_for(req.obstacles)
        sp, _ = self._slots(req.obstacles, line, side.mode, 1.0)
        _, cost = nlp.evaluate(line, req.start, req.goal, np.asarray(kin.parse_mode(side.mode), dtype=float),
                               side.sign, req.guard, req.theta0[side.mode], sp)
        try:
            straight = self._finish(req, side, line, cost, best.mode_costs, attempts, chk, t0)
        except VerificationError:         # pragma: no cover - a checked path times and verifies
            return best
        faster = straight.duration_s <= best.duration_s
        attempts.append(Attempt(side.mode, "straight line", True, "kept" if faster else "slower", cost, 0, 0.0,
                                f"{straight.duration_s:.4f} s against {best.duration_s:.4f} s"))
        return straight if faster else best

    def _faster(self, req: Request, side: ModeSide, smooth: PlanResult, attempts: list[Attempt],
                t0: float) -> PlanResult:
        """The time objective: up to :data:`TIME_ROUNDS` rounds of :meth:`_time_round`, each
        from the fastest plan so far (the first from the smooth plan); the smooth plan when no
        round gives a faster one."""
        best = replace(smooth, objective="time", smooth_duration_s=smooth.duration_s, kept_smooth=True)
        for _ in range(TIME_ROUNDS):
            if best.duration_s <= 0.0:
                break
            if req.deadline.passed():
                attempts.append(req.deadline.skipped(side.mode, "time objective"))
                break
            faster = self._time_round(req, side, best, attempts, t0)
            if faster is None:
                break
            best = replace(faster, objective="time", smooth_duration_s=smooth.duration_s, kept_smooth=False)
        return best

    def _time_round(self, req: Request, side: ModeSide, warm: PlanResult, attempts: list[Attempt],
                    t0: float) -> PlanResult | None:
        """The time NLP (:mod:`.time_nlp`) from ``warm``, its path densely checked, timed by the
        minimum-time law and verified like every plan; None when a step fails or the result
        is not faster than ``warm``."""
        mode, cp = side.mode, warm.path.control_points
        sigma = np.asarray(kin.parse_mode(mode), dtype=float)
        sp, sl = self._slots(req.obstacles, cp, mode, 1.0)
        nlp = self.nlp_for(req.obstacles)
        tn = get_time_nlp(self.robot, self.options.size, 0 if req.obstacles is None else req.obstacles.slots_per_point)
        par = nlp.parameters(req.start, req.goal, sigma, side.sign, req.guard, req.theta0[mode], sp)
        sc = self.options.scaling
        sol = tn.solve(par, self._bounds(req, mode, 1.0, cp, slot_lower=sl), cp, tn.law_at_samples(warm.trajectory),
                       np.array([sc.velocity, sc.acceleration, sc.jerk]))
        attempts.append(Attempt(mode, "time objective", sol.success, sol.status, sol.lam, sol.iterations,
                                sol.solve_ms, f"proposed {sol.lam:.3f} of {warm.duration_s:.4f} s "
                                f"(violation {sol.max_violation:.2g})"))
        if not sol.success or sol.lam > 1.0 - TIME_MIN_GAIN:
            return None
        chk = self._check(req, side, sol.control_points)
        if chk.ok and req.obstacles is not None and req.obstacles.path_violations(self.robot, Path(sol.control_points),
                                                                                  mode):
            chk = replace(chk, ok=False)
        if not chk.ok:
            attempts.append(Attempt(mode, "time objective", False, "rejected", sol.lam, 0, 0.0, "dense check"))
            return None
        _, cost = nlp.evaluate(sol.control_points, req.start, req.goal, sigma, side.sign, req.guard,
                               req.theta0[mode], sp)
        planned = (PlannedLaw(warm.trajectory, sol.lam),) if self.options.scaling.is_identity else None
        try:
            timed = self._finish(req, side, sol.control_points, cost, warm.mode_costs, attempts, chk, t0,
                                 minimum_time=True, generators=planned)
        except VerificationError as e:    # pragma: no cover - a checked path times and verifies
            attempts.append(Attempt(mode, "time objective", False, "rejected", sol.lam, 0, 0.0, str(e)))
            return None
        if timed.duration_s >= warm.duration_s:
            attempts.append(Attempt(mode, "time objective", True, "slower", sol.lam, 0, 0.0,
                                    f"{timed.duration_s:.4f} s against {warm.duration_s:.4f} s"))
            return None
        return timed

    # -----------------------------------------------------------------------------------
    def _bounds(self, req: Request, mode: str, grow: float, guess: np.ndarray | None,
                ramp_spans: float = RAMP_SPANS, local: tuple[np.ndarray, np.ndarray] | None = None,
                slot_lower: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """NLP constraint bounds: margins plus buffers (from the start's floors when it
        recovers), and a step bound per knot span (``step_factor`` times the straight
        line's, or the guess's, whichever is larger)."""
        opt = self.options
        start, goal = req.start, req.goal
        w = np.array([1.0, 1.0, self.robot.platform_rho_mm])
        straight = np.abs(goal - start) * w
        spans = opt.size.spans
        step_xy = max(opt.step_factor * 3.0 * float(np.hypot(straight[0], straight[1])) / spans, 60.0)
        step_rot = max(opt.step_factor * 3.0 * float(straight[2]) / spans, 60.0)
        if guess is not None:
            gxy, grot = Path(guess).derivative_bounds(self.robot.platform_rho_mm)
            step_xy, step_rot = max(step_xy, opt.step_factor * gxy), max(step_rot, opt.step_factor * grot)
        f = req.floors[mode]
        return self.nlp_for(req.obstacles).bounds(
            self.robot.planning.reach_margin_mm, opt.reach_buffer_mm * grow, self.robot.planning.type2_min,
            opt.type2_buffer * grow, math.radians(opt.joint_buffer_deg) * grow, step_xy, step_rot,
            guard=req.guard is not None, start_theta_rad=req.theta0[mode],
            reach_floor_mm=f.reach_mm if req.recovering(mode) else None,
            type2_floor=f.type2 if req.recovering(mode) else None, ramp_spans=ramp_spans,
            extra_reach_mm=None if local is None else local[0], extra_type2=None if local is None else local[1],
            slot_lower=slot_lower)

    def _slots(self, obstacles: PathObstacles | None, control_points: np.ndarray, mode: str,
               grow: float) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Collision slot parameters and lower bounds along a path (None without obstacles)."""
        if obstacles is None:
            return None, None
        return obstacles.slot_values(self.robot, control_points, self.options.size.collocation_u(), mode,
                                     self.options.reach_buffer_mm * grow)

    def _solutions(self, req: Request, side: ModeSide, initial: Path | None, attempts: list[Attempt],
                   settled: Callable[[], bool]) -> Iterator[NLPSolution | None]:
        """One NLP solve per step over the mode's initial guesses, in their order: the
        solution when it converged (not yet densely checked), else None.

        Detours are not tried in a mode whose feasibility grid connects nothing when another
        mode has planned (``settled()``): there they are the slowest attempts and seldom
        converge, and the request has its answer."""
        sigma = kin.parse_mode(side.mode)
        opt = self.options
        guesses = initial_guesses(self.robot, req.start, req.goal, side.mode, side.sign, opt.size.n_ctrl,
                                  lambda: self._hubs.get((side.mode, side.sign)), opt.max_hubs, initial)
        nlp = self.nlp_for(req.obstacles)
        gridded = False
        for name, guess in guesses:
            gridded = gridded or name == GRID_GUESS
            if name.startswith(DETOUR_GUESS) and not gridded and settled():
                attempts.append(Attempt(side.mode, name, False, "skipped", math.nan, 0, 0.0,
                                        "no grid path in this mode, and another mode planned"))
                return
            req.deadline.check(f"the NLP in {side.mode} from {name}", attempts)
            sp, sl = self._slots(req.obstacles, guess, side.mode, 1.0)
            sol = nlp.solve(req.start, req.goal, sigma, side.sign, guess,
                            self._bounds(req, side.mode, 1.0, guess, slot_lower=sl), req.guard,
                            req.theta0[side.mode], sp)
            attempts.append(Attempt(side.mode, name, sol.success, sol.status, sol.cost, sol.iterations,
                                    sol.solve_ms, "" if sol.success else f"constraint violation {sol.max_violation:.3g}"))
            yield sol if sol.success else None

    def _check(self, req: Request, side: ModeSide, control_points: np.ndarray) -> PathCheck:
        return check_path(self.robot, Path(control_points), side.mode, side.sign, guard=req.guard,
                          start_theta_rad=req.theta0[side.mode], recover=req.recovering(side.mode))

    def _checked(self, req: Request, side: ModeSide, sol: NLPSolution,
                 attempts: list[Attempt]) -> tuple[NLPSolution, PathCheck] | None:
        """Dense check of a solution; where it fails, tighten the NLP there (a local buffer
        around each failure) and solve again from it, a few times; then with larger buffers
        everywhere (and, recovering from a start inside a margin, a shorter ramp). With
        obstacles, the collision slots move to each new solution."""
        sigma = kin.parse_mode(side.mode)
        opt = self.options
        nlp = self.nlp_for(req.obstacles)
        u_c = opt.size.collocation_u()
        local = (np.zeros(u_c.size), np.zeros(u_c.size))
        ramp = RAMP_SPANS
        growth = RESOLVE_GROWTH if req.obstacles is None else OBSTACLE_GROWTH
        steps: list[tuple[str, float]] = [("local", 1.0)] * LOCAL_TIGHTENINGS + [("global", g) for g in growth]
        k = 0
        while True:
            chk = self._check(req, side, sol.control_points)
            why, where = (chk.violations[0].message, chk.worst_u) if not chk.ok else ("", math.nan)
            if chk.ok and req.obstacles is not None:
                hits = req.obstacles.path_violations(self.robot, Path(sol.control_points), side.mode)
                why = hits[0].message if hits else ""
            if not why:
                return sol, chk
            if k == len(steps):
                return None
            attempts.append(Attempt(side.mode, "dense check", False, "rejected", sol.cost, 0, 0.0,
                                    f"{why} at u = {where:.2f}" if math.isfinite(where) else why))
            if req.recovering(side.mode) and math.isfinite(chk.worst_u):
                ramp = max(min(ramp, chk.worst_u) / 2.0, 0.25)
            req.deadline.check(f"re-solving a rejected path in {side.mode}", attempts)
            kind, grow = steps[k]
            k += 1
            if kind == "local" and not chk.ok:
                self._tighten_locally(local, chk, u_c)
                name = f"previous, tightened at u = {chk.worst_u:.2f}"
            else:
                name = f"previous with {grow:g}x buffers"
            sp, sl = self._slots(req.obstacles, sol.control_points, side.mode, grow)
            sol = nlp.solve(req.start, req.goal, sigma, side.sign, sol.control_points,
                            self._bounds(req, side.mode, grow, None, ramp, local, sl), req.guard,
                            req.theta0[side.mode], sp)
            attempts.append(Attempt(side.mode, name, sol.success, sol.status, sol.cost, sol.iterations,
                                    sol.solve_ms, ""))
            if not sol.success:
                return None

    def _tighten_locally(self, local: tuple[np.ndarray, np.ndarray], chk: PathCheck, u_c: np.ndarray) -> None:
        """Raise the NLP's margins (reach, type-2) in place around each failure of ``chk``."""
        opt = self.options
        for v, u in zip(chk.violations, chk.where_u, strict=True):
            bump = np.exp(-(((u_c - u) / LOCAL_WIDTH_SPANS) ** 2))
            if not (math.isfinite(v.amount) and math.isfinite(u)):    # e.g. out of reach
                local[0][:] += opt.reach_buffer_mm
                local[1][:] += opt.type2_buffer
            elif v.constraint == "reach_margin":
                local[0][:] += max(2.0 * v.amount, opt.reach_buffer_mm) * bump
            elif v.constraint == "type2":
                local[1][:] += max(2.0 * v.amount, opt.type2_buffer) * bump
            else:         # a joint range or a guard: larger buffers everywhere
                local[0][:] += opt.reach_buffer_mm
                local[1][:] += opt.type2_buffer

    def _finish(self, req: Request, side: ModeSide, control_points: np.ndarray, cost: float,
                mode_costs: dict[str, float], attempts: list[Attempt], chk: PathCheck | None,
                t0: float, minimum_time: bool | None = None,
                generators: Sequence[Generator] | None = None) -> PlanResult:
        """Time, verify and package a checked path (``minimum_time`` True: refine the time
        law whatever ``options.minimum_time`` says; ``generators``: the base generators
        instead of the time law's own)."""
        robot = self.robot
        path = Path(control_points)
        if chk is None:
            chk = self._check(req, side, control_points)
            if not chk.ok:  # pragma: no cover - a still path at a feasible pose always passes
                raise PlanningFailedError("; ".join(v.message for v in chk.violations))
        opt = self.options
        timing = time_parameterize(robot, path, side.mode, check_rate_hz=opt.verify_rate_hz,
                                   minimum_time=minimum_time or opt.minimum_time, start_theta_rad=req.first.theta_rad,
                                   scaling=opt.scaling, generators=generators)
        own = side.mode == robot.assembly.working_mode
        report = check_samples(robot, timing.samples, mode=side.mode, start=req.start, goal=req.goal,
                               limits_scaling=opt.scaling, recover_start=req.recovering(side.mode),
                               type2_side=robot.assembly.type2_sign if own else None,
                               start_theta_rad=req.first.theta_rad)
        if req.obstacles is not None:
            hits = req.obstacles.sample_violations(robot, timing.samples, side.mode)
            if hits:
                raise VerificationError("the planned motion fails the obstacle check: "
                                        + " ".join(v.message for v in hits), tuple(hits))
        return PlanResult(
            robot=robot, start=Pose(*req.start), goal=Pose(*req.goal), mode=side.mode, path=path,
            trajectory=timing.trajectory, cost=cost, mode_costs=mode_costs,
            min_reach_margin_mm=np.minimum(chk.min_reach_margin_mm, report.min_reach_margin_mm),
            min_type2_index=min(chk.min_abs_type2, report.min_abs_type2_index),
            path_length_mm=path.translation_length_mm(),
            plan_ms=(time.perf_counter() - t0) * 1e3, nlp_ms=sum(a.solve_ms for a in attempts),
            attempts=tuple(attempts), timing=timing.candidates, verification=report,
            robot_mode=robot.assembly.working_mode,
            recovered=tuple(req.floors[side.mode].recovering(robot)), scaling=opt.scaling,
            objective=opt.objective, smooth_duration_s=timing.trajectory.duration_s,
        )


_PLANNERS: BuildOnce[tuple[Robot, PlanOptions], Planner] = BuildOnce(lambda key: Planner(*key))


def get_planner(robot: Robot, options: PlanOptions | None = None) -> Planner:
    """The cached :class:`Planner` of (robot, options)."""
    return _PLANNERS.get((robot, options or PlanOptions()))


def plan(robot: Robot, start: PoseLike | JointState, goal: PoseLike, mode: str | None = None, *,
         options: PlanOptions | None = None, initial_path: Path | None = None,
         guard: HalfPlaneGuard | None = None, obstacles: PathObstacles | None = None) -> PlanResult:
    """Plan, time and verify a motion (see :meth:`Planner.plan`); mm and radians.

    >>> import needleplan as npl
    >>> r = npl.plan(npl.Robot.default(), npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30))
    >>> r.mode, round(r.duration_s, 2)  # doctest: +SKIP
    """
    if not isinstance(robot, Robot):
        raise InputError(f"robot must be a needleplan.Robot, got {type(robot).__name__}")
    return get_planner(robot, options).plan(start, goal, mode, initial_path=initial_path, guard=guard,
                                            obstacles=obstacles)
