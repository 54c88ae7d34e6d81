"""Random campaign: many random plan and insertion requests, every answer checked.

Run:  python benchmarks/campaign.py [--n 10000] [--seed 0] [--workers 2] [--timeout-s 60]
                                    [--json out.json]

Requests go round-robin over four geometries (the coursework robot, long distal links, short
distal links, an irregular base and platform with per-leg lengths); about three in four are
plan requests (random start and goal, mostly inside the workspace, some near its boundary or
outside, orientations sometimes beyond +-180 deg, a random working mode or auto), the rest
insertion requests (random target, entry point or entry segment, keep-out circles, start,
standoff, clearance, retraction, mode).

Each request runs in a worker process with a per-request deadline (a worker that overruns
it is killed and replaced: a timeout). Its outcome is one of

* ``planned``: the result passed this script's own checks: the independent verifier
  (:func:`needleplan.verification.verify`) on the trajectory resampled at 1 kHz against the
  *requested* start and goal, the requested mode kept; for insertions also the tip on the
  line and the axis through the entry within 0.01 mm (computed here from the platform
  poses), the tip ending on the target, the entry on the segment, the shaft clearing every
  keep-out circle and the tip speed under the needle's limit;
* ``refused``: an :class:`~needleplan.errors.InfeasibleError` subclass with a non-empty
  reason (counted by class);
* ``failed``: a returned trajectory that fails a check above, or a
  :class:`~needleplan.errors.VerificationError` (the library caught its own bad result);
* ``crash``: any other exception (the request and the traceback are recorded);
* ``timeout``: the request overran ``--timeout-s``.

Exit status 1 when any request failed, crashed or timed out, else 0. Times are the wall
time of the library call (plan() or plan_insertion()), per request, in each worker after a
warm-up that builds every geometry's NLP.

The module is also imported by tests/test_campaign.py (a reduced run); it is not part of
the needleplan package and needleplan never imports it.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
import time
import traceback
from collections import Counter
from collections.abc import Callable
from multiprocessing.connection import Connection, wait
from typing import Any

import numpy as np

from needleplan import kinematics as kin
from needleplan import plan
from needleplan.errors import InfeasibleError, VerificationError
from needleplan.needle import plan_insertion
from needleplan.robot import Robot, coursework_layout
from needleplan.verification import verify

#: Tolerance of the tip on the insertion line and of the axis through the entry, mm.
LINE_TOLERANCE_MM = 0.01
#: Verification rate, Hz.
VERIFY_RATE_HZ = 1000.0
#: Share of plan requests (the rest are insertions).
PLAN_SHARE = 0.75


# ---------------------------------------------------------------------------------------
# Geometries
# ---------------------------------------------------------------------------------------
def geometries() -> dict[str, Robot]:
    """The campaign's robots, by name (each has a workspace of 45,000 mm^2 or more at phi = 0)."""
    return {
        "seed": Robot.default(),
        "long_distal": Robot(coursework_layout(290.0), coursework_layout(130.0), (170.0,) * 3, (160.0,) * 3),
        "short_distal": Robot(coursework_layout(290.0), coursework_layout(130.0), (170.0,) * 3, (110.0,) * 3),
        "irregular": Robot(
            base_points_mm=((240.0, -160.0), (-265.0, -120.0), (20.0, 300.0)),
            platform_points_mm=((105.0, -70.0), (-120.0, -55.0), (10.0, 125.0)),
            proximal_mm=(175.0, 165.0, 170.0),
            distal_mm=(135.0, 125.0, 140.0),
        ),
    }


_ROBOTS: dict[str, Robot] | None = None


def robots() -> dict[str, Robot]:
    global _ROBOTS
    if _ROBOTS is None:
        _ROBOTS = geometries()
    return _ROBOTS


# ---------------------------------------------------------------------------------------
# Requests (JSON-serialisable dicts; mm and degrees)
# ---------------------------------------------------------------------------------------
def _centre(robot: Robot) -> np.ndarray:
    return np.asarray(robot.base_xy, dtype=float).mean(axis=0)


