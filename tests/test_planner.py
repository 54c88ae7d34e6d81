"""The planner end to end: refusals, verified plans, properties over random requests."""

from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np
import pytest
from conftest import reverify
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.errors import (
    InfeasibleError,
    InputError,
    MarginError,
    PlanningFailedError,
    SingularityError,
    UnreachableError,
)
from needleplan.path import straight_control_points
from needleplan.planning import Planner, PlanOptions, check_path, get_planner, plan
from needleplan.planning.path_nlp import get_nlp
from needleplan.robot import JointLimits, Robot, coursework_layout
from needleplan.verification import verify

SEED = Robot.default()
START = npl.Pose.from_deg(0, 0, 0)
GOAL = npl.Pose.from_deg(60, 60, 30)


@pytest.fixture(scope="module")
def seed_plan() -> npl.PlanResult:
    return plan(SEED, START, GOAL)


def test_seed_move_is_verified_and_exact(seed_plan: npl.PlanResult) -> None:
    r = seed_plan
    assert not reverify(SEED, r)
    smp = r.sample_rate(1000.0)
    np.testing.assert_allclose(smp.poses[0], START.as_array(), atol=1e-12)
    np.testing.assert_allclose(smp.poses[-1], GOAL.as_array(), atol=1e-9)
    assert smp.t_s[-1] == pytest.approx(r.duration_s)
    # at rest at both ends
    assert np.max(np.abs(smp.dtheta_rad_s[[0, -1]])) < 1e-9
    assert np.max(np.abs(smp.ddtheta_rad_s2[[0, -1]])) < 1e-9
    # the joint angles are the IK of the poses in the plan's mode
    th = kin.joint_angles(SEED, smp.poses, r.mode)
    np.testing.assert_allclose(np.angle(np.exp(1j * (smp.theta_rad - th))), 0.0, atol=1e-9)


def test_auto_mode_picks_the_best_objective(seed_plan: npl.PlanResult) -> None:
    r = seed_plan
    assert r.mode in r.mode_costs
    assert r.mode_costs[r.mode] == min(r.mode_costs.values())
    # every mode skipped by its lower bound really could not beat the winner
    for a in r.attempts:
        if a.status == "skipped":
            assert a.cost >= r.cost
    # the lower bound is a bound for every mode that was solved
    nlp = get_nlp(SEED)
    for m, c in r.mode_costs.items():
        assert nlp.cost_lower_bound(START.as_array(), GOAL.as_array(), m) <= c + 1e-9
    # and auto agrees with planning the chosen mode explicitly
    again = plan(SEED, START, GOAL, mode=r.mode)
    assert again.cost == pytest.approx(r.cost, rel=1e-6)


def test_independent_reverification_at_another_rate(seed_plan: npl.PlanResult) -> None:
    smp = seed_plan.sample(np.linspace(0.0, seed_plan.duration_s, 3777))
    rep = verify(SEED, smp, mode=seed_plan.mode, start=START, goal=GOAL)
    assert rep.ok, rep.reasons
    assert np.all(rep.peak_velocity_ratio <= 1.0) and np.all(rep.peak_jerk_ratio <= 1.0)
    # the dominant joint really uses its velocity limit (the time law is not lazy)
    assert np.max(rep.peak_velocity_ratio) > 0.85


def test_every_point_between_samples_keeps_the_margins(seed_plan: npl.PlanResult) -> None:
    path = seed_plan.path
    u = np.linspace(0.0, path.spans, 200_001)
    q = path.evaluate(u)
    assert np.min(kin.reach_margins(SEED, q)) >= SEED.planning.reach_margin_mm
    idx = kin.type2_index(SEED, q, seed_plan.mode)
    assert np.all(np.sign(idx) == np.sign(idx[0])) and np.min(np.abs(idx)) >= SEED.planning.type2_min


def test_check_path_catches_a_path_that_dips() -> None:
    # a straight line from (0,0,0) to a pose across the reach boundary region: construct a
    # path through an unreachable pose and check it is refused with the leg named
    q = straight_control_points(np.array([0.0, 0.0, 0.0]), np.array([150.0, 0.0, 0.0]), 12)
    chk = check_path(SEED, npl.Path(q), "+++", 1.0)
    assert not chk.ok
    assert any(v.constraint == "reach_margin" for v in chk.violations)


def test_unreachable_goal_names_leg_and_distance() -> None:
    with pytest.raises(UnreachableError) as e:
        plan(SEED, START, npl.Pose.from_deg(400, 0, 0))
    msg = str(e.value)
    assert "goal" in msg and "too far" in msg and "leg" in msg
    v = e.value.violations[0]
    assert v.constraint == "reach" and v.leg in (1, 2, 3) and v.amount > 0


