"""Margins along insertion lines and the choice of the entry on a stretch of skin (mm)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..collision import Polygon, Scene, as_scene
from ..collision.geometry import point_segment
from ..robot import Robot
from .geometry import (
    DEFAULT_CLEARANCE_MM,
    DEFAULT_STANDOFF_MM,
    DEPTH_SAMPLES,
    SCAN_POINTS,
    SCAN_POINTS_OUTLINE,
    as_point,
    as_standoff,
)
from .line_rules import LineFrames, LineTerms, line_terms
from .skin import Skin, as_segment

#: The refinement of the entry stops when its grid steps are this short, mm of skin.
ENTRY_TOL_MM = 0.05
#: Entries per bracket and round of that refinement.
REFINE_POINTS = 9
#: Lines that miss the reach margin by more than this are scored by it alone, mm.
REACH_SKIP_MM = 25.0


def _scatter(part: LineTerms, rows: np.ndarray, k_n: int, n_modes: int) -> LineTerms:
    """The terms of lines ``rows`` placed among ``k_n`` lines (+inf: not evaluated)."""
    def put(a: np.ndarray, shape: tuple[int, ...], fill: float) -> np.ndarray:
        out = np.full(shape, fill, dtype=a.dtype)
        out[rows] = a
        return out

    return LineTerms(put(part.exit_mm, (k_n,), np.inf), put(part.behind_mm, (k_n,), np.inf),
                     put(part.holder_mm, (k_n,), np.inf), put(part.shaft_mm, (k_n,), np.inf),
                     put(part.parts_mm, (k_n, n_modes), np.inf), put(part.parts_worst, (k_n, n_modes, 2), 0))


# ---------------------------------------------------------------------------------------
# Margins along insertion lines (vectorised over lines)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EntryScores:
    """Margins of insertion lines, one value per line (all mm; larger is safer; >= 0 keeps
    every rule of the line).

    Attributes
    ----------
    total_mm : ndarray, shape (K,)
        The objective: the smallest of the terms below (the mode terms of the best mode);
        -inf for a line of zero depth. For a line that misses the reach margin by more than
        :data:`REACH_SKIP_MM` only the reach term is evaluated (the others are +inf).
    reach_mm : ndarray, shape (K,)
        Smallest reach margin of any leg anywhere on the line minus ``reach_margin_mm``
        (exact: a platform point moves on a straight segment).
    type2_mm : ndarray, shape (K,)
        ``(sign |index| - type2_min) * rho`` at the depth samples, smallest over depth, in
        the best mode (rho: the platform's mean radius; the sign is each mode's sign at the
        start, so a line on the other side of a singularity scores negative).
    clearance_mm : ndarray, shape (K,)
        Smallest distance of the swept needle shaft from a keep-out less ``clearance_mm``
        (+inf without keep-outs).
    skin_mm : ndarray, shape (K,)
        The body's rules (:attr:`needleplan.needle.line_rules.LineTerms.skin_mm`; +inf
        without a body).
    parts_mm : ndarray, shape (K,)
        Smallest margin of the links', the platform's and the holder's rules along the
        line in the best mode (sampled; at most 30 mm).
    best_mode : list of str
        The candidate mode with the best ``min(type2_mm, parts_mm)`` per line.
    terms : LineTerms
        The line rules' parts, per candidate mode.
    """

    total_mm: np.ndarray
    reach_mm: np.ndarray
    type2_mm: np.ndarray
    clearance_mm: np.ndarray
    skin_mm: np.ndarray
    parts_mm: np.ndarray
    best_mode: list[str]
    terms: LineTerms


def _scene(scene: Scene | None, body: Any, avoid: Sequence[Any], clearance_mm: float) -> Scene:
    return scene if scene is not None else as_scene(body, avoid, clearance_mm)


def entry_objective(robot: Robot, target_mm: Any, entries_mm: Any, *,
                    standoff_mm: float = DEFAULT_STANDOFF_MM, avoid: Sequence[Any] = (),
                    clearance_mm: float = DEFAULT_CLEARANCE_MM, body: Polygon | Any = None,
                    scene: Scene | None = None, modes: Sequence[tuple[str, float]] = (("+++", 1.0),),
                    depth_samples: int = DEPTH_SAMPLES) -> EntryScores:
    """Margins of the insertion lines from each entry in ``entries_mm`` to the target.

    Parameters
    ----------
    target_mm : (2,)
    entries_mm : array_like, shape (K, 2)
    avoid, clearance_mm, body : keep-outs, the shaft's clearance and the body (see
        :class:`needleplan.collision.Scene`), or ``scene`` instead of them.
    modes : sequence of (mode, sign)
        Candidate working modes and the sign of the type-2 index they must keep (the
        sign at the start pose).
    depth_samples : int
        Samples of the type-2 index along each line, from the pre-insertion tip to T.

    Returns
    -------
    EntryScores
    """
    t = as_point(target_mm, "target")
    sc = _scene(scene, body, avoid, clearance_mm)
    fr = LineFrames.of(robot, t, np.asarray(entries_mm, dtype=float).reshape(-1, 2), as_standoff(standoff_mm))
    k_n = fr.entry.shape[0]
    c, sn = np.cos(fr.alpha - robot.needle.axis_rad), np.sin(fr.alpha - robot.needle.axis_rad)
    # platform points relative to the tip, (K, 3, 2): Rot(phi) (b_i - tip_mm)
    rel = robot.platform_xy - np.asarray(robot.needle.tip_mm)
    rx, ry = kin.platform_point(0.0, 0.0, c[:, None], sn[:, None], rel[:, 0], rel[:, 1])
    off = np.stack([rx, ry], axis=-1)
    p0, p1 = fr.pre_tip[:, None, :] + off, t[None, None, :] + off                 # pre-insertion, final
    base = robot.base_xy
    dmin = point_segment(base, p0, p1)[0]                                            # (K, 3)
    dmax = np.maximum(np.linalg.norm(p0 - base, axis=-1), np.linalg.norm(p1 - base, axis=-1))
    reach = np.min(np.minimum(kin.reach_terms(dmax, robot.l1, robot.l2)[0],
                              kin.reach_terms(dmin, robot.l1, robot.l2)[1]), axis=1)
    reach = reach - robot.planning.reach_margin_mm
    names = [m for m, _ in modes]
    # lines far out of reach: the reach term decides, the others are not evaluated (+inf)
    act = np.flatnonzero(fr.ok & (reach >= -REACH_SKIP_MM))
    sub = LineFrames.of(robot, t, fr.entry[act], fr.standoff_mm)
    part = line_terms(robot, sc, sub, names)
    terms = _scatter(part, act, k_n, len(names))
    t2_mode = np.full((k_n, len(names)), np.inf)
    if names and act.size:
        q = sub.poses(robot, np.linspace(0.0, 1.0, max(int(depth_samples), 2)))
        indices = kin.type2_indices(robot, q, names)                               # (A, N, modes)
        rho = robot.platform_rho_mm
        for j, (_, sign) in enumerate(modes):
            val = (sign * indices[..., j] - robot.planning.type2_min) * rho
            val = np.where(np.isnan(val), np.inf, val)            # unreachable: the reach term says so
            t2_mode[act, j] = np.min(val, axis=1)
    per_mode = np.minimum(t2_mode, terms.parts_mm) if names else np.full((k_n, 0), -np.inf)
    best = np.argmax(per_mode, axis=1) if names else np.zeros(k_n, dtype=int)
    rows = np.arange(k_n)
    mode_term = per_mode[rows, best] if names else np.full(k_n, -np.inf)
    total = np.minimum(np.minimum(np.minimum(reach, mode_term), terms.shaft_mm), terms.skin_mm)
    total = np.where(fr.ok, total, -np.inf)
    return EntryScores(total, reach, t2_mode[rows, best] if names else mode_term, terms.shaft_mm, terms.skin_mm,
                       terms.parts_mm[rows, best] if names else mode_term,
                       [names[b] if names else "" for b in best], terms)


@dataclass(frozen=True)
class EntryCandidate:
    """One entry and its margins (mm).

    Attributes
    ----------
    fraction : float
        Position on the stretch of skin: 0 at its first end, 1 at its second (along the
        outline from its first corner, counter-clockwise, for a whole body).
    entry_mm : ndarray, shape (2,)
    margin_mm, reach_mm, type2_mm, clearance_mm, skin_mm, parts_mm : float
        The objective and its parts (see :class:`EntryScores`).
    mode : str
        Best candidate mode for the mode terms.
    """

    fraction: float
    entry_mm: np.ndarray
    margin_mm: float
    reach_mm: float
    type2_mm: float
    clearance_mm: float
    mode: str
    skin_mm: float = math.inf
    parts_mm: float = math.inf

    @property
    def feasible(self) -> bool:
        """Every rule of the line holds (the margin is >= 0)."""
        return self.margin_mm >= 0.0

    def to_dict(self) -> dict[str, Any]:
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {"fraction": self.fraction, "entry_mm": [float(v) for v in self.entry_mm],
                "margin_mm": num(self.margin_mm), "reach_margin_mm": num(self.reach_mm),
                "type2_margin_mm": num(self.type2_mm), "clearance_margin_mm": num(self.clearance_mm),
                "skin_margin_mm": num(self.skin_mm), "parts_margin_mm": num(self.parts_mm),
                "feasible": self.feasible}


def candidate_at(scores: EntryScores, k: int, fraction: float, entry: np.ndarray) -> EntryCandidate:
    """Line ``k`` of ``scores`` as a candidate."""
    return EntryCandidate(float(fraction), np.asarray(entry, dtype=float), float(scores.total_mm[k]),
                          float(scores.reach_mm[k]), float(scores.type2_mm[k]), float(scores.clearance_mm[k]),
                          scores.best_mode[k], float(scores.skin_mm[k]), float(scores.parts_mm[k]))


@dataclass(frozen=True)
class EntryChoice:
    """How the entry was chosen.

    Attributes
    ----------
    chosen : EntryCandidate
    runner_up : EntryCandidate or None
        The best local maximum of the objective in another basin (None when the
        objective has one maximum, or for a single entry point); it may be infeasible
        (``runner_up.feasible``).
    segment_mm : ndarray, shape (2, 2) or None
        The entry segment (None for a single entry point or the whole body outline).
    evaluations : int
        Objective evaluations (lines) the optimiser used.
    skin : Skin or None
        Where the entry was chosen (None for a single entry point).
    """

    chosen: EntryCandidate
    runner_up: EntryCandidate | None
    segment_mm: np.ndarray | None
    evaluations: int
    skin: Skin | None = None


def _refine_max(f: Any, centre: np.ndarray, half: np.ndarray, tol: float, points: int = REFINE_POINTS,
                clip: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Grid refinement of the maximum of f around each ``centre`` (+- ``half``), all at once.

    Each round evaluates ``points`` evenly spaced parameters in every bracket in one call of
    ``f`` (an array of parameters to an array of values), keeps the best and shrinks its
    bracket to one grid step on either side, until the steps are shorter than ``tol``.
    Returns the best parameters, their values and the number of evaluations.
    """
    c, h = centre.astype(float).copy(), half.astype(float).copy()
    best_x, best_f = c.copy(), np.full(c.size, -np.inf)
    n = 0
    grid = np.linspace(-1.0, 1.0, points)
    while True:
        xs = c[:, None] + h[:, None] * grid[None, :]
        if clip is not None:
            xs = np.clip(xs, *clip)
        fx = f(xs.ravel()).reshape(xs.shape)
        n += xs.size
        k = np.argmax(fx, axis=1)
        rows = np.arange(c.size)
        better = fx[rows, k] > best_f
        best_x = np.where(better, xs[rows, k], best_x)
        best_f = np.where(better, fx[rows, k], best_f)
        step = 2.0 * h / (points - 1)
        if np.max(step) <= tol:
            return best_x, best_f, n
        c, h = best_x, step


