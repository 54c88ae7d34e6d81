"""Argument parsing shared by the subcommands (no numpy at import time)."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from needleplan.robot import Robot

#: Thread-pool sizes of numpy's BLAS and OpenMP (and IPOPT's).
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_thread_per_process() -> None:
    """Set each of :data:`THREAD_VARS` to 1 unless the caller has set it. Call before numpy
    is imported: the arrays here are small, so one thread is as fast as several, while
    OpenBLAS starts its pool in every process (a visible share of a short command's time),
    and parallel workers' pools would fight over the cores."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")


def numbers(text: str, count: int, what: str, sep: str = ",") -> tuple[float, ...]:
    """Parse ``count`` finite numbers separated by ``sep`` (e.g. "X,Y,PHI").

    Raises InputError with a one-line message naming ``what``.
    """
    from needleplan.errors import InputError

    raw = text.strip()
    parts = [p.strip() for p in raw.split(sep)]
    if len(parts) != count:
        raise InputError(f"{what}: expected {count} numbers separated by '{sep}', got {raw!r}")
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise InputError(f"{what}: {p!r} is not a number (in {raw!r})") from None
        if not math.isfinite(v):
            raise InputError(f"{what}: {p!r} is not a finite number (in {raw!r})")
        out.append(v)
    return tuple(out)


#: Largest --rate, Hz.
MAX_RATE_HZ = 100_000.0


def positive_number(text: str, flag: str, most: float, unit: str = "") -> float:
    """Option text to a finite number in (0, most] (``unit`` for the message, e.g. " Hz");
    InputError naming ``flag`` and the range otherwise."""
    from needleplan.errors import InputError

    t = text.strip()
    try:
        v = float(t)
    except ValueError:
        raise InputError(f"{flag}: {t!r} is not a number (a number in (0, {most:g}]{unit})") from None
    if not (math.isfinite(v) and 0.0 < v <= most):
        raise InputError(f"{flag}: must be a number in (0, {most:g}]{unit}, got {t!r}")
    return v


def rate_arg(text: str) -> float:
    """'--rate' text to a finite rate in (0, MAX_RATE_HZ] Hz (InputError otherwise)."""
    return positive_number(text, "--rate", MAX_RATE_HZ, " Hz")


#: Most rows of a written trajectory (CSV, JSON): a longer motion is written at a lower
#: rate. At most ``samples.MAX_SAMPLES``, which bounds every sampling.
MAX_ROWS = 100_000


def output_rate(duration_s: float, rate_hz: float) -> float:
    """The rate a trajectory is written at: ``rate_hz``, or the lower rate that gives
    ``MAX_ROWS`` rows (less a few for the junctions of an insertion's phases), Hz."""
    from needleplan.samples import capped_rate

    return capped_rate(duration_s, rate_hz, MAX_ROWS - 8)


def percents(ratios: Any) -> str:
    """Ratios as whole percent joined by '/' (``[0.95, 0.5, 0.05]`` -> ``"95/50/5"``)."""
    return "/".join(f"{100 * float(x):.0f}" for x in ratios)


def pose_arg(text: str, what: str = "pose X,Y,PHI (mm, mm, deg)") -> Any:
    """'X,Y,PHI' in mm, mm, deg to a Pose (radians inside)."""
    from needleplan.kinematics import Pose

    x, y, phi = numbers(text, 3, what)
    if max(abs(x), abs(y)) > 1e6 or abs(phi) > 1e6:
        from needleplan.errors import InputError

        raise InputError(f"{what}: {text.strip()!r} is out of range (|value| <= 1e6)")
    return Pose.from_deg(x, y, phi)


def add_robot_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", metavar="FILE",
                   help="robot file (TOML, a regular file of at most 1 MiB; every number in its supported "
                        "range, docs/conventions.md); default: the coursework robot")


def add_json_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print JSON on stdout")


def load_robot(path: str | None) -> Robot:
    from needleplan.robot import Robot

    if path is None:
        return Robot.default()
    return Robot.from_toml(path.strip())


