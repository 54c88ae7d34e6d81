"""A MoveIt-style peer: OMPL sampling-based planning in pose space, path simplification, then
TOPP-RA on the joint path (the bench extra: ``pip install -e '.[bench]'`` brings ompl and
toppra).

What it does for one request (start, goal, working mode), as MoveIt's OMPL pipeline does:

1. **Search** in (x, y, rho phi) (mm; the rotation scaled by the platform radius rho, so
   that OMPL's Euclidean distance weighs a degree of rotation as the arc it moves a platform
   corner through) with OMPL's RRTConnect, RRT* or BIT*. A state is valid under needleplan's
   rules: every leg's reach margin >= ``robot.planning.reach_margin_mm`` and the type-2 index,
   in the working mode, on the start's side with ``|index| >= robot.planning.type2_min``. A
   motion is valid when the straight segment between its states is, checked every
   :data:`CHECK_STEP_MM` (vectorised, one numpy call per segment).
2. **Simplification**: OMPL's ``PathSimplifier.simplify`` (shortcuts, vertex reduction and
   B-spline smoothing, each step checked by the motion validator), given :data:`SIMPLIFY_S`.
3. **Time parameterisation**: the simplified path is cut into waypoints every
   :data:`WAYPOINT_STEP_MM`, their joint angles (IK in the mode) interpolated by a cubic
   spline in the path length, and TOPP-RA times it under the joint velocity and acceleration
   limits (its default output, a cubic spline in time, at rest at both ends).

The joint trajectory is what the robot would execute; its platform poses are the forward
kinematics of its joint angles (Newton from the path, in the working mode), so that the
independent verifier ``npl.verify`` checks the motion the robot makes, at 1 kHz, with the
trajectory's own velocities and accelerations. TOPP-RA knows no jerk limit, so the result is
also **stretched in time** by the factor that brings the spline's largest jerk (piecewise
constant) within the limit, and checked again.

Benchmark-only; needleplan never imports it. Robots with joint ranges are not supported (the
pose-space search cannot check continuous joint angles).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.samples import sample_times

#: Spacing of the motion validator's checks along a segment, mm in (x, y, rho phi).
CHECK_STEP_MM = 0.1
#: Spacing of the joint waypoints handed to TOPP-RA, mm in (x, y, rho phi).
WAYPOINT_STEP_MM = 1.0
#: TOPP-RA's gridpoints, uniform in the path length (toppra's own proposal puts up to 4,097
#: on these paths; its output spline's jerk peaks, where the acceleration switches between
#: two gridpoints, grow with their density, and so would the stretch below).
GRIDPOINTS = 101
#: Time given to OMPL's path simplifier, s (MoveIt simplifies within the planning time).
SIMPLIFY_S = 1.0
#: The search's time limit for RRTConnect (it stops at its first path), s.
SEARCH_LIMIT_S = 10.0
#: Search space: x and y bounds, mm, and the rotation bound, rad.
XY_BOUND_MM = 200.0
PHI_BOUND_RAD = math.radians(100.0)
#: Planners that run for their whole time budget (anytime, asymptotically optimal).
ANYTIME = ("RRTstar", "BITstar")
PLANNERS = ("RRTConnect", *ANYTIME)


def available() -> str | None:
    """None when ompl and toppra import, else what is missing (a sentence)."""
    missing = []
    for name in ("ompl", "toppra"):
        try:
            __import__(name)
        except ImportError:
            missing.append(name)
    return None if not missing else f"{' and '.join(missing)} not installed: pip install -e '.[bench]'"


@dataclass
class Check:
    """One verification: ``ok``, the constraints broken, peak ratios to the limits."""

    ok: bool
    broken: list[str]
    duration_s: float
    peak_velocity: float
    peak_acceleration: float
    peak_jerk: float

    @classmethod
    def of(cls, rep: Any) -> Check:
        return cls(bool(rep.ok), sorted({v.constraint for v in rep.violations}), float(rep.duration_s),
                   float(np.max(rep.peak_velocity_ratio)), float(np.max(rep.peak_acceleration_ratio)),
                   float(np.max(rep.peak_jerk_ratio)))


@dataclass
class PipelineResult:
    """One request through the pipeline (times in ms, durations in s)."""

    planner: str
    found: bool
    search_ms: float
    simplify_ms: float = math.nan
    topp_ms: float = math.nan
    waypoints: int = 0
    path_length_mm: float = math.nan
    duration_s: float | None = None
    spline_jerk_ratio: float = math.nan       # the spline's largest |jerk| / limit
    check: Check | None = None                 # TOPP-RA's trajectory as it is
    stretch: float = math.nan                  # time factor that brings the jerk within its limit
    stretched: Check | None = None
    failure: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def planning_ms(self) -> float:
        """Search and simplification, ms (MoveIt's planning time)."""
        return self.search_ms + self.simplify_ms

    @property
    def pipeline_ms(self) -> float:
        """Search, simplification and TOPP-RA, ms."""
        return self.search_ms + self.simplify_ms + self.topp_ms


class Validity:
    """needleplan's rules for states in (x, y, rho phi): reach margins and type-2 side."""

    def __init__(self, robot: npl.Robot, mode: str, sign: float) -> None:
        self.robot, self.mode, self.sign = robot, mode, sign
        self.rho = robot.platform_rho_mm

    def poses(self, states: np.ndarray) -> np.ndarray:
        """(K, 3) scaled states to poses (mm, mm, rad)."""
        return states * np.array([1.0, 1.0, 1.0 / self.rho])

    def ok(self, states: np.ndarray) -> np.ndarray:
        """Valid states, (K,) bool."""
        q = self.poses(states)
        margins = np.min(kin.reach_margins(self.robot, q), axis=-1)
        good = margins >= self.robot.planning.reach_margin_mm
        with np.errstate(invalid="ignore"):
            idx = self.sign * kin.type2_index(self.robot, q, self.mode)
        return good & (np.nan_to_num(idx, nan=-1.0) >= self.robot.planning.type2_min)

    def segment_ok(self, a: np.ndarray, b: np.ndarray) -> bool:
        n = max(2, int(math.ceil(float(np.linalg.norm(b - a)) / CHECK_STEP_MM)) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        return bool(np.all(self.ok(a + s * (b - a))))


def _state(space: Any, values: np.ndarray) -> Any:
    st = space.allocState()
    for i, v in enumerate(values):
        st[i] = float(v)
    return st


def _planner(name: str, si: Any) -> Any:
    from ompl import geometric as og
    return getattr(og, name)(si)


def search(robot: npl.Robot, start: np.ndarray, goal: np.ndarray, mode: str, planner: str = "RRTConnect",
           budget_s: float = 1.0, seed: int = 1) -> tuple[np.ndarray | None, float, float]:
    """OMPL search and simplification: the simplified waypoints in (x, y, rho phi) (None when
    no exact path was found), the search time and the simplification time (ms). An anytime
    planner runs for ``budget_s``; RRTConnect stops at its first path (limit SEARCH_LIMIT_S)."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(seed)
    sign = float(np.sign(kin.type2_index(robot, start, mode)))
    val = Validity(robot, mode, sign)
    rho = robot.platform_rho_mm
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i, hi in enumerate((XY_BOUND_MM, XY_BOUND_MM, rho * PHI_BOUND_RAD)):
        bounds.setLow(i, -hi)
        bounds.setHigh(i, hi)
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    si = setup.getSpaceInformation()

    def state_ok(s: Any) -> bool:
        return bool(val.ok(np.array([[s[0], s[1], s[2]]]))[0])

    class Motion(ob.MotionValidator):  # type: ignore[misc] - an OMPL base class
        def checkMotion(self, s1: Any, s2: Any) -> bool:  # noqa: N802 - OMPL's name
            return val.segment_ok(np.array([s1[0], s1[1], s1[2]]), np.array([s2[0], s2[1], s2[2]]))

    setup.setStateValidityChecker(state_ok)
    motion = Motion(si)
    si.setMotionValidator(motion)
    scale = np.array([1.0, 1.0, rho])
    setup.setStartAndGoalStates(_state(space, start * scale), _state(space, goal * scale))
    if planner in ANYTIME:
        setup.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    setup.setPlanner(_planner(planner, si))
    t0 = time.perf_counter()
    setup.solve(budget_s if planner in ANYTIME else SEARCH_LIMIT_S)
    search_ms = (time.perf_counter() - t0) * 1e3
    if not setup.haveExactSolutionPath():
        return None, search_ms, math.nan
    path = setup.getSolutionPath()
    t0 = time.perf_counter()
    setup.getPathSimplifier().simplify(path, SIMPLIFY_S)
    simplify_ms = (time.perf_counter() - t0) * 1e3
    pts = np.array([[s[0], s[1], s[2]] for s in path.getStates()])
    if not (np.allclose(pts[0], start * scale) and np.allclose(pts[-1], goal * scale)):
        return None, search_ms, simplify_ms
    pts[0], pts[-1] = start * scale, goal * scale      # exactly the request
    del motion, setup
    return pts, search_ms, simplify_ms


def waypoints(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The piecewise-linear path through ``pts`` cut every WAYPOINT_STEP_MM: path lengths (W,)
    and states (W, 3), the given vertices included."""
    out, s = [pts[:1]], [np.zeros(1)]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        d = float(np.linalg.norm(b - a))
        if d <= 0.0:
            continue
        n = max(1, int(math.ceil(d / WAYPOINT_STEP_MM)))
        f = np.arange(1, n + 1) / n
        out.append(a + f[:, None] * (b - a))
        s.append(s[-1][-1] + f * d)
    return np.concatenate(s), np.concatenate(out)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def forward(robot: npl.Robot, theta: np.ndarray, guess: np.ndarray, mode: str, iters: int = 8) -> np.ndarray:
    """Poses (K, 3) whose IK in ``mode`` is ``theta`` (K, 3): Newton from ``guess`` (K, 3)."""
    q = guess.copy()
    for _ in range(iters):
        r = _wrap(kin.joint_angles(robot, q, mode) - theta)
        if np.max(np.abs(r)) < 1e-13:
            break
        a, b = kin.jacobians(robot, q, mode)            # A q_dot + B theta_dot = 0
        dth_dq = -np.linalg.solve(b, a)
        q = q - np.linalg.solve(dth_dq, r[..., None])[..., 0]
    return q


def _check(robot: npl.Robot, samples: npl.Samples, start: np.ndarray, goal: np.ndarray, mode: str,
           sign: float) -> Check:
    return Check.of(npl.verify(robot, samples, mode=mode, start=start, goal=goal, type2_side=sign))


def run(robot: npl.Robot, start: Any, goal: Any, mode: str, planner: str = "RRTConnect", budget_s: float = 1.0,
        rate_hz: float = 1000.0, seed: int = 1) -> PipelineResult:
    """One request through search, simplification and TOPP-RA, verified at ``rate_hz``,
    as is and stretched until its jerk fits."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ta.setup_logging("ERROR")
    if robot.limits.position_min_rad is not None or robot.limits.position_max_rad is not None:
        raise ValueError("the OMPL peer does not support joint ranges")
    a, b = kin.as_pose(start, "start"), kin.as_pose(goal, "goal")
    pts, search_ms, simplify_ms = search(robot, a, b, mode, planner, budget_s, seed)
    res = PipelineResult(planner, pts is not None, search_ms, simplify_ms)
    if pts is None:
        res.failure = "no path"
        return res
    sign = float(np.sign(kin.type2_index(robot, a, mode)))
    val = Validity(robot, mode, sign)
    s, states = waypoints(pts)
    poses = val.poses(states)
    theta = np.unwrap(kin.joint_angles(robot, poses, mode), axis=0)
    res.waypoints, res.path_length_mm = len(s), float(s[-1])
    lim = robot.limits
    vl, al, jl = (np.array(x) for x in (lim.max_velocity_rad_s, lim.max_acceleration_rad_s2, lim.max_jerk_rad_s3))
    t0 = time.perf_counter()
    path = ta.SplineInterpolator(s, theta)
    inst = algo.TOPPRA([constraint.JointVelocityConstraint(np.stack([-vl, vl], 1)),
                        constraint.JointAccelerationConstraint(np.stack([-al, al], 1))], path,
                       gridpoints=np.linspace(0.0, float(s[-1]), GRIDPOINTS))
    traj = inst.compute_trajectory(0.0, 0.0)
    res.topp_ms = (time.perf_counter() - t0) * 1e3
    if traj is None:
        res.failure = "TOPP-RA failed"
        return res
    duration = float(traj.duration)
    res.duration_s = duration
    # the path position at the spline's knots (TOPP-RA's gridpoint times), for Newton's start
    knots_t = np.asarray(traj.ss_waypoints, dtype=float)
    knots_s = _knot_positions(inst.problem_data.gridpoints, inst.problem_data.sd_vec, knots_t)
    mid = (knots_t[1:] + knots_t[:-1]) / 2
    res.spline_jerk_ratio = float(np.max(np.abs(traj.cspl(mid, 3)) / jl))

    def samples(t: np.ndarray, k: float) -> npl.Samples:
        tt = t / k
        th = traj(tt)
        guess = states_at(np.interp(tt, knots_t, knots_s))
        q = forward(robot, th, val.poses(guess), mode)
        q[0], q[-1] = a, b
        return npl.Samples(t, q, th, traj(tt, 1) / k, traj(tt, 2) / k ** 2)

    def states_at(u: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(u, s, states[:, i]) for i in range(3)], axis=-1)

    res.check = _check(robot, samples(sample_times(duration, rate_hz), 1.0), a, b, mode, sign)
    k = max(1.0, res.spline_jerk_ratio ** (1.0 / 3.0))
    res.stretch = k
    res.stretched = _check(robot, samples(sample_times(k * duration, rate_hz), k), a, b, mode, sign)
    return res


def _knot_positions(grid: np.ndarray, sd: np.ndarray, knots_t: np.ndarray) -> np.ndarray:
    """Path positions at TOPP-RA's output knots: its gridpoints, less those it skipped (as
    toppra's ParametrizeSpline computes the knot times)."""
    from toppra.constants import TINY

    t = [0.0]
    keep = [0]
    for i in range(1, len(grid)):
        avg = (sd[i - 1] + sd[i]) / 2
        dt = (grid[i] - grid[i - 1]) / avg if avg > TINY else 5.0
        if dt >= TINY:
            keep.append(i)
        t.append(t[-1] + dt)
    s = np.asarray(grid)[keep]
    if len(s) != len(knots_t):
        raise RuntimeError("TOPP-RA's knots do not match its gridpoints")
    return s
