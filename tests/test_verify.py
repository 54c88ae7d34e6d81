"""The independent verifier: a correct trajectory passes, each broken constraint is named.

The reference trajectory is built here, independently of the planner: a septic time law
(zero velocity, acceleration and jerk at both ends) along a straight line in pose space,
joint angles from the numpy IK, joint derivatives by central differences of the IK with a
fine step. It is slow enough to stay well inside the coursework robot's limits.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import time
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from needleplan import kinematics
from needleplan.errors import InputError, VerificationError
from needleplan.io import read_trajectory_csv, write_csv
from needleplan.kinematics import Pose
from needleplan.robot import JointLimits, PlanningMargins, Robot
from needleplan.samples import Samples
from needleplan.verification import Tolerances, VerificationReport, check_samples, verify

ROBOT = Robot.default()
Q0 = np.array([0.0, 0.0, 0.0])
Q1 = np.array([30.0, 20.0, math.radians(10.0)])


def septic(s: np.ndarray) -> np.ndarray:
    """0 -> 1 with zero velocity, acceleration and jerk at both ends."""
    return s**4 * (35 - 84 * s + 70 * s**2 - 20 * s**3)


def smooth_trajectory(
    q0: np.ndarray = Q0,
    q1: np.ndarray = Q1,
    duration_s: float = 4.0,
    rate_hz: float = 250.0,
    mode: str = "+++",
    derivatives: str = "va",
    robot: Robot = ROBOT,
) -> Samples:
    """Straight-line motion q0 -> q1 under a septic time law, sampled at rate_hz.

    ``derivatives``: "va" velocities and accelerations, "v" velocities only, "a"
    accelerations only, "" none.
    """
    q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    n = int(round(duration_s * rate_hz))
    t = np.arange(n + 1) / rate_hz

    def theta(tt: np.ndarray) -> np.ndarray:
        s = septic(np.clip(tt / duration_s, 0.0, 1.0))
        return kinematics.joint_angles(robot, q0 + s[:, None] * (q1 - q0), mode)

    def wrap(a: np.ndarray) -> np.ndarray:
        return np.pi - np.remainder(np.pi - a, 2 * np.pi)

    h = 1e-3
    th, thp, thm = np.unwrap(theta(t), axis=0), theta(t + h), theta(t - h)
    v = wrap(thp - thm) / (2 * h)
    a = (wrap(thp - th) - wrap(th - thm)) / h**2
    v[[0, -1]] = 0.0  # exactly at rest (the septic law: v, a, j all vanish at the ends)
    a[[0, -1]] = 0.0
    poses = q0 + septic(t / duration_s)[:, None] * (q1 - q0)
    return Samples(
        t_s=t,
        poses=poses,
        theta_rad=th,
        dtheta_rad_s=v if "v" in derivatives else None,
        ddtheta_rad_s2=a if "a" in derivatives else None,
    )


@cache
def base() -> Samples:
    """The reference trajectory (shared: its arrays are read-only, mutations copy)."""
    s = smooth_trajectory()
    for a in (s.t_s, s.poses, s.theta_rad, s.dtheta_rad_s, s.ddtheta_rad_s2):
        a.flags.writeable = False
    return s


def keys(report: VerificationReport) -> set[tuple[str, int | None]]:
    return {(v.constraint, v.leg) for v in report.violations}


def legs_of(report: VerificationReport, constraint: str) -> set[int | None]:
    return {v.leg for v in report.violations if v.constraint == constraint}


def with_limits(robot: Robot = ROBOT, **kw: object) -> Robot:
    return dataclasses.replace(robot, limits=dataclasses.replace(robot.limits, **kw))


def with_planning(robot: Robot = ROBOT, **kw: object) -> Robot:
    return dataclasses.replace(robot, planning=dataclasses.replace(robot.planning, **kw))


def replace(s: Samples, **kw: object) -> Samples:
    return dataclasses.replace(s, **kw)


# ---------------------------------------------------------------------------------------
# a correct trajectory passes
# ---------------------------------------------------------------------------------------
def test_reference_trajectory_is_valid_and_report_is_filled() -> None:
    s = base()
    r = verify(ROBOT, s, mode="+++", start=Pose(0.0, 0.0, 0.0), goal=Q1)
    assert r.ok, r.reasons
    assert r.violations == ()
    assert r.samples == len(s) == 1001
    assert r.duration_s == pytest.approx(4.0)
    assert r.mode == "+++"
    assert r.type2_sign == 1
    # the reach margins and type-2 index agree with the kinematics evaluated independently
    assert np.allclose(r.min_reach_margin_mm, kinematics.reach_margins(ROBOT, s.poses).min(axis=0))
    assert r.min_abs_type2_index == pytest.approx(np.abs(kinematics.type2_index(ROBOT, s.poses, "+++")).min())
    assert r.max_closure_error_mm < 1e-9
    for ratio in (r.peak_velocity_ratio, r.peak_acceleration_ratio, r.peak_jerk_ratio):
        assert ratio.shape == (3,)
        assert np.all(ratio > 1e-4) and np.all(ratio < 0.9)
    r.raise_if_invalid()  # does not raise
    assert check_samples(ROBOT, s, mode="+++").ok


def test_peak_velocity_ratio_matches_the_derivative_columns() -> None:
    s = base()
    r = verify(ROBOT, s)
    expected = np.abs(s.dtheta_rad_s).max(axis=0) / np.array(ROBOT.limits.max_velocity_rad_s)
    assert np.allclose(r.peak_velocity_ratio, expected, rtol=1e-12)


@pytest.mark.parametrize("derivatives", ["", "v", "a"])
def test_valid_without_some_derivative_columns(derivatives: str) -> None:
    s = smooth_trajectory(derivatives=derivatives)
    r = verify(ROBOT, s)
    assert r.ok, r.reasons
    full = verify(ROBOT, base())
    # divided differences estimate the same peaks (never above the true peak by more than noise)
    assert np.allclose(r.peak_velocity_ratio, full.peak_velocity_ratio, rtol=1e-2)
    assert np.allclose(r.peak_acceleration_ratio, full.peak_acceleration_ratio, rtol=5e-2)


def test_other_working_mode_across_plus_minus_180_deg_is_valid() -> None:
    # in mode "---", joint 1 goes from -163.7 deg down through -180 deg to -183.8 deg: a
    # continuous angle is valid; the same angles wrapped into (-180, 180] jump by a turn,
    # which a controller would follow the long way round
    s = smooth_trajectory(mode="---")
    assert s.theta_rad[:, 0].min() < -math.pi < s.theta_rad[:, 0].max()
    r = verify(ROBOT, s, mode="---")
    assert r.ok, r.reasons
    assert r.type2_sign == -1
    assert r.peak_velocity_ratio[0] < 1.0
    wrapped = dataclasses.replace(s, theta_rad=np.pi - np.remainder(np.pi - s.theta_rad, 2 * np.pi))
    bad = verify(ROBOT, wrapped, mode="---")
    assert keys(bad) == {("continuity", 1)}
    assert bad.violations[0].amount == pytest.approx(360.0, abs=1.0)


def test_single_sample_at_rest_is_valid() -> None:
    s = base()
    one = Samples(s.t_s[:1], s.poses[:1], s.theta_rad[:1], s.dtheta_rad_s[:1], s.ddtheta_rad_s2[:1])
    assert verify(ROBOT, one).ok


# ---------------------------------------------------------------------------------------
# each constraint broken on its own is reported with the right leg
# ---------------------------------------------------------------------------------------
def test_closure_error_names_the_leg() -> None:
    s = base()
    th = s.theta_rad.copy()
    th[500, 2] += 1e-5  # 1.7e-3 mm at the elbow
    r = verify(ROBOT, replace(s, theta_rad=th))
    assert not r.ok
    assert legs_of(r, "closure") == {3}
    (v,) = [v for v in r.violations if v.constraint == "closure"]
    assert v.unit == "mm"
    # independent geometry: elbow from the perturbed angle, distance to the platform point
    b, q = np.array(ROBOT.base_points_mm[2]), s.poses[500]
    c, sn = math.cos(q[2]), math.sin(q[2])
    bx, by = ROBOT.platform_points_mm[2]
    p_point = q[:2] + [c * bx - sn * by, sn * bx + c * by]
    elbow = b + 170.0 * np.array([math.cos(th[500, 2]), math.sin(th[500, 2])])
    assert v.amount == pytest.approx(abs(np.linalg.norm(p_point - elbow) - 130.0), rel=1e-6)
    assert 1e-4 < v.amount < 170 * 1e-5 + 1e-9
    assert "leg 3" in v.message and "t = 2 s" in v.message
    assert r.max_closure_error_mm == pytest.approx(v.amount)


def test_closure_tolerance_is_a_parameter() -> None:
    s = base()
    th = s.theta_rad.copy()
    th[500, 0] += 1e-9  # 1.7e-7 mm: inside the default 1e-6 mm
    assert "closure" not in {c for c, _ in keys(verify(ROBOT, replace(s, theta_rad=th), require_rest=False))}
    r = verify(ROBOT, replace(s, theta_rad=th), tolerances=Tolerances(closure_mm=1e-8))
    assert legs_of(r, "closure") == {1}


def test_branch_switch_names_the_leg() -> None:
    s = smooth_trajectory(derivatives="")
    th = s.theta_rad.copy()
    other = kinematics.joint_angles(ROBOT, s.poses, "+-+")
    th[600:, 1] = other[600:, 1]
    r = verify(ROBOT, replace(s, theta_rad=th))
    assert legs_of(r, "working_mode") == {2}
    assert "closure" not in {c for c, _ in keys(r)}  # the other branch closes too
    (v,) = [v for v in r.violations if v.constraint == "working_mode"]
    assert "t = 2.4 s" in v.message and "leg 2" in v.message


def test_wrong_mode_requested_is_reported_at_the_first_sample() -> None:
    r = verify(ROBOT, base(), mode="+-+")
    assert legs_of(r, "working_mode") == {2}
    assert r.mode == "+-+"
    assert "first sample" in r.violations[0].message


def test_reach_margin_names_the_closest_leg() -> None:
    margins = verify(ROBOT, base()).min_reach_margin_mm
    leg = int(np.argmin(margins)) + 1
    second = np.sort(margins)[1]
    need = (margins.min() + second) / 2  # only the closest leg is inside
    r = verify(with_planning(reach_margin_mm=float(need)), base())
    assert keys(r) == {("reach_margin", leg)}
    assert r.violations[0].amount == pytest.approx(need - margins.min())


def test_type2_margin() -> None:
    lowest = verify(ROBOT, base()).min_abs_type2_index
    r = verify(with_planning(type2_min=lowest + 0.1), base())
    assert keys(r) == {("type2", None)}
    assert r.violations[0].amount == pytest.approx(0.1)
    assert verify(with_planning(type2_min=lowest - 1e-6), base()).ok


def test_crossing_a_type2_singularity_is_reported() -> None:
    # this straight line in mode +++ stays reachable but the type-2 index changes sign
    q1 = np.array([-100.0, -60.0, math.radians(-20.0)])
    s = smooth_trajectory(q1=q1, duration_s=12.0, rate_hz=100.0)
    assert np.all(kinematics.reach_margins(ROBOT, s.poses) > 0)
    idx = kinematics.type2_index(ROBOT, s.poses, "+++")
    assert idx[0] > 0 > idx[-1]
    r = verify(ROBOT, s)
    assert ("type2_side", None) in keys(r)
    assert ("type2", None) in keys(r)


@pytest.mark.parametrize(
    ("field", "constraint", "joint"),
    [("max_velocity_rad_s", "velocity", 1), ("max_acceleration_rad_s2", "acceleration", 2),
     ("max_jerk_rad_s3", "jerk", 3)],
)
@pytest.mark.parametrize("derivatives", ["va", ""])
def test_rate_limits_name_the_joint(field: str, constraint: str, joint: int, derivatives: str) -> None:
    s = smooth_trajectory(derivatives=derivatives)
    report = verify(ROBOT, s)
    ratio = {"velocity": report.peak_velocity_ratio, "acceleration": report.peak_acceleration_ratio,
             "jerk": report.peak_jerk_ratio}[constraint]
    limit = list(getattr(ROBOT.limits, field))
    peak = ratio[joint - 1] * limit[joint - 1]
    limit[joint - 1] = 0.5 * peak
    r = verify(with_limits(**{field: tuple(limit)}), s)
    assert keys(r) == {(constraint, joint)}, r.reasons
    (v,) = r.violations
    assert v.amount == pytest.approx(math.degrees(0.5 * peak), rel=1e-6)
    assert f"joint {joint}" in v.message and "over" in v.message


def test_limit_exactly_at_peak_passes() -> None:
    s = base()
    report = verify(ROBOT, s)
    peak = report.peak_velocity_ratio * np.array(ROBOT.limits.max_velocity_rad_s)
    assert verify(with_limits(max_velocity_rad_s=tuple(peak)), s).ok
    r = verify(with_limits(max_velocity_rad_s=tuple(peak * (1 - 1e-6))), s)
    assert legs_of(r, "velocity") == {1, 2, 3}


def test_joint_position_limits() -> None:
    s = base()
    lo, hi = s.theta_rad.min(axis=0), s.theta_rad.max(axis=0)
    full = math.pi
    mins = [-full, -full, -full]
    maxs = [full, full, full]
    maxs[1] = float((lo[1] + hi[1]) / 2)
    r = verify(with_limits(position_min_rad=tuple(mins), position_max_rad=tuple(maxs)), s)
    assert keys(r) == {("joint_position", 2)}
    assert r.violations[0].amount == pytest.approx(math.degrees((hi[1] - lo[1]) / 2), rel=1e-6)
    ok = with_limits(position_min_rad=tuple(lo - 1e-3), position_max_rad=tuple(hi + 1e-3))
    assert verify(ok, s).ok


def test_joint_ranges_apply_to_the_continuous_angle() -> None:
    # mode "---": joint 1 passes -180 deg. A range that excludes it is broken; a range that
    # crosses +-180 deg and holds the motion is kept; turns count.
    s = smooth_trajectory(mode="---")
    lo, hi = s.theta_rad.min(axis=0), s.theta_rad.max(axis=0)
    free = (-math.inf, math.inf)
    r = verify(with_limits(position_min_rad=(-math.radians(170), free[0], free[0]),
                           position_max_rad=(math.radians(170), free[1], free[1])), s, mode="---")
    assert keys(r) == {("joint_position", 1)}
    assert r.violations[0].amount == pytest.approx(math.degrees(-math.radians(170) - lo[0]), rel=1e-6)
    crossing = with_limits(position_min_rad=(-math.radians(270), free[0], free[0]),
                           position_max_rad=(math.radians(-90), free[1], free[1]))
    assert verify(crossing, s, mode="---").ok
    turned = dataclasses.replace(s, theta_rad=s.theta_rad + [2 * math.pi, 0.0, 0.0])
    assert keys(verify(crossing, turned, mode="---")) == {("joint_position", 1)}
    assert verify(with_limits(position_min_rad=(lo[0] + 2 * math.pi - 1e-3, *free[:1] * 2),
                              position_max_rad=(hi[0] + 2 * math.pi + 1e-3, *free[1:] * 2)), turned, mode="---").ok


def test_start_and_goal_must_match_exactly() -> None:
    s = base()
    assert verify(ROBOT, s, start=Q0 + [0, 0, 2 * math.pi], goal=Q1).ok  # phi is wrap-aware
    r = verify(ROBOT, s, start=Q0, goal=Q1 + [0.0, 1e-6, 0.0])
    assert keys(r) == {("goal", None)}
    r = verify(ROBOT, s, start=Pose(0.0, 0.0, 1e-6), goal=Q1)
    assert keys(r) == {("start", None)}
    with pytest.raises(InputError):
        verify(ROBOT, s, start=(1.0, 2.0))


def test_not_at_rest() -> None:
    s = base()
    half = Samples(s.t_s[:400], s.poses[:400], s.theta_rad[:400], s.dtheta_rad_s[:400], s.ddtheta_rad_s2[:400])
    r = verify(ROBOT, half)
    assert {c for c, _ in keys(r)} == {"rest_velocity", "rest_acceleration"}
    assert legs_of(r, "rest_velocity") == {1, 2, 3}
    assert all("at the end" in v.message for v in r.violations)
    assert verify(ROBOT, half, require_rest=False).ok
    # the same check without derivative columns (finite differences, 1 kHz): stop where
    # joint 1 accelerates hardest. (Differences of positions only resolve an acceleration
    # above J dt, J the jerk limit, as a valid start from rest may carry that much.)
    fine = smooth_trajectory(rate_hz=1000.0)
    k = int(np.argmax(np.abs(fine.ddtheta_rad_s2[:, 0])))
    bare = Samples(fine.t_s[: k + 1], fine.poses[: k + 1], fine.theta_rad[: k + 1])
    r = verify(ROBOT, bare)
    assert {c for c, _ in keys(r)} == {"rest_velocity", "rest_acceleration"}
    assert 1 in legs_of(r, "rest_acceleration")
    assert verify(ROBOT, bare, require_rest=False).ok


def test_velocities_inconsistent_with_positions() -> None:
    s = base()
    v = s.dtheta_rad_s.copy()
    v[:, 1] *= 1.01
    r = verify(ROBOT, replace(s, dtheta_rad_s=v))
    assert legs_of(r, "velocity_consistency") == {2}
    assert not any(c == "velocity_consistency" and leg != 2 for c, leg in keys(r))


def test_accelerations_inconsistent_with_velocities() -> None:
    s = base()
    a = s.ddtheta_rad_s2.copy()
    a[:, 0] *= 1.5
    r = verify(ROBOT, replace(s, ddtheta_rad_s2=a))
    assert legs_of(r, "acceleration_consistency") == {1}
    # a small error hides in the quadrature allowance J dt^2 / 4 (J the jerk limit) ...
    small = s.ddtheta_rad_s2.copy()
    small[:, 0] *= 1.05
    assert verify(ROBOT, replace(s, ddtheta_rad_s2=small)).ok
    # ... which shrinks with the jerk limit
    tight = with_limits(max_jerk_rad_s3=(0.5, 0.5, 0.5))
    assert legs_of(verify(tight, replace(s, ddtheta_rad_s2=small)), "acceleration_consistency") == {1}
    # and with positions only (no velocity column)
    a[:, 0] *= 2.0
    r = verify(ROBOT, replace(s, dtheta_rad_s=None, ddtheta_rad_s2=a))
    assert legs_of(r, "acceleration_consistency") == {1}


@pytest.mark.parametrize(
    ("mutate", "needle"),
    [
        (lambda s: replace(s, t_s=s.t_s + 0.5), "start at 0"),
        (lambda s: replace(s, t_s=np.where(np.arange(len(s)) == 10, s.t_s[9], s.t_s)), "strictly increase"),
        (lambda s: replace(s, theta_rad=np.where(np.arange(len(s))[:, None] == 7, np.nan, s.theta_rad)),
         "non-finite"),
        (lambda s: replace(s, dtheta_rad_s=np.where(np.arange(len(s))[:, None] == 7, np.inf, s.dtheta_rad_s)),
         "dtheta_rad_s"),
    ],
)
def test_malformed_samples(mutate, needle: str) -> None:  # type: ignore[no-untyped-def]
    r = verify(ROBOT, mutate(base()))
    assert not r.ok
    assert {c for c, _ in keys(r)} == {"samples"}
    assert any(needle in m for m in r.reasons)
    assert math.isnan(r.min_abs_type2_index)


def test_violation_records_are_bounded_and_raise_lists_every_reason() -> None:
    s = smooth_trajectory(derivatives="")
    th = s.theta_rad.copy()
    th[::2] += 1e-3  # every other sample broken: closure and all rate limits everywhere
    r = verify(with_planning(type2_min=5.0, reach_margin_mm=150.0), replace(s, theta_rad=th))
    assert len(r.violations) <= 3 * 8
    assert len(set(keys(r))) == len(r.violations)  # one record per (constraint, leg)
    with pytest.raises(VerificationError) as exc:
        r.raise_if_invalid()
    assert exc.value.violations == r.violations
    for reason in r.reasons:
        assert reason in str(exc.value)
    with pytest.raises(VerificationError):
        check_samples(ROBOT, replace(s, theta_rad=th))


def test_bad_arguments_are_input_errors() -> None:
    with pytest.raises(InputError):
        verify(ROBOT, base(), mode="++")
    with pytest.raises(InputError):
        verify(ROBOT, base(), tolerances=Tolerances(closure_mm=-1.0))
    # malformed end poses: not numbers, wrong shape, not finite (a plain ValueError before)
    for bad in ("abc", (0.0, 1.0), (0.0, float("nan"), 0.0), object()):
        with pytest.raises(InputError, match="start"):
            verify(ROBOT, base(), start=bad)
        with pytest.raises(InputError, match="goal"):
            verify(ROBOT, base(), goal=bad)


def test_custom_robot_limits_from_constructor() -> None:
    slow = Robot(
        base_points_mm=ROBOT.base_points_mm,
        platform_points_mm=ROBOT.platform_points_mm,
        proximal_mm=ROBOT.proximal_mm,
        distal_mm=ROBOT.distal_mm,
        limits=JointLimits(max_velocity_rad_s=math.radians(1.0)),
        planning=PlanningMargins(reach_margin_mm=5.0, type2_min=0.2),
    )
    assert legs_of(verify(slow, base()), "velocity") == {1}  # only joint 1 moves faster than 1 deg/s


def test_speed_3000_samples() -> None:
    s = smooth_trajectory(duration_s=3.0, rate_hz=1000.0)
    verify(ROBOT, s)
    t0 = time.perf_counter()
    for _ in range(10):
        r = verify(ROBOT, s)
    per_call = (time.perf_counter() - t0) / 10
    assert r.ok and r.samples == 3001
    assert per_call < 0.05  # measured ~2.5 ms; generous for loaded CI machines


# ---------------------------------------------------------------------------------------
# properties
# ---------------------------------------------------------------------------------------
MUTATIONS = st.one_of(
    st.tuples(st.just("theta"), st.integers(0, 1000), st.integers(0, 2), st.floats(1e-5, 0.1)),
    st.tuples(st.just("xy"), st.integers(0, 1000), st.integers(0, 1), st.floats(1e-3, 5.0)),
    st.tuples(st.just("phi"), st.integers(0, 1000), st.just(2), st.floats(1e-5, 0.1)),
    st.tuples(st.just("velocity"), st.integers(0, 1000), st.integers(0, 2), st.floats(1e-3, 1.0)),
    st.tuples(st.just("acceleration"), st.integers(0, 1000), st.integers(0, 2), st.floats(0.5, 10.0)),
    st.tuples(st.just("swap_time"), st.integers(0, 999), st.just(0), st.just(0.0)),
    st.tuples(st.just("time_scale"), st.just(0), st.just(0), st.floats(0.5, 0.95)),
    st.tuples(st.just("branch"), st.integers(1, 1000), st.integers(0, 2), st.just(0.0)),
)


def mutate(s: Samples, mutation: tuple[str, int, int, float], sign: int) -> Samples:
    kind, k, j, amount = mutation
    amount *= sign
    if kind == "theta":
        th = s.theta_rad.copy()
        th[k, j] += amount
        return replace(s, theta_rad=th)
    if kind in ("xy", "phi"):
        q = s.poses.copy()
        q[k, j] += amount
        return replace(s, poses=q)
    if kind == "velocity":
        v = s.dtheta_rad_s.copy()
        v[k, j] += amount
        return replace(s, dtheta_rad_s=v)
    if kind == "acceleration":
        a = s.ddtheta_rad_s2.copy()
        a[k, j] += amount
        return replace(s, ddtheta_rad_s2=a)
    if kind == "swap_time":
        t = s.t_s.copy()
        t[k], t[k + 1] = t[k + 1], t[k]
        return replace(s, t_s=t)
    if kind == "time_scale":
        return replace(s, t_s=s.t_s * abs(amount))
    if kind == "branch":
        mode = ["+", "+", "+"]
        mode[j] = "-"
        th = s.theta_rad.copy()
        th[k:, j] = kinematics.joint_angles(ROBOT, s.poses[k:], "".join(mode))[:, j]
        return replace(s, theta_rad=th)
    raise AssertionError(kind)


@settings(max_examples=150, deadline=None)
@given(MUTATIONS, st.sampled_from([1, -1]))
def test_random_mutations_are_always_detected(mutation: tuple[str, int, int, float], sign: int) -> None:
    r = verify(ROBOT, mutate(base(), mutation, sign))
    assert not r.ok, mutation


def _round_trip(s: Samples) -> Samples:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "traj.csv"
        write_csv(path, s)
        return read_trajectory_csv(path)


def _same_verdict(a: VerificationReport, b: VerificationReport) -> None:
    assert a.ok == b.ok
    assert keys(a) == keys(b)
    assert a.mode == b.mode and a.samples == b.samples and a.type2_sign == b.type2_sign
    for name in ("min_reach_margin_mm", "peak_velocity_ratio", "peak_acceleration_ratio", "peak_jerk_ratio"):
        assert np.allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-12, equal_nan=True), name
    assert a.min_abs_type2_index == pytest.approx(b.min_abs_type2_index, rel=1e-9, nan_ok=True)
    for va, vb in zip(a.violations, b.violations, strict=True):
        assert va.amount == pytest.approx(vb.amount, rel=1e-6, abs=1e-9, nan_ok=True)


def test_csv_round_trip_keeps_the_verdict_of_a_valid_trajectory() -> None:
    s = base()
    back = _round_trip(s)
    a, b = verify(ROBOT, s), verify(ROBOT, back)
    assert a.ok and b.ok
    _same_verdict(a, b)
    assert b.max_closure_error_mm < 1e-9


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(MUTATIONS.filter(lambda m: m[0] not in ("swap_time",)), st.sampled_from([1, -1]))
def test_csv_round_trip_keeps_the_verdict(mutation: tuple[str, int, int, float], sign: int) -> None:
    s = mutate(base(), mutation, sign)
    _same_verdict(verify(ROBOT, s), verify(ROBOT, _round_trip(s)))
