"""Planning for the physical robot: its working mode and type-2 side, starts from its joint
encoders (turns included), joint ranges on the continuous angles, recovery from a start
inside a margin, and speed scaling."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import reverify
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.cli import main
from needleplan.errors import AssemblyError, InputError, MarginError, SingularityError
from needleplan.robot import AssemblyConfig, JointLimits, Robot

ROBOT = Robot.default()
START, GOAL = npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)
ENCODERS_DEG = (103.72330901, -16.27669099, -136.27669099)      # the coursework robot at (0, 0, 0) in +++


def with_assembly(mode: str, sign: float = 1.0, robot: Robot = ROBOT) -> Robot:
    return dataclasses.replace(robot, assembly=AssemblyConfig(mode, sign))


def continuous(theta: np.ndarray) -> bool:
    """No step of a quarter turn between consecutive samples."""
    return bool(np.all(np.abs(np.diff(theta, axis=0)) < math.pi / 2))


# ---------------------------------------------------------------------------------------
# the working mode the robot is assembled in
# ---------------------------------------------------------------------------------------
def test_the_default_mode_is_the_robots_own() -> None:
    res = npl.plan(ROBOT, START, GOAL)
    assert res.mode == "+++" == res.robot_mode and not res.mode_differs
    other = with_assembly("++-", float(np.sign(kin.type2_index(ROBOT, START, "++-"))))
    res2 = npl.plan(other, START, GOAL)
    assert res2.mode == "++-" and not res2.mode_differs
    # the joint angles are the IK in that mode, not in the coursework robot's
    assert np.allclose(res2.start_theta_rad, kin.joint_angles(other, START, "++-"), atol=1e-12)


def test_auto_is_explicit_and_says_when_it_differs(capsys: pytest.CaptureFixture[str]) -> None:
    res = npl.plan(ROBOT, START, GOAL, "auto")
    assert res.mode_differs == (res.mode != "+++")
    assert main(["plan", "--from", "0,0,0", "--to", "60,60,30", "--mode", "auto", "--json"]) == 0
    import json
    d = json.loads(capsys.readouterr().out)
    assert d["mode_chosen"] == "auto" and d["robot_mode"] == "+++" and d["mode_differs"] == (d["mode"] != "+++")
    assert main(["plan", "--from", "0,0,0", "--to", "60,60,30", "--mode", "auto"]) == 0
    out = capsys.readouterr().out
    assert ("NOTE: the robot is assembled in mode +++" in out) == (d["mode"] != "+++")


def test_repeated_plans_to_nearby_goals_keep_the_robots_mode() -> None:
    rng = np.random.default_rng(3)
    modes = {npl.plan(ROBOT, START, npl.Pose.from_deg(60 + dx, 60 + dy, 30)).mode
             for dx, dy in rng.uniform(-3, 3, (8, 2))}
    assert modes == {"+++"}


def test_a_start_on_the_other_type2_side_is_refused_in_the_robots_mode() -> None:
    # (35.44, 132.27, 0) is on the - side of +++: the robot (assembled on +) cannot be there
    q = np.array([35.4421, 132.272, 0.0])
    assert kin.type2_index(ROBOT, q, "+++") < -0.2
    with pytest.raises(SingularityError) as e:
        npl.plan(ROBOT, q, np.array([30.0, 120.0, 0.0]))
    assert "assembled on the + side" in str(e.value) and e.value.violations[0].constraint == "type2_side"
    # a robot assembled on the - side plans it
    minus = with_assembly("+++", -1.0)
    res = npl.plan(minus, q, np.array([30.0, 120.0, 0.0]))
    assert res.mode == "+++" and not reverify(minus, res)
    assert np.all(kin.type2_index(minus, res.sample_rate(200.0).poses, "+++") < 0)


# ---------------------------------------------------------------------------------------
# starts from the joint encoders
# ---------------------------------------------------------------------------------------
def test_a_joint_start_begins_at_exactly_those_angles_turns_included(capsys: pytest.CaptureFixture[str]) -> None:
    for turns in ((0, 0, 0), (1, 0, 0), (-1, 2, 1)):
        theta = np.radians(ENCODERS_DEG) + 2 * math.pi * np.array(turns)
        res = npl.plan(ROBOT, npl.JointState(tuple(theta)), GOAL)
        smp = res.sample_rate(1000.0)
        assert np.array_equal(smp.theta_rad[0], theta)                 # exactly, not to rounding
        assert np.allclose(smp.poses[0], [0.0, 0.0, 0.0], atol=1e-6)   # FK of the encoders
        assert continuous(smp.theta_rad)
        # the end: the IK of the goal, counted in the same turns
        end = kin.joint_angles(ROBOT, GOAL, "+++")
        assert np.allclose(smp.theta_rad[-1], end + 2 * math.pi * np.array(turns), atol=1e-9)
        rep = npl.verify(ROBOT, smp, mode="+++", goal=GOAL, start_theta_rad=theta)
        assert rep.ok, rep.reasons
    assert main(["plan", "--from-joints", "463.72,-16.28,-136.28", "--to", "60,60,30", "--json"]) == 0
    import json
    d = json.loads(capsys.readouterr().out)
    assert d["start_theta_deg"] == pytest.approx([463.72, -16.28, -136.28], abs=1e-9)


@settings(max_examples=12, suppress_health_check=[HealthCheck.too_slow])
@given(x=st.floats(-60, 60), y=st.floats(-60, 60), phi=st.floats(-0.4, 0.4),
       turns=st.tuples(*(st.integers(-3, 3),) * 3))
def test_joint_starts_anywhere_in_the_robots_workspace(x: float, y: float, phi: float,
                                                      turns: tuple[int, int, int]) -> None:
    p = np.array([x, y, phi])
    if np.min(kin.reach_margins(ROBOT, p)) < 6.0 or kin.type2_index(ROBOT, p, "+++") < 0.3:
        return
    theta = kin.joint_angles(ROBOT, p, "+++") + 2 * math.pi * np.array(turns)
    goal = p + np.array([5.0, -4.0, 0.05])
    try:
        res = npl.plan(ROBOT, npl.JointState(tuple(theta), near=npl.Pose(*p)), goal)
    except npl.InfeasibleError:
        return
    smp = res.sample_rate(1000.0)
    assert np.array_equal(smp.theta_rad[0], theta)
    assert np.allclose(smp.poses[0], p, atol=1e-6)
    assert continuous(smp.theta_rad)
    assert npl.verify(ROBOT, smp, mode="+++", start_theta_rad=theta).ok


def _ambiguous_encoders() -> tuple[np.ndarray, list[npl.Assembly]]:
    """Joint angles with two assemblies in +++ on the + side (searched on a grid)."""
    for x in np.arange(-80.0, 81.0, 20.0):
        for y in np.arange(-80.0, 81.0, 20.0):
            for phi in np.radians([-40.0, -20.0, 20.0, 40.0]):
                q = np.array([x, y, phi])
                if np.min(kin.reach_margins(ROBOT, q)) <= 0 or kin.type2_index(ROBOT, q, "+++") <= 0:
                    continue
                th = kin.joint_angles(ROBOT, q, "+++")
                same = [a for a in kin.fk(ROBOT, th) if a.mode == "+++" and a.type2_index > 0]
                if len(same) > 1:
                    return th, same
    raise AssertionError("no ambiguous encoder angles on the grid")


def test_several_assemblies_need_near_and_none_is_listed(capsys: pytest.CaptureFixture[str]) -> None:
    th, same = _ambiguous_encoders()
    with pytest.raises(AssemblyError) as e:
        npl.plan(ROBOT, npl.JointState(tuple(th)), GOAL)
    msg = str(e.value)
    assert f"{len(same)} assemblies in working mode +++" in msg and "near" in msg
    for a in same:
        assert f"{a.pose.x_mm:.3f}, {a.pose.y_mm:.3f}" in msg
    for a in same:
        pick = npl.JointState(tuple(th), near=npl.Pose(a.pose.x_mm + 1.0, a.pose.y_mm, a.pose.phi_rad))
        try:
            res = npl.plan(ROBOT, pick, a.pose.as_array() + [2.0, 0.0, 0.0])
        except npl.InfeasibleError as exc:           # that assembly's neighbourhood may be blocked
            assert "assemblies" not in str(exc)
            continue
        assert np.allclose(res.start.as_array(), a.pose.as_array(), atol=1e-6)
    deg = ",".join(f"{math.degrees(v):.10f}" for v in th)
    assert main(["plan", "--from-joints", deg, "--to", "60,60,30"]) == 3
    assert "assemblies in working mode +++" in capsys.readouterr().err


def test_encoders_that_close_no_loop_name_the_leg_and_the_gap(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(AssemblyError) as e:
        npl.plan(ROBOT, npl.JointState.from_deg(0.0, 0.0, 0.0), GOAL)
    v = e.value.violations[0]
    assert v.constraint == "closure" and v.leg in (1, 2, 3) and v.unit == "mm" and v.amount > 1.0
    # independently: no platform placement closes that leg better (a dense search over poses)
    m = kin.elbow_points(ROBOT, np.zeros(3))
    xs = np.linspace(-300, 300, 121)
    phis = np.radians(np.arange(0, 360, 3))
    g = np.stack(np.meshgrid(xs, xs, phis, indexing="ij"), -1).reshape(-1, 3)
    gaps = np.abs(np.linalg.norm(kin.platform_points(ROBOT, g) - m, axis=-1) - ROBOT.l2)
    grid_best = float(np.min(np.max(gaps, axis=1)))
    # the search comes within 0.5 mm of the grid's best, and the grid (5 mm, 3 deg) within 7 mm of it
    assert grid_best - 7.0 <= v.amount <= grid_best + 0.5
    assert main(["plan", "--from-joints", "0,0,0", "--to", "60,60,30"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"leg {v.leg}" in err and "mm" in err


@pytest.mark.parametrize("args", [["--from-joints", "1,2"], ["--from-joints", "a,b,c"], ["--from-joints", "nan,0,0"],
                                  ["--from", "0,0,0", "--from-joints", "0,0,0"], ["--from", "0,0,0", "--near", "0,0,0"],
                                  ["--from-joints", "1e9,0,0"]])
def test_bad_joint_starts_exit_2(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", *args, "--to", "60,60,30"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_a_joint_start_fixes_the_mode() -> None:
    with pytest.raises(InputError, match="fixes the working mode"):
        npl.plan(ROBOT, npl.JointState.from_deg(*ENCODERS_DEG), GOAL, "auto")


# ---------------------------------------------------------------------------------------
# joint ranges on the continuous angle
# ---------------------------------------------------------------------------------------
# in mode -+- (type-2 side +), joint 1 runs from about -148 deg to -194 deg along this move
Q0, Q1 = np.array([-40.0, -30.0, math.radians(-10.0)]), np.array([30.0, 40.0, math.radians(15.0)])


def ranged(lo_deg: list[float], hi_deg: list[float]) -> Robot:
    r = with_assembly("-+-", 1.0)
    return dataclasses.replace(r, limits=JointLimits(position_min_rad=tuple(np.radians(lo_deg)),
                                                    position_max_rad=tuple(np.radians(hi_deg))))


def test_joint_1_crosses_minus_180_inside_a_range_that_crosses_it() -> None:
    free = ranged([-math.inf] * 3, [math.inf] * 3)
    base = npl.plan(free, Q0, Q1)
    th = base.sample_rate(500.0).theta_rad
    assert th[:, 0].min() < -math.pi < th[:, 0].max() and continuous(th)      # it does cross
    robot = ranged([-270.0, -math.inf, -math.inf], [90.0, math.inf, math.inf])
    res = npl.plan(robot, Q0, Q1)
    smp = res.sample_rate(1000.0)
    assert np.all(np.degrees(smp.theta_rad[:, 0]) >= -270.0) and np.all(np.degrees(smp.theta_rad[:, 0]) <= 90.0)
    assert not reverify(robot, res)


def test_the_full_circle_is_no_range() -> None:
    # an older robot file's [-180, 180] must not stop joint 1 at +-180 (issue: [180, 180, 179.9])
    robot = ranged([-180.0, -180.0, -179.9], [180.0, 180.0, 179.9])
    assert not robot.limits.position_limited(0) and robot.limits.position_limited(2)
    res = npl.plan(robot, Q0, Q1)
    assert res.sample_rate(500.0).theta_rad[:, 0].min() < -math.pi and not reverify(robot, res)


def test_a_range_the_move_must_leave_is_refused_with_the_joint_and_amount() -> None:
    robot = ranged([-185.0, -math.inf, -math.inf], [0.0, math.inf, math.inf])
    with pytest.raises(npl.InfeasibleError) as e:
        npl.plan(robot, Q0, Q1)
    assert "joint 1" in str(e.value)


def test_a_start_outside_its_range_is_refused_with_the_joint_and_amount() -> None:
    th0 = kin.joint_angles(ROBOT, START, "+++")
    robot = dataclasses.replace(ROBOT, limits=JointLimits(
        position_min_rad=(th0[0] + math.radians(2.0), -math.inf, -math.inf),
        position_max_rad=(th0[0] + math.radians(90.0), math.inf, math.inf)))
    with pytest.raises(MarginError) as e:
        npl.plan(robot, START, GOAL)
    v = [x for x in e.value.violations if x.constraint == "joint_position"]
    assert v and v[0].leg == 1 and v[0].amount == pytest.approx(2.0, abs=1e-6) and v[0].unit == "deg"
    # one turn further on, the same encoder reading is inside the range
    turned = npl.JointState(tuple(th0 + [2 * math.pi, 0.0, 0.0]))
    robot2 = dataclasses.replace(robot, limits=JointLimits(
        position_min_rad=(th0[0] + 2 * math.pi - 1.0, -math.inf, -math.inf),
        position_max_rad=(th0[0] + 2 * math.pi + 1.0, math.inf, math.inf)))
    res = npl.plan(robot2, turned, GOAL)
    assert res.sample_rate(100.0).theta_rad[0, 0] == pytest.approx(th0[0] + 2 * math.pi, abs=1e-12)
    with pytest.raises(MarginError):
        npl.plan(robot2, START, GOAL)                          # the same pose, counted in no turns


# ---------------------------------------------------------------------------------------
# speed scaling
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("c", [2.0, 4.0, 1.25])
def test_a_uniform_scaling_runs_exactly_c_times_slower(c: float) -> None:
    full = npl.plan(ROBOT, START, GOAL)
    opts = npl.PlanOptions(velocity_scaling=1 / c, acceleration_scaling=1 / c ** 2, jerk_scaling=1 / c ** 3)
    slow = npl.plan(ROBOT, START, GOAL, options=opts)
    assert slow.duration_s == pytest.approx(c * full.duration_s, rel=1e-12)
    t = np.linspace(0.0, full.duration_s, 50)
    a, b = full.sample(t), slow.sample(c * t)
    assert np.allclose(a.poses, b.poses, atol=1e-9)
    assert np.allclose(a.dtheta_rad_s / c, b.dtheta_rad_s, atol=1e-9)
    assert np.allclose(a.ddtheta_rad_s2 / c ** 2, b.ddtheta_rad_s2, atol=1e-9)


@settings(max_examples=10, suppress_health_check=[HealthCheck.too_slow])
@given(sv=st.floats(0.1, 1.0), sa=st.floats(0.1, 1.0), sj=st.floats(0.1, 1.0))
def test_any_scaling_keeps_the_scaled_limits_and_is_no_slower_than_slowing_down(sv: float, sa: float,
                                                                                sj: float) -> None:
    full = npl.plan(ROBOT, START, GOAL)
    res = npl.plan(ROBOT, START, GOAL, options=npl.PlanOptions(velocity_scaling=sv, acceleration_scaling=sa,
                                                               jerk_scaling=sj))
    c = max(1 / sv, sa ** -0.5, sj ** (-1 / 3))
    assert full.duration_s * (1 - 1e-9) <= res.duration_s <= c * full.duration_s * (1 + 1e-9)
    smp = res.sample_rate(1000.0)
    lim = ROBOT.limits
    assert np.all(np.abs(smp.dtheta_rad_s) <= np.array(lim.max_velocity_rad_s) * sv * (1 + 1e-6))
    assert np.all(np.abs(smp.ddtheta_rad_s2) <= np.array(lim.max_acceleration_rad_s2) * sa * (1 + 1e-6))
    assert np.all(np.abs(smp.jerk_rad_s3) <= np.array(lim.max_jerk_rad_s3) * sj * (1 + 1e-6))


@pytest.mark.parametrize("value", ["0", "1.5", "-0.5", "nan", "x"])
def test_bad_scalings_exit_2(value: str, capsys: pytest.CaptureFixture[str], tmp_path: object) -> None:
    assert main(["plan", "--from", "0,0,0", "--to", "60,60,30", "--velocity-scaling", value]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--velocity-scaling" in err
    with pytest.raises(InputError):
        npl.PlanOptions(jerk_scaling=float(value) if value != "x" else value)  # type: ignore[arg-type]
