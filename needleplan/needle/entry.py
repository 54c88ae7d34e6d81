"""Margins along insertion lines and the choice of the entry on a stretch of skin (mm)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..errors import InputError, InsertionError
from ..robot import Robot
from .geometry import (
    DEFAULT_CLEARANCE_MM,
    DEFAULT_STANDOFF_MM,
    DEPTH_SAMPLES,
    MIN_DEPTH_MM,
    SCAN_POINTS,
    as_keep_outs,
    as_point,
    as_standoff,
    pose_for_tip,
    segment_distance,
)

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


# ---------------------------------------------------------------------------------------
# Margins along insertion lines (vectorised over lines)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EntryScores:
    """Margins of insertion lines, one value per line (all mm; larger is safer).

    Attributes
    ----------
    total_mm : ndarray, shape (K,)
        The objective: ``min(reach_mm, type2_mm, clearance_mm)``; -inf for a line of zero
        depth.
    reach_mm : ndarray, shape (K,)
        Smallest reach margin of any leg anywhere on the line minus ``reach_margin_mm``
        (exact: a platform point moves on a straight segment).
    type2_mm : ndarray, shape (K,)
        ``(sign |index| - type2_min) * rho`` at the depth samples, smallest over depth,
        best over the candidate modes (rho: the platform's mean radius; the sign is each
        mode's sign at the start, so a line on the other side of a singularity scores
        negative).
    clearance_mm : ndarray, shape (K,)
        Smallest distance of the segment E-T from a circle minus the radius and
        ``clearance_mm`` (+inf without circles).
    best_mode : list of str
        The candidate mode with the best ``type2_mm`` per line.
    """

    total_mm: np.ndarray
    reach_mm: np.ndarray
    type2_mm: np.ndarray
    clearance_mm: np.ndarray
    best_mode: list[str]


def entry_objective(robot: Robot, target_mm: Any, entries_mm: Any, *,
                    standoff_mm: float = DEFAULT_STANDOFF_MM, avoid: Sequence[Any] = (),
                    clearance_mm: float = DEFAULT_CLEARANCE_MM,
                    modes: Sequence[tuple[str, float]] = (("+++", 1.0),),
                    depth_samples: int = DEPTH_SAMPLES) -> EntryScores:
    """Margins of the insertion lines from each entry in ``entries_mm`` to the target.

    Parameters
    ----------
    target_mm : (2,)
    entries_mm : array_like, shape (K, 2)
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
    e = np.asarray(entries_mm, dtype=float).reshape(-1, 2)
    s = as_standoff(standoff_mm)
    circles = as_keep_outs(avoid)
    v = t - e
    depth = np.hypot(v[:, 0], v[:, 1])
    ok = depth >= MIN_DEPTH_MM
    d = v / np.where(ok, depth, 1.0)[:, None]
    d[~ok] = (1.0, 0.0)
    alpha = np.arctan2(d[:, 1], d[:, 0])
    phi = alpha - robot.needle.axis_rad
    c, sn = np.cos(phi), np.sin(phi)
    # platform points relative to the tip, (K, 3, 2): Rot(phi) (b_i - tip_mm)
    rel = robot.platform_xy - np.asarray(robot.needle.tip_mm)
    rx, ry = kin.platform_point(0.0, 0.0, c[:, None], sn[:, None], rel[:, 0], rel[:, 1])
    tip0 = e - s * d
    p0 = tip0[:, None, :] + np.stack([rx, ry], axis=-1)            # pre-insertion
    p1 = t[None, None, :] + np.stack([rx, ry], axis=-1)            # final
    base = robot.base_xy
    dmin = segment_distance(base, p0, p1)                          # (K, 3)
    dmax = np.maximum(np.linalg.norm(p0 - base, axis=-1), np.linalg.norm(p1 - base, axis=-1))
    reach = np.min(np.minimum(kin.reach_terms(dmax, robot.l1, robot.l2)[0],
                              kin.reach_terms(dmin, robot.l1, robot.l2)[1]), axis=1)
    reach = reach - robot.planning.reach_margin_mm
    # type-2 index at depth samples, one IK for all modes
    z = np.linspace(0.0, 1.0, max(int(depth_samples), 2))
    tips = tip0[:, None, :] + z[None, :, None] * (t - tip0)[:, None, :]      # (K, N, 2)
    q = pose_for_tip(robot, tips, np.broadcast_to(alpha[:, None], tips.shape[:2]))
    type2 = np.full(e.shape[0], -np.inf)
    best = ["" for _ in range(e.shape[0])]
    if modes:
        indices = kin.type2_indices(robot, q, [m for m, _ in modes])          # (K, N, modes)
        rho = robot.platform_rho_mm
        for j, (mode, sign) in enumerate(modes):
            idx = indices[..., j]
            val = (sign * idx - robot.planning.type2_min) * rho
            val = np.where(np.isnan(val), np.inf, val)            # unreachable: the reach term says so
            worst = np.min(val, axis=1)
            better = worst > type2
            type2 = np.where(better, worst, type2)
            for k in np.flatnonzero(better):
                best[k] = mode
    clear = np.full(e.shape[0], np.inf)
    for circ in circles:
        clear = np.minimum(clear, circ.gap_mm(e, np.broadcast_to(t, e.shape)) - clearance_mm)
    total = np.minimum(np.minimum(reach, type2), clear)
    total = np.where(ok, total, -np.inf)
    return EntryScores(total, reach, type2, clear, best)


