"""The patient's rules along insertion lines, vectorised over many lines (mm).

For a line from entry E (on the skin) to target T, direction d, depth D, standoff s and a
shaft of length L (tip to holder), the tip runs from ``E - s d`` to T and the holder from
``H_pre = E - (s + L) d`` to ``H_fin = T - L d``; the shaft sweeps the segment ``H_pre - T``.
The rules on the line (docs/conventions.md, "The patient"):

* **skin** (with a body): the shaft enters the body only through E, so ``E - T`` lies inside
  the body (``exit_mm``: how much of it lies outside) and ``H_pre - E`` outside
  (``behind_mm``: how much of it lies inside); the holder's path keeps
  ``holder_clearance_mm`` from the body (``holder_mm``), which caps the depth at
  ``length_mm - holder_clearance_mm``;
* **shaft**: the swept shaft keeps ``clearance_mm`` from every keep-out;
* **parts**: no link, the platform or the holder touches the body or a keep-out at any
  depth (sampled here at ``samples`` depths per line, per working mode; the chosen line is
  certified at every point afterwards by :func:`needleplan.collision.certify_path`).

Each term is a margin in mm: >= 0 keeps the rule, negative breaks it by that much.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..collision import Scene, pose_margins
from ..collision.geometry import convex_sd, cross, points_in_polygon
from ..collision.parts import HOLDER, SHAFT
from ..robot import Robot
from .geometry import MIN_DEPTH_MM, pose_for_tip

#: Depth samples per line of the parts' rules in the entry objective.
PART_SAMPLES = 9
#: Parts' margins above this are not computed exactly in the objective (they count as this), mm.
PART_CAP_MM = 30.0


@dataclass(frozen=True)
class LineFrames:
    """The geometry of K insertion lines (arrays, mm).

    Attributes
    ----------
    entry, direction : ndarray, shape (K, 2)
    depth : ndarray, shape (K,)
    ok : ndarray of bool, shape (K,)
        Depth at least :data:`~needleplan.needle.geometry.MIN_DEPTH_MM`.
    alpha : ndarray, shape (K,)
        Needle direction, rad.
    target : ndarray, shape (2,)
    standoff_mm, shaft_mm : float
    """

    entry: np.ndarray
    direction: np.ndarray
    depth: np.ndarray
    ok: np.ndarray
    alpha: np.ndarray
    target: np.ndarray
    standoff_mm: float
    shaft_mm: float

    @classmethod
    def of(cls, robot: Robot, target: np.ndarray, entries: np.ndarray, standoff_mm: float) -> LineFrames:
        e = np.asarray(entries, dtype=float).reshape(-1, 2)
        v = target - e
        depth = np.hypot(v[:, 0], v[:, 1])
        ok = depth >= MIN_DEPTH_MM
        d = v / np.where(ok, depth, 1.0)[:, None]
        d[~ok] = (1.0, 0.0)
        return cls(e, d, depth, ok, np.arctan2(d[:, 1], d[:, 0]), np.asarray(target, dtype=float),
                   float(standoff_mm), robot.needle.shaft_length_mm)

    @property
    def pre_tip(self) -> np.ndarray:
        """Tip at the pre-insertion pose, (K, 2)."""
        return self.entry - self.standoff_mm * self.direction

    @property
    def holder_pre(self) -> np.ndarray:
        """Holder at the pre-insertion pose, (K, 2)."""
        return self.pre_tip - self.shaft_mm * self.direction

    @property
    def holder_final(self) -> np.ndarray:
        """Holder with the tip on the target, (K, 2)."""
        return self.target - self.shaft_mm * self.direction

    def poses(self, robot: Robot, fractions: np.ndarray) -> np.ndarray:
        """Platform poses with the tip at the given fractions of the way from the pre-insertion
        tip to T, shape (K, N, 3)."""
        tip0 = self.pre_tip
        z = np.asarray(fractions, dtype=float)
        tips = tip0[:, None, :] + z[None, :, None] * (self.target - tip0)[:, None, :]
        return pose_for_tip(robot, tips, np.broadcast_to(self.alpha[:, None], tips.shape[:2]))


def inside_length(poly: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Length of the part of each segment a-b (K, 2) that lies inside a polygon (n, 2), mm."""
    e0, e1 = poly, np.roll(poly, -1, axis=0)
    ab = (b - a)[:, None, :]
    ee = (e1 - e0)[None]
    den = cross(ab, ee)
    w = e0[None] - a[:, None, :]
    safe = np.where(np.abs(den) > 1e-300, den, 1.0)
    t = cross(w, ee) / safe
    u = cross(w, ab) / safe
    hit = (np.abs(den) > 1e-300) & (t > 0) & (t < 1) & (u >= 0) & (u <= 1)
    cuts = np.sort(np.where(hit, t, 1.0), axis=1)
    bp = np.concatenate([np.zeros((a.shape[0], 1)), cuts, np.ones((a.shape[0], 1))], axis=1)
    mids = 0.5 * (bp[:, 1:] + bp[:, :-1])
    pts = a[:, None, :] + mids[..., None] * (b - a)[:, None, :]
    inside = points_in_polygon(pts, poly)
    return np.sum(np.diff(bp, axis=1) * inside, axis=1) * np.linalg.norm(b - a, axis=1)


