"""What a time law must respect: the coordinates along the path, their derivatives, their limits.

A path is followed exactly; only the speed along it is chosen. For every coordinate with
limits (the three active joints, and extra coordinates such as a needle tip's travel) the
first three derivatives in the path parameter u give, by the chain rule
(:func:`~needleplan.timing.pieces.chain3`), its velocity, acceleration and jerk for any
motion u(t). A :class:`TimingProblem` bundles the path, the limits and these derivatives
on a dense grid; every generator and the certify step read it.

Units: radians and seconds (joints); an extra coordinate's own unit per s, s**2, s**3.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import kinematics as kin
from ..errors import PlanningFailedError
from ..path import Path
from ..robot import Robot

#: One-sided derivatives at a knot of the path are read this far from it, in u.
KNOT_OFFSET = 1e-7
#: Grid points per knot span of the path on which generators read the derivatives.
GRID_PER_SPAN = 48


def path_joint_derivatives(robot: Robot, path: Path, u: np.ndarray, mode: str) -> tuple[np.ndarray, ...]:
    """theta and its first three derivatives in u at parameters u, each (G, 3), exact
    (:func:`~needleplan.kinematics.joint_path_derivatives`). On a knot of the path, where
    the third derivative jumps, it is the one of the span to the right."""
    q, q1, q2, q3 = path.evaluate_all(np.asarray(u, dtype=float))
    return kin.joint_path_derivatives(robot, q, q1, q2, q3, mode)


@dataclass(frozen=True)
class Limits:
    """Symmetric bounds on the first three time derivatives of m coordinates.

    Attributes
    ----------
    velocity, acceleration, jerk : ndarray, shape (m,)
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @classmethod
    def of_joints(cls, robot: Robot) -> Limits:
        """The robot's active-joint limits (rad/s, rad/s**2, rad/s**3)."""
        lim = robot.limits
        return cls(np.asarray(lim.max_velocity_rad_s, dtype=float), np.asarray(lim.max_acceleration_rad_s2, dtype=float),
                   np.asarray(lim.max_jerk_rad_s3, dtype=float))

    def concat(self, other: Limits) -> Limits:
        """These coordinates followed by ``other``'s."""
        return Limits(np.concatenate([self.velocity, other.velocity]),
                      np.concatenate([self.acceleration, other.acceleration]),
                      np.concatenate([self.jerk, other.jerk]))

    def scaled(self, velocity: float = 1.0, acceleration: float = 1.0, jerk: float = 1.0) -> Limits:
        """Every bound multiplied by its factor."""
        return Limits(self.velocity * velocity, self.acceleration * acceleration, self.jerk * jerk)

    def stacked(self) -> np.ndarray:
        """Shape (3, m): velocity, acceleration, jerk rows."""
        return np.stack([self.velocity, self.acceleration, self.jerk])


@dataclass(frozen=True)
class ExtraCoordinate:
    """A coordinate along the path with limits of its own (e.g. the needle tip's travel).

    Attributes
    ----------
    name : str
    derivatives : callable
        ``u (G,) -> (d1, d2, d3)``: first three derivatives in u, each shape (G,).
    limits : Limits
        Bounds with m = 1 (units of the coordinate per s, s**2, s**3).
    """

    name: str
    derivatives: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
    limits: Limits


