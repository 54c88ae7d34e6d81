"""The verifier's checks of the patient's rules, one function each (numpy only).

They take the samples' own joint angles (elbows ``B_i + l1 (cos theta_i, sin theta_i)``) and
poses, and the scene's raw coordinates, and use their own plane geometry (winding numbers,
orientation tests, projections), not the planner's collision model
(:mod:`needleplan.collision`) nor the NLP. Each returns its
:class:`~needleplan.errors.Violation` records, one per (rule, part, obstacle): the worst
amount, the first and the worst time. Units: mm, radians, seconds.

Rules (docs/conventions.md, "The patient"):

* no link (a capsule of ``link_radius_mm``), no platform and no needle holder (a disc of
  ``holder_clearance_mm``) enters the body or a keep-out;
* the needle shaft keeps ``clearance_mm`` from every keep-out;
* during the approach the shaft, its tip included, stays outside the body;
* while inserting, dwelling and retracting the shaft crosses the skin only at the entry.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..collision.scene import Scene
from ..collision.shapes import KeepOut
from ..errors import Violation
from ..robot import Robot
from ..samples import Samples

#: Slack of every rule here, mm (the ends of an approach may touch a rule within it, and
#: the shaft passes through the entry within the same distance).
SCENE_TOL_MM = 0.01
ON_LINE_PHASES = ("insert", "dwell", "retract")


@dataclass(frozen=True)
class SceneData:
    """The scene as plain arrays (mm).

    Attributes
    ----------
    body : ndarray, shape (n, 2), or None
    circles : list of (centre (2,), radius)
    polygons : list of ndarray, shape (k, 2)
    clearance_mm : float
    """

    body: np.ndarray | None
    circles: list[tuple[np.ndarray, float]]
    polygons: list[np.ndarray]
    clearance_mm: float

    @classmethod
    def of(cls, scene: Scene) -> SceneData:
        """The raw coordinates of a :class:`needleplan.collision.Scene`."""
        circles = [(np.array(k.centre_mm, dtype=float), float(k.radius_mm)) for k in scene.keep_outs
                   if isinstance(k, KeepOut)]
        polygons = [np.array(k.points_mm, dtype=float) for k in scene.keep_outs if not isinstance(k, KeepOut)]
        body = None if scene.body is None else np.array(scene.body.points_mm, dtype=float)
        return cls(body, circles, polygons, float(scene.clearance_mm))

    def names(self) -> list[str]:
        """Obstacle names in the order of :meth:`obstacles`."""
        out = ["the body"] if self.body is not None else []
        out += [f"keep-out circle {k + 1}" for k in range(len(self.circles))]
        out += [f"keep-out polygon {k + 1}" for k in range(len(self.polygons))]
        return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|p - closest point of segment a-b| (broadcast)."""
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    px, py = p[..., 0] - a[..., 0], p[..., 1] - a[..., 1]
    t = np.minimum(np.maximum((px * dx + py * dy) / np.maximum(dx * dx + dy * dy, 1e-300), 0.0), 1.0)
    return np.hypot(px - t * dx, py - t * dy)


def _crosses(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Segments a-b and c-d cross at a point inside both (orientation test)."""
    return (np.sign(_cross(b - a, c - a)) * np.sign(_cross(b - a, d - a)) < 0) & \
        (np.sign(_cross(d - c, a - c)) * np.sign(_cross(d - c, b - c)) < 0)


def _winding(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Winding number of a closed polygon around points p (...) (non-zero: inside)."""
    w = np.zeros(p.shape[:-1], dtype=int)
    n = poly.shape[0]
    for k in range(n):
        a, b = poly[k], poly[(k + 1) % n]
        side = _cross(b - a, p - a)
        up = (a[1] <= p[..., 1]) & (b[1] > p[..., 1]) & (side > 0)
        down = (a[1] > p[..., 1]) & (b[1] <= p[..., 1]) & (side < 0)
        w += up.astype(int) - down.astype(int)
    return w


def _penetration(a: np.ndarray, b: np.ndarray, poly: np.ndarray, samples: int = 65) -> np.ndarray:
    """How deep segments a-b (M, 2) reach into a polygon: the largest distance from the
    boundary of their points inside it, at ``samples`` points along each (>= 1e-9)."""
    s = np.linspace(0.0, 1.0, samples)
    pts = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]              # (M, S, 2)
    inside = _winding(pts, poly) != 0
    e0, e1 = poly, np.roll(poly, -1, axis=0)
    d = np.min(_to_segment(pts[..., None, :], e0, e1), axis=-1)
    return np.maximum(np.max(np.where(inside, d, 0.0), axis=1), 1e-9)


