"""Plan a platform motion end to end: diagnose, optimise the path, time it, verify it.

``plan(robot, start, goal, mode=None)`` is the one-call entry; :class:`Planner` is the
reusable object behind it (its NLP is built once per robot and cached). The flow:

1. the ends (:mod:`.diagnosis`): reach and margins, then the working modes in which both
   ends are feasible on one side of every type-2 singularity;
2. per candidate mode, in the order of a lower bound on the objective (a mode whose bound
   cannot beat the best checked plan is skipped): the path NLP (:mod:`.path_nlp`) from
   each initial guess (:mod:`.guesses`) until one converges, then the dense path check
   (:mod:`.path_check`), re-solved with larger buffers where it fails;
3. the best checked path is timed (:func:`needleplan.timing.time_parameterize`) and the
   timed trajectory verified independently (:func:`needleplan.verification.verify`).

A request that cannot be met raises an :class:`~needleplan.errors.InfeasibleError`
subclass that says which constraint, which leg and by how much. Units: millimetres and
radians in, seconds for time.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import kinematics as kin
from ..cache import BuildOnce
from ..collision import PathObstacles
from ..errors import (
    CollisionError,
    InputError,
    MarginError,
    PlanningFailedError,
    VerificationError,
    Violation,
)
from ..kinematics import Pose, PoseLike
from ..path import Path
from ..robot import Robot
from ..timing import time_parameterize
from ..verification import check_samples
from .diagnosis import (
    EndsDiagnosis,
    ModeSide,
    diagnose_ends,
    fmt_pose,
    mode_refusal,
    normalise_ends,
    pose_refusal,
    pose_violations,
)
from .guards import HalfPlaneGuard
from .guesses import hubs, initial_guesses
from .options import PlanOptions
from .path_check import PathCheck, check_path
from .path_nlp import NLPSolution, PathNLP, get_nlp
from .result import Attempt, PlanResult

#: Buffer growth factors of the re-solves after a dense check fails.
RESOLVE_GROWTH = (3.0, 10.0)
#: With obstacles: the first re-solves only move the collision slots to the last solution.
OBSTACLE_GROWTH = (1.0, 1.0, 3.0, 10.0)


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

    def nlp_for(self, obstacles: PathObstacles | None) -> PathNLP:
        """The cached path NLP with the collision slots ``obstacles`` need (built on first use)."""
        if obstacles is None:
            return self.nlp
        return get_nlp(self.robot, self.options.size, obstacles.slots_per_point)

    def diagnose(self, start: np.ndarray, goal: np.ndarray) -> EndsDiagnosis:
        """The modes in which both ends are feasible, and why the others are not (raises
        for an end that no mode can serve: out of reach or inside a reach margin)."""
        for q, what in ((start, "start"), (goal, "goal")):
            v = pose_violations(self.robot, q, what)
            if v:
                raise pose_refusal(v)
        return diagnose_ends(self.robot, start, goal)

    # -----------------------------------------------------------------------------------
    def plan(self, start: PoseLike, goal: PoseLike, mode: str | None = None, *,
             initial_path: Path | None = None, guard: HalfPlaneGuard | None = None,
             obstacles: PathObstacles | None = None) -> PlanResult:
        """Plan, time and verify a motion from ``start`` to ``goal``.

        Parameters
        ----------
        start, goal : Pose or array_like (x_mm, y_mm, phi_rad)
        mode : str or None
            Working mode such as ``"+-+"``; None or ``"auto"`` chooses, among the modes in
            which both ends are feasible, the one whose plan has the best objective.
        initial_path : Path, optional
            A previous solution to warm start from (same NLP size), tried first.
        guard : HalfPlaneGuard, optional
            Keep a platform point on one side of a line over the whole motion (e.g. the
            needle tip outside the skin on the way to an insertion); both ends must already
            be on that side.
        obstacles : PathObstacles, optional
            Obstacles the whole robot keeps clear of (e.g.
            :class:`needleplan.collision.SceneRules`): constraints of the path NLP,
            certified at every point of the path and checked again on the timed samples.

        Returns
        -------
        PlanResult

        Raises
        ------
        InputError
            Malformed poses or mode.
        UnreachableError, MarginError
            An end pose is unreachable or inside a margin (which leg, by how much).
        SingularityError
            Start and goal lie on opposite sides of a type-2 singularity in ``mode``.
        NoFeasibleModeError
            ``mode`` is auto and no working mode is feasible at both ends.
        PlanningFailedError
            The optimiser found no feasible path (the message lists what was tried).
        """
        t0 = time.perf_counter()
        s, g = normalise_ends(start, goal)
        if mode == "auto":
            mode = None
        if mode is not None:
            kin.parse_mode(mode)
        diag = self.diagnose(s, g)
        if guard is not None:
            _check_guard_ends(guard, s, g)
        if mode is not None:
            side = diag.side(mode)
            if side is None:
                raise mode_refusal(diag, mode, diag.modes)
            candidates = [side]
        else:
            if not diag.feasible:
                raise mode_refusal(diag, None, [])
            candidates = list(diag.feasible)
        if obstacles is not None:
            candidates = _clear_ends(self.robot, obstacles, s, g, candidates)
        if float(np.max(np.abs(g - s))) < 1e-12:
            still = max(candidates, key=lambda c: abs(c.index))
            return self._finish(s, g, still, np.tile(s, (self.options.size.n_ctrl, 1)), 0.0, {}, [], None, t0,
                                obstacles)
        nlp = self.nlp_for(obstacles)
        order = sorted(((nlp.cost_lower_bound(s, g, c.mode), c) for c in candidates), key=lambda x: x[0])
        attempts: list[Attempt] = []
        mode_costs: dict[str, float] = {}
        best: tuple[NLPSolution, ModeSide, PathCheck] | None = None
        for lb, side in order:
            if best is not None and lb >= best[0].cost:
                attempts.append(Attempt(side.mode, "-", False, "skipped", lb, 0, 0.0,
                                        f"lower bound {lb:.1f} >= best objective {best[0].cost:.1f}"))
                continue
            sol = self._solve_mode(s, g, side, initial_path, attempts, guard, obstacles)
            if sol is None:
                continue
            mode_costs[side.mode] = sol.cost
            if best is not None and sol.cost >= best[0].cost:
                continue
            checked = self._checked(s, g, side, sol, attempts, guard, obstacles)
            if checked is not None:
                best = (checked[0], side, checked[1])
                mode_costs[side.mode] = checked[0].cost
        if best is None:
            tried = "; ".join(f"{a.mode} from {a.guess}: {a.status}{' (' + a.note + ')' if a.note else ''}"
                              for a in attempts)
            raise PlanningFailedError(f"no feasible path found in working mode(s) "
                                      f"{', '.join(c.mode for c in candidates)}; tried: {tried}")
        sol, side, chk = best
        return self._finish(s, g, side, sol.control_points, sol.cost, mode_costs, attempts, chk, t0, obstacles)

    # -----------------------------------------------------------------------------------
    def _bounds(self, start: np.ndarray, goal: np.ndarray, grow: float, guess: np.ndarray | None,
                guard: HalfPlaneGuard | None, slot_lower: np.ndarray | None = None,
                nlp: PathNLP | None = None) -> tuple[np.ndarray, np.ndarray]:
        """NLP constraint bounds: margins plus buffers, and a step bound per knot span
        (``step_factor`` times the straight line's, or the guess's, whichever is larger)."""
        opt = self.options
        w = np.array([1.0, 1.0, self.robot.platform_rho_mm])
        straight = np.abs(goal - start) * w
        spans = opt.size.spans
        step_xy = max(opt.step_factor * 3.0 * float(np.hypot(straight[0], straight[1])) / spans, 60.0)
        step_rot = max(opt.step_factor * 3.0 * float(straight[2]) / spans, 60.0)
        if guess is not None:
            gxy, grot = Path(guess).derivative_bounds(self.robot.platform_rho_mm)
            step_xy, step_rot = max(step_xy, opt.step_factor * gxy), max(step_rot, opt.step_factor * grot)
        return (nlp or self.nlp).bounds(self.robot.planning.reach_margin_mm, opt.reach_buffer_mm * grow,
                                        self.robot.planning.type2_min, opt.type2_buffer * grow,
                                        math.radians(opt.joint_buffer_deg) * grow, step_xy, step_rot,
                                        guard=guard is not None, slot_lower=slot_lower)

    def _slots(self, obstacles: PathObstacles | None, control_points: np.ndarray, mode: str,
               grow: float) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Collision slot parameters and lower bounds along a path (None without obstacles)."""
        if obstacles is None:
            return None, None
        return obstacles.slot_values(self.robot, control_points, self.options.size.collocation_u(), mode,
                                     self.options.reach_buffer_mm * grow)

    def _solve_mode(self, start: np.ndarray, goal: np.ndarray, side: ModeSide, initial: Path | None,
                    attempts: list[Attempt], guard: HalfPlaneGuard | None,
                    obstacles: PathObstacles | None = None) -> NLPSolution | None:
        """The first converged NLP solution over the initial guesses (not yet densely checked)."""
        sigma = kin.parse_mode(side.mode)
        opt = self.options
        guesses = initial_guesses(self.robot, start, goal, side.mode, side.sign, opt.size.n_ctrl,
                                  self._hubs.get((side.mode, side.sign)), opt.max_hubs, initial)
        nlp = self.nlp_for(obstacles)
        for name, guess in guesses:
            sp, sl = self._slots(obstacles, guess, side.mode, 1.0)
            sol = nlp.solve(start, goal, sigma, side.sign, guess,
                            self._bounds(start, goal, 1.0, guess, guard, sl, nlp), guard, sp)
            attempts.append(Attempt(side.mode, name, sol.success, sol.status, sol.cost, sol.iterations,
                                    sol.solve_ms, "" if sol.success else f"constraint violation {sol.max_violation:.3g}"))
            if sol.success:
                return sol
        return None

    def _checked(self, start: np.ndarray, goal: np.ndarray, side: ModeSide, sol: NLPSolution,
                 attempts: list[Attempt], guard: HalfPlaneGuard | None,
                 obstacles: PathObstacles | None = None) -> tuple[NLPSolution, PathCheck] | None:
        """Dense check of a solution; on failure re-solve from it with larger buffers (and
        the collision slots moved to it)."""
        sigma = kin.parse_mode(side.mode)
        nlp = self.nlp_for(obstacles)
        for grow in (*(RESOLVE_GROWTH if obstacles is None else OBSTACLE_GROWTH), None):
            chk = check_path(self.robot, Path(sol.control_points), side.mode, side.sign, guard=guard)
            why = chk.violations[0].message if not chk.ok else ""
            if chk.ok and obstacles is not None:
                hits = obstacles.path_violations(self.robot, Path(sol.control_points), side.mode)
                why = hits[0].message if hits else ""
            if not why:
                return sol, chk
            if grow is None:
                return None
            attempts.append(Attempt(side.mode, "dense check", False, "rejected", sol.cost, 0, 0.0, why))
            sp, sl = self._slots(obstacles, sol.control_points, side.mode, grow)
            sol = nlp.solve(start, goal, sigma, side.sign, sol.control_points,
                            self._bounds(start, goal, grow, None, guard, sl, nlp), guard, sp)
            attempts.append(Attempt(side.mode, f"previous with {grow:g}x buffers", sol.success, sol.status,
                                    sol.cost, sol.iterations, sol.solve_ms, ""))
            if not sol.success:
                return None
        return None

    def _finish(self, s: np.ndarray, g: np.ndarray, side: ModeSide, control_points: np.ndarray, cost: float,
                mode_costs: dict[str, float], attempts: list[Attempt], chk: PathCheck | None,
                t0: float, obstacles: PathObstacles | None = None) -> PlanResult:
        """Time, verify and package a checked path."""
        robot = self.robot
        path = Path(control_points)
        if chk is None:
            chk = check_path(robot, path, side.mode, side.sign)
            if not chk.ok:  # pragma: no cover - a still path at a feasible pose always passes
                raise PlanningFailedError("; ".join(v.message for v in chk.violations))
        timing = time_parameterize(robot, path, side.mode, check_rate_hz=self.options.verify_rate_hz,
                                   minimum_time=self.options.minimum_time)
        report = check_samples(robot, timing.samples, mode=side.mode, start=s, goal=g)
        if obstacles is not None:
            hits = obstacles.sample_violations(robot, timing.samples, side.mode)
            if hits:
                raise VerificationError("the planned motion fails the obstacle check: "
                                        + " ".join(v.message for v in hits), tuple(hits))
        return PlanResult(
            robot=robot, start=Pose(*s), goal=Pose(*g), mode=side.mode, path=path, trajectory=timing.trajectory,
            cost=cost, mode_costs=mode_costs,
            min_reach_margin_mm=np.minimum(chk.min_reach_margin_mm, report.min_reach_margin_mm),
            min_type2_index=min(chk.min_abs_type2, report.min_abs_type2_index),
            path_length_mm=path.translation_length_mm(),
            plan_ms=(time.perf_counter() - t0) * 1e3, nlp_ms=sum(a.solve_ms for a in attempts),
            attempts=tuple(attempts), timing=timing.candidates, verification=report,
        )