def _pose(rng: np.random.Generator, robot: Robot, kind: str, phi_deg: float | None = None,
          inside_by_mm: float = 0.5) -> list[float]:
    """A random pose (x_mm, y_mm, phi_deg): ``inside`` (every reach margin ``inside_by_mm``
    above the planning margin), ``boundary`` (smallest margin within a few mm of it, either side) or ``any``
    (uniform in a box larger than the workspace)."""
    c = _centre(robot)
    need = robot.planning.reach_margin_mm
    for _ in range(200):
        k = 256
        xy = c + rng.uniform(-220.0, 220.0, size=(k, 2))
        phi = np.full(k, phi_deg) if phi_deg is not None else rng.uniform(-60.0, 60.0, size=k)
        q = np.column_stack([xy, np.radians(phi)])
        m = np.min(kin.reach_margins(robot, q), axis=1)
        if kind == "inside":
            ok = m > need + inside_by_mm
        elif kind == "boundary":
            ok = np.abs(m - need) < 4.0
        else:
            ok = np.ones(k, dtype=bool)
        idx = np.flatnonzero(ok)
        if idx.size:
            j = int(idx[0])
            return [float(xy[j, 0]), float(xy[j, 1]), float(phi[j])]
    return [float(c[0]), float(c[1]), 0.0 if phi_deg is None else float(phi_deg)]


def _end_pose(rng: np.random.Generator, robot: Robot) -> list[float]:
    u = rng.random()
    kind = "inside" if u < 0.8 else "boundary" if u < 0.92 else "any"
    p = _pose(rng, robot, kind)
    if rng.random() < 0.05:                                   # the same pose, whole turns away
        p[2] += 360.0 * float(rng.choice([-2, -1, 1, 2]))
    return p


def _mode(rng: np.random.Generator) -> str:
    return "auto" if rng.random() < 0.5 else str(rng.choice(kin.MODES))


def _plan_request(rng: np.random.Generator, robot: Robot) -> dict[str, Any]:
    start = _end_pose(rng, robot)
    u = rng.random()
    if u < 0.03:
        goal = list(start)                                   # start equals goal
    elif u < 0.06:
        goal = [start[0] + float(rng.uniform(-1e-3, 1e-3)), start[1], start[2]]     # a tiny move
    else:
        goal = _end_pose(rng, robot)
    return {"kind": "plan", "start_deg": start, "goal_deg": goal, "mode": _mode(rng)}


def _insert_request(rng: np.random.Generator, robot: Robot) -> dict[str, Any]:
    axis_deg = math.degrees(robot.needle.axis_rad)
    needle_deg = axis_deg + float(rng.uniform(-50.0, 50.0))          # phi = needle_deg - axis
    kind = "inside" if rng.random() < 0.85 else "any"
    final = _pose(rng, robot, kind, phi_deg=needle_deg - axis_deg, inside_by_mm=20.0)
    a = math.radians(needle_deg)
    d = np.array([math.cos(a), math.sin(a)])
    ph = math.radians(final[2])
    tip = np.asarray(robot.needle.tip_mm, dtype=float)
    target = np.array(final[:2]) + np.array([math.cos(ph) * tip[0] - math.sin(ph) * tip[1],
                                             math.sin(ph) * tip[0] + math.cos(ph) * tip[1]])
    depth = float(rng.uniform(3.0, 60.0))
    entry = target - depth * d
    req: dict[str, Any] = {"kind": "insert", "target_mm": [float(v) for v in target]}
    u = rng.random()
    if u < 0.6:
        req["entry_mm"] = [float(v) for v in entry]
    else:
        b = math.radians(float(rng.uniform(-30.0, 30.0)))
        n = np.array([-d[1] * math.cos(b) - d[0] * math.sin(b), d[0] * math.cos(b) - d[1] * math.sin(b)])
        length = float(rng.uniform(5.0, 80.0)) if u > 0.02 else 0.0       # a few zero-length segments
        off = float(rng.uniform(0.2, 0.8)) * length
        p1 = entry - off * n
        p2 = entry + (length - off) * n
        req["entry_segment_mm"] = [[float(v) for v in p1], [float(v) for v in p2]]
    circles = []
    for _ in range(int(rng.choice([0, 0, 1, 2]))):
        s = float(rng.uniform(0.0, 1.0))
        c = entry + s * (target - entry) + float(rng.uniform(-25.0, 25.0)) * np.array([-d[1], d[0]])
        circles.append([float(c[0]), float(c[1]), float(rng.uniform(1.0, 10.0))])
    req["avoid"] = circles
    req["start_deg"] = _pose(rng, robot, "inside") if rng.random() < 0.5 else None
    req["standoff_mm"] = float(rng.uniform(0.0, 20.0))
    req["clearance_mm"] = float(rng.uniform(0.0, 4.0))
    req["retract"] = bool(rng.random() < 0.5)
    req["mode"] = _mode(rng)
    return req


