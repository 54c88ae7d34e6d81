"""The planner's objectives: ``"time"`` keeps every guarantee and is never slower than
``"smooth"``; ``"smooth"`` keeps a clear short move straight and near its line's optimum."""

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
from needleplan.errors import InfeasibleError, InputError
from needleplan.path import Path, straight_control_points
from needleplan.planning import PlanOptions, check_path, plan, planner
from needleplan.robot import JointLimits, Robot
from needleplan.timing import time_parameterize
from needleplan.verification import verify

SEED = Robot.default()
IRREGULAR = Robot(
    base_points_mm=((260.0, -150.0), (-240.0, -130.0), (10.0, 300.0)),
    platform_points_mm=((110.0, -60.0), (-115.0, -70.0), (5.0, 125.0)),
    proximal_mm=(170.0, 175.0, 165.0), distal_mm=(130.0, 135.0, 128.0),
)
#: Other limits per joint, and joint ranges (the NLPs' range rows are active).
LIMITED = dataclasses.replace(SEED, limits=JointLimits(
    max_velocity_rad_s=(math.radians(40.0), math.radians(25.0), math.radians(30.0)),
    max_acceleration_rad_s2=(math.radians(150.0), math.radians(100.0), math.radians(120.0)),
    max_jerk_rad_s3=(math.radians(1500.0), math.radians(900.0), math.radians(1200.0)),
    position_min_rad=(math.radians(-60.0), math.radians(-120.0), math.radians(-200.0)),
    position_max_rad=(math.radians(170.0), math.radians(60.0), math.radians(-60.0))))
ROBOTS = {"seed": SEED, "irregular": IRREGULAR, "limited": LIMITED}
TIME = PlanOptions(objective="time")


@pytest.mark.parametrize("bad", ["fast", "", "TIME", " time", None, 1, True])
def test_a_bad_objective_is_an_input_error(bad: object) -> None:
    with pytest.raises(InputError, match="objective"):
        PlanOptions(objective=bad)  # type: ignore[arg-type]


def test_the_cli_refuses_a_bad_objective_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["plan", "--from", "0,0,0", "--to", "60,60,30", "--objective", "fastest"])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and "--objective" in err and "smooth, time" in err


def _check_guarantees(robot: Robot, smooth: npl.PlanResult, timed: npl.PlanResult) -> None:
    """What a time-objective plan must keep, against the smooth plan of the same request."""
    assert timed.objective == "time" and smooth.objective == "smooth"
    assert timed.duration_s <= smooth.duration_s
    assert timed.smooth_duration_s == smooth.duration_s
    assert timed.kept_smooth == (timed.duration_s == smooth.duration_s)
    assert timed.mode == smooth.mode
    assert not reverify(robot, timed)
    smp = timed.sample_rate(1200.0)
    side = float(np.sign(kin.type2_index(robot, timed.start.as_array(), timed.mode)))
    rep = verify(robot, smp, mode=timed.mode, start=timed.start, goal=timed.goal, type2_side=side)
    assert rep.ok, rep.reasons
    assert np.all(side * kin.type2_index(robot, smp.poses, timed.mode) >= robot.planning.type2_min)
    assert np.min(kin.reach_margins(robot, smp.poses)) >= robot.planning.reach_margin_mm
    assert np.min(timed.min_reach_margin_mm) >= robot.planning.reach_margin_mm
    lo, hi = robot.limits.position_bounds()
    assert np.all(smp.theta_rad >= lo - 1e-9) and np.all(smp.theta_rad <= hi + 1e-9)


def test_the_reference_move_gets_faster_and_keeps_every_guarantee() -> None:
    smooth = plan(SEED, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30), "+++")
    timed = plan(SEED, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30), "+++", options=TIME)
    _check_guarantees(SEED, smooth, timed)
    assert not timed.kept_smooth and timed.duration_s < 0.97 * smooth.duration_s
    assert any(a.guess == "time objective" and a.success for a in timed.attempts)
    # the new path is timed from the law the NLP planned for (one round, from the smooth
    # plan): certified, then refined
    assert planner.TIME_ROUNDS == 1
    cands = {c.generator: c for c in timed.timing}
    assert set(cands) == {"time NLP's law", "minimum-time NLP from time NLP's law"}
    planned = cands["time NLP's law"]
    lam = next(a.cost for a in timed.attempts if a.guess == "time objective" and a.success)
    assert planned.proposed_s == pytest.approx(lam * smooth.duration_s, rel=1e-9)
    assert planned.status == "certified" and planned.certified_s >= planned.proposed_s
    assert timed.duration_s == min(c.certified_s for c in cands.values() if c.status == "certified")


