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
                 attempts: list[Attempt], mode_costs: dict[str, float], deadline_s: float | None) -> Best | None:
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
    deadline_s : float or None
        Only for the message when a DeadlineError ends the search.

    Raises
    ------
    DeadlineError
        From ``solutions`` or ``check`` before any path has been checked. Once one has, the
        deadline ends the search (recorded in ``attempts``) and the best path is returned.
    """
    best: Best | None = None
    # breadth first: one NLP solve per mode and pass, so that a mode whose straight line
    # plans is found before another mode's detours are tried, and a mode that cannot beat
    # the best plan so far (by its lower bound) is dropped; a mode whose solution the
    # dense check rejects goes on to its next guess, and so does (once) a mode whose plan
    # costs far more than its bound
    def settled() -> bool:
        return best is not None

    rejected: dict[str, int] = {}
    give_up = REJECTED_PER_MODE if len(order) > 1 else REJECTED_ALONE
    further: set[str] = set()
    active = [(lb, side, solutions(side, settled)) for lb, side in order]
    try:
        while active:
            going = []
            for lb, side, found in active:
                if best is not None and lb >= best[0].cost:
                    attempts.append(Attempt(side.mode, "-", False, "skipped", lb, 0, 0.0,
                                            f"lower bound {lb:.1f} >= best objective {best[0].cost:.1f}"))
                    continue
                try:
                    sol = next(found)
                except StopIteration:
                    continue
                last_try = side.mode in further        # this mode planned: one more guess only
                if sol is None:
                    if not last_try:
                        going.append((lb, side, found))
                    continue
                if not last_try:         # a planned mode keeps the cost of its plan
                    mode_costs[side.mode] = sol.cost
                if best is not None and sol.cost >= best[0].cost:
                    continue
                checked = check(side, sol)
                if checked is None:
                    rejected[side.mode] = rejected.get(side.mode, 0) + 1
                    if last_try:
                        continue
                    if rejected[side.mode] < give_up:
                        going.append((lb, side, found))
                    else:
                        attempts.append(Attempt(side.mode, "-", False, "given up", sol.cost, 0, 0.0,
                                                f"{give_up} solutions rejected by the dense check"))
                    continue
                if not last_try:
                    mode_costs[side.mode] = checked[0].cost
                if best is not None and checked[0].cost >= best[0].cost:
                    continue             # tightened by the dense check past the best plan
                best = (checked[0], side, checked[1])
                mode_costs[side.mode] = checked[0].cost
                if checked[0].cost > FAR_ABOVE_BOUND * lb and side.mode not in further:
                    # a detour-like path (e.g. from the grid) far above the mode's bound: its
                    # next guess (often the straight line) may plan much shorter
                    further.add(side.mode)
                    going.append((lb, side, found))
            active = going
    except DeadlineError:
        if best is None:
            raise
        attempts.append(Attempt(best[1].mode, "-", False, "deadline", best[0].cost, 0, 0.0,
                                f"search stopped at the {deadline_s:g} s deadline; "
                                "the best checked path so far is timed and returned"))
    return best

