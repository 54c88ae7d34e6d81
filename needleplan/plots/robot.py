"""Drawing of the robot at one pose: base, platform and the legs of chosen branches.

The coursework report's figure 2.4: the base triangle, the platform triangle, both inverse-kinematics
solutions of every leg (solution 1, branch '+', red; solution 2, branch '-', magenta) with
the joints drawn as circles. Also draws one working mode only (e.g. ``"+-+"``) in a chosen
colour and transparency, as the planner's path figure does at the start and the goal.

matplotlib is imported lazily (through :mod:`needleplan.plots.figures`); nothing here calls
``show()``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from .figures import new_axes

if TYPE_CHECKING:
    from needleplan.kinematics import Pose
    from needleplan.robot import Robot

#: Colours of the branches, as in the coursework report ("Solution 1 (red)", "Solution 2 (pink)").
BRANCH_COLORS = {"+": "red", "-": "magenta"}
BRANCH_LABELS = {"+": "solution 1 (+)", "-": "solution 2 (-)"}


def _branches(modes: str | Sequence[str]) -> list[tuple[str, str, str]]:
    """``modes`` to ``[(leg branches "+-+", colour key, label key), ...]``.

    ``("+", "-")`` (a sequence of single branches) draws, for each branch, that branch on
    every leg; a three-character working mode such as ``"+-+"`` draws one set of legs.
    """
    from needleplan.errors import InputError
    from needleplan.kinematics import parse_mode

    if isinstance(modes, str):
        if modes in ("+", "-"):
            return [(modes * 3, modes, modes)]
        parse_mode(modes)
        return [(modes, modes, modes)]
    out = []
    for m in modes:
        if not isinstance(m, str) or m not in ("+", "-"):
            raise InputError(f"modes must be '+'/'-' branches or one working mode such as '+-+', got {modes!r}")
        out.append((m * 3, m, m))
    if not out:
        raise InputError("modes is empty: nothing to draw")
    return out


def draw_robot(
    robot: Robot,
    pose: Pose | Any,
    ax: Any = None,
    modes: str | Sequence[str] = ("+", "-"),
    *,
    color: str | None = None,
    alpha: float = 1.0,
    label: str | None = None,
    draw_base: bool = True,
    legend: bool = True,
    title: str | None = None,
) -> Any:
    """Draw the robot at one pose.

    Parameters
    ----------
    robot : Robot
    pose : Pose or array_like, shape (3,)
        Platform pose (x_mm, y_mm, phi_rad).
    ax : matplotlib Axes, optional
        Axes to draw on; a new headless figure when omitted.
    modes : sequence of '+'/'-', or str
        ``("+", "-")`` (default) draws both solutions of every leg, '+' red and '-'
        magenta; ``"+"`` or ``"-"`` one branch on every leg; a working mode such as
        ``"+-+"`` one set of legs, each in its own branch.
    color : str, optional
        One colour for the legs and the platform; default: the branch colours (legs) and
        grey (platform).
    alpha : float
        Transparency of the legs and the platform (the base stays opaque).
    label : str, optional
        Legend entry of the legs when one set is drawn (default: the branch or the mode).
    draw_base : bool
        Draw the base triangle and the active joints (turn off when drawing the robot a
        second time on the same axes).
    legend : bool
        Add a legend.
    title : str, optional
        Axes title; default (when the figure is new) the pose in mm and degrees.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on.

    Raises
    ------
    UnreachableError
        A leg cannot reach the pose (nothing is drawn).
    InputError
        Bad ``modes`` or pose.
    """
    import numpy as np

    from needleplan.errors import InputError, UnreachableError, Violation
    from needleplan.kinematics import as_poses, elbow_points, ik, platform_points, unreachable_legs

    sets = _branches(modes)
    q = as_poses(pose)
    if q.shape != (3,):
        raise InputError(f"draw_robot takes one pose of shape (3,), got shape {q.shape}")
    sol = ik(robot, q)
    if not bool(sol.all_reachable):
        bad = unreachable_legs(robot, q)
        viol = tuple(Violation("reach", f"leg {leg} is {how} by {by:.2f} mm", leg, by, "mm") for leg, how, by in bad)
        raise UnreachableError(
            f"cannot draw the robot at x = {q[0]:g} mm, y = {q[1]:g} mm, phi = {math.degrees(q[2]):g} deg: "
            + "; ".join(v.message for v in viol),
            viol,
        )
    new = ax is None
    fig, ax = new_axes(ax, figsize=(7, 7))
    base = robot.base_xy
    plat = platform_points(robot, q)

    if draw_base:
        tri = np.vstack([base, base[:1]])
        ax.plot(tri[:, 0], tri[:, 1], color="black", lw=1.5, label="base", zorder=1)
        ax.plot(base[:, 0], base[:, 1], ls="none", marker="s", ms=8, mfc="black", mec="black",
                label="active joints", zorder=4)
        for i, (bx, by) in enumerate(base):
            ax.annotate(f"B{i + 1}", (bx, by), textcoords="offset points", xytext=(8, -12), fontsize=9)

    ptri = np.vstack([plat, plat[:1]])
    pcol = color or "0.35"
    ax.fill(ptri[:, 0], ptri[:, 1], color=color or "0.85", alpha=(0.3 if color else 0.6) * alpha, zorder=2)
    ax.plot(ptri[:, 0], ptri[:, 1], color=pcol, lw=1.5, alpha=alpha, zorder=3,
            label="platform" if draw_base and color is None else None)
    ax.plot([q[0]], [q[1]], ls="none", marker="+", ms=10, color=pcol, alpha=alpha, zorder=5)

    for legs, ckey, lkey in sets:
        th = np.array([sol.theta_rad[i, 0 if b == "+" else 1] for i, b in enumerate(legs)])
        m = elbow_points(robot, th)
        c = color or (BRANCH_COLORS[ckey] if ckey in BRANCH_COLORS else "tab:blue")
        name = label or BRANCH_LABELS.get(lkey, f"mode {lkey}")
        for i in range(3):
            pts = np.array([base[i], m[i], plat[i]])
            ax.plot(pts[:, 0], pts[:, 1], color=c, lw=2, alpha=alpha, marker="o", ms=6,
                    mfc="white", mec=c, zorder=4, label=name if i == 0 else None)

    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.grid(True, alpha=0.3)
    if title is not None:
        ax.set_title(title)
    elif new:
        ax.set_title(f"robot at x = {q[0]:.2f} mm, y = {q[1]:.2f} mm, phi = {math.degrees(q[2]):.2f} deg")
    if legend:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    return fig