@dataclass(frozen=True)
class EntryCandidate:
    """One entry on a segment and its margins (mm).

    Attributes
    ----------
    fraction : float
        Position on the segment, 0 at its first end, 1 at its second.
    entry_mm : ndarray, shape (2,)
    margin_mm, reach_mm, type2_mm, clearance_mm : float
        The objective and its parts (see :class:`EntryScores`).
    mode : str
        Best candidate mode for the type-2 term.
    """

    fraction: float
    entry_mm: np.ndarray
    margin_mm: float
    reach_mm: float
    type2_mm: float
    clearance_mm: float
    mode: str

    def to_dict(self) -> dict[str, Any]:
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {"fraction": self.fraction, "entry_mm": [float(v) for v in self.entry_mm],
                "margin_mm": num(self.margin_mm), "reach_margin_mm": num(self.reach_mm),
                "type2_margin_mm": num(self.type2_mm), "clearance_margin_mm": num(self.clearance_mm)}


@dataclass(frozen=True)
class EntryChoice:
    """How the entry was chosen.

    Attributes
    ----------
    chosen : EntryCandidate
    runner_up : EntryCandidate or None
        The best local maximum of the objective in another basin (None when the
        objective has one maximum on the segment, or for a single entry point).
    segment_mm : ndarray, shape (2, 2) or None
        The entry segment (None for a single entry point).
    evaluations : int
        Objective evaluations (lines) the optimiser used.
    """

    chosen: EntryCandidate
    runner_up: EntryCandidate | None
    segment_mm: np.ndarray | None
    evaluations: int


def _candidate(robot: Robot, target: np.ndarray, seg: np.ndarray, lam: float, kw: dict[str, Any]) -> EntryCandidate:
    e = seg[0] + lam * (seg[1] - seg[0])
    sc = entry_objective(robot, target, e[None], **kw)
    return EntryCandidate(float(lam), e, float(sc.total_mm[0]), float(sc.reach_mm[0]), float(sc.type2_mm[0]),
                          float(sc.clearance_mm[0]), sc.best_mode[0])


