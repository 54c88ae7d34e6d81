"""Inverse kinematics, reach margins, Jacobians and the type-2 index.

Reference values: the coursework report's section 2.3 (60 numbers) and its type-2 index figures in
docs/conventions.md; properties checked against independent computations written here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from needleplan import kinematics as kin
from needleplan.errors import InputError
from needleplan.kinematics import MODES, Pose
from needleplan.robot import Robot

# Seed, section 2.3: pose (x mm, y mm, phi deg) -> per leg
# (theta solution 1, psi solution 1, theta solution 2, psi solution 2), degrees.
SEED_IK = {
    (0, 0, 0): [(103.72, 117.19, -163.72, -117.19),
                (-16.28, 117.19, 76.28, -117.19),
                (-136.28, 117.19, -43.72, -117.19)],
    (60, 0, 0): [(84.61, 138.74, -175.65, -138.74),
                 (-15.45, 89.96, 59.34, -89.96),
                 (-114.28, 112.06, -24.61, -112.06)],
    (0, 60, 0): [(94.04, 99.11, 175.37, -99.11),
                 (4.63, 99.11, 85.96, -99.11),
                 (-139.68, 144.09, -40.32, -144.09)],
    (0, 0, 30): [(87.83, 103.21, 171.93, -103.21),
                 (-32.17, 103.21, 51.93, -103.21),
                 (-152.17, 103.21, -68.07, -103.21)],
    (60, 60, 30): [(69.19, 90.05, 144.03, -90.05),
                   (-4.25, 58.14, 45.41, -58.14),
                   (-142.20, 136.36, -42.68, -136.36)],
}
SEED_CASES = [(pose, leg, col)
              for pose in SEED_IK for leg in range(3) for col in range(4)]


def test_seed_table_has_sixty_numbers() -> None:
    assert len(SEED_CASES) == 60


@pytest.mark.parametrize(("pose", "leg", "col"), SEED_CASES)
def test_ik_matches_seed(robot: Robot, pose: tuple[int, int, int], leg: int, col: int) -> None:
    sol = kin.ik(robot, Pose.from_deg(*pose))
    branch = col // 2                                   # 0: solution 1 '+', 1: solution 2 '-'
    arr = sol.theta_rad if col % 2 == 0 else sol.psi_rad
    got = math.degrees(arr[leg, branch])
    want = SEED_IK[pose][leg][col]
    # The coursework report prints 2 decimals: agreement to 0.01 deg (its rounding step, plus float slack).
    assert abs(got - want) <= 0.005 + 1e-9, (pose, leg + 1, col, got, want)


@pytest.mark.parametrize(("pose", "want"), [((0, 0, 0), 2.4553), ((60, 60, 30), 0.5030)])
def test_type2_index_reference(robot: Robot, pose: tuple[int, int, int], want: float) -> None:
    got = float(kin.type2_index(robot, Pose.from_deg(*pose), "+++"))
    assert got == pytest.approx(want, abs=5e-5)
    assert _type2_independent(robot, np.array(Pose.from_deg(*pose).as_array()), "+++") == pytest.approx(got, abs=1e-12)


# ---------------------------------------------------------------------------------------
# Independent computations (written from docs/conventions.md, not from kinematics.py)
# ---------------------------------------------------------------------------------------
def _platform_points(robot: Robot, q: np.ndarray) -> np.ndarray:
    """P_i = p + Rot(phi) b_i for one pose, (3, 2)."""
    c, s = math.cos(q[2]), math.sin(q[2])
    rot = np.array([[c, -s], [s, c]])
    return q[:2] + np.asarray(robot.platform_points_mm) @ rot.T


def _elbows(robot: Robot, theta: np.ndarray) -> np.ndarray:
    base = np.asarray(robot.base_points_mm)
    l1 = np.asarray(robot.proximal_mm)
    return base + l1[:, None] * np.column_stack([np.cos(theta), np.sin(theta)])


def _type2_independent(robot: Robot, q: np.ndarray, mode: str) -> float:
    theta = kin.joint_angles(robot, q, mode)
    p = _platform_points(robot, q)
    m = _elbows(robot, theta)
    u = (p - m) / np.linalg.norm(p - m, axis=1, keepdims=True)
    e = p - q[:2]
    rho = float(np.mean(np.linalg.norm(np.asarray(robot.platform_points_mm), axis=1)))
    rows = np.column_stack([u, (e[:, 0] * u[:, 1] - e[:, 1] * u[:, 0]) / rho])
    return float(np.linalg.det(rows))


poses_st = st.tuples(
    st.floats(-180, 180), st.floats(-180, 180), st.floats(-math.pi / 2, math.pi / 2)
).map(np.array)
modes_st = st.sampled_from(MODES)
fast = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])


@fast
@given(q=poses_st)
def test_reach_margin_sign_is_reachability(robot: Robot, q: np.ndarray) -> None:
    sol = kin.ik(robot, q)
    d = np.linalg.norm(_platform_points(robot, q) - np.asarray(robot.base_points_mm), axis=1)
    l1, l2 = np.asarray(robot.proximal_mm), np.asarray(robot.distal_mm)
    inside = (np.abs(l1 - l2) < d) & (d < l1 + l2)
    np.testing.assert_allclose(sol.distance_mm, d, atol=1e-9)
    np.testing.assert_allclose(sol.margin_mm, np.minimum(l1 + l2 - d, d - np.abs(l1 - l2)), atol=1e-9)
    np.testing.assert_array_equal(sol.margin_mm > 0, inside)
    np.testing.assert_array_equal(sol.reachable, inside)
    np.testing.assert_array_equal(kin.reach_margins(robot, q) > 0, inside)
    np.testing.assert_array_equal(np.all(np.isfinite(sol.theta_rad), axis=1), inside)
    listed = {leg for leg, _, _ in kin.unreachable_legs(robot, q)}
    assert listed == {i + 1 for i in range(3) if not inside[i]}


@fast
@given(q=poses_st)
def test_ik_solutions_close_the_legs(robot: Robot, q: np.ndarray) -> None:
    sol = kin.ik(robot, q)
    p = _platform_points(robot, q)
    l2 = np.asarray(robot.distal_mm)
    for j, sign in enumerate((1.0, -1.0)):
        th = sol.theta_rad[:, j]
        ok = np.isfinite(th)
        m = _elbows(robot, np.where(ok, th, 0.0))
        dist = p - m
        np.testing.assert_allclose(np.linalg.norm(dist, axis=1)[ok], l2[ok], atol=1e-8)
        prox = m - np.asarray(robot.base_points_mm)
        psi = np.arctan2(prox[:, 0] * dist[:, 1] - prox[:, 1] * dist[:, 0], np.sum(prox * dist, axis=1))
        wrapped = np.angle(np.exp(1j * (psi[ok] - sol.psi_rad[ok, j])))     # +-180 deg are one angle
        np.testing.assert_allclose(wrapped, 0.0, atol=1e-8)
        assert np.all(sign * sol.psi_rad[ok, j] >= 0)
        assert np.all((th[ok] > -math.pi) & (th[ok] <= math.pi))


def test_vectorised_ik_equals_one_at_a_time(robot: Robot) -> None:
    rng = np.random.default_rng(7)
    q = np.column_stack([rng.uniform(-200, 200, 500), rng.uniform(-200, 200, 500), rng.uniform(-1.5, 1.5, 500)])
    batch = kin.ik(robot, q)
    assert batch.theta_rad.shape == (500, 3, 2) and batch.margin_mm.shape == (500, 3)
    for k in range(0, 500, 7):
        one = kin.ik(robot, Pose(*q[k]))
        for name in ("theta_rad", "psi_rad", "distance_mm", "margin_mm"):
            np.testing.assert_allclose(getattr(batch, name)[k], getattr(one, name), rtol=1e-13, atol=1e-12)
        np.testing.assert_array_equal(batch.reachable[k], one.reachable)
    grid = kin.ik(robot, q.reshape(20, 25, 3))
    np.testing.assert_array_equal(grid.theta_rad.reshape(500, 3, 2), batch.theta_rad)
    assert np.isnan(batch.theta_rad).any() and np.isfinite(batch.theta_rad).any()   # both kinds


def test_ik_across_blocks_equals_leg_ik_per_leg(robot: Robot) -> None:
    """ik works in blocks of poses: across block edges it gives exactly what leg_ik gives on
    each leg's platform-point offsets (the same formulas, element by element)."""
    rng = np.random.default_rng(11)
    n = 2 * 4096 + 37
    q = np.column_stack([rng.uniform(-220, 220, n), rng.uniform(-220, 220, n), rng.uniform(-3, 3, n)])
    sol = kin.ik(robot, q)
    t = kin.platform_points(robot, q) - robot.base_xy
    th_p, th_m, psi_p, d, m = kin.leg_ik(t[..., 0], t[..., 1], robot.l1, robot.l2)
    np.testing.assert_array_equal(sol.theta_rad, np.stack([th_p, th_m], axis=-1))
    np.testing.assert_array_equal(sol.psi_rad, np.stack([psi_p, -psi_p], axis=-1))
    np.testing.assert_array_equal(sol.distance_mm, d)
    np.testing.assert_array_equal(sol.margin_mm, m)
    np.testing.assert_array_equal(sol.reachable, m > 0)
    assert sol.reachable.any() and not sol.reachable.all()


