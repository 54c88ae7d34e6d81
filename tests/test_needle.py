"""Needle insertion tasks (needleplan.needle): geometry, entry choice, phases, refusals."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import reverify
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import needleplan as npl
from needleplan import InsertionError, check_path, needle
from needleplan import kinematics as kin
from needleplan.errors import (
    CollisionError,
    InfeasibleError,
    InputError,
    MarginError,
    SingularityError,
    UnreachableError,
)
from needleplan.io import read_trajectory_csv, write_csv
from needleplan.needle.entry import ENTRY_TOL_MM
from needleplan.needle.geometry import LINE_TOLERANCE_MM
from needleplan.robot import Needle, Robot
from needleplan.verification import verify

TARGET = (10.0, 40.0)
ENTRY = (0.0, 0.0)
SEGMENT = ((-40.0, 0.0), (40.0, -10.0))
SINGULAR_START = (-35.13459872, -2.36944409, 0.76917952)    # type-2 sign '-' in +++ (pre-insertion: '+')


def _robot_with(needle_: Needle) -> Robot:
    r = Robot.default()
    return Robot(r.base_points_mm, r.platform_points_mm, r.proximal_mm, r.distal_mm, r.limits, r.planning, needle_)


def _tip_independent(robot: Robot, poses: np.ndarray) -> np.ndarray:
    """Tip from the pose columns, written out here (not via needle.tip_position)."""
    tx, ty = robot.needle.tip_mm
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return np.column_stack([poses[:, 0] + c * tx - s * ty, poses[:, 1] + s * tx + c * ty])


def _distance_to_line(points: np.ndarray, a: np.ndarray, d: np.ndarray) -> np.ndarray:
    r = points - a
    return np.abs(r[:, 0] * d[1] - r[:, 1] * d[0])


@pytest.fixture(scope="module")
def single(robot: Robot) -> needle.InsertionResult:
    return npl.plan_insertion(robot, TARGET, entry=ENTRY, retract=True)


@pytest.fixture(scope="module")
def offset_robot() -> Robot:
    """A needle whose tip is off the platform centre and whose axis is not the default."""
    return _robot_with(Needle(tip_mm=(15.0, 25.0), axis_rad=math.radians(70.0), insertion_speed_mm_s=8.0,
                              insertion_acceleration_mm_s2=30.0, insertion_jerk_mm_s3=300.0))


@pytest.fixture(scope="module")
def offset(offset_robot: Robot) -> needle.InsertionResult:
    # the start has the tip (15, 25) mm off the centre: (-20, -35, 0) puts it outside the skin line
    return npl.plan_insertion(offset_robot, (5.0, 30.0), entry=(-5.0, 0.0), retract=True, standoff_mm=6.0,
                              start=(-20.0, -35.0, 0.0))


# ---------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(x=st.floats(-200, 200), y=st.floats(-200, 200), a=st.floats(-4, 4),
       tx=st.floats(-50, 50), ty=st.floats(-50, 50), axis=st.floats(-3.2, 3.2))
def test_pose_for_tip_inverts_tip_and_direction(x: float, y: float, a: float, tx: float, ty: float,
                                                axis: float) -> None:
    r = _robot_with(Needle(tip_mm=(tx, ty), axis_rad=axis))
    q = needle.pose_for_tip(r, (x, y), a)
    assert -math.pi < q[2] <= math.pi
    assert np.allclose(needle.tip_position(r, q), (x, y), atol=1e-9)
    assert math.isclose(math.remainder(float(needle.needle_direction(r, q)) - a, 2 * math.pi), 0.0, abs_tol=1e-12)
    assert np.allclose(_tip_independent(r, q[None]), [(x, y)], atol=1e-9)


def test_default_needle_points_along_platform_y(robot: Robot) -> None:
    assert needle.tip_position(robot, (3.0, 4.0, 0.7)).tolist() == [3.0, 4.0]
    assert math.isclose(float(needle.needle_direction(robot, (0, 0, 0))), math.pi / 2)
    line = needle.insertion_line(robot, (0.0, 0.0), (0.0, 40.0), 10.0)
    assert np.allclose(line.pre_pose, (0.0, -10.0, 0.0)) and np.allclose(line.final_pose, (0.0, 40.0, 0.0))
    assert line.depth_mm == 40.0


def test_insertion_line_poses(offset_robot: Robot) -> None:
    line = needle.insertion_line(offset_robot, (-5.0, 0.0), (5.0, 30.0), 6.0)
    d = np.array([10.0, 30.0]) / math.hypot(10.0, 30.0)
    assert np.allclose(line.direction, d)
    assert np.allclose(needle.tip_position(offset_robot, line.pre_pose), np.array([-5.0, 0.0]) - 6.0 * d)
    assert np.allclose(needle.tip_position(offset_robot, line.final_pose), (5.0, 30.0))
    assert math.isclose(float(needle.needle_direction(offset_robot, line.pre_pose)), math.atan2(d[1], d[0]))


# ---------------------------------------------------------------------------------------
# a single insertion
# ---------------------------------------------------------------------------------------
def test_single_insertion_verified_and_phased(robot: Robot, single: needle.InsertionResult) -> None:
    r = single
    assert not reverify(robot, r)
    assert list(r.phase_durations_s) == ["approach", "insert", "retract"]
    assert math.isclose(r.duration_s, sum(r.phase_durations_s.values()))
    assert math.isclose(r.phase_durations_s["insert"], r.phase_durations_s["retract"])
    # the insertion cannot be faster than the travel at the tip speed limit
    travel = r.depth_mm + r.standoff_mm
    assert r.phase_durations_s["insert"] > travel / robot.needle.insertion_speed_mm_s
    s = r.samples(200.0)
    assert math.isclose(s.duration_s, r.duration_s, rel_tol=1e-12)
    assert np.all(np.diff(s.t_s) > 0)
    rep = verify(robot, s, mode=r.mode, start=r.start, goal=r.pre_pose)
    assert rep.ok, rep.reasons
    assert r.max_line_error_mm <= LINE_TOLERANCE_MM and r.max_axis_error_mm <= LINE_TOLERANCE_MM
    assert 0 < r.max_tip_speed_mm_s <= robot.needle.insertion_speed_mm_s


def test_phase_column_order_and_rest_at_junctions(single: needle.InsertionResult) -> None:
    s = single.samples(100.0)
    ph = s.extra["phase"]
    assert ph[0] == "approach"
    changes = [str(ph[0])] + [str(ph[k]) for k in range(1, len(ph)) if ph[k] != ph[k - 1]]
    assert changes == ["approach", "insert", "retract"]
    assert s.dtheta_rad_s is not None and s.ddtheta_rad_s2 is not None
    for k in (int(np.flatnonzero(ph == "approach")[-1]), int(np.flatnonzero(ph == "insert")[-1]), len(s) - 1):
        assert np.max(np.abs(s.dtheta_rad_s[k])) < 1e-9 and np.max(np.abs(s.ddtheta_rad_s2[k])) < 1e-7
    k_pre = int(np.flatnonzero(ph == "approach")[-1])
    k_fin = int(np.flatnonzero(ph == "insert")[-1])
    assert np.allclose(s.poses[k_pre], single.pre_pose.as_array(), atol=1e-9)
    assert np.allclose(s.poses[k_fin], single.final_pose.as_array(), atol=1e-9)
    assert np.allclose(s.poses[-1], single.pre_pose.as_array(), atol=1e-9)


@pytest.mark.parametrize("which", ["single", "offset"])
def test_tip_and_axis_errors_from_the_written_csv(which: str, request: pytest.FixtureRequest,
                                                  tmp_path: Path) -> None:
    res: needle.InsertionResult = request.getfixturevalue(which)
    path = tmp_path / "ins.csv"
    write_csv(path, res.samples(100.0))
    s = read_trajectory_csv(path)
    rob = res.robot
    tip = _tip_independent(rob, s.poses)
    assert np.allclose(tip, np.column_stack([s.extra["tip_x_mm"], s.extra["tip_y_mm"]]), atol=1e-9)
    assert np.allclose(s.extra["needle_deg"], np.degrees(s.poses[:, 2]) + math.degrees(rob.needle.axis_rad))
    on = s.extra["phase"] != "approach"
    e = np.asarray(res.entry_mm)
    d = np.asarray(res.target_mm) - e
    d = d / np.linalg.norm(d)
    line_err = _distance_to_line(tip[on], e, d)
    a = np.radians(s.extra["needle_deg"][on])
    axis_err = np.abs((e[0] - tip[on, 0]) * np.sin(a) - (e[1] - tip[on, 1]) * np.cos(a))
    assert on.sum() > 100
    assert np.max(line_err) <= 0.01 and np.max(axis_err) <= 0.01
    # the tip really travels the line: from E - standoff d to T
    depth = (tip[on] - e) @ d
    assert math.isclose(float(depth.max()), res.depth_mm, abs_tol=1e-6)
    assert math.isclose(float(depth.min()), -res.standoff_mm, abs_tol=1e-6)


@pytest.mark.parametrize("which", ["single", "offset"])
def test_tip_speed_from_the_csv_within_the_needle_limit(which: str, request: pytest.FixtureRequest,
                                                        tmp_path: Path) -> None:
    res: needle.InsertionResult = request.getfixturevalue(which)
    path = tmp_path / "ins.csv"
    write_csv(path, res.samples(100.0))
    s = read_trajectory_csv(path)
    for phase in ("insert", "retract"):
        k = np.flatnonzero(s.extra["phase"] == phase)
        k = np.concatenate([[k[0] - 1], k])
        tip = np.column_stack([s.extra["tip_x_mm"][k], s.extra["tip_y_mm"][k]])
        speed = np.linalg.norm(np.diff(tip, axis=0), axis=1) / np.diff(s.t_s[k])
        limit = res.robot.needle.insertion_speed_mm_s
        assert np.max(speed) <= limit * (1 + 1e-9)
        assert np.max(speed) > 0.9 * limit           # and the limit is used, not ignored


def test_insertion_meets_joint_limits_and_line_check(robot: Robot, single: needle.InsertionResult) -> None:
    line = needle.insertion_line(robot, single.entry_mm, single.target_mm, single.standoff_mm)
    sign = float(np.sign(kin.type2_index(robot, line.pre_pose, single.mode)))
    assert check_path(robot, line.path(), single.mode, sign).ok
    assert np.all(single.verification.peak_velocity_ratio <= 1.0)
    assert np.all(single.verification.peak_jerk_ratio <= 1.0)


def test_retraction_is_the_time_reverse(single: needle.InsertionResult) -> None:
    ins, ret = single.insertion, single.retraction
    assert ret is not None
    t = np.linspace(0.0, ins.duration_s, 57)
    a, b = ins.sample(t), ret.sample(ins.duration_s - t)
    assert np.allclose(a.poses, b.poses) and np.allclose(a.dtheta_rad_s, -b.dtheta_rad_s)
    assert np.allclose(a.ddtheta_rad_s2, b.ddtheta_rad_s2)


def test_no_retraction_ends_at_the_target(robot: Robot) -> None:
    r = npl.plan_insertion(robot, TARGET, entry=ENTRY)
    assert list(r.phase_durations_s) == ["approach", "insert"] and r.retraction is None
    s = r.samples(100.0)
    assert np.allclose(needle.tip_position(robot, s.poses[-1]), TARGET, atol=1e-9)
    assert set(s.extra["phase"].tolist()) == {"approach", "insert"}


def test_the_robots_working_mode_by_default(robot: Robot, single: needle.InsertionResult) -> None:
    assert single.mode == robot.assembly.working_mode == "+++"
    other = Robot.from_dict({**robot.to_dict(), "assembly": {"working_mode": "---", "type2_sign": -1}})
    r = npl.plan_insertion(other, TARGET, entry=ENTRY)
    assert r.mode == "---" and not reverify(other, r)
    # a start on the other side of the type-2 singularity than the robot is assembled on is refused
    with pytest.raises(SingularityError, match="assembled on the - side"):
        npl.plan_insertion(Robot.from_dict({**robot.to_dict(), "assembly": {"working_mode": "+++",
                                                                             "type2_sign": -1}}), TARGET, entry=ENTRY)


def test_auto_mode_is_the_best_that_serves_every_phase(robot: Robot) -> None:
    single = npl.plan_insertion(robot, TARGET, entry=ENTRY, retract=True, mode="auto")
    line = needle.insertion_line(robot, single.entry_mm, single.target_mm, single.standoff_mm)
    costs = {}
    for m in kin.MODES:
        s0 = np.sign(kin.type2_index(robot, single.start, m))
        s1 = np.sign(kin.type2_index(robot, line.pre_pose, m))
        if not (s0 == s1 and check_path(robot, line.path(), m, float(s1)).ok):
            continue
        try:
            costs[m] = npl.plan(robot, single.start, line.pre_pose, m).cost
        except InfeasibleError:
            continue
    assert single.mode in costs
    assert single.approach.cost <= min(costs.values()) + 1e-6


# ---------------------------------------------------------------------------------------
# the entry on a segment
# ---------------------------------------------------------------------------------------
def test_segment_choice_beats_the_ends_and_reports_the_runner_up(robot: Robot) -> None:
    r = npl.plan_insertion(robot, TARGET, entry_segment=SEGMENT, start=(0.0, -20.0, 0.0), mode="auto")
    ch = r.entry_choice
    assert not reverify(robot, r) and ch.segment_mm is not None
    lam = np.linspace(0, 1, 200)
    e = np.asarray(SEGMENT[0]) + lam[:, None] * (np.subtract(SEGMENT[1], SEGMENT[0]))
    modes = [(m, float(np.sign(kin.type2_index(robot, (0, -20, 0), m)))) for m in kin.MODES]
    sc = needle.entry_objective(robot, TARGET, e, modes=modes)
    assert ch.chosen.margin_mm >= np.max(sc.total_mm) - 1e-9
    ru = ch.runner_up
    assert ru is not None and ru.margin_mm <= ch.chosen.margin_mm
    # a different basin: the objective dips between the two below both
    lo, hi = sorted((ch.chosen.fraction, ru.fraction))
    inner = (lam > lo) & (lam < hi)
    assert inner.any() and np.min(sc.total_mm[inner]) < ru.margin_mm


segment_points = st.tuples(st.floats(-60, 60), st.floats(-40, 10))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(a=segment_points, b=segment_points, tx=st.floats(-40, 40), ty=st.floats(20, 70),
       circle=st.one_of(st.none(), st.tuples(st.floats(-40, 40), st.floats(0, 40), st.floats(1, 10))))
def test_optimiser_at_least_as_good_as_a_dense_scan(a: tuple[float, float], b: tuple[float, float], tx: float,
                                                    ty: float, circle: tuple[float, float, float] | None) -> None:
    robot = Robot.default()
    if math.dist(a, b) < 1.0:
        return
    avoid = [circle] if circle is not None else []
    modes = [(m, float(np.sign(kin.type2_index(robot, (0, 0, 0), m)))) for m in kin.MODES]
    ch = needle.choose_entry(robot, (tx, ty), (a, b), avoid=avoid, modes=modes)
    lam = np.linspace(0, 1, 200)
    e = np.asarray(a) + lam[:, None] * (np.subtract(b, a))
    sc = needle.entry_objective(robot, (tx, ty), e, avoid=avoid, modes=modes)
    # the optimiser refines each peak to ENTRY_TOL_MM of skin; the objective (a smallest margin,
    # mm) changes by at most a few mm per mm of skin at its kinks, so it may miss the scan's best
    # point by that much, never by more
    assert ch.chosen.margin_mm >= np.max(sc.total_mm) - 5.0 * ENTRY_TOL_MM
    # and the reported margin is the objective at the reported entry
    again = needle.entry_objective(robot, (tx, ty), ch.chosen.entry_mm[None], avoid=avoid, modes=modes)
    assert again.total_mm[0] == ch.chosen.margin_mm


def test_objective_parts(robot: Robot) -> None:
    """Reach is exact (the worst point of a segment), clearance the swept shaft's distance
    (from the pre-insertion tip to the target: the default needle has no length), the parts
    term the platform's overlap with a keep-out it covers."""
    line = needle.insertion_line(robot, ENTRY, TARGET, 10.0)
    z = np.linspace(-10.0, line.depth_mm, 20001)
    dense = np.min(kin.reach_margins(robot, line.poses_at_depth(robot, z)))
    sc = needle.entry_objective(robot, TARGET, [ENTRY], avoid=[(20.0, 20.0, 3.0)], modes=[("+++", 1.0)])
    assert math.isclose(sc.reach_mm[0] + robot.planning.reach_margin_mm, dense, abs_tol=1e-3)
    d = np.subtract(TARGET, ENTRY) / np.linalg.norm(TARGET)
    dist = abs((20.0 - 0.0) * d[1] - (20.0 - 0.0) * d[0])
    assert math.isclose(sc.clearance_mm[0], dist - 3.0 - 2.0, rel_tol=1e-12)
    # the platform (centred on the tip) covers the circle all along the line: the parts term is negative
    assert sc.parts_mm[0] < -3.0 and np.isinf(sc.skin_mm[0])
    assert sc.total_mm[0] == min(sc.reach_mm[0], min(sc.type2_mm[0], sc.parts_mm[0]), sc.clearance_mm[0])


