"""Figures of a needle insertion task and of a session.

* :func:`plot_insertion_path`: the body, the skin segment (or entry point), keep-out circles
  (with their clearance rings) and polygons, the needle line (standoff dashed, shaft solid),
  entry and target, the platform-centre path coloured by phase, the robot at the start and
  at the final pose, and its collision shapes (link capsules, platform, needle holder and
  shaft) at the closest approach with the closest distance marked; the runner-up entry only
  when it is feasible. A full view of the robot and a close-up of the needle.
* :func:`plot_insertion_joints`, :func:`plot_insertion_margins`: the joint profiles and the
  margins over time of :mod:`needleplan.plots.trajectory`, with the phases shaded.
* :func:`plot_session`: a session's targets, entries and needle lines in their order over
  the body, with the platform centre's path.

Every function takes ``ax=``/``fig=`` or draws on a new headless figure, returns the figure
and never calls ``show()``; matplotlib is imported lazily. Units on the axes: mm, s, deg.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .figures import new_axes

if TYPE_CHECKING:
    from ..needle import InsertionResult
    from ..needle.session import SessionResult
    from ..samples import Samples

#: Colour of each phase (path lines and the time shading).
PHASE_COLORS = {"approach": "tab:blue", "insert": "tab:red", "dwell": "tab:orange", "retract": "tab:green"}
#: Line widths of the phases (the retraction runs over the insertion: drawn thinner, on top).
_PHASE_WIDTH = {"approach": 2.0, "insert": 5.0, "dwell": 2.0, "retract": 2.2}
SKIN_COLOR = "#8c510a"
BODY_COLOR = "#f6d7b0"
KEEP_OUT_COLOR = "#d62728"
CLOSE_COLOR = "#1b9e77"
START_COLOR, FINAL_COLOR = "tab:blue", "tab:purple"
PATH_RATE_HZ = 50.0     # sampling of the drawn platform-centre curves, Hz
PROFILE_RATE_HZ = 200.0  # sampling of the joint and margin profiles over the task, Hz


def capsule_outline(a: np.ndarray, b: np.ndarray, r: float, n: int = 16) -> np.ndarray:
    """The outline of a capsule (segment a-b swept by a disc of radius r), shape (2 n + 2, 2), mm."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    ang = math.atan2(d[1], d[0]) if np.hypot(*d) > 1e-12 else 0.0
    t1 = ang + np.linspace(-np.pi / 2, np.pi / 2, n + 1)
    t2 = ang + np.linspace(np.pi / 2, 3 * np.pi / 2, n + 1)
    return np.concatenate([np.asarray(b) + r * np.stack([np.cos(t1), np.sin(t1)], -1),
                           np.asarray(a) + r * np.stack([np.cos(t2), np.sin(t2)], -1)])


