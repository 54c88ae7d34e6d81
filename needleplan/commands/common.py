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


def rate_arg(text: str) -> float:
    """'--rate' text to a finite rate in (0, MAX_RATE_HZ] Hz (InputError otherwise)."""
    from needleplan.errors import InputError

    t = text.strip()
    try:
        r = float(t)
    except ValueError:
        raise InputError(f"--rate: {t!r} is not a number (Hz)") from None
    if not (math.isfinite(r) and 0.0 < r <= MAX_RATE_HZ):
        raise InputError(f"--rate: must be a finite number in (0, {MAX_RATE_HZ:g}] Hz, got {t!r}")
    return r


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
    p.add_argument("--robot", metavar="FILE", help="robot file (TOML); default: the coursework robot")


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