# ---------------------------------------------------------------------------------------
# refusals (item 5) and keep-out blocking (item 4)
# ---------------------------------------------------------------------------------------
def test_refuse_target_unreachable_along_every_line(robot: Robot) -> None:
    with pytest.raises(UnreachableError) as exc:
        npl.plan_insertion(robot, (0.0, 250.0), entry_segment=((-40.0, 0.0), (40.0, 0.0)))
    msg = str(exc.value)
    assert "every insertion line" in msg and "leg 1 is too far from depth" in msg
    assert any(v.leg == 1 and v.constraint == "reach" for v in exc.value.violations)


def test_refuse_line_leaving_the_margins_names_leg_and_depth(robot: Robot) -> None:
    with pytest.raises(MarginError) as exc:
        npl.plan_insertion(robot, (0.0, 116.0), entry=(0.0, 90.0))
    msg = str(exc.value)
    assert "leg 3 reach margin drops to 4.00 mm" in msg and "from depth 25.0 mm to 26.0 mm" in msg
    assert exc.value.violations[0].leg == 3


def test_refuse_start_and_pre_insertion_across_a_singularity(robot: Robot) -> None:
    assert kin.type2_index(robot, SINGULAR_START, "+++") < -0.2
    with pytest.raises(SingularityError) as exc:
        npl.plan_insertion(robot, (0.0, 40.0), entry=(0.0, 0.0), start=SINGULAR_START, mode="+++")
    assert "opposite sides of a type-2 singularity" in str(exc.value) and "+++" in str(exc.value)
    # auto mode finds a working mode without that crossing
    r = npl.plan_insertion(robot, (0.0, 40.0), entry=(0.0, 0.0), start=SINGULAR_START, mode="auto")
    assert r.mode != "+++" and not reverify(robot, r)