def draw_obstacles(ax: Any, scene: Any, clearance_mm: float) -> list[Any]:
    """The body and the keep-outs (circles with their clearance rings, polygons) on ``ax``;
    returns the legend handles."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch
    from matplotlib.patches import Polygon as MplPolygon

    from ..collision import KeepOut

    handles: list[Any] = []
    if scene.body is not None:
        ax.add_patch(MplPolygon(scene.body.xy, closed=True, fc=BODY_COLOR, ec=SKIN_COLOR, lw=1.2, alpha=0.8, zorder=1))
        handles.append(Patch(fc=BODY_COLOR, ec=SKIN_COLOR, label="body (its boundary is the skin)"))
    circles = polygons = 0
    for i, c in enumerate(scene.keep_outs):
        if isinstance(c, KeepOut):
            circles += 1
            ax.add_patch(Circle(c.centre_mm, c.radius_mm, fc=KEEP_OUT_COLOR, ec=KEEP_OUT_COLOR, alpha=0.35, zorder=5))
            ax.add_patch(Circle(c.centre_mm, c.radius_mm + clearance_mm, fc="none", ec=KEEP_OUT_COLOR, ls="--",
                                lw=1.0, zorder=5))
            where = c.centre_mm
        else:
            polygons += 1
            ax.add_patch(MplPolygon(c.xy, closed=True, fc=KEEP_OUT_COLOR, ec=KEEP_OUT_COLOR, alpha=0.3, hatch="//",
                                    zorder=5))
            where = tuple(c.xy.mean(axis=0))
        ax.annotate(f"K{i + 1}", where, ha="center", va="center", fontsize=7, zorder=6)
    if circles:
        handles += [Patch(fc=KEEP_OUT_COLOR, alpha=0.35, label="keep-out circle"),
                    Line2D([], [], color=KEEP_OUT_COLOR, ls="--", lw=1.0, label=f"shaft clearance {clearance_mm:g} mm")]
    if polygons:
        handles.append(Patch(fc=KEEP_OUT_COLOR, alpha=0.3, hatch="//", label="keep-out polygon"))
    return handles


def draw_shapes(ax: Any, robot: Any, pose: Any, mode: str, color: str = CLOSE_COLOR, alpha: float = 0.25) -> None:
    """The robot's collision shapes at ``pose``: link capsules, the platform, the needle holder's
    disc and the shaft (:mod:`needleplan.collision.parts`)."""
    from matplotlib.patches import Circle
    from matplotlib.patches import Polygon as MplPolygon

    from ..collision.parts import HOLDER, PLATFORM, SHAFT, part_cores

    cores = part_cores(robot, np.asarray(pose, dtype=float)[None], mode)[0]
    r = robot.collision.link_radius_mm
    for i in range(6):
        ax.add_patch(MplPolygon(capsule_outline(cores[i, 0], cores[i, 1], r), closed=True, fc=color, ec=color,
                                alpha=alpha, lw=0.8, zorder=7))
    ax.add_patch(MplPolygon(cores[PLATFORM], closed=True, fc=color, ec=color, alpha=alpha, lw=0.8, zorder=7))
    ax.add_patch(Circle(cores[HOLDER, 0], robot.needle.holder_clearance_mm, fc=color, ec=color, alpha=alpha, lw=0.8,
                        zorder=7))
    ax.plot(cores[SHAFT, :2, 0], cores[SHAFT, :2, 1], color=color, lw=1.6, zorder=7.5)


def _draw_scene(ax: Any, res: InsertionResult, s: Samples, *, robots: bool) -> list[Any]:
    """Everything but the backdrop on one axes; returns the legend handles."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from ..needle import tip_position
    from .robot import draw_robot

    handles: list[Any] = []
    robot = res.robot
    if robots:
        draw_robot(robot, res.start, ax=ax, modes=res.mode, color=START_COLOR, alpha=0.55, draw_base=True,
                   legend=False, title="", label="robot at start")
        draw_robot(robot, res.final_pose, ax=ax, modes=res.mode, color=FINAL_COLOR, alpha=0.8, draw_base=False,
                   legend=False, title="", label="robot at the target")
        handles += [Line2D([], [], color=START_COLOR, lw=2, alpha=0.55, label="robot at start"),
                    Line2D([], [], color=FINAL_COLOR, lw=2, label=f"robot at the target (mode {res.mode})")]
    handles += draw_obstacles(ax, res.scene, res.clearance_mm)
    seg = res.entry_choice.segment_mm
    if seg is not None:
        ax.plot(seg[:, 0], seg[:, 1], color=SKIN_COLOR, lw=4, solid_capstyle="round", zorder=6)
        handles.append(Line2D([], [], color=SKIN_COLOR, lw=4, label="accessible skin (entry segment)"))
    ru = res.entry_choice.runner_up
    if ru is not None and ru.feasible:
        ax.plot([ru.entry_mm[0]], [ru.entry_mm[1]], ls="none", marker="D", ms=7, mfc="white", mec=SKIN_COLOR,
                mew=1.5, zorder=9)
        handles.append(Line2D([], [], ls="none", marker="D", mfc="white", mec=SKIN_COLOR,
                              label=f"runner-up entry (margin {ru.margin_mm:.1f} mm)"))
    c = res.closest
    if c is not None:
        draw_shapes(ax, robot, c.pose.as_array(), res.mode)
        a, b = c.part_point_mm, c.obstacle_point_mm
        ax.plot([a[0], b[0]], [a[1], b[1]], color=CLOSE_COLOR, lw=1.5, marker="o", ms=3, zorder=11)
        handles += [Patch(fc=CLOSE_COLOR, alpha=0.25, label=f"robot's shapes at the closest approach (t = "
                                                            f"{c.time_s:.2f} s, {c.phase})"),
                    Line2D([], [], color=CLOSE_COLOR, lw=1.5, marker="o", ms=3,
                           label=f"closest: {c.part} to {c.obstacle.split(' (')[0]}, {c.distance_mm:.1f} mm")]
    e, t, d = res.entry_mm, res.target_mm, res.direction
    pre_tip = e - res.standoff_mm * d
    ax.plot([pre_tip[0], e[0]], [pre_tip[1], e[1]], color="black", lw=1.0, ls="--", zorder=9)
    ax.plot([e[0], t[0]], [e[1], t[1]], color="black", lw=1.2, zorder=9)
    handles.append(Line2D([], [], color="black", lw=1.2,
                          label=f"needle line, depth {res.depth_mm:.1f} mm (standoff {res.standoff_mm:g} mm dashed)"))
    q = np.asarray(s.poses, dtype=float)
    phase = s.extra["phase"]
    tip = tip_position(robot, q)
    for name, col in PHASE_COLORS.items():
        k = np.flatnonzero(phase == name)
        if k.size == 0 or name == "dwell":
            continue
        k = np.concatenate([[max(k[0] - 1, 0)], k])           # join to the previous phase
        lw = _PHASE_WIDTH[name]
        ls = "--" if name == "retract" else "-"
        ax.plot(q[k, 0], q[k, 1], color=col, lw=lw, ls=ls, zorder=9.5 if name == "retract" else 8,
                solid_capstyle="butt")
        handles.append(Line2D([], [], color=col, lw=lw, ls=ls, label=f"platform centre: {name}"))
    if np.max(np.abs(np.asarray(robot.needle.tip_mm))) > 0:
        ax.plot(tip[:, 0], tip[:, 1], color="0.3", lw=1.0, ls=":", zorder=8)
        handles.append(Line2D([], [], color="0.3", lw=1.0, ls=":", label="needle tip"))
    ax.plot([e[0]], [e[1]], ls="none", marker="o", ms=9, mfc="white", mec="black", mew=2, zorder=10)
    ax.plot([t[0]], [t[1]], ls="none", marker="*", ms=16, mfc="gold", mec="black", zorder=10)
    ax.plot([res.start.x_mm], [res.start.y_mm], ls="none", marker="s", ms=7, mfc=START_COLOR, mec="black", zorder=10)
    handles += [Line2D([], [], ls="none", marker="o", mfc="white", mec="black", mew=2,
                       label=f"entry ({e[0]:.1f}, {e[1]:.1f}) mm"),
                Line2D([], [], ls="none", marker="*", ms=12, mfc="gold", mec="black",
                       label=f"target ({t[0]:.1f}, {t[1]:.1f}) mm"),
                Line2D([], [], ls="none", marker="s", mfc=START_COLOR, mec="black",
                       label=f"start ({res.start.x_mm:.0f}, {res.start.y_mm:.0f}, {res.start.phi_deg:.0f} deg)")]
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    return handles


