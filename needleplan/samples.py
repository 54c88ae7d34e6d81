"""A trajectory sampled in time: the exchange format between timing, verify, io and plots."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class Samples:
    """Time samples of a platform and joint trajectory (mm, radians, seconds).

    Attributes
    ----------
    t_s : ndarray, shape (K,)
        Sample times, s, strictly increasing, first 0.
    poses : ndarray, shape (K, 3)
        Platform pose (x_mm, y_mm, phi_rad).
    theta_rad : ndarray, shape (K, 3)
        Active joint angles.
    dtheta_rad_s : ndarray, shape (K, 3) or None
        Joint velocities (None when the source did not give them).
    ddtheta_rad_s2 : ndarray, shape (K, 3) or None
        Joint accelerations.
    jerk_rad_s3 : ndarray, shape (K, 3) or None
        Joint jerks.
    extra : dict of str to ndarray, shape (K,)
        More columns (e.g. needle tip and phase), written after the standard ones.
    """

    t_s: np.ndarray
    poses: np.ndarray
    theta_rad: np.ndarray
    dtheta_rad_s: np.ndarray | None = None
    ddtheta_rad_s2: np.ndarray | None = None
    jerk_rad_s3: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        k = np.shape(self.t_s)
        if len(k) != 1 or k[0] < 1:
            raise InputError(f"t_s must have shape (K,) with K >= 1, got {k}")
        n = k[0]
        for name in ("poses", "theta_rad", "dtheta_rad_s", "ddtheta_rad_s2", "jerk_rad_s3"):
            v = getattr(self, name)
            if v is None:
                continue
            if np.shape(v) != (n, 3):
                raise InputError(f"{name} must have shape ({n}, 3), got {np.shape(v)}")
        for name, v in self.extra.items():
            if np.shape(v) != (n,):
                raise InputError(f"column {name} must have shape ({n},), got {np.shape(v)}")

    def __len__(self) -> int:
        return int(np.shape(self.t_s)[0])

    @property
    def duration_s(self) -> float:
        """Time of the last sample, s."""
        return float(self.t_s[-1])


#: Most samples :func:`sample_times` gives, so that a long, slow motion cannot fill memory:
#: a motion longer than ``(MAX_SAMPLES - 1) / rate_hz`` is sampled at the lower rate that
#: :func:`capped_rate` returns (docs/conventions.md, "Supported ranges").
MAX_SAMPLES = 100_000


def capped_rate(duration_s: float, rate_hz: float, max_samples: int = MAX_SAMPLES) -> float:
    """``rate_hz``, or the lower rate at which :func:`sample_times` gives at most
    ``max_samples`` samples over ``duration_s`` (one interval is kept for a shorter last
    step), Hz."""
    if duration_s * rate_hz <= max_samples - 2:
        return rate_hz
    return (max_samples - 2) / duration_s


def sample_times(duration_s: float, rate_hz: float) -> np.ndarray:
    """Times from 0 at ``rate_hz`` (at most :data:`MAX_SAMPLES` of them: see
    :func:`capped_rate`), the last exactly at ``duration_s``, shape (K,), s.

    A last step shorter than the sampling interval is kept (the end time is always a
    sample); one within 1e-9 of a whole step moves the last regular sample onto the end.
    """
    rate_hz = capped_rate(duration_s, rate_hz)
    n = int(np.floor(duration_s * rate_hz + 1e-9))
    t = np.arange(n + 1) / rate_hz
    if t[-1] < duration_s - 1e-12 or (t.size == 1 and duration_s > 0.0):
        return np.append(t, duration_s)
    t[-1] = duration_s
    return t
