"""The robot's shape for collision checks: nine parts, each a convex core swept by a disc.

==========  =======================  ===============================  ==================
index       part                     core (3 vertices, padded)        radius
==========  =======================  ===============================  ==================
0, 1, 2     leg i proximal link      (B_i, M_i, M_i)                  link_radius_mm
3, 4, 5     leg i distal link        (M_i, P_i, P_i)                  link_radius_mm
6           platform                 (P_1, P_2, P_3), anticlockwise   0
7           needle holder            (H, H, H)                        holder_clearance_mm
8           needle shaft             (H, T, T)                        0
==========  =======================  ===============================  ==================

B_i base points, M_i elbows (of the working mode), P_i platform points, T the needle tip
and H the holder, ``shaft_length_mm`` behind the tip along the needle axis
(:class:`needleplan.robot.Needle`). The holder is a disc of radius ``holder_clearance_mm``:
it keeps that distance from the body and from every keep-out.

Every vertex is either an elbow or a point fixed to the platform, which is what the path
NLP's collision constraints are written on (:mod:`.formulas`). Units: mm, radians.
"""

from __future__ import annotations

import math

import numpy as np

from .. import kinematics as kin
from ..robot import Robot

PART_NAMES = ("leg 1 proximal link", "leg 2 proximal link", "leg 3 proximal link",
              "leg 1 distal link", "leg 2 distal link", "leg 3 distal link",
              "platform", "needle holder", "needle shaft")
PROXIMAL, DISTAL = (0, 1, 2), (3, 4, 5)
PLATFORM, HOLDER, SHAFT = 6, 7, 8
N_PARTS = len(PART_NAMES)


def part_radii(robot: Robot) -> np.ndarray:
    """Radius of each part's disc, shape (9,), mm."""
    r = robot.collision.link_radius_mm
    return np.array([r] * 6 + [0.0, robot.needle.holder_clearance_mm, 0.0])


def needle_points(robot: Robot) -> np.ndarray:
    """Holder and tip in the platform frame, shape (2, 2), mm."""
    return np.array([robot.needle.holder_mm, robot.needle.tip_mm], dtype=float)


def platform_order(robot: Robot) -> list[int]:
    """The platform points in counter-clockwise order (the platform's rotation keeps it)."""
    p = robot.platform_xy
    area = (p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0])
    return [0, 1, 2] if area > 0 else [0, 2, 1]


def part_cores(robot: Robot, poses: np.ndarray, mode: str) -> np.ndarray:
    """The parts' cores at poses (K, 3) in ``mode``, shape (K, 9, 3, 2), mm.

    Legs that cannot reach a pose give NaN elbows (the reach checks refuse such poses).
    """
    q = np.asarray(poses, dtype=float).reshape(-1, 3)
    theta = kin.joint_angles(robot, q, mode)
    m = kin.elbow_points(robot, theta)                       # (K, 3, 2)
    p = kin.platform_points(robot, q)                         # (K, 3, 2)
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    nd = needle_points(robot)
    hx, hy = kin.platform_point(q[:, 0, None], q[:, 1, None], c[:, None], s[:, None], nd[:, 0], nd[:, 1])
    h, t = np.stack([hx[:, 0], hy[:, 0]], -1), np.stack([hx[:, 1], hy[:, 1]], -1)
    b = np.broadcast_to(robot.base_xy, m.shape)
    out = np.empty((q.shape[0], N_PARTS, 3, 2))
    out[:, 0:3] = np.stack([b, m, m], axis=2)
    out[:, 3:6] = np.stack([m, p, p], axis=2)
    out[:, PLATFORM] = p[:, platform_order(robot)]          # counter-clockwise, as the cores must be
    out[:, HOLDER] = h[:, None, :]
    out[:, SHAFT] = np.stack([h, t, t], axis=1)
    return out


def elbow_slowness(robot: Robot) -> np.ndarray:
    """Largest ``|dM_i| / |dP_i|`` of each leg where its reach margin is at least
    ``reach_margin_mm``: ``1 / |sin psi|`` at the edge of that range (the elbow turns about
    B_i and keeps l2 from P_i, so ``|dM| |sin psi| <= |dP|``), shape (3,); inf when the
    margin allows a stretched or folded leg."""
    m = robot.planning.reach_margin_mm
    l1, l2 = robot.l1, robot.l2
    d = np.stack([np.abs(l1 - l2) + m, l1 + l2 - m])
    cos_psi = np.clip((d * d - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0)
    sin_min = np.sqrt(np.maximum(1.0 - np.max(cos_psi * cos_psi, axis=0), 0.0))
    return np.where(sin_min > 1e-6, 1.0 / np.maximum(sin_min, 1e-300), math.inf)


def part_speeds(robot: Robot, vxy: float, vrot: float) -> np.ndarray:
    """A bound on how fast any point of each part moves, mm per unit of the path parameter,
    shape (9,), for a path whose speed is bounded by ``vxy`` (translation) and ``vrot``
    (rotation scaled by ``platform_rho_mm``; :meth:`needleplan.path.Path.derivative_bounds`)
    and whose reach margins keep ``reach_margin_mm`` (inf where that bounds nothing).

    A point of a core moves at most as fast as its fastest vertex (it is a fixed convex
    combination of them); a point fixed to the platform at radius r at most ``vxy + vrot r / rho``.
    """
    rho = robot.platform_rho_mm

    def fixed(points: np.ndarray) -> float:
        return vxy + vrot * float(np.max(np.linalg.norm(points, axis=-1))) / rho

    plat = np.array([fixed(robot.platform_xy[i]) for i in range(3)])
    elbow = plat * elbow_slowness(robot)
    nd = needle_points(robot)
    return np.concatenate([elbow, np.maximum(elbow, plat), [fixed(robot.platform_xy), fixed(nd[0]), fixed(nd)]])


def vertex_kinds(robot: Robot) -> list[list[tuple[str, int | tuple[float, float]]]]:
    """Per part, its moving vertices: ``("elbow", leg)`` or ``("platform", (bx, by))``
    (the base point of a proximal link does not move)."""
    hold, tip = robot.needle.holder_mm, robot.needle.tip_mm
    plat = [tuple(map(float, robot.platform_xy[i])) for i in range(3)]
    out: list[list[tuple[str, int | tuple[float, float]]]] = []
    out += [[("elbow", i)] for i in range(3)]
    out += [[("elbow", i), ("platform", plat[i])] for i in range(3)]       # type: ignore[list-item]
    out.append([("platform", b) for b in plat])                             # type: ignore[misc]
    out.append([("platform", hold)])
    out.append([("platform", hold), ("platform", tip)])
    return out
