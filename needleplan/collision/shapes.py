"""Obstacle shapes: keep-out circles and polygons (the body, keep-out polygons); mm.

Both are validated on construction and frozen (hashable, shareable between threads).
A :class:`Polygon` is stored counter-clockwise, must be simple (no edge touches another
but its neighbours) and is cut once into convex pieces for the distance computations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ..errors import InputError
from .geometry import (
    boundary_distance,
    convex_pieces,
    point_segment,
    points_in_polygon,
    self_intersection,
    signed_area,
)

#: Most points of a polygon (a body outline of a few dozen points is typical).
MAX_POLYGON_POINTS = 200
#: Largest |coordinate| accepted, mm.
COORDINATE_LIMIT_MM = 1e6
#: Shortest polygon edge accepted, mm.
MIN_EDGE_MM = 1e-3


def as_point(value: Any, what: str) -> np.ndarray:
    """A point (x_mm, y_mm) as a float array, shape (2,) (InputError naming ``what``)."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be (x_mm, y_mm), got {value!r}") from None
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise InputError(f"{what} must be two finite numbers (x_mm, y_mm), got {value!r}")
    if np.max(np.abs(a)) > COORDINATE_LIMIT_MM:
        raise InputError(f"{what} is out of range (|value| <= {COORDINATE_LIMIT_MM:g} mm), got {value!r}")
    return a


def _number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)


