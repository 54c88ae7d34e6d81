"""Planner benchmark: warm NLP and plan() times, CLI wall time, hard pairs, TOPP-RA ratio.

Run:  python benchmarks/bench_plan.py [--repeats 30] [--pairs 60] [--json out.json]

* seed move (0,0,0) -> (60,60,30 deg): cold plan (builds the NLP), then warm medians of the
  whole plan() and of its NLP solves (per solve and per plan);
* the CLI command ``needleplan plan --from 0,0,0 --to 60,60,30`` wall time (fresh process);
* connected-but-not-straight pairs: random start/goal pairs in one working mode whose
  straight line breaks a margin or the type-2 bound, but that a grid search over feasible
  poses (5 mm, 2.5 deg cells) connects; success rate and median plan time, against the
  baseline "straight line + ruckig" (our own time law on the straight path, verified);
* duration against the time-optimal duration along the same path under the velocity and
  acceleration limits alone (TOPP-RA; needs the bench extra: pip install -e '.[bench]').

Ratios are measured in the same process; the machine is printed with the figures.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import statistics
import subprocess
import sys
import time

import numpy as np

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.errors import InfeasibleError
from needleplan.path import Path, straight_control_points
from needleplan.planner import check_path, get_planner
from needleplan.timing import timed_samples
from needleplan.verification import verify


def machine() -> str:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def seed_move(robot: npl.Robot, repeats: int) -> dict[str, float]:
    start, goal = npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)
    t = time.perf_counter()
    r = npl.plan(robot, start, goal)
    cold_ms = (time.perf_counter() - t) * 1e3
    whole, nlp_plan, nlp_solve, iters = [], [], [], []
    for _ in range(repeats):
        t = time.perf_counter()
        r = npl.plan(robot, start, goal)
        whole.append((time.perf_counter() - t) * 1e3)
        nlp_plan.append(r.nlp_ms)
        solves = [a for a in r.attempts if a.iterations > 0]
        nlp_solve.extend(a.solve_ms for a in solves)
        iters.extend(a.iterations for a in solves)
    chosen = [a.solve_ms for a in r.attempts if a.mode == r.mode and a.iterations > 0]
    return {
        "cold_plan_ms": cold_ms,
        "warm_plan_ms_median": statistics.median(whole),
        "warm_nlp_per_plan_ms_median": statistics.median(nlp_plan),
        "warm_nlp_per_solve_ms_median": statistics.median(nlp_solve),
        "nlp_solves_per_plan": len(nlp_solve) / repeats,
        "nlp_iterations_median": statistics.median(iters),
        "chosen_mode_solve_ms": chosen[-1] if chosen else float("nan"),
        "mode": r.mode, "duration_s": r.duration_s,
    }


def cli_wall(repeats: int = 5) -> float:
    cmd = [sys.executable, "-m", "needleplan.cli", "plan", "--from", "0,0,0", "--to", "60,60,30"]
    walls = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        walls.append(time.perf_counter() - t)
    return statistics.median(walls)


def _grid_connected(robot: npl.Robot, mode: str, sign: float, a: np.ndarray, b: np.ndarray) -> bool:
    """Breadth-first search over feasible grid cells (5 mm, 2.5 deg) from a to b."""
    xs = np.arange(-180.0, 180.1, 5.0)
    ph = np.radians(np.arange(-80.0, 80.1, 2.5))
    grid = np.stack(np.meshgrid(xs, xs, ph, indexing="ij"), -1)
    q = grid.reshape(-1, 3)
    ok = np.min(kin.reach_margins(robot, q), axis=1) >= robot.planning.reach_margin_mm + 1.0
    with np.errstate(invalid="ignore"):
        idx = sign * kin.type2_index(robot, q, mode)
    ok &= np.nan_to_num(idx, nan=-1.0) >= robot.planning.type2_min + 0.02
    ok = ok.reshape(grid.shape[:3])

    def cell(p: np.ndarray) -> tuple[int, int, int]:
        return (int(round((p[0] + 180) / 5)), int(round((p[1] + 180) / 5)),
                int(round((np.degrees(p[2]) + 80) / 2.5)))

    ca, cb = cell(a), cell(b)
    shape = ok.shape
    if not all(0 <= c < n for c, n in zip(ca + cb, shape + shape, strict=True)) or not ok[ca] or not ok[cb]:
        return False
    seen = np.zeros_like(ok)
    seen[ca] = True
    todo = collections.deque([ca])
    while todo:
        c = todo.popleft()
        if c == cb:
            return True
        for d in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)):
            n = (c[0] + d[0], c[1] + d[1], c[2] + d[2])
            if all(0 <= n[k] < shape[k] for k in range(3)) and ok[n] and not seen[n]:
                seen[n] = True
                todo.append(n)
    return False


def hard_pairs(robot: npl.Robot, count: int, seed: int = 7) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """Pairs whose straight line fails the margins but that the grid search connects."""
    rng = np.random.default_rng(seed)
    out: list[tuple[np.ndarray, np.ndarray, str]] = []
    planner = get_planner(robot)
    while len(out) < count:
        mode = str(rng.choice(kin.MODES))
        a = rng.uniform([-150, -150, -1.2], [150, 150, 1.2])
        b = rng.uniform([-150, -150, -1.2], [150, 150, 1.2])
        ends = np.stack([a, b])
        if np.min(kin.reach_margins(robot, ends)) < robot.planning.reach_margin_mm + 2:
            continue
        idx = kin.type2_index(robot, ends, mode)
        if idx[0] * idx[1] <= 0 or np.min(np.abs(idx)) < robot.planning.type2_min + 0.05:
            continue
        sign = float(np.sign(idx[0]))
        line = Path(straight_control_points(a, b, planner.options.size.n_ctrl))
        if check_path(robot, line, mode, sign).ok:
            continue                       # the straight line already works: not hard
        if _grid_connected(robot, mode, sign, a, b):
            out.append((a, b, mode))
    return out


def run_hard_pairs(robot: npl.Robot, pairs: list[tuple[np.ndarray, np.ndarray, str]]) -> dict[str, object]:
    times, ok, reasons = [], 0, collections.Counter()
    base_ok, base_times = 0, []
    for a, b, mode in pairs:
        t = time.perf_counter()
        try:
            r = npl.plan(robot, a, b, mode=mode)
            rep = verify(robot, r.sample_rate(1000.0), mode=mode, start=r.start, goal=r.goal)
            ok += rep.ok
            times.append((time.perf_counter() - t) * 1e3)
        except InfeasibleError as exc:
            reasons[type(exc).__name__] += 1
            times.append((time.perf_counter() - t) * 1e3)
        t = time.perf_counter()
        line = Path(straight_control_points(a, b, 4))
        sign = float(np.sign(kin.type2_index(robot, a, mode)))
        try:
            if check_path(robot, line, mode, sign).ok:
                _, smp = timed_samples(robot, line, mode)
                base_ok += verify(robot, smp, mode=mode, start=a, goal=b).ok
        except InfeasibleError:
            pass
        base_times.append((time.perf_counter() - t) * 1e3)
    return {"pairs": len(pairs), "planned_and_verified": ok, "success_rate": ok / max(len(pairs), 1),
            "median_ms": statistics.median(times), "p95_ms": float(np.percentile(times, 95)),
            "refusals": dict(reasons), "baseline_straight_line_success": base_ok / max(len(pairs), 1),
            "baseline_median_ms": statistics.median(base_times)}


def topp_ratio(robot: npl.Robot, results: list[npl.PlanResult]) -> dict[str, float] | None:
    try:
        import toppra as ta
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError:
        return None
    ta.setup_logging("WARNING")
    lim = robot.limits
    vl, al = np.array(lim.max_velocity_rad_s), np.array(lim.max_acceleration_rad_s2)
    ratios = []
    for r in results:
        if r.duration_s <= 0:
            continue
        u = np.linspace(0.0, r.path.spans, 2001)
        th = np.unwrap(kin.joint_angles(robot, r.path.evaluate(u), r.mode), axis=0)
        inst = algo.TOPPRA([constraint.JointVelocityConstraint(np.stack([-vl, vl], 1)),
                            constraint.JointAccelerationConstraint(np.stack([-al, al], 1))],
                           ta.SplineInterpolator(u, th), gridpoints=np.linspace(0.0, r.path.spans, 1001),
                           parametrizer="ParametrizeConstAccel")
        traj = inst.compute_trajectory()
        if traj is not None:
            ratios.append(r.duration_s / traj.duration)
    return {"paths": len(ratios), "median": statistics.median(ratios), "max": max(ratios)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--pairs", type=int, default=60)
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args()
    robot = npl.Robot.default()
    print(f"machine: {machine()}")
    seed = seed_move(robot, args.repeats)
    print(f"seed move: cold plan {seed['cold_plan_ms']:.0f} ms (includes building the NLP); warm plan() median "
          f"{seed['warm_plan_ms_median']:.1f} ms; NLP per solve median {seed['warm_nlp_per_solve_ms_median']:.1f} ms "
          f"({seed['nlp_iterations_median']:.0f} iterations), {seed['nlp_solves_per_plan']:.1f} solves per plan "
          f"(mode auto), NLP per plan {seed['warm_nlp_per_plan_ms_median']:.1f} ms; mode {seed['mode']}, "
          f"duration {seed['duration_s']:.3f} s")
    wall = cli_wall()
    print(f"CLI: needleplan plan --from 0,0,0 --to 60,60,30: {wall:.2f} s wall (median of 5 fresh processes)")
    pairs = hard_pairs(robot, args.pairs)
    hp = run_hard_pairs(robot, pairs)
    print(f"connected-but-not-straight pairs: {hp['planned_and_verified']}/{hp['pairs']} planned and verified "
          f"({100 * hp['success_rate']:.1f} %), median {hp['median_ms']:.1f} ms, p95 {hp['p95_ms']:.1f} ms; "
          f"refusals {hp['refusals']}; baseline straight line + ruckig: "
          f"{100 * hp['baseline_straight_line_success']:.1f} % in {hp['baseline_median_ms']:.1f} ms median")
    samples = [npl.plan(robot, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30))]
    for a, b, mode in pairs[:20]:
        try:
            samples.append(npl.plan(robot, a, b, mode=mode))
        except InfeasibleError:
            pass
    tr = topp_ratio(robot, samples)
    if tr is None:
        print("TOPP-RA ratio: toppra not installed (pip install -e '.[bench]')")
    else:
        print(f"duration / TOPP-RA optimum (velocity + acceleration limits only) over {tr['paths']} paths: "
              f"median {tr['median']:.3f}, max {tr['max']:.3f} (goal <= 1.3)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": machine(), "seed_move": seed, "cli_wall_s": wall, "hard_pairs": hp,
                       "topp_ratio": tr}, fh, indent=2)


if __name__ == "__main__":
    main()