def _check_guard_ends(guard: HalfPlaneGuard, s: np.ndarray, g: np.ndarray) -> None:
    for q, what in ((s, "start"), (g, "goal")):
        side = float(guard.side_mm(q))
        if side < -1e-9:
            msg = f"{what} {fmt_pose(q)}: the guarded point is beyond {guard.name} by {-side:.3f} mm"
            raise MarginError(msg, (Violation("guard", msg, None, -side, "mm"),))


def _clear_ends(robot: Robot, obstacles: PathObstacles, s: np.ndarray, g: np.ndarray,
                candidates: list[ModeSide]) -> list[ModeSide]:
    """The candidate modes whose end poses keep clear of the obstacles (raises when none do)."""
    clear, why = [], []
    for side in candidates:
        v = obstacles.end_violations(robot, s, g, side.mode)
        if v:
            why += v
        else:
            clear.append(side)
    if not clear:
        raise CollisionError("; ".join(x.message for x in why), tuple(why))
    return clear


_PLANNERS: BuildOnce[tuple[Robot, PlanOptions], Planner] = BuildOnce(lambda key: Planner(*key))


def get_planner(robot: Robot, options: PlanOptions | None = None) -> Planner:
    """The cached :class:`Planner` of (robot, options)."""
    return _PLANNERS.get((robot, options or PlanOptions()))


def plan(robot: Robot, start: PoseLike, goal: PoseLike, mode: str | None = None, *,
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
