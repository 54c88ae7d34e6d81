"""The planner's objectives side by side: ``smooth`` (the default) and ``time``.

Run:  python benchmarks/bench_objective.py [--repeats 3] [--pairs 10] [--short 10] [--json out.json]

On the reference move (0,0,0) → (60 mm, 60 mm, 30°) in mode +++, on connected-but-not-straight pairs (:func:`moves.hard_pairs`, each
in its drawn mode) and on short moves (:func:`moves.short_moves`, in the mode their plan chose),
each request is planned with both objectives: the warm plan() time (median of ``repeats``, after
one plan that builds what it needs), the durations, the ratio time / smooth, whether the time
objective improved on the smooth plan (its path replaced the smooth one), and the independent
verifier's verdict on the time objective's motion at 1000 Hz. The cold figure is the first
time-objective plan in the process (it builds the time NLP).

:func:`measure` returns the figures, :func:`rows` the table's rows (what, figure, goal).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np
from moves import hard_pairs, short_moves

import needleplan as npl
from needleplan.errors import InfeasibleError

SMOOTH, TIME = npl.PlanOptions(), npl.PlanOptions(objective="time")


def _warm(robot: npl.Robot, a: Any, b: Any, mode: str | None, options: npl.PlanOptions,
          repeats: int) -> tuple[npl.PlanResult, float]:
    """The plan and its warm plan() time, ms (median of ``repeats`` after a first plan)."""
    r = npl.plan(robot, a, b, mode, options=options)
    ms = []
    for _ in range(repeats):
        t = time.perf_counter()
        r = npl.plan(robot, a, b, mode, options=options)
        ms.append((time.perf_counter() - t) * 1e3)
    return r, statistics.median(ms)


def compare(robot: npl.Robot, a: Any, b: Any, mode: str | None, repeats: int) -> dict[str, Any] | None:
    """Both objectives on one request (None when it is refused)."""
    try:
        smooth, smooth_ms = _warm(robot, a, b, mode, SMOOTH, repeats)
        timed, time_ms = _warm(robot, a, b, mode, TIME, repeats)
    except InfeasibleError:
        return None
    rep = npl.verify(robot, timed.sample_rate(1000.0), mode=timed.mode, start=timed.start, goal=timed.goal)
    return {"smooth_s": smooth.duration_s, "time_s": timed.duration_s, "ratio": timed.duration_s / smooth.duration_s,
            "improved": not timed.kept_smooth, "verified": rep.ok, "smooth_ms": smooth_ms, "time_ms": time_ms,
            "mode": timed.mode}


def measure(repeats: int = 3, pairs: int = 10, short: int = 10) -> dict[str, Any]:
    """Figures: the cold time-objective plan, the reference move, and the summary over every move."""
    robot = npl.Robot.default()
    ref = (npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30))
    npl.plan(robot, *ref, "+++")                       # the path NLP exists: cold = the time NLP's build
    t = time.perf_counter()
    npl.plan(robot, *ref, "+++", options=TIME)
    cold_ms = (time.perf_counter() - t) * 1e3
    requests: list[tuple[str, Any, Any, str | None]] = [("reference", *ref, "+++")]
    requests += [("pair", a, b, m) for a, b, m in hard_pairs(robot, pairs)]
    requests += [("short", r.start, r.goal, r.mode) for r in short_moves(robot, short)]
    moves = []
    for kind, a, b, mode in requests:
        c = compare(robot, a, b, mode, repeats)
        if c is not None:
            moves.append({"kind": kind, **c})
    ratios = [m["ratio"] for m in moves]
    return {
        "cold_time_plan_ms": cold_ms,
        "reference": moves[0],
        "moves": len(moves), "refused": len(requests) - len(moves),
        "smooth_ms_median": statistics.median(m["smooth_ms"] for m in moves),
        "time_ms_median": statistics.median(m["time_ms"] for m in moves),
        "ratio_median": statistics.median(ratios), "ratio_max": max(ratios), "ratio_min": min(ratios),
        "improved": sum(m["improved"] for m in moves), "verified": sum(m["verified"] for m in moves),
        "per_kind": {k: {"moves": len(sel), "ratio_median": statistics.median(m["ratio"] for m in sel),
                         "improved": sum(m["improved"] for m in sel)}
                     for k in ("pair", "short") if (sel := [m for m in moves if m["kind"] == k])},
        "all": moves,
    }


def rows(f: dict[str, Any]) -> list[tuple[str, str, str]]:
    """The table's rows: (what, figure, goal)."""
    s = f["reference"]
    out = [
        ("Plan, reference move +++, warm median, objective smooth", f"{s['smooth_ms']:.1f} ms", "-"),
        ("Plan, reference move +++, warm median, objective time", f"{s['time_ms']:.1f} ms", "≤ 100 ms"),
        ("Plan, objective time, cold (builds the time NLP)", f"{f['cold_time_plan_ms']:.0f} ms", "-"),
        ("Duration, reference move +++: time / smooth", f"{s['time_s']:.3f} / {s['smooth_s']:.3f} s = {s['ratio']:.3f}",
         "< 1"),
        (f"Plan over {f['moves']} moves, warm median: smooth / time",
         f"{f['smooth_ms_median']:.1f} / {f['time_ms_median']:.1f} ms", "time ≤ 100 ms"),
        (f"Duration time / smooth over {f['moves']} moves: median, max",
         f"{f['ratio_median']:.3f}, {f['ratio_max']:.3f}", "max ≤ 1 (never slower)"),
        ("Time objective improved on the smooth plan", f"{f['improved']} / {f['moves']}", "-"),
        ("Time objective verified (independent verifier, 1000 Hz)", f"{f['verified']} / {f['moves']}", "all"),
    ]
    for k, v in f["per_kind"].items():
        out.append((f"Duration time / smooth, {k} moves ({v['moves']}): median; improved",
                    f"{v['ratio_median']:.3f}; {v['improved']}", "-"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--pairs", type=int, default=10)
    ap.add_argument("--short", type=int, default=10)
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args()
    f = measure(args.repeats, args.pairs, args.short)
    table = rows(f)
    width = max(len(w) for w, _, _ in table)
    for what, fig, goal in table:
        print(f"{what:<{width}}  {fig:<28} {goal}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(f, fh, indent=2, default=lambda x: x.tolist() if isinstance(x, np.ndarray) else str(x))


if __name__ == "__main__":
    main()
