"""Timing a path (npl.time_parameterize): the limits hold, the duration lies between
physical bounds and near the optimum, raising a limit never slows a move, a path is never
refused for timing, and every generator's outcome is reported."""

from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Result, Ruckig
from ruckig import Trajectory as RuckigTrajectory

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.path import Path, polyline_control_points, straight_control_points
from needleplan.timing import Generator, NoProposal, Proposal, jerk_nlp, phase_plane
from needleplan.timing.derivatives import TimingProblem, path_joint_derivatives

SEED = npl.Robot.default()


def _paths() -> dict[str, tuple[Path, str]]:
    seed = npl.plan(SEED, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30), mode="+++")
    short = Path(straight_control_points(np.array([-45.0, 23.0, -0.63]), np.array([-49.4, 16.7, -0.68]), 10))
    bend = Path(polyline_control_points(np.array([[-40.0, -20.0, 0.1], [10.0, -40.0, 0.3], [40.0, 20.0, -0.2]]), 10))
    corner = Path(straight_control_points(np.array([-11.5, -7.4, -0.58]), np.array([-31.2, 28.9, -0.73]), 10))
    return {"reference move": (seed.path, seed.mode), "short straight move": (short, "+++"), "bent path": (bend, "+++"),
            "short move with bending joints": (corner, "+--")}


PATHS = _paths()


