"""Checks of single input values that name the key and the allowed range in their message.

Used by the robot description and the robot file so that both refuse a bad value with the
same words (:class:`~needleplan.errors.RobotFileError`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .errors import RobotFileError

Check = Callable[[str, Any], float]


def number(key: str, value: Any) -> float:
    """``value`` as a float (NaN and infinities included; an integer too large for a float
    becomes an infinity of its sign); RobotFileError naming ``key`` for a non-number."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise RobotFileError(key, f"expected a number, got {_show(value)}")
    try:
        return float(value)
    except OverflowError:                       # a TOML integer of hundreds of digits
        return math.inf if value > 0 else -math.inf


def in_range(key: str, value: Any, lo: float, hi: float, *, unit_scale: float = 1.0,
             allow: tuple[float, ...] = ()) -> float:
    """``value`` as a float in ``[lo, hi]`` (or one of ``allow``, e.g. an infinity).

    ``unit_scale`` converts the stored unit to the file's unit in the message (e.g. 180/pi
    for radians stored, degrees written). The message names ``key`` and the range.
    """
    v = number(key, value)
    if v in allow and isinstance(value, float | np.floating):
        return v
    if not lo <= v <= hi:                       # NaN fails too
        also = "".join(f" or {a:g}" for a in allow)
        raise RobotFileError(key, f"must be in [{lo * unit_scale:g}, {hi * unit_scale:g}]{also}, "
                                  f"got {_show(value, scale=unit_scale)}")
    return v


def per_leg(key: str, value: Any, check: Check) -> tuple[float, float, float]:
    """One number for all legs, or a list of three, each passed through ``check``."""
    if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str):
        if len(value) != 3:
            raise RobotFileError(key, f"expected one number or a list of 3, got {len(value)} values")
        a, b, c = (check(f"{key}[{i}]", v) for i, v in enumerate(value))
        return (a, b, c)
    v = check(key, value)
    return (v, v, v)


def points3(key: str, value: Any, coordinate_range: tuple[float, float], count: int = 3) -> Any:
    """``count`` points [x, y] with coordinates in ``coordinate_range``, as a tuple of tuples."""
    if not isinstance(value, Sequence | np.ndarray) or isinstance(value, str) or len(value) != count:
        raise RobotFileError(key, f"expected {count} points [[x, y], ...], got {_show(value)}")
    pts = []
    for i, p in enumerate(value):
        name = f"{key}[{i}]" if count > 1 else key
        if not isinstance(p, Sequence | np.ndarray) or isinstance(p, str) or len(p) != 2:
            raise RobotFileError(name, f"expected a point [x, y], got {_show(p)}")
        pts.append(tuple(in_range(f"{name}[{j}]", p[j], *coordinate_range) for j in range(2)))
    return tuple(pts)


def _show(value: Any, limit: int = 60, scale: float = 1.0) -> str:
    """A short repr (a 400-digit number or a deep array must not flood the message); a
    number in the message's unit (times ``scale``)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10 ** 18:
        sign = "a negative" if value < 0 else "an"
        return f"{sign} integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    if isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool):
        return f"{float(value) * scale:g}"
    try:
        text = repr(value)
    except (RecursionError, ValueError):
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."
