"""The one certify step: check a proposed time law exactly, and run it slower where it must.

Every time law a generator proposes passes through :func:`certify` before it can be used.
The check evaluates every coordinate's velocity, acceleration and jerk by the exact chain
rule (the path's analytic first derivative, its differences for the second and third) at

* the sampling rate of the problem (the samples returned with the result, which the
  planner's independent verifier checks again; at most ``samples.MAX_SAMPLES`` of them, so
  a motion longer than ``MAX_SAMPLES / check_rate_hz`` is sampled more sparsely in time but
  no more sparsely along the path than a shorter one),
* both ends and the middle of every constant-jerk piece, where a piece shorter than the
  sampling interval could hide an excess,
* both sides of every interior knot of the path, where the path's third derivative (so
  the joints' jerk) jumps;

and the mean jerk of every sample interval (the differences of the sampled accelerations).

Where a limit is exceeded by the ratios (rv, ra, rj), the law is run uniformly slower by
``c = max(rv, ra**(1/2), rj**(1/3))`` (:meth:`~needleplan.timing.law.TimeLaw.slowed`
divides velocity, acceleration and jerk by c, c**2, c**3 at every point of the path) and
checked again. Slowing by c always meets the limits at the points checked; the samples of
the slower law fall elsewhere on the path, so the check repeats until it passes (a second
round is rare, a third has not been seen). Hence certification never fails for a path
with finite joint rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import PlanningFailedError
from ..samples import Samples, sample_times
from .derivatives import KNOT_OFFSET, TimingProblem
from .generator import Proposal
from .law import TimeLaw
from .pieces import chain3, piece_state
from .reparam import Reparam
from .trajectory import Trajectory

#: Relative margin added to each slow-down factor, so the slower law's new samples pass.
SLOW_MARGIN = 1e-4
#: Largest number of check rounds (the first plus slow-downs).
MAX_ROUNDS = 8


@dataclass(frozen=True, eq=False)
class Certified:
    """A time law that meets every limit at every checked point.

    Attributes
    ----------
    proposal : Proposal
        What the generator proposed.
    trajectory : Trajectory
        The certified motion (the proposal slowed by ``slowdown``).
    samples : Samples
        The trajectory at the problem's check rate.
    proposed_ratio : ndarray, shape (3,)
        The proposal's peak velocity, acceleration and jerk ratios (value / limit) over
        all coordinates, before any slow-down.
    ratio : ndarray, shape (3,)
        The same for the certified law (each <= 1).
    slowdown : float
        Time scale applied to the proposal (1 when it met the limits as proposed).
    rounds : int
        Check rounds used.
    """

    proposal: Proposal
    trajectory: Trajectory
    samples: Samples
    proposed_ratio: np.ndarray
    ratio: np.ndarray
    slowdown: float
    rounds: int

    @property
    def duration_s(self) -> float:
        """Duration of the certified law, s."""
        return self.trajectory.duration_s


class CertificationError(PlanningFailedError):
    """The law could not be certified (non-finite derivatives: never for a checked path); a
    refusal (exit 3), not a crash, when no generator's law could be."""


def slowdown_factor(ratio: np.ndarray) -> float:
    """Smallest time scale (>= 1) that brings peak ratios (3,) of velocity, acceleration and
    jerk to 1: they fall as its first, second and third power."""
    rv, ra, rj = (float(x) for x in ratio)
    return max(1.0, rv, math.sqrt(ra), math.cbrt(rj))


def knot_side_times(law: TimeLaw, reparam: Reparam, spans: int) -> np.ndarray:
    """Times at which the path parameter passes ``KNOT_OFFSET`` before and after each
    interior knot: bisection on the cubic of the piece that passes it, shape (2 (spans - 1),)."""
    knots = np.arange(1.0, float(spans))
    if knots.size == 0:
        return np.zeros(0)
    target = reparam.w(np.concatenate([knots - KNOT_OFFSET, knots + KNOT_OFFSET]))
    k = np.clip(np.searchsorted(law.w0, target, side="right") - 1, 0, law.w0.size - 1)
    lo, hi = np.zeros(target.size), law.piece_durations[k]
    for _ in range(40):                 # 2**-40 of a piece
        mid = 0.5 * (lo + hi)
        below = piece_state(law.w0[k], law.v0[k], law.a0[k], law.jerk[k], mid)[0] < target
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return law.t0_s[k] + 0.5 * (lo + hi)


def extra_check_times(law: TimeLaw, reparam: Reparam, spans: int) -> np.ndarray:
    """The check times besides the samples: both ends and the middle of every piece and
    both sides of every interior knot, sorted."""
    ends = law.t0_s[:, None] + law.piece_durations[:, None] * np.array([1e-9, 0.5, 1.0 - 1e-9])
    return np.sort(np.concatenate([ends.ravel(), knot_side_times(law, reparam, spans)]))


def limit_ratios(problem: TimingProblem, traj: Trajectory, smp: Samples) -> np.ndarray:
    """|velocity|, |acceleration| and |jerk| / limit, the largest over the coordinates at
    each sample, shape (3, K)."""
    assert smp.dtheta_rad_s is not None and smp.ddtheta_rad_s2 is not None and smp.jerk_rad_s3 is not None
    vel, acc, jerk = [smp.dtheta_rad_s], [smp.ddtheta_rad_s2], [smp.jerk_rad_s3]
    if problem.extra:
        u, ud, udd, uddd = traj.parameter(smp.t_s)
        for ex in problem.extra:
            xv, xa, xj = chain3(*ex.derivatives(u), ud, udd, uddd)
            vel.append(xv[:, None])
            acc.append(xa[:, None])
            jerk.append(xj[:, None])
    bound = problem.bound
    return np.stack([np.max(np.abs(np.hstack(d)) / b, axis=1)
                     for d, b in zip((vel, acc, jerk), bound, strict=True)])


