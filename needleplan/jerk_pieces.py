"""Constant-jerk motion and the chain rule to third order: formulas shared by numpy and CasADi.

Pure arithmetic, so that the numpy time law (:mod:`needleplan.timing`) and the CasADi NLP
(:mod:`needleplan.jerk_nlp`) are built from the same expressions: the arguments may be floats,
numpy arrays (broadcasting as usual) or CasADi symbols.
"""

from __future__ import annotations

from typing import Any


def piece_state(x0: Any, v0: Any, a0: Any, jerk: Any, dt: Any) -> tuple[Any, Any, Any]:
    """Position, speed and acceleration after a time ``dt`` of constant ``jerk`` from
    (x0, v0, a0)."""
    return (x0 + dt * (v0 + dt * (a0 / 2.0 + dt * jerk / 6.0)),
            v0 + dt * (a0 + dt * jerk / 2.0),
            a0 + dt * jerk)


def chain_rule3(d1: Any, d2: Any, d3: Any, s1: Any, s2: Any, s3: Any) -> tuple[Any, Any, Any]:
    """First three time derivatives of f(s(t)) from those of f in s (d1..d3) and of s in t
    (s1..s3): d1 s1, d2 s1**2 + d1 s2, d3 s1**3 + 3 d2 s1 s2 + d1 s3."""
    return d1 * s1, d2 * s1 ** 2 + d1 * s2, d3 * s1 ** 3 + 3.0 * d2 * s1 * s2 + d1 * s3