def segment_margins(scene: Scene, a: np.ndarray, b: np.ndarray, obstacles: Sequence[int] | range) -> np.ndarray:
    """Signed distance of segments a-b (K, 2) from each of the given obstacles (K, len), mm."""
    pcs = scene.pieces
    obs = list(obstacles)
    out = np.full((a.shape[0], len(obs)), np.inf)
    sel = np.flatnonzero(np.isin(pcs.owner, obs))
    if sel.size == 0:
        return out
    core = np.stack([a, b, b], axis=1)                                       # (K, 3, 2)
    sd = convex_sd(core[:, None], pcs.vertices[sel][None]) - pcs.radius[sel][None]
    owner = pcs.owner[sel]
    for col, o in enumerate(obs):
        out[:, col] = np.min(sd[:, owner == o], axis=1)
    return out


@dataclass(frozen=True)
class LineTerms:
    """The rules' margins of K lines (mm; >= 0 holds), see the module docstring.

    Attributes
    ----------
    exit_mm, behind_mm, holder_mm : ndarray, shape (K,)
        Minus the length of E-T outside the body, minus the length of H_pre-E inside it,
        the holder path's distance from the body less ``holder_clearance_mm`` (+inf
        without a body).
    shaft_mm : ndarray, shape (K,)
        The swept shaft's distance from the nearest keep-out less ``clearance_mm``.
    parts_mm : ndarray, shape (K, M)
        Smallest margin of the parts' rules over the depth samples, per candidate mode
        (at most :data:`PART_CAP_MM`).
    parts_worst : ndarray of int, shape (K, M, 2)
        (part, obstacle) of that smallest margin.
    """

    exit_mm: np.ndarray
    behind_mm: np.ndarray
    holder_mm: np.ndarray
    shaft_mm: np.ndarray
    parts_mm: np.ndarray
    parts_worst: np.ndarray

    @property
    def skin_mm(self) -> np.ndarray:
        """The skin rules together, (K,)."""
        return np.minimum(np.minimum(self.exit_mm, self.behind_mm), self.holder_mm)