def with_limits(robot: npl.Robot, velocity: float = 1.0, acceleration: float = 1.0, jerk: float = 1.0,
                per_joint: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> npl.Robot:
    """The robot with its limits scaled (per joint when ``per_joint`` gives three factor rows)."""
    lim = robot.limits
    f = per_joint or (np.full(3, velocity), np.full(3, acceleration), np.full(3, jerk))
    scaled = [tuple(float(x * k) for x, k in zip(base, fac, strict=True)) for base, fac in
              zip((lim.max_velocity_rad_s, lim.max_acceleration_rad_s2, lim.max_jerk_rad_s3), f, strict=True)]
    return dataclasses.replace(robot, limits=dataclasses.replace(lim, max_velocity_rad_s=scaled[0],
                                                                 max_acceleration_rad_s2=scaled[1],
                                                                 max_jerk_rad_s3=scaled[2]))


def assert_within_limits(robot: npl.Robot, path: Path, mode: str, timing: npl.Timing) -> None:
    """The limits hold at the certified samples, and by the independent verifier at a rate
    the certify step did not use; the motion follows the path from rest to rest."""
    lim = robot.limits
    smp = timing.samples
    for rate, limit in ((smp.dtheta_rad_s, lim.max_velocity_rad_s), (smp.ddtheta_rad_s2, lim.max_acceleration_rad_s2),
                        (smp.jerk_rad_s3, lim.max_jerk_rad_s3)):
        assert rate is not None and np.all(np.abs(rate) <= np.array(limit) * (1 + 1e-9))
    again = timing.trajectory.sample_rate(1733.0)
    report = npl.verify(robot, again, mode=mode, start=path.start, goal=path.goal)
    assert report.ok, report.reasons
    u = timing.trajectory.parameter(smp.t_s)[0]
    assert np.all(np.diff(u) >= -1e-12) and u[0] == 0.0 and u[-1] == path.spans
    np.testing.assert_allclose(smp.poses, path.evaluate(u), atol=1e-12)


@pytest.mark.parametrize("name", sorted(PATHS))
@pytest.mark.parametrize("minimum_time", [False, True])
def test_timed_path_keeps_every_limit(name: str, minimum_time: bool) -> None:
    path, mode = PATHS[name]
    assert_within_limits(SEED, path, mode, npl.time_parameterize(SEED, path, mode, minimum_time=minimum_time))


# ---------------------------------------------------------------------------------------
# Bounds and optimality
# ---------------------------------------------------------------------------------------
def _joints_alone_s(robot: npl.Robot, travel_rad: np.ndarray) -> float:
    """Time-optimal rest-to-rest motion of every joint on its own (ruckig, no path)."""
    lim = robot.limits
    inp = InputParameter(3)
    inp.current_position, inp.target_position = [0.0] * 3, [float(x) for x in travel_rad]
    inp.max_velocity = list(lim.max_velocity_rad_s)
    inp.max_acceleration = list(lim.max_acceleration_rad_s2)
    inp.max_jerk = list(lim.max_jerk_rad_s3)
    out = RuckigTrajectory(3)
    assert Ruckig(3).calculate(inp, out) in (Result.Working, Result.Finished)
    return float(out.duration)


def velocity_acceleration_optimum(robot: npl.Robot, path: Path, mode: str, samples: int = 2001) -> float:
    """Time-optimal duration along the path under the velocity and acceleration limits alone:
    forward and backward passes on x = u_dot**2 at every grid point, written here apart from
    the package (joint derivatives by differences of the IK)."""
    lim = robot.limits
    vel, accl = np.array(lim.max_velocity_rad_s), np.array(lim.max_acceleration_rad_s2)
    u = np.linspace(0.0, path.spans, samples)
    th = np.unwrap(kin.joint_angles(robot, path.evaluate(u), mode), axis=0)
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


@pytest.mark.parametrize("name", sorted(PATHS))
def test_duration_lies_between_physical_bounds(name: str) -> None:
    path, mode = PATHS[name]
    timing = npl.time_parameterize(SEED, path, mode)
    smp = timing.samples
    # no motion along the path beats each joint moving alone, nor the velocity limits
    # integrated along the path, nor the velocity-and-acceleration optimum
    assert timing.duration_s >= _joints_alone_s(SEED, smp.theta_rad[-1] - smp.theta_rad[0]) * (1 - 1e-6)
    u = np.linspace(0.0, path.spans, 2001)
    _, d1, _, _ = path_joint_derivatives(SEED, path, u, mode)
    crawl = np.max(np.abs(d1) / np.array(SEED.limits.max_velocity_rad_s), axis=1)
    assert timing.duration_s >= float(np.sum(0.5 * (crawl[1:] + crawl[:-1]) * np.diff(u))) * (1 - 1e-3)


@pytest.mark.parametrize("name", ["reference move", "bent path"])
def test_a_generous_jerk_limit_approaches_the_velocity_acceleration_optimum(name: str) -> None:
    # with the jerk limit at 100 times the default, the jerk-limited optimum is within a few
    # percent of the velocity-and-acceleration optimum: the law must be within 5 % of it
    path, mode = PATHS[name]
    robot = with_limits(SEED, jerk=100.0)
    optimum = velocity_acceleration_optimum(robot, path, mode)
    duration = npl.time_parameterize(robot, path, mode).duration_s
    assert optimum * (1 - 2e-3) <= duration <= 1.05 * optimum, (duration, optimum)


def test_seed_move_is_within_the_goal_of_the_optimum_at_the_default_limits() -> None:
    path, mode = PATHS["reference move"]
    optimum = velocity_acceleration_optimum(SEED, path, mode)
    assert npl.time_parameterize(SEED, path, mode).duration_s <= 1.2 * optimum


# ---------------------------------------------------------------------------------------
# Raising a limit never makes a move slower
# ---------------------------------------------------------------------------------------
def _random_path(rng: np.random.Generator) -> tuple[Path, str]:
    """A short or long straight or bent path inside the coursework robot's +++ workspace."""
    while True:
        a = rng.uniform([-60.0, -60.0, -0.4], [60.0, 60.0, 0.4])
        b = a + rng.uniform(-1, 1, 3) * rng.choice([8.0, 30.0, 80.0]) * np.array([1.0, 1.0, 0.01])
        mid = (a + b) / 2 + rng.normal(0, 5, 3) * np.array([1.0, 1.0, 0.01])
        path = Path(polyline_control_points(np.stack([a, mid, b]), 10))
        q = path.evaluate(np.linspace(0.0, path.spans, 200))
        idx = kin.type2_index(SEED, q, "+++")
        if np.min(kin.reach_margins(SEED, q)) > 6.0 and np.all(idx > 0.3):
            return path, "+++"


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31 - 1), which=st.sampled_from(["velocity", "acceleration", "jerk"]),
       joint=st.sampled_from([0, 1, 2, None]), factor=st.floats(1.05, 20.0))
def test_raising_a_limit_never_slows_a_move_by_more_than_1_percent(seed: int, which: str, joint: int | None,
                                                                    factor: float) -> None:
    rng = np.random.default_rng(seed)
    path, mode = _random_path(rng)
    base = with_limits(SEED, per_joint=tuple(rng.uniform(0.5, 2.0, (3, 3))))    # type: ignore[arg-type]
    rows = {"velocity": 0, "acceleration": 1, "jerk": 2}
    fac = np.ones((3, 3))
    fac[rows[which], :] = factor if joint is None else 1.0
    if joint is not None:
        fac[rows[which], joint] = factor
    raised = with_limits(base, per_joint=(fac[0], fac[1], fac[2]))
    before = npl.time_parameterize(base, path, mode).duration_s
    after = npl.time_parameterize(raised, path, mode).duration_s
    assert after <= 1.01 * before, (which, joint, factor, before, after)