@dataclass(frozen=True, eq=False)
class TimingProblem:
    """A path to time: the robot, the path in its working mode, the coordinates with limits.

    Build it with :meth:`create`.

    Attributes
    ----------
    robot : Robot
    path : Path
    mode : str
    extra : tuple of ExtraCoordinate
        Coordinates after the three joints (their limits follow the joints' in ``limits``).
    limits : Limits
        Bounds of all m = 3 + len(extra) coordinates.
    check_rate_hz : float
        Rate of the certify step's samples (the samples returned with the result).
    """

    robot: Robot
    path: Path
    mode: str
    extra: tuple[ExtraCoordinate, ...]
    limits: Limits
    check_rate_hz: float

    @classmethod
    def create(cls, robot: Robot, path: Path, mode: str, *, extra: Sequence[ExtraCoordinate] = (),
               limits: Limits | None = None, check_rate_hz: float = 1000.0) -> TimingProblem:
        """The problem of timing ``path`` in ``mode``.

        ``limits`` defaults to the robot's joint limits followed by each extra coordinate's.

        Raises
        ------
        ValueError
            Limits not finite and positive or of the wrong shape, a bad rate, or an extra
            coordinate that is not an :class:`ExtraCoordinate`.
        """
        ex = tuple(extra)
        for e in ex:
            if not isinstance(e, ExtraCoordinate):
                raise ValueError(f"extra coordinates must be ExtraCoordinate, got {type(e).__name__}")
        if limits is None:
            limits = Limits.of_joints(robot)
            for e in ex:
                limits = limits.concat(e.limits)
        b = limits.stacked()
        if b.shape != (3, 3 + len(ex)) or not np.all(np.isfinite(b)) or not np.all(b > 0):
            raise ValueError(f"limits must be finite, > 0 and of shape (3, {3 + len(ex)}), got {b.shape}")
        rate = float(check_rate_hz)
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"check_rate_hz must be finite and > 0, got {check_rate_hz!r}")
        return cls(robot, path, mode, ex, limits, rate)

    @property
    def bound(self) -> np.ndarray:
        """The limits as rows (velocity, acceleration, jerk), shape (3, m)."""
        return self.limits.stacked()

    def derivatives(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First three derivatives in u of every coordinate at parameters ``u`` (G,),
        each shape (G, m)."""
        _, d1, d2, d3 = path_joint_derivatives(self.robot, self.path, u, self.mode)
        for ex in self.extra:
            x1, x2, x3 = ex.derivatives(u)
            d1, d2, d3 = (np.column_stack([d, x]) for d, x in ((d1, x1), (d2, x2), (d3, x3)))
        return d1, d2, d3

    @cached_property
    def grid(self) -> PathGrid:
        """The derivatives on a dense uniform grid of u (``GRID_PER_SPAN`` per span); on a
        knot of the path, where the third derivative jumps, the mean of its two sides.

        Raises
        ------
        PlanningFailedError
            The path passes a singular configuration (infinite joint rates).
        """
        g = max(GRID_PER_SPAN * self.path.spans, 16)
        grid = self._grid(np.linspace(0.0, float(self.path.spans), g + 1))
        # on a knot the third derivative jumps: the grid keeps the mean of its two sides
        knots = np.arange(1.0, float(self.path.spans))
        if knots.size:
            at = np.searchsorted(grid.u, knots)
            left = self.derivatives(np.nextafter(knots, -np.inf))[2]
            grid.d3[at] = 0.5 * (grid.d3[at] + left)
        return grid

    @cached_property
    def sided_grid(self) -> PathGrid:
        """:attr:`grid` with a point one rounding step before every interior knot of the path
        (the left span's end), so that interpolating between its points never mixes the two
        sides of a knot, where the third derivative jumps."""
        g = max(GRID_PER_SPAN * self.path.spans, 16)
        u = np.linspace(0.0, float(self.path.spans), g + 1)
        left = np.nextafter(np.arange(1.0, float(self.path.spans)), -np.inf)
        return self._grid(np.sort(np.concatenate([u, left])))

    def _grid(self, u: np.ndarray) -> PathGrid:
        d1, d2, d3 = self.derivatives(u)
        if not (np.all(np.isfinite(d1)) and np.all(np.isfinite(d2)) and np.all(np.isfinite(d3))):
            raise PlanningFailedError("the path passes a singular configuration (infinite joint rates)")
        return PathGrid(u, d1, d2, d3)


@dataclass(frozen=True, eq=False)
class PathGrid:
    """Coordinate derivatives in u on a grid.

    Attributes
    ----------
    u : ndarray, shape (G,)
        Increasing, from 0 to the path's end.
    d1, d2, d3 : ndarray, shape (G, m)
        First three derivatives of every coordinate in u.
    """

    u: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    d3: np.ndarray

