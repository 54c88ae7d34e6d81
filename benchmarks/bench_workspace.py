"""Benchmark: the vectorised workspace against a faithful port of the coursework report's per-point loop.

Run (single process; numpy's element-wise kernels use one thread):

    python benchmarks/bench_workspace.py [--repeat 20] [--port-step 6] [--port-repeat 3]

It times ``needleplan.workspace_analysis.orientation_workspace`` on the coursework grid (x and y from -180
to 180 mm in 1 mm steps, 361 x 361 cells) at the 37 orientations of the coursework report's figure 3.11
(-90 to 90 deg in 5 deg steps), the same with a working mode (type-2 fields), and the
coursework report's Matlab loop ported line by line to pure Python (its main program's workspace section
and IK.m) on a coarser grid; the speed-up is the ratio of the times per (cell, orientation).
Both run in this process, and their cell counts are compared.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _machine import cpu_model  # noqa: E402 - a sibling script module

import needleplan as npl  # noqa: E402
from needleplan.workspace_analysis import orientation_workspace, workspace  # noqa: E402

#: Issue 16 raised the budget from 150 ms.
BUDGET_S = 0.05


# ---------------------------------------------------------------------------------------
# The coursework report's Matlab code, ported line by line (degrees, globals l1 and l2, no early exits)
# ---------------------------------------------------------------------------------------
def sind(a: float) -> float:
    return math.sin(math.radians(a))


def cosd(a: float) -> float:
    return math.cos(math.radians(a))


def atan2d(y: float, x: float) -> float:
    return math.degrees(math.atan2(y, x))


l1 = 170.0   # link 1 length (base to first joint)
l2 = 130.0   # link 2 length (first joint to platform)
solutions = [[0.0, 0.0], [0.0, 0.0]]


def IK(target: list[float]) -> int:  # noqa: N802 - the coursework report's name
    """IK.m: 2R inverse kinematics of one leg; returns the success flag ``state``."""
    global solutions
    x = target[2] - target[0]          # set targets
    y = target[3] - target[1]
    cosT2 = ((x ** 2) + (y ** 2) - (l1 ** 2) - (l2 ** 2)) / (2 * l1 * l2)  # noqa: N806
    if x ** 2 + y ** 2 >= (l1 + l2) ** 2:          # check if valid solution exists
        solutions = [[0.0, 0.0], [0.0, 0.0]]
        return 0
    elif cosT2 < -1:                                # check if out of bounds
        solutions = [[0.0, 0.0], [0.0, 0.0]]
        return 0
    s2a = +math.sqrt(1 - (cosT2 ** 2))
    s2b = -math.sqrt(1 - (cosT2 ** 2))
    t2a = atan2d(s2a, cosT2)                        # theta 2
    t2b = atan2d(s2b, cosT2)
    # (the extracted report text lost the minus signs; kinematics.leg_ik has them too)
    t1a = atan2d(-l2 * s2a * x + (l1 + l2 * cosT2) * y, (l1 + l2 * cosT2) * x + l2 * s2a * y)
    t1b = atan2d(-l2 * s2b * x + (l1 + l2 * cosT2) * y, (l1 + l2 * cosT2) * x + l2 * s2b * y)
    solutions = [[t1a, t1b], [t2a, t2b]]
    return 1


def seed_workspace(grid_mm: range, z_deg: list[float], baseRadius: float = 290.0,  # noqa: N803
                   platformRadius: float = 130.0) -> tuple[list[float], list[float], list[int]]:  # noqa: N803
    """The workspace section of the coursework report's main program: per point, count the rotations z
    with a valid IK on every leg; keep the point when the count is >= 1."""
    legX = [0.0] * 3  # noqa: N806
    legY = [0.0] * 3  # noqa: N806
    legTargetX = [0.0] * 3  # noqa: N806
    legTargetY = [0.0] * 3  # noqa: N806
    for i in range(1, 4):                          # for each corner of base triangle
        angle = i * 120
        legX[i - 1] = baseRadius * sind(angle)
        legY[i - 1] = baseRadius * cosd(angle)
    X: list[float] = []  # noqa: N806
    Y: list[float] = []  # noqa: N806
    C: list[int] = []  # noqa: N806
    for x in grid_mm:                              # for each possible x position
        for y in grid_mm:                          # for each possible y position
            platformX = x  # noqa: N806
            platformY = y  # noqa: N806
            zTemp = 0  # noqa: N806
            for z in z_deg:                        # for each possible rotation
                for i in range(1, 4):              # calculate platform edge points
                    angle = (i * 120) + z
                    legTargetX[i - 1] = (platformRadius * sind(angle)) + platformX
                    legTargetY[i - 1] = (platformRadius * cosd(angle)) + platformY
                error = 0
                for i in range(1, 4):              # check if each leg provides valid solution
                    target = [legX[i - 1], legY[i - 1], legTargetX[i - 1], legTargetY[i - 1]]
                    if IK(target) == 0:
                        error = 1
                if error == 0:
                    zTemp = zTemp + 1  # noqa: N806
            if zTemp >= 1:
                X.append(platformX)
                Y.append(platformY)
                C.append(zTemp)
    return X, Y, C


# ---------------------------------------------------------------------------------------
def _time(fn, repeat: int) -> tuple[float, float, float]:  # type: ignore[no-untyped-def]
    """(first call, best, median) in seconds."""
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return first, min(ts), statistics.median(ts)


def measure(repeat: int = 20, port_step: int = 6, port_repeat: int = 3,
            with_mode: bool = True) -> dict[str, object]:
    """Time the vectorised seed-grid workspace (37 orientations) and the coursework report loop port.

    Returns times in s (``first_s``, ``best_s``, ``median_s``; ``port_best_s``), cell counts,
    the per-(cell, orientation) speed-ups and the cells where port and vectorised differ.
    """
    robot = npl.Robot.default()
    z = [float(v) for v in range(-90, 91, 5)]
    nphi = len(z)
    out: dict[str, object] = {"orientations": nphi}

    # vectorised, coursework grid
    n = 361
    first, best, med = _time(lambda: orientation_workspace(robot), repeat)
    res = orientation_workspace(robot)
    cells = nphi * n * n
    out.update(grid=n, repeat=repeat, cells=cells, first_s=first, best_s=best, median_s=med,
               area_phi0_mm2=float(res.area_mm2[nphi // 2]), union_area_mm2=float(res.total_area_mm2))
    if with_mode:
        _, best_m, med_m = _time(lambda: orientation_workspace(robot, mode="+++"), max(3, repeat // 4))
        out.update(mode_best_s=best_m, mode_median_s=med_m)

    # the coursework report's loop, coarse grid
    h = port_step
    grid = range(-180, 181, h)
    m = len(grid)
    port_times = []
    for _ in range(port_repeat):
        t0 = time.perf_counter()
        X, Y, C = seed_workspace(grid, z)  # noqa: N806
        port_times.append(time.perf_counter() - t0)
    t_port = min(port_times)
    pcells = nphi * m * m
    out.update(port_step_mm=h, port_grid=m, port_cells=pcells, port_runs=len(port_times),
               port_best_s=t_port, port_kept=len(X))

    # same grid, vectorised: the coursework report's z is our -phi (its platform points turn clockwise)
    mine = workspace(robot, np.radians([-v for v in z]), grid=(-180, 180, h))
    counts = mine.orientation_count
    ix = np.rint((np.array(X) + 180) / h).astype(int)
    iy = np.rint((np.array(Y) + 180) / h).astype(int)
    seed_counts = np.zeros_like(counts)
    seed_counts[iy, ix] = C
    differs = [(float(mine.x_mm[i]), float(mine.y_mm[j]), int(seed_counts[j, i]), int(counts[j, i]),
                float(np.min(np.abs(mine.margin_mm[:, j, i]))))
               for j, i in zip(*np.nonzero(seed_counts != counts), strict=True)]
    out.update(vec_kept=int(np.count_nonzero(counts)), cells_agree=int(np.count_nonzero(seed_counts == counts)),
               port_cells_2d=m * m, differs=differs,
               speedup_best=(t_port / pcells) / (best / cells),
               speedup_median=(t_port / pcells) / (med / cells))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=20, help="timed repeats of the vectorised run")
    ap.add_argument("--port-step", type=int, default=6, help="grid step (mm) of the coursework report port")
    ap.add_argument("--port-repeat", type=int, default=3, help="runs of the coursework report port (best kept)")
    args = ap.parse_args()
    print(f"machine: {cpu_model()}, {os.cpu_count()} CPUs; Python {platform.python_version()}, "
          f"numpy {np.__version__}; single process")
    f = measure(args.repeat, args.port_step, args.port_repeat)
    n, nphi, cells = f["grid"], f["orientations"], f["cells"]
    first, best, med = f["first_s"], f["best_s"], f["median_s"]
    print(f"\nvectorised reach test, {n} x {n} cells x {nphi} orientations = {cells:,} (phi, y, x):")
    print(f"  first call {first * 1e3:7.1f} ms, best {best * 1e3:7.1f} ms, median {med * 1e3:7.1f} ms"
          f"  (budget {BUDGET_S * 1e3:.0f} ms: {'met' if med <= BUDGET_S else 'MISSED'})")
    print(f"  {med / cells * 1e9:.2f} ns per (cell, orientation); area at phi = 0: "
          f"{f['area_phi0_mm2']:,.0f} mm^2, union: {f['union_area_mm2']:,.0f} mm^2")
    print(f"  with mode '+++' (type-2 index, singularity-free mask): best {f['mode_best_s'] * 1e3:.0f} ms, "
          f"median {f['mode_median_s'] * 1e3:.0f} ms")
    m, pcells, t_port = f["port_grid"], f["port_cells"], f["port_best_s"]
    print(f"\nseed per-point loop (pure Python port of main.m + IK.m), {m} x {m} cells x {nphi} "
          f"orientations = {pcells:,}:")
    print(f"  best of {f['port_runs']}: {t_port:.2f} s, {t_port / pcells * 1e9:,.0f} ns per (cell, orientation)")
    print(f"  cells with >= 1 orientation: port {f['port_kept']}, vectorised {f['vec_kept']}; "
          f"per-cell orientation counts agree on {f['cells_agree']} of {f['port_cells_2d']} cells")
    for x, y, c_port, c_vec, edge in f["differs"]:
        print(f"    differs at ({x:g}, {y:g}) mm: port {c_port}, "
              f"vectorised {c_vec}; smallest |margin| there {edge:.2g} mm (the coursework report's IK.m "
              "accepts d = |l1 - l2|, i.e. cosT2 = -1; CONVENTIONS' reach test is strict)")
    print(f"\nspeed-up per (cell, orientation), best vs best: {f['speedup_best']:,.0f}x "
          f"(vectorised median: {f['speedup_median']:,.0f}x)")


if __name__ == "__main__":
    main()
