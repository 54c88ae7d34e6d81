"""Generator: ruckig's time-optimal jerk-limited motion through sections of the path.

ruckig (its offline state-to-state calculation only, never the cloud-backed intermediate
waypoints) times a one-dimensional motion under constant bounds. Along a path the bounds
on the parameter's speed, acceleration and jerk that keep every coordinate within its
limits vary, so:

1. The path parameter is mapped to a timing parameter w(u) in which the bound on the
   speed is nearly uniform (:func:`~needleplan.timing.reparam.fit_reparam` to
   ``dw/du ~ 1 / V(u)``). Two maps are tried: ``"curvature"`` lowers V where the path
   bends (what long moves need); ``"velocity"`` follows the velocity limits alone, so a
   constant jerk in w is a constant jerk of the joint that moves fastest (what short moves,
   which never cruise, need).
2. The grid in w is cut into sections, each with the worst-case bounds of its points.
   Boundaries are crossed at a constant speed (zero acceleration in w); a backward and a
   forward pass choose the largest boundary speeds the neighbouring sections can still
   reach, and sections whose boundary is not at cruise speed are merged so that no speed
   change is cut in two (or, the ``merge`` choice, not merged).
3. ruckig times each section; then a few rounds estimate each section's peak use of the
   limits from the grid derivatives and rescale its bounds towards ``GROW_TARGET`` of them
   (a section's worst-case bounds leave most of them unused); the fastest law estimated
   below ``GROW_ACCEPT`` is proposed.

The certify step checks the proposal exactly; this generator never repairs its own law.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..arrays import sorted_unique
from ..samples import sample_times
from .derivatives import Limits
from .generator import Generator, NoProposal, Proposal
from .law import TimeLaw
from .pieces import chain3
from .reparam import Reparam, acceleration_feasible, fit_reparam

if TYPE_CHECKING:
    from .certification import Certified
    from .derivatives import TimingProblem

SAFETY = 0.97           # fraction of each limit the section bounds plan for
SMOOTH_MIN_P = 6.0      # exponent of the smooth minimum of the speed caps
CRUISE_FLATTEN = 0.01   # boundary speeds within this (relative) of each other are a cruise
SPEED_FRACTIONS = (1.0, 0.8, 0.6, 0.45, 0.3)  # speed bounds tried per section (of the largest)
SECTIONS_PER_SPAN = 0.5  # timing sections per knot span of the path
MIN_SECTIONS = 2        # a start and a stop section at least
REPARAM_ACCEL_SHARE = 0.4  # share of the acceleration budget the map w(u) may use
CRUISE_SHARE = 0.5      # share of the acceleration and jerk budgets the cruise speed may use
GROW_ROUNDS = 5         # rounds of rescaling sections to the limit share they use
GROW_TARGET = 0.98      # peak limit ratio a rescaled section aims for
GROW_ACCEPT = 0.995     # largest estimated peak ratio of a law proposed
GROW_GAIN = 0.5         # damping of upward rescaling (usage grows faster than the scale)
GROW_MAX = 2.0          # largest scale of a section's worst-case limits
GROW_SETTLED = 0.01     # rescaling stops when no factor differs from 1 by more than this
GROW_RATE_HZ = 250.0    # sampling rate of the usage estimate
SLACKS = (1e-4, 1e-3, 1e-2, 5e-2)  # relative slack in the speed passes, tried in turn

#: The maps w(u) this generator can time in (see the module docstring).
MAPS = ("curvature", "velocity")


def parameter_limits(limits: Limits, d1: np.ndarray, d2: np.ndarray, d3: np.ndarray,
                     scale: float = 1.0, velocity_only: bool = False, smooth: bool = True) -> np.ndarray:
    """Bound on |u_dot| per grid point, shape (G,), from coordinate derivatives (G, m).

    The cruise speed may use ``CRUISE_SHARE`` of each acceleration and jerk budget for the
    path-curvature terms; the rest is left for speeding up and slowing down.
    """
    v = SAFETY * scale * limits.velocity
    acc = SAFETY * scale * limits.acceleration
    jerk = SAFETY * scale * limits.jerk
    tiny = 1e-12
    a = np.maximum(np.abs(d1), tiny)
    b = np.maximum(np.abs(d2), tiny)
    c = np.maximum(np.abs(d3), tiny)
    caps = v / a if velocity_only else \
        np.concatenate([v / a, np.sqrt(CRUISE_SHARE * acc / b), np.cbrt(CRUISE_SHARE * jerk / c)], axis=1)
    # A smooth minimum (p-norm; below the true minimum): where the binding cap switches,
    # a kink in the bound would become a jerk spike after reparameterisation.
    m = np.min(caps, axis=1, keepdims=True)
    if not smooth:
        return m[:, 0]
    return m[:, 0] * np.sum((m / caps) ** SMOOTH_MIN_P, axis=1) ** (-1.0 / SMOOTH_MIN_P)


def section_limits(limits: Limits, vel: float, a: np.ndarray, b: np.ndarray, c: np.ndarray,
                   scale: float) -> tuple[float, float]:
    """Largest (A, J) for a section whose speed is at most ``vel`` (a, b, c: (P, m))."""
    acc = SAFETY * scale * limits.acceleration
    jerk = SAFETY * scale * limits.jerk
    spare_jerk = jerk - c * vel ** 3
    amax = np.min(np.minimum((acc - b * vel ** 2) / a, 0.5 * spare_jerk / (3.0 * b * vel)))
    jmax = np.min((spare_jerk - 3.0 * b * vel * amax) / a)
    return float(amax), float(jmax)


# ---------------------------------------------------------------------------------------
# Boundary speeds
# ---------------------------------------------------------------------------------------
SectionBounds = tuple[float, float, float, float]     # vmax, amax, jmax, length in w


def ramp_distance(v0: float, v1: float, amax: float, jmax: float) -> float:
    """Distance to change speed from v0 to v1 with zero start/end acceleration (S-curve)."""
    dv = abs(v1 - v0)
    t = dv / amax + amax / jmax if dv >= amax * amax / jmax else 2.0 * np.sqrt(dv / jmax)
    return 0.5 * (v0 + v1) * t


def reachable_speed(v0: float, length: float, vcap: float, amax: float, jmax: float) -> float:
    """Largest v1 <= vcap reachable from v0 within ``length`` (closed form of the ramp).

    Short ramps (dv < A**2 / J) never reach full acceleration: with x = sqrt(dv / J) the
    distance is (2 v0 + J x**2) x, a cubic with one real root. Longer ramps add a phase at
    full acceleration: the distance is quadratic in dv.
    """
    if ramp_distance(v0, vcap, amax, jmax) <= length:
        return vcap
    knee = amax * amax / jmax
    if length <= ramp_distance(v0, v0 + knee, amax, jmax):
        p, q = 2.0 * v0 / jmax, -length / jmax
        r = np.sqrt(q * q / 4.0 + p ** 3 / 27.0)
        x = float(np.cbrt(-q / 2.0 + r) + np.cbrt(-q / 2.0 - r))
        dv = jmax * x * x
    else:
        b = 2.0 * v0 + knee
        c = 2.0 * v0 * knee - 2.0 * amax * length
        dv = 0.5 * (-b + np.sqrt(b * b - 4.0 * c))
    return float(min(v0 + max(dv, 0.0), vcap))


def speed_passes(caps: list[float], lims: list[SectionBounds], slack: float) -> list[float]:
    """The largest boundary speeds under ``caps`` that every section can connect.

    Backward first (what can still slow down in time), then forward (what can be reached):
    the ramp distance is symmetric in its two speeds, so after this order every section can
    go from its start speed to its end speed. ``slack`` plans for sections that much
    (relative) shorter than they are, room for rounding in ruckig.
    """
    v = list(caps)
    n = len(lims)
    for k in range(n - 1, -1, -1):
        vm, am, jm, length = lims[k]
        v[k] = min(v[k], reachable_speed(v[k + 1], length * (1.0 - slack), vm, am, jm))
    for k in range(n):
        vm, am, jm, length = lims[k]
        v[k + 1] = min(v[k + 1], reachable_speed(v[k], length * (1.0 - slack), vm, am, jm))
    return v


def flatten_cruise(v: list[float], lims: list[SectionBounds], slack: float) -> list[float]:
    """Boundary speeds that differ by less than CRUISE_FLATTEN (relative) become equal.

    Crossing a boundary at a hair's different speed makes ruckig run a tiny jerk pulse at
    full jerk; on a cruise those pulses are chatter for the hardware and gain nothing. The
    lowered speeds stay reachable: the speed passes run again with them as caps.
    """
    n = len(lims)
    w = list(v)
    for order in (range(1, n - 1), range(n - 2, 0, -1)):
        for k in order:
            if abs(w[k + 1] - w[k]) <= CRUISE_FLATTEN * max(w[k], w[k + 1]):
                w[k] = w[k + 1] = min(w[k], w[k + 1])
    return speed_passes(w, lims, slack)


# ---------------------------------------------------------------------------------------
# ruckig per section
# ---------------------------------------------------------------------------------------
class _Overshoot(Exception):
    """A section's boundary speeds cannot be met without moving backwards."""


