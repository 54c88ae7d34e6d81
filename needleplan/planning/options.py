"""Options of the planner (the defaults are what the benchmarks measure)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InputError
from ..timing import Scaling
from .path_nlp import NLPSize

#: The planner's objectives (:attr:`PlanOptions.objective`).
OBJECTIVES = ("smooth", "time")


@dataclass(frozen=True)
class PlanOptions:
    """Tuning of the planner.

    Attributes
    ----------
    size : NLPSize
        Control points and collocation density of the path NLP.
    reach_buffer_mm, type2_buffer, joint_buffer_deg : float
        Extra margin the NLP keeps at its collocation points, tapering to zero at the ends,
        so that the dense check between them usually passes first time.
    max_hubs : int
        Detour initial guesses tried after the straight line fails.
    verify_rate_hz : float
        Sampling rate of the time law's certification and of the final independent
        verification (>= 1000).
    step_factor : float
        Each knot span may move at most this many times the straight line's span.
    minimum_time : bool or None
        Refine the time law by the minimum-time NLP on every move (True), never (False),
        or (None) on short moves and where the other laws had to be slowed to be
        certified (see :func:`needleplan.timing.time_parameterize`).
    velocity_scaling, acceleration_scaling, jerk_scaling : float
        Each joint limit multiplied by its factor, in (0, 1] (as MoveIt's scaling factors);
        0.5 / 0.25 / 0.125 runs the full-speed motion exactly twice as long.
    strict_start : bool
        Refuse a start inside its reach or type-2 margin (MarginError) instead of planning
        out of it (see :mod:`needleplan.planning.recovery`).
    objective : str
        ``"smooth"`` (default): the path NLP's short, smooth path (:mod:`.path_nlp`), or the
        straight line where it is feasible with room to spare and not slower. ``"time"``:
        that plan, then a path for the shortest duration under the joint limits
        (:mod:`.time_nlp`), timed by the exact minimum-time law; it is returned only when it
        passes every check and is faster, else the smooth plan is (never slower by
        construction; ``PlanResult.kept_smooth`` says which).
    deadline_s : float or None
        End the search once it has run this long; checked between the planner's steps, so a
        plan may overrun it by one NLP solve and its dense check, and by its timing and verification. When no path
        has passed the dense check yet, a DeadlineError "no plan within S s" (a
        PlanningFailedError, with what was tried); else the best checked path so far is timed,
        verified and returned (``PlanResult.attempts`` records a ``"deadline"``), without the
        straight-line and time-objective refinements. None: no deadline.

    Raises
    ------
    InputError
        A value of the wrong type or out of range.
    """

    size: NLPSize = NLPSize()
    reach_buffer_mm: float = 1.0
    type2_buffer: float = 0.03
    joint_buffer_deg: float = 0.5
    max_hubs: int = 4
    verify_rate_hz: float = 1000.0
    step_factor: float = 3.0
    minimum_time: bool | None = None
    velocity_scaling: float = 1.0
    acceleration_scaling: float = 1.0
    jerk_scaling: float = 1.0
    strict_start: bool = False
    deadline_s: float | None = None
    objective: str = "smooth"

    @property
    def scaling(self) -> Scaling:
        """The three scaling factors."""
        return Scaling(self.velocity_scaling, self.acceleration_scaling, self.jerk_scaling)

    def __post_init__(self) -> None:
        if not isinstance(self.size, NLPSize):
            raise InputError(f"size must be an NLPSize, got {self.size!r}")
        for name in ("reach_buffer_mm", "type2_buffer", "joint_buffer_deg", "step_factor"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise InputError(f"{name} must be a finite number >= 0, got {v!r}")
        if isinstance(self.max_hubs, bool) or not isinstance(self.max_hubs, int) or self.max_hubs < 0:
            raise InputError(f"max_hubs must be an int >= 0, got {self.max_hubs!r}")
        r = self.verify_rate_hz
        if isinstance(r, bool) or not isinstance(r, int | float) or not (1000.0 <= r <= 100_000.0):
            raise InputError(f"verify_rate_hz must be a number in [1000, 100000] Hz, got {r!r}")
        if not (self.minimum_time is None or isinstance(self.minimum_time, bool)):
            raise InputError(f"minimum_time must be True, False or None, got {self.minimum_time!r}")
        if not isinstance(self.strict_start, bool):
            raise InputError(f"strict_start must be True or False, got {self.strict_start!r}")
        if not isinstance(self.objective, str) or self.objective not in OBJECTIVES:
            raise InputError(f"objective must be one of {', '.join(map(repr, OBJECTIVES))}, got {self.objective!r}")
        _ = self.scaling        # validates the factors
        d = self.deadline_s
        if d is not None and (isinstance(d, bool) or not isinstance(d, int | float) or not (0.0 < d <= 1e6)
                              or not math.isfinite(d)):
            raise InputError(f"deadline_s must be None or a number of seconds in (0, 1e6], got {d!r}")
