"""The planning deadline (``PlanOptions.deadline_s``, ``--deadline``): before any path has
passed the dense check it refuses with DeadlineError; after, it ends the search and the best
checked path is timed, verified and returned.

The deadline is driven by a clock that jumps 100 s at every reading, so that it passes at a
chosen step of the search whatever the machine's speed."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import reverify

import needleplan as npl
from needleplan.cli import main
from needleplan.planning import request as request_module

SEED = npl.Robot.default()
START = npl.Pose.from_deg(0, 0, 0)
GOAL = npl.Pose.from_deg(60, 60, 30)
#: Seconds the clock jumps per reading of the deadline; the plan's real time is far less.
STEP_S = 100.0


class JumpingClock:
    """``time`` for the request module: ``perf_counter`` adds STEP_S at every reading."""

    def __init__(self) -> None:
        self.readings = 0

    def perf_counter(self) -> float:
        self.readings += 1
        return time.perf_counter() + STEP_S * self.readings


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> Iterator[JumpingClock]:
    c = JumpingClock()
    monkeypatch.setattr(request_module, "time", c)
    yield c


def planned_within(readings: int, mode: str = "auto", objective: str = "smooth") -> npl.PlanResult:
    """Plan the reference move with a deadline that passes at the (readings + 1)-th reading."""
    opts = npl.PlanOptions(deadline_s=STEP_S * readings + STEP_S / 2, objective=objective)
    return npl.plan(SEED, START, GOAL, mode, options=opts)


def test_a_deadline_before_any_checked_path_refuses_with_what_was_tried(clock: JumpingClock) -> None:
    with pytest.raises(npl.DeadlineError, match=r"^no plan within 50 s \(stopped before the NLP in") as exc:
        planned_within(0)
    assert isinstance(exc.value, npl.PlanningFailedError)      # exit 3 at the CLI, like any refusal
    assert "tried: nothing finished" in str(exc.value)
    assert exc.value.attempts == ()


def test_a_deadline_after_a_checked_path_returns_that_plan_verified(clock: JumpingClock) -> None:
    # auto mode: once the first mode's path has passed the dense check, the next reading is
    # before another mode's NLP, and there the deadline ends the search
    free = npl.plan(SEED, START, GOAL, "auto")
    cut = planned_within(1)
    # the search stopped, and the straight-line replacement was not tried
    stops = [a for a in cut.attempts if a.status == "deadline"]
    assert [a.guess for a in stops] == ["-", "straight line"]
    assert "search stopped at the 150 s deadline" in stops[0].note
    assert cut.deadline_reached and not free.deadline_reached
    assert not reverify(SEED, cut)
    # fewer NLP solves than the free search, so it really was cut short
    solves = [a for a in cut.attempts if a.iterations > 0]
    assert len(solves) < len([a for a in free.attempts if a.iterations > 0])
    assert cut.mode in cut.mode_costs


IRREGULAR = npl.Robot(base_points_mm=((240.0, -160.0), (-265.0, -120.0), (20.0, 300.0)),
                      platform_points_mm=((105.0, -70.0), (-120.0, -55.0), (10.0, 125.0)),
                      proximal_mm=(175.0, 165.0, 170.0), distal_mm=(135.0, 125.0, 140.0))
#: (robot, start, goal, mode, objective): the reference move; two requests whose first
#: solution the dense check rejects, so that the deadline also passes between re-solves.
WALKS = [
    (SEED, START, GOAL, "auto", "smooth"),
    (SEED, START, GOAL, "+++", "smooth"),
    (SEED, START, GOAL, "+++", "time"),
    (SEED, npl.Pose(6.724358721092813, -17.11608833739799, -0.7446811297498219),
     npl.Pose(0.24249089863402418, 53.64195639828105, 0.32114458866020135), "auto", "smooth"),
    (IRREGULAR, npl.Pose.from_deg(17.609609663580603, 135.1898966911439, -5.692626025207062),
     npl.Pose.from_deg(-23.48391627566262, 118.8363346631052, 30.12201483705644), "+-+", "smooth"),
]


@pytest.mark.parametrize(("robot", "start", "goal", "mode", "objective"), WALKS)
def test_every_deadline_step_gives_a_refusal_or_a_verified_plan(clock: JumpingClock, robot: npl.Robot,
                                                                start: npl.Pose, goal: npl.Pose, mode: str,
                                                                objective: str) -> None:
    """Walk the deadline through the search one reading at a time: each request ends with a
    DeadlineError while no path has been checked, else with a plan that verifies; once the
    deadline outlasts every reading, the undisturbed plan."""
    free = npl.plan(robot, start, goal, mode, options=npl.PlanOptions(objective=objective))
    outcomes: list[str] = []
    for readings in range(60):
        clock.readings = 0
        opts = npl.PlanOptions(deadline_s=STEP_S * readings + STEP_S / 2, objective=objective)
        try:
            r = npl.plan(robot, start, goal, mode, options=opts)
        except npl.DeadlineError as e:
            assert not any(a.status == "deadline" for a in e.attempts)
            assert str(e).startswith(f"no plan within {opts.deadline_s:g} s")
            outcomes.append("refused")
            continue
        assert not reverify(robot, r)
        assert r.deadline_reached == any(a.status == "deadline" for a in r.attempts)
        outcomes.append("cut" if r.deadline_reached else "free")
        if clock.readings <= readings:          # the deadline never passed: the plan is the free one
            assert not r.deadline_reached
            assert r.duration_s == pytest.approx(free.duration_s, rel=1e-9)
            assert r.mode == free.mode
            break
    else:
        pytest.fail(f"the walk did not reach the undisturbed plan: {outcomes}")
    # refusals come first, and no plan is refused once one was returned
    assert outcomes[0] == "refused"
    first_plan = next(i for i, o in enumerate(outcomes) if o != "refused")
    assert all(o != "refused" for o in outcomes[first_plan:])
    assert "cut" in outcomes                    # some step stopped the search with a plan
    if objective == "time":       # a cut plan keeps the smooth plan: the time rounds were not tried
        clock.readings = 0
        cut = npl.plan(robot, start, goal, mode, options=npl.PlanOptions(
            deadline_s=STEP_S * first_plan + STEP_S / 2, objective=objective))
        assert cut.kept_smooth and cut.deadline_reached
        assert cut.duration_s > free.duration_s


def test_a_walk_passes_the_deadline_between_re_solves(clock: JumpingClock) -> None:
    """On the irregular request the dense check rejects the first solution; a deadline that
    passes before its re-solve refuses (no path checked yet), which a deadline one reading
    later does not."""
    robot, start, goal, mode, _ = WALKS[-1]
    free = npl.plan(robot, start, goal, mode)
    assert any(a.status == "rejected" for a in free.attempts)
    with pytest.raises(npl.DeadlineError, match="stopped before re-solving a rejected path"):
        for readings in range(60):
            clock.readings = 0
            try:
                npl.plan(robot, start, goal, mode, options=npl.PlanOptions(deadline_s=STEP_S * readings + STEP_S / 2))
            except npl.DeadlineError as e:
                if "re-solving" in str(e):
                    raise
                continue


def test_cli_deadline_refusal_is_one_line_and_exit_3(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "plan.csv"
    rc = main(["plan", "--from", "0,0,0", "--to", "60,60,30", "--deadline", "1e-6", "--out", str(out)])
    _, err = capsys.readouterr()
    assert rc == 3
    assert len(err.strip().splitlines()) == 1
    assert "no plan within 1e-06 s" in err
    assert not out.exists()                                    # nothing written on a refusal


def test_cli_says_when_the_deadline_cut_the_search(clock: JumpingClock, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["plan", "--from", "0,0,0", "--to", "60,60,30", "--mode", "auto", "--deadline", "150"]
    assert main([*argv, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["deadline_reached"] is True
    clock.readings = 0
    assert main(argv) == 0
    assert "NOTE: the search stopped at the planning deadline" in capsys.readouterr().out
    clock.readings = 0
    assert main(["plan", "--from", "0,0,0", "--to", "60,60,30", "--deadline", "1e5", "--json"]) == 0   # not reached
    assert json.loads(capsys.readouterr().out)["deadline_reached"] is False
