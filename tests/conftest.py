"""Shared fixtures and the hypothesis profiles (keep this file small)."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator

import pytest
from hypothesis import settings

from needleplan.robot import Robot

# The suite is reproducible by default (the same examples on every run, so CI is not a
# lottery); `HYPOTHESIS_PROFILE=explore python -m pytest` searches new examples.
settings.register_profile("repeatable", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("explore", deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


@pytest.fixture
def sigint_not_ignored() -> Iterator[None]:
    """SIGINT raises KeyboardInterrupt in this process during the test, and the processes it
    starts begin with SIGINT at its default: a shell starts its background jobs with SIGINT
    ignored (a CI script may run the suite so), and a process keeps an ignored SIGINT
    ignored, so a test that interrupts would otherwise interrupt nothing. (A Python handler,
    unlike an ignored signal, is reset to the default by exec.)"""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.fixture(scope="session")
def robot() -> Robot:
    """The coursework robot (docs/conventions.md): base 290 mm, platform 130 mm, l1 170 mm, l2 130 mm."""
    return Robot.default()


def reverify(robot: Robot, result: object, rate_hz: float = 1500.0) -> list[str]:
    """The reasons the independent verifier gives against ``result`` (a PlanResult or an
    InsertionResult) resampled at ``rate_hz``, a rate the planner did not verify at, with the
    requested start and goal; empty when valid. (A result's own ``verification.ok`` is true by
    construction, so tests check again.)"""
    from needleplan import verify

    smp = result.sample_rate(rate_hz)  # type: ignore[attr-defined]
    source = getattr(result, "approach", result)            # an insertion recovers in its approach
    rep = verify(robot, smp, mode=result.mode, start=result.start, goal=result.goal,  # type: ignore[attr-defined]
                 recover_start=bool(getattr(source, "recovered", ())))
    return rep.reasons
