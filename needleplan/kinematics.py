"""Kinematics of the planar 3-RRR robot: IK, FK (all assembly modes), Jacobians, margins,
the type-2 index and velocity conditioning.

Units: millimetres and radians. Poses are ``(x_mm, y_mm, phi_rad)``; arrays of poses have
shape ``(..., 3)``. Leg axes come last but one: per-leg arrays have shape ``(N, 3)``.

One formula, one place: the scalar formulas at the top (``platform_point``,
``elbow_cosine``, ``proximal_direction``, ``reach_terms``, ``type2_determinant``) take an
``ops`` namespace and work element-wise on numpy arrays (``NUMPY``) or on CasADi symbols
(the planner passes its own ``ops``). The numpy functions below and the NLP constraints are
built from them, so the two cannot drift apart.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from .errors import AssemblyError, InputError
from .robot import Robot

#: The eight working modes, leg order, '+' where the elbow angle psi > 0.
MODES: tuple[str, ...] = tuple("".join(m) for m in itertools.product("+-", repeat=3))

#: Element-wise operations for the shared formulas, numpy flavour.
NUMPY = SimpleNamespace(sin=np.sin, cos=np.cos, sqrt=np.sqrt, atan2=np.arctan2,
                        fmin=np.minimum, fmax=np.maximum, fabs=np.abs)


@dataclass(frozen=True)
class Pose:
    """Platform pose in the base frame.

    Attributes
    ----------
    x_mm, y_mm : float
        Position of the platform centre CP, mm.
    phi_rad : float
        Platform rotation, radians, counter-clockwise.
    """

    x_mm: float
    y_mm: float
    phi_rad: float

    def __post_init__(self) -> None:
        for name in ("x_mm", "y_mm", "phi_rad"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise InputError(f"Pose.{name} must be a number, got {v!r}")
            if not math.isfinite(float(v)):
                raise InputError(f"Pose.{name} must be finite, got {v!r}")
            object.__setattr__(self, name, float(v))

    @classmethod
    def from_deg(cls, x_mm: float, y_mm: float, phi_deg: float) -> Pose:
        """Pose from mm, mm, degrees."""
        return cls(x_mm, y_mm, math.radians(phi_deg))

    @property
    def phi_deg(self) -> float:
        """Rotation in degrees."""
        return math.degrees(self.phi_rad)

    def as_array(self) -> np.ndarray:
        """``[x_mm, y_mm, phi_rad]``, shape (3,)."""
        return np.array([self.x_mm, self.y_mm, self.phi_rad])


def as_pose(value: Any, what: str) -> np.ndarray:
    """One pose (a Pose or (x_mm, y_mm, phi_rad)) as a float array, shape (3,).

    Raises
    ------
    InputError
        Not numbers, wrong shape or non-finite values (the message names ``what``).
    """
    if isinstance(value, Pose):
        return value.as_array()
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a Pose or (x_mm, y_mm, phi_rad), got {value!r}") from None
    if a.shape != (3,):
        raise InputError(f"{what} must be a Pose or (x_mm, y_mm, phi_rad), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{what} must be finite, got {value!r}")
    return a


def as_poses(poses: Any) -> np.ndarray:
    """Coerce a Pose, a sequence of Poses or an array of shape (..., 3) to a float array.

    Raises
    ------
    InputError
        Wrong shape or non-finite values.
    """
    if isinstance(poses, Pose):
        return poses.as_array()
    if isinstance(poses, list | tuple) and poses and all(isinstance(p, Pose) for p in poses):
        return np.array([p.as_array() for p in poses])
    try:
        a = np.asarray(poses, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"poses must be numbers of shape (..., 3): {exc}") from None
    if a.ndim == 0 or a.shape[-1] != 3:
        raise InputError(f"poses must have shape (..., 3) (x_mm, y_mm, phi_rad), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError("poses must be finite (no NaN or inf)")
    return a


def parse_mode(mode: str) -> np.ndarray:
    """Working mode string such as ``"+-+"`` to branch signs, shape (3,), values +-1.

    Raises
    ------
    InputError
        Not three characters from ``+`` and ``-``.
    """
    if not isinstance(mode, str) or len(mode) != 3 or any(c not in "+-" for c in mode):
        raise InputError(f"working mode must be three of '+'/'-' in leg order (e.g. '+-+'), got {mode!r}")
    return np.array([1.0 if c == "+" else -1.0 for c in mode])


# ---------------------------------------------------------------------------------------
# Shared scalar formulas (numpy arrays or CasADi symbols; ``ops`` supplies the functions)
# ---------------------------------------------------------------------------------------
def platform_point(x: Any, y: Any, cos_phi: Any, sin_phi: Any, bx: Any, by: Any) -> tuple[Any, Any]:
    """P = p + Rot(phi) b: platform point in the base frame (mm)."""
    return x + cos_phi * bx - sin_phi * by, y + sin_phi * bx + cos_phi * by


def elbow_cosine(d_sq: Any, l1: Any, l2: Any) -> Any:
    """cos(psi) of a 2R leg whose ends are d apart (``d_sq`` = d**2, mm**2)."""
    return (d_sq - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)


def proximal_direction(tx: Any, ty: Any, cos_psi: Any, sin_psi: Any, l1: Any, l2: Any,
                       d_sq: Any) -> tuple[Any, Any]:
    """Unit vector (cos theta, sin theta) of the proximal link (the seed's atan2 arguments).

    ``(tx, ty) = P - B``; ``sin_psi`` carries the branch sign. The arguments of the seed's
    atan2 have norm d**2, so dividing by ``d_sq`` gives the unit vector without atan2.
    """
    k1 = l1 + l2 * cos_psi
    k2 = l2 * sin_psi
    return (k1 * tx + k2 * ty) / d_sq, (k1 * ty - k2 * tx) / d_sq


def reach_terms(d: Any, l1: Any, l2: Any, ops: Any = NUMPY) -> tuple[Any, Any]:
    """How far a leg with base-to-platform distance d is inside its outer and its inner reach
    circle, mm: ``(l1 + l2 - d, d - |l1 - l2|)``; a negative term is out of reach."""
    return l1 + l2 - d, d - ops.fabs(l1 - l2)


def reach_radii(l1: Any, l2: Any, margin_mm: Any) -> tuple[Any, Any]:
    """The inner and outer radius, mm, between which a leg's base-to-platform distance
    keeps ``margin_mm`` of reach: ``(|l1 - l2| + m, l1 + l2 - m)`` (the inverse of
    :func:`reach_terms`)."""
    return abs(l1 - l2) + margin_mm, l1 + l2 - margin_mm


def reach_margin(d: Any, l1: Any, l2: Any, ops: Any = NUMPY) -> Any:
    """Reach margin of a leg, mm: the smaller of :func:`reach_terms`; negative: unreachable."""
    return ops.fmin(*reach_terms(d, l1, l2, ops))


def type2_determinant(u: Any, e: Any, rho: float) -> Any:
    """det of the rows ``[u_ix, u_iy, (e_i x u_i) / rho]`` for i = 1..3 (the type-2 index).

    ``u`` and ``e`` are sequences of three (x, y) pairs (element-wise arrays or symbols).
    """
    r = [(ux, uy, (ex * uy - ey * ux) / rho) for (ux, uy), (ex, ey) in zip(u, e, strict=True)]
    (a, b, c), (d, f, g), (h, i, j) = r
    return a * (f * j - g * i) - b * (d * j - g * h) + c * (d * i - f * h)


# ---------------------------------------------------------------------------------------
# Vectorised numpy kinematics
# ---------------------------------------------------------------------------------------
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


def leg_ik(tx: np.ndarray, ty: np.ndarray, l1: np.ndarray, l2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """2R inverse kinematics of legs, both branches (the seed's IK.m, vectorised).

    Parameters
    ----------
    tx, ty : ndarray, same shape S
        P_i - B_i, mm.
    l1, l2 : ndarray broadcastable to S
        Link lengths, mm.

    Returns
    -------
    theta_plus, theta_minus, psi_plus : ndarray, shape S, rad (NaN where unreachable;
        psi_minus = -psi_plus).
    d : ndarray, shape S, mm.
    margin : ndarray, shape S, mm.
    """
    d_sq = tx * tx + ty * ty
    d = np.sqrt(d_sq)
    margin = reach_margin(d, l1, l2)
    cpsi = elbow_cosine(d_sq, l1, l2)
    with np.errstate(invalid="ignore"):
        spsi = np.sqrt(1.0 - cpsi * cpsi)
    spsi = np.where(margin > 0.0, spsi, np.nan)
    k1 = l1 + l2 * cpsi
    k2 = l2 * spsi
    a, b = k1 * ty, k2 * tx
    c, e = k1 * tx, k2 * ty
    theta_p = np.arctan2(a - b, c + e)
    theta_m = np.arctan2(a + b, c - e)
    psi_p = np.arctan2(spsi, cpsi)
    return theta_p, theta_m, psi_p, d, margin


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
    p = platform_points(robot, q)
    t = p - robot.base_xy
    th_p, th_m, psi_p, d, margin = leg_ik(t[..., 0], t[..., 1], robot.l1, robot.l2)
    return IKResult(
        poses=q,
        theta_rad=np.stack([th_p, th_m], axis=-1),
        psi_rad=np.stack([psi_p, -psi_p], axis=-1),
        distance_mm=d,
        margin_mm=margin,
        reachable=margin > 0.0,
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


def _legs(robot: Robot, poses: Any, mode: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Platform points P, elbow points M (..., 3, 2) and the pose array for one mode."""
    q = as_poses(poses)
    p = platform_points(robot, q)
    return p, elbow_points(robot, joint_angles_from_points(robot, p, mode)), q


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def jacobians(robot: Robot, poses: Any, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of ``A x_dot + B theta_dot = 0``, x_dot = (x_dot mm/s, y_dot mm/s, phi_dot rad/s).

    Returns
    -------
    A : ndarray, shape (..., 3, 3)
        Rows ``[d_ix, d_iy, e_i x d_i]``, d_i = P_i - M_i, e_i = P_i - p (mm, mm, mm**2).
    B : ndarray, shape (..., 3, 3)
        Diagonal, ``B_ii = -(M_i - B_i) x d_i`` (mm**2).
    """
    p, m, q = _legs(robot, poses, mode)
    return _jacobians_from_points(robot, p, m, q)


def _jacobians_from_points(robot: Robot, p: np.ndarray, m: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = p - m
    e = p - q[..., None, :2]
    a = np.concatenate([d, _cross(e, d)[..., None]], axis=-1)
    bdiag = -_cross(m - robot.base_xy, d)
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
    num = d[..., 0] * rate[..., None, 0] + d[..., 1] * rate[..., None, 1] + _cross(e, d) * rate[..., None, 2]
    return theta, num / _cross(m - robot.base_xy, d)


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
    """Scale-free type-2 index of CONVENTIONS.md, shape (...); NaN where a leg cannot reach.

    Zero at a parallel singularity; its sign is constant in a singularity-free region.
    """
    p, m, q = _legs(robot, poses, mode)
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
    psi = np.arctan2(_cross(prox, dist), np.sum(prox * dist, axis=-1))
    return psi, np.linalg.norm(dist, axis=-1) - robot.l2


# ---------------------------------------------------------------------------------------
# Forward kinematics
# ---------------------------------------------------------------------------------------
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
        jac = 2 * np.concatenate([d, _cross(e, d)[:, None]], axis=-1)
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
