"""A timed motion along a path: poses and continuous joint states at any time.

:class:`Trajectory` composes the path u -> pose, the timing parameter w(u) and the time law
w(t). Joint angles are continuous in time and start at the trajectory's start angles, turns
included (a joint that has turned past 180 deg keeps counting: 200 deg, not -160 deg).
Units: millimetres, radians, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from .. import kinematics as kin
from ..errors import InputError
from ..path import Path
from ..robot import Robot
from ..samples import Samples, sample_times
from .law import TimeLaw
from .pieces import chain3
from .reparam import Reparam

#: Samples per knot span that count the joints' turns up to the end (no joint turns half a
#: turn within one: the path keeps its margins).
END_SAMPLES_PER_SPAN = 64


@dataclass(frozen=True)
class Trajectory:
    """A timed platform and joint trajectory that follows ``path`` exactly.

    Attributes
    ----------
    robot : Robot
    path : Path
    mode : str
        Working mode kept throughout.
    reparam : Reparam
        w(u), the timing parameter along the path.
    law : TimeLaw
        w(t).
    start_theta_rad : ndarray, shape (3,), or None
        Continuous joint angles at t = 0, turns included (e.g. the encoders'); the samples
        at t = 0 carry exactly these. None: the start's angles in (-pi, pi].
    """

    robot: Robot
    path: Path
    mode: str
    reparam: Reparam
    law: TimeLaw
    start_theta_rad: np.ndarray | None = field(default=None)

    @property
    def duration_s(self) -> float:
        """Duration, s."""
        return self.law.duration_s

    @cached_property
    def _start_angles(self) -> tuple[np.ndarray, np.ndarray]:
        """(joint angles of the pose at t = 0 from IK, in (-pi, pi]; the continuous angles
        at t = 0), each (3,)."""
        u0 = self.parameter(np.zeros(1))[0]
        base = kin.joint_angles(self.robot, self.path.evaluate(u0)[0], self.mode)
        if self.start_theta_rad is None:
            return base, base
        start = np.asarray(self.start_theta_rad, dtype=float).copy()
        off = np.remainder(start - base + np.pi, 2 * np.pi) - np.pi
        if start.shape != (3,) or not np.all(np.isfinite(start)) or float(np.max(np.abs(off))) > 1e-6:
            raise InputError(f"start_theta_rad {np.degrees(start).tolist()} deg are not the joint angles of the "
                             f"trajectory's start in mode {self.mode} ({np.degrees(base).tolist()} deg, up to turns)")
        return base, start

    @property
    def theta0_rad(self) -> np.ndarray:
        """Joint angles at t = 0, shape (3,), rad (continuous, turns included)."""
        return self._start_angles[1].copy()

    @cached_property
    def end_theta_rad(self) -> np.ndarray:
        """Joint angles at the end, shape (3,), rad (continuous: counted along the motion)."""
        n = END_SAMPLES_PER_SPAN * max(self.path.spans, 1)
        return self.sample(np.linspace(0.0, self.duration_s, n + 1)).theta_rad[-1]

    def with_start_theta(self, theta_rad: np.ndarray) -> Trajectory:
        """The same motion with its joint angles counted from ``theta_rad`` (3,) (only
        whole turns change)."""
        return replace(self, start_theta_rad=np.asarray(theta_rad, dtype=float).copy())

    def slowed(self, factor: float) -> Trajectory:
        """The same path run ``factor`` (>= 1) times slower (see :meth:`TimeLaw.slowed`)."""
        return replace(self, law=self.law.slowed(factor))

    def parameter(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Path parameter u and its first three time derivatives at times ``t_s``, each (K,)."""
        w, wd, wdd, wddd = self.law.evaluate(t_s)
        u, uw, uww, uwww = self.reparam.invert(w)
        return (u, *chain3(uw, uww, uwww, wd, wdd, wddd))

    def sample(self, t_s: np.ndarray) -> Samples:
        """Poses, joint angles, velocities, accelerations and jerks at times ``t_s``.

        Parameters
        ----------
        t_s : array_like, shape (K,), s
            Clamped to [0, duration]; increasing, for the joint angles to be continuous.

        Returns
        -------
        Samples (radians; joint angles continuous from :attr:`theta0_rad`).
        """
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        u, ud, udd, uddd = self.parameter(t)
        q, q1, q2, q3 = self.path.evaluate_all(u)
        theta, d1, d2, d3 = kin.joint_path_derivatives(self.robot, q, q1, q2, q3, self.mode)
        vel, acc, jerk = chain3(d1, d2, d3, ud, udd, uddd)
        return Samples(t, q, self.continuous(theta, t), vel, acc, jerk)

    def continuous(self, theta_rad: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        """IK joint angles (K, 3) at increasing times ``t_s`` (K,) as continuous angles:
        unwrapped from the angles at t = 0, offset to :attr:`theta0_rad` (whole turns, and
        for given start angles their difference from the IK's, below 1e-6 rad), and exactly
        :attr:`theta0_rad` at t = 0."""
        if theta_rad.shape[0] == 0:
            return theta_rad
        base, start = self._start_angles
        out = np.unwrap(np.vstack([base, theta_rad]), axis=0)[1:] + (start - base)
        out[np.asarray(t_s) <= 0.0] = start
        return out

    def sample_rate(self, rate_hz: float) -> Samples:
        """Samples at ``rate_hz`` from t = 0, the last sample exactly at the end time."""
        return self.sample(sample_times(self.duration_s, rate_hz))


@dataclass(frozen=True)
class ReversedTrajectory:
    """The time reverse of a rest-to-rest trajectory: the pose at t is the forward pose at
    ``T - t``; velocities and jerks change sign, accelerations do not. Symmetric limits
    hold for it when they hold for the forward one.

    Attributes
    ----------
    forward : Trajectory
    """

    forward: Trajectory

    @property
    def duration_s(self) -> float:
        """Duration, s."""
        return self.forward.duration_s

    @property
    def mode(self) -> str:
        """Working mode kept throughout."""
        return self.forward.mode

    @property
    def path(self) -> Path:
        """The forward path reversed (same curve, parameter ``spans - u``)."""
        return Path(self.forward.path.control_points[::-1])

    def sample(self, t_s: np.ndarray) -> Samples:
        """Samples at times ``t_s`` (see :meth:`Trajectory.sample`)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        f = self.forward.sample(self.duration_s - t)
        assert f.dtheta_rad_s is not None and f.ddtheta_rad_s2 is not None and f.jerk_rad_s3 is not None
        return Samples(t, f.poses, f.theta_rad, -f.dtheta_rad_s, f.ddtheta_rad_s2, -f.jerk_rad_s3)

    def sample_rate(self, rate_hz: float) -> Samples:
        """Samples at ``rate_hz`` from t = 0, the last sample exactly at the end time."""
        return self.sample(sample_times(self.duration_s, rate_hz))

    def parameter(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """u = spans - u_f(T - t) and its first three time derivatives."""
        u, ud, udd, uddd = self.forward.parameter(self.duration_s - np.asarray(t_s, dtype=float))
        return self.forward.path.spans - u, ud, -udd, uddd
