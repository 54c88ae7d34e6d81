"""Planning from many threads at once gives the same answers as planning serially
(byte-identical CSV text), also when the robot's NLP and caches are first built under
contention, and for insertions."""

from __future__ import annotations

import dataclasses
import math
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from needleplan import plan
from needleplan.errors import InfeasibleError
from needleplan.io import samples_to_csv_text
from needleplan.needle import plan_insertion
from needleplan.robot import PlanningMargins, Robot

RATE_HZ = 100.0
THREADS = 8


def _requests() -> list[tuple[tuple[float, float, float], tuple[float, float, float], str | None]]:
    rng = np.random.default_rng(2024)
    out = []
    for k in range(16):
        s = (float(rng.uniform(-60, 60)), float(rng.uniform(-60, 60)), math.radians(float(rng.uniform(-25, 25))))
        g = (float(rng.uniform(-60, 60)), float(rng.uniform(-60, 60)), math.radians(float(rng.uniform(-25, 25))))
        out.append((s, g, None if k % 3 else "+++"))
    return out


REQUESTS = _requests()
INSERTIONS = [
    dict(target=(10.0, 40.0), entry=(0.0, 0.0)),
    dict(target=(-20.0, 30.0), entry_segment=((-50.0, -10.0), (10.0, -20.0)), avoid=[(-300.0, 200.0, 4.0)],
         start=(0.0, -30.0, 0.0)),
    dict(target=(25.0, 20.0), entry=(15.0, -15.0), retract=True, start=(10.0, -30.0, -0.1)),
    dict(target=(0.0, 50.0), entry_segment=((-30.0, 0.0), (30.0, 0.0)), retract=True),
]


def answer(robot: Robot, req: tuple) -> str:
    """CSV text of a plan, or the refusal (class and message) — both must repeat."""
    s, g, m = req
    try:
        return samples_to_csv_text(plan(robot, s, g, m).sample_rate(RATE_HZ))
    except InfeasibleError as exc:
        return f"refused: {type(exc).__name__}: {exc}"


def insert_answer(robot: Robot, kw: dict) -> str:
    try:
        return samples_to_csv_text(plan_insertion(robot, **kw).sample_rate(RATE_HZ))
    except InfeasibleError as exc:
        return f"refused: {type(exc).__name__}: {exc}"


def run_threads(fn, items: list) -> list:
    """Run ``fn`` on every item from THREADS threads; the first THREADS calls wait for each
    other at a barrier so that they really overlap."""
    barrier = threading.Barrier(THREADS)

    def gated(item):
        try:
            barrier.wait(timeout=30)
        except threading.BrokenBarrierError:
            pass
        return fn(item)

    with ThreadPoolExecutor(THREADS) as ex:
        futures = [ex.submit(gated if k < THREADS else fn, it) for k, it in enumerate(items)]
        return [f.result(timeout=300) for f in futures]


def test_threads_equal_serial(robot: Robot) -> None:
    serial = [answer(robot, r) for r in REQUESTS]
    assert sum(not s.startswith("refused") for s in serial) >= 8          # mostly plans, not refusals
    threaded = run_threads(lambda r: answer(robot, r), REQUESTS * 2)
    assert threaded == serial * 2


def test_first_use_under_contention() -> None:
    """A robot variant whose NLP, hubs and grids are built only inside the threads."""
    def fresh() -> Robot:
        return dataclasses.replace(Robot.default(), planning=PlanningMargins(reach_margin_mm=5.5))

    threaded = run_threads(lambda r: answer(fresh(), r), REQUESTS)
    serial = [answer(fresh(), r) for r in REQUESTS]
    assert threaded == serial
    assert any(not s.startswith("refused") for s in serial)


def test_first_use_of_distinct_robots_in_threads() -> None:
    """Eight different robots built at once, each planning its own move."""
    robots = [dataclasses.replace(Robot.default(), planning=PlanningMargins(reach_margin_mm=4.0 + 0.125 * k))
              for k in range(THREADS)]
    req = REQUESTS[0]
    threaded = run_threads(lambda r: answer(r, req), robots)
    assert threaded == [answer(r, req) for r in robots]


@pytest.mark.parametrize("fresh", [False, True])
def test_insertions_from_threads(robot: Robot, fresh: bool) -> None:
    def rb() -> Robot:
        return dataclasses.replace(Robot.default(), planning=PlanningMargins(reach_margin_mm=6.0)) if fresh else robot

    items = INSERTIONS * 2
    threaded = run_threads(lambda kw: insert_answer(rb(), kw), items)
    serial = [insert_answer(rb(), kw) for kw in INSERTIONS]
    assert threaded == serial * 2
    assert sum(not s.startswith("refused") for s in serial) >= 3