def _golden_max(f: Any, lo: np.ndarray, hi: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Golden-section search for the maximum of f on each bracket [lo_k, hi_k] at once.

    ``f`` maps an array of fractions to an array of values. Returns the best fractions,
    their values and the number of evaluations.
    """
    a, b = lo.copy(), hi.copy()
    x1 = b - _GOLDEN * (b - a)
    x2 = a + _GOLDEN * (b - a)
    f1, f2 = f(x1), f(x2)
    n = 2 * a.size
    while np.max(b - a) > tol:
        left = f1 >= f2                          # the maximum is in [a, x2]
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        nx1 = np.where(left, b - _GOLDEN * (b - a), x2)
        nx2 = np.where(left, x1, a + _GOLDEN * (b - a))
        new = np.where(left, nx1, nx2)
        fn = f(new)
        n += a.size
        f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
        x1, x2 = nx1, nx2
    xs = np.stack([x1, x2])
    fs = np.stack([f1, f2])
    k = np.argmax(fs, axis=0)
    cols = np.arange(a.size)
    return xs[k, cols], fs[k, cols], n


def choose_entry(robot: Robot, target_mm: Any, segment_mm: Any, *, standoff_mm: float = DEFAULT_STANDOFF_MM,
                 avoid: Sequence[Any] = (), clearance_mm: float = DEFAULT_CLEARANCE_MM,
                 modes: Sequence[tuple[str, float]] = (("+++", 1.0),), tol: float = 1e-5) -> EntryChoice:
    """The entry on a segment that maximises :func:`entry_objective` (the smallest margin).

    Method: a bracket scan of ``SCAN_POINTS`` evenly spaced entries finds every local
    maximum (ends included); each is refined by golden-section search on the bracket of its
    two neighbours (all brackets at once, vectorised) down to ``tol`` of the segment. The
    best refined maximum is chosen (never worse than the best scanned entry); the best
    maximum of another basin is the runner-up.

    Parameters
    ----------
    segment_mm : array_like, shape (2, 2)
        The accessible skin: two end points, mm.

    Raises
    ------
    InsertionError
        The segment has zero length.
    """
    seg = np.asarray(segment_mm, dtype=float)
    if seg.shape != (2, 2) or not np.all(np.isfinite(seg)):
        raise InputError(f"entry segment must be two points ((x1, y1), (x2, y2)) in mm, got {segment_mm!r}")
    length = float(np.hypot(*(seg[1] - seg[0])))
    if length < MIN_DEPTH_MM:
        raise InsertionError(
            f"the entry segment from ({seg[0, 0]:g}, {seg[0, 1]:g}) to ({seg[1, 0]:g}, {seg[1, 1]:g}) mm has zero "
            f"length ({length:.3g} mm): give two distinct end points, or a single --entry point")
    target = as_point(target_mm, "target")
    kw: dict[str, Any] = dict(standoff_mm=standoff_mm, avoid=as_keep_outs(avoid), clearance_mm=clearance_mm,
                              modes=tuple(modes))

    def f(lam: np.ndarray) -> np.ndarray:
        e = seg[0] + np.asarray(lam)[:, None] * (seg[1] - seg[0])
        return entry_objective(robot, target, e, **kw).total_mm

    grid = np.linspace(0.0, 1.0, SCAN_POINTS)
    fg = f(grid)
    evals = grid.size
    # local maxima of the scan (plateaus: their first point), ends included
    pad = np.concatenate([[-np.inf], fg, [-np.inf]])
    peaks = [k for k in range(grid.size) if pad[k + 1] >= pad[k] and pad[k + 1] > pad[k + 2]
             and np.isfinite(fg[k])]
    if not peaks:
        peaks = [int(np.argmax(fg))]
    lo = np.array([grid[max(k - 1, 0)] for k in peaks])
    hi = np.array([grid[min(k + 1, grid.size - 1)] for k in peaks])
    xs, fs, n = _golden_max(f, lo, hi, tol)
    evals += n
    # a refined point never loses to its scan point
    for j, k in enumerate(peaks):
        if fg[k] >= fs[j]:
            xs[j], fs[j] = grid[k], fg[k]
    order = np.argsort(-fs, kind="stable")
    chosen = _candidate(robot, target, seg, float(xs[order[0]]), kw)
    runner = _candidate(robot, target, seg, float(xs[order[1]]), kw) if order.size > 1 else None
    return EntryChoice(chosen, runner, seg, evals + (2 if runner else 1))