def print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, indent=2, allow_nan=False) + "\n")


#: Version of every ``--json`` document and batch result line (docs/schemas/); raised when
#: a field changes meaning or goes away, not when one is added.
SCHEMA_VERSION = 1


def document(status: str, command: str | None, **fields: Any) -> dict[str, Any]:
    """A ``--json`` document: ``schema_version``, ``status`` (``ok``, ``refused`` or
    ``invalid``), ``command``, then ``fields``."""
    return {"schema_version": SCHEMA_VERSION, "status": status, "command": command, **fields}


def emit_json(args: argparse.Namespace, doc: dict[str, Any]) -> None:
    """Print a command's ``--json`` document (the CLI then prints no error document)."""
    print_json(doc)
    args.json_emitted = True


def finite_or_none(x: Any) -> float | None:
    """A float, or None for NaN and infinities (JSON has neither)."""
    v = float(x)
    return v if math.isfinite(v) else None


def violation_dict(v: Any) -> dict[str, Any]:
    """A :class:`~needleplan.errors.Violation` as JSON (``amount`` None when not finite)."""
    return {"constraint": v.constraint, "leg": v.leg, "amount": finite_or_none(v.amount), "unit": v.unit,
            "message": v.message}


def mode_arg(text: str, allow_auto: bool = True) -> str | None:
    """'auto' -> None, else a validated mode string such as '+-+'."""
    from needleplan.kinematics import parse_mode

    t = text.strip()
    if allow_auto and t == "auto":
        return None
    parse_mode(t)
    return t


