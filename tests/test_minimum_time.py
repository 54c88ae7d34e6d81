"""The minimum-time NLP (needleplan.jerk_nlp) and the time law it gives (needleplan.timing):
against ruckig's one-dimensional optimum, the sectioned law, the joint limits and its own
building blocks."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Result, Ruckig
from ruckig import Trajectory as RuckigTrajectory

import needleplan as npl
from needleplan import jerk_nlp, timing
from needleplan.path import Path, straight_control_points
from needleplan.robot import Robot

SEED = Robot.default()
#: 41 mm whose joint motion bends (its start and stop phases are the whole move)
CORNER = (Path(straight_control_points(np.array([-11.5, -7.4, -0.58]), np.array([-31.2, 28.9, -0.73]), 10)), "+--")


def _ruckig_duration(distance: float, vmax: float, amax: float, jmax: float) -> float:
    """Time-optimal rest-to-rest duration of one coordinate (ruckig itself, not the package)."""
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [distance]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [vmax], [amax], [jmax]
    out = RuckigTrajectory(1)
    assert Ruckig(1).calculate(inp, out) in (Result.Working, Result.Finished)
    return float(out.duration)


def _ruckig_law(distance: float, vmax: float, amax: float, jmax: float) -> timing.TimeLaw:
    """The same motion as the package's constant-jerk law (a first law to start from)."""
    pieces, duration = timing._ruckig_section(0.0, distance, 0.0, 0.0, vmax, amax, jmax)
    p = np.array(pieces)
    t0 = np.concatenate([[0.0], np.cumsum(p[:, 0])[:-1]])
    return timing.TimeLaw(t0, p[:, 1], p[:, 2], p[:, 3], p[:, 4], duration, distance)


# (distance, largest excess over ruckig): the short moves the NLP is for, and a long cruise,
# where its fixed nodes resolve the ramps coarsely (why long moves keep the sections)
@pytest.mark.parametrize(("distance", "excess"), [(0.05, 0.01), (0.4, 0.01), (3.0, 0.05)])
def test_nlp_meets_ruckig_s_optimum_on_one_straight_coordinate(distance: float, excess: float) -> None:
    # one coordinate equal to w itself (e1 = 1, e2 = e3 = 0): the NLP's problem is ruckig's
    # rest-to-rest problem; distances from jerk-limited to cruising
    vmax, amax, jmax = 1.0, 4.0, 40.0
    optimum = _ruckig_duration(distance, vmax, amax, jmax)
    pieces = timing.REFINE_PIECES
    # nodes and start as the library makes them: from a first law (here one with half the
    # limits), not from the answer
    slow = _ruckig_law(distance, vmax / 2, amax / 2, jmax / 2)
    w = slow.evaluate(np.linspace(0.0, slow.duration_s, pieces + 1))[0]
    w[0], w[-1] = 0.0, distance
    one, zero = np.ones((pieces + 1, 1)), np.zeros((pieces + 1, 1))
    nodes = jerk_nlp.NodeDerivatives(w, one, zero, zero, zero)
    limits = np.stack([one * vmax, one * amax, one * jmax])
    sol = jerk_nlp.minimum_time_nlp(pieces, 1).solve(nodes, limits, timing._motion_at(slow, w))
    # acceleration and jerk are exact at the nodes (linear and constant in a piece); the
    # speed may peak between two nodes, so the NLP may be a hair faster than ruckig; fixed
    # nodes cost a little where ruckig switches its jerk between them
    assert 0.995 * optimum <= float(np.sum(sol.dt_s)) <= (1 + excess) * optimum
    assert np.all(np.abs(sol.a) <= amax * (1 + 1e-6)) and np.all(np.abs(sol.jerk) <= jmax * (1 + 1e-6))
    # the pieces, integrated from rest one after another, arrive at the distance at rest
    x = v = a = 0.0
    for dt, j in zip(sol.dt_s, sol.jerk, strict=True):
        x, v, a = x + dt * (v + dt * (a / 2 + dt * j / 6)), v + dt * (a + dt * j / 2), a + dt * j
    assert x == pytest.approx(distance, rel=1e-8) and abs(v) < 1e-8 and abs(a) < 1e-7


