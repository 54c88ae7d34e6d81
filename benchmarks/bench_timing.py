"""Time-law benchmark: monotonicity in the limits, the jerk-to-infinity limit, and what each
"time both, keep the faster" branch of the time law pays.

Run:  python benchmarks/bench_timing.py [--monotonicity 200] [--json out.json]

* monotonicity: random paths in the coursework robot's +++ workspace (short, medium and long, bent),
  random per-joint limits (0.5 to 2 times the defaults), one limit raised (one joint or all, by
  1.05 to 20 times): the duration after / before, its largest value and how many are over 1.01;
* jerk to infinity: the plans' paths timed with the jerk limit at 100 times the default,
  against TOPP-RA's velocity-and-acceleration optimum on the same path (bench extra);
* branches: each path timed by the whole time law and with one branch removed (a base
  generator, one of the two maps w(u) of the ruckig sections, the minimum-time refinement
  of short moves): on how many paths the branch wins by more than 0.5 %, by how much (the
  duration without it / with it) and what it costs; at the default limits and at random
  per-joint limits.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import statistics
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.path import Path, polyline_control_points
from needleplan.timing import Generator, parameterize
from needleplan.timing.phase_plane import PhasePlane
from needleplan.timing.sections import RuckigSections

#: A branch wins where the whole law is faster than without it by more than this share.
WINS_ABOVE = 0.005


def with_limits(robot: npl.Robot, factors: np.ndarray) -> npl.Robot:
    """The robot with each joint's velocity, acceleration and jerk limit multiplied by
    ``factors`` (3 rows: velocity, acceleration, jerk; 3 columns: joints)."""
    lim = robot.limits
    scaled = [tuple(float(x * k) for x, k in zip(base, f, strict=True)) for base, f in
              zip((lim.max_velocity_rad_s, lim.max_acceleration_rad_s2, lim.max_jerk_rad_s3), factors, strict=True)]
    return dataclasses.replace(robot, limits=dataclasses.replace(
        lim, max_velocity_rad_s=scaled[0], max_acceleration_rad_s2=scaled[1], max_jerk_rad_s3=scaled[2]))


def random_path(robot: npl.Robot, rng: np.random.Generator) -> tuple[Path, str]:
    """A short, medium or long bent path inside the +++ workspace with room to spare."""
    while True:
        a = rng.uniform([-60.0, -60.0, -0.4], [60.0, 60.0, 0.4])
        b = a + rng.uniform(-1, 1, 3) * rng.choice([8.0, 30.0, 80.0]) * np.array([1.0, 1.0, 0.01])
        mid = (a + b) / 2 + rng.normal(0, 5, 3) * np.array([1.0, 1.0, 0.01])
        path = Path(polyline_control_points(np.stack([a, mid, b]), 10))
        q = path.evaluate(np.linspace(0.0, path.spans, 200))
        if np.min(kin.reach_margins(robot, q)) > 6.0 and np.all(kin.type2_index(robot, q, "+++") > 0.3):
            return path, "+++"


def monotonicity(cases: int, seed: int = 0) -> dict[str, Any]:
    """Raise one limit (of one joint or all) and time the same path again (see the module
    docstring): the ratios after / before."""
    robot = npl.Robot.default()
    rng = np.random.default_rng(seed)
    ratios, worst = [], None
    for _ in range(cases):
        path, mode = random_path(robot, rng)
        base = rng.uniform(0.5, 2.0, (3, 3))
        row, joint = int(rng.integers(0, 3)), int(rng.integers(-1, 3))
        factor = float(np.exp(rng.uniform(np.log(1.05), np.log(20.0))))
        raised = base.copy()
        if joint < 0:
            raised[row] *= factor
        else:
            raised[row, joint] *= factor
        before = npl.time_parameterize(with_limits(robot, base), path, mode).duration_s
        after = npl.time_parameterize(with_limits(robot, raised), path, mode).duration_s
        ratios.append(after / before)
        if worst is None or ratios[-1] > worst["ratio"]:
            worst = {"ratio": ratios[-1], "limit": ("velocity", "acceleration", "jerk")[row],
                     "joint": "all" if joint < 0 else joint + 1, "factor": factor}
    r = np.array(ratios)
    return {"cases": cases, "max": float(r.max()), "median": float(np.median(r)),
            "over_1_01": int(np.sum(r > 1.01)), "slower_at_all": int(np.sum(r > 1.0 + 1e-9)), "worst": worst}


def jerk_to_infinity(plans: Sequence[npl.PlanResult], topp: Callable[[npl.Robot, Any], float | None],
                     factor: float = 100.0) -> dict[str, Any] | None:
    """Each plan's path timed with the jerk limit at ``factor`` times, over TOPP-RA's optimum."""
    robot = npl.Robot.default()
    generous = with_limits(robot, np.array([[1.0] * 3, [1.0] * 3, [factor] * 3]))
    ratios = []
    for r in plans:
        if r.duration_s <= 0:
            continue
        ref = topp(generous, r)
        if ref is None:
            continue
        ratios.append(npl.time_parameterize(generous, r.path, r.mode).duration_s / ref)
    if not ratios:
        return None
    return {"paths": len(ratios), "median": statistics.median(ratios), "max": max(ratios)}


@dataclasses.dataclass(frozen=True)
class Branch:
    """A time law with one branch removed: its generators, minimum-time policy and the share
    within which base laws are refined (None: the default)."""

    name: str
    generators: tuple[Generator, ...] | None
    minimum_time: bool | None = None
    refine_within: float | None = None


BRANCHES = (
    Branch("phase-plane generator", (RuckigSections(),)),
    Branch("ruckig-sections generator", (PhasePlane(),)),
    Branch("sections' velocity map w(u)", (PhasePlane(), RuckigSections(maps=("curvature",)))),
    Branch("sections' curvature map w(u)", (PhasePlane(), RuckigSections(maps=("velocity",)))),
    Branch("sections merged at the ends", (PhasePlane(), RuckigSections(merge=(False,)))),
    Branch("sections left unmerged", (PhasePlane(), RuckigSections(merge=(True,)))),
    Branch("minimum-time refinement of short moves", None, minimum_time=False),
    Branch("minimum-time refinement of the other base laws within 5 %", None, refine_within=0.0),
)


@contextlib.contextmanager
def refining_within(share: float | None) -> Iterator[None]:
    """Base laws within ``share`` of the fastest refined meanwhile (None: unchanged)."""
    old = parameterize.REFINE_WITHIN
    parameterize.REFINE_WITHIN = old if share is None else share
    try:
        yield
    finally:
        parameterize.REFINE_WITHIN = old


def limit_sets(count: int, seed: int = 5) -> list[np.ndarray]:
    """Per-joint limit factors (3 x 3: velocity, acceleration, jerk rows) to measure the
    branches under: the defaults, ``count`` random sets (0.3 to 3 times), acceleration 10
    times and jerk 0.3 times (a move the jerk limit dominates)."""
    rng = np.random.default_rng(seed)
    return ([np.ones((3, 3))] + [np.exp(rng.uniform(np.log(0.3), np.log(3.0), (3, 3))) for _ in range(count)]
            + [np.array([[1.0] * 3, [10.0] * 3, [1.0] * 3]), np.array([[1.0] * 3, [1.0] * 3, [0.3] * 3])])


def branch_cases(plans: Sequence[npl.PlanResult], random_sets: int) -> list[tuple[npl.Robot, Path, str]]:
    """(robot, path, mode) of every moving plan under every set of :func:`limit_sets`."""
    robot = npl.Robot.default()
    return [(with_limits(robot, f), r.path, r.mode) for f in limit_sets(random_sets) for r in plans
            if r.duration_s > 0]


def branches(cases: Sequence[tuple[npl.Robot, Path, str]]) -> dict[str, Any]:
    """What each branch pays on ``cases`` (robot, path, mode): wins (> WINS_ABOVE), the gain
    when it wins (the duration without it / with it: median and max), the cases where it
    costs more than WINS_ABOVE, and the time it takes."""
    whole, whole_ms = [], []
    for r, path, mode in cases:
        t0 = time.perf_counter()
        whole.append(npl.time_parameterize(r, path, mode).duration_s)
        whole_ms.append((time.perf_counter() - t0) * 1e3)
    out: dict[str, Any] = {"cases": len(cases), "whole_ms_median": statistics.median(whole_ms), "branches": {}}
    for b in BRANCHES:
        gains, ms = [], []
        for (r, path, mode), full in zip(cases, whole, strict=True):
            t0 = time.perf_counter()
            with refining_within(b.refine_within):
                without = npl.time_parameterize(r, path, mode, generators=b.generators,
                                                minimum_time=b.minimum_time).duration_s
            ms.append((time.perf_counter() - t0) * 1e3)
            gains.append(without / full)
        g = np.array(gains)
        wins = g > 1.0 + WINS_ABOVE
        out["branches"][b.name] = {
            "wins": int(np.sum(wins)), "gain_median": float(np.median(g[wins])) if wins.any() else 1.0,
            "gain_max": float(np.max(g)), "costs": int(np.sum(g < 1.0 - WINS_ABOVE)),
            "saves_ms_median": statistics.median(whole_ms) - statistics.median(ms)}
    return out


def main() -> None:
    from moves import hard_pairs, short_moves, topp_duration, topp_samples  # noqa: E402 - a sibling module

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--monotonicity", type=int, default=200)
    ap.add_argument("--json")
    args = ap.parse_args()
    robot = npl.Robot.default()
    plans = topp_samples(robot, hard_pairs(robot, 20))
    short = short_moves(robot, 30)
    f = {"monotonicity": monotonicity(args.monotonicity), "jerk_to_infinity": jerk_to_infinity(plans, topp_duration),
         "branches": branches(branch_cases(plans + short, 4))}
    print(json.dumps(f, indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(f, fh, indent=2)


if __name__ == "__main__":
    main()
