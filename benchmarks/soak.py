"""Soak: one process planning continuously keeps its memory flat and its plan time steady.

Run:  python benchmarks/soak.py [--minutes 20] [--window-s 60] [--json out.json]

The process cycles through the tail campaign's requests (:mod:`tail`: seven robot geometries,
``auto`` and every fixed mode, plans and refusals alike) with each robot's planner warmed up
first, as a planner in service is. Every window it records the resident set size (VmRSS,
the memory the process holds now, not its peak) and the median plan() time of the window
(wall and CPU).
The first window is the warm-up (caches fill: NLPs per mode and collision slots, grids,
hubs); the goals compare the last window with the second:

- memory flat: RSS at the end within 10 % of RSS after the first window;
- plan time steady: the last window's median CPU time per plan (this process's, which the
  load of other jobs on a shared machine moves far less than the wall time) within 25 % of
  the second window's; the wall-time medians and the load average are printed beside.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from typing import Any

import numpy as np
from _machine import cpu_model  # noqa: E402 - a sibling script module
from tail import geometries, requests  # noqa: E402 - a sibling script module

import needleplan as npl

MEMORY_GOAL = 0.10
TIME_GOAL = 0.25


def rss_mib() -> float:
    """The resident set size of this process now, MiB (Linux /proc; NaN elsewhere)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def run(minutes: float, window_s: float, seed: int = 0) -> dict[str, Any]:
    robots = geometries()
    reqs = requests(700, seed)
    for robot in robots.values():
        npl.get_planner(robot).warm_up()
    windows: list[dict[str, Any]] = []
    end = time.monotonic() + 60.0 * minutes
    k, plans = 0, 0
    while time.monotonic() < end:
        w_end = min(end, time.monotonic() + window_s)
        ms: list[float] = []
        cpu_ms: list[float] = []
        outcomes = {"planned": 0, "refused": 0}
        while time.monotonic() < w_end:
            r = reqs[k % len(reqs)]
            k += 1
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                npl.plan(robots[r["geometry"]], np.array(r["start"]), np.array(r["goal"]), r["mode"])
                outcomes["planned"] += 1
            except npl.InfeasibleError:
                outcomes["refused"] += 1
            ms.append((time.perf_counter() - t0) * 1e3)
            cpu_ms.append((time.process_time() - c0) * 1e3)
        plans += len(ms)
        windows.append({"t_s": round(60.0 * minutes - max(0.0, end - time.monotonic()), 1), "rss_mib": rss_mib(),
                        "plans": len(ms), "median_ms": statistics.median(ms),
                        "cpu_median_ms": statistics.median(cpu_ms), "load1": os.getloadavg()[0],
                        **outcomes})
        w = windows[-1]
        print(f"  {w['t_s']:7.0f} s  RSS {w['rss_mib']:7.1f} MiB  {w['plans']:4d} plans  median {w['median_ms']:6.1f} ms"
              f" (CPU {w['cpu_median_ms']:6.1f} ms)"
              f"  load {w['load1']:.2f}", flush=True)
    if len(windows) < 3:
        raise SystemExit("soak: too short for a verdict (at least three windows)")
    base, last = windows[0], windows[-1]
    growth = last["rss_mib"] / base["rss_mib"] - 1.0
    drift = last["cpu_median_ms"] / windows[1]["cpu_median_ms"] - 1.0
    return {"minutes": minutes, "window_s": window_s, "plans": plans, "windows": windows,
            "rss_growth": growth, "rss_ok": abs(growth) <= MEMORY_GOAL,
            "time_drift": drift, "time_ok": abs(drift) <= TIME_GOAL, "machine": cpu_model()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=20.0)
    ap.add_argument("--window-s", type=float, default=60.0)
    ap.add_argument("--json", metavar="FILE")
    a = ap.parse_args()
    f = run(a.minutes, a.window_s)
    print(f"{f['plans']} plans in {f['minutes']:g} min ({f['machine']}): RSS {f['windows'][0]['rss_mib']:.1f} -> "
          f"{f['windows'][-1]['rss_mib']:.1f} MiB ({100 * f['rss_growth']:+.1f} %, goal within "
          f"{100 * MEMORY_GOAL:.0f} %: {'meets' if f['rss_ok'] else 'MISSES'}); median plan() CPU time "
          f"{f['windows'][1]['cpu_median_ms']:.1f} -> {f['windows'][-1]['cpu_median_ms']:.1f} ms ({100 * f['time_drift']:+.1f} %, "
          f"goal within {100 * TIME_GOAL:.0f} %: {'meets' if f['time_ok'] else 'MISSES'})")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(f, fh, indent=2)


if __name__ == "__main__":
    sys.exit(main())
