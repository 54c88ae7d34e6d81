"""The planning-time tail over several geometries: plans and refusals alike, in one process.

Run:  python benchmarks/tail.py [--requests 780] [--seed 0] [--json out.json] [--slowest 10]

Robots (:func:`geometries`): the coursework robot; distal links longer and shorter than the
proximal ones; an irregular (asymmetric) base and platform; per-joint limits with joint
ranges around the reference assembly and larger margins; a platform turned by 180 deg (its
workspace lies around phi = +-180 deg); zero margins. Requests: random start and goal poses
in each robot's workspace (orientations within 60 deg of its working orientation), in
``auto`` and in every fixed working mode, round-robin. Each is one ``plan()`` call with its
verification; the time counts whether it plans or is refused. Every "planning failed"
refusal is put to an independent search (:mod:`reference_search`): one it connects is a
feasible move refused. The warm reference move's
``plan()`` (fixed mode, median of 15) is measured in the same run; the tail is reported as
p50 / p99 / max and as their ratios to it (goal: p99 <= 4, max <= 20). Each robot's planner
is warmed up first (``Planner.warm_up``: its NLP, feasibility grids and detour hubs, built
once as a planner in service builds them at start-up); the warm-up times are reported.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import sys
import time
from typing import Any

import numpy as np
from _machine import cpu_model  # noqa: E402 - a sibling script module
from reference_search import connected  # noqa: E402 - a sibling script module

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.robot import (
    AssemblyConfig,
    JointLimits,
    PlanningMargins,
    Robot,
    coursework_layout,
)

GOAL_P99, GOAL_MAX = 4.0, 20.0
MODES = ("auto", *kin.MODES)


def geometries() -> dict[str, Robot]:
    """The robots of the tail campaign, by name (see the module docstring)."""
    base = Robot.default()
    th0 = kin.joint_angles(base, np.zeros(3), "+++")
    ranged = dataclasses.replace(
        base,
        limits=JointLimits(max_velocity_rad_s=tuple(np.radians([30.0, 45.0, 25.0])),
                           max_acceleration_rad_s2=tuple(np.radians([120.0, 200.0, 90.0])),
                           max_jerk_rad_s3=tuple(np.radians([1200.0, 2500.0, 800.0])),
                           position_min_rad=tuple(th0 - np.radians(100.0)),
                           position_max_rad=tuple(th0 + np.radians(100.0))),
        planning=PlanningMargins(reach_margin_mm=8.0, type2_min=0.3))
    turned_pts = tuple((-x, -y) for x, y in coursework_layout(130.0))
    turned = Robot(coursework_layout(290.0), turned_pts, (170.0,) * 3, (130.0,) * 3,   # type: ignore[arg-type]
                   assembly=AssemblyConfig("+++", float(np.sign(kin.type2_index(base, np.zeros(3), "+++")))))
    zero = dataclasses.replace(base, planning=PlanningMargins(reach_margin_mm=0.0, type2_min=1e-3))
    return {
        "coursework": base,
        "long distal": Robot(coursework_layout(290.0), coursework_layout(130.0), (170.0,) * 3, (160.0,) * 3),
        "short distal": Robot(coursework_layout(290.0), coursework_layout(130.0), (170.0,) * 3, (110.0,) * 3),
        "irregular": Robot(base_points_mm=((240.0, -160.0), (-265.0, -120.0), (20.0, 300.0)),
                           platform_points_mm=((105.0, -70.0), (-120.0, -55.0), (10.0, 125.0)),
                           proximal_mm=(175.0, 165.0, 170.0), distal_mm=(135.0, 125.0, 140.0)),
        "per-joint limits and ranges": ranged,
        "turned platform": turned,
        "zero margins": zero,
    }


#: The orientation each robot works around, deg (the turned platform: 180).
WORKING_PHI_DEG = {"turned platform": 180.0}


def random_pose(rng: np.random.Generator, robot: Robot, phi0_deg: float) -> np.ndarray:
    """A pose inside the robot's reach margin (by 1 mm), orientation within 60 deg of
    ``phi0_deg`` (mm, mm, rad)."""
    c = robot.base_xy.mean(axis=0)
    for _ in range(100):
        q = np.column_stack([c + rng.uniform(-200.0, 200.0, (256, 2)),
                             np.radians(phi0_deg + rng.uniform(-60.0, 60.0, 256))])
        ok = np.flatnonzero(np.min(kin.reach_margins(robot, q), axis=1) > robot.planning.reach_margin_mm + 1.0)
        if ok.size:
            return q[ok[0]]
    return np.array([c[0], c[1], math.radians(phi0_deg)])


def requests(n: int, seed: int) -> list[dict[str, Any]]:
    """``n`` requests, round-robin over the geometries and the modes (deterministic)."""
    rng = np.random.default_rng(seed)
    names = list(geometries())
    robots = geometries()
    out = []
    for k in range(n):
        name = names[k % len(names)]
        phi0 = WORKING_PHI_DEG.get(name, 0.0)
        out.append({"id": k, "geometry": name, "mode": MODES[(k // len(names)) % len(MODES)],
                    "start": random_pose(rng, robots[name], phi0).tolist(),
                    "goal": random_pose(rng, robots[name], phi0).tolist()})
    return out


def reference_ms(repeats: int = 15) -> float:
    """Warm plan() of the reference move in mode +++, median, ms."""
    robot = Robot.default()
    a, b = npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)
    npl.plan(robot, a, b, "+++")
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        npl.plan(robot, a, b, "+++")
        ts.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(ts)


def run(n: int, seed: int, slowest: int = 10) -> dict[str, Any]:
    robots = geometries()
    reqs = requests(n, seed)
    ref = reference_ms()
    # each robot's planner is warmed up first, as one in service is (its NLP, grids, hubs)
    warm_s = {}
    for name, robot in robots.items():
        t0 = time.perf_counter()
        npl.get_planner(robot).warm_up()
        warm_s[name] = time.perf_counter() - t0
    rows: list[dict[str, Any]] = []
    for r in reqs:
        robot = robots[r["geometry"]]
        t0 = time.perf_counter()
        try:
            res = npl.plan(robot, np.array(r["start"]), np.array(r["goal"]), r["mode"])
            outcome, detail, attempts = "planned", res.mode, res.attempts
        except npl.InfeasibleError as exc:
            outcome, detail = "refused", type(exc).__name__
            attempts = getattr(exc, "attempts", ())
        except npl.InputError as exc:          # never expected: the requests are well formed
            outcome, detail, attempts = "invalid", str(exc), ()
        ms = (time.perf_counter() - t0) * 1e3
        false_refusal = None
        if detail == "PlanningFailedError":      # could any motion connect them? (the reference search)
            s, g = np.array(r["start"]), np.array(r["goal"])
            modes = kin.MODES if r["mode"] == "auto" else (r["mode"],)
            false_refusal = any(connected(robot, s, g, m, sg) for m in modes for sg in (1.0, -1.0)
                                if np.sign(kin.type2_index(robot, s, m)) == sg)
        rows.append({**r, "ms": ms, "outcome": outcome, "detail": detail, "connected": false_refusal,
                     "attempts": [f"{a.mode} {a.guess}: {a.status} {a.iterations} it {a.solve_ms:.0f} ms"
                                  for a in attempts]})
    ms = np.array([x["ms"] for x in rows])
    by = {}
    for name in robots:
        sel = np.array([x["ms"] for x in rows if x["geometry"] == name])
        by[name] = {"n": int(sel.size), "p50_ms": float(np.percentile(sel, 50)), "p99_ms": float(np.percentile(sel, 99)),
                    "max_ms": float(sel.max())}
    worst = sorted(rows, key=lambda x: -x["ms"])[:slowest]
    p50, p99, mx = (float(np.percentile(ms, q)) for q in (50, 99, 100))
    return {"requests": n, "seed": seed, "reference_ms": ref, "p50_ms": p50, "p99_ms": p99, "max_ms": mx,
            "p99_ratio": p99 / ref, "max_ratio": mx / ref,
            "planned": sum(x["outcome"] == "planned" for x in rows),
            "refused": sum(x["outcome"] == "refused" for x in rows),
            "invalid": sum(x["outcome"] == "invalid" for x in rows),
            "refusals_max_ms": float(max((x["ms"] for x in rows if x["outcome"] != "planned"), default=0.0)),
            "planning_failed": sum(x["detail"] == "PlanningFailedError" for x in rows),
            "feasible_refused": sum(bool(x["connected"]) for x in rows),
            "feasible_refused_ids": [x["id"] for x in rows if x["connected"]],
            "by_geometry": by, "slowest": worst, "warm_up_s": warm_s, "machine": cpu_model()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=780)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--slowest", type=int, default=10)
    ap.add_argument("--json", metavar="FILE")
    a = ap.parse_args()
    f = run(a.requests, a.seed, a.slowest)
    print(f"{f['requests']} requests: {f['planned']} planned, {f['refused']} refused ({f['planning_failed']} "
          f"PlanningFailedError, of which the reference search connects {f['feasible_refused']}: "
          f"{f['feasible_refused_ids']}), {f['invalid']} invalid")
    print(f"plan(): p50 {f['p50_ms']:.1f} ms, p99 {f['p99_ms']:.1f} ms, max {f['max_ms']:.1f} ms; reference move "
          f"{f['reference_ms']:.1f} ms: p99 {f['p99_ratio']:.2f}x (goal <= {GOAL_P99:g}), max {f['max_ratio']:.2f}x "
          f"(goal <= {GOAL_MAX:g}); slowest refusal {f['refusals_max_ms']:.0f} ms")
    for name, g in f["by_geometry"].items():
        print(f"  {name:30s} n {g['n']:4d}  p50 {g['p50_ms']:7.1f}  p99 {g['p99_ms']:8.1f}  max {g['max_ms']:8.1f} ms")
    for x in f["slowest"]:
        print(f"  {x['ms']:8.0f} ms  {x['geometry']:28s} {x['mode']}  {x['outcome']} {x['detail']}  "
              f"{len(x['attempts'])} attempts: " + "; ".join(x["attempts"][:6]))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(f, fh, indent=2)


if __name__ == "__main__":
    sys.exit(main())