# ---------------------------------------------------------------------------------------
# Never refused for timing
# ---------------------------------------------------------------------------------------
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1))
def test_a_short_straight_move_with_per_joint_limits_is_always_timed(seed: int) -> None:
    # per-joint limits of very different sizes on a short straight move (the time law used
    # to give up after its rounds of scaling sections)
    rng = np.random.default_rng(seed)
    robot = with_limits(SEED, per_joint=tuple(10 ** rng.uniform(-1.0, 1.0, (3, 3))))    # type: ignore[arg-type]
    a = rng.uniform([-50.0, -50.0, -0.3], [50.0, 50.0, 0.3])
    d = rng.normal(size=2)
    b = a + np.append(d / np.linalg.norm(d) * rng.uniform(2.0, 20.0), rng.uniform(-0.05, 0.05))
    path = Path(straight_control_points(a, b, 10))
    assert npl.check_path(robot, path, "+++", 1.0).ok
    timing = npl.time_parameterize(robot, path, "+++")
    assert_within_limits(robot, path, "+++", timing)


class _Refuses(Generator):
    name = "refuses"

    def propose(self, problem: TimingProblem, incumbent: object) -> npl.timing.Proposal:  # type: ignore[override]
        raise NoProposal("refuses: on purpose")


def test_when_no_generator_proposes_the_single_section_does() -> None:
    path, mode = PATHS["bent path"]
    timing = npl.time_parameterize(SEED, path, mode, generators=[_Refuses()], minimum_time=False)
    assert timing.generator == "single section"
    assert [c.status for c in timing.candidates] == ["no proposal", "certified"]
    assert "on purpose" in timing.candidates[0].reason
    assert_within_limits(SEED, path, mode, timing)


def test_a_failed_minimum_time_nlp_leaves_the_fastest_base_law(monkeypatch: pytest.MonkeyPatch) -> None:
    path, mode = PATHS["short move with bending joints"]
    base = npl.time_parameterize(SEED, path, mode, minimum_time=False)

    def fail(*args: object) -> jerk_nlp.MotionAtNodes:
        raise jerk_nlp.MinimumTimeFailed("IPOPT did not converge")

    monkeypatch.setattr(jerk_nlp.MinimumTimeNLP, "solve", fail)
    timing = npl.time_parameterize(SEED, path, mode, minimum_time=True)
    assert timing.duration_s == base.duration_s
    assert timing.candidates[-1].status == "no proposal" and "IPOPT" in timing.candidates[-1].reason


def test_the_phase_plane_law_is_refined_first_and_the_next_base_law_only_where_that_fails(
        monkeypatch: pytest.MonkeyPatch) -> None:
    path, mode = PATHS["short move with bending joints"]
    base = npl.time_parameterize(SEED, path, mode, minimum_time=False)
    # each base law's duration, or where it was not certified the proposal's (certifying
    # only slows one down): both are near enough to the fastest to be refined
    bases = {c.generator: c.proposed_s if math.isnan(c.certified_s) else c.certified_s for c in base.candidates}
    assert max(bases.values()) <= 1.05 * min(bases.values())
    timing = npl.time_parameterize(SEED, path, mode, minimum_time=True)
    refined = [c for c in timing.candidates if c.generator.startswith("minimum-time NLP")]
    # its refinement beats both base laws, so the sections' law is not refined
    assert [c.generator for c in refined] == ["minimum-time NLP from phase plane"]
    assert refined[0].certified_s < min(bases.values())
    assert_within_limits(SEED, path, mode, timing)

    from needleplan.timing import minimum_time

    def fails_from_the_phase_plane(self: minimum_time.MinimumTime, problem: TimingProblem,
                                   incumbent: object) -> object:
        if incumbent.proposal.generator == "phase plane":  # type: ignore[attr-defined]
            raise NoProposal("failed on purpose")
        return original(self, problem, incumbent)

    def slower_from_the_phase_plane(self: minimum_time.MinimumTime, problem: TimingProblem,
                                    incumbent: object) -> object:
        if incumbent.proposal.generator == "phase plane":  # type: ignore[attr-defined]
            traj = incumbent.trajectory  # type: ignore[attr-defined]
            return Proposal(self.name, traj.reparam, traj.law.slowed(1.1))   # certified, but slower
        return original(self, problem, incumbent)

    original = minimum_time.MinimumTime.propose
    for patched, status in ((fails_from_the_phase_plane, "no proposal"), (slower_from_the_phase_plane, "certified")):
        monkeypatch.setattr(minimum_time.MinimumTime, "propose", patched)
        timing = npl.time_parameterize(SEED, path, mode, minimum_time=True)
        refined = [c for c in timing.candidates if c.generator.startswith("minimum-time NLP")]
        assert [(c.generator, c.status) for c in refined] == [
            ("minimum-time NLP from phase plane", status), ("minimum-time NLP from ruckig sections", "certified")]
        assert timing.generator == "minimum-time NLP from ruckig sections"
        assert timing.duration_s < min(bases.values())
        assert_within_limits(SEED, path, mode, timing)


