"""Plan a platform motion end to end: diagnose, optimise the path, time it, verify it.

``plan(robot, start, goal, mode=None)`` is the one-call entry; :class:`Planner` is the
reusable object behind it (its NLP is built once per robot and cached, see
:mod:`needleplan.nlp`). Units: millimetres and radians in, seconds for time.

What a returned plan guarantees (checked with the numpy kinematics, never the NLP):

* the working mode never changes and every leg keeps its reach margin, at every point of
  the path, not only at samples (:func:`check_path` bounds the motion between its dense
  samples);
* the type-2 index keeps the start's sign with ``|index| >= type2_min``;
* joint position, velocity, acceleration and jerk limits hold;
* the trajectory starts at ``start`` and ends at ``goal`` at rest.

A request that cannot be met raises an :class:`~needleplan.errors.InfeasibleError`
subclass that says which constraint, which leg and by how much.

Orientation: poses that differ by whole turns are the same pose. The start's rotation is
taken into (-180, 180] deg and the goal's is the equivalent angle nearest to it, so the
platform always turns the short way.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import kinematics as kin
from . import roadmap
from .cache import BuildOnce
from .errors import (
    InputError,
    MarginError,
    NoFeasibleModeError,
    PlanningFailedError,
    SingularityError,
    UnreachableError,
    Violation,
)
from .kinematics import MODES, Pose
from .nlp import NLPSize, NLPSolution, PathNLP, get_nlp
from .path import Path, polyline_control_points, straight_control_points
from .robot import Robot
from .samples import Samples
from .timing import Trajectory, timed_samples
from .verification import VerificationReport, check_samples

#: An end pose must clear its margins by this much: the dense path check certifies every point
#: between samples with a Lipschitz bound, which cannot certify a path that leaves a pose
#: lying exactly on a margin (a motion along the boundary would dip by rounding).
END_SLACK_MM = 0.01
END_SLACK_TYPE2 = 1e-4


@dataclass(frozen=True)
class PlanOptions:
    """Tuning of the planner (the defaults are what the benchmarks measure).

    Attributes
    ----------
    size : NLPSize
        Control points and collocation density of the NLP.
    reach_buffer_mm, type2_buffer, joint_buffer_deg : float
        Extra margin the NLP keeps at its collocation points, tapering to zero at the
        ends, so that the dense check between them usually passes first time.
    max_hubs : int
        Detour initial guesses tried after the straight line fails.
    verify_rate_hz : float
        Sampling rate of the final independent verification (>= 1000).
    step_factor : float
        Each knot span may move at most this many times the straight line's span.
    minimum_time : bool or None
        Time the path by the minimum-time NLP (True; rescaled ruckig sections where it fails
        or is not faster), by rescaled ruckig sections (False), or by the NLP for short moves
        only (None; see :func:`needleplan.timing.time_parameterize`).
    """

    size: NLPSize = NLPSize()
    reach_buffer_mm: float = 1.0
    type2_buffer: float = 0.03
    joint_buffer_deg: float = 0.5
    max_hubs: int = 4
    verify_rate_hz: float = 1000.0
    step_factor: float = 3.0
    minimum_time: bool | None = None

    def __post_init__(self) -> None:
        if not (self.minimum_time is None or isinstance(self.minimum_time, bool)):
            raise InputError(f"minimum_time must be True, False or None, got {self.minimum_time!r}")


@dataclass(frozen=True)
class Attempt:
    """One NLP solve: which mode, which initial guess, and how it went."""

    mode: str
    guess: str
    success: bool
    status: str
    cost: float
    iterations: int
    solve_ms: float
    note: str = ""


@dataclass(frozen=True)
class PathCheck:
    """Dense check of a path (every point, via a bound on the motion between samples).

    Attributes
    ----------
    ok : bool
    min_reach_margin_mm : ndarray, shape (3,)
    min_abs_type2 : float
    violations : tuple of Violation
    samples : int
    """

    ok: bool
    min_reach_margin_mm: np.ndarray
    min_abs_type2: float
    violations: tuple[Violation, ...]
    samples: int


@dataclass(frozen=True)
class HalfPlane:
    """A half-plane the needle tip must not leave: ``n . tip >= c`` (base frame, mm).

    Attributes
    ----------
    normal : (nx, ny)
        Unit normal pointing to the allowed side.
    offset_mm : float
    name : str
        How messages call its boundary, e.g. "the skin line".
    """

    normal: tuple[float, float]
    offset_mm: float
    name: str = "the skin line"

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float)
        if n.shape != (2,) or not np.all(np.isfinite(n)) or not math.isfinite(self.offset_mm) \
                or float(np.hypot(*n)) < 1e-12:
            raise InputError(f"half-plane needs a finite non-zero normal and offset, got {self.normal}, "
                             f"{self.offset_mm}")
        k = float(np.hypot(*n))
        object.__setattr__(self, "normal", (float(n[0] / k), float(n[1] / k)))
        object.__setattr__(self, "offset_mm", float(self.offset_mm) / k)

    def side_mm(self, robot: Robot, poses: np.ndarray) -> np.ndarray:
        """Signed distance of the needle tip from the boundary (positive: allowed), shape (...)."""
        q = np.asarray(poses, dtype=float)
        c, s = np.cos(q[..., 2]), np.sin(q[..., 2])
        tx, ty = kin.platform_point(q[..., 0], q[..., 1], c, s, robot.needle.tip_mm[0], robot.needle.tip_mm[1])
        return self.normal[0] * tx + self.normal[1] * ty - self.offset_mm

    @property
    def parameters(self) -> tuple[float, float, float]:
        return (self.normal[0], self.normal[1], self.offset_mm)


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A verified plan.

    Attributes
    ----------
    robot : Robot
    start, goal : Pose
        As planned (the goal's rotation is the equivalent nearest the start's).
    mode : str
        Working mode kept throughout, e.g. ``"+-+"``.
    path : Path
        The platform path (B-spline control points, shape (n, 3)).
    trajectory : Trajectory
        Timed motion; ``trajectory.sample(t)`` gives poses and joint states.
    cost : float
        NLP objective of the chosen path (mm**2, see :mod:`needleplan.nlp`).
    mode_costs : dict of str to float
        Objective per working mode that was solved (modes skipped by the lower bound and
        failed modes are absent; see ``attempts``).
    min_reach_margin_mm : ndarray, shape (3,)
        Smallest reach margin of each leg over the path, mm.
    min_type2_index : float
        Smallest |type-2 index| over the path.
    path_length_mm : float
        Length travelled by the platform centre, mm.
    plan_ms, nlp_ms : float
        Wall time of the whole plan and of the NLP solves in it, ms.
    attempts : tuple of Attempt
        Every NLP solve, in order.
    verification : VerificationReport
        The independent check of the 1 kHz sampled trajectory.
    """

    robot: Robot
    start: Pose
    goal: Pose
    mode: str
    path: Path
    trajectory: Trajectory
    cost: float
    mode_costs: dict[str, float]
    min_reach_margin_mm: np.ndarray
    min_type2_index: float
    path_length_mm: float
    plan_ms: float
    nlp_ms: float
    attempts: tuple[Attempt, ...]
    verification: VerificationReport

    @property
    def duration_s(self) -> float:
        """Duration of the motion, s."""
        return self.trajectory.duration_s

    def sample(self, t_s: Any) -> Samples:
        """Trajectory samples at times ``t_s`` (s); see :meth:`Trajectory.sample`."""
        return self.trajectory.sample(np.asarray(t_s, dtype=float))

    def sample_rate(self, rate_hz: float) -> Samples:
        """Samples at ``rate_hz`` from 0 to the end time (last sample exactly at the end)."""
        return self.trajectory.sample_rate(rate_hz)