def test_nlp_refuses_node_data_of_the_wrong_size() -> None:
    nlp = jerk_nlp.minimum_time_nlp(timing.REFINE_PIECES, 3)
    z = np.zeros((5, 3))
    with pytest.raises(ValueError, match="size"):
        nlp.solve(jerk_nlp.NodeDerivatives(np.zeros(5), z, z, z, z), np.ones((3, 5, 3)),
                  jerk_nlp.MotionAtNodes(np.ones(4), np.zeros(5), np.zeros(5), np.zeros(4)))


def test_minimum_time_law_beats_the_sectioned_law_where_it_is_weak() -> None:
    path, mode = CORNER
    sectioned = timing.time_parameterize(SEED, path, mode, minimum_time=False).duration_s
    minimum = timing.time_parameterize(SEED, path, mode, minimum_time=True).duration_s
    assert minimum < 0.9 * sectioned, (minimum, sectioned)


def test_by_default_only_short_moves_are_refined() -> None:
    seed = npl.plan(SEED, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30))
    for (path, mode), refined in ((CORNER, True), ((seed.path, seed.mode), False)):
        auto = timing.time_parameterize(SEED, path, mode)
        assert (auto.law.u_end <= timing.REFINE_MAX_W_S) == refined
        forced = timing.time_parameterize(SEED, path, mode, minimum_time=refined)
        assert auto.duration_s == forced.duration_s
    # ... and the refinement really ran (a fallback would equal the sectioned law)
    sectioned = timing.time_parameterize(SEED, *CORNER, minimum_time=False)
    assert timing.time_parameterize(SEED, *CORNER).duration_s < 0.9 * sectioned.duration_s


def test_a_failed_nlp_falls_back_to_the_sectioned_law(monkeypatch: pytest.MonkeyPatch) -> None:
    path, mode = CORNER
    sectioned = timing.time_parameterize(SEED, path, mode, minimum_time=False)
    def fail(*args: object) -> jerk_nlp.MotionAtNodes:
        raise jerk_nlp.MinimumTimeFailed("IPOPT did not converge")

    monkeypatch.setattr(jerk_nlp.MinimumTimeNLP, "solve", fail)
    fallback = timing.time_parameterize(SEED, path, mode, minimum_time=True)
    assert fallback.duration_s == sectioned.duration_s


def test_minimum_time_with_an_extra_coordinate_keeps_its_limit() -> None:
    # the platform's x as a fourth coordinate with a tight speed limit (as the needle tip's)
    path, mode = CORNER
    x_speed = 20.0                                       # mm/s; the move is 19.7 mm in x
    extra = timing.ExtraCoordinate("x", lambda u: tuple(path.evaluate(u, d)[:, 0] for d in (1, 2, 3)),
                                   timing.Limits(np.array([x_speed]), np.array([200.0]), np.array([2000.0])))
    traj, smp = timing.timed_samples(SEED, path, mode, extra=[extra], minimum_time=True)
    u, ud, udd, uddd = traj.parameter(smp.t_s)
    x_rates = timing.chain3(*(path.evaluate(u, d)[:, 0] for d in (1, 2, 3)), ud, udd, uddd)
    for rate, limit in zip(x_rates, (x_speed, 200.0, 2000.0), strict=True):
        assert np.max(np.abs(rate)) <= limit * (1 + 1e-9)
    lim = SEED.limits
    for rate, limit in ((smp.dtheta_rad_s, lim.max_velocity_rad_s), (smp.ddtheta_rad_s2, lim.max_acceleration_rad_s2),
                        (smp.jerk_rad_s3, lim.max_jerk_rad_s3)):
        assert np.all(np.abs(rate) <= np.array(limit) * (1 + 1e-9))
    # slower than without the x limit, faster than the sections with it (the NLP ran)
    assert traj.duration_s > timing.time_parameterize(SEED, path, mode, minimum_time=True).duration_s
    sectioned = timing.time_parameterize(SEED, path, mode, extra=[extra], minimum_time=False)
    assert traj.duration_s < sectioned.duration_s


def test_plan_passes_the_option_on_and_verifies() -> None:
    start, goal = npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)
    fast = npl.plan(SEED, start, goal, options=npl.PlanOptions(minimum_time=True))
    default = npl.plan(SEED, start, goal)
    # verified again independently, at a rate the planner did not use
    again = npl.verify(SEED, fast.sample_rate(1500.0), mode=fast.mode, start=start, goal=goal)
    assert again.ok, again
    assert fast.duration_s < 0.95 * default.duration_s


