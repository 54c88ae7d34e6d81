"""Time parameterisation: how fast to follow a planned path.

The platform follows the path exactly; only the speed along it is chosen. The flow:

1. :mod:`.derivatives`: every coordinate with limits (the joints, and extras such as a
   needle tip's travel) and its first three derivatives in the path parameter u, by the
   chain rule (:mod:`.pieces`), on a dense grid (:class:`TimingProblem`).
2. Generators (:class:`Generator`, one hook) propose a :class:`TimeLaw`, the timing
   parameter w (:class:`Reparam`, a monotone map of u) in constant-jerk pieces:

   * :mod:`.phase_plane`: the velocity-and-acceleration optimum in the phase plane,
     box-filtered to the jerk limit;
   * :mod:`.sections`: ruckig's jerk-limited optimum through sections of the path (ruckig's
     offline state-to-state calculation only);
   * :mod:`.minimum_time`: the minimum-time jerk-limited NLP (:mod:`.jerk_nlp`) through
     nodes on the path, started from the best of the others (short moves by default).

3. :mod:`.certification`: one step checks every proposal exactly and runs it uniformly slower
   where it exceeds a limit (velocity, acceleration and jerk fall by c, c**2, c**3), so a
   proposal is never refused.
4. :mod:`.parameterize`: the fastest certified law wins (:func:`time_parameterize`), as a
   :class:`Trajectory` (:mod:`.trajectory`) with the samples it was certified on; a speed
   :class:`Scaling` runs it slower.

Units: radians and seconds.
"""

from __future__ import annotations

from .certification import Certified, certify
from .derivatives import ExtraCoordinate, Limits, TimingProblem, path_joint_derivatives
from .generator import Generator, NoProposal, Proposal
from .law import TimeLaw
from .parameterize import Candidate, Scaling, Timing, time_parameterize
from .reparam import Reparam
from .trajectory import ReversedTrajectory, Trajectory

__all__ = ["Candidate", "Certified", "ExtraCoordinate", "Generator", "Limits", "NoProposal", "Proposal",
           "Reparam", "ReversedTrajectory", "Scaling", "TimeLaw", "Timing", "TimingProblem", "Trajectory", "certify",
           "path_joint_derivatives", "time_parameterize"]
