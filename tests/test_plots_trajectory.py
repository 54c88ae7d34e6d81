"""Trajectory figures: headless rendering, axes, labels, lines and limit lines."""

from __future__ import annotations

import dataclasses
import io
import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from needleplan import PlanResult, plan  # noqa: E402
from needleplan import kinematics as kin  # noqa: E402
from needleplan.errors import InputError  # noqa: E402
from needleplan.plots.trajectory import plot_joints, plot_margins, plot_path  # noqa: E402
from needleplan.robot import JointLimits, Robot  # noqa: E402
from needleplan.samples import Samples  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result() -> PlanResult:
    return plan(Robot.default(), kin.Pose.from_deg(0, 0, 0), kin.Pose.from_deg(60, 60, 30))


def render(fig) -> bytes:  # type: ignore[no-untyped-def]
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=50)
    return buf.getvalue()


def lines(ax, prefix: str = "") -> list:  # type: ignore[no-untyped-def]
    return [ln for ln in ax.get_lines() if ln.get_label().startswith(prefix)]


def dashed_levels(ax) -> list[float]:  # type: ignore[no-untyped-def]
    """y of the horizontal dashed lines (axhline) on ``ax``."""
    out = []
    for ln in ax.get_lines():
        y = np.asarray(ln.get_ydata(), dtype=float)
        if ln.get_linestyle() == "--" and y.size == 2 and y[0] == y[1]:
            out.append(float(y[0]))
    return sorted(out)


def test_plot_joints_axes_lines_and_limits(result: PlanResult) -> None:
    fig = plot_joints(result)
    assert render(fig)[:8] == PNG
    axes = fig.axes
    assert len(axes) == 4
    units = ["(deg)", "(deg/s)", "(deg/s²)", "(deg/s³)"]
    for ax, unit in zip(axes, units, strict=True):
        assert ax.get_ylabel().endswith(unit)
        assert [ln.get_label() for ln in lines(ax, "joint")] == ["joint 1", "joint 2", "joint 3"]
    assert axes[-1].get_xlabel() == "time (s)"
    assert dashed_levels(axes[0]) == []                      # the coursework robot has no position limits
    assert dashed_levels(axes[1]) == pytest.approx([-30, 30])
    assert dashed_levels(axes[2]) == pytest.approx([-120, 120])
    assert dashed_levels(axes[3]) == pytest.approx([-1200, 1200])
    assert axes[1].get_legend() is not None and "±30 deg/s" in axes[1].get_legend().get_texts()[0].get_text()
    assert result.mode in fig.get_suptitle() and f"{result.duration_s:.3f} s" in fig.get_suptitle()
    # >= 500 Hz by default, in degrees, the curves end at the end time
    t, y = lines(axes[0], "joint")[0].get_data()
    assert len(t) >= 500 * result.duration_s
    assert t[-1] == pytest.approx(result.duration_s)
    assert y[0] == pytest.approx(math.degrees(result.sample([0.0]).theta_rad[0, 0]))
    # velocities stay within the drawn limits
    v = np.concatenate([ln.get_ydata() for ln in lines(axes[1], "joint")])
    assert np.max(np.abs(v)) <= 30.0


def test_plot_joints_position_limits_and_samples_without_derivatives(result: PlanResult) -> None:
    robot = result.robot
    lim = dataclasses.replace(JointLimits(), position_min_rad=tuple(np.radians([-170.0, -160.0, -150.0])),
                              position_max_rad=tuple(np.radians([170.0, 160.0, 150.0])))
    limited = dataclasses.replace(robot, limits=lim)
    s = result.sample_rate(200.0)
    bare = Samples(s.t_s, s.poses, s.theta_rad)              # e.g. read from a CSV without derivatives
    fig = plot_joints(bare, limited)
    levels = dashed_levels(fig.axes[0])
    assert levels == pytest.approx(sorted([-170, -160, -150, 150, 160, 170]))
    # finite-difference velocity close to the exact one
    v = lines(fig.axes[1], "joint 1")[0].get_ydata()
    assert np.max(np.abs(v - np.degrees(s.dtheta_rad_s[:, 0]))) < 1.0
    with pytest.raises(InputError, match="robot"):
        plot_joints(bare)


