"""Edge cases of planning: start equals goal, tiny moves, poses exactly on and just inside
a margin, rotations beyond +-180 deg, and goals that only another working mode can reach."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from needleplan import kinematics as kin
from needleplan import plan
from needleplan.cli import main
from needleplan.errors import (
    InfeasibleError,
    MarginError,
    PlanningFailedError,
    SingularityError,
)
from needleplan.kinematics import Pose
from needleplan.planning import PlanOptions
from needleplan.robot import Robot
from needleplan.verification import RECOVERY_SLACK_MM, verify

VERIFY_HZ = 1000.0


def verified(robot: Robot, res, start, goal, recover: bool = False) -> None:
    """Re-check a plan with the independent verifier against the requested ends."""
    rep = verify(robot, res.sample_rate(VERIFY_HZ), mode=res.mode, start=start, goal=goal, recover_start=recover)
    assert rep.ok, rep.reasons


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


# ---------------------------------------------------------------------------------------
# start equals goal, tiny moves
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("goal_phi_deg", [20.0, 380.0, -340.0])
def test_start_equals_goal(robot: Robot, goal_phi_deg: float) -> None:
    """The same pose (also whole turns away) is a zero-duration, one-sample plan at rest."""
    start = Pose.from_deg(30.0, -20.0, 20.0)
    res = plan(robot, start, Pose.from_deg(30.0, -20.0, goal_phi_deg))
    assert res.duration_s == 0.0
    smp = res.sample_rate(100.0)
    assert len(smp) == 1
    assert np.allclose(smp.poses[0], start.as_array(), atol=1e-12)
    verified(robot, res, start, start)
    # joint angles are the IK of the pose in the plan's mode
    assert np.allclose(smp.theta_rad[0], kin.joint_angles(robot, start, res.mode), atol=1e-12)


def test_start_equals_goal_cli_one_row(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "still.csv"
    assert main(["plan", "--from", "30,-20,20", "--to", "30,-20,20", "--out", str(out)]) == 0
    capsys.readouterr()
    header, rows = read_csv(out)
    assert header[:4] == ["t_s", "x_mm", "y_mm", "phi_deg"]
    assert rows.shape[0] == 1
    assert rows[0, 0] == 0.0 and np.allclose(rows[0, 1:4], [30.0, -20.0, 20.0], atol=1e-9)
    assert main(["verify", str(out)]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("delta", [(1e-6, 0.0, 0.0), (0.0, -1e-6, 0.0), (7e-7, 7e-7, 0.0), (0.0, 0.0, 1e-8)])
def test_tiny_move(robot: Robot, delta: tuple[float, float, float]) -> None:
    """A move of 1e-6 mm (or 1e-8 rad) is planned, verified, short and ends on the goal."""
    start = np.array([10.0, 20.0, math.radians(5.0)])
    goal = start + np.array(delta)
    res = plan(robot, start, goal)
    assert 0.0 < res.duration_s < 1.0
    smp = res.sample_rate(VERIFY_HZ)
    assert np.array_equal(smp.poses[-1], goal) or np.allclose(smp.poses[-1], goal, rtol=0, atol=1e-12)
    verified(robot, res, start, goal)
    assert res.path_length_mm < 1e-5


# ---------------------------------------------------------------------------------------
# margins
# ---------------------------------------------------------------------------------------
def on_margin(robot: Robot, angle_deg: float, target_mm: float, phi: float = 0.0) -> np.ndarray:
    """The pose on the ray from (0, 0) at ``angle_deg`` (rotation ``phi``) whose smallest reach
    margin is ``target_mm``: the last point of the ray with margin >= target (bisection to
    float resolution)."""
    d = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])

    def margin(t: float) -> float:
        return float(np.min(kin.reach_margins(robot, (t * d[0], t * d[1], phi))))

    lo, hi = 0.0, 400.0
    assert margin(lo) > target_mm > margin(hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        lo, hi = (mid, hi) if margin(mid) >= target_mm else (lo, mid)
    return np.array([lo * d[0], lo * d[1], phi])


@pytest.mark.parametrize("angle_deg", [0.0, 75.0, 200.0])
def test_pose_exactly_on_the_margin(robot: Robot, angle_deg: float) -> None:
    """A pose whose smallest reach margin equals ``reach_margin_mm`` (to 1e-12 mm).

    Reading the code: the end-pose check (``planner.pose_violations``) refuses only a margin
    *below* the bound, so the pose is accepted as an end and no MarginError is raised. The
    dense path check (``planner.check_path``) then bounds the margin on each interval
    between samples by ``(m_k + m_k+1 - step) / 2``, which is below the bound on the first
    interval whenever the path starts exactly on it; the NLP's re-solves cannot fix that,
    so today the request is refused with a PlanningFailedError whose message names the leg
    and its reach margin (found with margins of up to about need + 0.005 mm; from need +
    0.01 mm on, the plan succeeds). A verified plan would be accepted here too: what
    must never happen is a trajectory that breaks the margin, a crash, or a refusal that
    does not say which leg.
    """
    need = robot.planning.reach_margin_mm
    p = on_margin(robot, angle_deg, need)
    m = kin.reach_margins(robot, p)
    leg = int(np.argmin(m)) + 1
    assert abs(float(np.min(m)) - need) < 1e-9
    inner = 0.5 * p
    # as a start it lies within the slack of its margin: planned out of it (recovery), or
    # refused naming the leg; as a goal it must be kept exactly
    for a, b, recover in ((p, inner, True), (inner, p, False)):
        try:
            res = plan(robot, a, b, "auto")
        except MarginError as exc:                                    # pragma: no cover - not today
            assert f"leg {leg}" in str(exc)
        except PlanningFailedError as exc:
            assert f"leg {leg} reach margin" in str(exc)
        else:
            verified(robot, res, a, b, recover)
            slack = RECOVERY_SLACK_MM if recover else 0.0
            assert float(np.min(res.min_reach_margin_mm)) >= need - slack - 1e-9


def test_just_inside_the_margin_plans(robot: Robot) -> None:
    need = robot.planning.reach_margin_mm
    p = on_margin(robot, 0.0, need + 0.05)
    res = plan(robot, p, (0.0, 0.0, 0.0), "auto")
    verified(robot, res, p, (0.0, 0.0, 0.0))
    assert float(np.min(res.min_reach_margin_mm)) >= need - 1e-9
    assert res.recovered == ()


@pytest.mark.parametrize("angle_deg, shortfall", [(0.0, 0.01), (75.0, 0.25), (200.0, 1e-4)])
def test_just_below_the_margin_is_a_margin_error(robot: Robot, angle_deg: float, shortfall: float) -> None:
    """Margin below the bound: MarginError naming the leg and the shortfall, as a goal and
    (with ``strict_start``) as a start; by default a start is planned out of it."""
    need = robot.planning.reach_margin_mm
    p = on_margin(robot, angle_deg, need - shortfall)
    m = kin.reach_margins(robot, p)
    leg = int(np.argmin(m)) + 1
    short = need - float(np.min(m))
    assert abs(short - shortfall) < 1e-9
    strict = PlanOptions(strict_start=True)
    for what, a, b in (("start", p, (0.0, 0.0, 0.0)), ("goal", (0.0, 0.0, 0.0), p)):
        with pytest.raises(MarginError) as ei:
            plan(robot, a, b, "auto", options=strict)
        msg = str(ei.value)
        assert msg.startswith(what)
        assert f"leg {leg} reach margin" in msg and f"(short by {short:.3f} mm)" in msg
        v = [x for x in ei.value.violations if x.constraint == "reach_margin"]
        assert [x.leg for x in v] == [leg]
        assert v[0].amount == pytest.approx(short, abs=1e-9) and v[0].unit == "mm"
    res = plan(robot, p, (0.0, 0.0, 0.0), "auto")
    verified(robot, res, p, (0.0, 0.0, 0.0), recover=True)
    assert len(res.recovered) == 1 and f"leg {leg} reach margin" in res.recovered[0]
    # the rule: never more than the slack below the start value; the required one once cleared
    margins = kin.reach_margins(robot, res.sample_rate(VERIFY_HZ).poses)[:, leg - 1]
    assert np.all(margins >= margins[0] - RECOVERY_SLACK_MM - 1e-9)
    cleared = int(np.argmax(margins >= need + RECOVERY_SLACK_MM))
    assert margins[-1] >= need and np.all(margins[cleared:] >= need - 1e-9)


# ---------------------------------------------------------------------------------------
# rotations beyond +-180 deg
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("start_deg, goal_deg, first, last", [
    (350.0, 370.0, -10.0, 10.0),
    (725.0, -5.0, 5.0, -5.0),
    (-370.0, -330.0, -10.0, 30.0),
])
def test_rotation_wraps_and_turns_the_short_way(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                 start_deg: float, goal_deg: float, first: float,
                                                 last: float) -> None:
    """The start's rotation is taken into (-180, 180] and the goal's is its equivalent
    nearest the start: the CSV's phi column runs from ``first`` to ``last`` monotonically."""
    out = tmp_path / "turn.csv"
    assert main(["plan", "--from", f"0,0,{start_deg:g}", "--to", f"0,0,{goal_deg:g}", "--out", str(out)]) == 0
    capsys.readouterr()
    header, rows = read_csv(out)
    phi = rows[:, header.index("phi_deg")]
    assert phi[0] == pytest.approx(first, abs=1e-9)
    assert phi[-1] == pytest.approx(last, abs=1e-9)
    assert np.all(np.diff(phi) * np.sign(last - first) >= -1e-9)                 # no turning back
    assert np.max(np.abs(phi - first)) <= abs(last - first) + 1e-9               # the short way
    xy = rows[:, [header.index("x_mm"), header.index("y_mm")]]
    assert np.max(np.abs(xy)) < 1.0                                              # a turn on the spot
    assert main(["verify", str(out)]) == 0
    capsys.readouterr()


