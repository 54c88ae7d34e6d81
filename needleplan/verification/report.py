"""What the verifier reports, and the numerical tolerances it checks with."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError, VerificationError, Violation

_NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances of the verifier (mm, radians, seconds).

    Attributes
    ----------
    closure_mm : float
        Largest allowed loop-closure error ``| |P_i - M_i| - l2_i |``, mm.
    limit_rtol : float
        Relative slack on every limit (velocity, acceleration, jerk), e.g. 1e-9.
    bound_atol : float
        Absolute slack on reach margin (mm), type-2 index and joint position (rad).
    pose_mm, pose_rad : float
        Largest allowed difference between the first/last sample and the requested
        start/goal: position (mm) and rotation (rad, wrap-aware).
    rest_velocity_rad_s, rest_acceleration_rad_s2 : float
        |velocity| and |acceleration| that count as rest at the first and last sample.
    consistency_position_rad : float
        Absolute slack when given velocities are integrated (trapezoid rule) and compared
        with the position change of each interval, rad. The rule's own error,
        ``J dt**3 / 12`` with J the jerk bound, is added to it.
    consistency_velocity_rad_s : float
        Same for given accelerations against the velocity change, rad/s (the rule's error
        ``J dt**2 / 4`` is added).
    """

    closure_mm: float = 1e-6
    limit_rtol: float = 1e-9
    bound_atol: float = 1e-9
    pose_mm: float = 1e-9
    pose_rad: float = 1e-9
    rest_velocity_rad_s: float = 1e-6
    rest_acceleration_rad_s2: float = 1e-5
    consistency_position_rad: float = 1e-8
    consistency_velocity_rad_s: float = 1e-6

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (v >= 0 and math.isfinite(v)):
                raise InputError(f"Tolerances.{name} must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, float(v))


def readonly(a: Any) -> np.ndarray:
    """A read-only float copy of ``a``."""
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class VerificationReport:
    """Result of :func:`verify`.

    Attributes
    ----------
    ok : bool
        True when no constraint is broken.
    violations : tuple of Violation
        Every broken constraint, at most one record per (constraint, leg): the worst
        amount and the first time. Empty when ``ok``.
    samples : int
        Number of samples K.
    duration_s : float
        Time of the last sample, s.
    mode : str
        Working mode checked ('+'/'-' per leg; '?' where a leg sits on psi = 0 at t = 0).
    min_reach_margin_mm : ndarray, shape (3,)
        Smallest reach margin of each leg over the trajectory, mm.
    min_abs_type2_index : float
        Smallest |type-2 index| over the trajectory.
    type2_sign : int
        Sign of the type-2 index at the first sample (+1, -1, or 0 at a singularity).
    max_closure_error_mm : float
        Largest loop-closure error over all legs and samples, mm.
    peak_velocity_ratio, peak_acceleration_ratio, peak_jerk_ratio : ndarray, shape (3,)
        Largest |value| / limit of each joint (1.0 is at the limit).
    derivatives : str
        ``"given"`` when velocities (and accelerations) came with the samples,
        ``"finite differences"`` when the verifier computed them, or a mix.

    The float fields are NaN when the samples were too malformed to evaluate. Reports
    compare by identity (they hold arrays); compare ``ok`` and ``violations`` instead.
    """

    ok: bool
    violations: tuple[Violation, ...]
    samples: int
    duration_s: float
    mode: str
    min_reach_margin_mm: np.ndarray = field(default_factory=lambda: readonly(_NAN3))
    min_abs_type2_index: float = math.nan
    type2_sign: int = 0
    max_closure_error_mm: float = math.nan
    peak_velocity_ratio: np.ndarray = field(default_factory=lambda: readonly(_NAN3))
    peak_acceleration_ratio: np.ndarray = field(default_factory=lambda: readonly(_NAN3))
    peak_jerk_ratio: np.ndarray = field(default_factory=lambda: readonly(_NAN3))
    derivatives: str = ""

    @property
    def reasons(self) -> list[str]:
        """One sentence per violation."""
        return [v.message for v in self.violations]

    def raise_if_invalid(self) -> None:
        """Raise :class:`~needleplan.errors.VerificationError` listing every reason.

        Raises
        ------
        VerificationError
            ``violations`` carries the records; the message joins all of their sentences.
        """
        if self.ok:
            return
        n = len(self.violations)
        head = f"trajectory failed verification ({n} violation{'s' if n != 1 else ''})"
        raise VerificationError(head + ": " + " ".join(self.reasons), self.violations)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (mm, degrees where angles appear in the messages)."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(float(x)) else None

        return {
            "status": "valid" if self.ok else "invalid",
            "reasons": self.reasons,
            "samples": self.samples,
            "duration_s": num(self.duration_s),
            "mode": self.mode,
            "min_reach_margin_mm": [num(v) for v in self.min_reach_margin_mm],
            "min_type2_index": num(self.min_abs_type2_index),
            "type2_sign": self.type2_sign,
            "max_closure_error_mm": num(self.max_closure_error_mm),
            "peak_velocity_ratio": [num(v) for v in self.peak_velocity_ratio],
            "peak_acceleration_ratio": [num(v) for v in self.peak_acceleration_ratio],
            "peak_jerk_ratio": [num(v) for v in self.peak_jerk_ratio],
            "derivatives": self.derivatives,
            "violations": [
                {"constraint": v.constraint, "leg": v.leg, "amount": num(v.amount), "unit": v.unit,
                 "message": v.message}
                for v in self.violations
            ],
        }