def test_goal_inside_reach_margin_is_refused_with_amount() -> None:
    # walk along +x until the smallest reach margin is between 0 and 5 mm
    xs = np.linspace(0, 200, 4001)
    m = np.min(kin.reach_margins(SEED, np.stack([xs, 0 * xs, 0 * xs], 1)), axis=1)
    x = float(xs[np.flatnonzero((m > 1.0) & (m < 4.0))[0]])
    with pytest.raises(MarginError) as e:
        plan(SEED, START, npl.Pose(x, 0.0, 0.0))
    assert "reach margin" in str(e.value) and "short by" in str(e.value)


def _opposite_pair(mode: str) -> tuple[np.ndarray, np.ndarray]:
    g = np.stack(np.meshgrid(np.linspace(-120, 120, 49), np.linspace(-120, 120, 49), [0.0, 0.5, -0.5],
                             indexing="ij"), -1).reshape(-1, 3)
    idx = kin.type2_index(SEED, g, mode)
    ok = np.min(kin.reach_margins(SEED, g), 1) > 10
    pos = g[ok & (idx > 0.5)]
    neg = g[ok & (idx < -0.5)]
    return pos[0], neg[0]


def test_auto_mode_lists_only_modes_a_fixed_mode_plan_accepts() -> None:
    # a start just inside the type-2 slack of mode +++: with strict_start a plan in +++
    # refuses it, so the modes that auto may choose (and the hint of that refusal) must not
    # list +++; by default it is planned out of the slack
    q, g = np.array([-112.334, 10.0, 0.0]), np.zeros(3)
    tmin = SEED.planning.type2_min
    assert tmin < kin.type2_index(SEED, q, "+++") < tmin + 1e-4
    diag = get_planner(SEED).diagnose(q, g)
    ok = diag.modes
    assert "+++" not in ok and "within 0.0001" in diag.why["+++"][0].message
    assert "+++" in get_planner(SEED).diagnose(q, g, recover=True).modes
    res = plan(SEED, q, g, mode="+++")
    assert res.recovered and "type-2" in res.recovered[0]
    assert verify(SEED, res.sample_rate(1000.0), mode="+++", start=q, goal=g, recover_start=True).ok
    with pytest.raises(MarginError) as exc:
        plan(SEED, q, g, mode="+++", options=PlanOptions(strict_start=True))
    head, sep, listed = str(exc.value).partition("Working modes in which both ends are feasible: ")
    assert sep, str(exc.value)                                   # the hint is there ...
    assert "+++" not in {m.strip(" .") for m in listed.split(",")} and set(ok) == \
        {m.strip(" .") for m in listed.split(",")}               # ... and lists what auto may choose


def test_opposite_sides_of_a_singularity_are_refused_before_optimising() -> None:
    a, b = _opposite_pair("+++")
    planner = Planner(SEED)
    with pytest.raises(SingularityError) as e:
        planner.plan(a, b, mode="+++")
    assert "opposite sides of a type-2 singularity" in str(e.value)
    assert "no continuous motion exists" in str(e.value)


@pytest.mark.parametrize("bad", [(np.nan, 0, 0), (0, 0), "abc", (0, 0, np.inf)])
def test_malformed_poses_are_input_errors(bad: object) -> None:
    with pytest.raises(InputError):
        plan(SEED, bad, GOAL)


def test_malformed_mode_is_an_input_error() -> None:
    with pytest.raises(InputError):
        plan(SEED, START, GOAL, mode="++")


def test_orientation_wraps_the_short_way() -> None:
    r = plan(SEED, npl.Pose.from_deg(0, 0, 350), npl.Pose.from_deg(10, 0, 5))
    # 350 deg is -10 deg: the platform turns by +15 deg, not by -345 deg
    assert r.start.phi_deg == pytest.approx(-10.0)
    assert r.goal.phi_deg == pytest.approx(5.0)


def test_joint_position_limits_are_kept() -> None:
    free = plan(SEED, START, GOAL, mode="+++")
    th = free.sample_rate(200.0).theta_rad
    lo, hi = th.min(axis=0), th.max(axis=0)
    # a range that the free plan's joint 1 leaves by 1 deg on its high side, if it could
    # move straight; the limited robot must keep it
    lim = JointLimits(position_min_rad=tuple(lo - 0.5), position_max_rad=tuple(hi + 0.5))
    limited = dataclasses.replace(SEED, limits=lim)
    r = plan(limited, START, GOAL, mode="+++")
    th2 = r.sample_rate(1000.0).theta_rad
    assert np.all(th2 >= np.asarray(lim.position_min_rad) - 1e-12)
    assert np.all(th2 <= np.asarray(lim.position_max_rad) + 1e-12)


def test_nlp_is_built_once_and_reused() -> None:
    a = get_nlp(SEED)
    plan(SEED, START, GOAL)
    assert get_nlp(SEED) is a
    assert get_planner(SEED) is get_planner(SEED)


