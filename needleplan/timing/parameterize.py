"""Time a path: generators propose, one step certifies, the fastest certified law wins.

:func:`time_parameterize` runs the base generators (:class:`~.phase_plane.PhasePlane`,
:class:`~.sections.RuckigSections`), certifies the proposals
(:func:`~.certification.certify`) in the order of their estimates, then, for short moves or on
request, refines base laws by the minimum-time NLP (:class:`~.minimum_time.MinimumTime`) and
certifies those too. When
no generator proposes, one ruckig motion over the whole path
(:class:`~.sections.SingleSection`) does. The result carries every candidate's outcome.

Units: radians and seconds (and each extra coordinate's unit).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..path import Path
from ..robot import Robot
from ..samples import Samples
from .certification import CertificationError, Certified, certify, estimate
from .derivatives import ExtraCoordinate, Limits, TimingProblem
from .generator import Generator, NoProposal, Proposal
from .law import TimeLaw
from .minimum_time import MinimumTime
from .phase_plane import PhasePlane
from .reparam import Reparam
from .sections import RuckigSections, SingleSection
from .trajectory import Trajectory

#: Moves that would take at most this long at their velocity limits all along are refined by
#: the minimum-time NLP when ``minimum_time`` is None: their start and stop phases are all
#: of the move, where the other generators lose most.
SHORT_MOVE_S = 1.0
#: Longer moves are refined too when ``minimum_time`` is None if a base law near the fastest
#: had to be slowed by more than this factor to be certified: its proposal broke a limit
#: somewhere, and the minimum-time NLP, which keeps the limits at its nodes, gains there.
REFINE_SLOWDOWN = 1.01
#: Base laws within this share of the fastest are refined too (on short moves only where
#: the phase-plane law's refinement does not beat every base law, see ``_refine``): one
#: slower by more seldom refines better (benchmarks/RESULTS.md, the branch rows).
REFINE_WITHIN = 0.05
#: A proposal estimated within this share of the fastest certified law is certified too
#: (the estimate reads the derivatives between grid points by interpolation).
ESTIMATE_MARGIN = 0.01


@dataclass(frozen=True)
class Scaling:
    """Speed scaling, as MoveIt's: each limit multiplied by its factor, each in (0, 1].

    Scalings (1/c, 1/c**2, 1/c**3) run the full-speed motion exactly c times slower.

    Attributes
    ----------
    velocity, acceleration, jerk : float

    Raises
    ------
    InputError
        A factor outside (0, 1] or not a number.
    """

    velocity: float = 1.0
    acceleration: float = 1.0
    jerk: float = 1.0

    def __post_init__(self) -> None:
        for name in ("velocity", "acceleration", "jerk"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0.0 < float(v) <= 1.0):
                raise InputError(f"{name} scaling must be a number in (0, 1], got {v!r}")
            object.__setattr__(self, name, float(v))

    @property
    def is_identity(self) -> bool:
        """True when no limit is scaled."""
        return self.velocity == self.acceleration == self.jerk == 1.0

    @property
    def slowdown(self) -> float:
        """The time scale that meets the scaled limits with the full-speed motion:
        ``max(1/velocity, acceleration**-1/2, jerk**-1/3)``."""
        return max(1.0 / self.velocity, self.acceleration ** -0.5, self.jerk ** (-1.0 / 3.0))

    @property
    def is_uniform(self) -> bool:
        """True when the scaling is a pure time scaling (1/c, 1/c**2, 1/c**3)."""
        c = self.slowdown
        return all(abs(x * c ** k - 1.0) <= 1e-9 for x, k in ((self.velocity, 1), (self.acceleration, 2),
                                                                (self.jerk, 3)))

    def apply(self, limits: Limits) -> Limits:
        """``limits`` with every bound scaled."""
        return limits.scaled(self.velocity, self.acceleration, self.jerk)


@dataclass(frozen=True)
class Candidate:
    """What one generator gave.

    Attributes
    ----------
    generator : str
    status : str
        ``"certified"``, ``"no proposal"``, ``"not certified"``, or ``"proposed"``: not
        certified because its estimate (:func:`~.certification.estimate`) could not beat
        a certified law.
    proposed_s, certified_s : float
        Duration as proposed and once certified, s (NaN when absent).
    estimated_s : float
        The estimate of the certified duration, s (NaN when nothing was proposed).
    slowdown : float
        Time scale the certify step applied (NaN when not certified).
    ms : float
        Wall time of proposing and certifying, ms.
    reason : str
        Why there is no certified law (empty when certified).
    """

    generator: str
    status: str
    proposed_s: float
    certified_s: float
    estimated_s: float
    slowdown: float
    ms: float
    reason: str = ""


@dataclass(frozen=True, eq=False)
class Timing:
    """A certified time law for a path.

    Attributes
    ----------
    trajectory : Trajectory
        The fastest certified motion.
    samples : Samples
        It, sampled at the check rate (what the limits were certified on).
    generator : str
        The generator of the chosen law.
    candidates : tuple of Candidate
        Every generator's outcome, in the order they ran.
    """

    trajectory: Trajectory
    samples: Samples
    generator: str
    candidates: tuple[Candidate, ...]

    @property
    def duration_s(self) -> float:
        """Duration, s."""
        return self.trajectory.duration_s


def base_generators() -> tuple[Generator, ...]:
    """The generators every path is timed with, in the order they run."""
    return (PhasePlane(), RuckigSections())


def time_parameterize(robot: Robot, path: Path, mode: str, *, extra: Sequence[ExtraCoordinate] = (),
                      check_rate_hz: float = 1000.0, minimum_time: bool | None = None,
                      limits: Limits | None = None, start_theta_rad: np.ndarray | None = None,
                      generators: Sequence[Generator] | None = None, scaling: Scaling | None = None) -> Timing:
    """Time ``path`` (followed exactly in ``mode``) under velocity, acceleration and jerk limits.

    Parameters
    ----------
    robot, path, mode :
        The path is followed exactly in ``mode``.
    extra : sequence of ExtraCoordinate
        More coordinates with limits of their own (e.g. the needle tip's travel).
    check_rate_hz : float
        Rate of the certify step's samples (returned as ``Timing.samples``).
    minimum_time : bool or None
        Refine base laws by the minimum-time NLP (the phase-plane law first, see
        :func:`_refine`): always (True), never
        (False), or (None) for short moves, those whose :func:`cruise_time_s` is at most
        ``SHORT_MOVE_S``, and for moves where a base law within ``REFINE_WITHIN`` of the
        fastest was slowed by more than ``REFINE_SLOWDOWN`` to be certified.
    limits : Limits, optional
        Bounds of every coordinate (joints, then extras); default the robot's joint limits
        and each extra's.
    start_theta_rad : ndarray, shape (3,), optional
        Continuous joint angles at the start (turns included) for the trajectory.
    generators : sequence of Generator, optional
        Base generators instead of :func:`base_generators`: for measurements, and for a
        law planned elsewhere (the time objective's :class:`~needleplan.planning.time_nlp.PlannedLaw`).
    scaling : Scaling, optional
        Speed scaling of every limit. A uniform one (1/c, 1/c**2, 1/c**3) gives the
        full-speed law run exactly c times slower; any other is timed under the scaled
        limits too and the faster of the two kept.

    Returns
    -------
    Timing
        Starts and ends at rest; every limit holds at every checked point.

    Raises
    ------
    PlanningFailedError
        The path passes a singular configuration (infinite joint rates).
    """
    if scaling is not None and not scaling.is_identity:
        return _scaled(robot, path, mode, scaling, extra=extra, check_rate_hz=check_rate_hz,
                       minimum_time=minimum_time, limits=limits, start_theta_rad=start_theta_rad,
                       generators=generators)
    problem = TimingProblem.create(robot, path, mode, extra=extra, limits=limits, check_rate_hz=check_rate_hz)
    if float(np.max(np.ptp(path.control_points, axis=0))) < 1e-12:
        traj = Trajectory(robot, path, mode, Reparam.identity(float(path.spans)), TimeLaw.still(float(path.spans)),
                          start_theta_rad)
        return Timing(traj, traj.sample_rate(check_rate_hz), "still", ())
    _ = problem.grid          # raises for a singular path before any generator runs
    runs: list[_Run] = []
    for gen in (base_generators() if generators is None else generators):
        runs.append(_Run(gen.name))
        runs[-1].propose(gen, problem, None)
    best = _certify_best(problem, runs, start_theta_rad)
    short = cruise_time_s(problem) <= SHORT_MOVE_S
    if best is not None and (minimum_time or (minimum_time is None and (short or _slowed(runs, best)))):
        best = _refine(problem, runs, start_theta_rad, short)
    if best is None:
        run = _Run(SingleSection.name)
        runs.append(run)
        run.propose(SingleSection(), problem, None)
        best = _certify_best(problem, runs, start_theta_rad)
    if best is None:
        reasons = "; ".join(f"{r.name}: {r.reason}" for r in runs)
        raise CertificationError(f"no time law could be certified ({reasons})")
    name = next(r.name for r in runs if r.certified is best)
    return Timing(best.trajectory, best.samples, name, tuple(r.report() for r in runs))


def _scaled(robot: Robot, path: Path, mode: str, scaling: Scaling, *, extra: Sequence[ExtraCoordinate],
            check_rate_hz: float, minimum_time: bool | None, limits: Limits | None,
            start_theta_rad: np.ndarray | None, generators: Sequence[Generator] | None) -> Timing:
    """:func:`time_parameterize` under scaled limits: the full-speed law slowed by
    ``scaling.slowdown`` (exact for a uniform scaling), or a law timed under the scaled
    limits when that is faster."""
    kw = {"extra": extra, "check_rate_hz": check_rate_hz, "minimum_time": minimum_time,
          "start_theta_rad": start_theta_rad, "generators": generators}
    full = time_parameterize(robot, path, mode, limits=limits, **kw)  # type: ignore[arg-type]
    c = scaling.slowdown
    slow = full.trajectory.slowed(c)
    nan = float("nan")
    cand = Candidate(f"{full.generator}, slowed {c:.6g} times", "certified", full.duration_s, slow.duration_s,
                     slow.duration_s, c, 0.0)
    best = Timing(slow, slow.sample_rate(check_rate_hz), cand.generator, full.candidates + (cand,))
    if scaling.is_uniform or full.generator == "still":
        return best
    base = limits if limits is not None else TimingProblem.create(robot, path, mode, extra=extra).limits
    try:
        own = time_parameterize(robot, path, mode, limits=scaling.apply(base), **kw)  # type: ignore[arg-type]
    except CertificationError as exc:
        cands = best.candidates + (Candidate("scaled limits", "not certified", nan, nan, nan, nan, 0.0, str(exc)),)
        return Timing(best.trajectory, best.samples, best.generator, cands)
    if own.duration_s < best.duration_s:
        return Timing(own.trajectory, own.samples, own.generator, best.candidates + own.candidates)
    return Timing(best.trajectory, best.samples, best.generator, best.candidates + own.candidates)


class _Run:
    """One generator's proposal, its estimate and (when it came to that) its certification."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.proposal: Proposal | None = None
        self.estimate_s = math.inf
        self.certified: Certified | None = None
        self.status = "not run"
        self.reason = ""
        self.ms = 0.0

    def propose(self, gen: Generator, problem: TimingProblem, incumbent: Certified | None) -> None:
        t0 = time.perf_counter()
        try:
            self.proposal = gen.propose(problem, incumbent)
            self.estimate_s = estimate(problem, self.proposal)
            self.status = "proposed"
        except NoProposal as exc:
            self.status, self.reason = "no proposal", str(exc)
        self.ms += _ms(t0)

    def certify(self, problem: TimingProblem, start_theta_rad: np.ndarray | None) -> None:
        assert self.proposal is not None
        t0 = time.perf_counter()
        try:
            self.certified = certify(problem, self.proposal, start_theta_rad)
            self.status = "certified"
        except CertificationError as exc:
            self.status, self.reason = "not certified", str(exc)
        self.ms += _ms(t0)

    def report(self) -> Candidate:
        nan = float("nan")
        c = self.certified
        return Candidate(self.name, self.status, self.proposal.law.duration_s if self.proposal else nan,
                         c.duration_s if c else nan, self.estimate_s if self.proposal else nan,
                         c.slowdown if c else nan, self.ms, self.reason)


def _certify_best(problem: TimingProblem, runs: list[_Run], start_theta_rad: np.ndarray | None) -> Certified | None:
    """Certify proposals in the order of their estimates until no uncertified one is
    estimated faster than the fastest certified law; that law."""
    while True:
        done = [r.certified for r in runs if r.certified is not None]
        best = min(done, key=lambda c: c.duration_s) if done else None
        waiting = [r for r in runs if r.status == "proposed"]
        if not waiting:
            return best
        nxt = min(waiting, key=lambda r: r.estimate_s)
        if best is not None and nxt.estimate_s >= best.duration_s * (1.0 + ESTIMATE_MARGIN):
            return best
        nxt.certify(problem, start_theta_rad)


def _refine(problem: TimingProblem, runs: list[_Run], start_theta_rad: np.ndarray | None,
            short: bool) -> Certified | None:
    """Refine base laws by the minimum-time NLP; the fastest certified law of all.

    Every base law within ``REFINE_WITHIN`` of the fastest is refined, the phase-plane law
    first. A base law's duration is its certified one, or before it is certified its
    proposal's (certifying can only lengthen a law); one that cannot be certified drops out.
    On a ``short`` move (:func:`cruise_time_s` at most ``SHORT_MOVE_S``) the refining stops as
    soon as a refinement is faster than every base law: there the phase-plane law's nodes,
    spread in the time of the velocity-and-acceleration optimum, start the NLP where it
    ends fastest, also where another base law is faster, so the others are refined (and
    certified for it) only where its refinement fails or is not faster than all of them. On
    longer moves which start refines best differs from path to path, and all are refined.
    """
    def lower_bound(r: _Run) -> float:
        # certifying only slows a proposal down (by its slowdown factor, at least 1)
        assert r.proposal is not None
        return r.certified.duration_s if r.certified is not None else r.proposal.law.duration_s

    def live() -> list[_Run]:
        return [b for b in bases if b.status in ("proposed", "certified")]

    bases = [r for r in runs if r.proposal is not None and r.status in ("proposed", "certified")]
    if not short:
        for r in bases:
            if r.status == "proposed":
                r.certify(problem, start_theta_rad)
    for r in sorted(bases, key=lambda r: (r.name != PhasePlane.name, lower_bound(r))):
        near = live()
        if r not in near or lower_bound(r) > min(lower_bound(b) for b in near) * (1.0 + REFINE_WITHIN):
            continue
        if r.status == "proposed":
            r.certify(problem, start_theta_rad)
        if r.certified is None:
            continue
        run = _Run(f"{MinimumTime.name} from {r.name}")
        runs.append(run)
        run.propose(MinimumTime(), problem, r.certified)
        if not short:
            continue
        if run.status == "proposed":
            run.certify(problem, start_theta_rad)
        if run.certified is not None and run.certified.duration_s < min(lower_bound(b) for b in live()):
            break
    return _certify_best(problem, runs, start_theta_rad)


def _slowed(runs: list[_Run], best: Certified) -> bool:
    """Whether a certified law within ``REFINE_WITHIN`` of ``best`` had to be slowed by more
    than ``REFINE_SLOWDOWN``: its proposal broke a limit, where the minimum-time NLP gains
    (any of them: which law comes first among near equals is chance)."""
    near = [r.certified for r in runs if r.certified is not None
            and r.certified.duration_s <= best.duration_s * (1.0 + REFINE_WITHIN)]
    return any(c.slowdown > REFINE_SLOWDOWN for c in near)


def cruise_time_s(problem: TimingProblem) -> float:
    """How long the path would take at its velocity limits all along (no speeding up or
    slowing down), s: the integral of du / min_i(V_i / |d1_i|) over the grid."""
    g = problem.grid
    inv = np.max(np.abs(g.d1) / problem.limits.velocity, axis=1)
    return float(np.sum(0.5 * (inv[1:] + inv[:-1]) * np.diff(g.u)))


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3
