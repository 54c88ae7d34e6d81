"""Workspace figures: one orientation, several overlaid (the coursework report's figure 3.2), the orientation
map (figure 3.11), and the reach-margin and type-2 heat maps with the singularity loci.

Every function takes ``ax=None`` (a new headless figure) or an existing axes to draw on,
returns the figure and never calls show(). :func:`plot_orientation` is also the backdrop
the planner's path plot draws under a path: it puts everything below ``zorder`` 1.

Units on the axes: mm; orientations are labelled in degrees.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import InputError
from ..robot import Robot
from ..workspace_analysis import (
    SEED_GRID_MM,
    SEED_PHI_RANGE_RAD,
    WorkspaceResult,
    orientation_workspace,
    workspace,
)
from .figures import new_axes

#: Fields :func:`plot_orientation` can draw.
FIELDS = ("reachable", "margin", "type2")

REACH_FILL = "#c6dbef"     # light blue: reachable
_REACH_EDGE = "#08306b"     # dark blue: workspace boundary
FREE_FILL = "#a1d99b"      # light green: singularity-free for the mode
_FREE_EDGE = "#00441b"
LOCUS_COLOR = "#d62728"          # red: type-2 singularity locus


# ---------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------
def _result_for(source: WorkspaceResult | Robot, phi_rad: float, mode: str | None,
                grid: Sequence[float]) -> tuple[WorkspaceResult, int]:
    """A result that holds ``phi_rad`` (and the type-2 field of ``mode``), and its index."""
    if isinstance(source, Robot):
        res = workspace(source, phi_rad, grid=grid, mode=mode)
        return res, 0
    if not isinstance(source, WorkspaceResult):
        raise InputError(f"expected a WorkspaceResult or a Robot, got {type(source).__name__}")
    if mode is not None and source.mode != mode:
        res = workspace(source.robot, phi_rad, grid=source.grid, mode=mode)
        return res, 0
    return source, source.index_of(phi_rad)


def _deg(phi_rad: float) -> str:
    v = math.degrees(phi_rad)
    return f"{v:.0f}" if abs(v - round(v)) < 1e-6 else f"{v:.2f}"


def _finish(ax: Any, res: WorkspaceResult, title: str, show_base: bool) -> None:
    if show_base:
        draw_base(ax, res.robot)
    ax.set_aspect("equal")
    ax.margins(0.07)
    ax.autoscale_view()
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    if not ax.get_title():
        ax.set_title(title, fontsize=10)


def _legend(ax: Any, handles: list[Any]) -> Any:
    """Legend under the axes, so it never hides the workspace or the base."""
    return ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.11),
                     ncol=2 if len(handles) > 1 else 1, fontsize=8, frameon=False)


def _mask(a: np.ndarray) -> Any:
    return np.ma.masked_invalid(a)


def draw_base(ax: Any, robot: Robot, *, zorder: float = 0.9) -> list[Any]:
    """Draw the base triangle and the active joints B1..B3 (labelled) on ``ax``.

    Returns
    -------
    list of the matplotlib artists drawn.
    """
    b = robot.base_xy
    loop = np.vstack([b, b[:1]])
    arts: list[Any] = []
    arts += ax.plot(loop[:, 0], loop[:, 1], ls="--", lw=0.8, color="0.45", zorder=zorder,
                    label="_base triangle")
    arts += ax.plot(b[:, 0], b[:, 1], ls="none", marker="s", ms=7, mfc="0.2", mec="k",
                    zorder=zorder + 0.05, label="_base joints")
    c = b.mean(axis=0)
    for i, p in enumerate(b):
        right = p[0] >= c[0]
        arts.append(ax.annotate(f"B{i + 1}", xy=(p[0], p[1]), xytext=(8.0 if right else -8.0, 0.0),
                                textcoords="offset points", ha="left" if right else "right", va="center",
                                fontsize=9, fontweight="bold", zorder=zorder + 0.05))
    arts += ax.plot([c[0]], [c[1]], marker="+", ms=9, color="0.3", ls="none", zorder=zorder,
                    label="_base centre")
    return arts


# ---------------------------------------------------------------------------------------
# one orientation (also the planner's backdrop)
# ---------------------------------------------------------------------------------------
def plot_orientation(source: WorkspaceResult | Robot, phi_rad: float = 0.0, *, ax: Any = None,
                     mode: str | None = None, field: str = "reachable",
                     grid: Sequence[float] = SEED_GRID_MM, show_base: bool = True,
                     colorbar: bool = True, legend: bool = True, zorder: float = 0.0,
                     alpha: float = 1.0) -> Any:
    """The workspace at one orientation: reachable region, margin field or type-2 field.

    This is the backdrop for path plots: everything is drawn at ``zorder`` (default 0, below
    lines and markers), the axes limits cover the grid (and the base when ``show_base``),
    and an existing title is kept.

    Parameters
    ----------
    source : WorkspaceResult or Robot
        A computed result that holds ``phi_rad``, or a robot (computed here on ``grid``).
    phi_rad : float
        Platform rotation, rad.
    ax : matplotlib Axes, optional
        Draw on it; default: a new headless figure.
    mode : str, optional
        Working mode. With ``field="reachable"`` it adds the singularity-free region
        (green) and the type-2 singularity loci (red); ``field="type2"`` needs it (or a
        result computed with a mode).
    field : {"reachable", "margin", "type2"}
        ``"reachable"``: the region filled, its boundary outlined. ``"margin"``: heat map of
        the reach margin (mm) with the boundary (0 mm) and the planning margin contours.
        ``"type2"``: heat map of the type-2 index with the loci (index = 0) and the
        ``+-type2_min`` contours.
    grid : (min_mm, max_mm, step_mm)
        Grid when ``source`` is a robot.
    show_base : bool
        Draw the base triangle and B1..B3.
    colorbar : bool
        Add a colour bar for the heat maps.
    legend : bool
        Add a legend under the axes (a path plot with its own legend passes False).
    zorder, alpha : float
        Drawing order and opacity of the fields.

    Returns
    -------
    matplotlib Figure

    Raises
    ------
    InputError
        Unknown field, ``phi_rad`` not in the result, or ``field="type2"`` without a mode.
    """
    if field not in FIELDS:
        raise InputError(f"field must be one of {', '.join(FIELDS)}, got {field!r}")
    if field == "type2" and mode is None:
        mode = source.mode if isinstance(source, WorkspaceResult) else None
        if mode is None:
            raise InputError("field='type2' needs a working mode (mode='+++' etc.)")
    res, k = _result_for(source, phi_rad, mode, grid)
    fig, ax = new_axes(ax, figsize=(6.4, 5.6))
    if field == "margin":
        handles = _draw_margin(fig, ax, res, k, colorbar, zorder, alpha)
        title = f"Reach margin, phi = {_deg(res.phi_rad[k])} deg"
    elif field == "type2":
        handles = _draw_type2(fig, ax, res, k, colorbar, zorder, alpha)
        title = f"Type-2 index, mode {res.mode}, phi = {_deg(res.phi_rad[k])} deg"
    else:
        handles = _draw_reachable(ax, res, k, mode is not None, zorder, alpha)
        title = f"Workspace, phi = {_deg(res.phi_rad[k])} deg: {res.area_mm2[k]:,.0f} mm²"
        if mode is not None and res.singularity_free_area_mm2 is not None:
            title += f"\nsingularity-free ({res.mode}): {res.singularity_free_area_mm2[k]:,.0f} mm²"
    if legend and handles:
        _legend(ax, handles)
    _finish(ax, res, title, show_base)
    return fig


def _draw_reachable(ax: Any, res: WorkspaceResult, k: int, with_mode: bool, zorder: float,
                    alpha: float) -> list[Any]:
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    x, y = res.x_mm, res.y_mm
    reach = np.where(res.reachable[k], 1.0, np.nan)
    ax.imshow(_mask(reach), extent=res.extent_mm, origin="lower", cmap=ListedColormap([REACH_FILL]),
              vmin=0, vmax=1, interpolation="nearest", zorder=zorder, alpha=alpha)
    handles: list[Any] = [Patch(fc=REACH_FILL, ec=_REACH_EDGE, label="reachable")]
    if with_mode and res.singularity_free is not None and res.type2_index is not None:
        free = np.where(res.singularity_free[k], 1.0, np.nan)
        ax.imshow(_mask(free), extent=res.extent_mm, origin="lower", cmap=ListedColormap([FREE_FILL]),
                  vmin=0, vmax=1, interpolation="nearest", zorder=zorder + 0.01, alpha=alpha)
        t2 = res.type2_index[k]
        if np.nanmin(t2) < 0 < np.nanmax(t2):
            ax.contour(x, y, _mask(t2), levels=[0.0], colors=LOCUS_COLOR, linewidths=1.4,
                       zorder=zorder + 0.03)
        sign = "+" if (res.type2_sign or 1) > 0 else "-"
        handles.append(Patch(fc=FREE_FILL, ec=_FREE_EDGE,
                             label=f"singularity-free ({res.mode}, {sign}, |index| ≥ {res.type2_min:g})"))
        handles.append(Line2D([], [], color=LOCUS_COLOR, lw=1.4, label="type-2 singularity (index = 0)"))
    if np.any(res.reachable[k]):
        ax.contour(x, y, res.margin_mm[k], levels=[0.0], colors=_REACH_EDGE, linewidths=1.2,
                   zorder=zorder + 0.02)
    return handles


def _draw_margin(fig: Any, ax: Any, res: WorkspaceResult, k: int, colorbar: bool, zorder: float,
                 alpha: float) -> list[Any]:
    from matplotlib.lines import Line2D

    x, y = res.x_mm, res.y_mm
    m = np.where(res.reachable[k], res.margin_mm[k], np.nan)
    im = ax.imshow(_mask(m), extent=res.extent_mm, origin="lower", cmap="viridis", vmin=0.0,
                   interpolation="nearest", zorder=zorder, alpha=alpha)
    if colorbar:
        fig.colorbar(im, ax=ax, shrink=0.85, label="reach margin (mm), smallest leg")
    handles = []
    if np.any(res.reachable[k]):
        ax.contour(x, y, res.margin_mm[k], levels=[0.0], colors="k", linewidths=1.2, zorder=zorder + 0.02)
        handles.append(Line2D([], [], color="k", lw=1.2, label="boundary (margin 0 mm)"))
        req = res.robot.planning.reach_margin_mm
        if req > 0 and np.nanmax(m) > req:
            ax.contour(x, y, res.margin_mm[k], levels=[req], colors="#ff4500", linewidths=1.0,
                       linestyles="--", zorder=zorder + 0.02)
            handles.append(Line2D([], [], color="#ff4500", lw=1.0, ls="--",
                                  label=f"planning margin ({req:g} mm)"))
    return handles


def _draw_type2(fig: Any, ax: Any, res: WorkspaceResult, k: int, colorbar: bool, zorder: float,
                alpha: float) -> list[Any]:
    from matplotlib.lines import Line2D

    if res.type2_index is None or res.singularity_free is None:
        raise InputError("the type-2 field needs a result computed with a working mode")
    x, y = res.x_mm, res.y_mm
    t2 = res.type2_index[k]
    finite = np.isfinite(t2)
    lim = float(np.max(np.abs(t2[finite]))) if np.any(finite) else 1.0
    im = ax.imshow(_mask(t2), extent=res.extent_mm, origin="lower", cmap="RdBu_r", vmin=-lim, vmax=lim,
                   interpolation="nearest", zorder=zorder, alpha=alpha)
    if colorbar:
        fig.colorbar(im, ax=ax, shrink=0.85, label=f"type-2 index, mode {res.mode}")
    handles = []
    if np.any(res.reachable[k]):
        ax.contour(x, y, res.margin_mm[k], levels=[0.0], colors="0.3", linewidths=1.0, zorder=zorder + 0.02)
        handles.append(Line2D([], [], color="0.3", lw=1.0, label="reach boundary"))
    tmin = res.type2_min or 0.0
    if np.any(finite) and np.nanmin(t2) < 0 < np.nanmax(t2):
        ax.contour(x, y, _mask(t2), levels=[0.0], colors="k", linewidths=1.6, zorder=zorder + 0.03)
        handles.append(Line2D([], [], color="k", lw=1.6, label="type-2 singularity (index = 0)"))
    lv = [v for v in (-tmin, tmin) if np.any(finite) and np.nanmin(t2) < v < np.nanmax(t2)]
    if lv:
        ax.contour(x, y, _mask(t2), levels=lv, colors="k", linewidths=0.8, linestyles="--",
                   zorder=zorder + 0.03)
        handles.append(Line2D([], [], color="k", lw=0.8, ls="--", label=f"|index| = {tmin:g}"))
    free = res.singularity_free[k]
    if np.any(free):
        ax.contour(x, y, free.astype(float), levels=[0.5], colors=_FREE_EDGE, linewidths=1.8,
                   zorder=zorder + 0.04)
        sign = "+" if (res.type2_sign or 1) > 0 else "-"
        handles.append(Line2D([], [], color=_FREE_EDGE, lw=1.8,
                              label=f"singularity-free ({sign}): {res.singularity_free_area_mm2[k]:,.0f} mm²"  # type: ignore[index]
                              ))
    return handles


def plot_margin(source: WorkspaceResult | Robot, phi_rad: float = 0.0, *, ax: Any = None,
                grid: Sequence[float] = SEED_GRID_MM, show_base: bool = True) -> Any:
    """Heat map of the reach margin (mm) at one orientation, boundary contour at 0 mm.

    Same as ``plot_orientation(source, phi_rad, field="margin")``; returns the figure.
    """
    return plot_orientation(source, phi_rad, ax=ax, field="margin", grid=grid, show_base=show_base)


def plot_type2(source: WorkspaceResult | Robot, phi_rad: float = 0.0, *, ax: Any = None,
               mode: str | None = None, grid: Sequence[float] = SEED_GRID_MM,
               show_base: bool = True) -> Any:
    """Heat map of the type-2 index of a working mode at one orientation, with the
    singularity loci (index = 0), the ``+-type2_min`` contours and the outline of the
    singularity-free region. Same as ``plot_orientation(..., field="type2")``."""
    return plot_orientation(source, phi_rad, ax=ax, mode=mode, field="type2", grid=grid,
                            show_base=show_base)


# ---------------------------------------------------------------------------------------
# several orientations
# ---------------------------------------------------------------------------------------
def plot_orientations(source: WorkspaceResult | Robot, phi_rad: Sequence[float] | None = None, *,
                      ax: Any = None, grid: Sequence[float] = SEED_GRID_MM,
                      show_base: bool = True) -> Any:
    """Several constant-orientation workspaces overlaid (the coursework report's figure 3.2).

    Up to 10 orientations are filled translucently in distinct colours with a legend
    (orientation and area); more are drawn as boundaries coloured by phi with a colour bar.

    Parameters
    ----------
    source : WorkspaceResult or Robot
    phi_rad : sequence of float, optional
        Orientations to draw, rad; default: all of the result's (a robot needs them).
    ax, grid, show_base
        As for :func:`plot_orientation`.

    Returns
    -------
    matplotlib Figure
    """
    if isinstance(source, Robot):
        if phi_rad is None:
            raise InputError("plot_orientations of a robot needs phi_rad (a sequence of angles)")
        res = workspace(source, phi_rad, grid=grid)
    elif isinstance(source, WorkspaceResult):
        res = source
    else:
        raise InputError(f"expected a WorkspaceResult or a Robot, got {type(source).__name__}")
    ks = list(range(res.phi_rad.size)) if phi_rad is None else [res.index_of(p) for p in phi_rad]
    ks = sorted(set(ks), key=lambda k: -res.area_mm2[k])          # largest first, underneath
    fig, ax = new_axes(ax, figsize=(6.4, 5.6))
    import matplotlib as mpl
    from matplotlib.patches import Patch

    x, y = res.x_mm, res.y_mm
    if len(ks) <= 10:
        colours = [mpl.colormaps["tab10"](n) for n in range(10)]
        handles = []
        for n, k in enumerate(sorted(ks, key=lambda k: res.phi_rad[k])):
            c = colours[n % 10]
            if np.any(res.reachable[k]):
                ax.contourf(x, y, res.margin_mm[k], levels=[0.0, np.inf], colors=[c], alpha=0.3,
                            zorder=0.1 + 0.01 * n)
                ax.contour(x, y, res.margin_mm[k], levels=[0.0], colors=[c], linewidths=1.4,
                           zorder=0.5)
            handles.append(Patch(fc=(*c[:3], 0.3), ec=c,
                                 label=f"phi = {_deg(res.phi_rad[k])} deg: {res.area_mm2[k]:,.0f} mm²"))
        _legend(ax, handles)
    else:
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        phis = np.degrees(res.phi_rad[ks])
        norm = Normalize(float(phis.min()), float(phis.max()))
        cmap = mpl.colormaps["viridis"]
        for k in ks:
            if np.any(res.reachable[k]):
                ax.contour(x, y, res.margin_mm[k], levels=[0.0],
                           colors=[cmap(norm(math.degrees(res.phi_rad[k])))], linewidths=1.0, zorder=0.5)
        fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, shrink=0.85, label="phi (deg)")
    title = f"Workspaces at {len(ks)} orientations"
    if len(ks) == res.phi_rad.size:
        title += f", union {res.total_area_mm2:,.0f} mm²"
    _finish(ax, res, title, show_base)
    return fig


def plot_orientation_map(source: WorkspaceResult | Robot, *, ax: Any = None,
                         grid: Sequence[float] = SEED_GRID_MM,
                         phi_range_rad: Sequence[float] = SEED_PHI_RANGE_RAD,
                         show_base: bool = True, colorbar: bool = True) -> Any:
    """Total orientation workspace: per cell the largest reachable |phi| (the coursework report's
    figure 3.11), with a colour bar in degrees and the phi = 0 boundary for reference.

    Parameters
    ----------
    source : WorkspaceResult or Robot
        A result over several orientations, or a robot (computed here over
        ``phi_range_rad`` on ``grid``).
    ax, grid, show_base, colorbar
        As for :func:`plot_orientation`.
    phi_range_rad : (from_rad, to_rad, step_rad)
        Sweep when ``source`` is a robot; default -90 to 90 deg in 5 deg steps.

    Returns
    -------
    matplotlib Figure
    """
    if isinstance(source, Robot):
        res = orientation_workspace(source, phi_range_rad, grid=grid)
    elif isinstance(source, WorkspaceResult):
        res = source
    else:
        raise InputError(f"expected a WorkspaceResult or a Robot, got {type(source).__name__}")
    import matplotlib as mpl
    from matplotlib.colors import BoundaryNorm
    from matplotlib.lines import Line2D

    fig, ax = new_axes(ax, figsize=(6.4, 5.6))
    x, y = res.x_mm, res.y_mm
    levels = np.unique(np.round(np.abs(np.degrees(res.phi_rad)), 6))
    if levels.size > 1:         # one colour per sampled |phi|, boundaries half-way between
        mid = 0.5 * (levels[1:] + levels[:-1])
        bounds = np.concatenate([[2 * levels[0] - mid[0]], mid, [2 * levels[-1] - mid[-1]]])
    else:
        bounds = np.array([levels[0] - 0.5, levels[0] + 0.5])
    cmap = mpl.colormaps["viridis"].resampled(bounds.size - 1)
    im = ax.imshow(_mask(np.degrees(res.max_abs_phi_rad)), extent=res.extent_mm, origin="lower",
                   cmap=cmap, norm=BoundaryNorm(bounds, cmap.N), interpolation="nearest", zorder=0)
    if colorbar:
        cb = fig.colorbar(im, ax=ax, shrink=0.85, label="largest reachable |phi| (deg)")
        cb.set_ticks(levels[:: max(1, int(math.ceil(levels.size / 10)))])
    handles = []
    anyr = res.reachable_any
    if np.any(anyr):
        union_margin = np.max(res.margin_mm, axis=0)          # > 0 where some phi reaches
        ax.contour(x, y, union_margin, levels=[0.0], colors="k", linewidths=1.0, zorder=0.5)
        handles.append(Line2D([], [], color="k", lw=1.0, label="union of orientations"))
    k0 = int(np.argmin(np.abs(res.phi_rad)))
    if abs(res.phi_rad[k0]) < 1e-9 and np.any(res.reachable[k0]):
        ax.contour(x, y, res.margin_mm[k0], levels=[0.0], colors="#ff4500", linewidths=1.2,
                   linestyles="--", zorder=0.5)
        handles.append(Line2D([], [], color="#ff4500", lw=1.2, ls="--", label="phi = 0 deg"))
    if handles:
        _legend(ax, handles)
    lo, hi = np.degrees(res.phi_rad[0]), np.degrees(res.phi_rad[-1])
    step = np.degrees(np.min(np.diff(res.phi_rad))) if res.phi_rad.size > 1 else 0.0
    _finish(ax, res, f"Orientation map, phi {lo:g}..{hi:g} deg (step {step:g}): "
                     f"{res.total_area_mm2:,.0f} mm²", show_base)
    return fig
