"""Certifying a path against the scene's rules at every point, not only at samples.

A rule's margin is a distance less constants, so it changes no faster than the part moves:
between samples u_k and u_k+1 it stays at least ``(m_k + m_k+1 - v (u_k+1 - u_k)) / 2``, with
v the bound of :func:`~needleplan.collision.parts.part_speeds` (platform points from the
path's derivative bounds, elbows through ``|dM| <= |dP| / |sin psi|``, which the reach
margin bounds). Intervals whose bound does not clear the rule are halved until it does,
or until a sample breaks the rule, or the interval is too short to matter (then the bound
itself is the finding). Units: mm; the path parameter u.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import kinematics as kin
from ..errors import Violation
from ..path import Path
from ..robot import Robot
from .parts import N_PARTS, PART_NAMES, part_cores, part_speeds
from .scene import Scene, core_margins, describe_margin

#: Fewest initial samples, and the most halvings of an interval.
MIN_SAMPLES, MAX_HALVINGS = 32, 40
#: Initial sample spacing, mm of the fastest part's travel.
INITIAL_TRAVEL_MM = 8.0
#: An interval shorter than this (in u, times the span count) is not halved further.
MIN_STEP_U = 1e-9


@dataclass(frozen=True)
class ClearanceCheck:
    """The certified check of a path against a scene.

    Attributes
    ----------
    ok : bool
    min_margin_mm : ndarray, shape (9, O)
        Smallest margin of every rule at the samples (a lower bound where far).
    violations : tuple of Violation
        One per broken rule (part and obstacle), the worst amount.
    samples : int
    worst_u : float
        Path parameter of the first violation's worst point (NaN when ok).
    """

    ok: bool
    min_margin_mm: np.ndarray
    violations: tuple[Violation, ...]
    samples: int
    worst_u: float = math.nan


def _speeds(robot: Robot, path: Path, mode: str) -> np.ndarray:
    """Per part, a bound on its points' speed in mm per unit u (sampled for the elbows when
    the reach margin does not bound them)."""
    vxy, vrot = path.derivative_bounds(robot.platform_rho_mm)
    v = part_speeds(robot, vxy, vrot)
    if not np.all(np.isfinite(v)):
        u = np.linspace(0.0, path.spans, 4001)
        m = kin.legs(robot, path.evaluate(u), mode)[1]
        chord = np.max(np.linalg.norm(np.diff(m, axis=0), axis=-1), axis=0) / (u[1] - u[0])
        est = 2.0 * chord                       # sampled: doubled, like the path check's rates
        v = np.where(np.isfinite(v), v, np.concatenate([est, est, [np.inf] * 3]))
    return v


def certify_path(robot: Robot, scene: Scene, path: Path, mode: str, phase: str,
                 relax_mm: np.ndarray | None = None) -> ClearanceCheck:
    """Check every point of ``path`` in ``mode`` against the rules of ``phase``.

    Parameters
    ----------
    relax_mm : ndarray, shape (9, O), optional
        Allowance of each rule (the ends of a motion that start or end on a rule).

    Returns
    -------
    ClearanceCheck
    """
    n_obs = len(scene.obstacles)
    if n_obs == 0:
        return ClearanceCheck(True, np.zeros((N_PARTS, 0)), (), 0)
    speed = _speeds(robot, path, mode)                                        # (9,)
    fastest = float(np.max(speed))
    n0 = int(min(max(math.ceil(path.spans * fastest / INITIAL_TRAVEL_MM), MIN_SAMPLES), 20_000))
    u = np.linspace(0.0, path.spans, n0 + 1)

    def evaluate(uu: np.ndarray, step: float) -> np.ndarray:
        cores = part_cores(robot, path.evaluate(uu), mode)
        return core_margins(robot, scene, cores, phase, cap_mm=2.0 * fastest * step + 1.0, relax_mm=relax_mm)

    m = evaluate(u, path.spans / n0)                                          # (K, 9, O)
    bad: dict[tuple[int, int], tuple[float, float, bool]] = {}               # pair -> (amount, u, at sample)
    for _ in range(MAX_HALVINGS):
        du = np.diff(u)
        cert = 0.5 * (m[1:] + m[:-1] - speed[None, :, None] * du[:, None, None])
        failing = cert < 0.0
        sample_bad = (m[1:] < 0) | (m[:-1] < 0)
        split = failing & ~sample_bad & (du[:, None, None] > MIN_STEP_U * path.spans)
        stuck = failing & ~sample_bad & ~split
        for k, i, o in zip(*np.nonzero(stuck), strict=True):
            _note(bad, (int(i), int(o)), -float(cert[k, i, o]), float(0.5 * (u[k] + u[k + 1])), False)
        rows = np.flatnonzero(split.any(axis=(1, 2)))
        if rows.size == 0:
            break
        mid = 0.5 * (u[rows] + u[rows + 1])
        m_mid = evaluate(mid, float(np.max(du[rows])) / 2)
        u = np.insert(u, rows + 1, mid)
        m = np.insert(m, rows + 1, m_mid, axis=0)
    k_bad, i_bad, o_bad = np.nonzero(m < 0)
    for k, i, o in zip(k_bad, i_bad, o_bad, strict=True):
        _note(bad, (int(i), int(o)), -float(m[k, i, o]), float(u[k]), True)
    violations = []
    worst_u = math.nan
    for (i, o), (amount, at, sampled) in sorted(bad.items(), key=lambda kv: -kv[1][0]):
        what = describe_margin(robot, scene, i, o, -amount, phase, verb="" if sampled else "can")
        where = f"at u = {at:.4g} of {path.spans}" if sampled else f"between samples near u = {at:.4g}"
        violations.append(Violation("collision", f"path: {what} ({where})", None, amount, "mm"))
        if math.isnan(worst_u):
            worst_u = at
    return ClearanceCheck(not violations, np.min(m, axis=0), tuple(violations), int(u.size), worst_u)


def _note(bad: dict[tuple[int, int], tuple[float, float, bool]], key: tuple[int, int], amount: float, at: float,
          sampled: bool) -> None:
    """Keep the worst finding per (part, obstacle)."""
    if key not in bad or amount > bad[key][0]:
        bad[key] = (amount, at, sampled)


__all__ = ["PART_NAMES", "ClearanceCheck", "certify_path"]
