"""Animation benchmark: the reference move (0, 0, 0) -> (60 mm, 60 mm, 30 deg) as a GIF.

Run:  python benchmarks/bench_animation.py [--repeats 3]

Times :func:`needleplan.render_animation` of the planned move at 20 frames/s and the default
frame size (640 x 640 px), samples at the command line's rate for animations (100 Hz):
drawing every frame, encoding the GIF and writing it. The plan itself is not timed; its warm
plan() time is the baseline printed beside. Goal: <= 3 s.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import needleplan as npl

GOAL_S = 3.0
FPS = 20.0
SIZE_PX = (640, 640)


def measure(repeats: int = 3) -> dict[str, Any]:
    robot = npl.Robot.default()
    start, goal = npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)
    npl.plan(robot, start, goal)                                   # build the NLP
    t0 = time.perf_counter()
    result = npl.plan(robot, start, goal)
    plan_ms = (time.perf_counter() - t0) * 1e3
    samples = result.sample_rate(100.0)
    times, frames, size = [], 0, 0
    with tempfile.TemporaryDirectory(prefix="needleplan_bench_anim_") as tmp:
        for k in range(repeats + 1):                               # the first run loads fonts: not counted
            path = Path(tmp) / f"a{k}.gif"
            t0 = time.perf_counter()
            frames = npl.render_animation(robot, samples, path, mode=result.mode, fps=FPS, size_px=SIZE_PX)
            if k:
                times.append(time.perf_counter() - t0)
            size = path.stat().st_size
    return {"median_s": statistics.median(times), "max_s": max(times), "first_repeats": repeats, "frames": frames,
            "fps": FPS, "size_px": SIZE_PX, "bytes": size, "duration_s": result.duration_s, "plan_ms": plan_ms}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    f = measure(ap.parse_args().repeats)
    print(f"reference move ({f['duration_s']:.3f} s) at {f['fps']:g} frames/s, {f['size_px'][0]}x{f['size_px'][1]} px: "
          f"{f['frames']} frames in {f['median_s']:.2f} s median (max {f['max_s']:.2f}), {f['bytes'] / 1e6:.1f} MB; "
          f"goal <= {GOAL_S:g} s; warm plan() {f['plan_ms']:.0f} ms")


if __name__ == "__main__":
    main()
