"""Planner benchmark: warm NLP and plan() times, CLI wall time, hard pairs, TOPP-RA ratio.

Run:  python benchmarks/bench_plan.py [--repeats 30] [--pairs 60] [--json out.json]

* reference move (0,0,0) -> (60,60,30 deg): cold plan (builds the NLP), then warm medians of the
  whole plan() and of its NLP solves (per solve and per plan);
* the CLI command ``needleplan plan --from 0,0,0 --to 60,60,30`` wall time, median of 5 fresh
  processes (the console script next to this interpreter, else ``python -m needleplan.cli``),
  and its peak memory (ru_maxrss), against a bare ``python -c pass`` started the same way;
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
from _machine import cpu_model  # noqa: E402 - a sibling script module
from moves import hard_pairs, short_moves, topp_duration, topp_samples  # noqa: E402,F401 - sibling module

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.errors import InfeasibleError
from needleplan.path import Path, straight_control_points
from needleplan.planning import check_path
from needleplan.timing import time_parameterize
from needleplan.verification import verify


def machine() -> str:
    return f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def seed_move(robot: npl.Robot, repeats: int, options: npl.PlanOptions | None = None,
              cold: bool = True, mode: str | None = None) -> dict[str, float]:
    """Seed move figures: the first plan() (``cold_plan_ms``, NaN unless ``cold``: the
    caller says that this is the first plan() in the process, so that it builds the
    solvers), then ``repeats`` warm ones; ``mode`` None: the robot's own working mode
    (plan()'s default, as the CLI's), ``"auto"``: plan() chooses."""
    start, goal = npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)
    t = time.perf_counter()
    r = npl.plan(robot, start, goal, mode, options=options)
    cold_ms = (time.perf_counter() - t) * 1e3 if cold else float("nan")
    whole, nlp_plan, nlp_solve, iters = [], [], [], []
    for _ in range(repeats):
        t = time.perf_counter()
        r = npl.plan(robot, start, goal, mode, options=options)
        whole.append((time.perf_counter() - t) * 1e3)
        nlp_plan.append(r.nlp_ms)
        solves = [a for a in r.attempts if a.iterations > 0]
        nlp_solve.extend(a.solve_ms for a in solves)
        iters.extend(a.iterations for a in solves)
    return {
        "cold_plan_ms": cold_ms,
        "warm_plan_ms_median": statistics.median(whole),
        "warm_nlp_per_plan_ms_median": statistics.median(nlp_plan),
        "warm_nlp_per_solve_ms_median": statistics.median(nlp_solve),
        "nlp_solves_per_plan": len(nlp_solve) / repeats,
        "nlp_iterations_median": statistics.median(iters),
        "mode": r.mode, "duration_s": r.duration_s,
    }


CLI_ARGS = ["plan", "--from", "0,0,0", "--to", "60,60,30"]


def cli_command() -> list[str]:
    """``needleplan plan --from 0,0,0 --to 60,60,30``: the console script of this interpreter's
    environment when installed, else ``python -m needleplan.cli``."""
    script = os.path.join(os.path.dirname(sys.executable), "needleplan")
    if os.path.exists(script):
        return [script, *CLI_ARGS]
    return [sys.executable, "-m", "needleplan.cli", *CLI_ARGS]


# A small launcher: Linux folds the launching process's resident size into the child's ru_maxrss
# (fork copies the mapping, exec keeps the high-water mark), so a child started straight from a
# large benchmark process would report that process's size. A fresh interpreter starts the child,
# times it and reaps it with os.wait4 (the rusage of that child alone), and reports its own
# resident size, the floor of the child's figure (a forked child starts with the parent's pages).
_LAUNCHER = """
import json, os, subprocess, sys, tempfile, time
with open("/proc/self/status") as fh:   # the launcher's resident size now, KiB (its ru_maxrss is inherited)
    floor = next((int(line.split()[1]) for line in fh if line.startswith("VmRSS:")), 0)
with tempfile.TemporaryFile() as err:
    t = time.perf_counter()
    proc = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=err)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    err.seek(0)
    tail = err.read()[-2000:].decode(errors="replace")
print(json.dumps({"wall_s": wall, "maxrss_kib": usage.ru_maxrss, "launcher_kib": floor,
                  "returncode": os.waitstatus_to_exitcode(status), "stderr": tail}))
"""


def run_child(cmd: list[str], env: dict[str, str] | None = None) -> dict[str, object]:
    """Run ``cmd`` in a fresh process: its wall time (s, from spawn to exit), its peak resident
    memory ``maxrss_kib`` (ru_maxrss, KiB on Linux) and the launcher's own ``launcher_kib``,
    which bounds the child's figure from below."""
    done = subprocess.run([sys.executable, "-c", _LAUNCHER, *cmd], env=env, capture_output=True, text=True,
                          check=True)
    out = json.loads(done.stdout)
    if out["returncode"] != 0:
        raise subprocess.CalledProcessError(out["returncode"], cmd, stderr=out["stderr"])
    return out


