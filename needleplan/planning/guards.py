"""Guards: extra keep-in constraints a planned motion respects besides the robot's margins.

A :class:`HalfPlaneGuard` keeps a point fixed to the platform (given in the platform
frame) on one side of a line over the whole motion: the needle tasks use it to keep the
needle tip outside the skin during an approach. The path NLP keeps it at its collocation
points; the dense path check (:mod:`~needleplan.planning.path_check`) certifies every
point between. Units: millimetres and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..errors import InputError


@dataclass(frozen=True)
class HalfPlaneGuard:
    """Keep ``point_mm`` (platform frame) where ``normal . P >= offset_mm`` (base frame).

    Attributes
    ----------
    normal : (nx, ny)
        Unit normal pointing to the allowed side (normalised on construction).
    offset_mm : float
    point_mm : (x, y)
        The guarded point in the platform frame, mm.
    name : str
        How messages call the boundary, e.g. "the skin line".
    """

    normal: tuple[float, float]
    offset_mm: float
    point_mm: tuple[float, float] = (0.0, 0.0)
    name: str = "the guard line"

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float)
        p = np.asarray(self.point_mm, dtype=float)
        if n.shape != (2,) or p.shape != (2,) or not np.all(np.isfinite(n)) or not np.all(np.isfinite(p)) \
                or not math.isfinite(self.offset_mm) or float(np.hypot(*n)) < 1e-12:
            raise InputError(f"a half-plane guard needs a finite non-zero normal, offset and point, got "
                             f"{self.normal}, {self.offset_mm}, {self.point_mm}")
        k = float(np.hypot(*n))
        object.__setattr__(self, "normal", (float(n[0] / k), float(n[1] / k)))
        object.__setattr__(self, "offset_mm", float(self.offset_mm) / k)
        object.__setattr__(self, "point_mm", (float(p[0]), float(p[1])))

    def point(self, poses: Any) -> np.ndarray:
        """The guarded point in the base frame, shape (..., 2), mm."""
        q = np.asarray(poses, dtype=float)
        x, y = kin.platform_point(q[..., 0], q[..., 1], np.cos(q[..., 2]), np.sin(q[..., 2]), *self.point_mm)
        return np.stack([x, y], axis=-1)

    def side_mm(self, poses: Any) -> np.ndarray:
        """Signed distance of the point from the boundary (positive: allowed), shape (...), mm."""
        p = self.point(poses)
        return self.normal[0] * p[..., 0] + self.normal[1] * p[..., 1] - self.offset_mm

    def relaxed(self, by_mm: float) -> HalfPlaneGuard:
        """The same guard with its boundary moved ``by_mm`` into the forbidden side."""
        return HalfPlaneGuard(self.normal, self.offset_mm - float(by_mm), self.point_mm, self.name)
