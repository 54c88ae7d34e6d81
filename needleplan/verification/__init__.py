"""The independent check of a sampled trajectory (numpy kinematics only, never the NLP).

:func:`verify` runs every check of :mod:`.checks` and reports in a
:class:`VerificationReport`; :func:`check_samples` raises on a bad trajectory;
:func:`check_scene` (:mod:`.scene_checks`) checks the patient's rules (body, keep-outs).
"""

from __future__ import annotations

from .checks import RECOVERY_SLACK_MM, RECOVERY_SLACK_TYPE2, required_floor
from .report import Tolerances, VerificationReport
from .scene_checks import check_scene
from .verifier import check_samples, verify

__all__ = ["RECOVERY_SLACK_MM", "RECOVERY_SLACK_TYPE2", "Tolerances", "VerificationReport", "check_samples",
           "check_scene", "required_floor", "verify"]