def plot_insertion_path(result: InsertionResult, ax: Any = None, *, backdrop: bool = True,
                        grid: tuple[float, float, float] = (-180.0, 180.0, 2.0), rate_hz: float = PATH_RATE_HZ,
                        title: str | None = None) -> Any:
    """The insertion over the workspace at the insertion's rotation.

    With ``ax=None`` the figure has two panels: the whole robot (workspace backdrop, robot
    at the start and at the target) and a close-up of the needle region. With an ``ax`` the
    full view is drawn on it.

    Parameters
    ----------
    result : InsertionResult
    ax : matplotlib Axes, optional
    backdrop : bool
        Draw the reachable region at the insertion's rotation (light blue).
    grid : (min_mm, max_mm, step_mm)
        Grid of the backdrop.
    rate_hz : float
        Sampling rate of the drawn path, Hz.
    title : str, optional

    Returns
    -------
    matplotlib Figure
    """
    from matplotlib.patches import Patch

    from ..collision import KeepOut
    from .workspace import REACH_FILL, plot_orientation

    s = result.samples(rate_hz)
    phi = float(result.final_pose.phi_rad)
    if ax is None:
        fig, axes = new_axes(None, nrows=1, ncols=2, figsize=(14.0, 7.4), layout="constrained")
        full, zoom = axes
    else:
        fig, full = new_axes(ax)
        zoom = None
    handles: list[Any] = []
    if backdrop:
        plot_orientation(result.robot, phi_rad=phi, ax=full, grid=grid, legend=False, colorbar=False,
                         show_base=False, zorder=0.0, alpha=0.7)
        handles.append(Patch(fc=REACH_FILL, label=f"reachable at phi = {math.degrees(phi):.1f} deg"))
    handles += _draw_scene(full, result, s, robots=True)
    head = title if title is not None else (
        f"Needle insertion, mode {result.mode}, {result.duration_s:.2f} s "
        f"({', '.join(f'{k} {v:.2f} s' for k, v in result.phase_durations_s.items())})")
    full.set_title(head if zoom is None else "whole robot", fontsize=10)
    if zoom is not None:
        _draw_scene(zoom, result, s, robots=False)
        pts = [result.entry_mm, result.target_mm, result.entry_mm - result.standoff_mm * result.direction]
        if result.closest is not None:
            pts += [result.closest.part_point_mm, result.closest.obstacle_point_mm]
        pts += [np.asarray(c.centre_mm) + r * np.array([sx, sy]) for c in result.avoid if isinstance(c, KeepOut)
                for r in (c.radius_mm + result.clearance_mm,) for sx in (-1, 1) for sy in (-1, 1)]
        pts += [p for c in result.avoid if not isinstance(c, KeepOut) for p in c.xy]
        if result.entry_choice.segment_mm is not None:
            pts += list(result.entry_choice.segment_mm)
        pts_a = np.array(pts)
        lo, hi = pts_a.min(axis=0), pts_a.max(axis=0)
        pad = 0.15 * float(np.max(hi - lo)) + 5.0
        zoom.set_xlim(lo[0] - pad, hi[0] + pad)
        zoom.set_ylim(lo[1] - pad, hi[1] + pad)
        zoom.grid(True, alpha=0.3)
        zoom.set_title("close-up of the needle", fontsize=10)
        fig.suptitle(head, fontsize=11)
        fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    else:
        full.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, fontsize=8,
                    frameon=False)
    return fig


