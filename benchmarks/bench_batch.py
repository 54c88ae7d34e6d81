"""Batch benchmark: ``needleplan batch`` throughput with 1 and 2 worker processes.

Run:  python benchmarks/bench_batch.py [--requests 1000]

The same request file (seeded random moves of the coursework robot: start and goal within
80 mm of the centre, rotations within +-30 deg, in the robot's own mode) is planned by the command
line in a fresh process with ``--workers 1`` (plans in that process) and ``--workers 2``
(a process pool), each writing its CSVs and results.jsonl into a new folder. Throughput is
requests per second of the whole command's wall time (start-up, the pool, every worker's
NLP build and the writes included). Baseline in the same run: the one-worker throughput.
Goal: two workers >= 1.7 times one on a 2-core machine.

What two cores give at the moment of the run is measured beside it: the throughput of two
processes running the same pure-Python loop against one (2.0 on an idle 2-core machine; near 1
when other jobs hold the cores, and then no batch can be faster with two workers).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
GOAL_RATIO = 1.7


def requests(n: int, seed: int = 11) -> list[str]:
    """``n`` request lines (JSON)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        (r0, r1), (a0, a1) = rng.uniform(0.0, 80.0, 2), rng.uniform(0.0, 2 * np.pi, 2)
        start = [round(r0 * np.cos(a0), 3), round(r0 * np.sin(a0), 3), round(float(rng.uniform(-30, 30)), 3)]
        goal = [round(r1 * np.cos(a1), 3), round(r1 * np.sin(a1), 3), round(float(rng.uniform(-30, 30)), 3)]
        out.append(json.dumps({"from": start, "to": goal}))
    return out


def _burn(n: int) -> float:
    t0 = time.perf_counter()
    s = 0
    for i in range(n):
        s += i * i
    return time.perf_counter() - t0


def machine_parallel_ratio(n: int = 10_000_000) -> float:
    """Throughput of two processes running a CPU-bound loop, over one process's (the ceiling
    of any two-worker speed-up at this moment)."""
    import multiprocessing as mp

    one = _burn(n)
    with mp.get_context("spawn").Pool(2) as pool:
        two = max(pool.map(_burn, [n, n]))
    return 2.0 * one / two


def run_batch(req: Path, out_dir: Path, workers: int, env: dict[str, str]) -> dict[str, Any]:
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "needleplan", "batch", str(req), "--out-dir", str(out_dir),
                           "--workers", str(workers), "--json"], capture_output=True, text=True, env=env, cwd=REPO)
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 3):
        raise RuntimeError(f"needleplan batch exited {done.returncode}: {done.stderr.strip()[-500:]}")
    summary = json.loads(done.stdout)
    return {"workers": workers, "wall_s": wall, "per_s": summary["requests"] / wall, "ok": summary["ok"],
            "refused": summary["refused"], "invalid": summary["invalid"]}


def measure(n: int = 1000, env: dict[str, str] | None = None) -> dict[str, Any]:
    """Wall times and throughputs of 1 and 2 workers on ``n`` requests, and their ratio."""
    env = {**(os.environ if env is None else env), "PYTHONPATH": str(REPO)}
    with tempfile.TemporaryDirectory(prefix="needleplan_bench_batch_") as tmp:
        req = Path(tmp) / "requests.jsonl"
        req.write_text("\n".join(requests(n)) + "\n")
        ceiling_before = machine_parallel_ratio()
        one = run_batch(req, Path(tmp) / "w1", 1, env)
        two = run_batch(req, Path(tmp) / "w2", 2, env)
        ceiling_after = machine_parallel_ratio()
        same = (Path(tmp) / "w1" / "results.jsonl").read_text().count('"ok"') == \
            (Path(tmp) / "w2" / "results.jsonl").read_text().count('"ok"')
    return {"requests": n, "one": one, "two": two, "ratio": two["per_s"] / one["per_s"], "same_outcomes": same,
            "cores": os.cpu_count(), "machine_ratio": (ceiling_before, ceiling_after)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--requests", type=int, default=1000)
    f = measure(ap.parse_args().requests)
    for key in ("one", "two"):
        r = f[key]
        print(f"{r['workers']} worker(s): {f['requests']} requests in {r['wall_s']:.1f} s = {r['per_s']:.1f}/s "
              f"({r['ok']} planned, {r['refused']} refused)")
    a, b = f["machine_ratio"]
    print(f"2 workers / 1 worker: {f['ratio']:.2f}x (goal >= {GOAL_RATIO:g}x, {f['cores']} cores); two CPU-bound "
          f"processes / one on this machine meanwhile: {a:.2f}x before, {b:.2f}x after")


if __name__ == "__main__":
    main()