@pytest.mark.parametrize("name", ["one span", "doubled end points", "a micrometre", "17 spans"])
def test_unusual_paths_are_timed_within_the_limits(name: str) -> None:
    a, b = np.array([-11.5, -7.4, -0.58]), np.array([-31.2, 28.9, -0.73])
    doubled = straight_control_points(a, b, 10)
    path = {"one span": Path(straight_control_points(a, b, 4)),
            "doubled end points": Path(np.vstack([doubled[:1], doubled, doubled[-1:]])),   # zero speed at the ends
            "a micrometre": Path(straight_control_points(a, a + np.array([1e-3, 1e-3, 0.0]), 10)),
            "17 spans": Path(straight_control_points(a, b, 20))}[name]
    for minimum_time in (False, True):
        assert_within_limits(SEED, path, "+--", npl.time_parameterize(SEED, path, "+--", minimum_time=minimum_time))


# ---------------------------------------------------------------------------------------
# Generators, reports, extras, threads
# ---------------------------------------------------------------------------------------
def test_the_fastest_certified_law_wins_and_every_candidate_is_reported() -> None:
    for name, (path, mode) in PATHS.items():
        timing = npl.time_parameterize(SEED, path, mode, minimum_time=True)
        certified = [c for c in timing.candidates if c.status == "certified"]
        assert certified, name
        best = min(certified, key=lambda c: c.certified_s)
        assert timing.generator == best.generator and timing.duration_s == best.certified_s, name
        # a proposal left uncertified was estimated no faster than the winner
        for c in timing.candidates:
            if c.status == "proposed":
                assert c.estimated_s >= 0.99 * timing.duration_s, (name, c)
        assert [c.generator for c in timing.candidates][:2] == ["phase plane", "ruckig sections"]


def test_the_minimum_time_nlp_gains_on_a_short_move_and_runs_there_by_default() -> None:
    path, mode = PATHS["short move with bending joints"]
    base = npl.time_parameterize(SEED, path, mode, minimum_time=False)
    default = npl.time_parameterize(SEED, path, mode)
    assert default.generator.startswith("minimum-time NLP") and default.duration_s < 0.95 * base.duration_s
    long_path, long_mode = PATHS["reference move"]
    assert not any(c.generator.startswith("minimum-time NLP") for c in npl.time_parameterize(SEED, long_path, long_mode).candidates)


def test_an_extra_coordinate_keeps_its_own_limits() -> None:
    # the platform's x as a fourth coordinate with a tight speed limit (as the needle tip's)
    path, mode = PATHS["short move with bending joints"]
    x_limits = (20.0, 200.0, 2000.0)
    extra = npl.ExtraCoordinate("x", lambda u: tuple(path.evaluate(u, d)[:, 0] for d in (1, 2, 3)),
                                npl.Limits(*(np.array([x]) for x in x_limits)))
    for minimum_time in (False, True):
        timing = npl.time_parameterize(SEED, path, mode, extra=[extra], minimum_time=minimum_time)
        t = np.linspace(0.0, timing.duration_s, 4001)
        u, ud, udd, uddd = timing.trajectory.parameter(t)
        x1, x2, x3 = (path.evaluate(u, d)[:, 0] for d in (1, 2, 3))
        rates = (x1 * ud, x2 * ud ** 2 + x1 * udd, x3 * ud ** 3 + 3 * x2 * ud * udd + x1 * uddd)
        for rate, limit in zip(rates, x_limits, strict=True):
            assert np.max(np.abs(rate)) <= limit * (1 + 1e-6)
        assert timing.duration_s > npl.time_parameterize(SEED, path, mode, minimum_time=minimum_time).duration_s