@settings(max_examples=18, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(ROBOTS)), st.floats(-80, 80), st.floats(-80, 80), st.floats(-0.5, 0.5),
       st.floats(-60, 60), st.floats(-60, 60), st.floats(-0.4, 0.4))
def test_the_time_objective_keeps_every_guarantee_and_is_never_slower(
        name: str, x: float, y: float, phi: float, dx: float, dy: float, dphi: float) -> None:
    robot = ROBOTS[name]
    start, goal = np.array([x, y, phi]), np.array([x + dx, y + dy, phi + dphi])
    try:
        smooth = plan(robot, start, goal)
    except InfeasibleError as exc:
        with pytest.raises(type(exc)):          # refused by the smooth plan: refused alike
            plan(robot, start, goal, options=TIME)
        return
    _check_guarantees(robot, smooth, plan(robot, start, goal, options=TIME))


@pytest.mark.parametrize("factors", [(0.5, 0.5, 0.5), (0.5, 0.25, 0.125)])
def test_the_time_objective_keeps_speed_scaling(factors: tuple[float, float, float]) -> None:
    # a scaling of each limit, and a uniform one (the full-speed motion run twice as long)
    v, a, j = factors
    slow = PlanOptions(objective="time", velocity_scaling=v, acceleration_scaling=a, jerk_scaling=j)
    start, goal = npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)
    r = plan(SEED, start, goal, "+++", options=slow)
    smooth = plan(SEED, start, goal, "+++", options=dataclasses.replace(slow, objective="smooth"))
    assert r.duration_s < 0.97 * smooth.duration_s and not r.kept_smooth      # 0.9 unscaled
    # a scaled warm start's law is not the full-speed law a scaled timing starts from: the
    # NLP's path is timed by the time law's own generators
    assert not any(c.generator.endswith("time NLP's law") for c in r.timing)
    rep = verify(SEED, r.sample_rate(1000.0), mode=r.mode, start=r.start, goal=r.goal, limits_scaling=r.scaling)
    assert rep.ok, rep.reasons
    full = verify(SEED, r.sample_rate(1000.0), mode=r.mode, start=r.start, goal=r.goal)
    for peak, share in ((full.peak_velocity_ratio, v), (full.peak_acceleration_ratio, a), (full.peak_jerk_ratio, j)):
        assert np.max(peak) <= share + 1e-6


