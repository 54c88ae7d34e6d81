"""The patient's scene and the clearance rules of the robot's parts (mm).

A :class:`Scene` holds the body (a polygon only the needle shaft may enter, through the
entry point) and the keep-outs (circles and polygons nothing may enter; the shaft keeps
``clearance_mm`` from them). :meth:`Scene.required_mm` says what each part must keep from
each obstacle in each phase:

===================  ====================  =======================================
part                 the body              a keep-out
===================  ====================  =======================================
links, platform      stay out              stay out
needle holder        stay out (its disc)   stay out (its disc)
needle shaft         approach: stay out;   ``clearance_mm``
                     on the line: the
                     insertion rules
                     (:mod:`needleplan.needle.line_rules`)
===================  ====================  =======================================

:func:`margins` evaluates them at many poses at once: for every part and obstacle the
*margin*, ``signed distance - radii - required`` (negative: broken by that much), the
smallest over the obstacle's convex pieces. Far pairs are screened by bounding circles
(their margin is then a lower bound, at least ``cap_mm``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ..errors import InputError
from ..robot import Robot
from .geometry import convex_distance, convex_sd
from .parts import HOLDER, N_PARTS, PART_NAMES, PLATFORM, SHAFT, part_cores, part_radii
from .shapes import KeepOut, Obstacle, Polygon, as_keep_outs, as_polygon

#: Clearance the needle shaft keeps from every keep-out by default, mm.
DEFAULT_CLEARANCE_MM = 2.0
#: Phases of the rules: the approach, and everything on the insertion line.
PHASES = ("approach", "line")


@dataclass(frozen=True)
class Pieces:
    """Every obstacle as convex pieces padded to one vertex count (arrays, mm).

    Attributes
    ----------
    vertices : ndarray, shape (P, V, 2)
    radius : ndarray, shape (P,)
        A circle is one vertex (its centre) with its radius; polygon pieces have 0.
    owner : ndarray of int, shape (P,)
        Index of the obstacle in :attr:`Scene.obstacles`.
    centre, reach : ndarray, shapes (P, 2) and (P,)
        A bounding circle of each piece (radius included).
    normals, offsets : ndarray, shapes (P, V, 2) and (P, V)
        The outward unit normal and offset of every proper edge (``n . x <= offset``
        inside); padding edges have zero normals and ``offsets = inf``.
    """

    vertices: np.ndarray
    radius: np.ndarray
    owner: np.ndarray
    centre: np.ndarray
    reach: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray

    def lower_distance(self, points: np.ndarray) -> np.ndarray:
        """A lower bound of the distance of points (..., 2) from every piece's core, (..., P):
        the largest signed distance from the lines of its edges (the distance from the centre
        for a circle); negative inside."""
        p = np.asarray(points, dtype=float)
        flat = p.reshape(-1, 2)
        n_p, n_v = self.offsets.shape
        side = flat[:, :1] * self.normals[..., 0].ravel() + flat[:, 1:] * self.normals[..., 1].ravel() \
            - self.offsets.ravel()
        best = np.max(side.reshape(-1, n_p, n_v), axis=-1).reshape(p.shape[:-1] + (n_p,))
        circle = np.linalg.norm(p[..., None, :] - self.centre, axis=-1) - (self.reach - self.radius)
        return np.where(np.isfinite(best), best, circle)


@dataclass(frozen=True)
class Scene:
    """The body, the keep-outs and the shaft's clearance.

    Attributes
    ----------
    body : Polygon or None
        The patient, robot frame; its boundary is the skin.
    keep_outs : tuple of KeepOut or Polygon
        Structures nothing may enter (inside or outside the body).
    clearance_mm : float
        How far the needle shaft stays from every keep-out, mm (>= 0).
    """

    body: Polygon | None = None
    keep_outs: tuple[Obstacle, ...] = ()
    clearance_mm: float = DEFAULT_CLEARANCE_MM

    def __post_init__(self) -> None:
        if self.body is not None:
            object.__setattr__(self, "body", as_polygon(self.body, "body"))
        object.__setattr__(self, "keep_outs", as_keep_outs(self.keep_outs))
        c = self.clearance_mm
        if isinstance(c, bool) or not isinstance(c, int | float | np.integer | np.floating) or \
                not math.isfinite(float(c)) or not 0.0 <= float(c) <= 1e3:
            raise InputError(f"clearance_mm must be a finite number in [0, 1000] mm, got {c!r}")
        object.__setattr__(self, "clearance_mm", float(c))

    @property
    def empty(self) -> bool:
        """No body and no keep-out."""
        return self.body is None and not self.keep_outs

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The body (when there is one) first, then the keep-outs."""
        return ((self.body,) if self.body is not None else ()) + self.keep_outs

    def obstacle_name(self, index: int) -> str:
        """How messages call obstacle ``index``: ``"the body"``, ``"keep-out circle 1 (...)"``."""
        if self.body is not None:
            if index == 0:
                return "the body"
            index -= 1
        return self.keep_outs[index].describe(index)

    def is_body(self, index: int) -> bool:
        """True when obstacle ``index`` is the body."""
        return self.body is not None and index == 0

    @cached_property
    def pieces(self) -> Pieces:
        """The obstacles' convex pieces (see :class:`Pieces`)."""
        verts: list[np.ndarray] = []
        radius, owner = [], []
        for k, ob in enumerate(self.obstacles):
            if isinstance(ob, KeepOut):
                verts.append(np.array([ob.centre_mm]))
                radius.append(ob.radius_mm)
                owner.append(k)
            else:
                for piece in ob.pieces:
                    verts.append(piece)
                    radius.append(0.0)
                    owner.append(k)
        n = max((v.shape[0] for v in verts), default=1)
        pad = np.zeros((len(verts), n, 2))
        for i, v in enumerate(verts):
            pad[i, :v.shape[0]] = v
            pad[i, v.shape[0]:] = v[-1]
        rad = np.array(radius, dtype=float)
        centre = np.array([v.mean(axis=0) for v in verts]).reshape(-1, 2)
        reach = np.array([float(np.max(np.linalg.norm(v - c, axis=1))) for v, c in zip(verts, centre, strict=True)])
        edge = np.roll(pad, -1, axis=1) - pad
        length = np.linalg.norm(edge, axis=-1)
        proper = length > 1e-9
        normals = np.where(proper[..., None], np.stack([edge[..., 1], -edge[..., 0]], -1)
                           / np.maximum(length, 1e-300)[..., None], 0.0)
        offsets = np.where(proper, np.sum(normals * pad, axis=-1), np.inf)
        return Pieces(pad, rad, np.array(owner, dtype=int), centre, reach.reshape(-1) + rad, normals, offsets)

    def required_mm(self, robot: Robot, phase: str) -> np.ndarray:
        """What each part keeps from each obstacle beyond its own radius, shape (9, O), mm;
        NaN where no rule applies (the shaft and the body on the insertion line)."""
        if phase not in PHASES:
            raise InputError(f"phase must be one of {PHASES}, got {phase!r}")
        req = np.zeros((N_PARTS, len(self.obstacles)))
        first_keep_out = 1 if self.body is not None else 0
        req[SHAFT, first_keep_out:] = self.clearance_mm
        if self.body is not None and phase == "line":
            req[SHAFT, 0] = np.nan
        return req


