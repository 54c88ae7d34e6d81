"""IK throughput on one core: leg solutions (one leg, both branches) per second.

Run on one thread, e.g.::

    OMP_NUM_THREADS=1 python benchmarks/bench_ik.py --poses 1000000

Measures ``kinematics.leg_ik`` on arrays of leg vectors and ``kinematics.ik`` on arrays of
poses (3 leg solutions per pose), against a baseline in the same process: the coursework report's IK.m
written one leg at a time with the ``math`` module. Goal: >= 5 million leg solutions/s.
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from collections.abc import Callable

import numpy as np

from needleplan import kinematics as kin
from needleplan.robot import Robot

GOAL_PER_S = 5e6
#: Issue 16 raised the goal of kinematics.ik (all three legs of each pose).
IK_GOAL_PER_S = 20e6


def _best_time(fn: Callable[[], object], repeat: int) -> float:
    """Shortest wall time of ``repeat`` calls, s (after one warm-up call)."""
    fn()
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def seed_leg_ik(tx: float, ty: float, l1: float, l2: float) -> tuple[float, float, float, float] | None:
    """The coursework report's IK.m for one leg (radians): (theta+, psi+, theta-, psi-) or None."""
    cos_psi = (tx * tx + ty * ty - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if tx * tx + ty * ty >= (l1 + l2) ** 2 or cos_psi < -1:
        return None
    out = []
    for s in (math.sqrt(1 - cos_psi * cos_psi), -math.sqrt(1 - cos_psi * cos_psi)):
        k1, k2 = l1 + l2 * cos_psi, l2 * s
        out += [math.atan2(-k2 * tx + k1 * ty, k1 * tx + k2 * ty), math.atan2(s, cos_psi)]
    return out[0], out[1], out[2], out[3]


def measure(poses: int = 1_000_000, repeat: int = 7, baseline: int = 100_000) -> dict[str, float]:
    """Time the coursework report baseline, ``leg_ik`` and ``ik``; return the figures (times in s, rates per s)."""
    n = poses
    robot = Robot.default()
    rng = np.random.default_rng(0)

    # Reachable leg vectors (d uniform in the annulus of the coursework report leg), as in real use.
    l1, l2 = float(robot.l1[0]), float(robot.l2[0])
    l1a, l2a = np.asarray(l1), np.asarray(l2)        # 0-d arrays, as leg_ik types them
    d = rng.uniform(abs(l1 - l2) + 1.0, l1 + l2 - 1.0, n)
    a = rng.uniform(-math.pi, math.pi, n)
    tx, ty = d * np.cos(a), d * np.sin(a)
    # Poses inside the workspace of the coursework robot.
    q = np.column_stack([rng.uniform(-60, 60, n), rng.uniform(-60, 60, n), rng.uniform(-0.5, 0.5, n)])

    nb = min(baseline, n)
    t_base = _best_time(lambda: [seed_leg_ik(x, y, l1, l2) for x, y in zip(tx[:nb].tolist(), ty[:nb].tolist(), strict=True)], 1)
    t_leg = _best_time(lambda: kin.leg_ik(tx, ty, l1a, l2a), repeat)
    t_ik = _best_time(lambda: kin.ik(robot, q), repeat)

    # The two must agree (a benchmark of wrong answers is worthless).
    th_p, th_m, psi_p, _, _ = kin.leg_ik(tx[:1000], ty[:1000], l1a, l2a)
    ref = np.array([seed_leg_ik(x, y, l1, l2) for x, y in zip(tx[:1000], ty[:1000], strict=True)])
    err = float(np.max(np.abs(np.column_stack([th_p, psi_p, th_m]) - ref[:, :3])))
    return {"poses": n, "repeat": repeat, "baseline_legs": nb, "max_err_rad": err,
            "baseline_s": t_base, "leg_ik_s": t_leg, "ik_s": t_ik,
            "baseline_per_s": nb / t_base, "leg_ik_per_s": n / t_leg, "ik_per_s": 3 * n / t_ik}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--poses", type=int, default=1_000_000, help="batch size (poses or legs), default 1e6")
    ap.add_argument("--repeat", type=int, default=7, help="timed repetitions (best is reported)")
    ap.add_argument("--baseline", type=int, default=100_000, help="legs for the pure-Python baseline")
    args = ap.parse_args()
    f = measure(args.poses, args.repeat, args.baseline)
    n, err = args.poses, f["max_err_rad"]
    t_base, t_leg, t_ik = f["baseline_s"], f["leg_ik_s"], f["ik_s"]
    base_rate, leg_rate, ik_rate = f["baseline_per_s"], f["leg_ik_per_s"], f["ik_per_s"]
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    print(f"batch: {n} legs / {n} poses, best of {args.repeat}; max |leg_ik - seed| = {err:.1e} rad")
    print(f"{'method':<34} {'time_s':>9} {'leg_solutions_per_s':>20} {'vs_baseline':>12}")
    print(f"{'baseline: coursework IK.m, math, 1 leg':<34} {t_base:>9.4f} {base_rate:>20,.0f} {1.0:>11.1f}x")
    print(f"{'kinematics.leg_ik (1 leg, 2 br.)':<34} {t_leg:>9.4f} {leg_rate:>20,.0f} {leg_rate / base_rate:>11.1f}x")
    print(f"{'kinematics.ik (3 legs per pose)':<34} {t_ik:>9.4f} {ik_rate:>20,.0f} {ik_rate / base_rate:>11.1f}x")
    verdict = "meets" if min(leg_rate, ik_rate) >= GOAL_PER_S else "BELOW"
    print(f"goal {GOAL_PER_S:,.0f} leg solutions/s: {verdict} "
          f"(leg_ik {leg_rate / GOAL_PER_S:.2f}x, ik {ik_rate / GOAL_PER_S:.2f}x of goal)")


if __name__ == "__main__":
    main()