def test_no_nan_reaches_the_solver_from_any_guess() -> None:
    nlp = get_nlp(SEED)
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.normal(scale=[400, 400, 4], size=(nlp.size.n_ctrl, 3))
        g, f = nlp.evaluate(q, q[0], q[-1], np.array([1.0, -1.0, 1.0]), 1.0)
        assert np.all(np.isfinite(g)) and math.isfinite(f)


def test_threads_give_the_serial_results() -> None:
    goals = [npl.Pose.from_deg(x, y, p) for x, y, p in [(40, 10, 10), (-30, 20, -10), (20, -40, 15), (0, 50, 0)]]
    serial = [plan(SEED, START, g).sample_rate(100.0).theta_rad for g in goals]
    out: list[np.ndarray | None] = [None] * len(goals)

    def work(i: int) -> None:
        out[i] = plan(SEED, START, goals[i]).sample_rate(100.0).theta_rad

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(goals))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(serial, out, strict=True):
        assert b is not None
        np.testing.assert_array_equal(a, b)


def _feasible_pose(data: st.DataObject, robot: Robot) -> np.ndarray:
    x = data.draw(st.floats(-110, 110))
    y = data.draw(st.floats(-110, 110))
    phi = data.draw(st.floats(-0.7, 0.7))
    return np.array([x, y, phi])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_random_requests_verify_or_refuse_with_a_reason(data: st.DataObject) -> None:
    s = _feasible_pose(data, SEED)
    g = _feasible_pose(data, SEED)
    mode = data.draw(st.sampled_from([None, *kin.MODES]))
    try:
        r = plan(SEED, s, g, mode=mode)
    except InfeasibleError as exc:
        assert str(exc)
        assert isinstance(exc, UnreachableError | MarginError | SingularityError | PlanningFailedError
                          | npl.NoFeasibleModeError)
        return
    smp = r.sample_rate(1300.0)
    rep = verify(SEED, smp, mode=r.mode, start=r.start, goal=r.goal)
    assert rep.ok, rep.reasons
    assert mode is None or r.mode == mode


def test_other_geometry_plans() -> None:
    irregular = Robot(
        base_points_mm=((260.0, -150.0), (-240.0, -130.0), (10.0, 300.0)),
        platform_points_mm=((110.0, -60.0), (-115.0, -70.0), (5.0, 125.0)),
        proximal_mm=(170.0, 175.0, 165.0), distal_mm=(130.0, 135.0, 128.0),
    )
    r = plan(irregular, (0.0, 0.0, 0.0), (30.0, 20.0, 0.2))
    assert not reverify(irregular, r)


def test_options_are_part_of_the_cache_key() -> None:
    a = get_planner(SEED, PlanOptions())
    b = get_planner(SEED, PlanOptions(max_hubs=2))
    assert a is not b


def test_tip_half_plane_refuses_ends_beyond_it() -> None:
    hp = npl.HalfPlaneGuard((0.0, 1.0), 0.0)
    with pytest.raises(MarginError) as e:
        plan(SEED, (-60.0, -2.0, 0.0), (60.0, 2.0, 0.0), guard=hp)
    assert e.value.violations[0].constraint == "guard"
    assert e.value.violations[0].amount == pytest.approx(2.0)


def test_tip_half_plane_is_kept_and_checked() -> None:
    hp = npl.HalfPlaneGuard((0.0, 1.0), 0.0)
    r = plan(SEED, (-60.0, 2.0, 0.0), (60.0, 2.0, 0.3), guard=hp)
    u = np.linspace(0.0, r.path.spans, 20001)
    assert np.min(hp.side_mm(r.path.evaluate(u))) >= 0.0
    # a path that dips below the line between its ends is caught by the dense check
    q = straight_control_points(np.array([-60.0, 5.0, 0.0]), np.array([60.0, 5.0, 0.0]), 12)
    q[5:7, 1] = -20.0
    chk = check_path(SEED, npl.Path(q), "+++", 1.0, guard=hp)
    assert any(v.constraint == "guard" for v in chk.violations)


# Two requests from the tail campaign (benchmarks/tail.py, 350 requests, seed 5).
IRREGULAR = Robot(base_points_mm=((240.0, -160.0), (-265.0, -120.0), (20.0, 300.0)),
                  platform_points_mm=((105.0, -70.0), (-120.0, -55.0), (10.0, 125.0)),
                  proximal_mm=(175.0, 165.0, 170.0), distal_mm=(135.0, 125.0, 140.0))