Piece = tuple[float, float, float, float, float]      # duration, w0, v0, a0, jerk


def ruckig_section(w_a: float, w_b: float, v_a: float, v_b: float, vmax: float, amax: float,
                   jmax: float) -> tuple[list[Piece], float]:
    """Time-optimal jerk-limited motion of w from (w_a, v_a, 0) to (w_b, v_b, 0) with
    ruckig's offline calculation: its constant-jerk pieces and its duration."""
    from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

    otg = Ruckig(1)
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [w_a], [v_a], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [w_b], [v_b], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [vmax], [amax], [jmax]
    traj = Trajectory(1)
    try:
        res = otg.calculate(inp, traj)
    except RuckigError:          # extreme ratios of the bounds (e.g. jerk / acceleration)
        raise NoProposal(f"ruckig failed on the path section [{w_a:.4g}, {w_b:.4g}]") from None
    if res not in (Result.Working, Result.Finished):
        raise NoProposal(f"ruckig could not time the path section [{w_a:.4g}, {w_b:.4g}]: {res}")
    prof = traj.profiles[0][0]
    if prof.brake.duration > 0.0:
        raise NoProposal("ruckig needed a brake pre-trajectory: a section's start state exceeds its bounds")
    ext = traj.position_extrema[0]
    span = max(w_b - w_a, 1e-12)
    if ext.min < w_a - 1e-9 * span or ext.max > w_b + 1e-9 * span:
        raise _Overshoot()
    pieces = [(prof.t[k], prof.p[k], prof.v[k], prof.a[k], prof.j[k]) for k in range(7) if prof.t[k] > 0.0]
    return pieces, float(traj.duration)


