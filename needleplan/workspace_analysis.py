"""Workspace maps on a grid of platform positions, built on the shared kinematics formulas.

The coursework report's method (coursework report, section 3): mark every grid cell (x, y) of the
platform centre CP where all three legs reach, at a fixed platform rotation phi. Here the
test is vectorised over (phi, y, x) and gives more than yes/no:

* the signed reach margin per cell (the smallest leg margin, mm; positive inside),
* the area (cells times the cell area) per orientation and of the union of orientations,
* the orientation map: per cell the largest reachable |phi| and the smallest and largest
  reachable phi (the coursework report's figure 3.11; the reachable set between them can have gaps),
* for a working mode: the type-2 index per cell, the singularity-free region and, through
  the zero level of the index, the singularity loci.

Units: millimetres and radians. Arrays are indexed ``[phi, y, x]`` (image order: row = y),
so ``margin_mm[k]`` can be handed to ``imshow(..., origin="lower")`` directly.

>>> import needleplan as npl
>>> ws = npl.workspace(npl.Robot.default())           # phi = 0, coursework grid -180..180 mm
>>> round(float(ws.area_mm2[0]))
64782
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .arrays import sorted_unique
from .errors import InputError
from .kinematics import (
    elbow_cosine,
    parse_mode,
    platform_point,
    proximal_direction,
    reach_radii,
    type2_determinant,
)
from .robot import Robot

#: The coursework grid: -180 to 180 mm in 1 mm steps (361 x 361 cells).
SEED_GRID_MM: tuple[float, float, float] = (-180.0, 180.0, 1.0)

#: The coursework report's orientation sweep of figure 3.11: -90 to 90 deg in 5 deg steps (radians).
SEED_PHI_RANGE_RAD: tuple[float, float, float] = (-math.pi / 2, math.pi / 2, math.radians(5.0))

#: Largest number of (phi, y, x) cells one call computes (about 160 MB per float field).
MAX_CELLS = 20_000_000
#: Largest number of (y, x) cells per orientation (the type-2 field's temporaries are
#: about 250 bytes per cell of one orientation).
MAX_GRID_POINTS = 1001 * 1001
#: Smallest grid step, mm (a cell's area must not underflow).
MIN_GRID_STEP_MM = 1e-3

# Grid rows per block of the vectorised loop: small blocks keep temporaries in cache.
_ROW_BLOCK = 128


def inclusive_range(start: float, stop: float, step: float, what: str = "range",
                    max_count: int = MAX_CELLS) -> np.ndarray:
    """``start, start + step, ...`` up to and including ``stop`` (within rounding).

    Unit-neutral (mm for grids, rad or deg for orientations).

    Parameters
    ----------
    start, stop, step : float
        Finite numbers with ``step > 0`` and ``start < stop``.
    what : str
        Name used in error messages (e.g. ``"grid"``).
    max_count : int
        Refuse more values than this.

    Returns
    -------
    ndarray, shape (n,), float64, n >= 2.

    Raises
    ------
    InputError
        Non-finite values, ``step <= 0``, ``start >= stop``, ``step > stop - start`` or too
        many values.
    """
    vals = []
    for name, v in (("min", start), ("max", stop), ("step", step)):
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise InputError(f"{what}: {name} must be a number, got {v!r}")
        if not math.isfinite(float(v)):
            raise InputError(f"{what}: {name} must be finite, got {v!r}")
        vals.append(float(v))
    a, b, h = vals
    if h <= 0.0:
        raise InputError(f"{what}: step must be > 0, got {h:g}")
    if a >= b:
        raise InputError(f"{what}: min must be < max, got {a:g} >= {b:g}")
    span = (b - a) / h
    if span < 1.0 - 1e-9:
        raise InputError(f"{what}: step {h:g} is larger than max - min = {b - a:g}: no second value")
    if not span < max_count:
        raise InputError(f"{what}: {a:g}:{b:g}:{h:g} has more than {max_count} values; use a larger step")
    n = int(math.floor(span + 1e-9)) + 1
    return a + h * np.arange(n, dtype=float)


def _grid_axis(grid: Sequence[float]) -> np.ndarray:
    if isinstance(grid, str) or not isinstance(grid, Sequence | np.ndarray) or len(grid) != 3:
        raise InputError(f"grid must be (min_mm, max_mm, step_mm), got {grid!r}")
    x = inclusive_range(grid[0], grid[1], grid[2], what="grid")
    check_grid(float(grid[2]), x.size, "grid")
    return x


def check_grid(step_mm: float, count: int, what: str) -> None:
    """Refuse a grid step below ``MIN_GRID_STEP_MM`` or more than ``MAX_GRID_POINTS`` cells
    per orientation (``count`` values along each axis); ``what`` names the option."""
    if step_mm < MIN_GRID_STEP_MM:
        raise InputError(f"{what}: the step must be at least {MIN_GRID_STEP_MM:g} mm, got {step_mm:g}")
    if count * count > MAX_GRID_POINTS:
        raise InputError(f"{what}: {count} x {count} = {count * count} cells per orientation exceeds "
                         f"{MAX_GRID_POINTS}; use a larger step")


def _orientations(phi_rad: float | Sequence[float] | np.ndarray) -> np.ndarray:
    try:
        phi = np.atleast_1d(np.asarray(phi_rad, dtype=float))
    except (TypeError, ValueError):
        raise InputError(f"phi_rad must be a number or a sequence of numbers, got {phi_rad!r}") from None
    if phi.ndim != 1 or phi.size == 0:
        raise InputError(f"phi_rad must be a number or a flat, non-empty sequence, got shape {phi.shape}")
    if not np.all(np.isfinite(phi)):
        raise InputError("phi_rad must be finite (no NaN or inf)")
    if np.max(np.abs(phi)) > 4 * math.pi:
        raise InputError(f"phi_rad must be within +-4 pi, got {float(np.max(np.abs(phi))):g} rad")
    phi = np.where(np.abs(phi) < 1e-12, 0.0, phi)      # a sweep's rounding: -1e-17 -> 0
    return sorted_unique(phi)                           # sorted, duplicates removed


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class WorkspaceResult:
    """Workspace of a robot on a grid of platform positions, at one or more orientations.

    Arrays are read-only. ``nphi`` orientations, ``ny`` rows (y), ``nx`` columns (x).

    Attributes
    ----------
    robot : Robot
        The robot analysed.
    x_mm : ndarray, shape (nx,)
        Cell centres along x, mm.
    y_mm : ndarray, shape (ny,)
        Cell centres along y, mm (the same values as ``x_mm``).
    step_mm : float
        Grid spacing, mm; each cell stands for a ``step_mm`` x ``step_mm`` square.
    phi_rad : ndarray, shape (nphi,)
        Platform rotations, rad, sorted ascending, without duplicates.
    margin_mm : ndarray, shape (nphi, ny, nx), float64
        Signed reach margin, mm: the smallest of the three legs' margins
        ``min(l1 + l2 - d_i, d_i - |l1 - l2|)``; positive inside the workspace, negative
        outside by that many mm.
    reachable : ndarray of bool, shape (nphi, ny, nx)
        ``margin_mm > 0``: every leg reaches.
    area_mm2 : ndarray, shape (nphi,)
        Reachable area per orientation, mm**2 (reachable cells times ``step_mm**2``).
    total_area_mm2 : float
        Area of the union over the orientations (the total orientation workspace), mm**2.
    orientation_count : ndarray of int, shape (ny, nx)
        Number of the orientations at which the cell is reachable.
    max_abs_phi_rad : ndarray, shape (ny, nx)
        Largest reachable |phi| per cell, rad; NaN where no orientation reaches.
    phi_min_rad, phi_max_rad : ndarray, shape (ny, nx)
        Smallest and largest reachable phi per cell, rad (NaN where none). The sampled
        orientations between them are all reachable only when ``orientation_count`` equals
        the number of samples in ``[phi_min_rad, phi_max_rad]``: near the workspace's concave
        notches it does not (coursework robot: CP = (0, 125) mm reaches 10..30 deg and -30..-10 deg
        but not -5..5 deg).
    mode : str or None
        Working mode of the type-2 fields, e.g. ``"+++"``; None when not asked for.
    type2_index : ndarray, shape (nphi, ny, nx), or None
        Scale-free type-2 index of ``mode`` (docs/conventions.md); NaN where unreachable. Its
        zero level is the singularity locus.
    type2_min : float or None
        The robot's planning bound on |type-2 index| (``robot.planning.type2_min``).
    type2_sign : int or None
        Sign (+1 or -1) of the singularity-free region reported.
    singularity_free : ndarray of bool, shape (nphi, ny, nx), or None
        Reachable, ``sign(type2_index) == type2_sign`` and ``|type2_index| >= type2_min``.
    singularity_free_area_mm2 : ndarray, shape (nphi,), or None
        Area of ``singularity_free`` per orientation, mm**2.
    """

    robot: Robot
    x_mm: np.ndarray
    y_mm: np.ndarray
    step_mm: float
    phi_rad: np.ndarray
    margin_mm: np.ndarray
    reachable: np.ndarray
    area_mm2: np.ndarray
    total_area_mm2: float
    orientation_count: np.ndarray
    max_abs_phi_rad: np.ndarray
    phi_min_rad: np.ndarray
    phi_max_rad: np.ndarray
    mode: str | None = None
    type2_index: np.ndarray | None = None
    type2_min: float | None = None
    type2_sign: int | None = None
    singularity_free: np.ndarray | None = None
    singularity_free_area_mm2: np.ndarray | None = None

    @property
    def cell_area_mm2(self) -> float:
        """Area one cell stands for, mm**2."""
        return self.step_mm * self.step_mm

    @property
    def grid(self) -> tuple[float, float, float]:
        """``(min_mm, max_mm, step_mm)`` of the grid actually used."""
        return (float(self.x_mm[0]), float(self.x_mm[-1]), self.step_mm)

    @property
    def reachable_any(self) -> np.ndarray:
        """Cells reachable at one orientation at least, shape (ny, nx)."""
        return self.orientation_count > 0

    @property
    def extent_mm(self) -> tuple[float, float, float, float]:
        """``(left, right, bottom, top)`` of the cells' squares, mm (for ``imshow``)."""
        h = 0.5 * self.step_mm
        return (float(self.x_mm[0] - h), float(self.x_mm[-1] + h),
                float(self.y_mm[0] - h), float(self.y_mm[-1] + h))

    def index_of(self, phi_rad: float, tol_rad: float = 1e-6) -> int:
        """Index into the orientation axis of ``phi_rad``.

        Raises
        ------
        InputError
            ``phi_rad`` is not one of the computed orientations (within ``tol_rad``).
        """
        k = int(np.argmin(np.abs(self.phi_rad - phi_rad)))
        if abs(float(self.phi_rad[k]) - phi_rad) > tol_rad:
            have = ", ".join(f"{math.degrees(p):g}" for p in self.phi_rad[:12])
            more = " ..." if self.phi_rad.size > 12 else ""
            raise InputError(f"phi = {math.degrees(phi_rad):g} deg was not computed (have: {have}{more} deg)")
        return k


