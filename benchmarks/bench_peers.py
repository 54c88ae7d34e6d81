"""Peers, side by side on the same requests: needleplan (smooth and time objectives), the
MoveIt-style OMPL + TOPP-RA pipeline (:mod:`ompl_pipeline`, as is and stretched in time
for the jerk limit) and the free-end-time optimal-control reference
(:mod:`optimal_control`).

The requests (default robot, the working mode fixed for every method):

* the reference move (0, 0, 0) -> (60 mm, 60 mm, 30 deg) in +++ and in ++-;
* connected-but-not-straight pairs (:func:`moves.hard_pairs`, seed 7);
* short moves of 5-20 mm in x-y (:func:`short_requests`, seed 13), in the mode that
  needleplan's automatic choice picks.

Every trajectory is judged by the independent verifier ``npl.verify`` at 1 kHz, jerk
included, in the request's mode and type-2 side. The optimal-control reference runs on the
reference move and the pairs only (each solve takes seconds); its problem is built once for
all of them.

Run alone (from the repository root)::

    python benchmarks/bench_peers.py [--pairs 20] [--short 15] [--json peers.json]

``benchmarks/run_all.py`` runs it as its peers section (``--no-peers`` skips it). The OMPL
rows need the bench extra (``pip install -e '.[bench]'``); without it they say so.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import ompl_pipeline
import optimal_control
from moves import hard_pairs

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.errors import InfeasibleError, InputError

REFERENCE_MOVE = ((0.0, 0.0, 0.0), (60.0, 60.0, 30.0))        # mm, mm, deg
REFERENCE_MODES = ("+++", "++-")
METHODS = ("needleplan smooth", "needleplan time", "OMPL + TOPP-RA", "OMPL + TOPP-RA stretched", "reference")
VERIFY_HZ = 1000.0


@dataclass
class Request:
    kind: str                     # "ref_move" (the reference move), "pair" or "short"
    start: np.ndarray             # (3,) mm, mm, rad
    goal: np.ndarray
    mode: str


@dataclass
class Outcome:
    """One method on one request: a trajectory found, the verifier's verdict, its duration
    and the planning time (ms)."""

    found: bool
    valid: bool = False
    duration_s: float = math.nan
    planning_ms: float = math.nan
    broken: list[str] = field(default_factory=list)


def time_options() -> tuple[npl.PlanOptions, str]:
    """needleplan's fastest option and its name: ``objective="time"`` where PlanOptions
    accepts it, else ``minimum_time=True``."""
    try:
        return npl.PlanOptions(objective="time"), 'PlanOptions(objective="time")'  # type: ignore[call-arg]
    except (TypeError, InputError, ValueError):
        return npl.PlanOptions(minimum_time=True), "PlanOptions(minimum_time=True)"


def short_requests(robot: npl.Robot, count: int, seed: int = 13) -> list[Request]:
    """Random moves of 5-20 mm in x-y (any direction) with up to 5 deg of rotation, from a
    start anywhere in the workspace, in the mode needleplan picks; refused ones skipped."""
    rng = np.random.default_rng(seed)
    out: list[Request] = []
    while len(out) < count:
        a = rng.uniform([-120, -120, -0.8], [120, 120, 0.8])
        heading, length = rng.uniform(0.0, 2 * math.pi), rng.uniform(5.0, 20.0)
        b = a + np.array([length * math.cos(heading), length * math.sin(heading),
                          math.radians(rng.uniform(-5.0, 5.0))])
        try:
            out.append(Request("short", a, b, npl.plan(robot, a, b).mode))
        except (InfeasibleError, InputError):
            pass
    return out


def requests(robot: npl.Robot, pairs: int, short: int) -> list[Request]:
    """The reference move in each of REFERENCE_MODES, then ``pairs`` hard pairs, then ``short``
    short moves."""
    a, b = (npl.Pose.from_deg(*p).as_array() for p in REFERENCE_MOVE)
    out = [Request("ref_move", a, b, m) for m in REFERENCE_MODES]
    out += [Request("pair", s, g, m) for s, g, m in hard_pairs(robot, pairs)]
    return out + short_requests(robot, short)


def _side(robot: npl.Robot, req: Request) -> float:
    return float(np.sign(kin.type2_index(robot, req.start, req.mode)))


def _verify(robot: npl.Robot, req: Request, samples: npl.Samples) -> tuple[bool, list[str]]:
    rep = npl.verify(robot, samples, mode=req.mode, start=req.start, goal=req.goal, type2_side=_side(robot, req))
    return bool(rep.ok), sorted({v.constraint for v in rep.violations})


def run_needleplan(robot: npl.Robot, req: Request, options: npl.PlanOptions | None) -> tuple[Outcome, Any]:
    """plan() twice (the second timed, caches warm) and the verifier on its 1 kHz samples."""
    try:
        npl.plan(robot, req.start, req.goal, mode=req.mode, options=options)
        t0 = time.perf_counter()
        r = npl.plan(robot, req.start, req.goal, mode=req.mode, options=options)
        ms = (time.perf_counter() - t0) * 1e3
    except InfeasibleError:
        return Outcome(False), None
    ok, broken = _verify(robot, req, r.sample_rate(VERIFY_HZ))
    return Outcome(True, ok, float(r.duration_s), ms, broken), r


def run_ompl(robot: npl.Robot, req: Request) -> tuple[Outcome, Outcome]:
    """RRTConnect, simplification and TOPP-RA: as is, and stretched for the jerk limit (the
    pipeline's own time: search, simplification and TOPP-RA)."""
    res = ompl_pipeline.run(robot, req.start, req.goal, req.mode, "RRTConnect", rate_hz=VERIFY_HZ)
    if res.check is None or res.stretched is None or res.duration_s is None:
        return Outcome(False, planning_ms=res.pipeline_ms), Outcome(False, planning_ms=res.pipeline_ms)
    plain = Outcome(True, res.check.ok, res.duration_s, res.pipeline_ms, res.check.broken)
    stretched = Outcome(True, res.stretched.ok, res.stretched.duration_s, res.pipeline_ms, res.stretched.broken)
    return plain, stretched


def run_reference(robot: npl.Robot, req: Request, guesses: list[Any]) -> Outcome:
    """The optimal-control reference from each needleplan plan of the request."""
    guesses = [g for g in guesses if g is not None]
    if not guesses:
        return Outcome(False)
    sol = optimal_control.reference(robot, req.start, req.goal, req.mode, guesses)
    key = f"{VERIFY_HZ:g} Hz"
    return Outcome(sol.found, bool(sol.found and sol.accepted.get(key, False)), sol.duration_s, sol.all_solve_ms,
                   sol.broken.get(key, []))


def measure(pairs: int = 20, short: int = 15, reference: bool = True, log: Any = None) -> dict[str, Any]:
    """Every method on every request; the summary per method (see :func:`summary`)."""
    robot = npl.Robot.default()
    t_start = time.perf_counter()
    reqs = requests(robot, pairs, short)
    t_requests = time.perf_counter() - t_start
    fast, fast_name = time_options()
    have_ompl = ompl_pipeline.available()
    build_s = math.nan
    gap = math.nan
    if reference:
        t0 = time.perf_counter()
        optimal_control.problem(robot)
        build_s = time.perf_counter() - t0
        gap = optimal_control.chain_rule_gap(robot)
    per: list[dict[str, Outcome | None]] = []
    for i, req in enumerate(reqs):
        smooth, r_smooth = run_needleplan(robot, req, None)
        timed, r_time = run_needleplan(robot, req, fast)
        row: dict[str, Outcome | None] = {"needleplan smooth": smooth, "needleplan time": timed}
        if have_ompl is None:
            row["OMPL + TOPP-RA"], row["OMPL + TOPP-RA stretched"] = run_ompl(robot, req)
        row["reference"] = run_reference(robot, req, [r_smooth, r_time]) if reference and req.kind != "short" else None
        per.append(row)
        if log is not None:
            log(f"[peers] {i + 1}/{len(reqs)} {req.kind} {req.mode}: " + ", ".join(
                f"{m} {o.duration_s:.3f} s{'' if o.valid else ' (invalid)'}" for m, o in row.items() if o and o.found))
    return {"requests": [{"kind": r.kind, "start": r.start.tolist(), "goal": r.goal.tolist(), "mode": r.mode}
                         for r in reqs],
            "outcomes": [{m: (None if o is None else o.__dict__) for m, o in row.items()} for row in per],
            "summary": summary(reqs, per), "time_option": fast_name, "ompl_missing": have_ompl,
            "reference_build_s": build_s, "chain_rule_gap": gap, "requests_s": t_requests, "wall_s": time.perf_counter() - t_start,
            "counts": {k: sum(r.kind == k for r in reqs) for k in ("ref_move", "pair", "short")}}


def _ratios(per: list[dict[str, Outcome | None]], method: str, against: str,
            keep: list[bool]) -> dict[str, float] | None:
    """Duration of ``method`` / ``against`` where both found a trajectory and ``against``'s is
    valid (the method's own validity is counted separately)."""
    r = []
    for row, k in zip(per, keep, strict=True):
        m, b = row.get(method), row.get(against)
        if k and m is not None and b is not None and m.found and b.valid and b.duration_s > 0:
            r.append(m.duration_s / b.duration_s)
    return None if not r else {"median": statistics.median(r), "max": max(r), "n": len(r)}


def summary(reqs: list[Request], per: list[dict[str, Outcome | None]]) -> dict[str, Any]:
    """Per method: how many requests it ran on, found, valid; planning time median (ms);
    duration ratios against the reference and needleplan's smooth objective, overall and per
    kind of request."""
    out: dict[str, Any] = {}
    kinds = ("ref_move", "pair", "short")
    for method in METHODS:
        ran = [row[method] for row in per if row.get(method) is not None]
        if not ran:
            continue
        times = [o.planning_ms for o in ran if o is not None and not math.isnan(o.planning_ms)]
        everything = [True] * len(per)
        out[method] = {
            "ran": len(ran), "found": sum(o is not None and o.found for o in ran),
            "valid": sum(o is not None and o.valid for o in ran),
            "time_ms_median": statistics.median(times) if times else math.nan,
            "vs_reference": _ratios(per, method, "reference", everything),
            "vs_smooth": _ratios(per, method, "needleplan smooth", everything),
            "by_kind": {k: {"vs_reference": _ratios(per, method, "reference", [r.kind == k for r in reqs]),
                            "vs_smooth": _ratios(per, method, "needleplan smooth", [r.kind == k for r in reqs])}
                        for k in kinds},
        }
    return out


def note(f: dict[str, Any]) -> str:
    """One line for the benchmark's notes: ratios per kind of request, what the invalid
    trajectories broke, and the section's time."""
    parts = []
    for method, s in f["summary"].items():
        kinds = []
        for kind, r in s["by_kind"].items():
            ref, smooth = r["vs_reference"], r["vs_smooth"]
            if ref or smooth:
                kinds.append(f"{kind} " + " and ".join(
                    f"{x['median']:.3f}/{x['max']:.3f} vs {who}" for x, who in ((ref, "reference"), (smooth, "smooth"))
                    if x))
        broken: dict[str, int] = {}
        for row in f["outcomes"]:
            o = row.get(method)
            for c in (o or {}).get("broken", []):
                broken[c] = broken.get(c, 0) + 1
        why = ", ".join(f"{c} on {n}" for c, n in sorted(broken.items()))
        parts.append(f"{method}: " + "; ".join(kinds) + (f"; broken: {why}" if why else ""))
    build = f["reference_build_s"]
    tail = (f" The reference's problem was built once in {build:.1f} s; its closed-form chain rule agrees with the "
            f"Taylor form to {f['chain_rule_gap']:.1e}." if not math.isnan(build) else "")
    return ("Peers, duration ratios (median/max) per kind of request: " + " | ".join(parts)
            + f". The section took {f['wall_s']:.0f} s (requests generated in {f['requests_s']:.1f} s)." + tail)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--short", type=int, default=15)
    ap.add_argument("--no-reference", action="store_true", help="skip the optimal-control reference")
    ap.add_argument("--json", help="write the outcomes and the summary to this file")
    args = ap.parse_args()
    f = measure(args.pairs, args.short, not args.no_reference, log=lambda s: print(s, flush=True))
    print(json.dumps(f["summary"], indent=2, default=str))
    print(f"wall {f['wall_s']:.0f} s (reference build {f['reference_build_s']:.0f} s)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(f, fh, indent=2, default=str)


if __name__ == "__main__":
    main()
