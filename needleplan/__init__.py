"""needleplan: motion planning for planar 3-RRR parallel robots that guide surgical needles.

Units everywhere in the library: millimetres and radians (seconds for time).

>>> import needleplan as npl
>>> robot = npl.Robot.default()
>>> sol = npl.ik(robot, npl.Pose.from_deg(60, 60, 30))

Names are imported on first use, so that ``needleplan --help`` starts quickly; type checkers
and IDEs read the same names from the ``TYPE_CHECKING`` block below.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

if TYPE_CHECKING:
    from .batch import plan_many
    from .collision import PathObstacles, Polygon, Scene, SceneRules
    from .errors import (
        AssemblyError,
        CollisionError,
        DeadlineError,
        InfeasibleError,
        InputError,
        InsertionError,
        MarginError,
        NeedlePlanError,
        NoFeasibleModeError,
        PlanningFailedError,
        RobotFileError,
        SingularityError,
        UnreachableError,
        VerificationError,
        Violation,
    )
    from .io import (
        OutputSet,
        read_trajectory_csv,
        trajectory_message,
        write_csv,
        write_rosbag,
        write_trajectory_json,
    )
    from .kinematics import (
        MODES,
        Assembly,
        IKResult,
        JointState,
        Pose,
        PoseLike,
        fk,
        ik,
        jacobians,
        joint_angles,
        reach_margins,
        type2_index,
        velocity_conditioning,
    )
    from .motion import Motion, retime, stop
    from .needle import (
        Closest,
        Dwell,
        EntryCandidate,
        EntryChoice,
        InsertionResult,
        KeepOut,
        plan_insertion,
    )
    from .needle.session import SessionResult, SessionTarget, plan_session
    from .needle.session_file import SessionSpec, read_session
    from .path import Path
    from .plan_file import load_plan, save_plan
    from .planning import (
        Attempt,
        HalfPlaneGuard,
        NLPSize,
        PathCheck,
        Planner,
        PlanOptions,
        PlanResult,
        check_path,
        get_planner,
        plan,
    )
    from .plots.animation import render_animation
    from .robot import AssemblyConfig, CollisionModel, JointLimits, Needle, PlanningMargins, Robot
    from .samples import Samples
    from .timing import (
        Candidate,
        ExtraCoordinate,
        Generator,
        Limits,
        NoProposal,
        Proposal,
        Reparam,
        ReversedTrajectory,
        Scaling,
        TimeLaw,
        Timing,
        Trajectory,
        time_parameterize,
    )
    from .verification import Tolerances, VerificationReport, verify
    from .workspace_analysis import WorkspaceResult, orientation_workspace, workspace

# public name -> module that defines it (the same names as the block above)
_EXPORTS = {
    **dict.fromkeys(("PathObstacles", "Polygon", "Scene", "SceneRules"), "collision"),
    **dict.fromkeys(("AssemblyError", "CollisionError", "DeadlineError", "InfeasibleError", "InputError", "InsertionError", "MarginError",
                     "NeedlePlanError", "NoFeasibleModeError", "PlanningFailedError", "RobotFileError",
                     "SingularityError", "UnreachableError", "VerificationError", "Violation"), "errors"),
    "plan_many": "batch",
    **dict.fromkeys(("OutputSet", "read_trajectory_csv", "trajectory_message", "write_csv", "write_rosbag",
                     "write_trajectory_json"), "io"),
    "render_animation": "plots.animation",
    **dict.fromkeys(("MODES", "Assembly", "IKResult", "JointState", "Pose", "PoseLike", "fk", "ik", "jacobians", "joint_angles",
                     "reach_margins", "type2_index", "velocity_conditioning"), "kinematics"),
    **dict.fromkeys(("Closest", "Dwell", "EntryCandidate", "EntryChoice", "InsertionResult", "KeepOut",
                     "plan_insertion"), "needle"),
    **dict.fromkeys(("SessionResult", "SessionTarget", "plan_session"), "needle.session"),
    **dict.fromkeys(("SessionSpec", "read_session"), "needle.session_file"),
    "Path": "path",
    **dict.fromkeys(("Motion", "retime", "stop"), "motion"),
    **dict.fromkeys(("load_plan", "save_plan"), "plan_file"),
    **dict.fromkeys(("Attempt", "HalfPlaneGuard", "NLPSize", "PathCheck", "Planner", "PlanOptions", "PlanResult",
                     "check_path", "get_planner", "plan"), "planning"),
    **dict.fromkeys(("AssemblyConfig", "CollisionModel", "JointLimits", "Needle", "PlanningMargins", "Robot"), "robot"),
    "Samples": "samples",
    **dict.fromkeys(("Candidate", "ExtraCoordinate", "Generator", "Limits", "NoProposal", "Proposal", "Reparam",
                     "ReversedTrajectory", "Scaling", "TimeLaw", "Timing", "Trajectory", "time_parameterize"), "timing"),
    **dict.fromkeys(("Tolerances", "VerificationReport", "verify"), "verification"),
    **dict.fromkeys(("WorkspaceResult", "orientation_workspace", "workspace"), "workspace_analysis"),
}

__all__ = [
    "Assembly", "AssemblyConfig", "AssemblyError", "Attempt", "Candidate", "Closest", "CollisionError",
    "CollisionModel", "DeadlineError", "Dwell", "EntryCandidate", "EntryChoice", "PathObstacles", "Polygon", "Scene", "SceneRules",
    "SessionResult", "SessionSpec", "SessionTarget", "plan_session", "read_session",
    "ExtraCoordinate", "Generator", "HalfPlaneGuard", "IKResult", "InfeasibleError", "InputError",
    "InsertionError", "InsertionResult", "JointLimits", "JointState", "KeepOut", "Limits", "MODES", "MarginError",
    "Motion", "NLPSize", "Needle", "NeedlePlanError", "NoFeasibleModeError", "NoProposal", "OutputSet", "Path",
    "PathCheck", "PlanOptions", "PlanResult", "Planner", "PlanningFailedError", "PlanningMargins",
    "Pose", "PoseLike", "Proposal", "Reparam", "ReversedTrajectory", "Robot", "RobotFileError",
    "Samples", "Scaling", "SingularityError", "TimeLaw", "Timing", "Tolerances", "Trajectory",
    "UnreachableError", "VerificationError", "VerificationReport", "Violation", "WorkspaceResult",
    "check_path", "fk", "get_planner", "ik", "jacobians", "joint_angles", "load_plan", "orientation_workspace", "plan",
    "plan_insertion", "plan_many", "reach_margins", "read_trajectory_csv", "render_animation", "retime",
    "save_plan", "stop", "time_parameterize", "trajectory_message", "type2_index", "velocity_conditioning",
    "verify", "workspace", "write_csv", "write_rosbag", "write_trajectory_json",
]


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'needleplan' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