def test_leg_ik_writes_into_out(robot: Robot) -> None:
    rng = np.random.default_rng(12)
    tx, ty = rng.uniform(-300, 300, 50), rng.uniform(-300, 300, 50)
    want = kin.leg_ik(tx, ty, np.asarray(170.0), np.asarray(130.0))
    big = np.full((5, 50, 2), -7.0)
    outs = tuple(big[k, :, 1] for k in range(5))
    got = kin.leg_ik(tx, ty, np.asarray(170.0), np.asarray(130.0), out=outs)
    for w, g, o in zip(want, got, outs, strict=True):
        np.testing.assert_array_equal(g, w)
        assert np.shares_memory(g, o)
    np.testing.assert_array_equal(big[:, :, 1], np.stack(want))
    assert np.all(big[:, :, 0] == -7.0)                    # nothing written beside the views


def test_joint_angles_pick_the_branches(robot: Robot) -> None:
    q = Pose.from_deg(60, 60, 30)
    sol = kin.ik(robot, q)
    for mode in MODES:
        want = [sol.theta_rad[i, 0 if c == "+" else 1] for i, c in enumerate(mode)]
        np.testing.assert_array_equal(kin.joint_angles(robot, q, mode), want)
        np.testing.assert_array_equal(sol.theta_for_mode(mode), want)