def test_plot_margins(result: PlanResult) -> None:
    fig = plot_margins(result)
    assert render(fig)[:8] == PNG
    axes = fig.axes
    assert len(axes) == 5
    assert axes[0].get_ylabel() == "reach margin\n(mm)"
    assert [ln.get_label() for ln in lines(axes[0], "leg")] == ["leg 1", "leg 2", "leg 3"]
    assert dashed_levels(axes[0]) == [pytest.approx(5.0)]
    assert dashed_levels(axes[1]) == [pytest.approx(0.2)]
    for ax, name in zip(axes[2:], ("velocity", "acceleration", "jerk"), strict=True):
        assert ax.get_ylabel().startswith(name) and "limit" in ax.get_ylabel()
        assert len(lines(ax, "joint")) == 3
        assert dashed_levels(ax) == [pytest.approx(1.0)]
        peak = max(float(np.max(ln.get_ydata())) for ln in lines(ax, "joint"))
        assert 0.05 < peak <= 1.0
    # the curves are the margins the planner reports (sampled, so never below them)
    for i, ln in enumerate(lines(axes[0], "leg")):
        low = float(np.min(ln.get_ydata()))
        assert result.min_reach_margin_mm[i] - 1e-6 <= low <= result.min_reach_margin_mm[i] + 0.5
    t2 = lines(axes[1], "|type-2")[0].get_ydata()
    assert float(np.min(t2)) == pytest.approx(result.min_type2_index, abs=5e-3)
    assert axes[-1].get_xlabel() == "time (s)"


def test_plot_margins_position_limits_add_an_axis(result: PlanResult) -> None:
    lim = dataclasses.replace(JointLimits(), position_min_rad=(-math.pi / 2,) * 3,
                              position_max_rad=(math.pi,) * 3)
    limited = dataclasses.replace(result.robot, limits=lim)
    fig = plot_margins(result.sample_rate(100.0), limited)
    assert len(fig.axes) == 6
    assert "joint range" in fig.axes[5].get_ylabel() and dashed_levels(fig.axes[5]) == [0.0]
    assert f"mode {result.mode}" in fig.get_suptitle()          # the mode found from the samples


def test_plot_path(result: PlanResult) -> None:
    fig = plot_path(result)
    assert render(fig)[:8] == PNG
    ax = fig.axes[0]
    assert ax.get_xlabel() == "x (mm)" and ax.get_ylabel() == "y (mm)"
    assert ax.get_aspect() == 1.0
    title = ax.get_title()
    assert result.mode in title and f"{result.duration_s:.3f} s" in title
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("start (0 mm, 0 mm, 0 deg)") for t in texts)
    assert any(t.startswith("goal (60 mm, 60 mm, 30 deg)") for t in texts)
    assert any("path of the centre" in t for t in texts)
    # the path line runs from the start to the goal
    path = [ln for ln in ax.get_lines() if ln.get_color() == "black" and ln.get_linewidth() == 2.0]
    assert len(path) == 1
    x, y = path[0].get_data()
    assert (x[0], y[0]) == pytest.approx((0.0, 0.0), abs=1e-9)
    assert (x[-1], y[-1]) == pytest.approx((60.0, 60.0), abs=1e-6)
    # the robot twice: three legs (base, elbow, platform point) each at the start and the goal
    legs = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 3 and ln.get_marker() == "o"]
    assert len(legs) == 6
    assert len(ax.images) >= 1                                  # the workspace backdrop


def test_plot_path_on_given_axes_without_backdrop(result: PlanResult) -> None:
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.subplots()
    assert plot_path(result, ax=ax, backdrop=False, title="custom") is fig
    assert len(ax.images) == 0 and ax.get_title() == "custom"


def test_given_figure_is_used(result: PlanResult) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 8))
    assert plot_joints(result, fig=fig, rate_hz=100.0, title="mine") is fig
    assert len(fig.axes) == 4 and fig.get_suptitle() == "mine"