def _leg_offsets(robot: Robot, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per orientation and leg: ``Rot(phi) b_i - B_i`` and ``e_i = Rot(phi) b_i``, (nphi, 3)."""
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    ex, ey = platform_point(0.0, 0.0, c, s, robot.platform_xy[:, 0], robot.platform_xy[:, 1])
    return ex - robot.base_xy[:, 0], ey - robot.base_xy[:, 1], ex, ey


class _ReachFields(NamedTuple):
    margin: np.ndarray       # (nphi, ny, nx) smallest leg margin, mm
    reachable: np.ndarray    # (nphi, ny, nx) margin > 0
    cells: np.ndarray        # (nphi,) reachable cells per orientation
    counts: np.ndarray       # (ny, nx) orientations reachable
    first: np.ndarray        # (ny, nx) index of the first reachable orientation (0 where none)
    last: np.ndarray         # (ny, nx) index of the last reachable orientation (0 where none)


def _reach_fields(robot: Robot, x: np.ndarray, y: np.ndarray, phi: np.ndarray) -> _ReachFields:
    """The smallest leg margin on the grid and what the orientation map needs of it.

    ``P_i - B_i = (x + ox_i(phi), y + oy_i(phi))``: the squared distance separates into an
    x part (nphi, 3, nx) and a y part (nphi, 3, ny), added by broadcasting per block of
    ``_ROW_BLOCK`` rows (small blocks keep the temporaries in cache, and the counts, the
    first and last reachable orientations and the cells per orientation are updated while a
    block is there). Legs of
    equal link lengths share one evaluation: their smallest margin is ``min(l1 + l2 -
    max d, min d - |l1 - l2|)``, and since the square root and the subtractions are
    monotone in floating point, it equals the smallest of the legs' own margins exactly,
    with two square roots per cell instead of one per leg.
    """
    ox, oy, _, _ = _leg_offsets(robot, phi)
    tx_sq = np.square(x[None, None, :] + ox[:, :, None])
    ty_sq = np.square(y[None, None, :] + oy[:, :, None])
    groups: dict[tuple[float, float], list[int]] = {}
    for i in range(3):
        groups.setdefault((float(robot.l1[i]), float(robot.l2[i])), []).append(i)
    out = np.empty((phi.size, y.size, x.size))
    reachable = np.empty(out.shape, dtype=bool)
    # the narrowest integers that hold an orientation index: the per-block updates are the
    # loop's cheapest passes when their arrays are small
    index_type = np.int16 if phi.size < np.iinfo(np.int16).max else np.int32
    count, first, last = (np.zeros((y.size, x.size), dtype=index_type) for _ in range(3))
    cells = np.zeros(phi.size, dtype=np.intp)
    rows = min(_ROW_BLOCK, y.size)
    hi_b, lo_b, d_b = (np.empty((rows, x.size)) for _ in range(3))
    new_b = np.empty((rows, x.size), dtype=bool)
    for k in range(phi.size):
        for r0 in range(0, y.size, rows):
            r1 = min(r0 + rows, y.size)
            hi, lo, d, blk = hi_b[: r1 - r0], lo_b[: r1 - r0], d_b[: r1 - r0], out[k, r0:r1]
            for g, ((l1, l2), legs) in enumerate(groups.items()):
                # hi and lo: the largest and the smallest d**2 of the group's legs
                np.add(ty_sq[k, legs[0], r0:r1, None], tx_sq[k, legs[0], None, :], out=hi)
                if len(legs) == 1:
                    lo[...] = hi
                for j, i in enumerate(legs[1:]):
                    np.add(ty_sq[k, i, r0:r1, None], tx_sq[k, i, None, :], out=d)
                    np.minimum(hi if j == 0 else lo, d, out=lo)
                    np.maximum(hi, d, out=hi)
                # reach_terms(d) = (l1 + l2 - d, d - |l1 - l2|), in place
                inner_r, outer_r = reach_radii(l1, l2, 0.0)
                np.subtract(outer_r, np.sqrt(hi, out=hi), out=hi)
                np.subtract(np.sqrt(lo, out=lo), inner_r, out=lo)
                np.minimum(hi, lo, out=blk if g == 0 else d)
                if g > 0:
                    np.minimum(blk, d, out=blk)
            r = np.greater(blk, 0.0, out=reachable[k, r0:r1])
            c = count[r0:r1]
            new = np.logical_and(r, c == 0, out=new_b[: r1 - r0])
            np.copyto(first[r0:r1], k, where=new)            # orientations ascending
            np.copyto(last[r0:r1], k, where=r)
            np.add(c, r, out=c)
            cells[k] += np.count_nonzero(r)                   # while the block is in cache
    return _ReachFields(out, reachable, cells, count.astype(np.intp), first, last)


def _type2_field(robot: Robot, x: np.ndarray, y: np.ndarray, phi: np.ndarray, mode: str,
                 reachable: np.ndarray) -> np.ndarray:
    """Type-2 index of ``mode``, shape (nphi, ny, nx); NaN where unreachable."""
    sign = parse_mode(mode)
    ox, oy, ex, ey = _leg_offsets(robot, phi)
    out = np.full((phi.size, y.size, x.size), np.nan)
    for k in range(phi.size):
        u, e = [], []
        for i in range(3):
            tx = x[None, :] + ox[k, i]                      # P_i - B_i, broadcast (ny, nx)
            ty = y[:, None] + oy[k, i]
            tx, ty = np.broadcast_arrays(tx, ty)
            d_sq = tx * tx + ty * ty
            l1, l2 = robot.l1[i], robot.l2[i]
            cpsi = np.clip(elbow_cosine(d_sq, l1, l2), -1.0, 1.0)
            spsi = sign[i] * np.sqrt(1.0 - cpsi * cpsi)
            cx, cy = proximal_direction(tx, ty, cpsi, spsi, l1, l2, np.where(d_sq > 0, d_sq, 1.0))
            dx, dy = tx - l1 * cx, ty - l1 * cy             # P_i - M_i
            norm = np.hypot(dx, dy)
            norm[norm == 0.0] = np.nan
            u.append((dx / norm, dy / norm))
            e.append((ex[k, i], ey[k, i]))
        out[k] = type2_determinant(u, e, robot.platform_rho_mm)
    out[~reachable] = np.nan
    return out


def workspace(robot: Robot, phi_rad: float | Sequence[float] | np.ndarray = 0.0,
              grid: Sequence[float] = SEED_GRID_MM, mode: str | None = None,
              type2_sign: int | None = None) -> WorkspaceResult:
    """Constant-orientation workspaces on a square grid of platform positions.

    Parameters
    ----------
    robot : Robot
    phi_rad : float or sequence of float
        Platform rotation(s), rad. Sorted and de-duplicated in the result.
    grid : (min_mm, max_mm, step_mm)
        Cell centres ``min_mm, min_mm + step_mm, ... <= max_mm`` along both x and y
        (default: the coursework grid's -180 to 180 mm in 1 mm steps).
    mode : str, optional
        Working mode such as ``"+-+"``: also compute the type-2 index and the
        singularity-free region of that mode (about 6x the time of the reach test alone
        over 37 orientations: see the benchmark table).
    type2_sign : {+1, -1}, optional
        Sign of the singularity-free region to report; default: the sign that covers more
        cells with ``|index| >= robot.planning.type2_min`` over all orientations.

    Returns
    -------
    WorkspaceResult

    Raises
    ------
    InputError
        Bad grid (non-finite, step <= 0, min >= max), bad orientations, bad mode, or more
        than ``MAX_CELLS`` cells in total.
    """
    if not isinstance(robot, Robot):
        raise InputError(f"robot must be a Robot, got {type(robot).__name__}")
    x = _grid_axis(grid)
    step = float(grid[2])
    phi = _orientations(phi_rad)
    if mode is not None:
        parse_mode(mode)
    if type2_sign not in (None, 1, -1):
        raise InputError(f"type2_sign must be +1, -1 or None, got {type2_sign!r}")
    cells = phi.size * x.size * x.size
    if cells > MAX_CELLS:
        raise InputError(
            f"{phi.size} orientations x {x.size} x {x.size} cells = {cells} exceeds {MAX_CELLS}; "
            "use a coarser grid or fewer orientations"
        )
    y = x.copy()
    margin, reachable, per_phi, count, first, last = _reach_fields(robot, x, y, phi)
    cell = step * step
    area = per_phi * cell
    anyr = count > 0
    # index phi.size is NaN: the cells that no orientation reaches
    phi_or_nan = np.append(phi, np.nan)
    phi_min = phi_or_nan[np.where(anyr, first, phi.size)]
    phi_max = phi_or_nan[np.where(anyr, last, phi.size)]
    # the largest |phi| of a set of orientations is that of its smallest or its largest
    max_abs = np.maximum(np.abs(phi_min), np.abs(phi_max))

    t2 = free = free_area = None
    t2_min = sgn = None
    if mode is not None:
        t2 = _type2_field(robot, x, y, phi, mode, reachable)
        t2_min = robot.planning.type2_min
        with np.errstate(invalid="ignore"):
            pos = t2 >= t2_min
            neg = t2 <= -t2_min
        sgn = type2_sign if type2_sign is not None else (
            1 if np.count_nonzero(pos) >= np.count_nonzero(neg) else -1)
        free = pos if sgn > 0 else neg
        free_area = _readonly(np.count_nonzero(free, axis=(1, 2)) * cell)
        _readonly(t2)
        _readonly(free)

    return WorkspaceResult(
        robot=robot, x_mm=_readonly(x), y_mm=_readonly(y), step_mm=step, phi_rad=_readonly(phi),
        margin_mm=_readonly(margin), reachable=_readonly(reachable), area_mm2=_readonly(area),
        total_area_mm2=float(np.count_nonzero(anyr) * cell), orientation_count=_readonly(count),
        max_abs_phi_rad=_readonly(max_abs), phi_min_rad=_readonly(phi_min),
        phi_max_rad=_readonly(phi_max), mode=mode, type2_index=t2, type2_min=t2_min,
        type2_sign=sgn, singularity_free=free, singularity_free_area_mm2=free_area,
    )


def orientation_workspace(robot: Robot, phi_range_rad: Sequence[float] = SEED_PHI_RANGE_RAD,
                          grid: Sequence[float] = SEED_GRID_MM, mode: str | None = None,
                          type2_sign: int | None = None) -> WorkspaceResult:
    """Total orientation workspace over a sweep of orientations (the coursework report's figure 3.11).

    Parameters
    ----------
    robot : Robot
    phi_range_rad : (from_rad, to_rad, step_rad)
        Orientation sweep, both ends included; default -90 to 90 deg in 5 deg steps.
    grid, mode, type2_sign
        As for :func:`workspace`.

    Returns
    -------
    WorkspaceResult
        ``total_area_mm2`` is the area reachable at one orientation of the sweep at least;
        ``max_abs_phi_rad``, ``phi_min_rad`` and ``phi_max_rad`` are the orientation map.
    """
    if (isinstance(phi_range_rad, str) or not isinstance(phi_range_rad, Sequence | np.ndarray)
            or len(phi_range_rad) != 3):
        raise InputError(f"phi_range_rad must be (from_rad, to_rad, step_rad), got {phi_range_rad!r}")
    start, stop, step = phi_range_rad
    phi = inclusive_range(start, stop, step, what="orientation range")
    return workspace(robot, phi, grid=grid, mode=mode, type2_sign=type2_sign)


def summary(result: WorkspaceResult) -> dict[str, Any]:
    """JSON-ready summary (mm, mm**2, degrees), the CLI's ``--json`` output.

    Returns
    -------
    dict
        ``{"grid": {"min_mm", "max_mm", "step_mm"}, "orientations": [{"phi_deg",
        "area_mm2", "cells"[, "singularity_free_area_mm2", "singularity_free_cells"]}, ...],
        "total_area_mm2", "total_cells"[, "mode", "type2_min", "type2_sign"]}``.
    """
    cell = result.cell_area_mm2
    lo, hi, step = result.grid
    orients = []
    for k, phi in enumerate(result.phi_rad):
        cells = int(round(float(result.area_mm2[k]) / cell))
        o: dict[str, Any] = {"phi_deg": round(math.degrees(float(phi)), 9),
                             "area_mm2": float(result.area_mm2[k]), "cells": cells}
        if result.singularity_free_area_mm2 is not None:
            fa = float(result.singularity_free_area_mm2[k])
            o["singularity_free_area_mm2"] = fa
            o["singularity_free_cells"] = int(round(fa / cell))
        orients.append(o)
    out: dict[str, Any] = {
        "grid": {"min_mm": lo, "max_mm": hi, "step_mm": step},
        "orientations": orients,
        "total_area_mm2": result.total_area_mm2,
        "total_cells": int(np.count_nonzero(result.reachable_any)),
    }
    if result.mode is not None:
        out["mode"] = result.mode
        out["type2_min"] = result.type2_min
        out["type2_sign"] = result.type2_sign
    return out