# ---------------------------------------------------------------------------------------
# Pose diagnosis (before any optimisation)
# ---------------------------------------------------------------------------------------
def _fmt_pose(q: np.ndarray) -> str:
    return f"({q[0]:.6g}, {q[1]:.6g}, {math.degrees(q[2]):.6g} deg)"


def normalise_ends(start: Any, goal: Any) -> tuple[np.ndarray, np.ndarray]:
    """Start rotation into (-pi, pi]; goal rotation to its equivalent nearest the start."""
    s = kin.as_pose(start, "start").copy()
    g = kin.as_pose(goal, "goal").copy()
    s[2] = math.remainder(s[2], 2 * math.pi)
    if s[2] <= -math.pi:
        s[2] = math.pi
    g[2] = s[2] + math.remainder(g[2] - s[2], 2 * math.pi)
    return s, g


def pose_violations(robot: Robot, q: np.ndarray, what: str, mode: str | None) -> list[Violation]:
    """Why a single pose cannot be a plan's end: reach, margins, type-2, joint limits.

    ``mode=None`` checks only what does not depend on the working mode.
    """
    out: list[Violation] = []
    for leg, kind, by in kin.unreachable_legs(robot, q):
        out.append(Violation("reach", f"{what} {_fmt_pose(q)}: leg {leg} cannot reach, {kind} by {by:.3f} mm",
                             leg, by, "mm"))
    if out:
        return out
    need = robot.planning.reach_margin_mm
    margins = kin.reach_margins(robot, q)
    for i in range(3):
        if margins[i] < need:
            out.append(Violation(
                "reach_margin",
                f"{what} {_fmt_pose(q)}: leg {i + 1} reach margin {margins[i]:.3f} mm is below "
                f"{need:g} mm (short by {need - margins[i]:.3f} mm): too near the edge of its reach",
                i + 1, float(need - margins[i]), "mm"))
        elif margins[i] < need + END_SLACK_MM:
            out.append(Violation(
                "reach_margin",
                f"{what} {_fmt_pose(q)}: leg {i + 1} reach margin {margins[i]:.4f} mm is within "
                f"{END_SLACK_MM:g} mm of its {need:g} mm margin: too close to certify a motion from it "
                f"(move it {need + END_SLACK_MM - margins[i]:.4f} mm further in)",
                i + 1, float(need + END_SLACK_MM - margins[i]), "mm"))
    if out or mode is None:
        return out
    return mode_violations(robot, q, what, mode)