def make_requests(n: int, seed: int = 0) -> list[dict[str, Any]]:
    """``n`` requests, round-robin over :func:`geometries` (deterministic in ``seed``)."""
    rng = np.random.default_rng(seed)
    names = list(robots())
    out = []
    for k in range(n):
        name = names[k % len(names)]
        robot = robots()[name]
        req = _plan_request(rng, robot) if rng.random() < PLAN_SHARE else _insert_request(rng, robot)
        req["id"] = k
        req["geometry"] = name
        out.append(req)
    return out


# ---------------------------------------------------------------------------------------
# One request, checked
# ---------------------------------------------------------------------------------------
def _rad(p: list[float]) -> np.ndarray:
    return np.array([p[0], p[1], math.radians(p[2])])


def _tip(robot: Robot, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tip positions (K, 2) and needle directions (K,) from platform poses (written here
    from the definition, not taken from needleplan.needle)."""
    tx, ty = robot.needle.tip_mm
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    tip = np.column_stack([poses[:, 0] + c * tx - s * ty, poses[:, 1] + s * tx + c * ty])
    return tip, poses[:, 2] + robot.needle.axis_rad


def _seg_dist(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(c - a, ab) / max(float(np.dot(ab, ab)), 1e-300), 0.0, 1.0))
    return float(np.linalg.norm(c - (a + t * ab)))


def _check_plan(robot: Robot, req: dict[str, Any], res: Any) -> list[str]:
    problems = []
    if req["mode"] != "auto" and res.mode != req["mode"]:
        problems.append(f"mode {res.mode} returned for requested mode {req['mode']}")
    smp = res.sample_rate(VERIFY_RATE_HZ)
    rep = verify(robot, smp, mode=req["mode"] if req["mode"] != "auto" else res.mode,
                 start=_rad(req["start_deg"]), goal=_rad(req["goal_deg"]), recover_start=bool(res.recovered))
    problems += [f"verify: {r}" for r in rep.reasons]
    return problems


def _check_insert(robot: Robot, req: dict[str, Any], res: Any) -> list[str]:
    problems = []
    if req["mode"] != "auto" and res.mode != req["mode"]:
        problems.append(f"mode {res.mode} returned for requested mode {req['mode']}")
    target = np.asarray(req["target_mm"], dtype=float)
    entry = np.asarray(res.entry_mm, dtype=float)
    if "entry_mm" in req:
        if float(np.max(np.abs(entry - np.asarray(req["entry_mm"])))) > 1e-9:
            problems.append(f"entry {entry.tolist()} is not the requested {req['entry_mm']}")
    else:
        a, b = (np.asarray(p, dtype=float) for p in req["entry_segment_mm"])
        if _seg_dist(entry, a, b) > 1e-6:
            problems.append(f"chosen entry {entry.tolist()} is off the segment by {_seg_dist(entry, a, b):.3g} mm")
    d = (target - entry) / np.linalg.norm(target - entry)
    start = _rad(req["start_deg"]) if req["start_deg"] is not None else np.zeros(3)
    smp = res.sample_rate(VERIFY_RATE_HZ)
    # the expected last pose: the tip on the target (or at the standoff after a retraction)
    tip, direction = _tip(robot, smp.poses)
    goal_tip = entry - req["standoff_mm"] * d if req["retract"] else target
    if float(np.linalg.norm(tip[-1] - goal_tip)) > 1e-6:
        problems.append(f"last tip position {tip[-1].tolist()} is {np.linalg.norm(tip[-1] - goal_tip):.3g} mm "
                        f"from {goal_tip.tolist()}")
    turn = math.remainder(float(direction[-1]) - math.atan2(d[1], d[0]), 2 * math.pi)
    if abs(turn) > 1e-9:
        problems.append(f"the needle ends {math.degrees(turn):.3g} deg off the insertion direction")
    goal = smp.poses[-1]
    rep = verify(robot, smp, mode=req["mode"] if req["mode"] != "auto" else res.mode, start=start, goal=goal,
                 recover_start=bool(res.approach.recovered))
    problems += [f"verify: {r}" for r in rep.reasons]
    phase = smp.extra["phase"]
    on = phase != "approach"
    k0 = int(np.argmax(on)) - 1 if on.any() else len(phase) - 1
    on[max(k0, 0)] = True                                     # the pre-insertion sample
    r = tip[on] - entry
    line = np.abs(r[:, 0] * d[1] - r[:, 1] * d[0])
    axis = np.abs(r[:, 0] * np.sin(direction[on]) - r[:, 1] * np.cos(direction[on]))
    if float(np.max(line)) > LINE_TOLERANCE_MM or float(np.max(axis)) > LINE_TOLERANCE_MM:
        problems.append(f"line error {float(np.max(line)):.3g} mm, axis error {float(np.max(axis)):.3g} mm "
                        f"(tolerance {LINE_TOLERANCE_MM} mm)")
    speed = np.linalg.norm(np.diff(tip[on], axis=0), axis=1) / np.diff(smp.t_s[on])
    if speed.size and float(np.max(speed)) > robot.needle.insertion_speed_mm_s * (1 + 1e-6):
        problems.append(f"tip speed {float(np.max(speed)):.6g} mm/s over {robot.needle.insertion_speed_mm_s:g}")
    for i, (cx, cy, rad) in enumerate(req["avoid"]):
        gap = _seg_dist(np.array([cx, cy]), entry, target) - rad - req["clearance_mm"]
        if gap < -1e-6:
            problems.append(f"keep-out circle {i + 1} is {-gap:.3g} mm inside the clearance")
    return problems


def run_request(req: dict[str, Any]) -> dict[str, Any]:
    """Run one request and check its answer; never raises (the outcome says what happened)."""
    robot = robots()[req["geometry"]]
    out: dict[str, Any] = {"id": req["id"], "geometry": req["geometry"], "kind": req["kind"]}
    mode = req["mode"]
    t0 = time.perf_counter()
    try:
        if req["kind"] == "plan":
            res = plan(robot, _rad(req["start_deg"]), _rad(req["goal_deg"]), mode)
        else:
            res = plan_insertion(
                robot, req["target_mm"], entry=req.get("entry_mm"), entry_segment=req.get("entry_segment_mm"),
                avoid=[tuple(c) for c in req["avoid"]],
                start=None if req["start_deg"] is None else _rad(req["start_deg"]),
                standoff_mm=req["standoff_mm"], clearance_mm=req["clearance_mm"], retract=req["retract"],
                mode=mode)
        out["time_s"] = time.perf_counter() - t0
    except VerificationError as exc:
        out.update(time_s=time.perf_counter() - t0, status="failed",
                   reason=f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:2000],
                   problems=[str(exc)], traceback=traceback.format_exc(), request=req)
        return out
    except InfeasibleError as exc:
        out["time_s"] = time.perf_counter() - t0
        msg = " ".join(str(exc).split())
        if not msg:
            out.update(status="crash", reason=f"{type(exc).__name__} with an empty reason", request=req)
        else:
            out.update(status="refused", reason=type(exc).__name__, error=msg[:400])
        return out
    except Exception as exc:  # noqa: BLE001 - a crash is an outcome to record
        out.update(time_s=time.perf_counter() - t0, status="crash", reason=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(), request=req)
        return out
    try:
        problems = _check_plan(robot, req, res) if req["kind"] == "plan" else _check_insert(robot, req, res)
    except Exception as exc:  # noqa: BLE001
        out.update(status="crash", reason=f"checking the result: {type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(), request=req)
        return out
    if problems:
        out.update(status="failed", reason="; ".join(problems)[:2000], problems=problems, request=req)
    else:
        out.update(status="planned", duration_s=float(res.duration_s), mode=res.mode)
    return out


# ---------------------------------------------------------------------------------------
# Worker pool with per-request deadlines
# ---------------------------------------------------------------------------------------
def _warm_up() -> None:
    """Build every geometry's NLP (so the first timed request of a worker is not a cold one)."""
    for robot in robots().values():
        try:
            plan(robot, (0.0, 0.0, 0.0), (5.0, 5.0, 0.05))
        except InfeasibleError:
            pass


def _worker_main(conn: Connection) -> None:
    _warm_up()
    conn.send(("ready", None))
    while True:
        try:
            req = conn.recv()
        except EOFError:
            return
        if req is None:
            return
        conn.send(("done", run_request(req)))


class _Worker:
    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.ready = False
        self.task: dict[str, Any] | None = None
        self.started = 0.0

    def stop(self, kill: bool = False) -> None:
        if kill:
            self.proc.kill()
        else:
            try:
                self.conn.send(None)
            except OSError:
                self.proc.kill()
        self.proc.join(5.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def run_pool(requests: list[dict[str, Any]], workers: int, timeout_s: float,
             progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Run ``requests`` on ``workers`` processes; a request that takes longer than
    ``timeout_s`` (from the moment its worker received it) is a timeout and its worker is
    killed and replaced. ``workers=0`` runs in this process (no deadline enforced; a
    request over the deadline still counts as a timeout)."""
    results: list[dict[str, Any]] = []
    if workers <= 0:
        _warm_up()
        for k, req in enumerate(requests):
            r = run_request(req)
            if r["time_s"] > timeout_s:
                r = {**r, "status": "timeout", "reason": f"took {r['time_s']:.1f} s", "request": req}
            results.append(r)
            if progress:
                progress(k + 1, len(requests))
        return results
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else None)
    pending = list(reversed(requests))
    pool = [_Worker(ctx) for _ in range(min(workers, max(len(requests), 1)))]
    try:
        while pending or any(w.task is not None for w in pool):
            now = time.perf_counter()
            for w in pool:
                if w.ready and w.task is None and pending:
                    w.task = pending.pop()
                    w.started = time.perf_counter()
                    w.conn.send(w.task)
            deadlines = [w.started + timeout_s - now for w in pool if w.task is not None]
            wait_s = max(min(deadlines, default=1.0), 0.0) + 0.01
            ready = wait([w.conn for w in pool], timeout=wait_s)
            for i, w in enumerate(pool):
                if w.conn in ready:
                    try:
                        kind, payload = w.conn.recv()
                    except (EOFError, OSError):
                        if w.task is not None:
                            results.append({"id": w.task["id"], "geometry": w.task["geometry"],
                                            "kind": w.task["kind"], "status": "crash",
                                            "reason": f"worker process died (exit code {w.proc.exitcode})",
                                            "time_s": time.perf_counter() - w.started, "request": w.task})
                        w.stop(kill=True)
                        pool[i] = _Worker(ctx)
                        continue
                    if kind == "ready":
                        w.ready = True
                    else:
                        results.append(payload)
                        w.task = None
                        if progress:
                            progress(len(results), len(requests))
                elif w.task is not None and time.perf_counter() - w.started > timeout_s:
                    results.append({"id": w.task["id"], "geometry": w.task["geometry"], "kind": w.task["kind"],
                                    "status": "timeout", "reason": f"no answer within {timeout_s:g} s",
                                    "time_s": time.perf_counter() - w.started, "request": w.task})
                    w.stop(kill=True)
                    pool[i] = _Worker(ctx)
                    if progress:
                        progress(len(results), len(requests))
    finally:
        for w in pool:
            w.stop()
    return sorted(results, key=lambda r: r["id"])


# ---------------------------------------------------------------------------------------
# Summary
# ---------------------------------------------------------------------------------------
def _percentiles(times: list[float]) -> dict[str, float]:
    if not times:
        return {"p50_ms": math.nan, "p90_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
    a = np.asarray(times) * 1e3
    return {"p50_ms": float(np.percentile(a, 50)), "p90_ms": float(np.percentile(a, 90)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(np.max(a))}


def summarise(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts and time percentiles, overall, per geometry and per request kind."""
    def block(rs: list[dict[str, Any]]) -> dict[str, Any]:
        st = Counter(r["status"] for r in rs)
        return {
            "requests": len(rs),
            "planned": st["planned"],
            "refused": st["refused"],
            "refused_by_reason": dict(sorted(Counter(r["reason"] for r in rs if r["status"] == "refused").items())),
            "failed_verification": st["failed"],
            "crashes": st["crash"],
            "timeouts": st["timeout"],
            "time": _percentiles([r["time_s"] for r in rs if r["status"] in ("planned", "refused")]),
        }

    out: dict[str, Any] = {"total": block(results), "geometry": {}, "kind": {}}
    for g in dict.fromkeys(r["geometry"] for r in results):
        out["geometry"][g] = block([r for r in results if r["geometry"] == g])
    for k in ("plan", "insert"):
        out["kind"][k] = block([r for r in results if r["kind"] == k])
    out["problems"] = [r for r in results if r["status"] in ("failed", "crash", "timeout")]
    out["results"] = [{k: r.get(k) for k in ("id", "geometry", "kind", "status", "reason", "time_s", "duration_s",
                                             "mode", "error")}
                      for r in results]
    return out


def format_summary(s: dict[str, Any]) -> str:
    head = (f"{'':<14}{'requests':>9}{'planned':>9}{'refused':>9}{'failed':>8}{'crashes':>9}{'timeouts':>9}"
            f"{'p50 ms':>9}{'p90 ms':>9}{'p99 ms':>9}{'max ms':>9}")
    lines = [head]
    rows = [(g, b) for g, b in s["geometry"].items()] + [(f"[{k}]", b) for k, b in s["kind"].items()] + \
        [("total", s["total"])]
    for name, b in rows:
        t = b["time"]
        lines.append(f"{name:<14}{b['requests']:>9}{b['planned']:>9}{b['refused']:>9}{b['failed_verification']:>8}"
                     f"{b['crashes']:>9}{b['timeouts']:>9}{t['p50_ms']:>9.1f}{t['p90_ms']:>9.1f}"
                     f"{t['p99_ms']:>9.1f}{t['max_ms']:>9.1f}")
    lines.append("refused by reason:")
    for name, b in rows:
        reasons = ", ".join(f"{k} {v}" for k, v in b["refused_by_reason"].items()) or "-"
        lines.append(f"  {name:<12} {reasons}")
    for p in s["problems"][:20]:
        lines.append(f"PROBLEM {p['status']} #{p['id']} ({p['geometry']}, {p['kind']}): {p['reason'][:300]}")
        lines.append(f"  request: {json.dumps(p.get('request'))}")
    if len(s["problems"]) > 20:
        lines.append(f"... and {len(s['problems']) - 20} more problems (see --json)")
    return "\n".join(lines)


def run_campaign(n: int, seed: int = 0, workers: int = 2, timeout_s: float = 60.0,
                 progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Make ``n`` requests, run them, return :func:`summarise`'s document plus the settings."""
    t0 = time.perf_counter()
    reqs = make_requests(n, seed)
    results = run_pool(reqs, workers, timeout_s, progress)
    s = summarise(results)
    s["settings"] = {"n": n, "seed": seed, "workers": workers, "timeout_s": timeout_s,
                     "wall_s": time.perf_counter() - t0, "cpus": os.cpu_count()}
    return s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10_000, help="number of requests (default 10000)")
    ap.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2; 0: in this process)")
    ap.add_argument("--timeout-s", type=float, default=60.0, help="deadline per request, s (default 60)")
    ap.add_argument("--json", metavar="FILE", help="write the summary and every problem as JSON")
    args = ap.parse_args(argv)
    if args.n < 1 or not (args.timeout_s > 0):
        ap.error("--n must be >= 1 and --timeout-s > 0")
    step = max(args.n // 20, 1)

    def progress(done: int, total: int) -> None:
        if sys.stderr.isatty() and (done % step == 0 or done == total):
            sys.stderr.write(f"\r{done}/{total}")
            sys.stderr.flush()

    s = run_campaign(args.n, args.seed, args.workers, args.timeout_s, progress)
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    st = s["settings"]
    print(f"campaign: {st['n']} requests, seed {st['seed']}, {st['workers']} workers, timeout {st['timeout_s']:g} s, "
          f"wall {st['wall_s']:.1f} s ({st['cpus']} CPUs)")
    print(format_summary(s))
    if args.json:
        from needleplan.io import atomic_write_text

        atomic_write_text(args.json, lambda fh: json.dump(s, fh, indent=2, default=str))
    bad = s["total"]["failed_verification"] + s["total"]["crashes"] + s["total"]["timeouts"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
