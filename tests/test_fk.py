"""Forward kinematics: every assembly mode, and no root may be missed.

Two independent witnesses for completeness:

* a dense scan in phi: for each phi, legs 1 and 2 place the platform centre on the
  intersection of two circles (two branches); every sign change of leg 3's loop residual
  along a branch is a root, refined by bisection and required in the FK output;
* inverse kinematics round trips: the joints of a random reachable pose in a random working
  mode must give back that pose, in that mode, among the FK solutions.

Robots: the coursework robot, an irregular one (explicit base and platform points, per-leg
lengths) and one with l1 < l2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from needleplan import kinematics as kin
from needleplan.errors import InputError
from needleplan.kinematics import MODES
from needleplan.robot import Robot

SIX_MODES_THETA_DEG = (163.5579, 39.0496, -104.6622)

ROBOTS = {
    "seed": Robot.default(),
    "irregular": Robot(
        base_points_mm=((240.0, -160.0), (-260.0, -120.0), (10.0, 300.0)),
        platform_points_mm=((100.0, -70.0), (-120.0, -50.0), (5.0, 140.0)),
        proximal_mm=(150.0, 170.0, 190.0),
        distal_mm=(180.0, 140.0, 120.0),
    ),
    "l1<l2": Robot(
        base_points_mm=Robot.default().base_points_mm,
        platform_points_mm=Robot.default().platform_points_mm,
        proximal_mm=(130.0, 130.0, 130.0),
        distal_mm=(170.0, 170.0, 170.0),
    ),
}


# ---------------------------------------------------------------------------------------
# Independent geometry (from docs/conventions.md only)
# ---------------------------------------------------------------------------------------
def _elbows(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """M_i = B_i + l1_i (cos theta_i, sin theta_i), shape (..., 3, 2)."""
    base, l1 = np.asarray(robot.base_points_mm), np.asarray(robot.proximal_mm)
    return base + l1[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)


def _rotated(robot: Robot, phi: np.ndarray) -> np.ndarray:
    """Rot(phi) b_i, shape (..., 3, 2)."""
    b = np.asarray(robot.platform_points_mm)
    c, s = np.cos(phi)[..., None], np.sin(phi)[..., None]
    return np.stack([c * b[:, 0] - s * b[:, 1], s * b[:, 0] + c * b[:, 1]], axis=-1)


def _two_leg_branches(robot: Robot, m: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Platform centres that close legs 1 and 2 at rotation phi, and leg 3's residual.

    Returns p (2, ..., 2) for the two circle-intersection branches, valid (...) where the
    circles meet, and g (2, ...) = |P_3 - M_3|**2 - l2_3**2.
    """
    l2 = np.asarray(robot.distal_mm)
    rb = _rotated(robot, phi)
    c1, c2 = m[..., 0, :] - rb[..., 0, :], m[..., 1, :] - rb[..., 1, :]
    dv = c2 - c1
    dd = np.linalg.norm(dv, axis=-1)
    a = (l2[0] ** 2 - l2[1] ** 2 + dd ** 2) / (2 * dd)
    h2 = l2[0] ** 2 - a ** 2
    valid = h2 >= 0
    h = np.sqrt(np.where(valid, h2, 0.0))[..., None]
    u = dv / dd[..., None]
    perp = np.stack([-u[..., 1], u[..., 0]], axis=-1)
    mid = c1 + a[..., None] * u
    p = np.stack([mid + h * perp, mid - h * perp])
    g = np.sum((p + rb[..., 2, :] - m[..., 2, :]) ** 2, axis=-1) - l2[2] ** 2
    return p, valid, g