def as_scene(body: Any = None, avoid: Any = (), clearance_mm: float = DEFAULT_CLEARANCE_MM) -> Scene:
    """A Scene from a body (Polygon or points, or None), keep-outs and a clearance."""
    return Scene(None if body is None else as_polygon(body, "body"), as_keep_outs(avoid), clearance_mm)


# ---------------------------------------------------------------------------------------
# Margins of the rules at many poses
# ---------------------------------------------------------------------------------------
def piece_margins(robot: Robot, scene: Scene, cores: np.ndarray, phase: str, cap_mm: float = math.inf,
                  relax_mm: np.ndarray | None = None,
                  normals: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Margins of every rule against every convex piece, for part cores (K, 9, 3, 2).

    Pairs whose bounding circles are at least ``cap_mm`` beyond their rule get that lower
    bound; the others are computed exactly (:func:`~needleplan.collision.geometry.convex_distance`).

    Returns
    -------
    margin : ndarray, shape (K, 9, P), mm
        ``inf`` where no rule applies; NaN at poses where a leg is out of reach.
    normal : ndarray, shape (K, 9, P, 2)
        For exact pairs, the direction in which the part leaves the piece (else zeros; all
        zeros with ``normals=False``, which is faster).
    bound : ndarray, shape (9, P)
        What each pair's core distance must reach: the radii plus the rule (relaxed), mm.
    """
    pcs = scene.pieces
    k_n = cores.shape[0]
    n_p = pcs.vertices.shape[0]
    normal = np.zeros((k_n, N_PARTS, n_p, 2))
    if n_p == 0:
        return np.zeros((k_n, N_PARTS, 0)), normal, np.zeros((N_PARTS, 0))
    req = scene.required_mm(robot, phase)[:, pcs.owner]                      # (9, P)
    if relax_mm is not None:
        req = req - np.asarray(relax_mm, dtype=float)[:, pcs.owner]
    applies = np.isfinite(req)
    bound = part_radii(robot)[:, None] + pcs.radius[None, :] + np.where(applies, req, 0.0)
    broken = np.isnan(cores).any(axis=(1, 2, 3))              # a leg out of reach: nothing to measure
    val = np.full((k_n, N_PARTS, n_p), np.nan)
    good = np.flatnonzero(~broken)
    cg = cores[good]
    centre = cg.mean(axis=2)                                                  # (G, 9, 2)
    spread = np.sqrt(np.max(np.sum((cg - centre[:, :, None, :]) ** 2, axis=-1), axis=-1))   # (G, 9)
    lower = pcs.lower_distance(centre) - spread[:, :, None] - bound[None]
    val[good] = np.where(applies[None], lower, np.inf)
    kg, i, j = np.nonzero(applies[None] & (lower < cap_mm))
    k = good[kg]
    if k.size and normals:
        sd, _, _, nrm = convex_distance(cores[k, i], pcs.vertices[j])
        val[k, i, j] = sd - bound[i, j]
        normal[k, i, j] = nrm
    elif k.size:
        val[k, i, j] = convex_sd(cores[k, i], pcs.vertices[j]) - bound[i, j]
    return val, normal, bound


def core_margins(robot: Robot, scene: Scene, cores: np.ndarray, phase: str, cap_mm: float = math.inf,
                 relax_mm: np.ndarray | None = None) -> np.ndarray:
    """Margins of every rule for part cores (K, 9, 3, 2) (:func:`needleplan.collision.parts.part_cores`).

    Parameters
    ----------
    cap_mm : float
        Pairs whose bounding circles are at least this far beyond their rule are not
        computed exactly: their value is that lower bound (>= cap_mm).
    relax_mm : ndarray, shape (9, O), optional
        Allowance added to every margin (the ends of a motion that touch a rule).

    Returns
    -------
    ndarray, shape (K, 9, O), mm
        ``inf`` where no rule applies; NaN where a core is NaN (a leg out of reach).
    """
    n_obs = len(scene.obstacles)
    val = piece_margins(robot, scene, cores, phase, cap_mm, relax_mm, normals=False)[0]
    owner = scene.pieces.owner
    out = np.empty((cores.shape[0], N_PARTS, n_obs))
    for o in range(n_obs):
        out[:, :, o] = np.min(val[:, :, owner == o], axis=-1)
    return out


def pose_margins(robot: Robot, scene: Scene, poses: np.ndarray, mode: str, phase: str,
                 cap_mm: float = math.inf, relax_mm: np.ndarray | None = None) -> np.ndarray:
    """:func:`core_margins` at poses (K, 3) in ``mode``, shape (K, 9, O), mm."""
    return core_margins(robot, scene, part_cores(robot, poses, mode), phase, cap_mm, relax_mm)


@dataclass(frozen=True)
class Contact:
    """The closest pair of a part and an obstacle at one pose.

    Attributes
    ----------
    part, obstacle : int
        Indices (:data:`~needleplan.collision.parts.PART_NAMES`, :attr:`Scene.obstacles`).
    margin_mm : float
        The rule's margin (negative: broken by that much).
    distance_mm : float
        Signed distance between the part's surface (its disc included) and the obstacle's.
    part_point, obstacle_point : ndarray, shape (2,)
        Closest points on the part's core and on the obstacle's core (when apart).
    """

    part: int
    obstacle: int
    margin_mm: float
    distance_mm: float
    part_point: np.ndarray
    obstacle_point: np.ndarray


def contact(robot: Robot, scene: Scene, pose: np.ndarray, mode: str, part: int, obstacle: int,
            phase: str) -> Contact:
    """The closest points of one part and one obstacle at one pose (see :class:`Contact`)."""
    pcs = scene.pieces
    cores = part_cores(robot, np.asarray(pose, dtype=float)[None], mode)[0, part]
    sel = np.flatnonzero(pcs.owner == obstacle)
    sd, pa, pb, nrm = convex_distance(cores[None], pcs.vertices[sel])
    r_part = float(part_radii(robot)[part])
    dist = sd - pcs.radius[sel] - r_part
    j = int(np.argmin(dist))
    req = float(np.nan_to_num(scene.required_mm(robot, phase)[part, obstacle], nan=0.0))
    pa_j, pb_j = pa[j], pb[j]
    if sd[j] <= 0:          # overlapping: the deepest point of A along the normal
        pa_j = cores[int(np.argmin(cores @ nrm[j]))]
        pb_j = pa_j + (-sd[j]) * nrm[j]
    else:
        pa_j = pa_j - r_part * nrm[j]
        pb_j = pb_j + pcs.radius[sel][j] * nrm[j]
    return Contact(part, obstacle, float(dist[j] - req), float(dist[j]), pa_j, pb_j)


def part_subject(robot: Robot, part: int) -> str:
    """How a sentence names a part: ``"leg 1 distal link (radius 10 mm)"``, ``"the platform"``."""
    if part == PLATFORM:
        return "the platform"
    if part == HOLDER:
        return "the needle holder"
    if part == SHAFT:
        return "the needle shaft"
    return f"{PART_NAMES[part]} (radius {robot.collision.link_radius_mm:g} mm)"


def describe_margin(robot: Robot, scene: Scene, part: int, obstacle: int, margin_mm: float, phase: str,
                    verb: str = "") -> str:
    """A sentence for a rule's margin, e.g. ``"leg 1 distal link (radius 10 mm) enters the body
    by 12.30 mm"``; ``verb="can"`` says it may happen between samples."""
    obs = scene.obstacle_name(obstacle)
    req = float(np.nan_to_num(scene.required_mm(robot, phase)[part, obstacle], nan=0.0))
    subject = part_subject(robot, part)
    can = f"{verb} " if verb else ""
    enters, comes = ("enter", "come") if verb else ("enters", "comes")
    if part == HOLDER:              # a point that keeps holder_clearance_mm
        hc = robot.needle.holder_clearance_mm
        gap = margin_mm + hc
        where = f"{enters} {obs} by {-gap:.2f} mm" if gap < 0 else f"{comes} within {gap:.2f} mm of {obs}"
        return f"the needle holder {can}{where}, {-margin_mm:.2f} mm short of its {hc:g} mm clearance " \
               "(holder_clearance_mm)"
    if req > 0:                     # the shaft's clearance from a keep-out
        gap = margin_mm + req
        where = f"{enters} {obs} by {-gap:.2f} mm" if gap < 0 else f"{comes} within {gap:.2f} mm of {obs}"
        return f"{subject} {can}{where}, {-margin_mm:.2f} mm short of the {req:g} mm clearance"
    return f"{subject} {can}{enters} {obs} by {-margin_mm:.2f} mm"