def _unusual_paths() -> dict[str, tuple[Path, str]]:
    a, b = np.array([-11.5, -7.4, -0.58]), np.array([-31.2, 28.9, -0.73])
    doubled = straight_control_points(a, b, 10)
    doubled = np.vstack([doubled[:1], doubled, doubled[-1:]])       # zero path speed at both ends
    return {"one span": (Path(straight_control_points(a, b, 4)), "+--"),
            "17 spans (more knots than nodes allow)": (Path(straight_control_points(a, b, 20)), "+--"),
            "doubled end points": (Path(doubled), "+--"),
            "a micrometre": (Path(straight_control_points(a, a + np.array([1e-3, 1e-3, 0.0]), 10)), "+--")}


UNUSUAL = _unusual_paths()


def _assert_within_limits(path: Path, mode: str, traj: timing.Trajectory, smp: npl.Samples) -> None:
    lim = SEED.limits
    for rate, limit in ((smp.dtheta_rad_s, lim.max_velocity_rad_s), (smp.ddtheta_rad_s2, lim.max_acceleration_rad_s2),
                        (smp.jerk_rad_s3, lim.max_jerk_rad_s3)):
        assert rate is not None and np.all(np.abs(rate) <= np.array(limit) * (1 + 1e-9))
    # and by the independent verifier, which also checks the differences of the sampled
    # accelerations (a jerk between two samples)
    report = npl.verify(SEED, smp, mode=mode)
    for peak in (report.peak_velocity_ratio, report.peak_acceleration_ratio, report.peak_jerk_ratio):
        assert np.all(peak <= 1.0 + 1e-9), report
    u = traj.parameter(smp.t_s)[0]
    assert np.all(np.diff(u) >= -1e-12) and u[0] == 0.0 and u[-1] == path.spans
    assert smp.dtheta_rad_s is not None and smp.ddtheta_rad_s2 is not None
    assert np.max(np.abs(smp.dtheta_rad_s[[0, -1]])) < 1e-9 and np.max(np.abs(smp.ddtheta_rad_s2[[0, -1]])) < 1e-9


@pytest.mark.parametrize("name", sorted(UNUSUAL))
def test_unusual_paths_are_timed_within_the_limits_and_not_slower(name: str) -> None:
    path, mode = UNUSUAL[name]
    traj, smp = timing.timed_samples(SEED, path, mode, minimum_time=True)
    _assert_within_limits(path, mode, traj, smp)
    assert traj.duration_s <= timing.time_parameterize(SEED, path, mode, minimum_time=False).duration_s


def test_tightening_and_a_second_solve_keep_the_limits(monkeypatch: pytest.MonkeyPatch) -> None:
    # any excess between the nodes now tightens them and solves again (the default only
    # does so above 3 %)
    calls: list[int] = []
    solve = jerk_nlp.MinimumTimeNLP.solve
    monkeypatch.setattr(jerk_nlp.MinimumTimeNLP, "solve", lambda *a: calls.append(1) or solve(*a))
    monkeypatch.setattr(timing, "REFINE_TIGHTEN", 1.0)
    sectioned = timing.time_parameterize(SEED, *CORNER, minimum_time=False).duration_s
    traj, smp = timing.timed_samples(SEED, *CORNER, minimum_time=True)
    assert len(calls) == 2
    _assert_within_limits(*CORNER, traj, smp)
    assert traj.duration_s < 0.9 * sectioned


def test_without_slowing_down_a_law_over_a_limit_is_not_returned(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(timing, "REFINE_SLOW_ROUNDS", 0)
    for path, mode in (CORNER, UNUSUAL["one span"]):
        traj, smp = timing.timed_samples(SEED, path, mode, minimum_time=True)
        _assert_within_limits(path, mode, traj, smp)


def test_a_law_not_faster_than_the_first_is_not_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    # the NLP's answer made slower than any first law: the sections are used instead
    solve = jerk_nlp.MinimumTimeNLP.solve

    def slow(*args: object) -> jerk_nlp.MotionAtNodes:
        sol = solve(*args)                              # type: ignore[arg-type]
        c = 10.0
        return jerk_nlp.MotionAtNodes(sol.dt_s * c, sol.v / c, sol.a / c ** 2, sol.jerk / c ** 3)

    monkeypatch.setattr(jerk_nlp.MinimumTimeNLP, "solve", slow)
    sectioned = timing.time_parameterize(SEED, *CORNER, minimum_time=False)
    assert timing.time_parameterize(SEED, *CORNER, minimum_time=True).duration_s == sectioned.duration_s


@pytest.mark.parametrize("minimum_time", [False, True])
def test_knot_side_times_are_where_the_path_passes_beside_each_knot(minimum_time: bool) -> None:
    seed = npl.plan(SEED, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30))
    traj = timing.time_parameterize(SEED, seed.path, seed.mode, minimum_time=minimum_time)
    t = timing._knot_side_times(traj.law, traj.reparam, seed.path.spans)
    knots = np.arange(1.0, float(seed.path.spans))
    expected = np.concatenate([knots - timing.KNOT_OFFSET, knots + timing.KNOT_OFFSET])
    np.testing.assert_allclose(traj.parameter(t)[0], expected, atol=1e-9)


