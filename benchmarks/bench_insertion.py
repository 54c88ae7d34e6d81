"""Insertion benchmark: warm time of a full insertion plan (approach, insertion, retraction).

Run:  python benchmarks/bench_insertion.py [--repeats 15]

Cases (coursework robot, start (0, 0, 0)):

* ``single``: target (10, 40) mm through entry (0, 0) mm, with retraction, auto mode;
* ``single, mode +++``: the same in a fixed working mode (one approach solve set);
* ``segment``: target (10, 40) mm, entry chosen on (-40, 0)-(40, -10) mm, from (0, -20, 0) (the
  needle tip outside the skin line), no keep-out (the default needle's platform would cover it);
* ``entry choice only``: :func:`needleplan.needle.choose_entry` of the segment case;
* ``body + two keep-outs``: the robot of examples/data/needle_robot.toml (the patient beyond the
  base's bottom edge, a 150 mm needle), the body of examples/data/brachytherapy.toml, its urethra
  (a circle) and the left pubic arch (a polygon), target (20, -285) mm, the entry chosen on the
  whole outline, with retraction (goal: <= 150 ms warm);
* ``session``: the six targets of examples/data/brachytherapy.toml in order ``fastest``
  (goal: <= 2 s warm).

Each case is run once cold (the first builds the NLP), then ``--repeats`` times; the median
and the best warm wall times are printed with the parts of the plan: the approach
(``PlanResult.plan_ms``), and the rest (insertion timing, sampling at the verification
rate, verification, line checks). Baseline in the same process: ``npl.plan`` of the same
approach alone, so the ratio says what the insertion adds. Goal: <= 100 ms warm (the body case
<= 150 ms, the session <= 2 s; its baseline: the same session in the given order).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from _machine import cpu_model  # noqa: E402 - a sibling script module

import needleplan as npl
from needleplan import kinematics as kin
from needleplan import needle

GOAL_MS = 100.0
BODY_GOAL_MS = 150.0
SESSION_GOAL_MS = 2000.0
DATA = Path(__file__).resolve().parents[1] / "examples" / "data"
ARCH = ((-75, -262), (-45, -262), (-40, -300), (-70, -310))


def machine() -> str:
    return f"{cpu_model()}, Python {platform.python_version()}, numpy {np.__version__}"


def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, list[float], Any]:
    """Cold time (ms), warm times (ms) and the last result."""
    t0 = time.perf_counter()
    out = fn()
    cold = (time.perf_counter() - t0) * 1e3
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        warm.append((time.perf_counter() - t0) * 1e3)
    return cold, warm, out


def measure(repeats: int = 15) -> dict[str, object]:
    """Cold and warm times (ms) of each case, with the approach/rest split, and the baseline."""
    robot = npl.Robot.default()
    segment = ((-40.0, 0.0), (40.0, -10.0))
    modes = [(m, float(np.sign(kin.type2_index(robot, (0, 0, 0), m)))) for m in kin.MODES]
    cases: list[tuple[str, Callable[[], Any]]] = [
        ("single", lambda: npl.plan_insertion(robot, (10.0, 40.0), entry=(0.0, 0.0), retract=True)),
        ("single, mode +++", lambda: npl.plan_insertion(robot, (10.0, 40.0), entry=(0.0, 0.0), retract=True,
                                                         mode="+++")),
        ("segment", lambda: npl.plan_insertion(robot, (10.0, 40.0), entry_segment=segment, retract=True,
                                               start=(0.0, -20.0, 0.0))),
        ("entry choice only", lambda: needle.choose_entry(robot, (10.0, 40.0), segment, modes=modes)),
    ]
    spec = npl.read_session(DATA / "brachytherapy.toml")
    patient = npl.Robot.from_toml(DATA / "needle_robot.toml")
    keep = [spec.avoid[0], npl.Polygon(ARCH)]
    cases.append(("body + two keep-outs", lambda: npl.plan_insertion(patient, (20.0, -285.0), body=spec.body,
                                                                      avoid=keep, retract=True)))
    out: dict[str, object] = {"repeats": repeats, "cases": {}}
    for name, fn in cases:
        cold, warm, res = timed(fn, repeats)
        case: dict[str, object] = {"cold_ms": cold, "median_ms": statistics.median(warm), "best_ms": min(warm)}
        if isinstance(res, needle.InsertionResult):
            case.update(approach_ms=res.approach.plan_ms, rest_ms=res.plan_ms - res.approach.plan_ms)
        out["cases"][name] = case  # type: ignore[index]
    session_repeats = max(3, repeats // 3)
    cold, warm, ses = timed(lambda: spec.plan(patient), session_repeats)
    _, warm_given, _ = timed(lambda: spec.plan(patient, order="given"), session_repeats)
    out["session"] = {"cold_ms": cold, "median_ms": statistics.median(warm), "best_ms": min(warm),
                      "repeats": session_repeats, "targets": len(spec.targets), "plans": len(spec.targets) * (
                          len(spec.targets) + 1) // 2, "given_median_ms": statistics.median(warm_given),
                      "duration_s": ses.duration_s, "given_duration_s": replace(spec, order="given").plan(
                          patient).duration_s}
    line = needle.insertion_line(robot, (0.0, 0.0), (10.0, 40.0), 10.0)
    _, warm, _ = timed(lambda: npl.plan(robot, (0.0, 0.0, 0.0), line.pre_pose), repeats)
    base = statistics.median(warm)
    _, warm_ins, _ = timed(lambda: npl.plan_insertion(robot, (10.0, 40.0), entry=(0.0, 0.0), retract=True),
                           repeats)
    out.update(baseline_approach_ms=base, single_again_median_ms=statistics.median(warm_ins),
               ratio_to_baseline=statistics.median(warm_ins) / base)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=15, help="warm repetitions (default 15)")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    f = measure(args.repeats)
    print(f"{'case':<20} {'cold ms':>8} {'median ms':>10} {'best ms':>8} {'approach ms':>12} {'rest ms':>8} "
          f"{'goal':>6}")
    for name, c in f["cases"].items():  # type: ignore[union-attr]
        if "approach_ms" in c:
            parts = f"{c['approach_ms']:12.1f} {c['rest_ms']:8.1f}"
            goal = BODY_GOAL_MS if name.startswith("body") else GOAL_MS
            ok = "met" if c["median_ms"] <= goal else "missed"
        else:
            parts = f"{'-':>12} {'-':>8}"
            ok = "-"
        print(f"{name:<20} {c['cold_ms']:8.1f} {c['median_ms']:10.1f} {c['best_ms']:8.1f} {parts} {ok:>6}")
    print(f"baseline npl.plan of the same approach alone: median {f['baseline_approach_ms']:.1f} ms; the whole "
          f"insertion task takes {f['ratio_to_baseline']:.2f}x that (goal {GOAL_MS:g} ms for the whole task)")
    ss = f["session"]
    print(f"session of {ss['targets']} targets, order fastest: cold {ss['cold_ms']:.0f} ms, median {ss['median_ms']:.0f} ms "
          f"(goal {SESSION_GOAL_MS:g} ms; the given order {ss['given_median_ms']:.0f} ms); motion {ss['duration_s']:.2f} s "
          f"(given order {ss['given_duration_s']:.2f} s)")


if __name__ == "__main__":
    main()
