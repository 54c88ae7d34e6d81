"""Why a pose cannot be a motion's end, and in which working modes it can: the refusals
shared by the planner and the needle tasks (before any optimisation).

Every check returns :class:`~needleplan.errors.Violation` records (constraint, leg, amount,
unit); :func:`pose_refusal` and :func:`mode_refusal` turn them into the one exception
class each kind of refusal has. Units: millimetres and radians (messages in degrees).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..errors import (
    InfeasibleError,
    MarginError,
    NoFeasibleModeError,
    SingularityError,
    UnreachableError,
    Violation,
)
from ..kinematics import MODES
from ..robot import Robot

#: An end pose must clear its margins by this much: the dense path check certifies every point
#: between samples with a Lipschitz bound, which cannot certify a path that leaves a pose
#: lying exactly on a margin (a motion along the boundary would dip by rounding).
END_SLACK_MM = 0.01
END_SLACK_TYPE2 = 1e-4
#: A start inside its margins is planned out of them only when it is at least this far from
#: the hard limit (the edge of reach, the singularity): nearer, a motion could not be certified.
RECOVER_MIN_MM = 2 * END_SLACK_MM
RECOVER_MIN_TYPE2 = 2 * END_SLACK_TYPE2


def fmt_pose(q: np.ndarray) -> str:
    """``(x, y, phi deg)`` of a pose (mm, mm, rad) for messages."""
    return f"({q[0]:.6g}, {q[1]:.6g}, {math.degrees(q[2]):.6g} deg)"


def normalise_ends(start: Any, goal: Any) -> tuple[np.ndarray, np.ndarray]:
    """Start rotation into (-pi, pi]; goal rotation to its equivalent nearest the start, so
    the platform turns the short way (poses that differ by whole turns are the same pose).

    Raises
    ------
    InputError
        Malformed poses.
    """
    s = kin.as_pose(start, "start").copy()
    g = kin.as_pose(goal, "goal").copy()
    s[2] = math.remainder(s[2], 2 * math.pi)
    if s[2] <= -math.pi:
        s[2] = math.pi
    g[2] = s[2] + math.remainder(g[2] - s[2], 2 * math.pi)
    return s, g


def pose_violations(robot: Robot, q: np.ndarray, what: str, *, recover: bool = False) -> list[Violation]:
    """The mode-independent reasons a pose cannot end a motion: a leg out of reach (then
    nothing else), or a reach margin below the robot's (or within ``END_SLACK_MM`` of it).

    ``recover``: the pose is a start that may lie inside its reach margin (it is planned
    out, see :mod:`.recovery`); only a margin within ``RECOVER_MIN_MM`` of the edge of
    reach is refused then."""
    out: list[Violation] = []
    for leg, kind, by in kin.unreachable_legs(robot, q):
        out.append(Violation("reach", f"{what} {fmt_pose(q)}: leg {leg} cannot reach, {kind} by {by:.3f} mm",
                             leg, by, "mm"))
    if out:
        return out
    need = robot.planning.reach_margin_mm
    margins = kin.reach_margins(robot, q)
    for i in range(3):
        if recover and margins[i] >= min(need + END_SLACK_MM, RECOVER_MIN_MM):
            continue
        if recover:
            out.append(Violation(
                "reach_margin",
                f"{what} {fmt_pose(q)}: leg {i + 1} is {margins[i]:.4f} mm from the edge of its reach, too close "
                f"to plan a way out (at least {RECOVER_MIN_MM:g} mm)", i + 1, float(RECOVER_MIN_MM - margins[i]), "mm"))
        elif margins[i] < need:
            out.append(Violation(
                "reach_margin",
                f"{what} {fmt_pose(q)}: leg {i + 1} reach margin {margins[i]:.3f} mm is below "
                f"{need:g} mm (short by {need - margins[i]:.3f} mm): too near the edge of its reach",
                i + 1, float(need - margins[i]), "mm"))
        elif margins[i] < need + END_SLACK_MM:
            out.append(Violation(
                "reach_margin",
                f"{what} {fmt_pose(q)}: leg {i + 1} reach margin {margins[i]:.4f} mm is within "
                f"{END_SLACK_MM:g} mm of its {need:g} mm margin: too close to certify a motion from it "
                f"(move it {need + END_SLACK_MM - margins[i]:.4f} mm further in)",
                i + 1, float(need + END_SLACK_MM - margins[i]), "mm"))
    return out


def continuous_angles(robot: Robot, q: np.ndarray, mode: str, theta_ref: np.ndarray | None) -> np.ndarray:
    """Joint angles of pose ``q`` in ``mode`` as continuous angles, shape (3,): the
    equivalent nearest ``theta_ref`` (3,) when given (a motion from there that turns no
    limited joint by half a turn or more), else in (-pi, pi]."""
    th = kin.joint_angles(robot, q, mode)
    if theta_ref is None:
        return th
    ref = np.asarray(theta_ref, dtype=float)
    return ref + np.remainder(th - ref + np.pi, 2 * np.pi) - np.pi


def mode_violations(robot: Robot, q: np.ndarray, what: str, mode: str, type2_index: float, *,
                    theta_ref: np.ndarray | None = None, recover: bool = False,
                    side: float | None = None) -> list[Violation]:
    """The mode-dependent reasons a pose (that passed :func:`pose_violations`) cannot end a
    motion in ``mode``: the type-2 bound, the side of the type-2 singularity and the joint
    ranges.

    ``type2_index``: the pose's index in ``mode``. ``theta_ref``: continuous joint angles the
    pose's are counted from (:func:`continuous_angles`; the start's own for the start).
    ``recover``: a start that may lie inside its type-2 margin (refused only within
    ``RECOVER_MIN_TYPE2`` of the singularity). ``side``: the sign the index must have (the
    robot's assembly side, in its own working mode)."""
    out: list[Violation] = []
    idx = float(type2_index)
    tmin = robot.planning.type2_min
    if side is not None and idx * side <= 0.0:
        have, want = ("+" if idx > 0 else "-"), ("+" if side > 0 else "-")
        out.append(Violation(
            "type2_side",
            f"{what} {fmt_pose(q)}: type-2 index {idx:+.4f} in working mode {mode} is on the {have} side of the "
            f"type-2 singularity, but the robot is assembled on the {want} side ([assembly] type2_sign)",
            None, abs(idx), ""))
    elif recover and abs(idx) >= min(tmin + END_SLACK_TYPE2, RECOVER_MIN_TYPE2):
        pass
    elif abs(idx) < tmin + END_SLACK_TYPE2:
        out.append(Violation(
            "type2",
            f"{what} {fmt_pose(q)}: type-2 index {idx:+.4f} in working mode {mode} is below "
            f"{tmin:g} in size (short by {tmin - abs(idx):.4f}): too near a parallel singularity"
            if abs(idx) < tmin else
            f"{what} {fmt_pose(q)}: type-2 index {idx:+.6f} in working mode {mode} is within "
            f"{END_SLACK_TYPE2:g} of its bound {tmin:g}: too close to certify a motion from it",
            None, tmin + END_SLACK_TYPE2 - abs(idx), ""))
    lim = robot.limits
    if lim.has_position_limits:
        lo, hi = lim.position_bounds()
        th = continuous_angles(robot, q, mode, theta_ref)
        for i in range(3):
            over = max(lo[i] - th[i], th[i] - hi[i])
            if over > 0:
                out.append(Violation(
                    "joint_position",
                    f"{what} {fmt_pose(q)}: joint {i + 1} at {math.degrees(th[i]):.3f} deg in mode {mode} is "
                    f"outside [{math.degrees(lo[i]):g}, {math.degrees(hi[i]):g}] deg by {math.degrees(over):.3f} deg",
                    i + 1, math.degrees(over), "deg"))
    return out


def pose_refusal(violations: Sequence[Violation]) -> InfeasibleError:
    """The refusal of a pose's :func:`pose_violations`: UnreachableError when a leg cannot
    reach, else MarginError."""
    cls = UnreachableError if violations[0].constraint == "reach" else MarginError
    return cls("; ".join(v.message for v in violations), tuple(violations))


def opposite_sides_message(mode: str, i0: float, i1: float, first: str = "the start",
                           second: str = "the goal") -> str:
    """The sentence for two poses on opposite sides of a type-2 singularity in ``mode``."""
    return (f"{first[4:] if first.startswith('the ') else first} and {second[4:] if second.startswith('the ') else second}"
            f" are on opposite sides of a type-2 singularity in working mode {mode} (type-2 index {i0:+.4f} at "
            f"{first}, {i1:+.4f} at {second}): no continuous motion exists between them in this mode.")


@dataclass(frozen=True)
class ModeSide:
    """A working mode and the side of the type-2 singularity a pose lies on in it.

    Attributes
    ----------
    mode : str
    sign : float
        +1 or -1: the sign of the type-2 index, which every motion from the pose keeps.
    index : float
        The pose's type-2 index in ``mode``.
    """

    mode: str
    sign: float
    index: float


@dataclass(frozen=True)
class EndsDiagnosis:
    """Which working modes serve a motion between two poses, and why the others do not.

    Attributes
    ----------
    feasible : tuple of ModeSide
        Modes in which both ends are feasible on one side of every type-2 singularity (the
        start's side).
    why : dict of str to tuple of Violation
        Every reason for every other mode (the first is the one summaries give).
    ends : (str, str)
        What the messages call the two poses.
    """

    feasible: tuple[ModeSide, ...]
    why: dict[str, tuple[Violation, ...]]
    ends: tuple[str, str] = ("start", "goal")

    @property
    def modes(self) -> list[str]:
        """The feasible modes' names."""
        return [m.mode for m in self.feasible]

    def side(self, mode: str) -> ModeSide | None:
        """The start's side in ``mode`` when it is feasible."""
        return next((m for m in self.feasible if m.mode == mode), None)


def diagnose_ends(robot: Robot, start: np.ndarray, goal: np.ndarray, modes: Sequence[str] = MODES,
                  what: tuple[str, str] = ("start", "goal"), *, start_theta: np.ndarray | None = None,
                  recover: bool = False, sides: dict[str, float] | None = None) -> EndsDiagnosis:
    """The modes of ``modes`` in which both ends are feasible on the same side of every type-2
    singularity, for ends that passed :func:`pose_violations` (one IK for all modes).

    ``start_theta``: the start's continuous joint angles (a joint start), against which the
    joint ranges are checked (default: the start's angles in (-pi, pi]). ``recover``: the
    start may lie inside its type-2 margin. ``sides``: the type-2 side required in a mode
    (the robot's assembly side in its own working mode)."""
    idx = kin.type2_indices(robot, np.stack([start, goal]), list(modes))          # (2, M)
    ok: list[ModeSide] = []
    why: dict[str, tuple[Violation, ...]] = {}
    for k, mode in enumerate(modes):
        i0, i1 = float(idx[0, k]), float(idx[1, k])
        th0 = continuous_angles(robot, start, mode, start_theta)
        want = None if sides is None else sides.get(mode)
        v = (mode_violations(robot, start, what[0], mode, i0, theta_ref=th0, recover=recover, side=want)
             + mode_violations(robot, goal, what[1], mode, i1, theta_ref=th0))
        if v:
            why[mode] = tuple(v)
        elif i0 * i1 < 0:
            # both indices as the amounts (signed): what SingularityError.opposite_sides carries
            msg = opposite_sides_message(mode, i0, i1, f"the {what[0]}", f"the {what[1]}")
            why[mode] = (Violation("type2_side", msg, None, i0, ""),
                         Violation("type2_side", f"type-2 index {i1:+.4f} at the {what[1]}", None, i1, ""))
        else:
            ok.append(ModeSide(mode, float(np.sign(i0)), i0))
    return EndsDiagnosis(tuple(ok), why, what)


def mode_refusal(diag: EndsDiagnosis, mode: str | None, hint_modes: Sequence[str]) -> InfeasibleError:
    """The refusal when ``mode`` (None: every mode) is not feasible for the ends.

    A given mode: SingularityError (opposite sides) or MarginError, with a hint naming
    ``hint_modes``, the modes in which the ends are feasible. No mode: NoFeasibleModeError
    listing every mode's reason.
    """
    hint = (f" Working modes in which both ends are feasible: {', '.join(hint_modes)}." if hint_modes
            else " No working mode has both ends feasible.")
    if mode is not None:
        v = diag.why[mode]
        if v[0].constraint == "type2_side" and len(v) == 2 and v[1].constraint == "type2_side":
            return SingularityError.opposite_sides(v[0].message + hint, v[0].amount, v[1].amount, diag.ends)
        if v[0].constraint == "type2_side":
            return SingularityError(v[0].message.rstrip(".") + "." + hint, v)
        return MarginError("; ".join(x.message for x in v) + "." + hint, v)
    msg = f"no working mode is feasible at both {diag.ends[0]} and {diag.ends[1]}: " + "; ".join(f"{m}: {r[0].message}" for m, r in diag.why.items())
    return NoFeasibleModeError(msg, tuple(Violation(r[0].constraint, f"{m}: {r[0].message}", r[0].leg, r[0].amount,
                                                    r[0].unit) for m, r in diag.why.items()))