def test_auto_mode_skips_detours_where_the_grid_connects_nothing_once_a_mode_planned() -> None:
    # ++- has the smallest lower bound, but its feasibility grid connects nothing and its
    # straight line does not converge; +-+ plans from its straight line. Breadth first, the
    # +-+ plan is found before any ++- detour, and those are then skipped, not solved.
    r = plan(IRREGULAR, (-17.507353668236146, -94.30651805996752, 0.46678819639528735),
             (-14.06827496502934, 94.33016206857529, 0.6636190998681947), "auto")
    assert not reverify(IRREGULAR, r)
    assert r.mode == "+-+"
    first_plan = next(k for k, a in enumerate(r.attempts) if a.mode == "+-+" and a.success)
    detours = [(k, a) for k, a in enumerate(r.attempts) if a.mode == "++-" and a.guess.startswith("detour via")]
    assert detours and all(a.status == "skipped" and a.iterations == 0 and k > first_plan for k, a in detours)
    assert r.attempts[0].mode == "++-" and not r.attempts[0].success


def test_a_mode_goes_on_to_its_next_guess_when_the_dense_check_rejects_a_solution() -> None:
    base = Robot.default()
    th0 = kin.joint_angles(base, np.zeros(3), "+++")
    ranged = dataclasses.replace(
        base,
        limits=JointLimits(max_velocity_rad_s=tuple(np.radians([30.0, 45.0, 25.0])),
                           max_acceleration_rad_s2=tuple(np.radians([120.0, 200.0, 90.0])),
                           max_jerk_rad_s3=tuple(np.radians([1200.0, 2500.0, 800.0])),
                           position_min_rad=tuple(th0 - np.radians(100.0)),
                           position_max_rad=tuple(th0 + np.radians(100.0))),
        planning=npl.PlanningMargins(reach_margin_mm=8.0, type2_min=0.3))
    start = (44.41059934692957, 96.29582139240809, 0.2443607301644001)
    goal = (25.86212937368431, 12.992773713597265, -1.0358218580517309)
    try:
        attempts = plan(ranged, start, goal, "+-+").attempts
    except PlanningFailedError as exc:
        attempts = exc.attempts
    guesses = [a.guess for a in attempts]
    rejected = guesses.index("dense check")
    assert guesses[0] == "grid search" and attempts[0].success
    # after the grid path's tightening fails, the straight line and the detours are solved
    assert "straight line" in guesses[rejected:]
    later = [a for a in attempts[rejected:] if a.guess == "straight line" or a.guess.startswith("detour via")]
    assert later and all(a.iterations > 0 for a in later)


# Two requests from a campaign (benchmarks/campaign.py, 4,000 requests, seed 7).
LONG_DISTAL = Robot(coursework_layout(290.0), coursework_layout(130.0), (170.0,) * 3, (160.0,) * 3)


def test_a_mode_whose_plan_costs_far_above_its_bound_tries_its_next_guess() -> None:
    # -+- plans first from the feasibility grid, a long way round (its objective over ten
    # times its lower bound); its straight line plans much shorter and faster
    r = plan(LONG_DISTAL, npl.Pose.from_deg(164.71529876738268, -29.230403332086507, 15.25508186995016),
             npl.Pose.from_deg(-23.603617022600545, 98.08922433525153, 4.40924067800151), "auto")
    assert not reverify(LONG_DISTAL, r)
    guesses = [(a.mode, a.guess, a.success) for a in r.attempts]
    grid = guesses.index(("-+-", "grid search", True))
    assert ("-+-", "straight line", True) in guesses[grid:]
    assert r.mode == "-+-" and r.cost < 0.2 * r.attempts[grid].cost
    assert r.path.length_mm(LONG_DISTAL.platform_rho_mm) < 1.05 * math.dist(
        *(np.array([p.x_mm, p.y_mm]) for p in (r.start, r.goal))) + 60.0


def test_a_request_in_one_mode_gets_a_third_solution_before_it_is_refused() -> None:
    # in a fixed mode no other mode can answer: two solutions rejected by the dense check
    # (and their tightenings failed), a third guess plans
    r = plan(IRREGULAR, npl.Pose.from_deg(17.609609663580603, 135.1898966911439, -5.692626025207062),
             npl.Pose.from_deg(-23.48391627566262, 118.8363346631052, 30.12201483705644), "+-+")
    assert not reverify(IRREGULAR, r)
    assert sum(a.status == "rejected" for a in r.attempts) >= 2


def test_the_plan_returned_is_the_cheapest_verified_one() -> None:
    # ++- solved below +--'s verified plan, but the dense check's re-solve raised its cost
    # above it: the cheaper verified plan stays
    robot = Robot.default()
    r = plan(robot, npl.Pose(6.724358721092813, -17.11608833739799, -0.7446811297498219),
             npl.Pose(0.24249089863402418, 53.64195639828105, 0.32114458866020135), "auto")
    assert not reverify(robot, r)
    assert r.cost <= min(r.mode_costs.values()) + 1e-9