def choose_entry(robot: Robot, target_mm: Any, segment_mm: Any = None, *, body: Polygon | Any = None,
                 standoff_mm: float = DEFAULT_STANDOFF_MM, avoid: Sequence[Any] = (),
                 clearance_mm: float = DEFAULT_CLEARANCE_MM, scene: Scene | None = None,
                 modes: Sequence[tuple[str, float]] = (("+++", 1.0),), tol_mm: float = ENTRY_TOL_MM) -> EntryChoice:
    """The entry on a stretch of skin that maximises :func:`entry_objective` (the smallest margin).

    Method: a bracket scan of evenly spaced entries finds every local maximum (ends
    included; around the outline it wraps); each is refined on the bracket of its two
    neighbours by grids that shrink fourfold per round (all brackets at once, vectorised)
    down to ``tol_mm`` of skin. The best refined maximum is chosen (never worse than the
    best scanned entry); the best maximum of another basin is the runner-up.

    Parameters
    ----------
    segment_mm : array_like, shape (2, 2), optional
        The accessible skin: two end points, mm. With a body it must run along its boundary
        (entries are moved onto it); None: the whole boundary of ``body``.
    body : Polygon or points, optional
        The patient (or give ``scene``).

    Raises
    ------
    InputError
        A malformed segment, or one that does not run along the body; neither a segment nor a body.
    InsertionError
        The segment has zero length.
    """
    sc = _scene(scene, body, avoid, clearance_mm)
    skin = Skin(None if segment_mm is None else as_segment(segment_mm), sc.body)
    target = as_point(target_mm, "target")
    kw: dict[str, Any] = dict(standoff_mm=standoff_mm, scene=sc, modes=tuple(modes))

    def wrap(lam: np.ndarray) -> np.ndarray:
        return np.remainder(lam, 1.0) if skin.closed else np.clip(lam, 0.0, 1.0)

    def f(lam: np.ndarray) -> np.ndarray:
        return entry_objective(robot, target, skin.points(wrap(np.asarray(lam))), **kw).total_mm

    n_scan = SCAN_POINTS_OUTLINE if skin.closed else SCAN_POINTS
    grid = np.arange(n_scan) / n_scan if skin.closed else np.linspace(0.0, 1.0, n_scan)
    fg = f(grid)
    evals = grid.size
    # local maxima of the scan (plateaus: their first point); the ends count, the outline wraps
    if skin.closed:
        prev, nxt = np.roll(fg, 1), np.roll(fg, -1)
    else:
        prev, nxt = np.concatenate([[-np.inf], fg[:-1]]), np.concatenate([fg[1:], [-np.inf]])
    peaks = [k for k in range(grid.size) if fg[k] >= prev[k] and fg[k] > nxt[k] and np.isfinite(fg[k])]
    if not peaks:
        peaks = [int(np.argmax(fg))]
    step = 1.0 / n_scan if skin.closed else grid[1] - grid[0]
    xs, fs, n = _refine_max(f, grid[peaks], np.full(len(peaks), step), tol_mm / max(skin.length_mm, 1e-9),
                            clip=None if skin.closed else (0.0, 1.0))
    evals += n
    for j, k in enumerate(peaks):             # a refined point never loses to its scan point
        if fg[k] >= fs[j]:
            xs[j], fs[j] = grid[k], fg[k]
    xs = wrap(xs)
    order = np.argsort(-fs, kind="stable")
    pick = [float(xs[order[0]])] + ([float(xs[order[1]])] if order.size > 1 else [])
    pts = skin.points(np.array(pick))
    scores = entry_objective(robot, target, pts, **kw)
    chosen = candidate_at(scores, 0, pick[0], pts[0])
    runner = candidate_at(scores, 1, pick[1], pts[1]) if len(pick) > 1 else None
    return EntryChoice(chosen, runner, skin.segment, evals + len(pick), skin)


def best_on(robot: Robot, target_mm: Any, skins: Sequence[Any], *, scene: Scene, standoff_mm: float,
            modes: Sequence[tuple[str, float]]) -> EntryChoice:
    """The best :func:`choose_entry` over several segments (None: the whole outline)."""
    best: EntryChoice | None = None
    for seg in skins:
        ch = choose_entry(robot, target_mm, seg, scene=scene, standoff_mm=standoff_mm, modes=modes)
        if best is None or ch.chosen.margin_mm > best.chosen.margin_mm:
            best = ch
    assert best is not None
    return best