def cli_runs(repeats: int = 5, env: dict[str, str] | None = None) -> dict[str, object]:
    """Wall time and peak memory of the CLI plan over ``repeats`` fresh processes (after one
    untimed run that writes the byte code), against a bare interpreter start (``python -c
    pass``) run the same way."""
    cmd = cli_command()
    # as on an installed package, the modules' byte code exists: one untimed run writes it
    # (an environment with PYTHONDONTWRITEBYTECODE would otherwise compile every module in
    # every timed run)
    first = dict(os.environ if env is None else env)
    first.pop("PYTHONDONTWRITEBYTECODE", None)
    run_child(cmd, first)
    runs = [run_child(cmd, env) for _ in range(repeats)]
    bare = [run_child([sys.executable, "-c", "pass"], env) for _ in range(repeats)]
    return {"command": " ".join(["needleplan", *CLI_ARGS]) if cmd[0].endswith("needleplan") else " ".join(cmd),
            "repeats": repeats, "wall_s": [r["wall_s"] for r in runs],
            "wall_s_median": statistics.median(r["wall_s"] for r in runs),
            "maxrss_kib_max": max(r["maxrss_kib"] for r in runs),
            "launcher_kib_max": max(r["launcher_kib"] for r in runs + bare),
            "bare_python_wall_s_median": statistics.median(r["wall_s"] for r in bare),
            "bare_python_maxrss_kib_max": max(r["maxrss_kib"] for r in bare)}


def run_hard_pairs(robot: npl.Robot, pairs: list[tuple[np.ndarray, np.ndarray, str]]) -> dict[str, object]:
    times, ok, reasons = [], 0, collections.Counter()
    base_ok, base_times = 0, []
    first_pass = []
    for a, b, mode in pairs:                 # first pass: builds the per-mode caches (grids, hubs)
        t = time.perf_counter()
        try:
            npl.plan(robot, a, b, mode=mode)
        except InfeasibleError:
            pass
        first_pass.append((time.perf_counter() - t) * 1e3)
    for a, b, mode in pairs:
        # plan() verifies its result at 1 kHz before returning it; the re-check here is the
        # benchmark's own, outside the timer
        t = time.perf_counter()
        try:
            r = npl.plan(robot, a, b, mode=mode)
        except InfeasibleError as exc:
            reasons[type(exc).__name__] += 1
            times.append((time.perf_counter() - t) * 1e3)
            continue
        times.append((time.perf_counter() - t) * 1e3)
        rep = verify(robot, r.sample_rate(1000.0), mode=mode, start=r.start, goal=r.goal)
        ok += rep.ok
        t = time.perf_counter()
        line = Path(straight_control_points(a, b, 4))
        sign = float(np.sign(kin.type2_index(robot, a, mode)))
        try:
            if check_path(robot, line, mode, sign).ok:
                smp = time_parameterize(robot, line, mode).samples
                base_ok += verify(robot, smp, mode=mode, start=a, goal=b).ok
        except InfeasibleError:
            pass
        base_times.append((time.perf_counter() - t) * 1e3)
    return {"pairs": len(pairs), "planned_and_verified": ok, "success_rate": ok / max(len(pairs), 1),
            "median_ms": statistics.median(times), "p95_ms": float(np.percentile(times, 95)),
            "first_pass_median_ms": statistics.median(first_pass),
            "refusals": dict(reasons), "baseline_straight_line_success": base_ok / max(len(pairs), 1),
            "baseline_median_ms": statistics.median(base_times)}


def retimed(robot: npl.Robot, results: list[npl.PlanResult], refs: list[dict[str, float | None]],
            minimum_time: bool | None) -> list[dict[str, float | None]]:
    """The references of :func:`duration_references` with each moving plan's path timed again
    (``npl.time_parameterize`` with ``minimum_time``); the path, so TOPP-RA's figure, is the
    same."""
    return [{**ref, "duration_s": time_parameterize(robot, r.path, r.mode, minimum_time=minimum_time).duration_s}
            for r, ref in zip(_moving(results), refs, strict=True)]


def _moving(results: list[npl.PlanResult]) -> list[npl.PlanResult]:
    return [r for r in results if r.duration_s > 0]


def duration_references(robot: npl.Robot, results: list[npl.PlanResult],
                        jerk_optimum: bool = True) -> list[dict[str, float | None]]:
    """Per plan that moves: its duration, TOPP-RA's (velocity + acceleration) and, with
    ``jerk_optimum``, the jerk-limited optimum (benchmarks/jerk_optimum.py), s."""
    refs: list[dict[str, float | None]] = [{"duration_s": r.duration_s, "topp_s": topp_duration(robot, r)}
                                           for r in _moving(results)]
    if jerk_optimum:
        add_jerk_optimum(robot, results, refs)
    return refs


