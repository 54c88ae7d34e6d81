"""The collision model: the patient's scene, the robot's shape, and the rules between them.

* :mod:`.geometry`: plane geometry, vectorised (convex distances, polygons);
* :mod:`.shapes`: keep-out circles and polygons (the body is a polygon);
* :mod:`.parts`: the robot as nine parts (link capsules, the platform, the needle holder
  and shaft) in any pose and working mode;
* :mod:`.scene`: the :class:`Scene` and the margins of its rules at many poses;
* :mod:`.formulas` and :mod:`.slots`: the rules as smooth constraints of the path NLP;
* :mod:`.certify`: the check of every point of a path, not only samples;
* :mod:`.constraints`: the rules as the planner's obstacle constraints.

Units: millimetres and radians.
"""

from __future__ import annotations

from .certify import ClearanceCheck, certify_path
from .constraints import PathObstacles, SceneRules
from .parts import PART_NAMES, part_cores
from .scene import Contact, Scene, as_scene, contact, describe_margin, pose_margins
from .shapes import KeepOut, Obstacle, Polygon, as_keep_outs, as_polygon

__all__ = ["PART_NAMES", "ClearanceCheck", "Contact", "KeepOut", "Obstacle", "PathObstacles", "Polygon", "Scene",
           "SceneRules", "as_keep_outs", "as_polygon", "as_scene", "certify_path", "contact", "describe_margin",
           "part_cores", "pose_margins"]
