"""Constant-jerk motion and the chain rule to third order, written once for numpy and CasADi.

Pure arithmetic: the arguments may be floats, numpy arrays (broadcasting as usual) or
CasADi symbols, so the numpy time laws and the CasADi minimum-time NLP are built from the
same expressions.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def piece_state(x0: Any, v0: Any, a0: Any, jerk: Any, dt: Any) -> tuple[Any, Any, Any]:
    """Position, speed and acceleration after a time ``dt`` of constant ``jerk`` from
    (x0, v0, a0)."""
    return (x0 + dt * (v0 + dt * (a0 / 2.0 + dt * jerk / 6.0)),
            v0 + dt * (a0 + dt * jerk / 2.0),
            a0 + dt * jerk)


def chain_rule3(d1: Any, d2: Any, d3: Any, s1: Any, s2: Any, s3: Any) -> tuple[Any, Any, Any]:
    """First three time derivatives of f(s(t)) from those of f in s (d1..d3) and of s in t
    (s1..s3): ``d1 s1``, ``d2 s1**2 + d1 s2``, ``d3 s1**3 + 3 d2 s1 s2 + d1 s3``."""
    return d1 * s1, d2 * s1 ** 2 + d1 * s2, d3 * s1 ** 3 + 3.0 * d2 * s1 * s2 + d1 * s3


def chain3(d1: np.ndarray, d2: np.ndarray, d3: np.ndarray, s1: np.ndarray, s2: np.ndarray,
           s3: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`chain_rule3` for arrays whose d's may carry a trailing coordinate axis,
    shape (G, m), against s's of shape (G,)."""
    if np.ndim(d1) > np.ndim(s1):
        s1, s2, s3 = s1[:, None], s2[:, None], s3[:, None]
    return chain_rule3(d1, d2, d3, s1, s2, s3)
