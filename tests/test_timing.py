"""The time law (needleplan.timing): its building blocks against independent computations,
and the timed trajectory against the joint limits and against physical bounds on its duration."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from ruckig import InputParameter, Result, Ruckig
from ruckig import Trajectory as RuckigTrajectory

import needleplan as npl
from needleplan import kinematics as kin
from needleplan import timing
from needleplan.path import (
    Path,
    basis_matrix,
    polyline_control_points,
    span_coefficients,
    span_eval,
    straight_control_points,
)
from needleplan.robot import Robot

SEED = Robot.default()


def _paths() -> dict[str, tuple[Path, str]]:
    seed = npl.plan(SEED, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30))
    short = Path(straight_control_points(np.array([-45.0, 23.0, -0.63]), np.array([-49.4, 16.7, -0.68]), 10))
    bend = Path(polyline_control_points(np.array([[-40.0, -20.0, 0.1], [10.0, -40.0, 0.3], [40.0, 20.0, -0.2]]), 10))
    # 41 mm whose joint motion bends: the sectioned law is furthest from the optimum here
    corner = Path(straight_control_points(np.array([-11.5, -7.4, -0.58]), np.array([-31.2, 28.9, -0.73]), 10))
    return {"seed move": (seed.path, seed.mode), "short straight move": (short, "+++"), "bent path": (bend, "+++"),
            "short move with bending joints": (corner, "+--")}


PATHS = _paths()
#: The two time laws: rescaled ruckig sections, and the minimum-time NLP started from them.
LAWS = {"sectioned": False, "minimum-time": True}


@pytest.fixture(scope="module", params=[(p, law) for p in sorted(PATHS) for law in LAWS])
def timed(request: pytest.FixtureRequest) -> tuple[str, Path, str, timing.Trajectory, npl.Samples]:
    name, law = request.param
    path, mode = PATHS[name]
    traj, smp = timing.timed_samples(SEED, path, mode, minimum_time=LAWS[law])
    return f"{name}, {law}", path, mode, traj, smp


# ---------------------------------------------------------------------------------------
# Building blocks
# ---------------------------------------------------------------------------------------
def test_chain3_matches_finite_differences_of_a_composition() -> None:
    t = np.linspace(0.1, 1.0, 7)
    s = lambda t: t ** 2 + 0.3 * t ** 3                       # noqa: E731
    f = lambda s: np.sin(s) + s ** 3                           # noqa: E731
    s1, s2, s3 = 2 * t + 0.9 * t ** 2, 2 + 1.8 * t, np.full_like(t, 1.8)
    x = s(t)
    d1, d2, d3 = np.cos(x) + 3 * x ** 2, -np.sin(x) + 6 * x, -np.cos(x) + 6
    first, second, third = timing.chain3(d1, d2, d3, s1, s2, s3)
    h = 1e-3
    g = lambda k: f(s(t + k * h))                              # noqa: E731
    np.testing.assert_allclose(first, (g(1) - g(-1)) / (2 * h), rtol=1e-5)
    np.testing.assert_allclose(second, (g(1) - 2 * g(0) + g(-1)) / h ** 2, rtol=1e-5)
    np.testing.assert_allclose(third, (g(2) - 2 * g(1) + 2 * g(-1) - g(-2)) / (2 * h ** 3), rtol=1e-4)


def test_joint_derivatives_along_the_path_match_differences_of_the_ik() -> None:
    path, mode = PATHS["bent path"]
    u = np.linspace(0.2, path.spans - 0.2, 9)
    theta, d1, d2, d3 = timing.path_joint_derivatives(SEED, path, u, mode)
    h = 1e-3
    th = {k: np.unwrap(kin.joint_angles(SEED, path.evaluate(u + k * h), mode), axis=0) for k in (-2, -1, 0, 1, 2)}
    np.testing.assert_allclose(theta, kin.joint_angles(SEED, path.evaluate(u), mode), atol=1e-12)
    np.testing.assert_allclose(d1, (th[1] - th[-1]) / (2 * h), rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(d2, (th[1] - 2 * th[0] + th[-1]) / h ** 2, rtol=1e-4, atol=1e-7)
    # away from the knots (where the third derivative of the cubic jumps)
    away = np.abs(u - np.round(u)) > 3 * h
    fd3 = (th[2] - 2 * th[1] + 2 * th[-1] - th[-2]) / (2 * h ** 3)
    np.testing.assert_allclose(d3[away], fd3[away], rtol=1e-3, atol=1e-5)


def _sequential_passes(u: np.ndarray, cap: np.ndarray, acc: np.ndarray) -> np.ndarray:
    v2 = cap ** 2
    for k in range(1, u.size):
        v2[k] = min(v2[k], v2[k - 1] + 2.0 * acc[k - 1] * (u[k] - u[k - 1]))
    for k in range(u.size - 2, -1, -1):
        v2[k] = min(v2[k], v2[k + 1] + 2.0 * acc[k] * (u[k + 1] - u[k]))
    return np.sqrt(v2)


@given(st.integers(2, 300), st.integers(0, 2 ** 31 - 1))
def test_acceleration_feasible_speeds_equal_the_sequential_passes(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    u = np.sort(rng.uniform(0.0, 7.0, n))
    cap, acc = rng.uniform(0.05, 5.0, n), rng.uniform(0.01, 3.0, n)
    v = timing.acceleration_feasible(u, cap.copy(), acc)
    np.testing.assert_allclose(v, _sequential_passes(u, cap.copy(), acc), rtol=1e-12, atol=1e-12)
    assert np.all(v <= cap * (1 + 1e-12))
    # speed changes respect the acceleration: |d(v**2)/du| <= 2 a on every step
    assert np.all(np.abs(np.diff(v ** 2)) <= 2.0 * acc[:-1] * np.diff(u) * (1 + 1e-9) + 1e-12)


@given(st.integers(4, 14), st.integers(0, 3), st.integers(0, 2 ** 31 - 1))
def test_span_polynomials_equal_the_b_spline_basis(n_ctrl: int, deriv: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    ctrl = rng.normal(size=(n_ctrl, 3))
    u = np.concatenate([[0.0, n_ctrl - 3.0], rng.uniform(0.0, n_ctrl - 3.0, 50)])
    np.testing.assert_allclose(span_eval(span_coefficients(ctrl), u, deriv), basis_matrix(n_ctrl, u, deriv) @ ctrl,
                               rtol=1e-10, atol=1e-10)


@given(st.floats(0.0, 3.0), st.floats(0.0, 3.0), st.floats(0.1, 5.0), st.floats(0.5, 50.0))
def test_reachable_speed_inverts_the_ramp_distance(v0: float, v1: float, amax: float, jmax: float) -> None:
    assume(v1 > v0 + 1e-6)
    length = timing._ramp_distance(v0, v1, amax, jmax)
    assert timing._reachable_speed(v0, length, 10.0, amax, jmax) == pytest.approx(v1, rel=1e-7, abs=1e-9)
    assert timing._reachable_speed(v0, 0.5 * length, 10.0, amax, jmax) < v1


# ---------------------------------------------------------------------------------------
# The timed trajectory
# ---------------------------------------------------------------------------------------
def test_timed_trajectory_follows_the_path_within_the_limits(timed) -> None:
    name, path, mode, traj, smp = timed
    lim = SEED.limits
    # the limits, with the chain rule the time law uses ...
    assert np.all(np.abs(smp.dtheta_rad_s) <= np.array(lim.max_velocity_rad_s) * (1 + 1e-9)), name
    assert np.all(np.abs(smp.ddtheta_rad_s2) <= np.array(lim.max_acceleration_rad_s2) * (1 + 1e-9)), name
    assert np.all(np.abs(smp.jerk_rad_s3) <= np.array(lim.max_jerk_rad_s3) * (1 + 1e-9)), name
    # ... and independently: differences of the IK of the sampled poses at 1 kHz
    th = np.unwrap(kin.joint_angles(SEED, smp.poses, mode), axis=0)
    dt = np.diff(smp.t_s)
    vel = np.diff(th, axis=0) / dt[:, None]
    acc = np.diff(vel, axis=0) / dt[1:, None]
    assert np.all(np.abs(vel) <= np.array(lim.max_velocity_rad_s) * 1.001), name
    assert np.all(np.abs(acc) <= np.array(lim.max_acceleration_rad_s2) * 1.01), name
    # on the path, in order, from rest to rest
    u = traj.parameter(smp.t_s)[0]
    assert np.all(np.diff(u) >= -1e-12) and u[0] == 0.0 and u[-1] == path.spans
    np.testing.assert_allclose(smp.poses, path.evaluate(u), atol=1e-12)
    for d in (smp.dtheta_rad_s, smp.ddtheta_rad_s2):
        assert np.max(np.abs(d[[0, -1]])) < 1e-9


def _one_joint_time(travel_rad: np.ndarray) -> float:
    """Time-optimal rest-to-rest motion of each joint on its own (ruckig, 3 DOF, no path)."""
    lim = SEED.limits
    inp = InputParameter(3)
    inp.current_position, inp.target_position = [0.0] * 3, [float(x) for x in travel_rad]
    inp.max_velocity = list(lim.max_velocity_rad_s)
    inp.max_acceleration = list(lim.max_acceleration_rad_s2)
    inp.max_jerk = list(lim.max_jerk_rad_s3)
    out = RuckigTrajectory(3)
    assert Ruckig(3).calculate(inp, out) in (Result.Working, Result.Finished)
    return out.duration


def _velocity_acceleration_optimum(path: Path, mode: str, samples: int = 4001) -> float:
    """Time-optimal duration along the path under the velocity and acceleration limits
    alone: the phase-plane forward and backward passes on x = u_dot**2 (a numerical TOPP,
    written here independently of the package, joint derivatives by differences of the IK)."""
    lim = SEED.limits
    vel, accl = np.array(lim.max_velocity_rad_s), np.array(lim.max_acceleration_rad_s2)
    u = np.linspace(0.0, path.spans, samples)
    th = np.unwrap(kin.joint_angles(SEED, path.evaluate(u), mode), axis=0)
    d1 = np.gradient(th, u, axis=0)
    d2 = np.gradient(d1, u, axis=0)
    du = u[1] - u[0]

    def accel_range(k: int, x: float) -> tuple[float, float]:
        lo, hi = -np.inf, np.inf
        for i in range(3):
            a, b = d1[k, i], d2[k, i] * x
            if abs(a) < 1e-12:
                continue
            r1, r2 = (-accl[i] - b) / a, (accl[i] - b) / a
            lo, hi = max(lo, min(r1, r2)), min(hi, max(r1, r2))
        return lo, hi

    xmax = np.min((vel / np.maximum(np.abs(d1), 1e-12)) ** 2, axis=1)
    for k in range(samples):     # the acceleration constraints must admit some u_ddot
        lo_x, hi_x = 0.0, xmax[k]
        for _ in range(40):
            mid = 0.5 * (lo_x + hi_x)
            lo, hi = accel_range(k, mid)
            lo_x, hi_x = (mid, hi_x) if lo <= hi else (lo_x, mid)
        xmax[k] = lo_x
    x = xmax.copy()
    x[0] = 0.0
    for k in range(samples - 1):
        x[k + 1] = min(x[k + 1], x[k] + 2.0 * du * max(accel_range(k, x[k])[1], 0.0))
    x[-1] = 0.0
    for k in range(samples - 1, 0, -1):
        x[k - 1] = min(x[k - 1], x[k] - 2.0 * du * min(accel_range(k, x[k])[0], 0.0))
    v = np.sqrt(np.maximum(x, 0.0))
    return float(np.sum(2.0 * du / np.maximum(v[1:] + v[:-1], 1e-12)))


def test_duration_lies_between_physical_bounds(timed) -> None:
    name, path, mode, traj, smp = timed
    travel = smp.theta_rad[-1] - smp.theta_rad[0]
    # no motion along the path can beat each joint moving alone, nor the velocity limits
    # integrated along the path
    assert traj.duration_s >= _one_joint_time(travel) * (1 - 1e-6), name
    u = np.linspace(0.0, path.spans, 2001)
    _, d1, _, _ = timing.path_joint_derivatives(SEED, path, u, mode)
    crawl = np.max(np.abs(d1) / np.array(SEED.limits.max_velocity_rad_s), axis=1)
    assert traj.duration_s >= float(np.sum(0.5 * (crawl[1:] + crawl[:-1]) * np.diff(u))) * (1 - 1e-3), name


def test_seed_move_duration_is_within_the_goal_of_the_velocity_acceleration_optimum() -> None:
    # issue 4, item 6: at most 1.3 times the optimum under the velocity and acceleration
    # limits alone (benchmarks/ compares with TOPP-RA on many more paths)
    path, mode = PATHS["seed move"]
    traj = timing.time_parameterize(SEED, path, mode)
    optimum = _velocity_acceleration_optimum(path, mode)
    assert optimum <= traj.duration_s
    assert traj.duration_s / optimum <= 1.3


def test_rescaling_never_lengthens_the_law(monkeypatch: pytest.MonkeyPatch) -> None:
    durations = {}
    for rounds in (0, timing.GROW_ROUNDS):
        monkeypatch.setattr(timing, "GROW_ROUNDS", rounds)
        durations[rounds] = {k: timing.time_parameterize(SEED, p, m, minimum_time=False).duration_s
                             for k, (p, m) in PATHS.items()}
    for k in PATHS:
        assert durations[timing.GROW_ROUNDS][k] <= durations[0][k] * (1 + 1e-9), k
    # and it gains where the worst-case section bounds are loose: on long moves, whose
    # bounds assume the cruise speed through every bend (the short straight move's
    # one-joint-like profile is close to its bounds already)
    for k in ("seed move", "bent path"):
        assert durations[timing.GROW_ROUNDS][k] < 0.95 * durations[0][k], durations


def test_usage_estimate_agrees_with_the_exact_check(timed) -> None:
    name, path, mode, traj, smp = timed
    g = timing.GRID_PER_SPAN * path.spans
    u = np.linspace(0.0, path.spans, g + 1)
    _, d1, d2, d3 = timing.path_joint_derivatives(SEED, path, u, mode)
    w = traj.reparam.w(u)
    _, uw, uww, uwww = traj.reparam.invert(w)
    grid = timing._Grid(w, *timing.chain3(d1, d2, d3, uw, uww, uwww))
    bound = timing.Limits.of_joints(SEED).stacked()
    _, r_v, r_aj = timing._grid_ratio(traj.law, grid, bound, rate_hz=1000.0)
    exact = timing._limit_ratios(traj, smp, (), bound)
    assert max(r_v.max(), r_aj.max()) == pytest.approx(exact.max(), abs=0.03), name
