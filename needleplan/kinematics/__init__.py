"""Kinematics of the planar 3-RRR robot: IK, FK (all assembly modes), Jacobians, margins,
the type-2 index and velocity conditioning.

Units: millimetres and radians. Poses are ``(x_mm, y_mm, phi_rad)``; arrays of poses have
shape ``(..., 3)``. Leg axes come last but one: per-leg arrays have shape ``(N, 3)``.

* :mod:`.poses`: poses and working modes;
* :mod:`.formulas`: the scalar formulas written once for numpy and CasADi (``platform_point``,
  ``elbow_cosine``, ``proximal_direction``, ``reach_terms``, ``type2_determinant``, the joint
  angle's derivatives along a curve): the numpy functions and the NLPs' constraints are built
  from them, so the two cannot drift apart;
* :mod:`.inverse`: inverse kinematics, reach margins, joint angles;
* :mod:`.differential`: Jacobians, joint rates and their derivatives along a curve, the
  type-2 index;
* :mod:`.forward`: forward kinematics, every assembly mode.

Every public name of these modules is importable from ``needleplan.kinematics``.
"""

from __future__ import annotations

from .differential import (
    jacobians,
    joint_path_derivatives,
    joint_velocities,
    type2_index,
    type2_index_from_points,
    type2_indices,
    velocity_conditioning,
    working_mode_of,
)
from .formulas import (
    NUMPY,
    cross2,
    elbow_cosine,
    platform_point,
    platform_point_derivatives,
    proximal_angle_derivatives,
    proximal_direction,
    reach_margin,
    reach_radii,
    reach_terms,
    rotation_terms,
    type2_determinant,
)
from .forward import Assembly, closure_gaps, fk
from .inverse import (
    IKResult,
    elbow_points,
    ik,
    joint_angles,
    joint_angles_from_points,
    leg_ik,
    legs,
    platform_points,
    reach_margins,
    unreachable_legs,
)
from .poses import MODES, JointState, Pose, PoseLike, as_pose, as_poses, parse_mode

__all__ = [
    "MODES", "NUMPY", "Assembly", "IKResult", "JointState", "Pose", "PoseLike", "as_pose", "as_poses", "closure_gaps", "cross2", "elbow_cosine",
    "elbow_points", "fk", "ik", "jacobians", "joint_angles", "joint_angles_from_points", "joint_path_derivatives",
    "joint_velocities", "leg_ik", "legs", "parse_mode", "platform_point", "platform_point_derivatives", "platform_points",
    "proximal_angle_derivatives", "proximal_direction",
    "reach_margin", "reach_margins", "reach_radii", "reach_terms", "rotation_terms", "type2_determinant", "type2_index",
    "type2_index_from_points", "type2_indices", "unreachable_legs", "velocity_conditioning", "working_mode_of",
]