def line_terms(robot: Robot, scene: Scene, fr: LineFrames, modes: Sequence[str],
               samples: int = PART_SAMPLES) -> LineTerms:
    """The rules' margins of the lines ``fr`` (see :class:`LineTerms`)."""
    k_n = fr.entry.shape[0]
    inf = np.full(k_n, np.inf)
    exit_mm, behind_mm, holder_mm = inf.copy(), inf.copy(), inf.copy()
    first_keep_out = 0
    if scene.body is not None:
        first_keep_out = 1
        body = scene.body.xy
        outside = np.maximum(fr.depth - inside_length(body, fr.entry, np.broadcast_to(fr.target, fr.entry.shape)), 0.0)
        exit_mm = np.where(outside > 1e-6, -outside, np.inf)
        behind = inside_length(body, fr.holder_pre, fr.entry)
        behind_mm = np.where(behind > 1e-6, -behind, np.inf)
    keep = list(range(first_keep_out, len(scene.obstacles)))
    if scene.obstacles and k_n:         # the holder moves on a segment: its rules exactly, the body's among the skin's
        hold = segment_margins(scene, fr.holder_pre, fr.holder_final, range(len(scene.obstacles))) \
            - robot.needle.holder_clearance_mm
        if scene.body is not None:
            holder_mm = hold[:, 0]
        hold_keep = np.min(hold[:, first_keep_out:], axis=1) if keep else inf
    shaft_mm = inf.copy()
    if keep and k_n:
        shaft_mm = np.min(segment_margins(scene, fr.holder_pre, np.broadcast_to(fr.target, fr.entry.shape), keep),
                          axis=1) - scene.clearance_mm
    parts = np.full((k_n, len(modes)), np.inf)
    worst = np.zeros((k_n, len(modes), 2), dtype=int)
    if scene.obstacles and k_n:
        q = fr.poses(robot, np.linspace(0.0, 1.0, max(int(samples), 2))).reshape(-1, 3)
        for j, mode in enumerate(modes):
            m = pose_margins(robot, scene, q, mode, "line", cap_mm=PART_CAP_MM)      # (K N, 9, O)
            m[:, [SHAFT, HOLDER]] = np.inf      # the shaft's and the holder's rules are exact above
            m = m.reshape(k_n, -1, m.shape[1] * m.shape[2])
            m = np.where(np.isnan(m), np.inf, m)      # a leg out of reach: the reach term says so
            flat = np.min(m, axis=1)                                                # (K, 9 O)
            arg = np.argmin(flat, axis=1)
            parts[:, j] = np.minimum(flat[np.arange(k_n), arg], PART_CAP_MM)
            worst[:, j] = np.stack(np.divmod(arg, len(scene.obstacles)), axis=-1)
            if keep:
                low = hold_keep < parts[:, j]
                parts[:, j] = np.where(low, hold_keep, parts[:, j])
                worst[low, j, 0] = HOLDER
                worst[low, j, 1] = first_keep_out + np.argmin(hold[low, first_keep_out:], axis=1)
    return LineTerms(exit_mm, behind_mm, holder_mm, shaft_mm, parts, worst)


def holder_depth_limit_mm(robot: Robot) -> float:
    """The deepest insertion the holder allows straight into a flat skin, mm."""
    return robot.needle.shaft_length_mm - robot.needle.holder_clearance_mm


def describe_skin(robot: Robot, terms: LineTerms, k: int, depth_mm: float) -> list[str]:
    """Sentences for the skin rules line ``k`` breaks."""
    out = []
    if terms.exit_mm[k] < 0:
        out.append(f"the needle would leave the body on its way to the target ({-terms.exit_mm[k]:.2f} mm of the line "
                   "from the entry to the target lies outside the body): it may enter only through the entry point")
    if terms.behind_mm[k] < 0:
        out.append(f"the needle shaft behind the entry would pass through the body ({-terms.behind_mm[k]:.2f} mm of "
                   "it): it may enter only through the entry point")
    if terms.holder_mm[k] < 0:
        nd = robot.needle
        gap = terms.holder_mm[k] + nd.holder_clearance_mm
        need = depth_mm + nd.holder_clearance_mm
        out.append(f"the needle holder would come within {gap:.2f} mm of the body (it must stay holder_clearance_mm = "
                   f"{nd.holder_clearance_mm:g} mm outside): a shaft of {nd.shaft_length_mm:g} mm cannot reach "
                   f"{depth_mm:.2f} mm deep here (at least {need:.2f} mm straight in; set [needle] length_mm in "
                   "the robot file)")
    return out