def output_path(flag: str, value: str, ext: str | None) -> str:
    """Validate an output file name before anything is computed; returns it stripped.

    It must be non-empty and end in ``ext`` (when given) with a name before it, its folder
    must exist and be writable, and it must not be a folder itself (InputError otherwise).
    """
    from needleplan.errors import InputError

    path = value.strip()
    if not path or not os.path.basename(path):
        raise InputError(f"{flag}: expected a file name, got {value!r}")
    if ext is not None and (not path.lower().endswith(ext) or len(os.path.basename(path)) <= len(ext)):
        raise InputError(f"{flag}: the file name must end in {ext}, got {path!r}")
    folder = os.path.dirname(path) or "."
    if not os.path.isdir(folder):
        raise InputError(f"{flag}: cannot write {path!r}: folder {folder!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"{flag}: cannot write {path!r}: folder {folder!r} is not writable")
    if os.path.isdir(path):
        raise InputError(f"{flag}: {path!r} is a folder, not a file")
    return path


def planning_mode_arg(text: str | None) -> str | None:
    """``--mode`` of plan and insert: None (the robot's own working mode), ``"auto"`` or a
    validated mode string."""
    if text is None:
        return None
    t = text.strip()
    return "auto" if t == "auto" else mode_arg(t, allow_auto=False)


def add_start_options(p: argparse.ArgumentParser, *, required: bool = True, default: str = "") -> None:
    """``--from X,Y,PHI`` or ``--from-joints T1,T2,T3`` (one of them), and ``--near``;
    ``default``: what an optional start defaults to, for the help."""
    g = p.add_mutually_exclusive_group(required=required)
    g.add_argument("--from", dest="start", metavar="X,Y,PHI",
                   help="start pose x_mm,y_mm,phi_deg (e.g. --from -30,0,-10 or --from=-30,0,-10)"
                   + (f"; default {default}" if default else ""))
    g.add_argument("--from-joints", dest="start_joints", metavar="T1,T2,T3",
                   help="start from the joint encoders' angles, deg, turns included (e.g. 463.72,-16.28,-136.28): "
                   "the pose is the robot's assembly of them in its working mode; the trajectory starts at "
                   "exactly these angles")
    p.add_argument("--near", metavar="X,Y,PHI",
                   help="with --from-joints: pick the assembly nearest this pose when there are several")


def start_arg(args: argparse.Namespace) -> Any:
    """The start of ``add_start_options``: a Pose or a JointState (None when neither was
    given, which only an optional start allows; InputError for bad text)."""
    from needleplan.errors import InputError
    from needleplan.kinematics import JointState

    if args.start_joints is None:
        if args.near is not None:
            raise InputError("--near goes with --from-joints")
        return None if args.start is None else pose_arg(args.start, "--from X,Y,PHI (mm, mm, deg)")
    what = "--from-joints T1,T2,T3 (deg)"
    theta = numbers(args.start_joints, 3, what)
    if max(abs(t) for t in theta) > 36000.0:
        raise InputError(f"{what}: {args.start_joints.strip()!r} is out of range (|angle| <= 36000 deg)")
    near = pose_arg(args.near, "--near X,Y,PHI (mm, mm, deg)") if args.near is not None else None
    return JointState.from_deg(theta[0], theta[1], theta[2], near=near)


#: Speed-scaling options: (flag, attribute).
SCALING_OPTIONS = (("--velocity-scaling", "velocity_scaling"), ("--acceleration-scaling", "acceleration_scaling"),
                   ("--jerk-scaling", "jerk_scaling"))


def add_scaling_options(p: argparse.ArgumentParser) -> None:
    """``--velocity-scaling``, ``--acceleration-scaling``, ``--jerk-scaling``, each in (0, 1]."""
    for flag, attr in SCALING_OPTIONS:
        what = flag[2:].split("-")[0]
        p.add_argument(flag, dest=attr, metavar="F", default="1",
                       help=f"multiply every joint's {what} limit by F in (0, 1] (default 1); 0.5 / 0.25 / "
                       "0.125 for velocity / acceleration / jerk runs exactly twice as long" if what == "velocity"
                       else f"multiply every joint's {what} limit by F in (0, 1] (default 1)")


def scaling_args(args: argparse.Namespace) -> dict[str, Any]:
    """The scaling options as PlanOptions keywords (InputError outside (0, 1])."""
    return {attr: positive_number(getattr(args, attr), flag, 1.0) for flag, attr in SCALING_OPTIONS}


#: The command line's deadline for one plan, s (the library has none by default).
DEFAULT_DEADLINE_S = 60.0


def deadline_arg(text: str) -> float:
    """'--deadline' text to seconds in (0, 1e6] (InputError otherwise)."""
    return positive_number(text, "--deadline", 1e6, " s")


def objective_arg(text: str) -> str:
    """``--objective``: ``smooth`` or ``time`` (InputError otherwise)."""
    from needleplan.errors import InputError
    from needleplan.planning.options import OBJECTIVES

    t = text.strip()
    if t not in OBJECTIVES:
        raise InputError(f"--objective: {t!r} is not one of {', '.join(OBJECTIVES)}")
    return t


def add_planning_options(p: argparse.ArgumentParser) -> None:
    """The planner's options of ``plan`` and ``insert``: ``--deadline``, ``--strict-start``,
    ``--objective`` and the speed scalings."""
    p.add_argument("--deadline", metavar="S", default=str(DEFAULT_DEADLINE_S),
                   help=f"give up with exit 3 (\"no plan within S s\", with what was tried) after S seconds "
                   f"of planning, unless a path has passed the dense check: that one is then timed and "
                   f"returned (default {DEFAULT_DEADLINE_S:g})")
    p.add_argument("--strict-start", action="store_true",
                   help="refuse a start inside its reach or type-2 margin instead of planning out of it")
    p.add_argument("--objective", metavar="{smooth,time}", default="smooth",
                   help="smooth (default): a short, smooth path, straight where the line is clear and not "
                   "slower; time: then a path for the shortest duration under the joint limits, kept only "
                   "when it is faster and passes every check (never slower; it plans longer)")
    add_scaling_options(p)


def plan_options(args: argparse.Namespace) -> Any:
    """The PlanOptions of :func:`add_planning_options`' arguments (InputError when one is bad)."""
    from needleplan.planning import PlanOptions

    return PlanOptions(strict_start=args.strict_start, deadline_s=deadline_arg(args.deadline),
                       objective=objective_arg(args.objective), **scaling_args(args))