def test_refuse_zero_length_segment(robot: Robot) -> None:
    with pytest.raises(InsertionError, match="zero length"):
        npl.plan_insertion(robot, TARGET, entry_segment=((5.0, 0.0), (5.0, 0.0)))


def test_refuse_target_on_the_entry(robot: Robot) -> None:
    with pytest.raises(InsertionError, match="no insertion line"):
        npl.plan_insertion(robot, ENTRY, entry=ENTRY)


@pytest.mark.parametrize("kw", [
    {"entry": ENTRY, "entry_segment": SEGMENT},
    {},
    {"entry": (0.0, math.nan)},
    {"entry": ENTRY, "avoid": [(0.0, 0.0, 0.0)]},
    {"entry": ENTRY, "avoid": [(0.0, 0.0)]},
    {"entry": ENTRY, "standoff_mm": -1.0},
    {"entry": ENTRY, "clearance_mm": -1.0},
    {"entry": ENTRY, "mode": "+x+"},
    {"entry_segment": ((0.0, 0.0),)},
])
def test_malformed_requests_are_input_errors(robot: Robot, kw: dict) -> None:
    with pytest.raises(InputError):
        npl.plan_insertion(robot, TARGET, **kw)


def test_offset_needle_verified(offset: needle.InsertionResult) -> None:
    assert not reverify(offset.robot, offset)
    assert offset.max_line_error_mm <= 0.01 and offset.max_axis_error_mm <= 0.01
    assert math.isclose(offset.max_tip_speed_mm_s, 8.0 * 0.97, rel_tol=0.02)


