"""The building blocks of the time law (needleplan.timing's modules) against independent
computations: the chain rule, the exact joint derivatives, the maps w(u), the constant-jerk
law, the phase plane, the box filter, ruckig's ramps, the minimum-time NLP and the certify
step."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Result, Ruckig
from ruckig import Trajectory as RuckigTrajectory

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.path import (
    Path,
    basis_matrix,
    greville,
    polyline_control_points,
    span_coefficients,
    span_eval,
)
from needleplan.timing import (
    Proposal,
    certification,
    jerk_nlp,
    minimum_time,
    phase_plane,
    reparam,
    sections,
)
from needleplan.timing.derivatives import TimingProblem, path_joint_derivatives
from needleplan.timing.law import TimeLaw
from needleplan.timing.pieces import chain3

SEED = npl.Robot.default()
BENT = Path(polyline_control_points(np.array([[-40.0, -20.0, 0.1], [10.0, -40.0, 0.3], [40.0, 20.0, -0.2]]), 10))


def ruckig_duration(distance: float, vmax: float, amax: float, jmax: float) -> float:
    """Time-optimal rest-to-rest duration of one coordinate (ruckig itself)."""
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [distance]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [vmax], [amax], [jmax]
    out = RuckigTrajectory(1)
    assert Ruckig(1).calculate(inp, out) in (Result.Working, Result.Finished)
    return float(out.duration)


# ---------------------------------------------------------------------------------------
# The chain rule and the exact joint derivatives
# ---------------------------------------------------------------------------------------
def test_chain3_matches_finite_differences_of_a_composition() -> None:
    t = np.linspace(0.1, 1.0, 7)
    s = lambda t: t ** 2 + 0.3 * t ** 3                       # noqa: E731
    f = lambda s: np.sin(s) + s ** 3                           # noqa: E731
    s1, s2, s3 = 2 * t + 0.9 * t ** 2, 2 + 1.8 * t, np.full_like(t, 1.8)
    x = s(t)
    d1, d2, d3 = np.cos(x) + 3 * x ** 2, -np.sin(x) + 6 * x, -np.cos(x) + 6
    first, second, third = chain3(d1, d2, d3, s1, s2, s3)
    h = 1e-3
    g = lambda k: f(s(t + k * h))                              # noqa: E731
    np.testing.assert_allclose(first, (g(1) - g(-1)) / (2 * h), rtol=1e-5)
    np.testing.assert_allclose(second, (g(1) - 2 * g(0) + g(-1)) / h ** 2, rtol=1e-5)
    np.testing.assert_allclose(third, (g(2) - 2 * g(1) + 2 * g(-1) - g(-2)) / (2 * h ** 3), rtol=1e-4)


def _ik_differences(path: Path, u: np.ndarray, mode: str, h: float) -> dict[int, np.ndarray]:
    return {k: np.unwrap(kin.joint_angles(SEED, path.evaluate(u + k * h), mode), axis=0) for k in (-2, -1, 0, 1, 2)}


def test_joint_derivatives_along_the_path_match_differences_of_the_ik() -> None:
    u = np.linspace(0.2, BENT.spans - 0.2, 9)
    theta, d1, d2, d3 = path_joint_derivatives(SEED, BENT, u, "+++")
    h = 1e-3
    th = _ik_differences(BENT, u, "+++", h)
    np.testing.assert_allclose(theta, th[0], atol=1e-12)
    np.testing.assert_allclose(d1, (th[1] - th[-1]) / (2 * h), rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(d2, (th[1] - 2 * th[0] + th[-1]) / h ** 2, rtol=1e-4, atol=1e-7)
    away = np.abs(u - np.round(u)) > 3 * h          # the third derivative of the cubic jumps at knots
    fd3 = (th[2] - 2 * th[1] + 2 * th[-1] - th[-2]) / (2 * h ** 3)
    np.testing.assert_allclose(d3[away], fd3[away], rtol=1e-3, atol=1e-5)


def test_third_derivative_at_a_knot_is_each_side_s_own() -> None:
    # one-sided differences of theta' from either side of the knot u = 3 against the
    # derivatives just before and at it
    h = 1e-4
    before = path_joint_derivatives(SEED, BENT, np.array([3.0 - 1e-9]), "+++")[3][0]
    after = path_joint_derivatives(SEED, BENT, np.array([3.0]), "+++")[3][0]
    d1 = lambda u: path_joint_derivatives(SEED, BENT, np.array([u]), "+++")[1][0]   # noqa: E731
    left = (d1(3.0) - 2 * d1(3.0 - h) + d1(3.0 - 2 * h)) / h ** 2
    right = (d1(3.0 + 2 * h) - 2 * d1(3.0 + h) + d1(3.0)) / h ** 2
    np.testing.assert_allclose(before, left, rtol=2e-3, atol=1e-4)
    np.testing.assert_allclose(after, right, rtol=2e-3, atol=1e-4)
    assert np.max(np.abs(before - after)) > 1e-3                     # the jump is real


# ---------------------------------------------------------------------------------------
# Splines and the maps w(u)
# ---------------------------------------------------------------------------------------
@given(st.integers(4, 14), st.integers(0, 3), st.integers(0, 2 ** 31 - 1))
def test_span_polynomials_equal_the_b_spline_basis(n_ctrl: int, deriv: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    ctrl = rng.normal(size=(n_ctrl, 3))
    u = np.concatenate([[0.0, n_ctrl - 3.0], rng.uniform(0.0, n_ctrl - 3.0, 50)])
    np.testing.assert_allclose(span_eval(span_coefficients(ctrl), u, deriv), basis_matrix(n_ctrl, u, deriv) @ ctrl,
                               rtol=1e-10, atol=1e-10)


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
    v = reparam.acceleration_feasible(u, cap.copy(), acc)
    np.testing.assert_allclose(v, _sequential_passes(u, cap.copy(), acc), rtol=1e-12, atol=1e-12)
    assert np.all(v <= cap * (1 + 1e-12))


@settings(max_examples=30)
@given(st.integers(0, 2 ** 31 - 1))
def test_a_reparameterisation_and_its_inverse_compose_to_the_identity(seed: int) -> None:
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 7.0, 337)
    speed = rng.uniform(0.2, 3.0) + np.abs(np.sin(u * rng.uniform(0.5, 3.0)))
    r = reparam.fit_reparam(u, speed, 7)
    w = r.w(u)
    assert np.all(np.diff(w) > 0) and w[0] == 0.0
    back, uw, uww, _ = r.invert(w)
    np.testing.assert_allclose(back, u, atol=1e-9)
    np.testing.assert_allclose(uw * r.w(u, 1), 1.0, rtol=1e-8)
    # d2u/dw2 from the derivatives of w: -w'' / w'**3
    np.testing.assert_allclose(uww, -r.w(u, 2) / r.w(u, 1) ** 3, rtol=1e-8, atol=1e-12)


def test_the_identity_map_is_exactly_w_equals_u() -> None:
    r = reparam.Reparam.identity(7.0)
    u = np.linspace(0.0, 7.0, 13)
    assert r.is_identity
    np.testing.assert_array_equal(r.w(u), u)
    np.testing.assert_array_equal(r.invert(u)[0], u)
    # the same map as a general spline (control values at the Greville abscissae reproduce
    # the line): the shortcut must agree with it
    general = reparam.Reparam(greville(5) / 2 * 7.0, 7.0)
    assert not general.is_identity
    np.testing.assert_allclose(general.w(u), u, atol=1e-12)
    np.testing.assert_allclose(general.invert(u)[0], u, atol=1e-12)


# ---------------------------------------------------------------------------------------
# The constant-jerk law
# ---------------------------------------------------------------------------------------
def _random_law(rng: np.random.Generator) -> TimeLaw:
    n = int(rng.integers(1, 6))
    dt, v0, a0, jerk = rng.uniform(0.05, 1.0, n), rng.uniform(-1, 1, n), rng.uniform(-3, 3, n), rng.uniform(-20, 20, n)
    return TimeLaw.from_pieces(dt, np.zeros(n), v0, a0, jerk, 1.0)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_min_speed_is_the_smallest_speed_of_the_pieces(seed: int) -> None:
    law = _random_law(np.random.default_rng(seed))
    dt = law.piece_durations
    s = np.linspace(0.0, 1.0, 20001)[None, :] * dt[:, None]
    dense = np.min(law.v0[:, None] + law.a0[:, None] * s + 0.5 * law.jerk[:, None] * s ** 2)
    assert law.min_speed() == pytest.approx(dense, abs=1e-6)
    assert law.min_speed() <= dense + 1e-12


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), factor=st.floats(1.0, 5.0))
def test_a_slowed_law_divides_each_derivative_by_its_power(seed: int, factor: float) -> None:
    law = _random_law(np.random.default_rng(seed))
    t = np.linspace(0.0, law.duration_s, 97)[1:-1]
    fast, slow = law.evaluate(t), law.slowed(factor).evaluate(t * factor)
    np.testing.assert_allclose(slow[0], fast[0], atol=1e-12)
    for n in (1, 2, 3):
        np.testing.assert_allclose(slow[n] * factor ** n, fast[n], rtol=1e-9, atol=1e-12)


def test_a_law_that_does_not_join_up_is_recognised() -> None:
    law = _ruckig_law(0.7, 1.0, 4.0, 40.0)           # ruckig's own rest-to-rest motion
    assert law.joins_up()
    kinked = TimeLaw(law.t0_s, law.w0, law.v0 + np.eye(law.v0.size)[2] * 1e-3, law.a0, law.jerk,
                     law.duration_s, law.w_end)
    assert not kinked.joins_up()
    elsewhere = TimeLaw(law.t0_s, law.w0, law.v0, law.a0, law.jerk, law.duration_s, law.w_end + 1e-3)
    assert not elsewhere.joins_up()


# ---------------------------------------------------------------------------------------
# The phase plane and the box filter
# ---------------------------------------------------------------------------------------
def _line_problem(n: int, slope: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One coordinate moving ``slope`` per unit u on a grid of n points over [0, 1]."""
    u = np.linspace(0.0, 1.0, n)
    return u, np.full((n, 1), slope), np.zeros((n, 1))


