"""The scene's rules as constraints of a planned motion (what the planner asks of them).

:class:`PathObstacles` is the interface :meth:`needleplan.planning.Planner.plan` takes
(``obstacles=``): slots for the path NLP (:mod:`.slots`), the end poses' check, the
certified check of a path (:mod:`.certify`) and the independent check of the timed samples
(:mod:`needleplan.verification.scene_checks`). :class:`SceneRules` implements it for a
:class:`~needleplan.collision.Scene` in one phase.

An end pose may lie on a rule (a needle tip on the skin at the entry with no standoff): such
a rule is relaxed by up to ``END_SLACK_MM`` over the whole motion, as the planner does for its
margins, since no check can certify a motion that leaves a pose lying exactly on a bound.
Units: mm, radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..errors import Violation
from ..path import Path
from ..robot import Robot
from ..samples import Samples
from .certify import certify_path
from .scene import Scene, describe_margin, pose_margins
from .slots import SLOTS_PER_POINT, slot_table

#: An end pose closer than this to a rule relaxes the rule by the rest of it, mm.
END_SLACK_MM = 0.01


class PathObstacles(Protocol):
    """What the planner needs of obstacle constraints (see :class:`SceneRules`)."""

    @property
    def slots_per_point(self) -> int:
        """Slots per collocation point of the path NLP."""

    def slot_values(self, robot: Robot, control_points: np.ndarray, colloc_u: np.ndarray, mode: str,
                    buffer_mm: float) -> tuple[np.ndarray, np.ndarray]:
        """Slot parameters (flat, C * slots * 9) and their lower bounds (flat, C * slots)
        chosen along the path of ``control_points``."""

    def end_violations(self, robot: Robot, start: np.ndarray, goal: np.ndarray, mode: str) -> list[Violation]:
        """The rules the end poses break in ``mode``."""

    def path_violations(self, robot: Robot, path: Path, mode: str) -> list[Violation]:
        """The rules a path breaks anywhere (certified between samples)."""

    def sample_violations(self, robot: Robot, samples: Samples, mode: str) -> list[Violation]:
        """The rules timed samples break (the independent check)."""


@dataclass(frozen=True, eq=False)
class SceneRules:
    """The rules of ``scene`` in ``phase`` as planner constraints (:class:`PathObstacles`).

    Attributes
    ----------
    scene : Scene
    phase : str
        ``"approach"`` (the needle stays outside the body) or ``"line"``.
    slots : int
        Slots per collocation point.
    verify_samples : bool
        Check the planner's timed samples against the rules (the independent check). A
        caller that checks a longer trajectory holding the motion (an insertion task,
        every phase) may leave it to that check.
    """

    scene: Scene
    phase: str = "approach"
    slots: int = SLOTS_PER_POINT
    verify_samples: bool = True

    @property
    def slots_per_point(self) -> int:
        return self.slots

    def relax(self, robot: Robot, start: np.ndarray, goal: np.ndarray, mode: str) -> np.ndarray:
        """The allowance of each rule over a motion between ``start`` and ``goal``, (9, O), mm."""
        m = pose_margins(robot, self.scene, np.stack([start, goal]), mode, self.phase)
        low = np.min(m, axis=0)
        return np.where(np.isfinite(low), np.clip(END_SLACK_MM - low, 0.0, END_SLACK_MM), 0.0)

    def slot_values(self, robot: Robot, control_points: np.ndarray, colloc_u: np.ndarray, mode: str,
                    buffer_mm: float) -> tuple[np.ndarray, np.ndarray]:
        path = Path(np.asarray(control_points, dtype=float))
        u = np.asarray(colloc_u, dtype=float)
        taper = np.minimum(1.0, np.minimum(u, path.spans - u))
        relax = self.relax(robot, path.start, path.goal, mode)
        params, lower = slot_table(robot, self.scene, path.evaluate(u), mode, self.phase, buffer_mm * taper, relax,
                                   self.slots)
        return params.ravel(), lower.ravel()

    def end_violations(self, robot: Robot, start: np.ndarray, goal: np.ndarray, mode: str) -> list[Violation]:
        m = pose_margins(robot, self.scene, np.stack([start, goal]), mode, self.phase)
        out = []
        for k, what in enumerate(("start", "goal")):
            for i, o in zip(*np.nonzero(m[k] < -1e-9), strict=True):
                msg = f"{what}: {describe_margin(robot, self.scene, int(i), int(o), float(m[k, i, o]), self.phase)}"
                out.append(Violation("collision", f"{msg} in working mode {mode}", None, -float(m[k, i, o]), "mm"))
        return out

    def path_violations(self, robot: Robot, path: Path, mode: str) -> list[Violation]:
        relax = self.relax(robot, path.start, path.goal, mode)
        return list(certify_path(robot, self.scene, path, mode, self.phase, relax).violations)

    def sample_violations(self, robot: Robot, samples: Samples, mode: str) -> list[Violation]:
        if not self.verify_samples:
            return []
        from ..verification.scene_checks import check_scene

        return check_scene(robot, samples, self.scene)