def check(problem: TimingProblem, reparam: Reparam, law: TimeLaw,
          start_theta_rad: np.ndarray | None = None) -> tuple[Trajectory, Samples, np.ndarray]:
    """The trajectory of ``law``, its samples at the check rate and its peak ratios (3,)
    over the samples and the extra check times (:func:`extra_check_times`)."""
    traj = Trajectory(problem.robot, problem.path, problem.mode, reparam, law, start_theta_rad)
    smp = traj.sample_rate(problem.check_rate_hz)
    more = traj.sample(extra_check_times(law, reparam, problem.path.spans))
    ratio = np.max(np.hstack([limit_ratios(problem, traj, smp), limit_ratios(problem, traj, more)]), axis=1)
    if not np.all(np.isfinite(ratio)):
        raise CertificationError("the time law's joint derivatives are not finite")
    # the mean jerk of every sample interval (what a check of the samples' accelerations
    # by differences sees) is no larger than the largest jerk inside it, which may lie
    # between the points above
    assert smp.ddtheta_rad_s2 is not None
    if len(smp) > 1:
        mean_jerk = np.abs(np.diff(smp.ddtheta_rad_s2, axis=0)) / np.diff(smp.t_s)[:, None]
        ratio[2] = max(ratio[2], float(np.max(mean_jerk / problem.bound[2, :3])))
    return traj, smp, ratio


#: Rate of the estimate's samples, Hz.
ESTIMATE_RATE_HZ = 250.0


def grid_in_w(problem: TimingProblem, reparam: Reparam) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """The problem's sided grid in the timing parameter: w at its points (G,) and every
    coordinate's first three derivatives in w there, each (G, m)."""
    g = problem.sided_grid
    return reparam.w(g.u), chain3(g.d1, g.d2, g.d3, *reparam.inverse_derivatives(g.u))


def ratios_on_grid(w: np.ndarray, e: tuple[np.ndarray, ...], bound: np.ndarray, law: TimeLaw,
                   t_s: np.ndarray) -> np.ndarray:
    """The law's velocity, acceleration and jerk ratios (value / limit, the largest over the
    coordinates) at times ``t_s`` (K,), from derivatives in w on a grid (:func:`grid_in_w`,
    interpolated linearly, never across a knot: the sided grid has both sides), shape (3, K)."""
    w_t, wd, wdd, wddd = law.evaluate(t_s)
    k = np.clip(np.searchsorted(w, w_t), 1, w.size - 1)
    f = ((w_t - w[k - 1]) / np.maximum(w[k] - w[k - 1], 1e-300))[:, None]
    d = [(1.0 - f) * x[k - 1] + f * x[k] for x in e]
    derivs = chain3(d[0], d[1], d[2], wd, wdd, wddd)
    return np.stack([np.max(np.abs(x) / b, axis=1) for x, b in zip(derivs, bound, strict=True)])


def estimated_ratios(problem: TimingProblem, reparam: Reparam, law: TimeLaw, t_s: np.ndarray) -> np.ndarray:
    """The law's velocity, acceleration and jerk ratios at times ``t_s`` (K,), estimated from
    the problem's grid derivatives (:func:`ratios_on_grid`) instead of the exact ones,
    shape (3, K)."""
    w, e = grid_in_w(problem, reparam)
    return ratios_on_grid(w, e, problem.bound, law, t_s)


def estimate_times(law: TimeLaw) -> np.ndarray:
    """Where an estimate looks: ``ESTIMATE_RATE_HZ`` samples and every piece's start."""
    return np.concatenate([sample_times(law.duration_s, ESTIMATE_RATE_HZ), law.t0_s + 1e-9 * law.duration_s])


def estimate(problem: TimingProblem, proposal: Proposal) -> float:
    """The proposal's duration once certified, estimated cheaply, s: its peak ratios at
    ``ESTIMATE_RATE_HZ`` and at every piece's start by :func:`estimated_ratios`. Used to
    certify the most promising proposal first; never to accept one."""
    law = proposal.law
    ratio = np.max(estimated_ratios(problem, proposal.reparam, law, estimate_times(law)), axis=1)
    return law.duration_s * slowdown_factor(ratio)


def certify(problem: TimingProblem, proposal: Proposal, start_theta_rad: np.ndarray | None = None) -> Certified:
    """Check ``proposal`` and slow it down uniformly until it meets every limit.

    Parameters
    ----------
    problem : TimingProblem
    proposal : Proposal
    start_theta_rad : ndarray, shape (3,), optional
        Continuous joint angles at t = 0 (turns included), given to the trajectory.

    Returns
    -------
    Certified

    Raises
    ------
    CertificationError
        The law does not join up, or its derivatives are not finite.
    """
    law = proposal.law
    if not law.joins_up():
        raise CertificationError(f"the {proposal.generator} law does not join up or does not end at rest")
    first: np.ndarray | None = None
    scale = 1.0
    for rounds in range(1, MAX_ROUNDS + 1):
        traj, smp, ratio = check(problem, proposal.reparam, law, start_theta_rad)
        if first is None:
            first = ratio
        c = slowdown_factor(ratio)
        if c <= 1.0:
            return Certified(proposal, traj, smp, first, ratio, scale, rounds)
        step = c * (1.0 + SLOW_MARGIN * rounds)
        law = law.slowed(step)
        scale *= step
    raise CertificationError(f"the {proposal.generator} law still exceeds a limit after {MAX_ROUNDS} rounds")
