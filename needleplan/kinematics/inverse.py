"""Inverse kinematics: platform points, both elbow branches of every leg, reach margins and
joint angles, vectorised over any number of poses (mm, radians)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..robot import Robot
from .formulas import elbow_cosine, platform_point, reach_margin, reach_terms
from .poses import as_poses, parse_mode


def platform_points(robot: Robot, poses: Any) -> np.ndarray:
    """Platform points P_i in the base frame.

    Parameters
    ----------
    poses : array_like, shape (..., 3)
        (x_mm, y_mm, phi_rad).

    Returns
    -------
    ndarray, shape (..., 3, 2), mm.
    """
    q = as_poses(poses)
    c, s = np.cos(q[..., 2:3]), np.sin(q[..., 2:3])
    px, py = platform_point(q[..., 0:1], q[..., 1:2], c, s, robot.platform_xy[:, 0], robot.platform_xy[:, 1])
    return np.stack([px, py], axis=-1)


@dataclass(frozen=True)
class IKResult:
    """Inverse kinematics of every leg, both branches.

    Attributes (``...`` is the batch shape of the poses)
    ----------
    poses : ndarray, shape (..., 3)
        The poses solved (mm, mm, rad).
    theta_rad : ndarray, shape (..., 3, 2)
        Active joint angle per leg and branch (index 0: '+', 1: '-'), in (-pi, pi]; NaN
        where the leg cannot reach.
    psi_rad : ndarray, shape (..., 3, 2)
        Elbow angle per leg and branch; '+' branch positive. NaN where unreachable.
    distance_mm : ndarray, shape (..., 3)
        d_i = |P_i - B_i|.
    margin_mm : ndarray, shape (..., 3)
        Reach margin per leg (negative: unreachable by that many mm).
    reachable : ndarray of bool, shape (..., 3)
        ``|l1 - l2| < d_i < l1 + l2``.
    """

    poses: np.ndarray
    theta_rad: np.ndarray
    psi_rad: np.ndarray
    distance_mm: np.ndarray
    margin_mm: np.ndarray
    reachable: np.ndarray

    @property
    def all_reachable(self) -> np.ndarray:
        """Every leg reaches, shape (...)."""
        return np.all(self.reachable, axis=-1)

    def theta_for_mode(self, mode: str) -> np.ndarray:
        """Joint angles of one working mode, shape (..., 3), rad (NaN where unreachable)."""
        idx = (parse_mode(mode) < 0).astype(int)
        return np.take_along_axis(self.theta_rad, np.broadcast_to(idx[:, None], self.theta_rad.shape[:-1] + (1,)), axis=-1)[..., 0]


def leg_ik(tx: np.ndarray, ty: np.ndarray, l1: np.ndarray | float, l2: np.ndarray | float, *,
           out: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """2R inverse kinematics of legs, both branches (the coursework report's IK.m, vectorised).

    Parameters
    ----------
    tx, ty : ndarray, same shape S
        P_i - B_i, mm.
    l1, l2 : ndarray broadcastable to S, or float
        Link lengths, mm.
    out : five ndarrays of shape S, optional
        Where to write the results (views into larger arrays are fine), as numpy's ``out``.

    Returns
    -------
    theta_plus, theta_minus, psi_plus : ndarray, shape S, rad (NaN where unreachable;
        psi_minus = -psi_plus).
    d : ndarray, shape S, mm.
    margin : ndarray, shape S, mm.
    """
    o: tuple[Any, ...] = (None,) * 5 if out is None else out
    d_sq = tx * tx + ty * ty
    d = np.sqrt(d_sq, out=o[3])
    margin = reach_margin(d, l1, l2)
    if o[4] is not None:
        o[4][...] = margin
        margin = o[4]
    cpsi = elbow_cosine(d_sq, l1, l2)
    with np.errstate(invalid="ignore"):
        spsi = np.sqrt(1.0 - cpsi * cpsi)
    spsi = np.where(margin > 0.0, spsi, np.nan)
    k1 = l1 + l2 * cpsi
    k2 = l2 * spsi
    a, b = k1 * ty, k2 * tx
    c, e = k1 * tx, k2 * ty
    theta_p = np.arctan2(a - b, c + e, out=o[0])
    theta_m = np.arctan2(a + b, c - e, out=o[1])
    psi_p = np.arctan2(spsi, cpsi, out=o[2])
    return theta_p, theta_m, psi_p, d, margin


#: Poses per block of :func:`ik`: a block's temporaries stay in the processor's cache.
_IK_BLOCK = 4096


def ik(robot: Robot, poses: Any) -> IKResult:
    """Inverse kinematics, vectorised over any number of poses.

    Parameters
    ----------
    robot : Robot
    poses : Pose or array_like, shape (..., 3)
        (x_mm, y_mm, phi_rad).

    Returns
    -------
    IKResult
        Both branches of every leg, distances, reach margins (mm) and reachability.
    """
    q = as_poses(poses)
    flat = q.reshape(-1, 3)
    n = flat.shape[0]
    theta, psi = np.empty((n, 3, 2)), np.empty((n, 3, 2))
    dist, margin = np.empty((n, 3)), np.empty((n, 3))
    # One leg at a time on blocks of contiguous 1-D arrays, the results written in place:
    # several times faster than (n, 3) broadcasting over large arrays.
    legs = [(float(robot.platform_xy[i, 0]), float(robot.platform_xy[i, 1]), float(robot.base_xy[i, 0]),
             float(robot.base_xy[i, 1]), float(robot.l1[i]), float(robot.l2[i])) for i in range(3)]
    for s0 in range(0, n, _IK_BLOCK):
        blk = slice(s0, min(s0 + _IK_BLOCK, n))
        x, y = flat[blk, 0], flat[blk, 1]
        c, s = np.cos(flat[blk, 2]), np.sin(flat[blk, 2])
        for i, (bx, by, base_x, base_y, l1, l2) in enumerate(legs):
            px, py = platform_point(x, y, c, s, bx, by)
            leg_ik(px - base_x, py - base_y, l1, l2,
                   out=(theta[blk, i, 0], theta[blk, i, 1], psi[blk, i, 0], dist[blk, i], margin[blk, i]))
    np.negative(psi[..., 0], out=psi[..., 1])
    shape = q.shape[:-1]
    return IKResult(
        poses=q,
        theta_rad=theta.reshape(*shape, 3, 2),
        psi_rad=psi.reshape(*shape, 3, 2),
        distance_mm=dist.reshape(*shape, 3),
        margin_mm=margin.reshape(*shape, 3),
        reachable=margin.reshape(*shape, 3) > 0.0,
    )


def reach_margins(robot: Robot, poses: Any) -> np.ndarray:
    """Reach margin of every leg, shape (..., 3), mm (negative: unreachable)."""
    t = platform_points(robot, poses) - robot.base_xy
    return reach_margin(np.hypot(t[..., 0], t[..., 1]), robot.l1, robot.l2)


def unreachable_legs(robot: Robot, pose: Any) -> list[tuple[int, str, float]]:
    """Legs that cannot reach one pose: ``[(leg 1..3, "too far" | "too close", by_mm), ...]``."""
    t = platform_points(robot, pose) - robot.base_xy
    outer, inner = reach_terms(np.hypot(t[..., 0], t[..., 1]).reshape(3), robot.l1, robot.l2)
    out = []
    for i in range(3):
        if outer[i] <= 0:
            out.append((i + 1, "too far", float(-outer[i])))
        elif inner[i] <= 0:
            out.append((i + 1, "too close", float(-inner[i])))
    return out


def joint_angles(robot: Robot, poses: Any, mode: str) -> np.ndarray:
    """Active joint angles of one working mode, shape (..., 3), rad in (-pi, pi]; NaN where
    a leg cannot reach."""
    return joint_angles_from_points(robot, platform_points(robot, poses), mode)


def joint_angles_from_points(robot: Robot, p: np.ndarray, mode: str) -> np.ndarray:
    """Joint angles of one working mode from platform points P (..., 3, 2), rad."""
    sign = parse_mode(mode)
    t = p - robot.base_xy
    th_p, th_m, *_ = leg_ik(t[..., 0], t[..., 1], robot.l1, robot.l2)
    return np.where(sign > 0, th_p, th_m)


def elbow_points(robot: Robot, theta_rad: Any) -> np.ndarray:
    """Elbow points M_i = B_i + l1 (cos theta_i, sin theta_i), shape (..., 3, 2), mm."""
    th = np.asarray(theta_rad, dtype=float)
    return robot.base_xy + robot.l1[:, None] * np.stack([np.cos(th), np.sin(th)], axis=-1)


def legs(robot: Robot, poses: Any, mode: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Platform points P, elbow points M (..., 3, 2) and the pose array of ``poses`` in ``mode``."""
    q = as_poses(poses)
    p = platform_points(robot, q)
    return p, elbow_points(robot, joint_angles_from_points(robot, p, mode)), q