def _clear_short_moves(count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Short moves (5-20 mm, up to 3 deg) in the robot's mode whose straight line keeps every
    margin with room to spare (reach 10 mm, type-2 index 0.1 above the required values)."""
    rng = np.random.default_rng(5)
    mode, sign = SEED.assembly.working_mode, SEED.assembly.type2_sign
    out: list[tuple[np.ndarray, np.ndarray]] = []
    while len(out) < count:
        a = rng.uniform([-100.0, -100.0, -0.6], [100.0, 100.0, 0.6])
        ang, d = rng.uniform(0.0, 2.0 * np.pi), rng.uniform(5.0, 20.0)
        b = a + np.array([d * np.cos(ang), d * np.sin(ang), math.radians(rng.uniform(-3.0, 3.0))])
        chk = check_path(SEED, Path(straight_control_points(a, b, 10)), mode, sign)
        if chk.ok and np.min(chk.min_reach_margin_mm) >= SEED.planning.reach_margin_mm + 10.0 \
                and chk.min_abs_type2 >= SEED.planning.type2_min + 0.1:
            out.append((a, b))
    return out


#: Short moves with room to spare on their straight line that the path NLP bends (up to 2.7
#: times the distance, the rotation first turning the wrong way) near a margin's soft zone.
BENT = [(np.array(a), np.array(b)) for a, b in (
    ((-98.47, -95.64, 0.12), (-94.44, -92.19, 0.16)), ((-88.49, -72.65, -0.04), (-85.68, -78.81, 0.01)),
    ((64.43, -78.77, -0.51), (64.26, -84.4, -0.49)), ((-133.29, -8.38, 0.42), (-131.53, -23.21, 0.46)),
    ((-134.23, 13.15, 0.21), (-124.53, 23.42, 0.17)))]


@pytest.mark.parametrize(("start", "goal"), _clear_short_moves(4) + BENT)
def test_a_clear_short_move_stays_straight_and_near_its_lines_optimum(start: np.ndarray, goal: np.ndarray) -> None:
    r = plan(SEED, start, goal)
    chord = float(np.hypot(*(goal - start)[:2]))
    assert r.path_length_mm <= 1.01 * chord
    line = Path(straight_control_points(start, goal, 10))
    rho = SEED.platform_rho_mm
    assert r.path.length_mm(rho) <= 1.01 * line.length_mm(rho)
    phi = r.sample_rate(500.0).poses[:, 2]
    turn = float(goal[2] - start[2])
    assert np.all(np.sign(turn) * np.diff(phi) >= -1e-9)           # the rotation never turns back
    best = time_parameterize(SEED, line, r.mode, minimum_time=True).trajectory.duration_s
    assert r.duration_s <= 1.02 * best


def test_the_time_objective_keeps_a_guard() -> None:
    hp = npl.HalfPlaneGuard((0.0, 1.0), 0.0)
    smooth = plan(SEED, (-60.0, 2.0, 0.0), (60.0, 2.0, 0.3), guard=hp)
    timed = plan(SEED, (-60.0, 2.0, 0.0), (60.0, 2.0, 0.3), guard=hp, options=TIME)
    _check_guarantees(SEED, smooth, timed)
    u = np.linspace(0.0, timed.path.spans, 20001)
    assert np.min(hp.side_mm(timed.path.evaluate(u))) >= 0.0


def test_the_time_objective_keeps_clear_of_obstacles() -> None:
    from needleplan import collision as col
    from needleplan.verification.scene_checks import check_scene

    robot = Robot.from_toml(__import__("pathlib").Path(__file__).resolve().parents[1] / "examples" / "data"
                            / "needle_robot.toml")
    scene = col.Scene(None, (npl.KeepOut((0.0, -235.0), 8.0),))
    a, b = (-40.0, -30.0, 0.1), (30.0, 10.0, -0.2)
    smooth = plan(robot, a, b, "+-+", obstacles=col.SceneRules(scene))
    timed = plan(robot, a, b, "+-+", obstacles=col.SceneRules(scene), options=TIME)
    _check_guarantees(robot, smooth, timed)
    smp = timed.sample_rate(2000.0)
    assert check_scene(robot, smp, scene) == []
    assert np.min(col.pose_margins(robot, scene, smp.poses, "+-+", "approach")) >= 0.0


@pytest.fixture(scope="module")
def joint_rates_casadi() -> object:
    from needleplan.planning.time_nlp import joint_rate_function

    return joint_rate_function(Robot.default())


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_the_time_nlps_joint_rates_are_the_ik_differentiated_along_the_curve(joint_rates_casadi: object,
                                                                              seed: int) -> None:
    # independent of the closed form: finite differences of the numpy IK's joint angles along
    # the pose's third-order Taylor curve, in every working mode
    robot = Robot.default()
    rng = np.random.default_rng(seed)
    q = np.array([rng.uniform(-60, 60), rng.uniform(-60, 60), rng.uniform(-0.6, 0.6)])
    d1, d2, d3 = (rng.uniform(-1, 1, 3) * s for s in (np.array([80.0, 80.0, 0.8]), np.array([400.0, 400.0, 4.0]),
                                                      np.array([3000.0, 3000.0, 30.0])))
    mode = kin.MODES[seed % len(kin.MODES)]
    if np.min(kin.reach_margins(robot, q)) < 10.0:
        return
    h = 1e-3
    steps = np.arange(-3, 4) * h
    curve = q + steps[:, None] * d1 + steps[:, None] ** 2 / 2 * d2 + steps[:, None] ** 3 / 6 * d3
    th = np.unwrap(kin.joint_angles(robot, curve, mode), axis=0)                  # (7, 3)
    fd1 = (th[4] - th[2]) / (2 * h)
    fd2 = (th[4] - 2 * th[3] + th[2]) / h ** 2
    fd3 = (th[0] - 8 * th[1] + 13 * th[2] - 13 * th[4] + 8 * th[5] - th[6]) / (8 * h ** 3)
    out = joint_rates_casadi(q, d1, d2, d3, kin.parse_mode(mode))                  # type: ignore[operator]
    got = [np.asarray(o).ravel() for o in out]
    for g, fd, scale in zip(got, (fd1, fd2, fd3), (1.0, 10.0, 100.0), strict=True):
        assert np.allclose(g, fd, rtol=1e-4, atol=1e-5 * scale * max(1.0, float(np.max(np.abs(fd))))), (g, fd)
    # and the numpy time law's derivatives agree to rounding (the same formula)
    _, n1, n2, n3 = kin.joint_path_derivatives(robot, q, d1, d2, d3, mode)
    for g, n in zip(got, (n1, n2, n3), strict=True):
        assert np.allclose(g, n, rtol=1e-9, atol=1e-9)