@fast
@given(q=poses_st, mode=modes_st, direction=st.tuples(*[st.floats(-1, 1)] * 3))
def test_jacobians_against_finite_differences(robot: Robot, q: np.ndarray, mode: str,
                                              direction: tuple[float, float, float]) -> None:
    from hypothesis import assume

    assume(np.min(kin.reach_margins(robot, q)) > 2.0)
    v = np.array(direction) * [1.0, 1.0, 1.0 / 130.0]            # mm/s, mm/s, rad/s
    assume(np.linalg.norm(v) > 1e-2)
    h = 1e-5
    th_dot = (kin.joint_angles(robot, q + h * v, mode) - kin.joint_angles(robot, q - h * v, mode)) / (2 * h)
    a, b = kin.jacobians(robot, q, mode)
    assert a.shape == (3, 3) and b.shape == (3, 3)
    assert np.count_nonzero(b - np.diag(np.diag(b))) == 0
    scale = np.max(np.abs(a @ v)) + np.max(np.abs(b)) * np.max(np.abs(th_dot)) + 1.0
    np.testing.assert_allclose(a @ v + b @ th_dot, 0.0, atol=1e-6 * scale)
    # and each row is the derivative of the loop closure |P_i - M_i|**2 / 2
    p = _platform_points(robot, q)
    m = _elbows(robot, kin.joint_angles(robot, q, mode))
    np.testing.assert_allclose(a[:, :2], p - m, atol=1e-9)


