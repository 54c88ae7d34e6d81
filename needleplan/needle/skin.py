"""Where the needle may enter: a point or a stretch of skin on the body's boundary (mm).

With a body, the skin is its boundary: a given entry must lie on it within
:data:`ENTRY_TOLERANCE_MM` (it is then moved onto it), a given entry segment must run along
it within the same distance (entries chosen on it are moved onto the boundary), and with
neither the entry is chosen on the whole boundary. Without a body an entry segment is taken
as it is. A :class:`Skin` maps a parameter in [0, 1] to entry points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..collision import Polygon
from ..errors import InputError, InsertionError
from .geometry import MIN_DEPTH_MM, as_point

#: How far a given entry or entry segment may lie from the body's boundary, mm.
ENTRY_TOLERANCE_MM = 0.5
#: Points at which an entry segment is checked against the boundary.
SEGMENT_CHECK_POINTS = 1025


def snap_entry(body: Polygon, entry: Any, what: str = "entry") -> np.ndarray:
    """The boundary point nearest a given entry (InputError when farther than the tolerance)."""
    e = as_point(entry, what)
    c, _, d = body.nearest_boundary(e)
    if float(d) > ENTRY_TOLERANCE_MM:
        side = "inside" if bool(body.contains(e)) else "outside"
        raise InputError(f"{what} ({e[0]:g}, {e[1]:g}) mm is {float(d):.2f} mm {side} the body's boundary: it must lie "
                         f"on the skin within {ENTRY_TOLERANCE_MM:g} mm (the nearest skin point is "
                         f"({c[0]:.2f}, {c[1]:.2f}) mm)")
    return np.asarray(c, dtype=float)


def as_segment(segment: Any, what: str = "entry segment") -> np.ndarray:
    """Two distinct end points, shape (2, 2), mm."""
    try:
        seg = np.asarray(segment, dtype=float)
    except (TypeError, ValueError):
        seg = np.zeros(0)
    if seg.shape != (2, 2) or not np.all(np.isfinite(seg)):
        raise InputError(f"{what} must be two points ((x1, y1), (x2, y2)) in mm, got {segment!r}")
    for p in seg:
        as_point(p, what)
    length = float(np.hypot(*(seg[1] - seg[0])))
    if length < MIN_DEPTH_MM:
        raise InsertionError(
            f"the {what} from ({seg[0, 0]:g}, {seg[0, 1]:g}) to ({seg[1, 0]:g}, {seg[1, 1]:g}) mm has zero "
            f"length ({length:.3g} mm): give two distinct end points, or a single entry point")
    return seg


@dataclass(frozen=True, eq=False)
class Skin:
    """The entries an insertion may use, as a function of a parameter in [0, 1].

    Attributes
    ----------
    segment : ndarray, shape (2, 2), or None
        A stretch of skin; None: the whole body outline.
    body : Polygon or None
    """

    segment: np.ndarray | None
    body: Polygon | None

    def __post_init__(self) -> None:
        if self.segment is None and self.body is None:
            raise InputError("an entry needs a point, a segment or a body")
        if self.segment is not None and self.body is not None:
            s = np.linspace(0.0, 1.0, SEGMENT_CHECK_POINTS)
            pts = self.segment[0] + s[:, None] * (self.segment[1] - self.segment[0])
            d = self.body.boundary_distance(pts)
            k = int(np.argmax(d))
            if d[k] > ENTRY_TOLERANCE_MM:
                a, b = self.segment
                raise InputError(
                    f"the entry segment from ({a[0]:g}, {a[1]:g}) to ({b[0]:g}, {b[1]:g}) mm does not run along the "
                    f"body's boundary: its point ({pts[k, 0]:.2f}, {pts[k, 1]:.2f}) mm is {d[k]:.2f} mm from it "
                    f"(at most {ENTRY_TOLERANCE_MM:g} mm)")

    @property
    def closed(self) -> bool:
        """True for the whole outline (the parameter wraps around)."""
        return self.segment is None

    @property
    def length_mm(self) -> float:
        """Length of the stretch of skin, mm."""
        if self.segment is None:
            assert self.body is not None
            return self.body.perimeter_mm
        return float(np.hypot(*(self.segment[1] - self.segment[0])))

    def points(self, fraction: Any) -> np.ndarray:
        """Entry points at parameters ``fraction`` (...), shape (..., 2), mm (on the boundary
        when there is a body)."""
        lam = np.asarray(fraction, dtype=float)
        if self.segment is None:
            assert self.body is not None
            return self.body.point_at(lam * self.body.perimeter_mm)[0]
        pts = self.segment[0] + lam[..., None] * (self.segment[1] - self.segment[0])
        if self.body is None:
            return pts
        return self.body.nearest_boundary(pts)[0]

    def describe(self) -> str:
        """``"the segment from (-80, -30) to (80, -30) mm"`` or ``"the body's outline"``."""
        if self.segment is None:
            return "the body's outline"
        a, b = self.segment
        return f"the segment from ({a[0]:g}, {a[1]:g}) to ({b[0]:g}, {b[1]:g}) mm"