@pytest.mark.parametrize(("distance", "vmax", "amax"), [(1.0, 1.0, 4.0), (0.1, 1.0, 4.0), (2.0, 0.5, 0.3)])
def test_phase_plane_is_the_trapezoid_on_a_straight_coordinate(distance: float, vmax: float, amax: float) -> None:
    # theta = distance * u: the velocity-and-acceleration optimum is a trapezoid (or a
    # triangle); the constant-acceleration intervals represent it up to the one interval
    # in which a speed change ends (a loss below one grid step in time)
    n = 401
    u, d1, d2 = _line_problem(n, distance)
    cap = phase_plane.velocity_caps(d1, d2, np.array([vmax]), np.array([1e12]))
    lo, slope, hi = phase_plane.interval_bounds(u, d1, d2, np.array([amax]))
    cap = np.append(np.minimum(cap[:-1], phase_plane.acceleration_cap(lo, slope, hi)), 0.0)
    law = phase_plane.ConstantAcceleration(u, phase_plane.optimal_speed(u, cap, lo, slope, hi))
    expected = distance / vmax + vmax / amax if distance >= vmax ** 2 / amax else 2 * math.sqrt(distance / amax)
    assert expected * (1 - 1e-12) <= law.duration_s <= expected * (1 + 2.0 / n)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(3, 200), seed=st.integers(0, 2 ** 31 - 1))
