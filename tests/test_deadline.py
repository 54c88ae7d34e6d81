"""The planning deadline (``PlanOptions.deadline_s``, ``--deadline``): before any path has
passed the dense check it refuses with DeadlineError; after, it ends the search and the best
checked path is timed, verified and returned.

The deadline is driven by a clock that jumps 100 s at every reading, so that it passes at a
chosen step of the search whatever the machine's speed."""

from __future__ import annotations

import time
from collections.abc import Iterator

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
    assert [a.status for a in cut.attempts].count("deadline") == 1
    stop = next(a for a in cut.attempts if a.status == "deadline")
    assert "search stopped at the 150 s deadline" in stop.note
    assert not reverify(SEED, cut)
    # fewer NLP solves than the free search, so it really was cut short
    solves = [a for a in cut.attempts if a.iterations > 0]
    assert len(solves) < len([a for a in free.attempts if a.iterations > 0])
    assert cut.mode in cut.mode_costs


@pytest.mark.parametrize(("mode", "objective"), [("auto", "smooth"), ("+++", "smooth"), ("+++", "time")])
def test_every_deadline_step_gives_a_refusal_or_a_verified_plan(clock: JumpingClock, mode: str,
                                                                objective: str) -> None:
    """Walk the deadline through the search one reading at a time: each request ends with a
    DeadlineError while no path has been checked, else with a plan that verifies; a deadline
    late enough gives the undisturbed plan."""
    free = npl.plan(SEED, START, GOAL, mode, options=npl.PlanOptions(objective=objective))
    outcomes = []
    for readings in range(12):
        clock.readings = 0
        try:
            r = planned_within(readings, mode, objective)
        except npl.DeadlineError as e:
            assert not any(a.status == "deadline" for a in e.attempts)
            outcomes.append("refused")
            continue
        assert not reverify(SEED, r)
        outcomes.append("cut" if any(a.status == "deadline" for a in r.attempts) else "free")
        if outcomes[-1] == "free":
            assert r.duration_s == pytest.approx(free.duration_s, rel=1e-9)
            assert r.mode == free.mode
    # refusals come first, and no plan is refused once one was returned
    assert outcomes[0] == "refused"
    first_plan = next(i for i, o in enumerate(outcomes) if o != "refused")
    assert all(o != "refused" for o in outcomes[first_plan:])
    assert outcomes[-1] == "free"
    if objective == "time":       # a cut plan keeps the smooth plan: the time rounds were not tried
        clock.readings = 0
        cut = planned_within(first_plan, mode, objective)
        assert cut.kept_smooth
        assert cut.duration_s > free.duration_s


def test_cli_deadline_refusal_is_one_line_and_exit_3(capsys: pytest.CaptureFixture[str],
                                                     tmp_path: pytest.TempPathFactory) -> None:
    out = tmp_path / "plan.csv"  # type: ignore[operator]
    rc = main(["plan", "--from", "0,0,0", "--to", "60,60,30", "--deadline", "1e-6", "--out", str(out)])
    _, err = capsys.readouterr()
    assert rc == 3
    assert len(err.strip().splitlines()) == 1
    assert "no plan within 1e-06 s" in err
    assert not out.exists()                                    # nothing written on a refusal
