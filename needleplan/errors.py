"""The exception tree of needleplan.

Every error raised on purpose by the library derives from :class:`NeedlePlanError`.
Two families matter to a caller:

* :class:`InputError` (a :class:`ValueError`): the request is malformed (bad numbers, wrong
  shapes, unknown keys, unreadable files). The CLI maps it to exit code 2.
* :class:`InfeasibleError` (a :class:`RuntimeError`): the request is well formed but has no
  answer (unreachable pose, no assembly, no feasible plan). The CLI maps it to exit code 3.

An infeasible request carries :class:`Violation` records that say which constraint, which
leg and by how much, so a caller can act on them without parsing the message.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Violation:
    """One broken constraint.

    Attributes
    ----------
    constraint : str
        Short name: ``"reach"``, ``"reach_margin"``, ``"type2"``, ``"type2_side"``,
        ``"joint_position"``, ``"velocity"``, ``"acceleration"``, ``"jerk"``, ...
    message : str
        One human-readable sentence.
    leg : int or None
        1-based leg (or joint) number, ``None`` when the constraint is not per leg.
    amount : float
        How far past the bound, in ``unit`` (positive means violated by that much).
    unit : str
        Unit of ``amount`` (``"mm"``, ``""``, ``"deg/s"``, ...).
    """

    constraint: str
    message: str
    leg: int | None = None
    amount: float = float("nan")
    unit: str = ""

    def __str__(self) -> str:
        return self.message


class NeedlePlanError(Exception):
    """Base class of every error raised on purpose by needleplan.

    Every subclass pickles and unpickles to an equal error (same class, message and
    attributes), whatever its constructor takes, so errors cross process pools and
    ``concurrent.futures`` executors (:func:`needleplan.plan_many`).
    """

    def __reduce__(self) -> tuple[Any, ...]:
        # Exception's own reduce calls cls(*self.args), which breaks every subclass whose
        # constructor does not take its message alone (RobotFileError(key, message)).
        return (rebuild_error, (type(self), self.args, dict(self.__dict__)))


def rebuild_error(cls: type[NeedlePlanError], args: tuple[Any, ...], state: dict[str, Any]) -> NeedlePlanError:
    """Unpickle a :class:`NeedlePlanError`: the instance without its constructor, then its
    arguments and attributes."""
    err = cls.__new__(cls, *args)
    err.args = args
    err.__dict__.update(state)
    return err


class InputError(NeedlePlanError, ValueError):
    """Malformed input: bad number, wrong shape, NaN, unknown key, unreadable file."""


class RobotFileError(InputError):
    """A robot description (TOML file or constructor argument) is invalid.

    Attributes
    ----------
    key : str
        The offending key, e.g. ``"geometry.proximal_mm"``.
    """

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}")
        self.key = key


class InfeasibleError(NeedlePlanError, RuntimeError):
    """A well-formed request that has no answer.

    Attributes
    ----------
    violations : tuple of Violation
        The constraints that make the request infeasible (may be empty when the reason is
        not a single constraint, e.g. a solver failure).
    """

    def __init__(self, message: str, violations: tuple[Violation, ...] = ()) -> None:
        super().__init__(message)
        self.violations = tuple(violations)


class UnreachableError(InfeasibleError):
    """A pose that at least one leg cannot reach (outside its annulus)."""


class MarginError(InfeasibleError):
    """A pose that is reachable but inside a planning margin (reach or type-2 index)."""


class SingularityError(InfeasibleError):
    """Start and goal are separated by a type-2 singularity in the chosen working mode.

    Built by :meth:`opposite_sides`, its ``violations`` are one ``"type2_side"`` record per
    end whose ``amount`` is that end's type-2 index (signed, no unit), so a caller sees
    both sides without parsing the message.
    """

    @classmethod
    def opposite_sides(cls, message: str, start_index: float, goal_index: float,
                       names: tuple[str, str] = ("start", "goal")) -> SingularityError:
        """The error for two ends whose type-2 indices (``start_index``, ``goal_index``) have
        opposite signs; ``names`` are what the message calls the ends."""
        return cls(message, (Violation("type2_side", f"type-2 index {start_index:+.4f} at the {names[0]}",
                                       None, float(start_index), ""),
                             Violation("type2_side", f"type-2 index {goal_index:+.4f} at the {names[1]}",
                                       None, float(goal_index), "")))


class NoFeasibleModeError(InfeasibleError):
    """No working mode is feasible at both ends of a motion."""


class PlanningFailedError(InfeasibleError):
    """The optimiser found no feasible path; the message says what was tried.

    Attributes
    ----------
    attempts : tuple
        What was tried, in order: the planner's ``Attempt`` records (working mode, initial
        guess, solver status, objective, iterations, time, note); empty when not given.
    """

    def __init__(self, message: str, violations: tuple[Violation, ...] = (), attempts: tuple[Any, ...] = ()) -> None:
        super().__init__(message, violations)
        self.attempts = tuple(attempts)


class DeadlineError(PlanningFailedError):
    """The planning deadline (``PlanOptions.deadline_s``) passed before any path had passed
    the dense check; the message and ``attempts`` say what was tried. (Once one has, the
    deadline only ends the search for a better one: that path is timed and returned.)"""


class VerificationError(InfeasibleError):
    """A trajectory failed the independent verifier; ``violations`` lists every reason."""


class AssemblyError(InfeasibleError):
    """Forward kinematics: the active joint angles admit no assembly of the platform."""


class InsertionError(InfeasibleError):
    """An insertion request that has no answer for a needle-specific reason: every entry is
    blocked by a keep-out circle, the entry segment has zero length, or the target lies on
    the entry."""


class CollisionError(InfeasibleError):
    """A part of the robot (a link, the platform, the needle holder or shaft) would enter the
    body or a keep-out, or the needle would enter the body elsewhere than at the entry;
    ``violations`` names the part, the obstacle and by how much."""
