"""IPOPT options shared by needleplan's NLPs (the path, time-objective and minimum-time NLPs).

``QUIET``: no output. ``LEAN_LINEAR_SOLVES``: for an NLP posed in well-scaled units, MUMPS's
own scaling and its permutation for scaling, and a refinement step of every linear solve,
cost time without changing an iterate (IPOPT still refines a solve whose residual is too
large). The minimum-time and time-objective NLPs use it. The path NLP does not: its quick
solves get a little faster without MUMPS's scaling, but the long, failing ones (up to its
iteration limit, the planning-time tail) get slower.
"""

from __future__ import annotations

from typing import Any

QUIET: dict[str, Any] = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
LEAN_LINEAR_SOLVES: dict[str, Any] = {
    "ipopt.mumps_scaling": 0, "ipopt.mumps_permuting_scaling": 0, "ipopt.min_refinement_steps": 0,
}
