"""Differential kinematics: Jacobians, joint rates and their derivatives along a curve, the
type-2 index, velocity conditioning and the working mode of given joint angles (mm, rad)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..robot import Robot
from .formulas import (
    cross2,
    elbow_cosine,
    platform_point,
    platform_point_derivatives,
    proximal_angle_derivatives,
    proximal_direction,
    rotation_terms,
    type2_determinant,
)
from .inverse import elbow_points, joint_angles_from_points, leg_ik, legs, platform_points
from .poses import MODES, as_poses, parse_mode


def jacobians(robot: Robot, poses: Any, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of ``A x_dot + B theta_dot = 0``, x_dot = (x_dot mm/s, y_dot mm/s, phi_dot rad/s).

    Returns
    -------
    A : ndarray, shape (..., 3, 3)
        Rows ``[d_ix, d_iy, e_i x d_i]``, d_i = P_i - M_i, e_i = P_i - p (mm, mm, mm**2).
    B : ndarray, shape (..., 3, 3)
        Diagonal, ``B_ii = -(M_i - B_i) x d_i`` (mm**2).
    """
    p, m, q = legs(robot, poses, mode)
    return _jacobians_from_points(robot, p, m, q)


def _jacobians_from_points(robot: Robot, p: np.ndarray, m: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = p - m
    e = p - q[..., None, :2]
    a = np.concatenate([d, cross2(e, d)[..., None]], axis=-1)
    bdiag = -cross2(m - robot.base_xy, d)
    b = bdiag[..., :, None] * np.eye(3)
    return a, b


def joint_velocities(robot: Robot, poses: Any, pose_rates: Any, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles and the joint rates of a pose motion, ``theta_dot = -B^-1 A x_dot``.

    Parameters
    ----------
    poses : array_like, shape (..., 3)
        (x_mm, y_mm, phi_rad).
    pose_rates : array_like, shape (..., 3)
        (x_dot, y_dot, phi_dot) in mm and rad per unit of time (or of any path parameter).
    mode : str

    Returns
    -------
    theta_rad, theta_dot : ndarray, shape (..., 3)
        One IK evaluation serves both (the Jacobian rows are formed without 3x3 matrices).
    """
    q = as_poses(poses)
    rate = np.asarray(pose_rates, dtype=float)
    p = platform_points(robot, q)
    theta = joint_angles_from_points(robot, p, mode)
    m = elbow_points(robot, theta)
    d = p - m
    e = p - q[..., None, :2]
    num = d[..., 0] * rate[..., None, 0] + d[..., 1] * rate[..., None, 1] + cross2(e, d) * rate[..., None, 2]
    return theta, num / cross2(m - robot.base_xy, d)


def joint_path_derivatives(robot: Robot, poses: Any, d1: Any, d2: Any, d3: Any,
                           mode: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joint angles and their first three derivatives along a pose curve, exactly: each
    leg's closure differentiated three times (:func:`.formulas.proximal_angle_derivatives`,
    with the platform points' derivatives of :func:`.formulas.platform_point_derivatives`;
    ``l1 c = -B_ii`` there).

    Parameters
    ----------
    poses, d1, d2, d3 : array_like, shape (..., 3)
        Poses (x_mm, y_mm, phi_rad) and their first three derivatives along the curve (in
        any parameter: the results are derivatives in the same parameter).
    mode : str

    Returns
    -------
    theta, theta1, theta2, theta3 : ndarray, shape (..., 3)
        rad and rad per unit of the parameter (squared, cubed); inf or NaN at a type-1
        singularity.
    """
    q = as_poses(poses)
    shape = q.shape[:-1]
    # one leg at a time on contiguous 1-D arrays (much faster than (..., 3) broadcasting)
    cols = [np.ascontiguousarray(np.asarray(d, dtype=float).reshape(-1, 3).T) for d in (q, d1, d2, d3)]
    (x, y, phi), (x1, y1, f1), (x2, y2, f2), (x3, y3, f3) = cols
    c_phi, s_phi = np.cos(phi), np.sin(phi)
    terms = rotation_terms(f1, f2, f3)
    lin = (x1, y1, x2, y2, x3, y3)
    sigma = parse_mode(mode)
    out = np.empty((4, 3, x.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(3):
            l1, l2 = float(robot.l1[i]), float(robot.l2[i])
            rx, ry = platform_point(0.0, 0.0, c_phi, s_phi, float(robot.platform_xy[i, 0]),
                                    float(robot.platform_xy[i, 1]))
            tx, ty = x + rx - float(robot.base_xy[i, 0]), y + ry - float(robot.base_xy[i, 1])
            d_sq = tx * tx + ty * ty
            cpsi = elbow_cosine(d_sq, l1, l2)
            spsi = sigma[i] * np.sqrt(1.0 - cpsi * cpsi)                 # NaN out of reach
            ex, ey = proximal_direction(tx, ty, cpsi, spsi, l1, l2, d_sq)
            t1 = platform_point_derivatives(rx, ry, lin, f1, f2, terms)     # t' = P', t'', t'''
            th1, th2, th3 = proximal_angle_derivatives((tx, ty), (ex, ey), t1[0:2], t1[2:4], t1[4:6], l1)
            out[0, i] = np.arctan2(ey, ex)
            out[1, i], out[2, i], out[3, i] = th1, th2, th3
    theta, th1, th2, th3 = (np.ascontiguousarray(o.T).reshape(*shape, 3) for o in out)
    return theta, th1, th2, th3


def type2_index_from_points(robot: Robot, p: np.ndarray, m: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Type-2 index from platform points P, elbow points M (..., 3, 2) and poses (..., 3)."""
    u = p - m
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    e = p - q[..., None, :2]
    return type2_determinant(
        [(u[..., i, 0], u[..., i, 1]) for i in range(3)],
        [(e[..., i, 0], e[..., i, 1]) for i in range(3)],
        robot.platform_rho_mm,
    )


def type2_indices(robot: Robot, poses: Any, modes: Sequence[str] = MODES) -> np.ndarray:
    """Type-2 index of each of ``modes``, shape (..., len(modes)), in their order.

    One IK evaluation serves all of them.
    """
    q = as_poses(poses)
    p = platform_points(robot, q)
    t = p - robot.base_xy
    th_p, th_m, *_ = leg_ik(t[..., 0], t[..., 1], robot.l1, robot.l2)
    out = []
    for mode in modes:
        th = np.where(parse_mode(mode) > 0, th_p, th_m)
        out.append(type2_index_from_points(robot, p, elbow_points(robot, th), q))
    return np.stack(out, axis=-1)


def type2_index(robot: Robot, poses: Any, mode: str) -> np.ndarray:
    """Scale-free type-2 index of docs/conventions.md, shape (...); NaN where a leg cannot reach.

    Zero at a parallel singularity; its sign is constant in a singularity-free region.
    """
    p, m, q = legs(robot, poses, mode)
    return type2_index_from_points(robot, p, m, q)


def velocity_conditioning(robot: Robot, poses: Any, mode: str) -> np.ndarray:
    """Condition number of the pose-to-joint velocity map ``theta_dot = -B^-1 A x_dot``.

    The rotation column is scaled by the platform radius rho so that the map is unit
    consistent (mm/s in, mm/s at the link scale out). Shape (...); inf at a singularity.
    """
    a, b = jacobians(robot, poses, mode)
    bd = np.diagonal(b, axis1=-2, axis2=-1)
    scale = np.array([1.0, 1.0, 1.0 / robot.platform_rho_mm])
    with np.errstate(divide="ignore", invalid="ignore"):
        j = -(a * scale) / bd[..., :, None]
        cond = np.linalg.cond(np.nan_to_num(j, nan=np.inf, posinf=np.inf))
    return np.where(np.all(np.isfinite(j), axis=(-1, -2)), cond, np.inf)


def working_mode_of(robot: Robot, poses: Any, theta_rad: Any) -> tuple[np.ndarray, np.ndarray]:
    """Elbow angle and loop-closure error of given poses with given joint angles.

    Returns
    -------
    psi_rad : ndarray, shape (..., 3)
        Signed elbow angle (distal relative to proximal); its sign is the branch.
    closure_mm : ndarray, shape (..., 3)
        ``|P_i - M_i| - l2_i``: zero when the leg closes.
    """
    p = platform_points(robot, poses)
    m = elbow_points(robot, theta_rad)
    prox = m - robot.base_xy
    dist = p - m
    psi = np.arctan2(cross2(prox, dist), np.sum(prox * dist, axis=-1))
    return psi, np.linalg.norm(dist, axis=-1) - robot.l2
