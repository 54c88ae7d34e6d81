"""Forward kinematics: every assembly mode of the platform for given active joint angles."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import AssemblyError, InputError
from ..robot import Robot
from .differential import type2_index_from_points, working_mode_of
from .formulas import cross2, platform_point
from .inverse import elbow_points, platform_points
from .poses import Pose


@dataclass(frozen=True)
class Assembly:
    """One assembly mode of the platform for given active joint angles.

    Attributes
    ----------
    pose : Pose
    mode : str
        Working mode, e.g. ``"+-+"``.
    type2_index : float
    """

    pose: Pose
    mode: str
    type2_index: float


_FK_SAMPLES = 32    # phi samples; the residual below is a trig polynomial of degree <= 8
_FK_HARMONICS = 8


def _fk_residual(robot: Robot, m: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each phi, p solving legs 2-3 minus leg 1 (Cramer), and D**2 * (leg-1 residual).

    Returns (f, numerator (..., 2), det D); p = numerator / D.
    """
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    bx, by = robot.platform_xy[:, 0], robot.platform_xy[:, 1]
    wx, wy = platform_point(0.0, 0.0, c, s, bx, by)
    wx, wy = wx - m[:, 0], wy - m[:, 1]                              # (K, 3): R b_i - M_i
    wsq = wx * wx + wy * wy - robot.l2 ** 2
    q00, q01 = 2 * (wx[:, 1] - wx[:, 0]), 2 * (wy[:, 1] - wy[:, 0])
    q10, q11 = 2 * (wx[:, 2] - wx[:, 0]), 2 * (wy[:, 2] - wy[:, 0])
    r2, r3 = -(wsq[:, 1] - wsq[:, 0]), -(wsq[:, 2] - wsq[:, 0])
    det = q00 * q11 - q01 * q10
    nx, ny = q11 * r2 - q01 * r3, -q10 * r2 + q00 * r3
    f = nx * nx + ny * ny + 2 * det * (nx * wx[:, 0] + ny * wy[:, 0]) + det * det * wsq[:, 0]
    return f, np.stack([nx, ny], axis=-1), det


def _fk_newton(robot: Robot, m: np.ndarray, q: np.ndarray, iters: int = 8) -> tuple[np.ndarray, float]:
    """Polish a pose on the three loop equations |P_i - M_i|**2 = l2**2 (Newton)."""
    for _ in range(iters):
        p = platform_points(robot, q)
        d = p - m
        g = np.sum(d * d, axis=-1) - robot.l2 ** 2
        e = p - q[:2]
        jac = 2 * np.concatenate([d, cross2(e, d)[:, None]], axis=-1)
        try:
            step = np.linalg.solve(jac, g)
        except np.linalg.LinAlgError:
            break
        q = q - step
        if np.max(np.abs(step)) < 1e-13 * (1 + np.max(np.abs(q))):
            break
    p = platform_points(robot, q)
    res = float(np.max(np.abs(np.linalg.norm(p - m, axis=-1) - robot.l2)))
    return q, res


def fk(robot: Robot, theta_rad: Any) -> list[Assembly]:
    """Forward kinematics: every real assembly mode (up to six) for given active joints.

    Eliminating x and y (Cramer's rule on the differences of the loop equations) leaves one
    equation in phi, ``D(phi)**2 * r_1(phi) = 0``, a trigonometric polynomial of degree at
    most 8. It is sampled at 32 angles, turned into polynomial coefficients in
    ``z = exp(i phi)`` by an FFT (exact for that degree) and solved with ``numpy.roots``;
    roots near the unit circle are polished by Newton's method on the three loop equations
    and kept when they close every loop to 1e-7 mm.

    Parameters
    ----------
    theta_rad : array_like, shape (3,)
        Active joint angles, rad.

    Returns
    -------
    list of Assembly, sorted by phi; empty when the joints admit no assembly.
    """
    th = np.asarray(theta_rad, dtype=float)
    if th.shape != (3,) or not np.all(np.isfinite(th)):
        raise InputError(f"theta must be 3 finite angles (rad), got {theta_rad!r}")
    m = elbow_points(robot, th)
    phis = 2 * np.pi * np.arange(_FK_SAMPLES) / _FK_SAMPLES
    f, _, _ = _fk_residual(robot, m, phis)
    coef = np.fft.fft(f) / _FK_SAMPLES                      # c_k for k = 0..K-1 (negatives wrap)
    h = _FK_HARMONICS
    ks = np.arange(-h, h + 1)
    c = coef[ks % _FK_SAMPLES]                              # c_{-h} .. c_{h}
    scale = np.max(np.abs(c))
    if scale == 0.0:
        raise AssemblyError("degenerate geometry: forward kinematics is not isolated")
    c = np.where(np.abs(c) < 1e-13 * scale, 0.0, c)
    poly = c[::-1]                                           # highest power first: z**(2h)
    nz = np.flatnonzero(poly)
    poly = poly[nz[0]: nz[-1] + 1] if nz.size else poly
    roots = np.roots(poly) if poly.size > 1 else np.array([])
    cand = roots[np.abs(np.abs(roots) - 1.0) < 5e-2]
    found: list[np.ndarray] = []
    for z in cand:
        phi = float(np.angle(z))
        _, num, det = _fk_residual(robot, m, np.array([phi]))
        if abs(det[0]) < 1e-12:
            continue
        q0 = np.array([num[0, 0] / det[0], num[0, 1] / det[0], phi])
        q, res = _fk_newton(robot, m, q0)
        if not np.all(np.isfinite(q)) or res > 1e-7:
            continue
        q[2] = math.remainder(q[2], 2 * math.pi)
        if all(np.max(np.abs(q - o) * [1, 1, robot.platform_rho_mm]) > 1e-6 for o in found):
            found.append(q)
    found.sort(key=lambda v: v[2])
    out = []
    for q in found:
        psi, _ = working_mode_of(robot, q, th)
        mode = "".join("+" if v > 0 else "-" for v in psi)
        p = platform_points(robot, q)
        out.append(Assembly(Pose(float(q[0]), float(q[1]), float(q[2])), mode,
                            float(type2_index_from_points(robot, p, m, q))))
    return out


