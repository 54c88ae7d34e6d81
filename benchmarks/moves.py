"""The benchmark's requests and references, shared by its scripts (no script imports another's
measurements).

* :func:`hard_pairs`: random start/goal pairs in one working mode whose straight line breaks a
  margin or the type-2 bound but that a grid search over feasible poses connects;
* :func:`topp_samples`: plans of the reference move and of such pairs;
* :func:`short_moves`: plans of random short moves;
* :func:`topp_duration`: TOPP-RA's time-optimal duration along a plan's path under the
  velocity and acceleration limits alone (the bench extra: pip install -e '.[bench]').
"""

from __future__ import annotations

import collections

import numpy as np

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.errors import InfeasibleError
from needleplan.path import Path, straight_control_points
from needleplan.planning import check_path, get_planner

_FEASIBLE: dict[tuple[int, str, float], np.ndarray] = {}


def _feasible_grid(robot: npl.Robot, mode: str, sign: float) -> np.ndarray:
    """Feasible cells (5 mm, 2.5 deg) of one mode and type-2 sign; cached per robot, mode, sign."""
    key = (id(robot), mode, sign)
    if key not in _FEASIBLE:
        xs = np.arange(-180.0, 180.1, 5.0)
        ph = np.radians(np.arange(-80.0, 80.1, 2.5))
        grid = np.stack(np.meshgrid(xs, xs, ph, indexing="ij"), -1)
        q = grid.reshape(-1, 3)
        ok = np.min(kin.reach_margins(robot, q), axis=1) >= robot.planning.reach_margin_mm + 1.0
        with np.errstate(invalid="ignore"):
            idx = sign * kin.type2_index(robot, q, mode)
        ok &= np.nan_to_num(idx, nan=-1.0) >= robot.planning.type2_min + 0.02
        _FEASIBLE[key] = ok.reshape(grid.shape[:3])
    return _FEASIBLE[key]


def _grid_connected(robot: npl.Robot, mode: str, sign: float, a: np.ndarray, b: np.ndarray) -> bool:
    """Breadth-first search over feasible grid cells (5 mm, 2.5 deg) from a to b."""
    ok = _feasible_grid(robot, mode, sign)

    def cell(p: np.ndarray) -> tuple[int, int, int]:
        return (int(round((p[0] + 180) / 5)), int(round((p[1] + 180) / 5)),
                int(round((np.degrees(p[2]) + 80) / 2.5)))

    ca, cb = cell(a), cell(b)
    shape = ok.shape
    if not all(0 <= c < n for c, n in zip(ca + cb, shape + shape, strict=True)) or not ok[ca] or not ok[cb]:
        return False
    seen = np.zeros_like(ok)
    seen[ca] = True
    todo = collections.deque([ca])
    while todo:
        c = todo.popleft()
        if c == cb:
            return True
        for d in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)):
            n = (c[0] + d[0], c[1] + d[1], c[2] + d[2])
            if all(0 <= n[k] < shape[k] for k in range(3)) and ok[n] and not seen[n]:
                seen[n] = True
                todo.append(n)
    return False


def hard_pairs(robot: npl.Robot, count: int, seed: int = 7) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """Pairs whose straight line fails the margins but that the grid search connects."""
    rng = np.random.default_rng(seed)
    out: list[tuple[np.ndarray, np.ndarray, str]] = []
    planner = get_planner(robot)
    while len(out) < count:
        mode = str(rng.choice(kin.MODES))
        a = rng.uniform([-150, -150, -1.2], [150, 150, 1.2])
        b = rng.uniform([-150, -150, -1.2], [150, 150, 1.2])
        ends = np.stack([a, b])
        if np.min(kin.reach_margins(robot, ends)) < robot.planning.reach_margin_mm + 2:
            continue
        idx = kin.type2_index(robot, ends, mode)
        if idx[0] * idx[1] <= 0 or np.min(np.abs(idx)) < robot.planning.type2_min + 0.05:
            continue
        sign = float(np.sign(idx[0]))
        line = Path(straight_control_points(a, b, planner.options.size.n_ctrl))
        if check_path(robot, line, mode, sign).ok:
            continue                       # the straight line already works: not hard
        if _grid_connected(robot, mode, sign, a, b):
            out.append((a, b, mode))
    return out


def topp_samples(robot: npl.Robot, pairs: list[tuple[np.ndarray, np.ndarray, str]]) -> list[npl.PlanResult]:
    """Plans for the TOPP-RA ratio: the reference move, then each pair that plans (refusals skipped)."""
    samples = [npl.plan(robot, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30))]
    for a, b, mode in pairs:
        try:
            samples.append(npl.plan(robot, a, b, mode=mode))
        except InfeasibleError:
            pass
    return samples


def short_moves(robot: npl.Robot, count: int, seed: int = 11) -> list[npl.PlanResult]:
    """Plans (in the robot's own mode, plan()'s default) of random short moves: a start anywhere in the workspace, the goal
    offset by up to a scale (10 or 40 mm, drawn) in x and in y, the orientation changed by
    up to 0.01 rad per mm of that scale; requests that are refused are skipped."""
    rng = np.random.default_rng(seed)
    out: list[npl.PlanResult] = []
    while len(out) < count:
        a = rng.uniform([-150, -150, -1.2], [150, 150, 1.2])
        b = a + rng.uniform(-1.0, 1.0, 3) * float(rng.choice([10.0, 40.0])) * np.array([1.0, 1.0, 0.01])
        try:
            out.append(npl.plan(robot, a, b))
        except InfeasibleError:
            pass
    return out


def topp_duration(robot: npl.Robot, r: npl.PlanResult) -> float | None:
    """TOPP-RA's time-optimal duration (s) along the plan's path under the velocity and
    acceleration limits alone; None without toppra or when TOPP-RA fails on the path."""
    try:
        import toppra as ta
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError:
        return None
    ta.setup_logging("ERROR")
    lim = robot.limits
    vl, al = np.array(lim.max_velocity_rad_s), np.array(lim.max_acceleration_rad_s2)
    u = np.linspace(0.0, r.path.spans, 2001)
    th = np.unwrap(kin.joint_angles(robot, r.path.evaluate(u), r.mode), axis=0)
    inst = algo.TOPPRA([constraint.JointVelocityConstraint(np.stack([-vl, vl], 1)),
                        constraint.JointAccelerationConstraint(np.stack([-al, al], 1))],
                       ta.SplineInterpolator(u, th), gridpoints=np.linspace(0.0, r.path.spans, 1001),
                       parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory()
    return None if traj is None else float(traj.duration)