def test_the_vectorised_phase_plane_equals_the_loop(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 4))
    u = np.sort(rng.uniform(0.0, 5.0, n))
    assume(np.all(np.diff(u) > 1e-6))
    d1, d2 = rng.normal(size=(n, m)), rng.normal(size=(n, m)) * rng.uniform(0.1, 30.0)
    acc = rng.uniform(0.2, 3.0, m)
    lo, slope, hi = phase_plane.interval_bounds(u, d1, d2, acc)
    cap = np.append(np.minimum(rng.uniform(0.5, 3.0, n - 1), phase_plane.acceleration_cap(lo, slope, hi)), 0.0)
    loop = phase_plane.optimal_speed_loop(u, cap, lo, slope, hi)
    np.testing.assert_allclose(phase_plane.optimal_speed(u, cap, lo, slope, hi), loop, rtol=1e-8,
                               atol=1e-12 * float(np.max(loop, initial=1.0)))


def test_the_acceleration_share_search_looks_below_a_plateau() -> None:
    # T + tau constant above a0 (no share binds there), with its optimum well below: the
    # search must not stop on the plateau
    a0, best = 0.6, 0.15

    def evaluate(alpha: float) -> tuple[float, float]:
        a = min(alpha, a0)
        return 1.0 + (math.log(a / best)) ** 2, 0.0

    chosen = phase_plane.choose_alpha(evaluate)
    assert evaluate(chosen)[0] <= 1.01 * evaluate(best)[0], chosen


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), joint=st.integers(0, 2), factor=st.floats(1.5, 20.0))
def test_raising_one_acceleration_limit_never_slows_the_phase_plane_law(seed: int, joint: int, factor: float) -> None:
    # with a share of each limit, a raised limit made every other coordinate use less
    # (the window is set by the largest acceleration / jerk ratio)
    rng = np.random.default_rng(seed)
    q = np.stack([rng.uniform(-40.0, 40.0, 3) * [1.0, 1.0, 0.005] for _ in range(3)])
    path = Path(polyline_control_points(q, 10))
    u = np.linspace(0.0, path.spans, 200)
    assume(np.min(kin.reach_margins(SEED, path.evaluate(u))) > 6.0)
    assume(np.all(kin.type2_index(SEED, path.evaluate(u), "+++") > 0.3))
    acc = np.array(SEED.limits.max_acceleration_rad_s2) * rng.uniform(0.5, 2.0, 3)
    jerk = np.array(SEED.limits.max_jerk_rad_s3) * rng.uniform(0.5, 2.0, 3)
    raised = acc.copy()
    raised[joint] *= factor

    def duration(a: np.ndarray) -> float:
        limits = dataclasses.replace(SEED.limits, max_acceleration_rad_s2=tuple(a), max_jerk_rad_s3=tuple(jerk))
        problem = TimingProblem.create(dataclasses.replace(SEED, limits=limits), path, "+++")
        return phase_plane.PhasePlane().propose(problem, None).law.duration_s

    assert duration(raised) <= 1.01 * duration(acc)