def add_jerk_optimum(robot: npl.Robot, results: list[npl.PlanResult], refs: list[dict[str, float | None]]) -> None:
    """Add ``jerk_optimum_s`` to the references of ``results`` made by :func:`duration_references`."""
    from jerk_optimum import jerk_limited_optimum  # noqa: E402 - a sibling script module

    for r, ref in zip(_moving(results), refs, strict=True):
        # started from the plan's law and, where that is the minimum-time NLP's, also from
        # the best base law: the reference must not inherit one start's local optimum
        base = time_parameterize(robot, r.path, r.mode, minimum_time=False).trajectory
        guesses = [r.trajectory] + ([base] if base.duration_s != r.duration_s else [])
        ref["jerk_optimum_s"] = jerk_limited_optimum(robot, r.path, r.mode, *guesses)


def ratio_summary(refs: list[dict[str, float | None]], num: str, den: str) -> dict[str, float] | None:
    """Of refs[num] / refs[den] where both are known: ``median``, ``p90``, ``max``, the count
    ``over_1_3``, the number of ``paths`` measured and the number ``of`` refs given."""
    ratios = [float(x[num]) / float(x[den]) for x in refs if x[num] is not None and x[den] is not None]
    if not ratios:
        return None
    return {"paths": len(ratios), "of": len(refs), "median": statistics.median(ratios), "max": max(ratios),
            "p90": float(np.percentile(ratios, 90)), "over_1_3": sum(q > 1.3 for q in ratios)}


def topp_ratio(robot: npl.Robot, results: list[npl.PlanResult]) -> dict[str, float] | None:
    """Duration / TOPP-RA optimum over the plans (None without toppra)."""
    return ratio_summary(duration_references(robot, results, jerk_optimum=False), "duration_s", "topp_s")


def measure(repeats: int = 30, pairs: int = 60, topp_pairs: int = 20, cli_repeats: int = 5,
            cli_env: dict[str, str] | None = None) -> dict[str, object]:
    """All planner figures: reference move (run first, so its cold plan builds the NLP), CLI runs,
    connected-but-not-straight pairs with their baseline, and the TOPP-RA ratio (``None``
    without toppra) over the reference move and the first ``topp_pairs`` pairs."""
    robot = npl.Robot.default()
    seed = seed_move(robot, repeats, mode="auto")
    cli = cli_runs(cli_repeats, cli_env)
    hard = hard_pairs(robot, pairs)
    hp = run_hard_pairs(robot, hard)
    samples = topp_samples(robot, hard[:topp_pairs])
    return {"seed_move": seed, "cli": cli, "hard_pairs": hp, "topp_ratio": topp_ratio(robot, samples),
            "topp_plans": len(samples)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--pairs", type=int, default=60)
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    f = measure(args.repeats, args.pairs)
    seed, hp, tr = f["seed_move"], f["hard_pairs"], f["topp_ratio"]
    wall = f["cli"]["wall_s_median"]
    print(f"reference move: cold plan {seed['cold_plan_ms']:.0f} ms (includes building the NLP); warm plan() median "
          f"{seed['warm_plan_ms_median']:.1f} ms; NLP per solve median {seed['warm_nlp_per_solve_ms_median']:.1f} ms "
          f"({seed['nlp_iterations_median']:.0f} iterations), {seed['nlp_solves_per_plan']:.1f} solves per plan "
          f"(mode auto), NLP per plan {seed['warm_nlp_per_plan_ms_median']:.1f} ms; mode {seed['mode']}, "
          f"duration {seed['duration_s']:.3f} s")
    print(f"CLI: {f['cli']['command']}: {wall:.2f} s wall (median of {f['cli']['repeats']} fresh processes), "
          f"peak RSS {f['cli']['maxrss_kib_max'] / 1024:.0f} MiB")
    print(f"connected-but-not-straight pairs: {hp['planned_and_verified']}/{hp['pairs']} planned and verified "
          f"({100 * hp['success_rate']:.1f} %), median {hp['median_ms']:.1f} ms, p95 {hp['p95_ms']:.1f} ms; "
          f"refusals {hp['refusals']}; baseline straight line + ruckig: "
          f"{100 * hp['baseline_straight_line_success']:.1f} % in {hp['baseline_median_ms']:.1f} ms median")
    if tr is None:
        print("TOPP-RA ratio: toppra not installed (pip install -e '.[bench]')")
    else:
        print(f"duration / TOPP-RA optimum (velocity + acceleration limits only) over {tr['paths']} paths: "
              f"median {tr['median']:.3f}, max {tr['max']:.3f} (goal <= 1.3)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": machine(), "seed_move": seed, "cli_wall_s": wall, "cli": f["cli"],
                       "hard_pairs": hp, "topp_ratio": tr}, fh, indent=2)


if __name__ == "__main__":
    main()