def scan_roots(robot: Robot, theta: np.ndarray, k: int = 2048) -> list[list[tuple[float, float, float, bool]]]:
    """Roots of the FK seen by a dense phi scan, per row of theta (T, 3).

    Each root is (x_mm, y_mm, phi_rad, exact): ``exact`` roots were bracketed on one branch
    and bisected to machine precision; the others lie where the two branches join (the
    circles are tangent) and are only known to within a grid step in phi.
    """
    m = _elbows(robot, theta)
    phi = -np.pi + 2 * np.pi * np.arange(k) / k
    p, valid, g = _two_leg_branches(robot, m[:, None], phi[None, :])
    pos = g > 0
    nxt = np.roll(valid, -1, axis=1)
    br, ti, ki = np.nonzero(valid & nxt & (pos != np.roll(pos, -1, axis=2)))
    lo, hi, mt, rows = phi[ki], phi[ki] + 2 * np.pi / k, m[ti], np.arange(br.size)
    glo = _two_leg_branches(robot, mt, lo)[2][br, rows]
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        gmid = _two_leg_branches(robot, mt, mid)[2][br, rows]
        same = (gmid > 0) == (glo > 0)
        lo, glo, hi = np.where(same, mid, lo), np.where(same, gmid, glo), np.where(same, hi, mid)
    pr = _two_leg_branches(robot, mt, lo)[0][br, rows]
    roots: list[list[tuple[float, float, float, bool]]] = [[] for _ in range(theta.shape[0])]
    for j in range(br.size):
        roots[ti[j]].append((pr[j, 0], pr[j, 1], lo[j], True))
    edge = (valid & ~nxt) | (valid & ~np.roll(valid, 1, axis=1))
    for t, kk in zip(*np.nonzero(edge & (pos[0] != pos[1])), strict=True):
        roots[t].append((p[0, t, kk, 0], p[0, t, kk, 1], phi[kk], False))
    return roots


def _check_assemblies(robot: Robot, theta: np.ndarray, found: list[kin.Assembly]) -> None:
    """Every FK answer closes the three loops, has the stated mode and type-2 index."""
    m = _elbows(robot, theta)
    base = np.asarray(robot.base_points_mm)
    phis = [a.pose.phi_rad for a in found]
    assert phis == sorted(phis)
    assert all(-math.pi <= v <= math.pi for v in phis)
    for a in found:
        q = a.pose.as_array()
        p = q[:2] + _rotated(robot, np.array(q[2]))
        dist, prox = p - m, m - base
        np.testing.assert_allclose(np.linalg.norm(dist, axis=1), robot.distal_mm, atol=1e-6)
        psi = np.arctan2(prox[:, 0] * dist[:, 1] - prox[:, 1] * dist[:, 0], np.sum(prox * dist, axis=1))
        assert a.mode == "".join("+" if v > 0 else "-" for v in psi)
        assert a.type2_index == pytest.approx(float(kin.type2_index(robot, q, a.mode)), abs=1e-6)


def _assert_scan_roots_found(robot: Robot, theta: np.ndarray, k: int = 2048) -> int:
    """Every scan root is matched by its own FK assembly; returns the number of roots."""
    step = 2 * np.pi / k
    total = 0
    for t, roots in enumerate(scan_roots(robot, theta, k)):
        found = kin.fk(robot, theta[t])
        _check_assemblies(robot, theta[t], found)
        used: set[int] = set()
        for x, y, phi, exact in sorted(roots, key=lambda r: not r[3]):   # exact roots first
            best = None
            for i, a in enumerate(found):
                if i in used:
                    continue
                dphi = abs(math.remainder(a.pose.phi_rad - phi, 2 * math.pi))
                dxy = math.hypot(a.pose.x_mm - x, a.pose.y_mm - y)
                if (exact and dphi < 1e-7 and dxy < 1e-4) or (not exact and dphi < 3 * step):
                    best = i
                    break
            assert best is not None, (
                f"FK missed a root at theta = {np.degrees(theta[t]).tolist()} deg: "
                f"x = {x:.4f} mm, y = {y:.4f} mm, phi = {math.degrees(phi):.5f} deg; "
                f"FK gave {[(a.pose.x_mm, a.pose.y_mm, a.pose.phi_deg) for a in found]}"
            )
            used.add(best)
        total += len(roots)
    return total