def mode_violations(robot: Robot, q: np.ndarray, what: str, mode: str,
                    type2_index: float | None = None) -> list[Violation]:
    """The mode-dependent part of :func:`pose_violations`, for a pose that passed the rest:
    the type-2 bound and the joint position limits. ``type2_index``: the pose's index in
    ``mode`` when the caller has it already."""
    out: list[Violation] = []
    idx = float(kin.type2_index(robot, q, mode)) if type2_index is None else float(type2_index)
    tmin = robot.planning.type2_min
    if abs(idx) < tmin + END_SLACK_TYPE2:
        out.append(Violation(
            "type2",
            f"{what} {_fmt_pose(q)}: type-2 index {idx:+.4f} in working mode {mode} is below "
            f"{tmin:g} in size (short by {tmin - abs(idx):.4f}): too near a parallel singularity"
            if abs(idx) < tmin else
            f"{what} {_fmt_pose(q)}: type-2 index {idx:+.6f} in working mode {mode} is within "
            f"{END_SLACK_TYPE2:g} of its bound {tmin:g}: too close to certify a motion from it",
            None, tmin + END_SLACK_TYPE2 - abs(idx), ""))
    lim = robot.limits
    if lim.has_position_limits:
        assert lim.position_min_rad is not None and lim.position_max_rad is not None
        th = kin.joint_angles(robot, q, mode)
        for i in range(3):
            lo, hi = lim.position_min_rad[i], lim.position_max_rad[i]
            over = max(lo - th[i], th[i] - hi)
            if over > 0:
                out.append(Violation(
                    "joint_position",
                    f"{what} {_fmt_pose(q)}: joint {i + 1} at {math.degrees(th[i]):.3f} deg in mode {mode} is "
                    f"outside [{math.degrees(lo):g}, {math.degrees(hi):g}] deg by {math.degrees(over):.3f} deg",
                    i + 1, math.degrees(over), "deg"))
    return out


