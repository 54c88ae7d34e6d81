"""Figures of a planned motion: joint profiles, margins over time, the path over the workspace.

* :func:`plot_joints`: angle, velocity, acceleration and jerk of every joint over time with
  the limits as dashed lines (degree-based units);
* :func:`plot_margins`: each leg's reach margin (mm), the |type-2 index| and the share of
  each joint limit used over time, with their thresholds;
* :func:`plot_path`: the platform-centre path over the workspace of the plan's working
  mode, the robot drawn at the start and at the goal.

The first two take a :class:`~needleplan.planning.PlanResult` (sampled at ``rate_hz``) or
:class:`~needleplan.samples.Samples` with the robot. Every function draws on a given
figure or axes or on a new headless one, returns the figure and never calls ``show()``;
matplotlib is imported lazily through :mod:`needleplan.plots.figures`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from .figures import new_axes

if TYPE_CHECKING:
    from ..planning import PlanResult
    from ..robot import Robot
    from ..samples import Samples

#: Colour of each joint / leg (1, 2, 3).
JOINT_COLORS = ("tab:blue", "tab:orange", "tab:green")
LIMIT_COLOR = "tab:red"
#: Colours of the robot at the start and at the goal in the path figure.
START_COLOR, GOAL_COLOR = "tab:blue", "tab:purple"
#: Default sampling rate of the figures, Hz (smooth curves).
PLOT_RATE_HZ = 500.0


# ---------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------
def _samples_of(source: PlanResult | Samples, robot: Robot | None, mode: str | None,
                rate_hz: float) -> tuple[Samples, Robot, str | None, float]:
    """(samples, robot, mode, duration in s) of a PlanResult or Samples."""
    from ..samples import Samples

    if isinstance(source, Samples):
        if robot is None:
            raise InputError("plotting Samples needs the robot (robot=...)")
        return source, robot, mode, source.duration_s
    sample_rate = getattr(source, "sample_rate", None)
    if not callable(sample_rate):
        raise InputError(f"expected a PlanResult or Samples, got {type(source).__name__}")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
    res: Any = source
    return sample_rate(rate_hz), robot or res.robot, mode or res.mode, float(res.duration_s)


def _derivatives(s: Samples) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """theta, dtheta, ddtheta, jerk (rad-based), finite differences where not given."""
    t = np.asarray(s.t_s, dtype=float)
    th = np.unwrap(np.asarray(s.theta_rad, dtype=float), axis=0)

    def grad(y: np.ndarray) -> np.ndarray:
        if t.size < 3:
            return np.zeros_like(y)
        return np.gradient(y, t, axis=0)

    vel = grad(th) if s.dtheta_rad_s is None else np.asarray(s.dtheta_rad_s, dtype=float)
    acc = grad(vel) if s.ddtheta_rad_s2 is None else np.asarray(s.ddtheta_rad_s2, dtype=float)
    jerk = grad(acc) if s.jerk_rad_s3 is None else np.asarray(s.jerk_rad_s3, dtype=float)
    return th, vel, acc, jerk


def _limit_lines(ax: Any, values_deg: np.ndarray, *, symmetric: bool, label: str, unit: str,
                 lows_deg: np.ndarray | None = None) -> None:
    """Dashed limit lines: one pair when all joints share the limit, else one per joint."""
    highs = np.asarray(values_deg, dtype=float)
    lows = -highs if symmetric else np.asarray(lows_deg, dtype=float)
    same = np.allclose(highs, highs[0]) and np.allclose(lows, lows[0])
    if same:
        text = f"±{highs[0]:g} {unit}" if symmetric else f"[{lows[0]:g}, {highs[0]:g}] {unit}"
        ax.axhline(highs[0], color=LIMIT_COLOR, ls="--", lw=1.2, label=f"{label} {text}")
        ax.axhline(lows[0], color=LIMIT_COLOR, ls="--", lw=1.2, label="_limit")
        return
    for i in range(3):
        lab = f"{label}, joint {i + 1}" if i == 0 else f"_{label} {i + 1}"
        for v in (highs[i], lows[i]):
            ax.axhline(v, color=JOINT_COLORS[i], ls="--", lw=1.0, alpha=0.8, label=lab)
            lab = "_" + lab.lstrip("_")


def _new_stack(fig: Any, n: int, height: float) -> tuple[Any, list[Any]]:
    """n stacked axes sharing the time axis, on ``fig`` (empty) or a new headless figure."""
    if fig is None:
        fig, axes = new_axes(None, nrows=n, figsize=(8.0, height * n + 0.8), layout="constrained")
        axes = list(np.ravel(axes))
        for ax in axes[1:]:
            ax.sharex(axes[0])
        for ax in axes[:-1]:
            ax.tick_params(labelbottom=False)
        return fig, axes
    return fig, list(fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0])


def _finish_stack(fig: Any, axes: list[Any], t: np.ndarray, title: str | None, what: str, mode: str | None,
                  duration_s: float) -> Any:
    """Time label and range on the bottom axes; ``title``, or "what, mode M, T s"."""
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(float(t[0]), float(t[-1]))
    if title is None:
        title = ", ".join([what] + ([f"mode {mode}"] if mode else []) + [f"{duration_s:.3f} s"])
    fig.suptitle(title, fontsize=11)
    return fig


# ---------------------------------------------------------------------------------------
# joint profiles
# ---------------------------------------------------------------------------------------
def plot_joints(source: PlanResult | Samples, robot: Robot | None = None, *, fig: Any = None,
                mode: str | None = None, rate_hz: float = PLOT_RATE_HZ, title: str | None = None) -> Any:
    """Joint angle, velocity, acceleration and jerk of the three joints over time.

    Four stacked axes (deg, deg/s, deg/s², deg/s³), one line per joint, the limits as
    dashed red lines: ±max velocity, ±max acceleration, ±max jerk, and the joint position
    range when the robot has one.

    Parameters
    ----------
    source : PlanResult or Samples
        A plan (sampled at ``rate_hz``) or samples (mm, rad, s); missing derivatives of
        samples are computed by finite differences.
    robot : Robot, optional
        Needed with Samples (its limits are drawn); default the plan's robot.
    fig : matplotlib Figure, optional
        Figure to draw into (must be empty); default a new headless figure.
    mode : str, optional
        Working mode for the title (default the plan's).
    rate_hz : float
        Sampling rate of a plan, Hz (>= 500 for smooth curves).
    title : str, optional
        Figure title; default "Joint profiles, mode M, T s".

    Returns
    -------
    matplotlib Figure
    """
    s, robot, mode, dur = _samples_of(source, robot, mode, rate_hz)
    fig, axes = _new_stack(fig, 4, 2.0)
    t = np.asarray(s.t_s, dtype=float)
    series = _derivatives(s)
    lim = robot.limits
    names = (("angle", "deg"), ("velocity", "deg/s"), ("acceleration", "deg/s²"), ("jerk", "deg/s³"))
    limits = (None, lim.max_velocity_rad_s, lim.max_acceleration_rad_s2, lim.max_jerk_rad_s3)
    for k, (ax, y, (name, unit), bound) in enumerate(zip(axes, series, names, limits, strict=True)):
        yd = np.degrees(y)
        for i in range(3):
            ax.plot(t, yd[:, i], color=JOINT_COLORS[i], lw=1.4, label=f"joint {i + 1}")
        if bound is not None:
            _limit_lines(ax, np.degrees(bound), symmetric=True, label="limit", unit=unit)
        elif lim.has_position_limits:
            assert lim.position_min_rad is not None and lim.position_max_rad is not None
            _limit_lines(ax, np.degrees(lim.position_max_rad), symmetric=False, label="range", unit=unit,
                         lows_deg=np.degrees(lim.position_min_rad))
        ax.set_ylabel(f"{name}\n({unit})")
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(loc="best", fontsize=8, ncol=3, framealpha=0.9)
        elif bound is not None:
            ax.legend(handles=[h for h in ax.get_lines() if not h.get_label().startswith(("_", "joint"))],
                      loc="upper right", fontsize=8, framealpha=0.9)
    return _finish_stack(fig, axes, t, title, "Joint profiles", mode, dur)


# ---------------------------------------------------------------------------------------
# margins over time
# ---------------------------------------------------------------------------------------
def plot_margins(source: PlanResult | Samples, robot: Robot | None = None, *, fig: Any = None,
                 mode: str | None = None, rate_hz: float = PLOT_RATE_HZ, title: str | None = None) -> Any:
    """Margins over time, each with its threshold (dashed red).

    Stacked axes: each leg's reach margin (mm, threshold ``robot.planning.reach_margin_mm``);
    the |type-2 index| (threshold ``type2_min``); the share of the velocity, acceleration
    and jerk limit each joint uses (|value| / limit, threshold 1); and, when the robot has
    joint position limits, each joint's distance to its range's nearer end (deg, threshold
    0). Margins are computed here from the poses with :mod:`needleplan.kinematics`.

    Parameters
    ----------
    source : PlanResult or Samples
    robot : Robot, optional
        Needed with Samples.
    fig : matplotlib Figure, optional
    mode : str, optional
        Working mode of the type-2 index; default the plan's, or the mode of the first
        sample for Samples.
    rate_hz : float
        Sampling rate of a plan, Hz.
    title : str, optional

    Returns
    -------
    matplotlib Figure
    """
    from .. import kinematics as kin

    s, robot, mode, dur = _samples_of(source, robot, mode, rate_hz)
    q = np.asarray(s.poses, dtype=float)
    th, vel, acc, jerk = _derivatives(s)
    if mode is None:
        branches, _ = kin.working_mode_of(robot, q[:1], th[:1])
        mode = "".join("+" if b > 0 else "-" for b in np.ravel(branches)[:3])
    lim = robot.limits
    n = 6 if lim.has_position_limits else 5
    fig, axes = _new_stack(fig, n, 1.7)
    t = np.asarray(s.t_s, dtype=float)

    ax = axes[0]
    margins = kin.reach_margins(robot, q)
    for i in range(3):
        ax.plot(t, margins[:, i], color=JOINT_COLORS[i], lw=1.4, label=f"leg {i + 1}")
    need = robot.planning.reach_margin_mm
    ax.axhline(need, color=LIMIT_COLOR, ls="--", lw=1.2, label=f"required {need:g} mm")
    ax.set_ylim(bottom=min(0.0, float(np.min(margins)) - 1.0))
    ax.set_ylabel("reach margin\n(mm)")
    ax.legend(loc="best", fontsize=8, ncol=4, framealpha=0.9)

    ax = axes[1]
    idx = np.abs(kin.type2_index(robot, q, mode))
    ax.plot(t, idx, color="tab:purple", lw=1.4, label=f"|type-2 index|, mode {mode}")
    tmin = robot.planning.type2_min
    ax.axhline(tmin, color=LIMIT_COLOR, ls="--", lw=1.2, label=f"required {tmin:g}")
    ax.set_ylim(bottom=0.0, top=max(float(np.nanmax(idx)) * 1.1, tmin * 1.5))
    ax.set_ylabel("|type-2 index|")
    ax.legend(loc="best", fontsize=8, ncol=2, framealpha=0.9)

    usage = (("velocity", vel, lim.max_velocity_rad_s), ("acceleration", acc, lim.max_acceleration_rad_s2),
             ("jerk", jerk, lim.max_jerk_rad_s3))
    for ax, (name, y, bound) in zip(axes[2:5], usage, strict=True):
        ratio = np.abs(y) / np.asarray(bound, dtype=float)
        for i in range(3):
            ax.plot(t, ratio[:, i], color=JOINT_COLORS[i], lw=1.2, label=f"joint {i + 1}")
        ax.axhline(1.0, color=LIMIT_COLOR, ls="--", lw=1.2, label="limit")
        ax.set_ylim(0.0, max(1.45, float(np.max(ratio)) * 1.3))
        ax.set_ylabel(f"{name}\n/ limit")
        ax.legend(loc="upper center", fontsize=8, ncol=4, framealpha=0.9)

    if lim.has_position_limits:
        assert lim.position_min_rad is not None and lim.position_max_rad is not None
        ax = axes[5]
        lo, hi = np.asarray(lim.position_min_rad), np.asarray(lim.position_max_rad)
        room = np.degrees(np.minimum(th - lo, hi - th))
        for i in range(3):
            ax.plot(t, room[:, i], color=JOINT_COLORS[i], lw=1.4, label=f"joint {i + 1}")
        ax.axhline(0.0, color=LIMIT_COLOR, ls="--", lw=1.2, label="range end")
        ax.set_ylabel("joint range\nmargin (deg)")
        ax.legend(loc="best", fontsize=8, ncol=4, framealpha=0.9)

    for ax in axes:
        ax.grid(True, alpha=0.3)
    return _finish_stack(fig, axes, t, title, "Margins over time", mode, dur)


# ---------------------------------------------------------------------------------------
# the path over the workspace
# ---------------------------------------------------------------------------------------
def plot_path(result: PlanResult, *, ax: Any = None, rate_hz: float = 200.0, backdrop: bool = True,
              grid: tuple[float, float, float] = (-180.0, 180.0, 2.0), platforms: int = 2,
              title: str | None = None) -> Any:
    """The platform-centre path over the workspace, the robot at the start and the goal.

    Backdrop: the workspace at the start's rotation in the plan's working mode (reachable
    region light blue, singularity-free region green, type-2 singularity loci red; see
    :func:`needleplan.plots.workspace.plot_orientation`). On it: the path (dots every
    0.25 s show the speed), a few intermediate platform outlines (grey), and the robot in
    its working mode at the start (blue) and at the goal (purple).

    Parameters
    ----------
    result : PlanResult
    ax : matplotlib Axes, optional
    rate_hz : float
        Sampling rate of the drawn path, Hz.
    backdrop : bool
        Draw the workspace backdrop (off: the robot and the path only).
    grid : (min_mm, max_mm, step_mm)
        Grid of the backdrop.
    platforms : int
        Intermediate platform outlines to draw.
    title : str, optional

    Returns
    -------
    matplotlib Figure
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from .. import kinematics as kin
    from .robot import draw_robot
    from .workspace import FREE_FILL, LOCUS_COLOR, REACH_FILL, plot_orientation

    s, robot, mode, dur = _samples_of(result, None, None, rate_hz)
    assert mode is not None
    start = np.asarray(result.start.as_array(), dtype=float)
    goal = np.asarray(result.goal.as_array(), dtype=float)
    fig, ax = new_axes(ax, figsize=(7.5, 7.5))
    handles: list[Any] = []
    if backdrop:
        plot_orientation(robot, phi_rad=float(start[2]), ax=ax, mode=mode, grid=grid, legend=False,
                         colorbar=False, show_base=False, zorder=0.0, alpha=0.8)
        handles += [Patch(fc=REACH_FILL, label=f"reachable at phi = {math.degrees(start[2]):.0f} deg"),
                    Patch(fc=FREE_FILL, label=f"singularity-free ({mode})"),
                    Line2D([], [], color=LOCUS_COLOR, lw=1.4, label="type-2 singularity")]
    draw_robot(robot, start, ax=ax, modes=mode, color=START_COLOR, alpha=0.9, draw_base=True,
               legend=False, title="", label="robot at start")
    draw_robot(robot, goal, ax=ax, modes=mode, color=GOAL_COLOR, alpha=0.9, draw_base=False,
               legend=False, title="", label="robot at goal")
    q = np.asarray(s.poses, dtype=float)
    if platforms > 0 and len(s) > 2:
        for k in np.linspace(0, len(s) - 1, platforms + 2)[1:-1].astype(int):
            p = kin.platform_points(robot, q[k])
            loop = np.vstack([p, p[:1]])
            ax.plot(loop[:, 0], loop[:, 1], color="0.25", lw=0.9, ls=":", zorder=5)
        handles.append(Line2D([], [], color="0.25", lw=0.9, ls=":", label="platform on the way"))
    ax.plot(q[:, 0], q[:, 1], color="black", lw=2.0, zorder=6)
    t = np.asarray(s.t_s, dtype=float)
    marks = np.searchsorted(t, np.arange(0.25, dur, 0.25))
    if marks.size:
        ax.plot(q[marks, 0], q[marks, 1], ls="none", marker=".", ms=7, color="black", zorder=7)
    handles.append(Line2D([], [], color="black", lw=2.0, marker=".", ms=7,
                          label=f"path of the centre ({result.path_length_mm:.1f} mm; dots every 0.25 s)"))
    ax.plot([start[0]], [start[1]], ls="none", marker="o", ms=10, mfc=START_COLOR, mec="black", zorder=8)
    ax.plot([goal[0]], [goal[1]], ls="none", marker="*", ms=15, mfc=GOAL_COLOR, mec="black", zorder=8)
    handles += [
        Line2D([], [], color=START_COLOR, lw=2, marker="o", mfc=START_COLOR, mec="black",
               label=f"start ({start[0]:.0f} mm, {start[1]:.0f} mm, {math.degrees(start[2]):.0f} deg)"),
        Line2D([], [], color=GOAL_COLOR, lw=2, marker="*", ms=12, mfc=GOAL_COLOR, mec="black",
               label=f"goal ({goal[0]:.0f} mm, {goal[1]:.0f} mm, {math.degrees(goal[2]):.0f} deg)"),
    ]
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, fontsize=8,
              frameon=False)
    ax.set_title(title if title is not None else
                 f"Planned path, mode {mode}, {dur:.3f} s (workspace at the start's rotation)", fontsize=10)
    return fig


__all__ = ["plot_joints", "plot_margins", "plot_path"]
