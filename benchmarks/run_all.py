"""The benchmark table: every goal of the issues, measured in one run, with its baseline.

Run from the repository root::

    python benchmarks/run_all.py [--quick] [--no-peers] [--out benchmarks/RESULTS.md] [--json figures.json]
                                 [--readme README.md --readme benchmarks/README.md]

One process runs the in-process benchmarks one after another (IK, workspace, planner, insertion)
with numpy's thread pools pinned to one thread (``OMP_NUM_THREADS=1``, ``OPENBLAS_NUM_THREADS=1``,
``MKL_NUM_THREADS=1``, unless already set); fresh subprocesses time the CLI and give its peak
memory. Each ratio's baseline runs in the same run: the pure-Python seed IK, the port of the coursework report's
workspace loop, straight line + ruckig, the TOPP-RA optimum, a bare interpreter start. The
Markdown table (what, figure, goal, baseline/ratio, status) is printed and written to ``--out``,
under a header with the UTC date, the machine, the versions and this command. ``--readme`` (repeatable) also
replaces the block between ``<!-- bench-table:begin -->`` and ``<!-- bench-table:end -->`` in that
file. ``--quick`` runs small counts for a smoke test; the figures are then
noisier, but the table has the same rows. The peers section (benchmarks/bench_peers.py: OMPL +
TOPP-RA and the optimal-control reference on the same requests) takes minutes; ``--no-peers``
skips it, ``--quick`` runs it without the reference, and without the bench extra its OMPL rows
say "not measured".

The exit status is 1 when a benchmark raised (its rows then say ERROR), else 0: a goal that is
missed is a figure, not a failure.
"""

from __future__ import annotations

import os

_CALLER_ENV = dict(os.environ)          # the CLI subprocesses run with the caller's environment
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
for _var in THREAD_VARS:
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import importlib.metadata  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import resource  # noqa: E402
import shlex  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from typing import Any  # noqa: E402

import bench_animation  # noqa: E402
import bench_batch  # noqa: E402
import bench_ik  # noqa: E402
import bench_insertion  # noqa: E402
import bench_motion  # noqa: E402
import bench_objective  # noqa: E402
import bench_peers  # noqa: E402
import bench_plan  # noqa: E402
import bench_timing  # noqa: E402
import bench_workspace  # noqa: E402
import tail  # noqa: E402
from _machine import cpu_model  # noqa: E402 - a sibling script module

import needleplan as npl  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Row labels, in table order (tests/test_benchmarks_smoke.py checks that each is present).
ROWS = (
    "IK throughput, kinematics.ik",
    "IK throughput, kinematics.leg_ik",
    "Workspace, coursework grid, 37 orientations",
    "Workspace, coursework grid, 37 orientations, mode +++",
    "Plan cold, reference move",
    "NLP per solve, reference move, warm median",
    "NLP per plan, reference move, warm median",
    "Whole plan(), reference move, warm median",
    "Whole plan(), reference move in its mode, warm median",
    "Duration / TOPP-RA optimum, median",
    "Duration / TOPP-RA optimum, max",
    "Duration / TOPP-RA optimum, short moves",
    "Duration / TOPP-RA optimum, short moves the jerk limits allow under 1.3",
    "Duration / jerk-limited optimum",
    "Peers: needleplan, smooth objective",
    "Peers: needleplan, time objective",
    "Peers: OMPL RRTConnect + TOPP-RA",
    "Peers: OMPL RRTConnect + TOPP-RA, stretched for jerk",
    "Peers: optimal-control reference",
    "Option minimum_time=True",
    "Objective time, reference move",
    "Objective time over",
    "Objective time, warm plan()",
    "Time law, one limit raised",
    "Time law, jerk limit 100 times",
    "Time law branch",
    "Connected-but-not-straight pairs, success",
    "Connected-but-not-straight pairs, median time",
    "CLI wall time",
    "Insertion plan, single entry, warm median",
    "Insertion plan, entry segment, warm median",
    "Insertion plan, body + two keep-outs, warm median",
    "Session of 6 targets, order fastest, warm median",
    "Stop from a loaded plan, warm median",
    "Retime, pure time scaling, warm median",
    "Plan from the joint encoders, added time",
    "Animation, reference move, 20 frames/s GIF",
    "Planning-time tail, p99 / reference move",
    "Planning-time tail, max / reference move",
    "Planning-time tail, feasible moves refused",
    "Batch, 2 workers / 1 worker throughput",
    "Peak memory, CLI plan process",
    "Peak memory, benchmark process",
)

# Counts: (full, quick).
COUNTS = {
    "ik_poses": (1_000_000, 100_000), "ik_repeat": (7, 3), "ik_baseline": (100_000, 10_000),
    "ws_repeat": (20, 3), "ws_port_step": (6, 15), "ws_port_repeat": (3, 1),
    "plan_repeats": (30, 5), "pairs": (60, 4), "topp_pairs": (20, 4), "short_moves": (30, 3), "cli_repeats": (5, 3),
    "ins_repeats": (15, 3), "motion_repeats": (30, 4), "monotonicity": (200, 6), "branch_limit_sets": (4, 0),
    "anim_repeats": (3, 1), "batch_requests": (1000, 40), "tail_requests": (280, 14),
    "objective": ((3, 10, 10), (1, 2, 2)), "peer_pairs": (20, 0), "peer_short": (15, 1),
}


@dataclass
class Row:
    what: str
    figure: str
    goal: str
    baseline: str
    status: str


def label(start: str) -> str:
    """The entry of ROWS that is ``start`` (so the sections name their rows, not indices)."""
    assert start in ROWS, start
    return start


def label_of(row: Row) -> str:
    """The entry of ROWS that the row's text starts with (the longest, as labels nest)."""
    return max((label for label in ROWS if row.what.startswith(label)), key=len)


def status(value: float, limit: float, at_least: bool = False) -> str:
    ok = value >= limit if at_least else value <= limit
    return "meets" if ok else "**misses**"