# ---------------------------------------------------------------------------------------
# goals that only other working modes reach
# ---------------------------------------------------------------------------------------
def _listed_modes(msg: str) -> list[str]:
    head = "Working modes in which both ends are feasible: "
    assert head in msg, msg
    tail = msg.split(head, 1)[1].rstrip(".").strip()
    modes = [m.strip() for m in tail.split(",")]
    assert all(m in kin.MODES for m in modes), modes
    return modes


def _mode_cases(robot: Robot) -> tuple[tuple, tuple]:
    """(goal, mode) with |type-2 index| too small at the goal in ``mode``, and (goal, mode)
    with the goal on the other side of a type-2 singularity than the start; both ends well
    inside the reach margins. Found on a deterministic grid."""
    xs = np.arange(-80.0, 81.0, 10.0)
    grid = np.stack(np.meshgrid(xs, xs, np.radians(np.arange(-40.0, 41.0, 10.0)), indexing="ij"), -1).reshape(-1, 3)
    grid = grid[np.min(kin.reach_margins(robot, grid), axis=1) > 15.0]
    i0 = kin.type2_indices(robot, np.zeros((1, 3)))[0]                           # (8,)
    idx = kin.type2_indices(robot, grid)                                         # (G, 8)
    tmin = robot.planning.type2_min
    small = side = None
    for k in range(grid.shape[0]):
        for j, m in enumerate(kin.MODES):
            if abs(i0[j]) < tmin + 0.05:
                continue
            if small is None and 0.05 < abs(idx[k, j]) < tmin - 0.02:
                small = (grid[k], m)
            if side is None and idx[k, j] * i0[j] < 0 and abs(idx[k, j]) > tmin + 0.05:
                side = (grid[k], m)
    assert small is not None and side is not None
    return small, side


@pytest.mark.parametrize("kind", ["type2_too_small", "other_side"])
def test_goal_only_in_other_modes(robot: Robot, kind: str) -> None:
    """An explicit mode that cannot serve the goal is refused; the refusal lists the modes in
    which both ends are feasible, and each of them really plans (verified); the refused
    mode is not among them."""
    small, side = _mode_cases(robot)
    goal, mode = small if kind == "type2_too_small" else side
    start = np.zeros(3)
    with pytest.raises(InfeasibleError) as ei:
        plan(robot, start, goal, mode)
    exc = ei.value
    assert isinstance(exc, MarginError if kind == "type2_too_small" else SingularityError)
    msg = str(exc)
    assert f"working mode {mode}" in msg
    listed = _listed_modes(msg)
    assert mode not in listed and listed
    for m in listed:
        res = plan(robot, start, goal, m)
        assert res.mode == m
        verified(robot, res, start, goal)
    # auto mode picks one of them
    assert plan(robot, start, goal).mode in listed