def _segment_gap(a: np.ndarray, b: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Signed distance of segments a-b (M, 2) from a polygon region: the distance when
    apart, minus the penetration depth when they overlap."""
    e0, e1 = poly, np.roll(poly, -1, axis=0)
    aa, bb = a[:, None, :], b[:, None, :]
    d = np.minimum(np.minimum(_to_segment(aa, e0, e1), _to_segment(bb, e0, e1)),
                   np.minimum(_to_segment(e0[None], aa, bb), _to_segment(e1[None], aa, bb)))
    gap = np.min(d, axis=1)
    hit = _crosses(aa, bb, e0[None], e1[None]).any(axis=1) | (_winding(a, poly) != 0) | (_winding(b, poly) != 0)
    k = np.flatnonzero(hit)
    if k.size:
        gap[k] = -_penetration(a[k], b[k], poly)
    return gap


def _near(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, reach: float) -> np.ndarray:
    """Segments whose bounding boxes come within ``reach`` of the box [lo, hi]."""
    x0, x1 = np.minimum(a[:, 0], b[:, 0]), np.maximum(a[:, 0], b[:, 0])
    y0, y1 = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
    return (x0 <= hi[0] + reach) & (x1 >= lo[0] - reach) & (y0 <= hi[1] + reach) & (y1 >= lo[1] - reach)


def _gaps(a: np.ndarray, b: np.ndarray, scene: SceneData, reach: float) -> np.ndarray:
    """Distance of segments (K, 2) from every obstacle (K, O), mm; ``inf`` where farther
    than ``reach`` (screened by bounding boxes)."""
    cols = []
    for poly in ([scene.body] if scene.body is not None else []):
        cols.append(_region_gap(a, b, poly, reach))
    for c, r in scene.circles:
        cols.append(_to_segment(c[None], a, b) - r)
    for poly in scene.polygons:
        cols.append(_region_gap(a, b, poly, reach))
    return np.stack(cols, axis=-1) if cols else np.zeros(a.shape[:1] + (0,))


def _region_gap(a: np.ndarray, b: np.ndarray, poly: np.ndarray, reach: float) -> np.ndarray:
    out = np.full(a.shape[0], np.inf)
    k = np.flatnonzero(_near(a, b, poly.min(axis=0), poly.max(axis=0), reach))
    if k.size:
        out[k] = _segment_gap(a[k], b[k], poly)
    return out


def _report(rule: str, amount: np.ndarray, t: np.ndarray, names: Sequence[str], say: str) -> list[Violation]:
    """One violation per obstacle column where ``amount`` (K, O) > 0."""
    out = []
    for o in range(amount.shape[1]):
        col = amount[:, o]
        bad = col > 0
        if not bad.any():
            continue
        first, worst = int(np.argmax(bad)), int(np.argmax(col))
        out.append(Violation(rule, f"{say.format(obs=names[o], amount=float(col[worst]))}, first at t = "
                             f"{t[first]:.6g} s, worst at t = {t[worst]:.6g} s.", None, float(col[worst]), "mm"))
    return out


@dataclass(frozen=True)
class Bodies:
    """The robot's points at every sample (mm): bases (3, 2), elbows and platform points
    (K, 3, 2), holder and tip (K, 2)."""

    base: np.ndarray
    elbow: np.ndarray
    platform: np.ndarray
    holder: np.ndarray
    tip: np.ndarray

    @classmethod
    def of(cls, robot: Robot, poses: np.ndarray, theta: np.ndarray) -> Bodies:
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])

        def fixed(b: np.ndarray) -> np.ndarray:           # platform-frame points (..., 2) at every sample
            return np.stack([poses[:, None, 0] + c[:, None] * b[..., 0] - s[:, None] * b[..., 1],
                             poses[:, None, 1] + s[:, None] * b[..., 0] + c[:, None] * b[..., 1]], axis=-1)

        elbow = robot.base_xy + robot.l1[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        nd = np.array([robot.needle.holder_mm, robot.needle.tip_mm], dtype=float)
        ht = fixed(nd)
        return cls(robot.base_xy, elbow, fixed(robot.platform_xy), ht[:, 0], ht[:, 1])


def check_links(robot: Robot, bd: Bodies, t: np.ndarray, scene: SceneData) -> list[Violation]:
    """No proximal or distal link (a capsule) touches the body or a keep-out."""
    r = robot.collision.link_radius_mm
    out: list[Violation] = []
    for i in range(3):
        for name, a, b in ((f"leg {i + 1} proximal link", np.broadcast_to(bd.base[i], bd.elbow[:, i].shape),
                            bd.elbow[:, i]), (f"leg {i + 1} distal link", bd.elbow[:, i], bd.platform[:, i])):
            gap = _gaps(a, b, scene, r + SCENE_TOL_MM)
            out += _report("collision", r - SCENE_TOL_MM - gap, t, scene.names(),
                           f"collision: the {name} (radius {r:g} mm) enters {{obs}} by {{amount:.3g}} mm")
    return out


def check_platform(robot: Robot, bd: Bodies, t: np.ndarray, scene: SceneData) -> list[Violation]:
    """The platform triangle touches neither the body nor a keep-out (its edges, and an
    obstacle lying inside it)."""
    p = bd.platform
    gap = np.min(np.stack([_gaps(p[:, k], p[:, (k + 1) % 3], scene, SCENE_TOL_MM) for k in range(3)]), axis=0)
    points = [(poly[0], 0.0) for poly in ([scene.body] if scene.body is not None else [])]
    points += [(c, r) for c, r in scene.circles] + [(poly[0], 0.0) for poly in scene.polygons]
    for o, (q, r) in enumerate(points):
        inside = _in_triangles(q[None], p)
        if inside.any():
            depth = np.min(np.stack([_to_segment(q[None], p[:, k], p[:, (k + 1) % 3]) for k in range(3)]), axis=0)
            gap[:, o] = np.where(inside, np.minimum(gap[:, o], -(depth + r)), gap[:, o])
    return _report("collision", -SCENE_TOL_MM - gap, t, scene.names(),
                   "collision: the platform enters {obs} by {amount:.3g} mm")


def _in_triangles(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point q (1, 2) inside the triangles p (K, 3, 2) (same side of all three edges)."""
    s = np.stack([_cross(p[:, (k + 1) % 3] - p[:, k], q - p[:, k]) for k in range(3)], axis=-1)
    return np.all(s > 0, axis=-1) | np.all(s < 0, axis=-1)


def check_holder(robot: Robot, bd: Bodies, t: np.ndarray, scene: SceneData) -> list[Violation]:
    """The needle holder keeps ``holder_clearance_mm`` from the body and every keep-out."""
    hc = robot.needle.holder_clearance_mm
    gap = _gaps(bd.holder, bd.holder, scene, hc + SCENE_TOL_MM)
    return _report("collision", hc - SCENE_TOL_MM - gap, t, scene.names(),
                   f"collision: the needle holder comes closer to {{obs}} than its {hc:g} mm clearance, by "
                   "{amount:.3g} mm")


def check_shaft_keep_outs(robot: Robot, bd: Bodies, t: np.ndarray, scene: SceneData) -> list[Violation]:
    """The needle shaft keeps ``clearance_mm`` from every keep-out."""
    only = SceneData(None, scene.circles, scene.polygons, scene.clearance_mm)
    gap = _gaps(bd.holder, bd.tip, only, scene.clearance_mm + SCENE_TOL_MM)
    return _report("keep_out", scene.clearance_mm - SCENE_TOL_MM - gap, t, only.names(),
                   f"keep-out: the needle shaft comes closer to {{obs}} than the {scene.clearance_mm:g} mm clearance, "
                   "by {amount:.3g} mm")


def check_shaft_outside(robot: Robot, bd: Bodies, t: np.ndarray, scene: SceneData,
                        phase: np.ndarray) -> list[Violation]:
    """During the approach the shaft and its tip stay outside the body."""
    if scene.body is None:
        return []
    k = np.flatnonzero(phase == "approach")
    if k.size == 0:
        return []
    gap = _segment_gap(bd.holder[k], bd.tip[k], scene.body)
    depth = -gap
    return _report("skin", (depth - SCENE_TOL_MM)[:, None], t[k], ["the body"],
                   "skin: during the approach the needle shaft enters {obs} by {amount:.3g} mm")


def check_shaft_through_entry(robot: Robot, bd: Bodies, t: np.ndarray, scene: SceneData, phase: np.ndarray,
                              entry_mm: np.ndarray) -> list[Violation]:
    """While on the insertion line the shaft crosses the skin only at the entry point: every
    point where the segment holder-tip meets the body's boundary lies within
    :data:`SCENE_TOL_MM` of the entry."""
    if scene.body is None:
        return []
    k = np.flatnonzero(np.isin(phase, ON_LINE_PHASES))
    if k.size == 0:
        return []
    a, b = bd.holder[k], bd.tip[k]
    body = scene.body
    e0, e1 = body, np.roll(body, -1, axis=0)
    # only edges whose bounding boxes meet the shaft's can meet it
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    elo, ehi = np.minimum(e0, e1), np.maximum(e0, e1)
    near = np.all(elo[None] <= hi[:, None] + 1e-9, axis=-1) & np.all(ehi[None] >= lo[:, None] - 1e-9, axis=-1)
    row, col = np.nonzero(near)
    worst = np.zeros(k.size)
    if row.size:
        pa, pb, q0, q1 = a[row], b[row], e0[col], e1[col]
        hit = _crosses(pa, pb, q0, q1) | (_to_segment(q0, pa, pb) < 1e-12)
        den = _cross(pb - pa, q1 - q0)
        ok = np.abs(den) > 1e-300
        s = np.where(ok, _cross(q0 - pa, q1 - q0) / np.where(ok, den, 1.0), 0.0)
        where = pa + s[:, None] * (pb - pa)
        off = np.where(hit, np.hypot(where[:, 0] - entry_mm[0], where[:, 1] - entry_mm[1]), 0.0)
        np.maximum.at(worst, row, off)
    return _report("skin", (worst - SCENE_TOL_MM)[:, None], t[k], ["the body"],
                   "skin: the needle shaft crosses the boundary of {obs} away from the entry point (by up to "
                   "{amount:.3g} mm beyond the tolerance)")


def check_scene(robot: Robot, samples: Samples, scene: Scene, entry_mm: np.ndarray | None = None) -> list[Violation]:
    """Every rule of the scene on a sampled trajectory (its ``phase`` column, else all
    ``approach``); ``entry_mm`` is needed for samples on the insertion line.

    Returns
    -------
    list of Violation
        Empty when every rule holds at every sample.
    """
    data = SceneData.of(scene)
    if data.body is None and not data.circles and not data.polygons:
        return []
    t = np.asarray(samples.t_s, dtype=float)
    bd = Bodies.of(robot, np.asarray(samples.poses, dtype=float), np.asarray(samples.theta_rad, dtype=float))
    phase = np.asarray(samples.extra.get("phase", np.full(t.shape, "approach")))
    out = [*check_links(robot, bd, t, data), *check_platform(robot, bd, t, data), *check_holder(robot, bd, t, data),
           *check_shaft_keep_outs(robot, bd, t, data), *check_shaft_outside(robot, bd, t, data, phase)]
    if entry_mm is not None:
        out += check_shaft_through_entry(robot, bd, t, data, phase, np.asarray(entry_mm, dtype=float))
    elif data.body is not None and np.isin(phase, ON_LINE_PHASES).any():
        out.append(Violation("skin", "skin: samples on the insertion line need the entry point to be checked"))
    return out
