"""Path planning: from two poses to a verified, timed motion.

The data flow, one module each:

* :mod:`.diagnosis`: why an end pose is refused and which working modes serve a motion
  (shared with the needle tasks);
* :mod:`.guards`: extra keep-in constraints (a platform point on one side of a line);
* :mod:`.roadmap` and :mod:`.guesses`: initial guesses (straight line, grid search, detours);
* :mod:`.path_nlp`: the CasADi path NLP, built once per robot;
* :mod:`.path_check`: the dense check of every point of a path;
* :mod:`.planner`: the orchestration (:func:`plan`, :class:`Planner`), then timing
  (:mod:`needleplan.timing`) and the independent verification;
* :mod:`.options` and :mod:`.result`: what goes in and what comes out.
"""

from __future__ import annotations

from .diagnosis import EndsDiagnosis, ModeSide, normalise_ends
from .guards import HalfPlaneGuard
from .options import PlanOptions
from .path_check import PathCheck, check_path
from .path_nlp import NLPSize
from .planner import Planner, get_planner, plan
from .result import Attempt, PlanResult

__all__ = ["Attempt", "EndsDiagnosis", "HalfPlaneGuard", "ModeSide", "NLPSize", "PathCheck", "PlanOptions",
           "PlanResult", "Planner", "check_path", "get_planner", "normalise_ends", "plan"]