def check_path(robot: Robot, path: Path, mode: str, type2_sign: float,
               travel_per_sample_mm: float = 0.05, tip_half_plane: HalfPlane | None = None) -> PathCheck:
    """Check every point of a path, not only samples of it.

    The path is sampled so densely that no platform point moves more than
    ``travel_per_sample_mm`` between samples: the curve's speed is bounded by its
    derivative control points (:meth:`Path.derivative_bounds`), and platform point i moves
    at most ``|dp| + r_i |dphi|``. A leg's reach margin changes at most as fast as its
    platform point moves (it is a distance), so on an interval between samples k and k+1
    it is at least ``(m_k + m_k+1 - travel) / 2``; that is what is checked. The type-2
    index and the joint angles get the same treatment with their rates of change estimated
    from the samples (doubled). A leg that keeps a positive margin cannot change branch.
    """
    vxy, vrot = path.derivative_bounds(robot.platform_rho_mm)
    r_max = float(np.max(np.linalg.norm(robot.platform_xy, axis=1)))
    speed = vxy + vrot * r_max / robot.platform_rho_mm               # mm per unit u, bound
    n = int(min(max(math.ceil(path.spans * speed / travel_per_sample_mm), 64), 200_000))
    u = np.linspace(0.0, path.spans, n + 1)
    step = speed * path.spans / n                                     # mm per sample, bound
    q = path.evaluate(u)
    margins = kin.reach_margins(robot, q)                             # (G, 3)
    need = robot.planning.reach_margin_mm
    interval = 0.5 * (margins[1:] + margins[:-1] - step)
    bad: list[Violation] = []
    for i in range(3):
        worst = float(np.min(interval[:, i]))
        if worst < need - 1e-9:
            bad.append(Violation("reach_margin", f"path: leg {i + 1} reach margin can drop to {worst:.3f} mm "
                                 f"(below {need:g} mm by {need - worst:.3f} mm)", i + 1, need - worst, "mm"))
    idx = kin.type2_index(robot, q, mode) * type2_sign
    rate = 2.0 * float(np.max(np.abs(np.diff(idx)), initial=0.0))
    t2_interval = 0.5 * (idx[1:] + idx[:-1] - rate)
    tmin = robot.planning.type2_min
    worst_t2 = float(np.min(t2_interval)) if t2_interval.size else float(idx[0])
    if not np.all(np.isfinite(idx)) or worst_t2 < tmin - 1e-12:
        bad.append(Violation("type2", f"path: type-2 index can drop to {worst_t2:.4f} (below {tmin:g})",
                             None, tmin - worst_t2, ""))
    lim = robot.limits
    if lim.has_position_limits:
        assert lim.position_min_rad is not None and lim.position_max_rad is not None
        th = np.unwrap(kin.joint_angles(robot, q, mode), axis=0)
        d = 2.0 * np.max(np.abs(np.diff(th, axis=0)), axis=0, initial=0.0)
        for i in range(3):
            lo, hi = lim.position_min_rad[i], lim.position_max_rad[i]
            over = float(max(np.max(lo - th[:, i]), np.max(th[:, i] - hi)) + d[i] / 2)
            if over > 1e-12:
                bad.append(Violation("joint_position", f"path: joint {i + 1} can leave its range by "
                                     f"{math.degrees(over):.4f} deg", i + 1, math.degrees(over), "deg"))
    if tip_half_plane is not None:
        # the tip moves at most |dp| + |tip| |dphi| per unit u: the same interval bound
        tip = np.asarray(robot.needle.tip_mm)
        tip_step = (vxy + vrot * float(np.hypot(*tip)) / robot.platform_rho_mm) * path.spans / n
        side = tip_half_plane.side_mm(robot, q)
        worst_tip = float(np.min(0.5 * (side[1:] + side[:-1] - tip_step), initial=float(side[0])))
        if worst_tip < -1e-9:
            bad.append(Violation("needle_tip", f"path: the needle tip can cross {tip_half_plane.name} by "
                                 f"{-worst_tip:.3f} mm", None, -worst_tip, "mm"))
    return PathCheck(not bad, np.min(margins, axis=0), float(np.min(np.abs(idx))), tuple(bad), n + 1)