def test_the_box_filter_averages_the_acceleration_over_its_window() -> None:
    u, d1, d2 = _line_problem(41, 1.0)
    x = phase_plane.optimal_speed(u, np.append(np.full(40, 1.0), 0.0), *phase_plane.interval_bounds(
        u, d1, d2, np.array([4.0])))
    law = phase_plane.ConstantAcceleration(u, x)
    tau = 0.1
    f = law.filtered(tau)
    assert f.joins_up() and f.duration_s == pytest.approx(law.duration_s + tau, rel=1e-12)
    t = np.linspace(0.0, f.duration_s, 301)
    w, wd, wdd, _ = f.evaluate(t)
    i1, p1, v1, _ = law.at(t)
    i0, p0, v0, _ = law.at(t - tau)
    np.testing.assert_allclose(w, (i1 - i0) / tau, atol=1e-12)
    np.testing.assert_allclose(wd, (p1 - p0) / tau, atol=1e-12)
    np.testing.assert_allclose(wdd, (v1 - v0) / tau, atol=1e-9)
    # the trapezoid's acceleration jumps by 4 at most: the filtered jerk is at most 4 / tau
    assert np.max(np.abs(f.jerk)) <= 4.0 / tau * (1 + 1e-9)


def test_the_filter_window_is_the_shortest_that_keeps_the_jerk() -> None:
    u, d1, d2 = _line_problem(41, 1.0)
    law = phase_plane.ConstantAcceleration(u, phase_plane.optimal_speed(
        u, np.append(np.full(40, 1.0), 0.0), *phase_plane.interval_bounds(u, d1, d2, np.array([4.0]))))
    jerk = np.array([40.0])
    tau = phase_plane.filter_window(law, d1, d2, jerk)
    # a trapezoid whose ramps are apart by more than tau: each ramp of 4 needs 4 / (share J)
    assert tau == pytest.approx(4.0 / (phase_plane.JERK_FILTER_SHARE * 40.0), rel=3e-3)
    assert np.max(np.abs(law.filtered(tau).jerk)) <= phase_plane.JERK_FILTER_SHARE * 40.0 * (1 + 1e-6)


# ---------------------------------------------------------------------------------------
# ruckig sections and the minimum-time NLP
# ---------------------------------------------------------------------------------------
@given(st.floats(0.0, 3.0), st.floats(0.0, 3.0), st.floats(0.1, 5.0), st.floats(0.5, 50.0))
def test_reachable_speed_inverts_the_ramp_distance(v0: float, v1: float, amax: float, jmax: float) -> None:
    assume(v1 > v0 + 1e-6)
    length = sections.ramp_distance(v0, v1, amax, jmax)
    assert sections.reachable_speed(v0, length, 10.0, amax, jmax) == pytest.approx(v1, rel=1e-7, abs=1e-9)
    assert sections.reachable_speed(v0, 0.5 * length, 10.0, amax, jmax) < v1


def _ruckig_law(distance: float, vmax: float, amax: float, jmax: float) -> TimeLaw:
    pieces, _ = sections.ruckig_section(0.0, distance, 0.0, 0.0, vmax, amax, jmax)
    p = np.array(pieces)
    return TimeLaw.from_pieces(p[:, 0], p[:, 1], p[:, 2], p[:, 3], p[:, 4], distance)