def test_jacobians_vectorised(robot: Robot) -> None:
    q = np.array([[0.0, 0.0, 0.0], [60.0, 60.0, math.radians(30)]])
    a, b = kin.jacobians(robot, q, "+-+")
    assert a.shape == (2, 3, 3) and b.shape == (2, 3, 3)
    a1, b1 = kin.jacobians(robot, q[1], "+-+")
    np.testing.assert_allclose(a[1], a1)
    np.testing.assert_allclose(b[1], b1)


@fast
@given(q=poses_st, mode=modes_st)
def test_type2_index_matches_definition(robot: Robot, q: np.ndarray, mode: str) -> None:
    from hypothesis import assume

    assume(np.min(kin.reach_margins(robot, q)) > 0.5)
    got = float(kin.type2_index(robot, q, mode))
    assert got == pytest.approx(_type2_independent(robot, q, mode), abs=1e-9)
    # det A = 0 exactly where the index is zero: det A / prod |d_i| = rho * index
    a, _ = kin.jacobians(robot, q, mode)
    norms = np.prod(np.linalg.norm(a[:, :2], axis=1))
    assert np.linalg.det(a) / norms == pytest.approx(robot.platform_rho_mm * got, abs=1e-6)


def test_type2_index_nan_when_unreachable(robot: Robot) -> None:
    assert np.isnan(kin.type2_index(robot, Pose.from_deg(300, 0, 0), "+++"))


def test_velocity_conditioning(robot: Robot) -> None:
    c = kin.velocity_conditioning(robot, np.array([[0.0, 0.0, 0.0], [400.0, 0.0, 0.0]]), "+++")
    assert 1.0 <= c[0] < 100.0
    assert c[1] == np.inf


@pytest.mark.parametrize("bad", [
    [1.0, 2.0], [[1.0, 2.0, 3.0, 4.0]], [float("nan"), 0.0, 0.0], [0.0, float("inf"), 0.0], "abc", 3.0,
])
def test_ik_rejects_bad_poses(robot: Robot, bad: object) -> None:
    with pytest.raises(InputError):
        kin.ik(robot, bad)


@pytest.mark.parametrize("bad", ["++", "+-x", "++++", "", 3])
def test_bad_working_mode(bad: object) -> None:
    with pytest.raises(InputError, match="working mode"):
        kin.parse_mode(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), True, "1"])
def test_pose_validation(bad: object) -> None:
    with pytest.raises(InputError):
        Pose(bad, 0.0, 0.0)  # type: ignore[arg-type]


def test_irregular_robot_ik_closes() -> None:
    r = Robot(base_points_mm=((240.0, -160.0), (-260.0, -120.0), (10.0, 300.0)),
              platform_points_mm=((100.0, -70.0), (-120.0, -50.0), (5.0, 140.0)),
              proximal_mm=(150.0, 170.0, 190.0), distal_mm=(180.0, 140.0, 120.0))
    q = np.array([10.0, -15.0, 0.2])
    sol = kin.ik(r, q)
    assert sol.all_reachable
    p = _platform_points(r, q)
    for j in range(2):
        m = _elbows(r, sol.theta_rad[:, j])
        np.testing.assert_allclose(np.linalg.norm(p - m, axis=1), r.distal_mm, atol=1e-9)
