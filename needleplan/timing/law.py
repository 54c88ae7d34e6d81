"""The time law: the timing parameter w as a function of time, in constant-jerk pieces.

Every generator (:mod:`~needleplan.timing.generators`) proposes a :class:`TimeLaw`; the
certify step (:mod:`~needleplan.timing.certification`) checks it and, where needed, runs it
slower with :meth:`TimeLaw.slowed`. Units: seconds and units of w (see
:mod:`~needleplan.timing.reparam`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pieces import piece_state


@dataclass(frozen=True)
class TimeLaw:
    """w(t) as consecutive constant-jerk pieces, from rest at w = 0 to rest at ``w_end``.

    Attributes
    ----------
    t0_s : ndarray, shape (P,)
        Start time of each piece, s; the first is 0.
    w0, v0, a0 : ndarray, shape (P,)
        w, its speed (1/s) and its acceleration (1/s**2) at the start of each piece.
    jerk : ndarray, shape (P,)
        The constant third derivative of w in each piece, 1/s**3.
    duration_s : float
        End time of the last piece, s.
    w_end : float
        Final value of w.
    """

    t0_s: np.ndarray
    w0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    jerk: np.ndarray
    duration_s: float
    w_end: float

    @classmethod
    def from_pieces(cls, dt_s: np.ndarray, w0: np.ndarray, v0: np.ndarray, a0: np.ndarray, jerk: np.ndarray,
                    w_end: float) -> TimeLaw:
        """The law of consecutive pieces of durations ``dt_s`` (P,) starting at t = 0."""
        dt = np.asarray(dt_s, dtype=float)
        return cls(np.concatenate([[0.0], np.cumsum(dt)[:-1]]), np.asarray(w0, dtype=float),
                   np.asarray(v0, dtype=float), np.asarray(a0, dtype=float), np.asarray(jerk, dtype=float),
                   float(np.sum(dt)), float(w_end))

    @classmethod
    def still(cls, w_end: float = 0.0) -> TimeLaw:
        """A law of no duration (start equals goal)."""
        z = np.zeros(1)
        return cls(z, z, z, z, z, 0.0, float(w_end))

    @property
    def piece_durations(self) -> np.ndarray:
        """Duration of each piece, s, shape (P,)."""
        return np.diff(np.append(self.t0_s, self.duration_s))

    def piece_index(self, t_s: np.ndarray) -> np.ndarray:
        """Index of the piece running at each time of ``t_s`` (clamped to the first and last)."""
        return np.clip(np.searchsorted(self.t0_s, t_s, side="right") - 1, 0, self.t0_s.size - 1)

    def evaluate(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """w and its first three time derivatives at times ``t_s`` (clamped to [0, duration]):
        the first piece's start state at or before 0 (rest at w = 0 for a law from rest),
        rest at ``w_end`` at or after the end; the jerk is 0 at both instants."""
        t = np.clip(np.asarray(t_s, dtype=float), 0.0, self.duration_s)
        k = self.piece_index(t)
        j = self.jerk[k]
        w, wd, wdd = piece_state(self.w0[k], self.v0[k], self.a0[k], j, t - self.t0_s[k])
        first, after = t <= 0.0, t >= self.duration_s
        w = np.clip(w, self.w0[0], self.w_end)
        w = np.where(after, self.w_end, np.where(first, self.w0[0], w))
        wd = np.where(after, 0.0, np.where(first, self.v0[0], wd))
        wdd = np.where(after, 0.0, np.where(first, self.a0[0], wdd))
        return w, wd, wdd, np.where(after | first, 0.0, j).astype(float)

    def slowed(self, factor: float) -> TimeLaw:
        """The same motion run ``factor`` (> 0; below 1: faster) times slower.

        Every time derivative of w of order n is divided by factor**n, so each joint's
        velocity, acceleration and jerk at a point of the path are too (the chain rule is
        homogeneous in time): limits exceeded by the ratios (rv, ra, rj) are met for
        ``factor >= max(rv, ra**(1/2), rj**(1/3))``.
        """
        c = float(factor)
        return TimeLaw(self.t0_s * c, self.w0, self.v0 / c, self.a0 / c ** 2, self.jerk / c ** 3,
                       self.duration_s * c, self.w_end)

    def min_speed(self) -> float:
        """Smallest speed of w over the law (each piece's speed is a quadratic in time)."""
        dt = self.piece_durations
        j, a, v = self.jerk, self.a0, self.v0
        with np.errstate(divide="ignore", invalid="ignore"):
            t_min = np.where(j != 0.0, -a / j, -1.0)
        inside = (t_min > 0.0) & (t_min < dt)
        v_min = np.where(inside, piece_state(self.w0, v, a, j, t_min)[1], np.inf)
        v_end = piece_state(self.w0, v, a, j, dt)[1]
        return float(min(np.min(v), np.min(v_end), np.min(v_min)))

    def joins_up(self, rtol: float = 1e-9, from_rest: bool = True) -> bool:
        """Whether the pieces join up (position, speed, acceleration) to ``rtol`` of their
        scale and the motion runs from rest at w = 0 (``from_rest``; else from its first
        piece's state) to rest at ``w_end``."""
        a, v, w = self.a0, self.v0, self.w0
        w_e, v_e, a_e = piece_state(w, v, a, self.jerk, self.piece_durations)
        sw = max(self.w_end - float(w[0]), 1e-12)
        sv = max(float(np.max(np.abs(v))), 1e-12)
        sa = max(float(np.max(np.abs(a))), 1e-12)
        # the start times are stored absolute, so each duration is known only to the
        # rounding of their sums: what changes in that time is rounding, not a gap (a long
        # motion with short jerk pieces)
        dt = float(self.t0_s.size * np.spacing(max(self.duration_s, 1.0)))
        tw = rtol * sw + 1e-12 + sv * dt
        tv = rtol * sv + 1e-12 + sa * dt
        ta = rtol * sa + 1e-12 + float(np.max(np.abs(self.jerk))) * dt
        finite = all(np.all(np.isfinite(x)) for x in (self.t0_s, w, v, a, self.jerk))
        start_ok = not from_rest or (abs(w[0]) <= tw and abs(v[0]) <= tv and abs(a[0]) <= ta)
        ok = (finite and start_ok
              and np.all(np.abs(w_e[:-1] - w[1:]) <= tw) and np.all(np.abs(v_e[:-1] - v[1:]) <= tv)
              and np.all(np.abs(a_e[:-1] - a[1:]) <= ta)
              and abs(w_e[-1] - self.w_end) <= tw and abs(v_e[-1]) <= tv and abs(a_e[-1]) <= ta)
        return bool(ok)