def test_plan_options_refuse_a_non_boolean_minimum_time() -> None:
    with pytest.raises(npl.InputError, match="minimum_time"):
        npl.PlanOptions(minimum_time="no")  # type: ignore[arg-type]


def test_insertion_with_the_minimum_time_law_verifies() -> None:
    options = npl.PlanOptions(minimum_time=True)
    r = npl.plan_insertion(SEED, (10.0, 40.0), entry=(0.0, 0.0), retract=True, options=options)
    default = npl.plan_insertion(SEED, (10.0, 40.0), entry=(0.0, 0.0), retract=True)
    # verified again independently, at 1 kHz (the task's own check runs at 250 Hz)
    again = npl.verify(SEED, r.sample_rate(1000.0), mode=r.mode)
    assert again.ok, again
    assert r.duration_s <= default.duration_s


@settings(max_examples=25, deadline=None)
@given(factor=st.floats(1.0, 4.0))
def test_a_slowed_law_scales_each_joint_derivative_by_its_power(factor: float) -> None:
    path, mode = CORNER
    traj = timing.time_parameterize(SEED, path, mode, minimum_time=True)
    slow = timing.Trajectory(SEED, path, mode, traj.reparam, traj.law.slowed(factor))
    t = np.linspace(0.0, traj.duration_s, 301)
    a, b = traj.sample(t), slow.sample(t * factor)
    np.testing.assert_allclose(b.poses, a.poses, atol=1e-9)
    # the joint jerk comes from differences of theta' with step 1e-4 (timing.path_joint_derivatives):
    # moving u by rounding changes it by ~1e-5 of its largest value, hence its tolerance
    for n, (x, y), tol in zip((1, 2, 3), ((a.dtheta_rad_s, b.dtheta_rad_s), (a.ddtheta_rad_s2, b.ddtheta_rad_s2),
                                          (a.jerk_rad_s3, b.jerk_rad_s3)), (1e-9, 1e-7, 1e-4), strict=True):
        assert x is not None and y is not None
        np.testing.assert_allclose(y * factor ** n, x, rtol=0, atol=tol * float(np.max(np.abs(x))))


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_min_speed_is_the_smallest_speed_of_the_pieces(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    dt, v0, a0, jerk = rng.uniform(0.05, 1.0, n), rng.uniform(-1, 1, n), rng.uniform(-3, 3, n), rng.uniform(-20, 20, n)
    t0 = np.concatenate([[0.0], np.cumsum(dt)[:-1]])
    law = timing.TimeLaw(t0, np.zeros(n), v0, a0, jerk, float(np.sum(dt)), 1.0)
    # dense sampling of each piece's speed quadratic, independently of the law's evaluate
    s = np.linspace(0.0, 1.0, 20001)[None, :] * dt[:, None]
    dense = np.min(v0[:, None] + a0[:, None] * s + 0.5 * jerk[:, None] * s ** 2)
    assert law.min_speed() <= dense + 1e-12
    assert law.min_speed() == pytest.approx(dense, abs=1e-6)


def test_concurrent_refinements_agree() -> None:
    path, mode = CORNER
    expected = timing.time_parameterize(SEED, path, mode, minimum_time=True).duration_s
    out: list[float] = []
    errors: list[BaseException] = []

    def run() -> None:
        try:
            for _ in range(3):
                out.append(timing.time_parameterize(SEED, path, mode, minimum_time=True).duration_s)
        except BaseException as e:   # reported below
            errors.append(e)

    threads = [threading.Thread(target=run) for _ in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    assert out == [expected] * 12
