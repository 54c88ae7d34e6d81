"""The jerk-limited time-optimal duration along a fixed path: a benchmark reference.

TOPP-RA (the issue's reference) times a path under the velocity and acceleration limits
alone. A trajectory that also respects the jerk limits cannot reach that optimum on short
moves, whose duration the jerk limit dominates. This module estimates the optimum with all
three limits, so that the benchmark can separate what the jerk limit costs from what the
time law loses:

    minimise T  over the path parameter u(t) as N constant-jerk pieces of duration T / N,
    with u, u_dot, u_ddot continuous, u from 0 to its end, at rest at both ends,
    u_dot >= 0, and every joint's |theta_dot|, |theta_ddot|, |theta_dddot| within its limit
    at every piece boundary (the chain rule on theta'(u), theta''(u), theta'''(u)).

CasADi's Opti with IPOPT, started from each of the given time laws (the benchmark gives
needleplan's law and, where that came from needleplan's own minimum-time NLP, also the
sectioned ruckig law), the best kept. It is an estimate, not a bound: the equal pieces
restrict the motion (pushing it up), the limits imposed at the piece boundaries only relax
it (pulling it down). ``python benchmarks/jerk_optimum.py`` measures the effect of the piece
count on the benchmark's short moves: 60 pieces differ from 200 by -1.3 to +1.8 %, 120 from
200 by under 0.5 %, and 60 and 200 pieces find the same number of moves over 1.3 times
TOPP-RA. Benchmark-only (about 0.7 s per start at 60 pieces); needleplan never imports it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from needleplan.path import Path
from needleplan.robot import Robot
from needleplan.timing import Trajectory, path_joint_derivatives
from needleplan.timing.derivatives import GRID_PER_SPAN

PIECES = 60


def jerk_limited_optimum(robot: Robot, path: Path, mode: str, *guesses: Trajectory) -> float | None:
    """Estimated time-optimal duration (s) along ``path`` under the velocity, acceleration
    and jerk limits: the shortest found from each of ``guesses`` (timed trajectories on the
    same path). From each, tried with PIECES and then 1.5 times as many pieces; None when
    IPOPT converges from none (see the module docstring for the pieces' effect)."""
    found = [d for g in guesses if (d := _from(robot, path, mode, g)) is not None]
    return min(found) if found else None


def _from(robot: Robot, path: Path, mode: str, guess: Trajectory) -> float | None:
    for pieces in (PIECES, PIECES * 3 // 2):
        found = _solve(robot, path, mode, guess, pieces)
        if found is not None:
            return found
    return None


def _solve(robot: Robot, path: Path, mode: str, guess: Trajectory, pieces: int) -> float | None:
    lim = robot.limits
    vmax, amax, jmax = (np.asarray(x) for x in (lim.max_velocity_rad_s, lim.max_acceleration_rad_s2,
                                                 lim.max_jerk_rad_s3))
    grid = np.linspace(0.0, path.spans, GRID_PER_SPAN * path.spans + 1)
    _, d1, d2, d3 = path_joint_derivatives(robot, path, grid, mode)
    tables = [[ca.interpolant(f"d{k}_{i}", "linear", [grid], d[:, i]) for i in range(d.shape[1])]
              for k, d in enumerate((d1, d2, d3))]
    opti = ca.Opti()
    total = opti.variable()
    x = opti.variable(3, pieces + 1)            # u, u_dot, u_ddot at the piece boundaries
    jerk = opti.variable(pieces)
    h = total / pieces
    u, ud, udd = x[0, :], x[1, :], x[2, :]
    for k in range(pieces):
        j = jerk[k]
        opti.subject_to(u[k + 1] == u[k] + h * (ud[k] + h * (udd[k] / 2 + h * j / 6)))
        opti.subject_to(ud[k + 1] == ud[k] + h * (udd[k] + h * j / 2))
        opti.subject_to(udd[k + 1] == udd[k] + h * j)
    for k in range(pieces + 1):
        for i in range(len(tables[0])):
            e1, e2, e3 = (tables[n][i](u[k]) for n in range(3))
            opti.subject_to(opti.bounded(-vmax[i], e1 * ud[k], vmax[i]))
            opti.subject_to(opti.bounded(-amax[i], e2 * ud[k] ** 2 + e1 * udd[k], amax[i]))
            for j in ([jerk[k - 1]] if k > 0 else []) + ([jerk[k]] if k < pieces else []):
                opti.subject_to(opti.bounded(-jmax[i], e3 * ud[k] ** 3 + 3 * e2 * ud[k] * udd[k] + e1 * j, jmax[i]))
    opti.subject_to(x[:, 0] == 0)
    opti.subject_to(u[pieces] == path.spans)
    opti.subject_to(x[1:, pieces] == 0)
    opti.subject_to(ud >= 0)
    opti.subject_to(opti.bounded(0, u, path.spans))
    opti.subject_to(total >= 1e-3)
    t = np.linspace(0.0, guess.duration_s, pieces + 1)
    gu, gud, gudd, _ = guess.parameter(t)
    opti.set_initial(total, guess.duration_s)
    opti.set_initial(x, np.vstack([gu, gud, gudd]))
    opti.set_initial(jerk, np.diff(gudd) / (t[1] - t[0]))
    opti.minimize(total)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "max_iter": 1000, "tol": 1e-6, "sb": "yes"})
    try:
        return float(opti.solve().value(total))
    except RuntimeError:
        return None


def convergence(counts: tuple[int, ...] = (60, 120, 200), moves: int = 30) -> list[tuple[float | None, ...]]:
    """The estimate at each piece count on the benchmark's short moves (bench_plan.short_moves),
    each started from the plan's own law: per move, TOPP-RA's duration and the estimates (s)."""
    from moves import short_moves, topp_duration  # noqa: E402 - a sibling script module

    import needleplan as npl

    robot = npl.Robot.default()
    return [(topp_duration(robot, r), *(_solve(robot, r.path, r.mode, r.trajectory, n) for n in counts))
            for r in short_moves(robot, moves) if r.duration_s > 0]


if __name__ == "__main__":
    a = np.array([r for r in convergence() if all(x is not None for x in r)], dtype=float)
    for k, n in enumerate((60, 120), start=1):
        q = a[:, k] / a[:, 3]
        print(f"{n} pieces / 200 pieces over {len(a)} short moves: {100 * (q.min() - 1):+.2f} % to "
              f"{100 * (q.max() - 1):+.2f} %")
    for k, n in ((1, 60), (3, 200)):
        print(f"{n} pieces: {int(np.sum(a[:, k] > 1.3 * a[:, 0]))} of {len(a)} over 1.3 x TOPP-RA")