def _random_reachable(robot: Robot, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """n random reachable poses, random working modes and their joint angles."""
    q = np.column_stack([rng.uniform(-200, 200, 20 * n), rng.uniform(-200, 200, 20 * n),
                         rng.uniform(-1.5, 1.5, 20 * n)])
    q = q[kin.ik(robot, q).all_reachable][:n]
    assert len(q) == n
    modes = [str(m) for m in rng.choice(MODES, n)]
    sign = np.array([kin.parse_mode(m) for m in modes])
    sol = kin.ik(robot, q)
    theta = np.where(sign > 0, sol.theta_rad[..., 0], sol.theta_rad[..., 1])
    return q, theta, modes


# ---------------------------------------------------------------------------------------
# Tests
# ---------------------------------------------------------------------------------------
def test_six_assembly_modes(robot: Robot) -> None:
    theta = np.radians(SIX_MODES_THETA_DEG)
    found = kin.fk(robot, theta)
    assert len(found) == 6
    assert len({a.mode for a in found}) == 6
    _check_assemblies(robot, theta, found)
    for a in found:       # IK of each pose in its mode gives back the joints
        np.testing.assert_allclose(kin.joint_angles(robot, a.pose, a.mode), theta, atol=1e-9)
    assert _assert_scan_roots_found(robot, theta[None, :], k=8192) == 6


def test_seed_poses_round_trip(robot: Robot) -> None:
    q = kin.Pose.from_deg(60, 60, 30)
    for mode in MODES:
        found = kin.fk(robot, kin.joint_angles(robot, q, mode))
        match = [a for a in found if a.mode == mode
                 and np.allclose(a.pose.as_array(), q.as_array(), atol=1e-9)]
        assert len(match) == 1, mode


@pytest.mark.parametrize("name", list(ROBOTS))
def test_no_root_missed_against_dense_scan(name: str) -> None:
    robot = ROBOTS[name]
    rng = np.random.default_rng(2024)
    random_theta = rng.uniform(-np.pi, np.pi, (300, 3))
    _, ik_theta, _ = _random_reachable(robot, rng, 300)
    n_random = _assert_scan_roots_found(robot, random_theta)
    n_ik = _assert_scan_roots_found(robot, ik_theta)
    assert n_random > 20          # the scan saw roots: the comparison is not empty
    assert n_ik >= 300            # every IK-made joint vector has at least its own root


@pytest.mark.parametrize("name", list(ROBOTS))
def test_fk_of_ik_round_trips(name: str) -> None:
    robot = ROBOTS[name]
    rng = np.random.default_rng(99)
    q, theta, modes = _random_reachable(robot, rng, 1000)
    for qq, th, mode in zip(q, theta, modes, strict=True):
        found = kin.fk(robot, th)
        hit = [a for a in found if a.mode == mode and np.max(np.abs(a.pose.as_array() - qq)) < 1e-6]
        assert len(hit) == 1, (name, qq.tolist(), mode, found)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(x=st.floats(-180, 180), y=st.floats(-180, 180), phi=st.floats(-1.5, 1.5), mode=st.sampled_from(MODES))
def test_fk_contains_the_ik_pose(robot: Robot, x: float, y: float, phi: float, mode: str) -> None:
    q = np.array([x, y, phi])
    assume(bool(kin.ik(robot, q).all_reachable))
    theta = kin.joint_angles(robot, q, mode)
    found = kin.fk(robot, theta)
    assert any(a.mode == mode and np.max(np.abs(a.pose.as_array() - q)) < 1e-6 for a in found), found


def test_type2_singular_pose_is_still_found(robot: Robot) -> None:
    """A pose on a type-2 singularity is a double root of the FK equation."""
    q0 = np.array([0.0, 0.0, 0.0])

    def f(y: float) -> float:
        return float(kin.type2_index(robot, q0 + [0.0, y, 0.0], "+-+"))

    ys = np.linspace(-150, 150, 301)
    vals = np.array([f(v) for v in ys])
    j = int(np.flatnonzero(np.isfinite(vals[:-1]) & (np.sign(vals[:-1]) != np.sign(vals[1:])))[0])
    lo, hi = ys[j], ys[j + 1]
    for _ in range(60):                       # bisection to the singular pose
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.sign(f(mid)) == np.sign(f(lo)) else (lo, mid)
    y0 = 0.5 * (lo + hi)
    q = q0 + [0.0, y0, 0.0]
    assert abs(f(y0)) < 1e-9
    found = kin.fk(robot, kin.joint_angles(robot, q, "+-+"))
    assert min(np.max(np.abs(a.pose.as_array() - q)) for a in found) < 1e-3


def test_no_assembly_is_empty(robot: Robot) -> None:
    assert kin.fk(robot, np.radians([-90.0, 10.0, -45.0])) == []
    assert _assert_scan_roots_found(robot, np.radians([[-90.0, 10.0, -45.0]]), k=8192) == 0


@pytest.mark.parametrize("bad", [[0.0, 0.0], [0.0, float("nan"), 0.0], [[0.0, 0.0, 0.0]], [float("inf")] * 3])
def test_fk_rejects_bad_angles(robot: Robot, bad: list) -> None:
    with pytest.raises(InputError):
        kin.fk(robot, bad)
