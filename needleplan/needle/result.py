"""What an insertion returns: its phases (approach, insert, dwell, retract), their samples,
the margins of the patient's rules and the closest approach (mm, radians, seconds)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..collision import PART_NAMES, Scene
from ..errors import InputError
from ..kinematics import Pose
from ..path import Path
from ..planning import HalfPlaneGuard, PlanResult
from ..robot import Robot
from ..samples import Samples, sample_times
from ..timing import ReversedTrajectory, Trajectory
from ..verification import VerificationReport
from .entry import EntryChoice
from .geometry import DEFAULT_CLEARANCE_MM, KeepOut, needle_direction, tip_position


@dataclass(frozen=True)
class Dwell:
    """Holding still at one pose (the needle at the target before it is retracted).

    Attributes
    ----------
    robot : Robot
    pose : ndarray, shape (3,)
    mode : str
    duration_s : float
    """

    robot: Robot
    pose: np.ndarray
    mode: str
    duration_s: float

    @property
    def path(self) -> Path:
        """The still path at the pose."""
        return Path(np.tile(np.asarray(self.pose, dtype=float), (4, 1)))

    def sample(self, t_s: Any) -> Samples:
        """Samples at times ``t_s``: the pose, its joint angles, zero derivatives."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        q = np.tile(np.asarray(self.pose, dtype=float), (t.size, 1))
        th = np.tile(kin.joint_angles(self.robot, self.pose, self.mode), (t.size, 1))
        z = np.zeros((t.size, 3))
        return Samples(t, q, th, z, z.copy(), z.copy())

    def sample_rate(self, rate_hz: float) -> Samples:
        """Samples at ``rate_hz`` from 0 to the end (last sample exactly at the end)."""
        return self.sample(sample_times(self.duration_s, rate_hz))