# ---------------------------------------------------------------------------------------
# Detour hubs: well-conditioned poses per working mode, for initial guesses
# ---------------------------------------------------------------------------------------
def _hubs(robot: Robot, mode: str, sign: float) -> np.ndarray:
    """Up to 8 spread-out poses with the best clearance in ``mode`` on ``sign``'s side."""
    b = robot.base_xy
    span = float(np.max(np.linalg.norm(b - b.mean(axis=0), axis=1)))
    c = b.mean(axis=0)
    xs = np.linspace(-0.6 * span, 0.6 * span, 25) + c[0]
    ys = np.linspace(-0.6 * span, 0.6 * span, 25) + c[1]
    ph = np.radians(np.arange(-60.0, 61.0, 10.0))
    grid = np.stack(np.meshgrid(xs, ys, ph, indexing="ij"), axis=-1).reshape(-1, 3)
    m = np.min(kin.reach_margins(robot, grid), axis=1) - robot.planning.reach_margin_mm
    with np.errstate(invalid="ignore"):
        t2 = sign * kin.type2_index(robot, grid, mode) - robot.planning.type2_min
    score = np.minimum(m, 50.0 * t2)
    ok = np.isfinite(score) & (score > 0)
    cand, sc = grid[ok], score[ok]
    order = np.argsort(-sc)
    chosen: list[np.ndarray] = []
    for k in order:
        p = cand[k]
        if all(np.hypot(*(p[:2] - o[:2])) > 0.25 * span for o in chosen):
            chosen.append(p)
        if len(chosen) >= 8:
            break
    return np.array(chosen).reshape(-1, 3)


