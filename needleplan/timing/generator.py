"""The interface every time-law generator implements.

A generator reads a :class:`~needleplan.timing.derivatives.TimingProblem` and proposes a
time law; it does not need to meet the limits exactly, since the certify step
(:func:`~needleplan.timing.certification.certify`) checks every proposal and runs it slower
where it exceeds a limit. A generator that has nothing to propose raises
:class:`NoProposal` with the reason.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from .law import TimeLaw
from .reparam import Reparam

if TYPE_CHECKING:
    from .certification import Certified
    from .derivatives import TimingProblem


@dataclass(frozen=True)
class Proposal:
    """A time law proposed by a generator, not yet certified.

    Attributes
    ----------
    generator : str
        Name of the generator.
    reparam : Reparam
        The timing parameter w(u) the law moves.
    law : TimeLaw
        w(t), from rest to rest.
    """

    generator: str
    reparam: Reparam
    law: TimeLaw


class NoProposal(Exception):
    """A generator has no law to propose for this path; the message says why."""


class Generator(ABC):
    """One way of proposing a time law (one hook: :meth:`propose`)."""

    #: Name used in reports.
    name: ClassVar[str]

    @abstractmethod
    def propose(self, problem: TimingProblem, incumbent: Certified | None) -> Proposal:
        """A time law for ``problem``.

        Parameters
        ----------
        problem : TimingProblem
        incumbent : Certified or None
            The fastest certified law so far (a refining generator may start from it).

        Raises
        ------
        NoProposal
            Nothing to propose (the reason in the message).
        """
