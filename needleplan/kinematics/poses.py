"""Poses and working modes: the inputs every kinematic function takes (mm, radians)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

from ..errors import InputError

#: The eight working modes, leg order, '+' where the elbow angle psi > 0.
MODES: tuple[str, ...] = tuple("".join(m) for m in itertools.product("+-", repeat=3))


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


@dataclass(frozen=True)
class JointState:
    """The robot's active joint angles as its encoders report them: continuous, turns
    included (463.72 deg is a joint that has turned once past 103.72 deg).

    Attributes
    ----------
    theta_rad : tuple of 3 floats
        Joint angles, rad.
    near : Pose or None
        Where the platform is believed to be: picks among several assemblies of these
        angles in one working mode and type-2 side (forward kinematics has up to six).
    """

    theta_rad: tuple[float, float, float]
    near: Pose | None = None

    def __post_init__(self) -> None:
        try:
            a = np.asarray(self.theta_rad, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"JointState.theta_rad must be 3 angles (rad), got {self.theta_rad!r}") from None
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise InputError(f"JointState.theta_rad must be 3 finite angles (rad), got {self.theta_rad!r}")
        if np.max(np.abs(a)) > MAX_JOINT_TURNS * 2 * math.pi:
            raise InputError(f"JointState.theta_rad: |angle| must be at most {MAX_JOINT_TURNS} turns, "
                             f"got {np.degrees(a).tolist()} deg")
        if self.near is not None and not isinstance(self.near, Pose):
            raise InputError(f"JointState.near must be a Pose or None, got {self.near!r}")
        object.__setattr__(self, "theta_rad", (float(a[0]), float(a[1]), float(a[2])))

    @classmethod
    def from_deg(cls, t1_deg: float, t2_deg: float, t3_deg: float, near: Pose | None = None) -> JointState:
        """Joint state from degrees."""
        return cls((math.radians(t1_deg), math.radians(t2_deg), math.radians(t3_deg)), near)

    def as_array(self) -> np.ndarray:
        """The joint angles, shape (3,), rad."""
        return np.array(self.theta_rad)


#: Largest joint angle accepted, in turns either way (an encoder count beyond it is a fault).
MAX_JOINT_TURNS = 100

#: A pose as the library takes it: a :class:`Pose` or (x_mm, y_mm, phi_rad).
PoseLike: TypeAlias = Pose | Sequence[float] | npt.NDArray[np.floating[Any]]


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