@dataclass
class Section:
    """Grid indices [i0, i1] of a section and the scales of its worst-case bounds."""

    i0: int
    i1: int
    scale: float = 1.0    # of every limit
    vscale: float = 1.0   # of the velocity limit, on top of ``scale``


@dataclass
class WGrid:
    """Coordinate derivatives in the timing parameter on a grid, with per-section peaks.

    Attributes
    ----------
    w : ndarray, shape (G,)
    e1, e2, e3 : ndarray, shape (G, m)
        First three derivatives of every coordinate in w.
    """

    w: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    e3: np.ndarray
    _peaks: dict[tuple[int, int], tuple[np.ndarray, ...]] = field(default_factory=dict)

    def peaks(self, s: Section) -> tuple[np.ndarray, ...]:
        """Largest |first, second, third derivative| per coordinate over the section and
        its neighbouring grid points (2 % added), each shape (1, m)."""
        key = (s.i0, s.i1)
        if key not in self._peaks:
            sl = slice(max(s.i0 - 1, 0), min(s.i1 + 2, self.w.size))
            self._peaks[key] = tuple(np.max(np.abs(d[sl]), axis=0, keepdims=True) * 1.02 + 1e-12
                                     for d in (self.e1, self.e2, self.e3))
        return self._peaks[key]

    def ratios(self, law: TimeLaw, bound: np.ndarray,
               rate_hz: float = GROW_RATE_HZ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Estimated limit ratios of ``law`` at ``rate_hz`` from the grid derivatives
        (interpolated linearly): w at the samples, the velocity ratio and the
        acceleration-or-jerk ratio, each (K,)."""
        w_t, wd, wdd, wddd = law.evaluate(sample_times(law.duration_s, rate_hz))
        w = self.w
        k = np.clip(np.searchsorted(w, w_t), 1, w.size - 1)
        f = ((w_t - w[k - 1]) / (w[k] - w[k - 1]))[:, None]
        d = [(1.0 - f) * e[k - 1] + f * e[k] for e in (self.e1, self.e2, self.e3)]
        vel, acc, jerk = chain3(d[0], d[1], d[2], wd, wdd, wddd)
        r = [np.max(np.abs(x) / b, axis=1) for x, b in zip((vel, acc, jerk), bound, strict=True)]
        return w_t, r[0], np.maximum(r[1], r[2])


def plan_sections(limits: Limits, grid: WGrid, sections: list[Section], merge_ends: bool,
                  slack: float) -> TimeLaw:
    """Bounds per section, boundary speeds, merging (modifies ``sections``), then ruckig
    per section."""
    cache: dict[tuple[int, int, float, float], SectionBounds] = {}
    w = grid.w

    def bounds_of(s: Section) -> SectionBounds:
        key = (s.i0, s.i1, s.scale, s.vscale)
        if key not in cache:
            a, b, c = grid.peaks(s)
            lim = Limits(limits.velocity * s.vscale, limits.acceleration, limits.jerk)
            vmax = float(parameter_limits(lim, a, b, c, s.scale, smooth=False)[0])
            amax, jmax = section_limits(limits, vmax, a, b, c, s.scale)
            cache[key] = (vmax, amax, jmax, float(w[s.i1] - w[s.i0]))
        return cache[key]

    while True:
        lims = [bounds_of(s) for s in sections]
        n = len(sections)
        cap = [0.0] + [min(lims[k - 1][0], lims[k][0]) for k in range(1, n)] + [0.0]
        v = speed_passes(cap, lims, slack)
        # The start and stop phases accelerate hard: a section boundary inside them (where
        # the boundary speed is below its cap) would force the acceleration back to zero
        # mid-ramp, so merge those sections. Between them, boundaries below the cap cost
        # little (the speed cap changes slowly) and are kept.
        if merge_ends and n > 1 and v[1] < 0.999 * cap[1]:
            k = 1
        elif merge_ends and n > 1 and v[n - 1] < 0.999 * cap[n - 1]:
            k = n - 1
        else:
            break
        a_, b_ = sections[k - 1], sections[k]
        sections[k - 1:k + 1] = [Section(a_.i0, b_.i1, min(a_.scale, b_.scale), min(a_.vscale, b_.vscale))]
    v = flatten_cruise(v, lims, slack)
    pieces: list[Piece] = []
    v_start = 0.0
    for k, s in enumerate(sections):
        vm, am, jm, _ = lims[k]
        v0, target = min(v_start, vm), min(v[k + 1], vm)
        a, b, c = grid.peaks(s)
        # A section that never reaches its speed bound (a short move, a start or a stop)
        # wastes the acceleration and jerk budget reserved for cruising at that speed: a
        # lower bound leaves more of both. Take the fastest of a few.
        best: tuple[list[Piece], float, float] | None = None
        for frac in SPEED_FRACTIONS:
            vc = vm * frac
            if frac < 1.0 and vc < max(v0, target) * (1.0 + 1e-9):
                break
            if frac == 1.0 and vm < (1.0 + CRUISE_FLATTEN) * max(v0, target):
                # A bound a hair above the boundary speeds would have ruckig speed up and
                # slow down again in full-jerk pulses for nothing: cruise instead.
                vc = max(v0, target)
            ac, jc = (am, jm) if frac == 1.0 else section_limits(limits, vc, a, b, c, s.scale)
            if ac <= 0.0 or jc <= 0.0:
                continue
            try:
                ps, d = ruckig_section(float(w[s.i0]), float(w[s.i1]), v0, target, vc, ac, jc)
            except _Overshoot:
                continue
            if best is None or d < best[1]:
                best = (ps, d, target)
        if best is None:
            raise _Overshoot()     # too little slack for ruckig's rounding: more slack
        v_start = best[2]
        pieces.extend(best[0])
    arr = np.array(pieces)
    return TimeLaw.from_pieces(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], float(w[-1]))


def plan_with_slack(limits: Limits, grid: WGrid, sections: list[Section],
                    merge_ends: bool) -> tuple[TimeLaw, list[Section]]:
    """:func:`plan_sections` with growing slack in the speed passes until ruckig meets
    every section's target; the law and the sections it was timed in (after merging)."""
    for slack in SLACKS:
        timed = [Section(s.i0, s.i1, s.scale, s.vscale) for s in sections]
        try:
            law = plan_sections(limits, grid, timed, merge_ends, slack)
        except _Overshoot:
            continue
        if not law.joins_up():
            raise NoProposal("ruckig sections: the pieces do not join up")
        return law, timed
    raise NoProposal("ruckig sections: no monotone motion through a path section")


def _growth(usage: float) -> float:
    """Scale factor for a section whose peak limit ratio is ``usage``: damped upwards (a
    section's usage grows faster than its scale), undamped downwards."""
    g = GROW_TARGET / max(usage, 1e-6)
    return float(g ** GROW_GAIN if g > 1.0 else g)


def grow_sections(limits: Limits, grid: WGrid, sections: list[Section], merge: bool, bound: np.ndarray,
                  law: TimeLaw, timed: list[Section]) -> TimeLaw:
    """Rescale each section's bounds towards the share of the limits it really uses.

    Each round estimates each timed (merged) section's peak velocity and
    acceleration-or-jerk ratios from the grid derivatives, scales its members' bounds
    towards ``GROW_TARGET`` and times the path again. Returns the fastest law whose estimate
    stays below ``GROW_ACCEPT`` (the first law when none does).
    """
    w = grid.w
    initial = law
    best: TimeLaw | None = None
    for round_ in range(GROW_ROUNDS + 1):
        if round_ > 0:
            law, timed = plan_with_slack(limits, grid, sections, merge)
        w_t, r_v, r_aj = grid.ratios(law, bound)
        peak = max(float(np.max(r_v)), float(np.max(r_aj)))
        if peak <= GROW_ACCEPT and (best is None or law.duration_s < best.duration_s):
            best = law
        if round_ == GROW_ROUNDS:
            break
        settled = True
        for m in timed:
            inside = (w_t >= w[m.i0]) & (w_t <= w[m.i1])
            if not np.any(inside):
                continue
            g_v, g_aj = (_growth(float(np.max(r[inside]))) for r in (r_v, r_aj))
            settled &= max(abs(g_v - 1.0), abs(g_aj - 1.0)) < GROW_SETTLED
            for s in sections:
                if m.i0 <= s.i0 and s.i1 <= m.i1:
                    # absolute caps: a cruise uses little of its acceleration budget, and an
                    # unbounded scale would let a later speed change use all of it at once
                    v_total = min(s.scale * s.vscale * g_v, GROW_MAX)
                    s.scale = min(s.scale * g_aj, GROW_MAX)
                    s.vscale = v_total / s.scale
        if settled:
            break
    return best if best is not None else initial


class RuckigSections(Generator):
    """ruckig per section of the path, in a timing parameter of nearly uniform bounds.

    Parameters
    ----------
    maps : sequence of str
        Which maps w(u) to time in (``MAPS``); the faster first law is refined.
    merge : sequence of bool
        Merge the start and stop sections (True), not (False), or time both and keep the
        faster.
    """

    name = "ruckig sections"

    def __init__(self, maps: tuple[str, ...] = MAPS, merge: tuple[bool, ...] = (True, False)) -> None:
        if not maps or any(m not in MAPS for m in maps) or not merge:
            raise ValueError(f"maps must be a non-empty subset of {MAPS} and merge a non-empty choice")
        self.maps, self.merge = tuple(maps), tuple(merge)

    def propose(self, problem: TimingProblem, incumbent: Certified | None) -> Proposal:
        g = problem.grid
        limits = problem.limits
        best: tuple[Reparam, WGrid, list[Section], bool, TimeLaw, list[Section]] | None = None
        for kind in self.maps:
            cand = self._candidate(limits, g.u, g.d1, g.d2, g.d3, problem.path.spans, kind == "velocity")
            if best is None or cand[4].duration_s < best[4].duration_s:
                best = cand
        assert best is not None
        reparam, wgrid, sections, merge, law, timed = best
        return Proposal(self.name, reparam, grow_sections(limits, wgrid, sections, merge, problem.bound, law, timed))

    def _candidate(self, limits: Limits, u: np.ndarray, d1: np.ndarray, d2: np.ndarray, d3: np.ndarray,
                   spans: int, velocity_only: bool) -> tuple[Reparam, WGrid, list[Section], bool, TimeLaw,
                                                             list[Section]]:
        """A timing parameter, its grid, its sections, the merge choice and the first law
        timed in it with the sections it was timed in."""
        acc_u = REPARAM_ACCEL_SHARE * SAFETY * np.min(limits.acceleration / np.maximum(np.abs(d1), 1e-12), axis=1)
        cap = parameter_limits(limits, d1, d2, d3, velocity_only=velocity_only)
        reparam = fit_reparam(u, acceleration_feasible(u, cap, acc_u), spans)
        w = reparam.w(u)
        grid = WGrid(w, *chain3(d1, d2, d3, *reparam.inverse_derivatives(u)))
        g = u.size - 1
        n_sec = max(int(SECTIONS_PER_SPAN * spans), MIN_SECTIONS)
        edges = np.searchsorted(w, np.linspace(0.0, w[-1], n_sec + 1)).clip(0, g)
        edges[0], edges[-1] = 0, g
        edges = sorted_unique(edges)
        sections = [Section(int(edges[k]), int(edges[k + 1])) for k in range(edges.size - 1)]
        best: tuple[bool, TimeLaw, list[Section]] | None = None
        for merge in self.merge:
            law, timed = plan_with_slack(limits, grid, sections, merge)
            if best is None or law.duration_s < best[1].duration_s:
                best = (merge, law, timed)
            if merge and len(timed) == len(sections):
                break                      # nothing was merged: the same law either way
        assert best is not None
        return reparam, grid, sections, best[0], best[1], best[2]


class SingleSection(Generator):
    """The fallback: one ruckig motion over the whole path (w = u) under the worst-case
    bounds of the whole path. Always proposes for a path with finite joint rates; slow, so
    used only when no other generator proposes."""

    name = "single section"

    def propose(self, problem: TimingProblem, incumbent: Certified | None) -> Proposal:
        g = problem.grid
        limits = problem.limits
        a, b, c = (np.max(np.abs(d), axis=0, keepdims=True) * 1.02 + 1e-12 for d in (g.d1, g.d2, g.d3))
        vmax = float(parameter_limits(limits, a, b, c, smooth=False)[0])
        amax, jmax = section_limits(limits, vmax, a, b, c, 1.0)
        if not (vmax > 0.0 and amax > 0.0 and jmax > 0.0):
            raise NoProposal("single section: no positive bounds on the path parameter")
        u_end = float(g.u[-1])
        try:
            pieces, _ = ruckig_section(0.0, u_end, 0.0, 0.0, vmax, amax, jmax)
        except _Overshoot:
            raise NoProposal("single section: ruckig overshoots the path's end") from None
        arr = np.array(pieces)
        law = TimeLaw.from_pieces(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], u_end)
        return Proposal(self.name, Reparam.identity(u_end), law)