# ---------------------------------------------------------------------------------------------
# Header
# ---------------------------------------------------------------------------------------------
def _ram_gib() -> str:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    return f"{int(line.split()[1]) / 2**20:.1f} GiB RAM"
    except OSError:
        pass
    return "RAM unknown"


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _git() -> str:
    try:
        head = subprocess.run(["git", "-C", REPO, "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", REPO, "status", "--porcelain", "--", "needleplan"],
                               capture_output=True, text=True, check=True).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError):
        return "git revision unknown"
    changed = [line[3:] for line in dirty if line.strip()]
    return f"git {head}" + (f" with uncommitted changes in {', '.join(changed)}" if changed else " (clean)")


def _busy_cpu_s() -> float:
    """CPU seconds all processes have spent busy since boot (/proc/stat), or NaN."""
    try:
        with open("/proc/stat") as fh:
            ticks = [int(v) for v in fh.readline().split()[1:]]
    except (OSError, ValueError):
        return float("nan")
    idle = ticks[3] + (ticks[4] if len(ticks) > 4 else 0)
    return (sum(ticks[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def _own_cpu_s() -> float:
    """CPU seconds of this process and its reaped children."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def machine_line() -> str:
    return (f"{cpu_model()}, {os.cpu_count()} cores, {_ram_gib()}; {platform.system()} {platform.release()}; "
            f"Python {platform.python_version()}, numpy {_version('numpy')}, casadi {_version('casadi')}, "
            f"ruckig {_version('ruckig')}, toppra {_version('toppra')}; needleplan {_version('needleplan')} "
            f"({_git()})")


# ---------------------------------------------------------------------------------------------
# Sections: each returns its rows; a section that raises becomes ERROR rows
# ---------------------------------------------------------------------------------------------
def ik_rows(f: dict[str, Any]) -> list[Row]:
    base = f["baseline_per_s"]
    out = []
    # issue 16 raised kinematics.ik's goal; leg_ik keeps the first one
    for what, key, detail, limit in ((label("IK throughput, kinematics.ik"), "ik_per_s", "3 legs per pose",
                                      bench_ik.IK_GOAL_PER_S),
                                     (label("IK throughput, kinematics.leg_ik"), "leg_ik_per_s", "1 leg, 2 branches",
                                      bench_ik.GOAL_PER_S)):
        out.append(Row(f"{what} ({detail}; {f['poses']:,} per batch, best of {f['repeat']})",
                       f"{f[key] / 1e6:.2f} M/s", f"≥ {limit / 1e6:g} M leg solutions/s, one core",
                       f"the coursework report's IK.m in pure Python: {base / 1e6:.2f} M/s; **{f[key] / base:.1f}×**",
                       status(f[key], limit, at_least=True)))
    return out


def workspace_rows(f: dict[str, Any]) -> list[Row]:
    port_ns = f["port_best_s"] / f["port_cells"] * 1e9
    rows = [Row(f"{label('Workspace, coursework grid, 37 orientations')} (361×361 cells × 37 orientations, median of {f['repeat']})",
                f"{f['median_s'] * 1e3:.1f} ms (best {f['best_s'] * 1e3:.1f}, first call {f['first_s'] * 1e3:.0f})",
                f"≤ {bench_workspace.BUDGET_S * 1e3:.0f} ms",
                f"seed loop port ({f['port_step_mm']} mm grid, best of {f['port_runs']}): {port_ns:,.0f} ns per "
                f"(cell, orientation); **{f['speedup_median']:,.0f}×** (median; best vs best "
                f"{f['speedup_best']:,.0f}×)",
                status(f["median_s"], bench_workspace.BUDGET_S))]
    if "mode_median_s" in f:
        rows.append(Row(f"{label('Workspace, coursework grid, 37 orientations, mode +++')} (adds type-2 fields and the singularity-free mask)",
                        f"{f['mode_median_s'] * 1e3:.0f} ms", "none set", "same grid without a mode: "
                        f"{f['mode_median_s'] / f['median_s']:.1f}× its time", "info"))
    return rows


#: Issue 16's goals: plan() of the reference move in a fixed mode, and the CLI.
FIXED_PLAN_GOAL_MS = 10.0
CLI_GOAL_S = 0.3


def seed_rows(f: dict[str, Any], fixed: dict[str, Any] | None = None) -> list[Row]:
    move = "(0,0,0) → (60 mm, 60 mm, 30°), mode auto"
    warm = f["warm_plan_ms_median"]
    return [
        Row(f"{label('Plan cold, reference move')} {move}: first plan() in the process, builds the NLP", f"{f['cold_plan_ms']:.0f} ms",
            "none set", f"warm plan() median {warm:.1f} ms; cold {f['cold_plan_ms'] / warm:.1f}× warm", "info"),
        Row(f"{label('NLP per solve, reference move, warm median')} ({f['nlp_iterations_median']:.0f} IPOPT iterations median)",
            f"{f['warm_nlp_per_solve_ms_median']:.1f} ms", "NLP ≤ 10 ms median",
            f"{100 * f['warm_nlp_per_solve_ms_median'] / warm:.0f} % of the warm plan()",
            status(f["warm_nlp_per_solve_ms_median"], 10.0)),
        Row(f"{label('NLP per plan, reference move, warm median')} ({f['nlp_solves_per_plan']:.1f} solves per plan, mode auto; chose {f['mode']})",
            f"{f['warm_nlp_per_plan_ms_median']:.1f} ms", "NLP ≤ 10 ms median",
            f"{100 * f['warm_nlp_per_plan_ms_median'] / warm:.0f} % of the warm plan()",
            status(f["warm_nlp_per_plan_ms_median"], 10.0)),
        Row(f"{label('Whole plan(), reference move, warm median')} (NLP, timing, verification)", f"{warm:.1f} ms", "≤ 30 ms median",
            f"cold plan {f['cold_plan_ms']:.0f} ms", status(warm, 30.0)),
    ] + ([] if fixed is None else [
        Row(f"{label('Whole plan(), reference move in its mode, warm median')} ({fixed['mode']}, the robot's own mode: "
            "plan()'s and the CLI's default; "
            f"NLP {fixed['warm_nlp_per_plan_ms_median']:.1f} ms of it)", f"{fixed['warm_plan_ms_median']:.1f} ms",
            f"≤ {FIXED_PLAN_GOAL_MS:g} ms median", f"mode auto: {warm:.1f} ms",
            status(fixed["warm_plan_ms_median"], FIXED_PLAN_GOAL_MS))])


def topp_rows(tr: dict[str, float] | None, n_plans: int) -> list[Row]:
    if tr is None:
        return [Row(label, "not measured", "≤ 1.3", "toppra not installed: pip install -e '.[bench]'",
                    "not measured") for label in (label("Duration / TOPP-RA optimum, median"), label("Duration / TOPP-RA optimum, max"))]
    base = (f"TOPP-RA, velocity + acceleration limits only, same path; {tr['paths']} of {n_plans} plans "
            "(reference move + random connected-but-not-straight pairs)")
    return [Row(label("Duration / TOPP-RA optimum, median"), f"{tr['median']:.3f}", "≤ 1.3", base, status(tr["median"], 1.3)),
            Row(label("Duration / TOPP-RA optimum, max"), f"{tr['max']:.3f}", "≤ 1.3", base, status(tr["max"], 1.3))]


def reference_rows(short: dict[str, Any] | None, floor: dict[str, Any] | None, allowed: dict[str, Any] | None,
                   jerk: dict[str, Any] | None, span: str) -> list[Row]:
    """Short moves against TOPP-RA, with the jerk-limited optimum as the floor, and those
    whose floor is within the goal; all plans against the jerk-limited optimum."""
    if short is None or floor is None:
        rows = [Row(label, "not measured", "≤ 1.3", "toppra not installed: pip install -e '.[bench]'",
                    "not measured") for label in (label("Duration / TOPP-RA optimum, short moves"), label("Duration / TOPP-RA optimum, short moves the jerk limits allow under 1.3"))]
    else:
        rows = [Row(f"{label('Duration / TOPP-RA optimum, short moves')} ({span}, the robot's own mode; {short['paths']} of {short['of']} plans)",
                    f"median {short['median']:.3f}, max {short['max']:.3f}; {short['over_1_3']} of "
                    f"{short['paths']} over 1.3", "≤ 1.3",
                    f"the jerk-limited optimum on the same paths (estimated, benchmarks/jerk_optimum.py): "
                    f"median {floor['median']:.3f}, max {floor['max']:.3f} × TOPP-RA; "
                    f"{floor['over_1_3']} of {floor['paths']} over 1.3", status(short["max"], 1.3))]
        if allowed is None:
            rows.append(Row(label("Duration / TOPP-RA optimum, short moves the jerk limits allow under 1.3"), "none", "≤ 1.3", "every short move's jerk-limited optimum is over 1.3",
                            "not measured"))
        else:
            rows.append(Row(f"{label('Duration / TOPP-RA optimum, short moves the jerk limits allow under 1.3')} ({allowed['paths']} of the {short['paths']} short moves: those whose "
                            "jerk-limited optimum is within 1.3 × TOPP-RA)",
                            f"median {allowed['median']:.3f}, max {allowed['max']:.3f}; {allowed['over_1_3']} of "
                            f"{allowed['paths']} over 1.3", "≤ 1.3",
                            "the goal where the jerk limits allow it; the others cannot meet it (row above)",
                            status(allowed["max"], 1.3)))
    if jerk is None:
        rows.append(Row(label("Duration / jerk-limited optimum"), "not measured", "none set", "no jerk-limited optimum converged", "info"))
    else:
        rows.append(Row(f"{label('Duration / jerk-limited optimum')} (velocity, acceleration and jerk limits; all {jerk['paths']} plans above)",
                        f"median {jerk['median']:.3f}, p90 {jerk['p90']:.3f}, max {jerk['max']:.3f}", "none set",
                        "direct collocation with IPOPT over equal constant-jerk pieces, limits at the piece "
                        "boundaries (benchmarks/jerk_optimum.py): an estimate, the pieces restricting the motion "
                        "and the boundary-only limits relaxing it", "info"))
    return rows


def option_rows(f: dict[str, Any], default_warm_ms: float | None) -> list[Row]:
    ratio = f["vs_topp"]
    seed = f["seed_move"]
    figure = "not measured" if ratio is None else \
        f"duration / TOPP-RA median {ratio['median']:.3f}, max {ratio['max']:.3f} ({ratio['paths']} plans)"
    default = "" if default_warm_ms is None else f" (default options: {default_warm_ms:.1f} ms)"
    return [Row(f"{label('Option minimum_time=True')} (the minimum-time NLP on every move, not only short ones; the reference move and "
                "pairs of the TOPP-RA rows, same paths)", figure, "none set",
                f"reference move: {seed['duration_s']:.3f} s, plan() warm median {seed['warm_plan_ms_median']:.1f} ms"
                + default, "info")]


def pairs_rows(hp: dict[str, Any]) -> list[Row]:
    n = hp["pairs"]
    return [
        Row(f"{label('Connected-but-not-straight pairs, success')} ({n} random pairs, one mode each; planned and verified at 1 kHz)",
            f"{100 * hp['success_rate']:.1f} % ({hp['planned_and_verified']}/{n})", "≥ 95 %",
            f"straight line + ruckig: {100 * hp['baseline_straight_line_success']:.1f} %",
            status(hp["success_rate"], 0.95, at_least=True)),
        Row(f"{label('Connected-but-not-straight pairs, median time')} (plan() with its 1 kHz verification, caches warm; p95 {hp['p95_ms']:.0f} ms; "
            f"first pass, building the per-mode grids: median {hp['first_pass_median_ms']:.1f} ms)",
            f"{hp['median_ms']:.1f} ms", "≤ 50 ms median",
            f"straight line + ruckig: {hp['baseline_median_ms']:.1f} ms median "
            f"({hp['median_ms'] / hp['baseline_median_ms']:.0f}× its time, at its success rate)",
            status(hp["median_ms"], 50.0)),
    ]


def cli_rows(c: dict[str, Any]) -> list[Row]:
    mib = c["maxrss_kib_max"] / 1024
    return [
        Row(f"{label('CLI wall time')}: `{c['command']}` (median of {c['repeats']} fresh processes)",
            f"{c['wall_s_median']:.2f} s", f"≤ {CLI_GOAL_S:g} s",
            f"bare `python -c pass`: {c['bare_python_wall_s_median']:.3f} s", status(c["wall_s_median"], CLI_GOAL_S)),
        Row(f"{label('Peak memory, CLI plan process')} (ru_maxrss of the `needleplan plan` child, max over its runs)",
            f"{mib:.0f} MiB", "none set",
            f"bare `python -c pass`: {c['bare_python_maxrss_kib_max'] / 1024:.0f} MiB (both started by a "
            f"launcher of {c['launcher_kib_max'] / 1024:.0f} MiB, the floor of either figure)", "info"),
    ]


def insertion_rows(f: dict[str, Any]) -> list[Row]:
    single, seg, body = f["cases"]["single"], f["cases"]["segment"], f["cases"]["body + two keep-outs"]
    ses = f["session"]
    goal = f"≤ {bench_insertion.GOAL_MS:g} ms"
    return [
        Row(f"{label('Insertion plan, single entry, warm median')}: target (10, 40) mm via entry (0, 0), approach + insertion + retraction, "
            f"median of {f['repeats']}", f"{single['median_ms']:.1f} ms (approach {single['approach_ms']:.0f})",
            goal, f"plan() of the approach alone: {f['baseline_approach_ms']:.1f} ms; "
            f"{f['ratio_to_baseline']:.1f}× its time", status(single["median_ms"], bench_insertion.GOAL_MS)),
        Row(f"{label('Insertion plan, entry segment, warm median')}: entry chosen on (-40, 0)-(40, -10) mm, from (0, -20, 0)",
            f"{seg['median_ms']:.1f} ms (approach {seg['approach_ms']:.0f})", goal,
            f"{seg['median_ms'] / f['baseline_approach_ms']:.1f}× the approach alone",
            status(seg["median_ms"], bench_insertion.GOAL_MS)),
        Row(f"{label('Insertion plan, body + two keep-outs, warm median')}: examples/data robot (150 mm needle), body, a "
            "keep-out circle and polygon, the entry chosen on the whole outline, retraction",
            f"{body['median_ms']:.1f} ms (approach {body['approach_ms']:.0f})", f"≤ {bench_insertion.BODY_GOAL_MS:g} ms",
            f"{body['median_ms'] / f['baseline_approach_ms']:.1f}× the plain approach above",
            status(body["median_ms"], bench_insertion.BODY_GOAL_MS)),
        Row(f"{label('Session of 6 targets, order fastest, warm median')}: examples/data/brachytherapy.toml, median of "
            f"{ses['repeats']}", f"{ses['median_ms']:.0f} ms", f"≤ {bench_insertion.SESSION_GOAL_MS:g} ms",
            f"the given order: {ses['given_median_ms']:.0f} ms; motion {ses['duration_s']:.1f} s against "
            f"{ses['given_duration_s']:.1f} s", status(ses["median_ms"], bench_insertion.SESSION_GOAL_MS)),
    ]


def motion_rows(f: dict[str, Any]) -> list[Row]:
    n = f["repeats"]
    return [
        Row(f"{label('Stop from a loaded plan, warm median')}: reference move saved and loaded, stop(plan, T) at {n} "
            f"instants (max {f['stop_max_ms']:.1f} ms)", f"{f['stop_median_ms']:.2f} ms", "≤ 5 ms",
            f"loading the plan file (verified again): {f['load_ms']:.1f} ms", status(f["stop_median_ms"], 5.0)),
        Row(f"{label('Retime, pure time scaling, warm median')}: Scaling(0.5, 0.25, 0.125), exactly twice as long "
            f"(velocity-only 0.5, timed afresh too: {f['retime_velocity_median_ms']:.1f} ms)",
            f"{f['retime_uniform_median_ms']:.2f} ms", "≤ 10 ms", "—", status(f["retime_uniform_median_ms"], 10.0)),
        Row(f"{label('Plan from the joint encoders, added time')}: plan() of the reference move from JointState "
            f"({f['plan_from_joints_median_ms']:.1f} ms) against from the pose ({f['plan_from_pose_median_ms']:.1f} ms), "
            "warm medians, alternated", f"{f['from_joints_adds_ms']:+.2f} ms", "≤ 1 ms",
            f"plan() from the pose: {f['plan_from_pose_median_ms']:.1f} ms", status(f["from_joints_adds_ms"], 1.0)),
    ]
def animation_rows(f: dict[str, Any]) -> list[Row]:
    w, h = f["size_px"]
    return [Row(f"{label('Animation, reference move, 20 frames/s GIF')} ({f['frames']} frames, {w}×{h} px, "
                f"render_animation of the plan sampled at 100 Hz; median of {f['first_repeats']} after a first run)",
                f"{f['median_s']:.2f} s ({f['bytes'] / 1e6:.1f} MB)", f"≤ {bench_animation.GOAL_S:g} s",
                f"warm plan() of the move {f['plan_ms']:.0f} ms; {f['median_s'] * 1e3 / f['frames']:.0f} ms per frame",
                status(f["median_s"], bench_animation.GOAL_S))]


def batch_rows(f: dict[str, Any]) -> list[Row]:
    one, two = f["one"], f["two"]
    return [Row(f"{label('Batch, 2 workers / 1 worker throughput')}: `needleplan batch` of {f['requests']:,} random "
                f"moves ({two['ok']} planned, {two['refused']} refused), fresh processes, whole command",
                f"**{f['ratio']:.2f}×** ({two['per_s']:.1f} requests/s in {two['wall_s']:.1f} s)",
                f"≥ {bench_batch.GOAL_RATIO:g}× on {f['cores']} cores",
                f"1 worker (plans in the command's process): {one['per_s']:.1f} requests/s in {one['wall_s']:.1f} s; "
                f"two CPU-bound processes / one on the machine meanwhile {f['machine_ratio'][0]:.2f}× before, "
                f"{f['machine_ratio'][1]:.2f}× after (the ceiling)" + ("" if f["same_outcomes"] else "; **outcomes differ**"),
                status(f["ratio"], bench_batch.GOAL_RATIO, at_least=True))]


def objective_rows(f: dict[str, Any]) -> list[Row]:
    s, n = f["reference"], f["moves"]
    kinds = "; ".join(f"{k}: median {v['ratio_median']:.3f}, {v['improved']} of {v['moves']} improved"
                      for k, v in f["per_kind"].items())
    return [
        Row(f"{label('Objective time, reference move')} (mode +++; PlanOptions(objective='time'))",
            f"{s['time_s']:.3f} s ({s['ratio']:.3f} × smooth)", "never slower than smooth",
            f"objective smooth: {s['smooth_s']:.3f} s", status(s["ratio"], 1.0)),
        Row(f"{label('Objective time over')} {n} moves (the reference move, hard pairs, short moves; "
            f"{f['verified']} of {n} verified independently at 1 kHz; {kinds})",
            f"duration / smooth: median {f['ratio_median']:.3f}, max {f['ratio_max']:.3f}", "max ≤ 1",
            f"{f['improved']} of {n} faster than the smooth plan", status(f["ratio_max"], 1.0)),
        Row(f"{label('Objective time, warm plan()')} (reference move; cold, building the time NLP: "
            f"{f['cold_time_plan_ms']:.0f} ms; over the {n} moves: median {f['time_ms_median']:.0f} ms)",
            f"{s['time_ms']:.0f} ms", "≤ 100 ms", f"objective smooth: {s['smooth_ms']:.1f} ms",
            status(s["time_ms"], 100.0)),
    ]


def tail_rows(f: dict[str, Any]) -> list[Row]:
    n, geo = f["requests"], len(f["by_geometry"])
    spread = (f"{n} requests over {geo} robot geometries, auto and every mode, plans and refusals alike, "
              f"planners warmed up; p50 {f['p50_ms']:.0f} ms, p99 {f['p99_ms']:.0f} ms, max {f['max_ms']:.0f} ms")
    return [
        Row(f"{label('Planning-time tail, p99 / reference move')} ({spread})", f"{f['p99_ratio']:.1f}×",
            f"≤ {tail.GOAL_P99:g}×", f"reference move's warm plan(): {f['reference_ms']:.1f} ms (same process)",
            status(f["p99_ratio"], tail.GOAL_P99)),
        Row(f"{label('Planning-time tail, max / reference move')} (slowest refusal {f['refusals_max_ms']:.0f} ms)",
            f"{f['max_ratio']:.1f}×", f"≤ {tail.GOAL_MAX:g}×", f"{f['planned']} planned, {f['refused']} refused",
            status(f["max_ratio"], tail.GOAL_MAX)),
        Row(f"{label('Planning-time tail, feasible moves refused')} (every 'planning failed' put to an independent "
            f"fine-grid search; {f['planning_failed']} such refusals)", f"{f['feasible_refused']}", "0",
            "benchmarks/reference_search.py", status(f["feasible_refused"], 0.0)),
    ]


def time_law_rows(mono: dict[str, Any], jerk: dict[str, Any] | None, br: dict[str, Any]) -> list[Row]:
    """Monotonicity in the limits, the jerk-to-infinity ratio and one row per branch."""
    w = mono["worst"]
    rows = [Row(f"{label('Time law, one limit raised')} ({mono['cases']} random paths and per-joint limits, one "
                "velocity, acceleration or jerk limit raised 1.05 to 20 times, of one joint or all): duration after "
                "/ before", f"max {mono['max']:.4f}, median {mono['median']:.4f}; {mono['over_1_01']} over 1.01 "
                f"({mono['slower_at_all']} slower at all)", "≤ 1.01",
                f"worst: {w['limit']} of joint {w['joint']} × {w['factor']:.2f}", status(mono["max"], 1.01))]
    if jerk is None:
        rows.append(Row(label("Time law, jerk limit 100 times"), "not measured", "≤ 1.05",
                        "toppra not installed: pip install -e '.[bench]'", "not measured"))
    else:
        rows.append(Row(f"{label('Time law, jerk limit 100 times')} the default: duration / TOPP-RA's "
                        f"velocity-and-acceleration optimum ({jerk['paths']} plans: reference move + pairs)",
                        f"median {jerk['median']:.3f}, max {jerk['max']:.3f}", "≤ 1.05",
                        "TOPP-RA on the same paths, the jerk limit ignored", status(jerk["max"], 1.05)))
    for name, b in br["branches"].items():
        rows.append(Row(f"{label('Time law branch')}: {name} ({br['cases']} timings: the benchmark's plans at the "
                        "default and at random per-joint limits)",
                        f"wins on {b['wins']} by more than 0.5 % (median gain {b['gain_median']:.3f}, max "
                        f"{b['gain_max']:.3f}); costs on {b['costs']}", "kept only where it pays",
                        f"the time law without it; it takes {b['saves_ms_median']:.1f} ms of the median "
                        f"{br['whole_ms_median']:.1f} ms", "info"))
    return rows


PEER_LABELS = {
    "needleplan smooth": "Peers: needleplan, smooth objective",
    "needleplan time": "Peers: needleplan, time objective",
    "OMPL + TOPP-RA": "Peers: OMPL RRTConnect + TOPP-RA",
    "OMPL + TOPP-RA stretched": "Peers: OMPL RRTConnect + TOPP-RA, stretched for jerk",
    "reference": "Peers: optimal-control reference",
}
TIME_GOAL = 1.05                 # issue 16: the time objective within 5 % of the reference


def _ratio(r: dict[str, float] | None) -> str:
    return "—" if r is None else f"median {r['median']:.3f}, max {r['max']:.3f} ({r['n']})"


def peers_rows(f: dict[str, Any] | None, skipped: str) -> list[Row]:
    """One row per method: valid / run, planning time, duration ratios; ``skipped`` says why
    a method was not measured."""
    methods = {} if f is None else f["summary"]
    c = {} if f is None else f["counts"]
    what = (f"({c.get('ref_move', 0)} reference moves, {c.get('pair', 0)} connected-but-not-straight pairs, "
            f"{c.get('short', 0)} short moves; verified at 1 kHz, jerk included)")
    rows = []
    for method, name in PEER_LABELS.items():
        s = methods.get(method)
        text = name
        if method == "needleplan time" and f is not None and "minimum_time" in f["time_option"]:
            text += ' (objective="time" not in this needleplan yet: PlanOptions(minimum_time=True))'
        goal = f"≤ {TIME_GOAL:g} × reference" if method == "needleplan time" else "none set"
        if s is None:
            if f is None:
                why = skipped
            elif method.startswith("OMPL"):
                why = f["ompl_missing"] or "not run"
            else:
                why = skipped or "not run"
            rows.append(Row(text, "not measured", goal, why, "not measured"))
            continue
        ran = "reference moves and pairs" if method == "reference" else "every request"
        figure = f"{s['valid']}/{s['ran']} valid ({ran}); {s['time_ms_median']:,.0f} ms median"
        ratios = f"duration / reference {_ratio(s['vs_reference'])}; / needleplan smooth {_ratio(s['vs_smooth'])}"
        verdict = "info"
        if method == "needleplan time" and s["vs_reference"] is not None:
            verdict = status(s["vs_reference"]["max"], TIME_GOAL)
        rows.append(Row(f"{text} {what}", figure, goal, ratios, verdict))
    return rows


def error_rows(labels: tuple[str, ...], exc: BaseException) -> list[Row]:
    msg = f"{type(exc).__name__}: {exc}".replace("|", "/").replace("\n", " ")[:160]
    return [Row(label, "—", "—", msg, "ERROR") for label in labels]


# ---------------------------------------------------------------------------------------------
def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(quick: bool, with_peers: bool = True) -> tuple[list[Row], dict[str, Any], list[str]]:
    k = {name: pair[1 if quick else 0] for name, pair in COUNTS.items()}
    rows: list[Row] = []
    figures: dict[str, Any] = {"counts": k}
    notes: list[str] = []
    failed = False
    rss: dict[str, float] = {}                  # peak RSS (MiB) of this process after each section

    def section(name: str, labels: tuple[str, ...], fn: Callable[[], list[Row]]) -> None:
        nonlocal failed
        _log(f"[run_all] {name} ...")
        t0 = time.perf_counter()
        try:
            rows.extend(fn())
        except Exception as exc:  # a broken section must not hide the others
            failed = True
            traceback.print_exc()
            rows.extend(error_rows(labels, exc))
        rss[name] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        _log(f"[run_all] {name}: {time.perf_counter() - t0:.1f} s")

    def ik() -> list[Row]:
        f = figures["ik"] = bench_ik.measure(k["ik_poses"], k["ik_repeat"], k["ik_baseline"])
        notes.append(f"IK: max |leg_ik - the coursework report's IK.m| = {f['max_err_rad']:.1e} rad on 1000 legs.")
        return ik_rows(f)

    def ws() -> list[Row]:
        f = figures["workspace"] = bench_workspace.measure(k["ws_repeat"], k["ws_port_step"], k["ws_port_repeat"])
        notes.append(f"Workspace: on the port's {f['port_grid']}×{f['port_grid']} grid the per-cell orientation "
                     f"counts agree on {f['cells_agree']} of {f['port_cells_2d']} cells; the rest lie on "
                     "d = |l1 - l2| (margin 0 mm), which the coursework report's IK.m accepts and the reach test rejects.")
        return workspace_rows(f)

    robot = npl.Robot.default()

    def seed() -> list[Row]:
        f = figures.setdefault("seed_move", bench_plan.seed_move(robot, k["plan_repeats"], mode="auto"))
        # the robot's own mode: what plan() and the CLI do without a mode
        fixed = figures["seed_move_fixed_mode"] = bench_plan.seed_move(robot, k["plan_repeats"], cold=False)
        notes.append(f"Reference move in the robot's own mode {fixed['mode']} (plan()'s and the CLI's default): plan() "
                     f"warm median {fixed['warm_plan_ms_median']:.1f} ms, NLP per plan "
                     f"{fixed['warm_nlp_per_plan_ms_median']:.1f} ms; mode auto (chose {f['mode']}, "
                     f"{f['nlp_solves_per_plan']:.1f} solves per plan): {f['warm_plan_ms_median']:.1f} and "
                     f"{f['warm_nlp_per_plan_ms_median']:.1f} ms.")
        return seed_rows(f, fixed)

    def cli() -> list[Row]:
        return cli_rows(figures.setdefault("cli", bench_plan.cli_runs(k["cli_repeats"], _CALLER_ENV)))

    hard: list[Any] = []

    def pairs() -> list[Row]:
        t0 = time.perf_counter()
        hard.extend(bench_plan.hard_pairs(robot, k["pairs"]))
        gen_s = time.perf_counter() - t0
        hp = figures["hard_pairs"] = bench_plan.run_hard_pairs(robot, hard)
        notes.append(f"Pairs: {len(hard)} generated in {gen_s:.1f} s (seed 7; straight line fails a margin or the "
                     "type-2 bound, a 5 mm / 2.5° grid search connects them); refusals: "
                     f"{hp['refusals'] or 'none'}.")
        return pairs_rows(hp)

    plans: list[Any] = []
    plan_refs: list[dict[str, Any]] = []        # TOPP-RA per plan, shared by the next section

    def topp() -> list[Row]:
        plans.extend(bench_plan.topp_samples(robot, hard[:k["topp_pairs"]]))
        plan_refs.extend(bench_plan.duration_references(robot, plans, jerk_optimum=False))
        tr = figures["topp_ratio"] = bench_plan.ratio_summary(plan_refs, "duration_s", "topp_s")
        return topp_rows(tr, len(plans))

    def references() -> list[Row]:
        short = bench_plan.duration_references(robot, short_plans())
        bench_plan.add_jerk_optimum(robot, plans, plan_refs)
        longer = bench_plan.ratio_summary(plan_refs, "duration_s", "jerk_optimum_s")
        if longer is not None:
            notes.append(f"Duration / jerk-limited optimum on the {longer['paths']} longer plans (reference move and pairs, "
                         f"timed by the sections by default): median {longer['median']:.3f}, max {longer['max']:.3f}.")
        every = plan_refs + short
        f = figures["references"] = {
            "short_vs_topp": bench_plan.ratio_summary(short, "duration_s", "topp_s"),
            "short_floor": bench_plan.ratio_summary(short, "jerk_optimum_s", "topp_s"),
            "all_vs_jerk_optimum": bench_plan.ratio_summary(every, "duration_s", "jerk_optimum_s"),
            "plans": every}
        allowed = [x for x in short if x["topp_s"] is not None and x["jerk_optimum_s"] is not None
                   and float(x["jerk_optimum_s"]) <= 1.3 * float(x["topp_s"])]
        f["short_allowed"] = bench_plan.ratio_summary(allowed, "duration_s", "topp_s")
        d = [math.hypot(r.goal.x_mm - r.start.x_mm, r.goal.y_mm - r.start.y_mm) for r in short_plans()]
        span = f"x-y distance {min(d):.1f}-{max(d):.1f} mm, median {statistics.median(d):.1f}"
        return reference_rows(f["short_vs_topp"], f["short_floor"], f["short_allowed"], f["all_vs_jerk_optimum"],
                              span)

    short_cache: list[Any] = []

    def short_plans() -> list[Any]:
        if not short_cache:
            short_cache.extend(bench_plan.short_moves(robot, k["short_moves"]))
        return short_cache

    def option() -> list[Row]:
        # the default's cost on short moves: plan() with and without the minimum-time NLP
        moves = [(r.start, r.goal) for r in short_plans()]
        per: dict[str, list[float]] = {}
        for name, opts in (("default", None), ("sections", npl.PlanOptions(minimum_time=False))):
            for a, b in moves[:2]:
                npl.plan(robot, a, b, options=opts)                      # warm
            per[name] = []
            for a, b in moves:
                t0 = time.perf_counter()
                npl.plan(robot, a, b, options=opts)
                per[name].append((time.perf_counter() - t0) * 1e3)
        notes.append(f"Short moves, plan() warm median over the {len(moves)}: {statistics.median(per['default']):.1f} ms "
                     f"by default (minimum-time NLP), {statistics.median(per['sections']):.1f} ms with "
                     "PlanOptions(minimum_time=False).")
        options = npl.PlanOptions(minimum_time=True)
        f = figures["minimum_time_option"] = {
            "seed_move": bench_plan.seed_move(robot, k["plan_repeats"], options, cold=False),
            "vs_topp": bench_plan.ratio_summary(bench_plan.retimed(robot, plans, plan_refs, minimum_time=True),
                                                "duration_s", "topp_s")}
        # the option's reference move runs in the robot's own mode: compared with the same
        default = figures.get("seed_move_fixed_mode", {}).get("warm_plan_ms_median")
        return option_rows(f, default)

    def ins() -> list[Row]:
        return insertion_rows(figures.setdefault("insertion", bench_insertion.measure(k["ins_repeats"])))

    def motion() -> list[Row]:
        return motion_rows(figures.setdefault("motion", bench_motion.measure(k["motion_repeats"])))

    def timing() -> list[Row]:
        mono = bench_timing.monotonicity(k["monotonicity"])
        jerk = bench_timing.jerk_to_infinity(plans, bench_plan.topp_duration)
        cases = bench_timing.branch_cases(plans + short_plans(), k["branch_limit_sets"])
        br = bench_timing.branches(cases)
        figures["time_law"] = {"monotonicity": mono, "jerk_to_infinity": jerk, "branches": br}
        return time_law_rows(mono, jerk, br)

    def anim() -> list[Row]:
        return animation_rows(figures.setdefault("animation", bench_animation.measure(k["anim_repeats"])))

    def batch() -> list[Row]:
        return batch_rows(figures.setdefault("batch", bench_batch.measure(k["batch_requests"], _CALLER_ENV)))

    def objective() -> list[Row]:
        return objective_rows(figures.setdefault("objective", bench_objective.measure(*k["objective"])))

    def tail_section() -> list[Row]:
        names = ("coursework", "zero margins") if quick else None
        return tail_rows(figures.setdefault("tail", tail.run(k["tail_requests"], seed=0, names=names)))

    def peers() -> list[Row]:
        if not with_peers:
            return peers_rows(None, "skipped (--no-peers)")
        reference = not quick            # its problem takes seconds to build and each solve seconds
        f = figures["peers"] = bench_peers.measure(k["peer_pairs"], k["peer_short"], reference, log=_log)
        notes.append(bench_peers.note(f))
        return peers_rows(f, "" if reference else "skipped with --quick (its solves take seconds each)")

    def labels(*starts: str) -> tuple[str, ...]:
        return tuple(label(x) for x in starts)

    section("IK", labels("IK throughput, kinematics.ik", "IK throughput, kinematics.leg_ik"), ik)
    section("workspace", labels("Workspace, coursework grid, 37 orientations",
                                "Workspace, coursework grid, 37 orientations, mode +++"), ws)
    # first plan() in the process: the cold figure
    section("plan, reference move", labels("Plan cold, reference move", "NLP per solve, reference move, warm median",
                                           "NLP per plan, reference move, warm median",
                                           "Whole plan(), reference move, warm median",
                                           "Whole plan(), reference move in its mode, warm median"), seed)
    section("CLI (subprocesses)", labels("CLI wall time", "Peak memory, CLI plan process"), cli)
    section("connected-but-not-straight pairs", labels("Connected-but-not-straight pairs, success",
                                                       "Connected-but-not-straight pairs, median time"), pairs)
    section("TOPP-RA ratio", labels("Duration / TOPP-RA optimum, median", "Duration / TOPP-RA optimum, max"), topp)
    section("minimum-time option", labels("Option minimum_time=True"), option)
    section("insertion", labels("Insertion plan, single entry, warm median", "Insertion plan, entry segment, warm median",
                                "Insertion plan, body + two keep-outs, warm median",
                                "Session of 6 targets, order fastest, warm median"), ins)
    section("stop, retime, joint start", labels("Stop from a loaded plan, warm median",
                                                "Retime, pure time scaling, warm median",
                                                "Plan from the joint encoders, added time"), motion)
    section("animation", labels("Animation, reference move, 20 frames/s GIF"), anim)
    # after every timing of plan(): its many plans would disturb them
    section("time law", labels("Time law, one limit raised", "Time law, jerk limit 100 times", "Time law branch"),
            timing)
    section("jerk-limited optimum", labels("Duration / TOPP-RA optimum, short moves",
                                           "Duration / TOPP-RA optimum, short moves the jerk limits allow under 1.3",
                                           "Duration / jerk-limited optimum"), references)
    section("time objective", labels("Objective time, reference move", "Objective time over",
                                     "Objective time, warm plan()"), objective)
    section("planning-time tail", labels("Planning-time tail, p99 / reference move",
                                         "Planning-time tail, max / reference move",
                                         "Planning-time tail, feasible moves refused"), tail_section)
    # after every timing of needleplan's own: IPOPT runs for minutes
    section("peers", tuple(PEER_LABELS.values()), peers)
    # subprocesses on both cores: last, so that they disturb no in-process timing
    section("batch (subprocesses)", labels("Batch, 2 workers / 1 worker throughput"), batch)
    rss_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    figures["self_maxrss_kib"] = rss_kib
    figures["self_maxrss_mib_after"] = rss
    peak_in = next((name for name, mib in rss.items() if mib >= rss_kib / 1024), "?")
    notes.append("Peak RSS of the benchmark process after each section: "
                 + ", ".join(f"{name} {mib:.0f} MiB" for name, mib in rss.items()) + ".")
    rows.append(Row(f"{label('Peak memory, benchmark process')} (ru_maxrss of this process after all in-process benchmarks)",
                    f"{rss_kib / 1024:.0f} MiB", "none set",
                    f"peak first reached in the {peak_in} section", "info"))
    rows.sort(key=lambda r: ROWS.index(label_of(r)))
    figures["failed"] = failed
    return rows, figures, notes


def table(rows: list[Row]) -> str:
    lines = ["| what | figure | goal | baseline / ratio | status |", "|---|---|---|---|---|"]
    lines += [f"| {r.what} | {r.figure} | {r.goal} | {r.baseline} | {r.status} |" for r in rows]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small counts, for a smoke test")
    ap.add_argument("--out", default=os.path.join("benchmarks", "RESULTS.md"), help="Markdown file to write")
    ap.add_argument("--no-peers", action="store_true",
                    help="skip the peers section (OMPL + TOPP-RA and the optimal-control reference: minutes)")
    ap.add_argument("--json", help="also write the raw figures to this JSON file")
    ap.add_argument("--readme", action="append", default=[],
                    help="replace the bench-table block of this Markdown file with the table (repeatable)")
    args = ap.parse_args()

    command = shlex.join(["python", os.path.relpath(sys.argv[0], REPO), *sys.argv[1:]])
    load0 = os.getloadavg()
    started = datetime.datetime.now(datetime.UTC)
    busy0, own0, t0 = _busy_cpu_s(), _own_cpu_s(), time.perf_counter()
    rows, figures, notes = run(args.quick, not args.no_peers)
    wall = time.perf_counter() - t0
    others = (_busy_cpu_s() - busy0) - (_own_cpu_s() - own0)   # CPU s other processes used meanwhile
    load1 = os.getloadavg()

    threads = ", ".join(f"{v}={os.environ[v]}" for v in THREAD_VARS)
    cores = os.cpu_count() or 1
    share = others / wall                                       # cores' worth of other jobs
    load_note = ""
    if load0[0] > 0.5 * cores or share > 0.25:
        why = "load average high at the start" if load0[0] > 0.5 * cores else "other jobs ran"
        effect = ("may have slowed these figures" if share > 0.1 else
                  "took little CPU during the run, so they can hardly have slowed these figures")
        load_note = f" - **note: {why} ({cores} cores); other jobs {effect}**"
    header = [
        f"Benchmarks run {started:%Y-%m-%d %H:%M} UTC{' (--quick: small counts, noisy figures)' if args.quick else ''}",
        "",
        f"- machine: {machine_line()}",
        f"- command: `{command}` (from the repository root), wall time {wall:.0f} s",
        f"- threads: {threads} in the benchmark process (numpy and IPOPT on one core); the CLI children "
        "run with the caller's environment",
        f"- load average (1, 5, 15 min) at start {load0[0]:.2f}, {load0[1]:.2f}, {load0[2]:.2f}; at end "
        f"{load1[0]:.2f}, {load1[1]:.2f}, {load1[2]:.2f}"
        + f"; other processes used {others:.0f} CPU s during the run ({100 * share:.0f} % of one core)"
        + load_note,
        "- memory: ru_maxrss, which Linux reports in KiB; shown in MiB (1024 KiB)",
    ]
    md = "\n".join(header) + "\n\n" + table(rows) + "\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    print(md)
    out_dir = os.path.dirname(args.out)
    if out_dir:
        os.makedirs(out_dir, exist_ok=True)
    with open(args.out, "w") as fh:
        fh.write(md)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"command": command, "started_utc": started.isoformat(), "wall_s": wall,
                       "machine": machine_line(), "load_start": load0, "load_end": load1, **figures},
                      fh, indent=2, default=str)
    block = f"<!-- bench-table:begin -->\n{md}<!-- bench-table:end -->"
    for readme in args.readme:
        with open(readme) as fh:
            text = fh.read()
        new, n = re.subn(r"^<!-- bench-table:begin -->$.*?^<!-- bench-table:end -->$", lambda _: block, text,
                         flags=re.S | re.M)
        if n != 1:
            sys.exit(f"{readme}: expected one <!-- bench-table:begin --> ... <!-- bench-table:end --> block")
        with open(readme, "w") as fh:
            fh.write(new)
    _log(f"[run_all] wrote {args.out}; wall time {wall:.1f} s")
    sys.exit(1 if figures["failed"] else 0)


if __name__ == "__main__":
    main()