def shade_phases(fig: Any, samples: Samples) -> None:
    """Shade the phases of an insertion (``samples.extra["phase"]``) on every axes of ``fig``."""
    phase = samples.extra.get("phase")
    if phase is None:
        return
    t = np.asarray(samples.t_s, dtype=float)
    spans = []
    for name in PHASE_COLORS:
        k = np.flatnonzero(phase == name)
        if k.size:
            spans.append((name, t[max(k[0] - 1, 0)], t[k[-1]]))
    for ax in fig.axes:
        if not ax.has_data():
            continue
        for name, a, b in spans:
            ax.axvspan(a, b, color=PHASE_COLORS[name], alpha=0.07, zorder=0, lw=0)
    ax0 = fig.axes[0]
    for name, a, b in spans:
        ax0.annotate(name, ((a + b) / 2, 1.0), xycoords=("data", "axes fraction"), ha="center", va="bottom",
                     fontsize=8, color=PHASE_COLORS[name])


def plot_insertion_joints(result: InsertionResult, samples: Samples | None = None, *, fig: Any = None,
                          rate_hz: float = PROFILE_RATE_HZ) -> Any:
    """Joint angle, velocity, acceleration and jerk over the task, phases shaded
    (:func:`needleplan.plots.trajectory.plot_joints`)."""
    from .trajectory import plot_joints

    return _shaded(plot_joints, "joints", result, samples, fig, rate_hz)


def plot_insertion_margins(result: InsertionResult, samples: Samples | None = None, *, fig: Any = None,
                           rate_hz: float = PROFILE_RATE_HZ) -> Any:
    """Reach margins, |type-2 index| and limit use over the task, phases shaded
    (:func:`needleplan.plots.trajectory.plot_margins`)."""
    from .trajectory import plot_margins

    return _shaded(plot_margins, "margins", result, samples, fig, rate_hz)


def _shaded(plot: Any, what: str, result: InsertionResult, samples: Samples | None, fig: Any,
            rate_hz: float) -> Any:
    """``plot`` (a time-stack plot of needleplan.plots.trajectory) of the task, phases shaded."""
    s = samples if samples is not None else result.samples(rate_hz)
    out = plot(s, result.robot, fig=fig, mode=result.mode,
               title=f"Needle insertion: {what}, mode {result.mode}, {result.duration_s:.2f} s")
    shade_phases(out, s)
    return out


