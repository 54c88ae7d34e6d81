"""05: a batch of moves from one start to many random goals, with the refusals explained.

    python examples/05_batch.py [OUTPUT_FOLDER] [COUNT]

Draws COUNT (default 20) random goals around the workspace (a fixed seed, so every run is
the same), plans each from (0 mm, 0 mm, 0 deg) with one reusable Planner, and reports how
many were planned and why the others were refused (unreachable, inside a margin, behind a
type-2 singularity, no feasible mode, solver failed), with planning times and durations.
Writes batch.csv (one row per goal) into OUTPUT_FOLDER ($NEEDLEPLAN_OUT, else a new
temporary folder).
"""

from __future__ import annotations

import csv
import os
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

import needleplan as npl


def output_folder() -> Path:
    """First argument, else $NEEDLEPLAN_OUT, else a new temporary folder."""
    given = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("NEEDLEPLAN_OUT")
    out = Path(given) if given else Path(tempfile.mkdtemp(prefix="needleplan_05_"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def main(out: Path, count: int) -> None:
    robot = npl.Robot.default()
    planner = npl.Planner(robot)
    start = npl.Pose.from_deg(0.0, 0.0, 0.0)
    rng = np.random.default_rng(4)
    goals = np.column_stack([rng.uniform(-130.0, 130.0, count), rng.uniform(-130.0, 130.0, count),
                             np.radians(rng.uniform(-45.0, 45.0, count))])     # mm, mm, rad

    rows = []
    reasons: Counter[str] = Counter()
    examples: dict[str, str] = {}
    t0 = time.perf_counter()
    for g in goals:
        t1 = time.perf_counter()
        row = {"x_mm": g[0], "y_mm": g[1], "phi_deg": np.degrees(g[2])}
        try:
            r = planner.plan(start, g)
        except npl.InfeasibleError as exc:                 # a refusal says which and why
            kind = type(exc).__name__
            reasons[kind] += 1
            examples.setdefault(kind, str(exc))
            row.update(status="refused", reason=kind, mode="", duration_s="", plan_ms=(time.perf_counter() - t1) * 1e3)
        else:
            row.update(status="planned", reason="", mode=r.mode, duration_s=r.duration_s, plan_ms=r.plan_ms)
        rows.append(row)
    wall = time.perf_counter() - t0

    planned = [r for r in rows if r["status"] == "planned"]
    print(f"{count} random goals from (0 mm, 0 mm, 0 deg): {len(planned)} planned, "
          f"{count - len(planned)} refused, in {wall:.2f} s")
    if planned:
        ms = np.array([r["plan_ms"] for r in planned])
        dur = np.array([r["duration_s"] for r in planned])
        modes = Counter(r["mode"] for r in planned)
        print(f"  plan time: median {np.median(ms):.0f} ms, max {np.max(ms):.0f} ms")
        print(f"  motion duration: {np.min(dur):.3f} .. {np.max(dur):.3f} s (median {np.median(dur):.3f} s)")
        print("  working modes chosen: " + ", ".join(f"{m} x{n}" for m, n in modes.most_common()))
    for kind, n in reasons.most_common():
        text = examples[kind]
        print(f"  refused x{n}: {kind}, e.g. {text[:160]}{'...' if len(text) > 160 else ''}")

    path = out / "batch.csv"
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}")


if __name__ == "__main__":
    main(output_folder(), int(sys.argv[2]) if len(sys.argv) > 2 else 20)
