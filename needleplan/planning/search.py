"""The search over working modes: the cheapest path that passes the dense check.

Breadth first: one NLP solve per mode and pass, so that a mode whose straight line plans is
found before another mode's detours are tried, and a mode that cannot beat the best plan so
far (by its lower bound) is dropped. A mode whose solution the dense check rejects goes on to
its next guess (up to ``REJECTED_PER_MODE`` rejections, ``REJECTED_ALONE`` when it is the only
mode), and so does, once, a mode whose plan costs more than ``FAR_ABOVE_BOUND`` times its
bound. The planner supplies the solves and the dense check (:class:`~.planner.Planner`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from ..errors import DeadlineError
from .diagnosis import ModeSide
from .path_check import PathCheck
from .path_nlp import NLPSolution
from .request import Deadline
from .result import Attempt

#: Converged solutions a mode may have rejected by the dense check (each after its
#: tightenings) before it gives up: the next guess often passes where one failed, but a
#: mode that fails twice seldom plans at all and each rejection costs several solves.
REJECTED_PER_MODE = 2
#: The same when the request has one working mode (no other mode can answer it).
REJECTED_ALONE = 3
#: A mode whose plan costs more than this times its lower bound tries one more guess.
FAR_ABOVE_BOUND = 3.0

#: A checked solution, its mode and its dense check.
Best = tuple[NLPSolution, ModeSide, PathCheck]


def search_modes(order: list[tuple[float, ModeSide]],
                 solutions: Callable[[ModeSide, Callable[[], bool]], Iterator[NLPSolution | None]],
                 check: Callable[[ModeSide, NLPSolution], tuple[NLPSolution, PathCheck] | None],
                 attempts: list[Attempt], mode_costs: dict[str, float], deadline: Deadline) -> Best | None:
    """The cheapest densely checked path over the candidate modes, or None.

    Parameters
    ----------
    order : list of (lower bound, ModeSide)
        The candidate modes, cheapest lower bound first.
    solutions : callable (side, settled) -> iterator
        One NLP solve per step over a mode's guesses: the solution when it converged, else
        None; ``settled()`` says whether a plan has been found (so that slow guesses can be
        skipped).
    check : callable (side, solution) -> (solution, PathCheck) or None
        The dense check, with its re-solves; None when the path is rejected.
    attempts, mode_costs
        Filled in place: what was tried, and each planned mode's objective.
    deadline : Deadline
        The request's; records the search it ends.

    Raises
    ------
    DeadlineError
        From ``solutions`` or ``check`` before any path has been checked. Once one has, the
        deadline ends the search (recorded in ``attempts``) and the best path is returned.
    """
    search = _Search(check, attempts, mode_costs, REJECTED_PER_MODE if len(order) > 1 else REJECTED_ALONE)
    active = [(lb, side, solutions(side, search.settled)) for lb, side in order]
    try:
        while active:        # one pass: one NLP solve per mode still going
            active = [mode for mode in active if search.step(*mode)]
    except DeadlineError:
        if search.best is None:
            raise
        attempts.append(deadline.stopped(search.best[1].mode, search.best[0].cost))
    return search.best


class _Search:
    """The state of one search: the best checked path so far, and per mode its rejections
    and whether it is on its one more guess."""

    def __init__(self, check: Callable[[ModeSide, NLPSolution], tuple[NLPSolution, PathCheck] | None],
                 attempts: list[Attempt], mode_costs: dict[str, float], give_up: int) -> None:
        self.check, self.attempts, self.mode_costs, self.give_up = check, attempts, mode_costs, give_up
        self.best: Best | None = None
        self.rejected: dict[str, int] = {}
        self.further: set[str] = set()

    def settled(self) -> bool:
        """Whether a path has been checked (another mode's slow guesses may then be skipped)."""
        return self.best is not None

    def step(self, lb: float, side: ModeSide, found: Iterator[NLPSolution | None]) -> bool:
        """Take the mode's next solve and check it; whether the mode goes on to the next pass."""
        mode = side.mode
        if self.best is not None and lb >= self.best[0].cost:
            self.attempts.append(Attempt(mode, "-", False, "skipped", lb, 0, 0.0,
                                         f"lower bound {lb:.1f} >= best objective {self.best[0].cost:.1f}"))
            return False
        sol = next(found, _NO_MORE)
        if sol is _NO_MORE:
            return False
        last_try = mode in self.further        # this mode planned: one more guess only
        if sol is None:                        # not converged: the next guess, if any
            return not last_try
        assert isinstance(sol, NLPSolution)
        if not last_try:                       # a planned mode keeps the cost of its plan
            self.mode_costs[mode] = sol.cost
        if self.best is not None and sol.cost >= self.best[0].cost:
            return False
        checked = self.check(side, sol)
        if checked is None:
            self.rejected[mode] = self.rejected.get(mode, 0) + 1
            if last_try:
                return False
            if self.rejected[mode] < self.give_up:
                return True
            self.attempts.append(Attempt(mode, "-", False, "given up", sol.cost, 0, 0.0,
                                         f"{self.give_up} solutions rejected by the dense check"))
            return False
        if not last_try:
            self.mode_costs[mode] = checked[0].cost
        if self.best is not None and checked[0].cost >= self.best[0].cost:
            return False                       # tightened by the dense check past the best plan
        self.best = (checked[0], side, checked[1])
        self.mode_costs[mode] = checked[0].cost
        if checked[0].cost > FAR_ABOVE_BOUND * lb and mode not in self.further:
            # a detour-like path (e.g. from the grid) far above the mode's bound: its next
            # guess (often the straight line) may plan much shorter
            self.further.add(mode)
            return True
        return False


#: What ``next`` gives for a mode whose guesses are all tried.
_NO_MORE = object()