class Planner:
    """Plans motions for one robot; build once, call :meth:`plan` many times (thread-safe).

    Parameters
    ----------
    robot : Robot
    options : PlanOptions
    """

    def __init__(self, robot: Robot, options: PlanOptions = PlanOptions()) -> None:
        if not isinstance(robot, Robot):
            raise InputError(f"robot must be a needleplan.Robot, got {type(robot).__name__}")
        self.robot = robot
        self.options = options
        self._hubs: BuildOnce[tuple[str, float], np.ndarray] = BuildOnce(lambda key: _hubs(robot, *key))

    @property
    def nlp(self) -> PathNLP:
        """The cached NLP (built on first use)."""
        return get_nlp(self.robot, self.options.size)

    def hubs(self, mode: str, sign: float) -> np.ndarray:
        """Well-conditioned detour poses of ``mode`` on ``sign``'s side (built once)."""
        return self._hubs.get((mode, float(sign)))

    # -----------------------------------------------------------------------------------
    def feasible_modes(self, start: np.ndarray, goal: np.ndarray) -> tuple[list[str], dict[str, str]]:
        """Modes in which both ends are feasible on one side of every type-2 singularity,
        and the reason for each mode that is not."""
        ok: list[str] = []
        why: dict[str, str] = {}
        ends = ((start, "start"), (goal, "goal"))
        common = [v for q, what in ends for v in pose_violations(self.robot, q, what, None)]
        if common:
            return [], {m: common[0].message for m in MODES}
        idx = kin.type2_indices(self.robot, np.stack([start, goal]))          # (2, 8)
        for k, mode in enumerate(MODES):
            i0, i1 = float(idx[0, k]), float(idx[1, k])
            v = [x for (q, what), i in zip(ends, (i0, i1), strict=True)
                 for x in mode_violations(self.robot, q, what, mode, i)]
            if v:
                why[mode] = v[0].message
                continue
            if i0 * i1 < 0:
                why[mode] = _opposite_sides_message(mode, i0, i1)
                continue
            ok.append(mode)
        return ok, why

    def _guesses(self, start: np.ndarray, goal: np.ndarray, mode: str, sign: float,
                 initial: Path | None) -> Iterator[tuple[str, np.ndarray]]:
        """Initial guesses in the order they are tried (made only when needed).

        A given previous solution comes first. The straight line comes next when it is
        nearly feasible; when it crosses a type-2 singularity or leaves the reach by more
        than a few mm, a shortest path over the feasibility grid (:mod:`needleplan.roadmap`)
        goes first instead. Detours via well-conditioned hub poses come last.
        """
        n = self.options.size.n_ctrl
        if initial is not None and initial.control_points.shape[0] == n:
            q = initial.control_points.copy()
            g = np.linspace(0.0, 1.0, n)[:, None]
            yield "previous solution", q + (1 - g) * (start - q[0]) + g * (goal - q[-1])
        straight = straight_control_points(start, goal, n)
        line = check_path(self.robot, Path(straight), mode, sign, travel_per_sample_mm=1.0)
        nearly = all(v.constraint == "reach_margin" and v.amount < 5.0 for v in line.violations)
        if nearly:
            yield "straight line", straight
        grid = roadmap.grid_path(roadmap.cached_grid(self.robot, mode, sign), start, goal)
        if grid is not None:
            yield "grid search", polyline_control_points(grid, n)
        if not nearly:
            yield "straight line", straight
        hubs = self.hubs(mode, sign)
        if hubs.size:
            w = np.array([1.0, 1.0, self.robot.platform_rho_mm])
            detour = np.linalg.norm((hubs - start) * w, axis=1) + np.linalg.norm((goal - hubs) * w, axis=1)
            for k in np.argsort(detour)[: self.options.max_hubs]:
                h = hubs[k]
                yield (f"detour via ({h[0]:.0f}, {h[1]:.0f}, {math.degrees(h[2]):.0f} deg)",
                       polyline_control_points(np.stack([start, h, goal]), n))

    def _bounds(self, start: np.ndarray, goal: np.ndarray, grow: float,
                guess: np.ndarray | None = None, plane: HalfPlane | None = None) -> tuple[np.ndarray, np.ndarray]:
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
        return self.nlp.bounds(self.robot.planning.reach_margin_mm, opt.reach_buffer_mm * grow,
                               self.robot.planning.type2_min, opt.type2_buffer * grow,
                               math.radians(opt.joint_buffer_deg) * grow, step_xy, step_rot,
                               tip_half_plane=plane is not None)

    def _solve_mode(self, start: np.ndarray, goal: np.ndarray, mode: str,
                    initial: Path | None, attempts: list[Attempt],
                    plane: HalfPlane | None = None) -> NLPSolution | None:
        """First converged NLP solution over the initial guesses (not yet densely checked)."""
        sigma = kin.parse_mode(mode)
        sign = float(np.sign(kin.type2_index(self.robot, start, mode)))
        for guess_name, guess in self._guesses(start, goal, mode, sign, initial):
            sol = self.nlp.solve(start, goal, sigma, sign, guess, self._bounds(start, goal, 1.0, guess, plane),
                                 _plane_parameters(plane))
            attempts.append(Attempt(mode, guess_name, sol.success, sol.status, sol.cost, sol.iterations,
                                    sol.solve_ms, "" if sol.success else
                                    f"constraint violation {sol.max_violation:.3g}"))
            if sol.success:
                return sol
        return None

    def _checked(self, start: np.ndarray, goal: np.ndarray, mode: str, sol: NLPSolution,
                 attempts: list[Attempt], plane: HalfPlane | None = None) -> tuple[NLPSolution, PathCheck] | None:
        """Dense check of a solution; on failure re-solve from it with larger buffers."""
        sigma = kin.parse_mode(mode)
        sign = float(np.sign(kin.type2_index(self.robot, start, mode)))
        for grow in (3.0, 10.0):
            chk = check_path(self.robot, Path(sol.control_points), mode, sign, tip_half_plane=plane)
            if chk.ok:
                return sol, chk
            attempts.append(Attempt(mode, "dense check", False, "rejected", sol.cost, 0, 0.0,
                                    chk.violations[0].message))
            sol = self.nlp.solve(start, goal, sigma, sign, sol.control_points,
                                 self._bounds(start, goal, grow, None, plane), _plane_parameters(plane))
            attempts.append(Attempt(mode, f"previous with {grow:g}x buffers", sol.success, sol.status, sol.cost,
                                    sol.iterations, sol.solve_ms, ""))
            if not sol.success:
                return None
        chk = check_path(self.robot, Path(sol.control_points), mode, sign, tip_half_plane=plane)
        return (sol, chk) if chk.ok else None

    # -----------------------------------------------------------------------------------
    def plan(self, start: Any, goal: Any, mode: str | None = None, *,
             initial_path: Path | None = None, tip_half_plane: HalfPlane | None = None) -> PlanResult:
        """Plan, time and verify a motion from ``start`` to ``goal``.

        Parameters
        ----------
        start, goal : Pose or array_like (x_mm, y_mm, phi_rad)
        mode : str or None
            Working mode such as ``"+-+"``; None or ``"auto"`` chooses, among the modes in
            which both ends are feasible, the one whose plan has the best objective.
        initial_path : Path, optional
            A previous solution to warm start from (same NLP size), tried first.
        tip_half_plane : HalfPlane, optional
            Keep the needle tip on one side of a line over the whole motion (e.g. outside
            the skin on the way to an insertion); both ends must already be on that side.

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
        robot = self.robot
        s, g = normalise_ends(start, goal)
        if mode == "auto":
            mode = None
        if mode is not None:
            kin.parse_mode(mode)
        # mode-independent checks first: they name the leg and the distance
        for q, what in ((s, "start"), (g, "goal")):
            v = pose_violations(robot, q, what, None)
            if v:
                cls = UnreachableError if v[0].constraint == "reach" else MarginError
                raise cls("; ".join(x.message for x in v), tuple(v))
        if tip_half_plane is not None:
            for q, what in ((s, "start"), (g, "goal")):
                side = float(tip_half_plane.side_mm(robot, q))
                if side < -1e-9:
                    msg = (f"{what} {_fmt_pose(q)}: the needle tip is beyond {tip_half_plane.name} by "
                           f"{-side:.3f} mm")
                    raise MarginError(msg, (Violation("needle_tip", msg, None, -side, "mm"),))
        if mode is not None:
            i0 = float(kin.type2_index(robot, s, mode))
            i1 = float(kin.type2_index(robot, g, mode))
            v = mode_violations(robot, s, "start", mode, i0) + mode_violations(robot, g, "goal", mode, i1)
            if v or i0 * i1 < 0:
                others, _ = self.feasible_modes(s, g)
                hint = f" Working modes in which both ends are feasible: {', '.join(others)}." if others else \
                    " No working mode has both ends feasible."
                if v:
                    raise MarginError("; ".join(x.message for x in v) + "." + hint, tuple(v))
                raise SingularityError(_opposite_sides_message(mode, i0, i1) + hint,
                                       (Violation("type2_side", _opposite_sides_message(mode, i0, i1)),))
            candidates = [mode]
        else:
            candidates, why = self.feasible_modes(s, g)
            if not candidates:
                msg = "no working mode is feasible at both start and goal: " + \
                    "; ".join(f"{m}: {r}" for m, r in why.items())
                raise NoFeasibleModeError(msg, tuple(Violation("mode", f"{m}: {r}") for m, r in why.items()))
        if float(np.max(np.abs(g - s))) < 1e-12:
            candidates = [max(candidates, key=lambda m: abs(float(kin.type2_index(robot, s, m))))]
            return self._finish(s, g, candidates[0], np.tile(s, (self.options.size.n_ctrl, 1)), 0.0, {},
                                [], None, t0)
        nlp = self.nlp
        bounds_lb = sorted((nlp.cost_lower_bound(s, g, m), m) for m in candidates)
        attempts: list[Attempt] = []
        solved: list[tuple[float, str, NLPSolution]] = []
        for lb, m in bounds_lb:
            best_cost = min((c for c, _, _ in solved), default=math.inf)
            if lb >= best_cost:
                attempts.append(Attempt(m, "-", False, "skipped", lb, 0, 0.0,
                                        f"lower bound {lb:.1f} >= best objective {best_cost:.1f}"))
                continue
            sol = self._solve_mode(s, g, m, initial_path, attempts, tip_half_plane)
            if sol is not None:
                solved.append((sol.cost, m, sol))
        best: tuple[float, str, NLPSolution, PathCheck] | None = None
        for _, m, sol in sorted(solved, key=lambda item: item[0]):
            checked = self._checked(s, g, m, sol, attempts, tip_half_plane)
            if checked is not None:
                best = (checked[0].cost, m, checked[0], checked[1])
                break
        if best is None:
            # every solved mode failed its dense check: the modes skipped by their lower
            # bound may still work
            solved_modes = {m for _, m, _ in solved}
            for _, m in bounds_lb:
                if m in solved_modes:
                    continue
                sol = self._solve_mode(s, g, m, initial_path, attempts, tip_half_plane)
                if sol is None:
                    continue
                solved.append((sol.cost, m, sol))
                checked = self._checked(s, g, m, sol, attempts, tip_half_plane)
                if checked is not None:
                    best = (checked[0].cost, m, checked[0], checked[1])
                    break
        mode_costs = {m: c for c, m, _ in solved}
        if best is None:
            tried = "; ".join(f"{a.mode} from {a.guess}: {a.status}{' (' + a.note + ')' if a.note else ''}"
                              for a in attempts)
            raise PlanningFailedError(f"no feasible path found in working mode(s) {', '.join(candidates)}; "
                                      f"tried: {tried}")
        cost, m, sol, chk = best
        return self._finish(s, g, m, sol.control_points, cost, mode_costs, attempts, chk, t0)

    def _finish(self, s: np.ndarray, g: np.ndarray, mode: str, control_points: np.ndarray, cost: float,
                mode_costs: dict[str, float], attempts: list[Attempt], chk: PathCheck | None,
                t0: float) -> PlanResult:
        """Time, verify and package a checked path."""
        robot = self.robot
        path = Path(control_points)
        if chk is None:
            chk = check_path(robot, path, mode, float(np.sign(kin.type2_index(robot, s, mode))))
            if not chk.ok:  # pragma: no cover - a still path at a feasible pose always passes
                raise PlanningFailedError("; ".join(v.message for v in chk.violations))
        traj, smp = timed_samples(robot, path, mode, check_rate_hz=max(self.options.verify_rate_hz, 1000.0),
                                  minimum_time=self.options.minimum_time)
        report = check_samples(robot, smp, mode=mode, start=s, goal=g)
        return PlanResult(
            robot=robot, start=Pose(*s), goal=Pose(*g), mode=mode, path=path, trajectory=traj,
            cost=cost, mode_costs=mode_costs,
            min_reach_margin_mm=np.minimum(chk.min_reach_margin_mm, report.min_reach_margin_mm),
            min_type2_index=min(chk.min_abs_type2, report.min_abs_type2_index),
            path_length_mm=path.translation_length_mm(),
            plan_ms=(time.perf_counter() - t0) * 1e3, nlp_ms=sum(a.solve_ms for a in attempts),
            attempts=tuple(attempts), verification=report,
        )


def _plane_parameters(plane: HalfPlane | None) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0) if plane is None else plane.parameters


def _opposite_sides_message(mode: str, i0: float, i1: float) -> str:
    return (f"start and goal are on opposite sides of a type-2 singularity in working mode {mode} "
            f"(type-2 index {i0:+.4f} at the start, {i1:+.4f} at the goal): no continuous motion "
            f"exists between them in this mode.")


_PLANNERS: BuildOnce[tuple[Robot, PlanOptions], Planner] = BuildOnce(lambda key: Planner(*key))


def get_planner(robot: Robot, options: PlanOptions = PlanOptions()) -> Planner:
    """The cached :class:`Planner` of (robot, options)."""
    return _PLANNERS.get((robot, options))


def plan(robot: Robot, start: Any, goal: Any, mode: str | None = None, *,
         options: PlanOptions | None = None, initial_path: Path | None = None,
         tip_half_plane: HalfPlane | None = None) -> PlanResult:
    """Plan, time and verify a motion (see :meth:`Planner.plan`); mm and radians.

    >>> import needleplan as npl
    >>> r = npl.plan(npl.Robot.default(), npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30))
    >>> r.mode, round(r.duration_s, 2)  # doctest: +SKIP
    """
    return get_planner(robot, options or PlanOptions()).plan(start, goal, mode, initial_path=initial_path,
                                                             tip_half_plane=tip_half_plane)


__all__ = ["Attempt", "HalfPlane", "PathCheck", "PlanOptions", "PlanResult", "Planner", "check_path", "get_planner",
           "normalise_ends", "plan", "pose_violations"]