def test_speed_scaling_of_all_three_limits_runs_the_same_motion_slower() -> None:
    # velocity, acceleration and jerk limits scaled by s, s**2, s**3: exactly 1/s times the
    # duration of the phase-plane law (its every step is homogeneous in time)
    path, mode = PATHS["bent path"]
    s = 0.5
    problem = TimingProblem.create(SEED, path, mode)
    fast = phase_plane.PhasePlane().propose(problem, None).law.duration_s
    slow_robot = with_limits(SEED, s, s ** 2, s ** 3)
    slow = phase_plane.PhasePlane().propose(TimingProblem.create(slow_robot, path, mode), None).law.duration_s
    assert slow == pytest.approx(fast / s, rel=1e-6)


def test_concurrent_timings_agree() -> None:
    path, mode = PATHS["short move with bending joints"]
    expected = npl.time_parameterize(SEED, path, mode, minimum_time=True).duration_s
    out: list[float] = []
    errors: list[BaseException] = []

    def run() -> None:
        try:
            for _ in range(3):
                out.append(npl.time_parameterize(SEED, path, mode, minimum_time=True).duration_s)
        except BaseException as e:   # reported below
            errors.append(e)

    threads = [threading.Thread(target=run) for _ in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    assert out == [expected] * 12


def test_plan_and_insertion_pass_the_minimum_time_option_on() -> None:
    start, goal = npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)
    fast = npl.plan(SEED, start, goal, options=npl.PlanOptions(minimum_time=True))
    default = npl.plan(SEED, start, goal)
    again = npl.verify(SEED, fast.sample_rate(1500.0), mode=fast.mode, start=start, goal=goal)
    assert again.ok, again.reasons
    assert fast.duration_s <= default.duration_s
    assert any(c.generator.startswith("minimum-time NLP") for c in fast.timing)
    ins = npl.plan_insertion(SEED, (10.0, 40.0), entry=(0.0, 0.0), retract=True,
                             options=npl.PlanOptions(minimum_time=True))
    assert npl.verify(SEED, ins.sample_rate(1000.0), mode=ins.mode).ok
    with pytest.raises(npl.InputError, match="minimum_time"):
        npl.PlanOptions(minimum_time="no")  # type: ignore[arg-type]
    assert math.isfinite(fast.duration_s)


def test_a_long_move_whose_base_laws_needed_slowing_is_refined_by_default() -> None:
    # a campaign move (benchmarks/campaign.py, seed 2, request 8275) on an irregular robot: it
    # would cruise for over SHORT_MOVE_S, but both base laws had to be slowed by over
    # REFINE_SLOWDOWN to be certified, so the minimum-time NLP refines them by default
    from needleplan.timing.parameterize import (
        REFINE_SLOWDOWN,
        REFINE_WITHIN,
        SHORT_MOVE_S,
        cruise_time_s,
    )

    robot = npl.Robot(base_points_mm=((240.0, -160.0), (-265.0, -120.0), (20.0, 300.0)),
                      platform_points_mm=((105.0, -70.0), (-120.0, -55.0), (10.0, 125.0)),
                      proximal_mm=(175.0, 165.0, 170.0), distal_mm=(135.0, 125.0, 140.0))
    res = npl.plan(robot, npl.Pose.from_deg(43.483814691341614, 79.98837407863145, 42.34444981073479),
                   npl.Pose.from_deg(-4.735357332199935, 51.82099645423987, -8.803923000242179), "++-")
    assert cruise_time_s(TimingProblem.create(robot, res.path, "++-")) > SHORT_MOVE_S
    base = npl.time_parameterize(robot, res.path, "++-", minimum_time=False)
    assert min(c.slowdown for c in base.candidates if c.status == "certified") > REFINE_SLOWDOWN
    default = npl.time_parameterize(robot, res.path, "++-")
    assert default.generator.startswith("minimum-time NLP from ")
    assert default.duration_s < 0.97 * base.duration_s
    # a longer move refines every certified base law within REFINE_WITHIN of the fastest,
    # whether or not the first refinement beats them all
    near = [c.generator for c in base.candidates if c.status == "certified"
            and c.certified_s <= (1.0 + REFINE_WITHIN) * base.duration_s]
    assert len(near) == 2
    assert sorted(c.generator for c in default.candidates if c.generator.startswith("minimum-time NLP")) == sorted(
        f"minimum-time NLP from {g}" for g in near)
    assert res.duration_s == pytest.approx(default.duration_s, rel=1e-9)
