"""needleplan: motion planning for planar 3-RRR parallel robots that guide surgical needles.

Units everywhere in the library: millimetres and radians (seconds for time).

>>> import needleplan as npl
>>> robot = npl.Robot.default()
>>> sol = npl.ik(robot, npl.Pose.from_deg(60, 60, 30))

Attributes are imported lazily so that ``needleplan --help`` starts instantly.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS = {
    "Robot": "robot", "JointLimits": "robot", "PlanningMargins": "robot", "Needle": "robot",
    "Pose": "kinematics", "ik": "kinematics", "fk": "kinematics", "IKResult": "kinematics",
    "Assembly": "kinematics", "MODES": "kinematics", "jacobians": "kinematics",
    "type2_index": "kinematics", "reach_margins": "kinematics", "joint_angles": "kinematics",
    "velocity_conditioning": "kinematics",
    "workspace": "workspace_analysis", "WorkspaceResult": "workspace_analysis", "orientation_workspace": "workspace_analysis",
    "plan": "planner", "Planner": "planner", "PlanResult": "planner", "PlanOptions": "planner",
    "Trajectory": "timing",
    "verify": "verification", "VerificationReport": "verification",
    "plan_insertion": "needle", "InsertionResult": "needle",
    "write_csv": "io", "write_trajectory_json": "io", "read_trajectory_csv": "io",
    "NeedlePlanError": "errors", "InputError": "errors", "RobotFileError": "errors",
    "InfeasibleError": "errors", "UnreachableError": "errors", "MarginError": "errors",
    "SingularityError": "errors", "NoFeasibleModeError": "errors",
    "PlanningFailedError": "errors", "VerificationError": "errors", "AssemblyError": "errors",
    "InsertionError": "errors", "HalfPlane": "planner",
    "Violation": "errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'needleplan' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