def _session_scene(ax: Any, result: SessionResult, s: Samples, robots: bool, numbers: bool = True) -> list[Any]:
    """A session's obstacles, lines, targets and paths on one axes (each target numbered by
    its place in the order when ``numbers``); returns the legend handles."""
    from matplotlib.lines import Line2D

    from ..needle import tip_position
    from .robot import draw_robot

    first = result.insertions[0]
    handles = draw_obstacles(ax, first.scene, first.clearance_mm)
    if robots:
        draw_robot(result.robot, first.start, ax=ax, modes=result.mode, color=START_COLOR, alpha=0.45,
                   draw_base=True, legend=False, title="", label="robot at start")
        handles.append(Line2D([], [], color=START_COLOR, lw=2, alpha=0.45, label="robot at start"))
    ax.plot(s.poses[:, 0], s.poses[:, 1], color="tab:blue", lw=1.2, zorder=8)
    tip = tip_position(result.robot, s.poses)
    ax.plot(tip[:, 0], tip[:, 1], color="0.3", lw=0.8, ls=":", zorder=8)
    for k, r in enumerate(result.insertions):
        seg = r.entry_choice.segment_mm
        if seg is not None:
            ax.plot(seg[:, 0], seg[:, 1], color=SKIN_COLOR, lw=4, solid_capstyle="round", zorder=6)
        e, g = r.entry_mm, r.target_mm
        ax.plot([e[0], g[0]], [e[1], g[1]], color="black", lw=1.0, zorder=9)
        ax.plot([e[0]], [e[1]], ls="none", marker="o", ms=5, mfc="white", mec="black", zorder=10)
        ax.plot([g[0]], [g[1]], ls="none", marker="*", ms=11, mfc="gold", mec="black", zorder=10)
        if numbers:
            ax.annotate(f"#{k + 1}", g, xytext=(6, -10), textcoords="offset points", fontsize=8, zorder=11,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "0.5", "lw": 0.5})
    handles += [Line2D([], [], color="tab:blue", lw=1.2, label="platform centre"),
                Line2D([], [], color="0.3", lw=0.8, ls=":", label="needle tip"),
                Line2D([], [], color="black", lw=1.0, label="needle lines (entry o)"),
                Line2D([], [], ls="none", marker="*", ms=10, mfc="gold", mec="black", label="targets, #order")]
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.grid(True, alpha=0.3)
    return handles


def plot_session(result: SessionResult, ax: Any = None, *, rate_hz: float = PATH_RATE_HZ,
                 title: str | None = None) -> Any:
    """A session over the patient: the body, the keep-outs, every target with its entry,
    needle line and place in the order (#k), the platform centre's and the needle tip's
    paths, and the robot at the start. With ``ax=None``: the whole robot and a close-up of
    the needles; with an ``ax``: the whole view on it.

    Returns
    -------
    matplotlib Figure
    """
    s = result.samples(rate_hz)
    if ax is None:
        fig, (full, zoom) = new_axes(None, nrows=1, ncols=2, figsize=(14.0, 7.2), layout="constrained")
    else:
        fig, full = new_axes(ax)
        zoom = None
    # at the whole robot's scale the numbers would overlap: the close-up carries them
    handles = _session_scene(full, result, s, robots=True, numbers=zoom is None)
    head = title if title is not None else (
        f"Session: {len(result.targets)} targets, order {result.order_kind}, working mode {result.mode}, "
        f"{result.duration_s:.1f} s")
    if zoom is None:
        full.set_title(head, fontsize=10)
        full.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.9)
        return fig
    _session_scene(zoom, result, s, robots=False)
    pts = np.array([p for r in result.insertions for p in (r.entry_mm, r.target_mm,
                                                            r.entry_mm - r.standoff_mm * r.direction)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.2 * float(np.max(hi - lo)) + 10.0
    zoom.set_xlim(lo[0] - pad, hi[0] + pad)
    zoom.set_ylim(lo[1] - pad, hi[1] + pad)
    full.set_title("whole robot", fontsize=10)
    zoom.set_title("close-up of the needles", fontsize=10)
    fig.suptitle(head, fontsize=11)
    fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=8, frameon=False)
    return fig


__all__ = ["capsule_outline", "draw_obstacles", "draw_shapes", "plot_insertion_joints", "plot_insertion_margins",
           "plot_insertion_path", "plot_session", "shade_phases"]
