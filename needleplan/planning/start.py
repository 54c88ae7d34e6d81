"""Where a motion starts: a pose, or the joint angles the robot's encoders report.

A pose start is planned from its joint angles in (-180, 180] deg. A joint start
(:class:`~needleplan.kinematics.JointState`) fixes more: the trajectory's first joint
angles are exactly the given ones, turns included, and its pose comes from forward
kinematics in the robot's working mode on its type-2 side (``robot.assembly``). When
several assemblies qualify, ``JointState.near`` picks the nearest; none or still several is
an :class:`~needleplan.errors.AssemblyError` that lists the candidates. Units: mm, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import kinematics as kin
from ..errors import AssemblyError, InputError, Violation
from ..kinematics import Assembly, JointState
from ..robot import Robot

#: Joint angles from forward kinematics match the encoders to this, rad (its polish closes
#: the loops to 1e-7 mm, far below it).
FK_MATCH_RAD = 1e-6
#: Two assemblies within this of each other (mm; rotation as platform-point travel) are
#: one for ``near``: picking between them would be a guess.
NEAR_TIE_MM = 1.0


@dataclass(frozen=True)
class Start:
    """A resolved start.

    Attributes
    ----------
    pose : ndarray, shape (3,)
        (x_mm, y_mm, phi_rad).
    theta_rad : ndarray, shape (3,), or None
        Continuous joint angles at the start (None: a pose start, angles in (-pi, pi]).
    mode : str or None
        The working mode a joint start was resolved in (None for a pose start).
    type2_index : float
        The start's type-2 index in ``mode`` (NaN for a pose start).
    """

    pose: np.ndarray
    theta_rad: np.ndarray | None = None
    mode: str | None = None
    type2_index: float = math.nan


def describe(a: Assembly) -> str:
    """``(x, y, phi deg) in +++ (type-2 index +2.455)`` for messages."""
    p = a.pose
    return f"({p.x_mm:.3f}, {p.y_mm:.3f}, {p.phi_deg:.3f} deg) in {a.mode} (type-2 index {a.type2_index:+.4f})"


def resolve_joint_start(robot: Robot, state: JointState, mode: str, type2_sign: float) -> Start:
    """The pose of joint angles in ``mode`` on the ``type2_sign`` side of the type-2
    singularity (see the module docstring).

    Raises
    ------
    AssemblyError
        No assembly closes (naming the leg that fails and by how much), or none in
        ``mode`` on that side, or several and ``near`` does not pick one; the message lists
        every assembly found.
    """
    theta = state.as_array()
    found = kin.fk(robot, theta)
    deg = ", ".join(f"{math.degrees(t):.6g}" for t in theta)
    side = "+" if type2_sign > 0 else "-"
    if not found:
        _, gaps = kin.closure_gaps(robot, theta)
        leg = int(np.argmax(np.abs(gaps)))
        g = float(gaps[leg])
        how = "beyond" if g > 0 else "short of"
        msg = (f"joint angles ({deg}) deg admit no assembly: at best, leg {leg + 1}'s platform joint is "
               f"{abs(g):.3f} mm {how} its distal length {robot.l2[leg]:g} mm from its elbow")
        raise AssemblyError(msg, (Violation("closure", msg, leg + 1, abs(g), "mm"),))
    ok = [a for a in found if a.mode == mode and a.type2_index * type2_sign > 0]
    listing = "; ".join(f"{k + 1}: {describe(a)}" for k, a in enumerate(found))
    if not ok:
        raise AssemblyError(f"joint angles ({deg}) deg have no assembly in working mode {mode} on the {side} "
                            f"side of the type-2 singularity; assemblies: {listing}")
    if len(ok) > 1:
        if state.near is None:
            raise AssemblyError(f"joint angles ({deg}) deg have {len(ok)} assemblies in working mode {mode} on the "
                                f"{side} side: {'; '.join(describe(a) for a in ok)}; say which with near "
                                f"(--near X,Y,PHI)")
        rho = robot.platform_rho_mm
        want = state.near.as_array()

        def dist(a: Assembly) -> float:
            d = a.pose.as_array() - want
            return float(math.hypot(d[0], d[1]) + rho * abs(math.remainder(d[2], 2 * math.pi)))

        ok.sort(key=dist)
        if dist(ok[1]) - dist(ok[0]) < NEAR_TIE_MM:
            raise AssemblyError(f"joint angles ({deg}) deg: near {_fmt(want)} does not pick one of "
                                f"{'; '.join(describe(a) for a in ok)}")
    a = ok[0]
    pose = a.pose.as_array()
    check = kin.joint_angles(robot, pose, mode)
    off = np.remainder(check - theta + np.pi, 2 * np.pi) - np.pi
    if float(np.max(np.abs(off))) > FK_MATCH_RAD:       # pragma: no cover - fk polishes far below this
        raise AssemblyError(f"joint angles ({deg}) deg: forward kinematics does not reproduce them "
                            f"(off by {math.degrees(float(np.max(np.abs(off)))):.3g} deg)")
    return Start(pose, theta.copy(), mode, a.type2_index)


def resolve_start(robot: Robot, start: Any, mode: str | None) -> Start:
    """A pose (or (x_mm, y_mm, phi_rad)) or a :class:`JointState`, resolved.

    ``mode``: the working mode planned in; a joint start needs one (None means the robot's).

    Raises
    ------
    InputError
        Malformed start; a joint start with ``mode="auto"``.
    AssemblyError
        See :func:`resolve_joint_start`.
    """
    if isinstance(start, JointState):
        if mode == "auto":
            raise InputError("a joint start fixes the working mode (the robot is in one): give a mode, "
                             "or none for the robot's own, not auto")
        m = robot.assembly.working_mode if mode is None else mode
        kin.parse_mode(m)
        sign = robot.assembly.type2_sign if m == robot.assembly.working_mode else _any_side(robot, start, m)
        return resolve_joint_start(robot, start, m, sign)
    return Start(kin.as_pose(start, "start"))


def _any_side(robot: Robot, state: JointState, mode: str) -> float:
    """The type-2 side of a joint start in a mode other than the robot's own: the side of its
    one assembly there (several: the robot's side, for ``near`` to pick among)."""
    sides = {math.copysign(1.0, a.type2_index) for a in kin.fk(robot, state.as_array()) if a.mode == mode}
    return sides.pop() if len(sides) == 1 else robot.assembly.type2_sign


def _fmt(q: np.ndarray) -> str:
    return f"({q[0]:.3f}, {q[1]:.3f}, {math.degrees(q[2]):.3f} deg)"