@dataclass(frozen=True)
class Closest:
    """Where the robot comes closest to breaking a rule of the scene.

    Attributes
    ----------
    part : str
        ``"leg 2 distal link"``, ``"needle holder"``, ...
    obstacle : str
        ``"the body"``, ``"keep-out circle 1 (...)"``.
    part_index, obstacle_index : int
    margin_mm : float
        How far the rule is kept (0: exactly on it).
    distance_mm : float
        Distance between the part's surface (its capsule or disc) and the obstacle.
    time_s : float
    phase : str
    pose : Pose
    part_point_mm, obstacle_point_mm : ndarray, shape (2,)
        The closest points (on the part's surface and on the obstacle).
    """

    part: str
    obstacle: str
    part_index: int
    obstacle_index: int
    margin_mm: float
    distance_mm: float
    time_s: float
    phase: str
    pose: Pose
    part_point_mm: np.ndarray
    obstacle_point_mm: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (mm, degrees, seconds)."""
        return {"part": self.part, "obstacle": self.obstacle, "margin_mm": self.margin_mm,
                "distance_mm": self.distance_mm, "time_s": self.time_s, "phase": self.phase,
                "pose": {"x_mm": self.pose.x_mm, "y_mm": self.pose.y_mm, "phi_deg": self.pose.phi_deg},
                "part_point_mm": [float(v) for v in self.part_point_mm],
                "obstacle_point_mm": [float(v) for v in self.obstacle_point_mm]}


@dataclass(frozen=True, eq=False)
class InsertionResult:
    """A verified insertion task (mm, radians, seconds).

    Attributes
    ----------
    robot : Robot
    start : Pose
    entry_mm, target_mm : ndarray, shape (2,)
        The entry (on the body's boundary when there is a body) and the target.
    direction : ndarray, shape (2,)
        Unit vector E -> T.
    depth_mm, standoff_mm : float
    mode : str
        Working mode of every phase.
    pre_pose, final_pose : Pose
    approach : PlanResult
        The planned approach motion.
    insertion : Trajectory
        The timed insertion.
    retraction : ReversedTrajectory or None
        The retraction (the insertion's time reverse), when requested.
    entry_choice : EntryChoice
        The chosen entry and its margins, and the runner-up region (stretches of skin only).
    max_line_error_mm, max_axis_error_mm : float
        Largest distance of the tip from the line and of the needle axis from E over the
        insertion, dwell and retraction samples (verification rate), mm; both <= 0.01 mm.
    max_tip_speed_mm_s : float
        Largest tip speed along the line during insertion/retraction, mm/s.
    min_reach_margin_mm : ndarray, shape (3,)
        Smallest reach margin of each leg over the whole task, mm.
    min_type2_index : float
        Smallest |type-2 index| over the whole task.
    min_clearance_mm : float
        Smallest distance of the needle shaft from a keep-out over the whole task, mm (+inf
        without keep-outs; a lower bound when above 50 mm).
    verification : VerificationReport
        The independent check of the whole trajectory sampled at ``verify_rate_hz`` (the
        scene's rules were checked too, :mod:`needleplan.verification.scene_checks`).
    verify_rate_hz : float
    plan_ms : float
        Wall time of :func:`plan_insertion`, ms.
    avoid : tuple of KeepOut or Polygon
        The keep-outs.
    clearance_mm : float
    skin : HalfPlaneGuard or None
        Without a body: the outside of the skin line, where the needle tip stayed during the
        approach; None with a body (its boundary is the skin).
    scene : Scene
    dwell : Dwell or None
        Holding at the target (``dwell_s`` > 0).
    rule_margins_mm : ndarray, shape (9, O)
        Smallest margin of each part's rule against each obstacle over the task (the shaft
        against the body: during the approach)
        (:data:`needleplan.collision.PART_NAMES`, :attr:`Scene.obstacles`; lower bounds
        above 50 mm), mm.
    closest : Closest or None
        The robot's closest approach to a rule: a link, the platform or the holder to the
        body or a keep-out, or the needle shaft to a keep-out (the shaft's way to the skin
        is not counted: it reaches it by design); None without obstacles.
    start_theta_rad : ndarray, shape (3,), or None
        Joint angles the task's continue by whole turns (a session's previous target).
    """

    robot: Robot
    start: Pose
    entry_mm: np.ndarray
    target_mm: np.ndarray
    direction: np.ndarray
    depth_mm: float
    standoff_mm: float
    mode: str
    pre_pose: Pose
    final_pose: Pose
    approach: PlanResult
    insertion: Trajectory
    retraction: ReversedTrajectory | None
    entry_choice: EntryChoice
    max_line_error_mm: float
    max_axis_error_mm: float
    max_tip_speed_mm_s: float
    min_reach_margin_mm: np.ndarray
    min_type2_index: float
    min_clearance_mm: float
    verification: VerificationReport
    verify_rate_hz: float
    plan_ms: float
    avoid: tuple[KeepOut | Any, ...] = ()
    clearance_mm: float = DEFAULT_CLEARANCE_MM
    skin: HalfPlaneGuard | None = None
    scene: Scene = field(default_factory=Scene)
    dwell: Dwell | None = None
    rule_margins_mm: np.ndarray = field(default_factory=lambda: np.zeros((len(PART_NAMES), 0)))
    closest: Closest | None = None
    start_theta_rad: np.ndarray | None = None
    _cache: dict[float, Samples] = field(default_factory=dict, repr=False)

    @property
    def phases(self) -> dict[str, Any]:
        """Phase name -> PlanResult (approach) or trajectory (insert, dwell, retract), in order."""
        out: dict[str, Any] = {"approach": self.approach, "insert": self.insertion}
        if self.dwell is not None:
            out["dwell"] = self.dwell
        if self.retraction is not None:
            out["retract"] = self.retraction
        return out

    @property
    def phase_durations_s(self) -> dict[str, float]:
        """Duration of each phase, s."""
        return {name: float(p.duration_s) for name, p in self.phases.items()}

    @property
    def phase_times_s(self) -> dict[str, tuple[float, float]]:
        """Start and end time of each phase from the start of the task, s."""
        out, t = {}, 0.0
        for name, d in self.phase_durations_s.items():
            out[name] = (t, t + d)
            t += d
        return out

    @property
    def duration_s(self) -> float:
        """Duration of the whole task, s."""
        return float(sum(self.phase_durations_s.values()))

    @property
    def goal(self) -> Pose:
        """Last pose: the pre-insertion pose after a retraction, else the final pose."""
        return self.pre_pose if self.retraction is not None else self.final_pose

    @property
    def direction_rad(self) -> float:
        """Needle direction in the base frame, rad."""
        return float(math.atan2(self.direction[1], self.direction[0]))

    def samples(self, rate_hz: float) -> Samples:
        """The whole task sampled at ``rate_hz`` (see :func:`concatenate_phases`)."""
        key = float(rate_hz)
        s = self._cache.get(key)
        if s is None:
            s = concatenate_phases(self.robot, list(self.phases.items()), rate_hz, self.start_theta_rad)
            self._cache[key] = s
        return s

    def sample_rate(self, rate_hz: float) -> Samples:
        """Same as :meth:`samples` (lets :func:`needleplan.io.write_csv` sample a result)."""
        return self.samples(rate_hz)

    def phase_list(self) -> list[dict[str, Any]]:
        """``[{"name", "start_s", "end_s"}, ...]``: the phases in order (JSON-ready)."""
        return [{"name": n, "start_s": a, "end_s": b} for n, (a, b) in self.phase_times_s.items()]


def concatenate_phases(robot: Robot, phases: Sequence[tuple[str, Any]], rate_hz: float,
                       start_theta_rad: np.ndarray | None = None) -> Samples:
    """Sample each phase at ``rate_hz`` from its own start and join them in time.

    Every phase starts and ends at rest, so at a junction the end of one phase and the
    start of the next are the same state; the junction sample is kept once and belongs to
    the phase that ends there (the first sample is the first phase's). Joint angles of a
    later phase are shifted by whole turns to continue the earlier one (and the first by
    whole turns towards ``start_theta_rad`` when given). Extra columns: ``tip_x_mm``,
    ``tip_y_mm``, ``needle_deg`` (needle direction in the base frame, ``phi_deg + axis_deg``)
    and ``phase``.
    """
    if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
    parts: list[Samples] = []
    names: list[str] = []
    offset = 0.0
    for k, (name, p) in enumerate(phases):
        s = p.sample_rate(rate_hz)
        sl = slice(0 if k == 0 else 1, None)
        theta = s.theta_rad[sl]
        prev = parts[-1].theta_rad[-1] if parts else start_theta_rad
        if prev is not None:
            theta = theta + 2 * np.pi * np.round((np.asarray(prev) - s.theta_rad[0]) / (2 * np.pi))
        assert s.dtheta_rad_s is not None and s.ddtheta_rad_s2 is not None and s.jerk_rad_s3 is not None
        parts.append(Samples(s.t_s[sl] + offset, s.poses[sl], theta, s.dtheta_rad_s[sl], s.ddtheta_rad_s2[sl],
                             s.jerk_rad_s3[sl]))
        names += [name] * (len(s) - sl.start)
        offset += float(s.t_s[-1])
    poses = np.concatenate([p.poses for p in parts])
    tip = tip_position(robot, poses)
    extra = {"tip_x_mm": tip[:, 0], "tip_y_mm": tip[:, 1],
             "needle_deg": np.degrees(needle_direction(robot, poses)), "phase": np.array(names, dtype=str)}

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(p, attr) for p in parts])

    return Samples(cat("t_s"), poses, cat("theta_rad"), cat("dtheta_rad_s"), cat("ddtheta_rad_s2"),
                   cat("jerk_rad_s3"), extra)
