"""Needle geometry and insertion tasks, built on the planner and the time parameterisation.

The needle is fixed to the platform (``robot.needle``): its tip sits at ``tip_mm`` in the
platform frame and it points along ``axis_rad`` (platform frame). In the base frame, for a
platform pose q = (x, y, phi)::

    tip(q)       = p + Rot(phi) tip_mm           (mm)
    direction(q) = phi + axis_rad                (rad)

and :func:`pose_for_tip` inverts the pair. Every other formula here is written on these.

An insertion runs along the line from the entry point E (on the skin) through the target T.
With ``d = (T - E) / |T - E|`` the platform rotation is ``phi = atan2(d) - axis_rad``; the
*pre-insertion pose* puts the tip at ``E - standoff d``, the *final pose* puts it on T. The
task has up to three phases, each from rest to rest:

``approach``
    a planned motion (:func:`needleplan.planning.plan`) from the start pose to the
    pre-insertion pose, with everything a plan guarantees;
``insert``
    the platform translates at fixed rotation so the tip moves along the line to T (a
    straight path, checked at every point by :func:`needleplan.planning.check_path`),
    timed under the joint limits and the needle's own tip speed, acceleration and jerk
    limits (``robot.needle.insertion_*``);
``retract`` (on request)
    the insertion run backwards (the time reverse of the insertion, which meets the same
    symmetric limits), back to the pre-insertion pose.

Depth along the line is measured from E towards T in mm: the pre-insertion tip is at depth
``-standoff``, T at depth ``depth_mm``. Keep-out circles (structures to miss) must clear the
needle shaft inside the body, the segment E-T, by ``clearance_mm``.

Choosing the entry on a segment (:func:`choose_entry`) maximises the smallest margin of the
whole insertion line (see :func:`entry_objective`) by a bracket scan and golden-section
refinement of every local maximum.

Units: millimetres and radians in the library; the CLI speaks degrees.
"""

from __future__ import annotations

from ..collision import KeepOut, Polygon, Scene
from .entry import EntryCandidate, EntryChoice, EntryScores, choose_entry, entry_objective
from .geometry import (
    InsertionLine,
    insertion_line,
    line_errors,
    needle_direction,
    pose_for_tip,
    skin_half_plane,
    tip_position,
)
from .result import Closest, Dwell, InsertionResult, concatenate_phases
from .skin import Skin
from .task import plan_insertion

__all__ = ["Closest", "Dwell", "EntryCandidate", "EntryChoice", "EntryScores", "InsertionLine", "InsertionResult",
           "KeepOut", "Polygon", "Scene", "Skin", "choose_entry", "concatenate_phases", "entry_objective",
           "insertion_line", "line_errors", "needle_direction", "plan_insertion", "pose_for_tip", "skin_half_plane",
           "tip_position"]