@pytest.mark.parametrize(("distance", "excess"), [(0.05, 0.01), (0.4, 0.01), (3.0, 0.05)])
def test_nlp_meets_ruckig_s_optimum_on_one_straight_coordinate(distance: float, excess: float) -> None:
    # one coordinate equal to w itself: the NLP's problem is ruckig's rest-to-rest problem
    vmax, amax, jmax = 1.0, 4.0, 40.0
    optimum = ruckig_duration(distance, vmax, amax, jmax)
    pieces = minimum_time.PIECES
    slow = _ruckig_law(distance, vmax / 2, amax / 2, jmax / 2)        # started from a slower law
    w = slow.evaluate(np.linspace(0.0, slow.duration_s, pieces + 1))[0]
    w[0], w[-1] = 0.0, distance
    one, zero = np.ones((pieces + 1, 1)), np.zeros((pieces + 1, 1))
    nodes = jerk_nlp.NodeDerivatives(w, one, zero, zero, zero)
    sol = jerk_nlp.minimum_time_nlp(pieces, 1).solve(nodes, np.stack([one * vmax, one * amax, one * jmax]),
                                                     minimum_time.motion_at(slow, w))
    assert 0.995 * optimum <= float(np.sum(sol.dt_s)) <= (1 + excess) * optimum
    assert np.all(np.abs(sol.a) <= amax * (1 + 1e-6)) and np.all(np.abs(sol.jerk) <= jmax * (1 + 1e-6))
    x = v = a = 0.0
    for dt, j in zip(sol.dt_s, sol.jerk, strict=True):
        x, v, a = x + dt * (v + dt * (a / 2 + dt * j / 6)), v + dt * (a + dt * j / 2), a + dt * j
    assert x == pytest.approx(distance, rel=1e-8) and abs(v) < 1e-8 and abs(a) < 1e-7


def test_nlp_refuses_node_data_of_the_wrong_size() -> None:
    nlp = jerk_nlp.minimum_time_nlp(minimum_time.PIECES, 3)
    z = np.zeros((5, 3))
    with pytest.raises(ValueError, match="size"):
        nlp.solve(jerk_nlp.NodeDerivatives(np.zeros(5), z, z, z, z), np.ones((3, 5, 3)),
                  jerk_nlp.MotionAtNodes(np.ones(4), np.zeros(5), np.zeros(5), np.zeros(4)))


# ---------------------------------------------------------------------------------------
# The certify step
# ---------------------------------------------------------------------------------------
def test_certify_slows_a_law_that_is_too_fast_by_its_excess_and_no_more() -> None:
    problem = TimingProblem.create(SEED, BENT, "+++")
    proposal = phase_plane.PhasePlane().propose(problem, None)
    fair = certification.certify(problem, proposal)
    # the same law made 1.7 times faster: its velocity ratio is 1.7 times, acceleration 2.89
    # times, jerk 4.9 times what it was, and the certify step must undo exactly that
    fast = Proposal("test", proposal.reparam, fair.trajectory.law.slowed(1 / 1.7))
    cert = certification.certify(problem, fast)
    assert cert.slowdown >= 1.7 * (1 - 1e-9)
    assert cert.duration_s == pytest.approx(fair.duration_s, rel=2e-3)
    # (the samples of the faster law fall elsewhere on the path: equal up to that)
    np.testing.assert_allclose(cert.proposed_ratio, fair.ratio * np.array([1.7, 1.7 ** 2, 1.7 ** 3]), rtol=1e-4)
    assert np.all(cert.ratio <= 1.0)
    # and independently: the verifier at another rate
    report = npl.verify(SEED, cert.trajectory.sample_rate(2500.0), mode="+++")
    assert report.ok, report.reasons


def test_certify_checks_the_ends_and_middles_of_short_pieces_and_both_sides_of_knots() -> None:
    problem = TimingProblem.create(SEED, BENT, "+++")
    law = phase_plane.PhasePlane().propose(problem, None).law
    ident = reparam.Reparam.identity(float(BENT.spans))
    times = certification.extra_check_times(law, ident, BENT.spans)
    starts = law.t0_s + 1e-9 * law.piece_durations
    assert np.all(np.isin(np.round(starts, 12), np.round(times, 12)))
    # the knot sides: the path parameter there is within KNOT_OFFSET of each knot
    sides = certification.knot_side_times(law, ident, BENT.spans)
    u = law.evaluate(sides)[0]
    knots = np.arange(1.0, float(BENT.spans))
    np.testing.assert_allclose(np.sort(u), np.sort(np.concatenate([knots - 1e-7, knots + 1e-7])), atol=1e-9)


def test_the_estimate_predicts_the_certified_duration() -> None:
    problem = TimingProblem.create(SEED, BENT, "+++")
    for gen in (phase_plane.PhasePlane(), sections.RuckigSections()):
        proposal = gen.propose(problem, None)
        cert = certification.certify(problem, proposal)
        assert certification.estimate(problem, proposal) == pytest.approx(cert.duration_s, rel=0.01), gen.name