@dataclass(frozen=True)
class KeepOut:
    """A circular structure the robot and the needle must miss.

    Attributes
    ----------
    centre_mm : (x, y)
    radius_mm : float, > 0
    """

    centre_mm: tuple[float, float]
    radius_mm: float

    def __post_init__(self) -> None:
        c = as_point(self.centre_mm, "keep-out centre")
        r = self.radius_mm
        if not _number(r) or not math.isfinite(float(r)) or not 0.0 < float(r) <= COORDINATE_LIMIT_MM:
            raise InputError(f"keep-out radius must be a finite number in (0, {COORDINATE_LIMIT_MM:g}] mm, got {r!r}")
        object.__setattr__(self, "centre_mm", (float(c[0]), float(c[1])))
        object.__setattr__(self, "radius_mm", float(r))

    def gap_mm(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Distance from the circle to the segments a-b (shape (..., 2) each), mm; < 0 inside."""
        return point_segment(np.asarray(self.centre_mm), np.asarray(a, dtype=float), np.asarray(b, dtype=float))[0] \
            - self.radius_mm

    def describe(self, index: int) -> str:
        """``"keep-out circle 2 (centre (10, 40) mm, radius 8 mm)"`` (index 0-based in, 1-based out)."""
        return (f"keep-out circle {index + 1} (centre ({self.centre_mm[0]:g}, {self.centre_mm[1]:g}) mm, "
                f"radius {self.radius_mm:g} mm)")


@dataclass(frozen=True)
class Polygon:
    """A simple polygon in the base frame (the body, or a keep-out), mm.

    Attributes
    ----------
    points_mm : tuple of (x, y)
        Corners in order (either sense; stored counter-clockwise). A last point equal to
        the first is dropped. 3 to :data:`MAX_POLYGON_POINTS` corners, no edge shorter
        than :data:`MIN_EDGE_MM`, no edge touching another one but its neighbours.

    Raises
    ------
    InputError
        Malformed points, too few or too many, a repeated corner, a self-intersection,
        zero area.
    """

    points_mm: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        pts = self.points_mm
        if isinstance(pts, str | bytes) or not isinstance(pts, Sequence | np.ndarray):
            raise InputError(f"a polygon needs a sequence of (x_mm, y_mm) points, got {pts!r}")
        p = np.array([as_point(q, f"polygon point {k + 1}") for k, q in enumerate(pts)]).reshape(-1, 2)
        if p.shape[0] > 3 and np.array_equal(p[0], p[-1]):
            p = p[:-1]
        if not 3 <= p.shape[0] <= MAX_POLYGON_POINTS:
            raise InputError(f"a polygon needs 3 to {MAX_POLYGON_POINTS} points, got {p.shape[0]}")
        edge = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
        if np.min(edge) < MIN_EDGE_MM:
            k = int(np.argmin(edge))
            raise InputError(f"polygon points {k + 1} and {(k + 1) % p.shape[0] + 1} coincide "
                             f"({p[k, 0]:g}, {p[k, 1]:g}) mm")
        hit = self_intersection(p)
        if hit is not None:
            i, j = hit
            raise InputError(f"the polygon crosses itself: edge {i + 1} (from point {i + 1}) meets edge {j + 1} "
                             f"(from point {j + 1})")
        area = signed_area(p)
        if abs(area) < 1e-6:
            raise InputError("the polygon has zero area")
        if area < 0:
            p = p[::-1]
        object.__setattr__(self, "points_mm", tuple((float(x), float(y)) for x, y in p))

    @cached_property
    def xy(self) -> np.ndarray:
        """Corners, counter-clockwise, shape (n, 2), mm (read-only)."""
        a = np.array(self.points_mm, dtype=float)
        a.flags.writeable = False
        return a

    @cached_property
    def pieces(self) -> tuple[np.ndarray, ...]:
        """Convex pieces whose union is the polygon, counter-clockwise, (k, 2) each."""
        return tuple(convex_pieces(self.xy))

    @cached_property
    def _arc(self) -> np.ndarray:
        e = np.linalg.norm(np.roll(self.xy, -1, axis=0) - self.xy, axis=1)
        return np.concatenate([[0.0], np.cumsum(e)])

    @property
    def perimeter_mm(self) -> float:
        """Length of the boundary, mm."""
        return float(self._arc[-1])

    @property
    def area_mm2(self) -> float:
        """Area, mm^2."""
        return signed_area(self.xy)

    def contains(self, points: Any) -> np.ndarray:
        """Points strictly inside, shape (...) bool (points on the boundary may go either way)."""
        return points_in_polygon(np.asarray(points, dtype=float), self.xy)

    def boundary_distance(self, points: Any) -> np.ndarray:
        """Distance from the boundary, shape (...), mm."""
        return boundary_distance(np.asarray(points, dtype=float), self.xy)[0]

    def signed_distance(self, points: Any) -> np.ndarray:
        """Distance from the boundary, negative inside, shape (...), mm."""
        p = np.asarray(points, dtype=float)
        d = self.boundary_distance(p)
        return np.where(self.contains(p), -d, d)

    def nearest_boundary(self, points: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The closest boundary points, their arc length from the first corner and the
        distances (shapes (..., 2), (...), (...)), mm."""
        d, c, k = boundary_distance(np.asarray(points, dtype=float), self.xy)
        s = self._arc[k] + np.linalg.norm(c - self.xy[k], axis=-1)
        return c, s, d

    def point_at(self, arc_mm: Any) -> tuple[np.ndarray, np.ndarray]:
        """Boundary points at arc lengths ``arc_mm`` (taken modulo the perimeter) from the
        first corner, counter-clockwise, and the unit tangents there (shapes (..., 2))."""
        s = np.remainder(np.asarray(arc_mm, dtype=float), self.perimeter_mm)
        k = np.clip(np.searchsorted(self._arc, s, side="right") - 1, 0, self.xy.shape[0] - 1)
        a = self.xy[k]
        e = np.roll(self.xy, -1, axis=0)[k] - a
        length = np.linalg.norm(e, axis=-1)
        t = e / length[..., None]
        return a + (s - self._arc[k])[..., None] * t, t

    def describe(self, index: int) -> str:
        """``"keep-out polygon 2 (4 points, centre (10, 40) mm)"`` (index 0-based in, 1-based out)."""
        c = self.xy.mean(axis=0)
        return f"keep-out polygon {index + 1} ({len(self.points_mm)} points, centre ({c[0]:.4g}, {c[1]:.4g}) mm)"


def as_polygon(value: Any, what: str) -> Polygon:
    """A Polygon, or one built from a sequence of (x_mm, y_mm) points (InputError naming ``what``)."""
    if isinstance(value, Polygon):
        return value
    try:
        return Polygon(tuple(tuple(q) for q in value))
    except TypeError:
        raise InputError(f"{what} must be a Polygon or a sequence of (x_mm, y_mm) points, got {value!r}") from None
    except InputError as exc:
        raise InputError(f"{what}: {exc}") from None


Obstacle = KeepOut | Polygon


def as_keep_outs(avoid: Any) -> tuple[Obstacle, ...]:
    """Keep-outs from KeepOut, Polygon, ``(x_mm, y_mm, radius_mm)`` circles or sequences of
    (x_mm, y_mm) points (InputError otherwise)."""
    if isinstance(avoid, KeepOut | Polygon):
        avoid = [avoid]
    out: list[Obstacle] = []
    for i, a in enumerate(avoid):
        if isinstance(a, KeepOut | Polygon):
            out.append(a)
            continue
        try:
            items = list(a)
        except TypeError:
            raise InputError(f"avoid[{i}] must be a KeepOut, a Polygon, (x_mm, y_mm, radius_mm) or a list of "
                             f"(x_mm, y_mm) points, got {a!r}") from None
        if len(items) == 3 and all(_number(v) for v in items):
            out.append(KeepOut((items[0], items[1]), items[2]))
        else:
            out.append(as_polygon(items, f"avoid[{i}]"))
    return tuple(out)