def test_approach_keeps_the_tip_outside_the_skin(robot: Robot) -> None:
    # start with the tip 20 mm before the entry on the needle's side: the approach is guarded
    res = needle.plan_insertion(robot, TARGET, entry=ENTRY, start=(-5.0, -20.0, 0.0))
    assert res.skin is not None and float(res.skin.side_mm(res.start.as_array())) > 0
    poses = res.approach.sample_rate(1000.0).poses
    side = res.skin.side_mm(poses)
    assert np.min(side) >= -0.01 - 1e-9          # never more than the certifiable slack beyond
    # and every point of the approach path, not only the samples
    u = np.linspace(0.0, res.approach.path.spans, 50001)
    assert np.min(res.skin.side_mm(res.approach.path.evaluate(u))) >= -0.01 - 1e-9


def test_a_start_beyond_the_skin_is_refused(robot: Robot) -> None:
    with pytest.raises(CollisionError, match="needle tip 30.00 mm beyond the skin line") as exc:
        needle.plan_insertion(robot, (-25.0, 70.0), entry_segment=((-80.0, -30.0), (80.0, -30.0)))
    assert exc.value.violations[0].amount == pytest.approx(30.0)


def test_auto_approach_from_a_start_inside_a_margin_keeps_a_mode_that_serves_the_line() -> None:
    # a campaign request (benchmarks/campaign.py, seed 11, request 3565): the start lies inside
    # the type-2 margin of +-- (index 0.125 < 0.2), so the line's modes leave +-- out, while
    # the approach planner, recovering from that margin, finds +-- best; the approach must
    # stay in a mode the insertion line allows (the line comes within 0.035 of the
    # singularity in +--)
    from needleplan.robot import coursework_layout

    robot = Robot(coursework_layout(290.0), coursework_layout(130.0), (170.0,) * 3, (160.0,) * 3)
    start = np.array([54.30545298645468, -110.28306118471005, math.radians(-27.730840763586507)])
    r = npl.plan_insertion(robot, [-142.36720704476127, -14.46054913282334],
                           entry_segment=[[-128.32888999710897, -29.598206838055],
                                          [-171.49429642793018, -38.30962721707456]],
                           start=start, standoff_mm=8.391336805937268, clearance_mm=0.5043711384313627,
                           retract=True, mode="auto")
    assert r.mode != "+--"
    assert float(kin.type2_index(robot, start, "+--")) < robot.planning.type2_min
    line = np.linspace(r.pre_pose.as_array(), r.final_pose.as_array(), 400)
    assert float(np.min(np.abs(kin.type2_index(robot, line, r.mode)))) >= robot.planning.type2_min
    assert float(np.min(np.abs(kin.type2_index(robot, line, "+--")))) < robot.planning.type2_min
    assert not reverify(robot, r)