def closure_gaps(robot: Robot, theta_rad: Any, orientations: int = 180) -> tuple[Pose, np.ndarray]:
    """How far joint angles are from closing every loop: the platform placement whose worst
    leg comes closest to closing, and each leg's gap there.

    The gap of leg i is ``|P_i - M_i| - l2_i`` (mm; positive: the platform joint is beyond
    the distal length from its elbow). The placement (locally) minimises the largest |gap| (through
    the sum of gap**8, by reweighted Gauss-Newton steps in (x, y) for each of
    ``orientations`` rotations, then around the best rotation more finely). Used to say
    which leg fails to close, and by how much, when :func:`fk` finds no assembly.

    Returns
    -------
    (Pose, ndarray of shape (3,))
    """
    th = np.asarray(theta_rad, dtype=float)
    if th.shape != (3,) or not np.all(np.isfinite(th)):
        raise InputError(f"theta must be 3 finite angles (rad), got {theta_rad!r}")
    m = elbow_points(robot, th)                                          # (3, 2)
    phi = 2 * np.pi * np.arange(orientations) / orientations
    p, worst = _minimax_centres(robot, m, phi)
    k = int(np.argmin(worst))
    step = 2 * np.pi / orientations
    for _ in range(2):                                                   # finer around the best
        phi = phi[k] + np.linspace(-step, step, 41)
        p, worst = _minimax_centres(robot, m, phi)
        k = int(np.argmin(worst))
        step = 2 * step / 40
    q = np.array([p[k, 0], p[k, 1], phi[k]])
    gaps = np.linalg.norm(platform_points(robot, q) - m, axis=-1) - robot.l2
    return Pose(float(q[0]), float(q[1]), math.remainder(float(q[2]), 2 * math.pi)), gaps


def _minimax_centres(robot: Robot, m: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each rotation (K,), the platform centre (K, 2) that minimises the largest leg gap
    (approximately: reweighted least squares of the gaps), and that largest |gap| (K,)."""
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    bx, by = robot.platform_xy[:, 0], robot.platform_xy[:, 1]
    rb = np.stack([c * bx - s * by, s * bx + c * by], axis=-1)          # (K, 3, 2)
    p = np.mean(m[None] - rb, axis=1)                                    # (K, 2)
    weight = np.ones((phi.size, 3))
    for it in range(40):
        d = p[:, None, :] + rb - m[None]                                  # (K, 3, 2)
        r = np.linalg.norm(d, axis=-1)
        unit = d / np.maximum(r, 1e-12)[..., None]
        gap = r - robot.l2
        if it >= 8:       # after plain least squares, weight towards the worst leg (gap**8)
            scale = np.max(np.abs(gap), axis=1, keepdims=True) + 1e-12
            weight = (np.abs(gap) / scale) ** 6 + 1e-9
        wu = unit * weight[..., None]
        jtj = np.einsum("kia,kib->kab", wu, unit) + 1e-12 * np.eye(2)
        p = p - np.linalg.solve(jtj, np.einsum("kia,ki->ka", wu, gap)[..., None])[..., 0]
    d = p[:, None, :] + rb - m[None]
    return p, np.max(np.abs(np.linalg.norm(d, axis=-1) - robot.l2), axis=1)
