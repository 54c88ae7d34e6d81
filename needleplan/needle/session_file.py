"""Session files (TOML): the targets, the body, the keep-outs, the skin and the settings of a
session (mm, degrees, seconds; every key carries its unit).

.. code-block:: toml

    [session]                       # optional
    order = "fastest"               # or "given" (default)
    mode = "auto"                   # default: the robot's working mode
    start = { x_mm = 0, y_mm = 0, phi_deg = 0 }
    standoff_mm = 10
    clearance_mm = 2
    dwell_s = 5
    robot = "robot.toml"            # relative to this file; the CLI's --robot wins

    [body]
    points_mm = [[-70, -250], [70, -250], [0, -470]]

    [[keep_out]]                    # a circle ...
    centre_mm = [0, -300]
    radius_mm = 4
    [[keep_out]]                    # ... or a polygon
    points_mm = [[-75, -262], [-45, -262], [-40, -300]]

    [[skin]]                        # stretches of accessible skin (none: the body's outline)
    from_mm = [-60, -250]
    to_mm = [60, -250]

    [[target]]
    name = "A1"                     # optional
    at_mm = [-20, -285]
    entry_mm = [-20, -250]          # optional: a fixed entry

Unknown tables or keys, missing ones and bad values are refused with the key named (an
:class:`~needleplan.errors.InputError`, exit 2 on the command line).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..collision import KeepOut, Obstacle, Polygon, as_polygon
from ..errors import InputError
from ..kinematics import Pose
from ..robot import Robot
from ..robot_file import read_toml_file
from .session import ORDERS, SessionResult, SessionTarget, plan_session

TABLES: dict[str, set[str]] = {
    "session": {"order", "mode", "start", "standoff_mm", "clearance_mm", "dwell_s", "robot"},
    "body": {"points_mm"},
    "keep_out": {"centre_mm", "radius_mm", "points_mm"},
    "skin": {"from_mm", "to_mm"},
    "target": {"name", "at_mm", "entry_mm"},
}
LISTS = ("keep_out", "skin", "target")


@dataclass(frozen=True)
class SessionSpec:
    """A session as read from its file (arguments of :func:`plan_session`).

    Attributes
    ----------
    targets : tuple of SessionTarget
    body : Polygon or None
    avoid : tuple of KeepOut or Polygon
    skin : tuple of ((x1, y1), (x2, y2))
    order : str
    mode : str or None
    start : Pose or None
    standoff_mm, clearance_mm, dwell_s : float
    robot_file : Path or None
        The robot file named in ``[session] robot``, resolved against the session file's folder.
    """

    targets: tuple[SessionTarget, ...]
    body: Polygon | None = None
    avoid: tuple[Obstacle, ...] = ()
    skin: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()
    order: str = "given"
    mode: str | None = None
    start: Pose | None = None
    standoff_mm: float = 10.0
    clearance_mm: float = 2.0
    dwell_s: float = 0.0
    robot_file: Path | None = None

    def plan(self, robot: Robot | None = None, **overrides: Any) -> SessionResult:
        """:func:`plan_session` of this session (the robot file's robot by default, else the
        coursework robot); keyword arguments override the file's settings."""
        if robot is None:
            robot = Robot.from_toml(self.robot_file) if self.robot_file is not None else Robot.default()
        kw: dict[str, Any] = dict(body=self.body, avoid=self.avoid, skin=self.skin, order=self.order, mode=self.mode,
                                  start=self.start, standoff_mm=self.standoff_mm, clearance_mm=self.clearance_mm,
                                  dwell_s=self.dwell_s)
        kw.update(overrides)
        return plan_session(robot, self.targets, **kw)


def _fail(key: str, message: str) -> InputError:
    return InputError(f"{key}: {message}")


def _number(key: str, value: Any, lo: float = -1e6, hi: float = 1e6) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or \
            not lo <= value <= hi:
        raise _fail(key, f"expected a number in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def _point(key: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise _fail(key, f"expected [x, y] in mm, got {value!r}")
    return _number(f"{key}[0]", value[0]), _number(f"{key}[1]", value[1])


def _known(key: str, table: Any, allowed: set[str], required: tuple[str, ...] = ()) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise _fail(key, f"expected a table, got {type(table).__name__}")
    for k in table:
        if k not in allowed:
            raise _fail(f"{key}.{k}", f"unknown key (allowed: {', '.join(sorted(allowed))})")
    for k in required:
        if k not in table:
            raise _fail(f"{key}.{k}", "missing required key")
    return table


def session_from_tables(data: dict[str, Any], folder: Path | None = None) -> SessionSpec:
    """Build a :class:`SessionSpec` from the parsed TOML tables (InputError naming the key)."""
    for name in data:
        if name not in TABLES:
            raise _fail(name, f"unknown table (allowed: {', '.join(sorted(TABLES))})")
    for name in LISTS:
        if name in data and (not isinstance(data[name], list) or not data[name]):
            raise _fail(name, f"expected one or more [[{name}]] tables")
    s = _known("session", data.get("session", {}), TABLES["session"])
    targets = []
    for i, raw in enumerate(data.get("target", [])):
        key = f"target[{i}]"
        t = _known(key, raw, TABLES["target"], ("at_mm",))
        name = t.get("name", "")
        if not isinstance(name, str):
            raise _fail(f"{key}.name", f"expected a string, got {name!r}")
        entry = _point(f"{key}.entry_mm", t["entry_mm"]) if "entry_mm" in t else None
        try:
            targets.append(SessionTarget(_point(f"{key}.at_mm", t["at_mm"]), name, entry))
        except InputError as exc:
            raise _fail(key, str(exc)) from None
    if not targets:
        raise _fail("target", "a session needs at least one [[target]] table")
    body = None
    if "body" in data:
        b = _known("body", data["body"], TABLES["body"], ("points_mm",))
        pts = b["points_mm"]
        if not isinstance(pts, list):
            raise _fail("body.points_mm", f"expected a list of [x, y] points, got {pts!r}")
        body = as_polygon([_point(f"body.points_mm[{k}]", q) for k, q in enumerate(pts)], "body.points_mm")
    avoid: list[Obstacle] = []
    for i, raw in enumerate(data.get("keep_out", [])):
        key = f"keep_out[{i}]"
        k: dict[str, Any] = _known(key, raw, TABLES["keep_out"])
        if "points_mm" in k:
            if "centre_mm" in k or "radius_mm" in k:
                raise _fail(key, "give either points_mm (a polygon) or centre_mm and radius_mm (a circle)")
            if not isinstance(k["points_mm"], list):
                raise _fail(f"{key}.points_mm", "expected a list of [x, y] points")
            avoid.append(as_polygon([_point(f"{key}.points_mm[{j}]", q) for j, q in enumerate(k["points_mm"])],
                                    f"{key}.points_mm"))
        else:
            _known(key, k, TABLES["keep_out"], ("centre_mm", "radius_mm"))
            try:
                avoid.append(KeepOut(_point(f"{key}.centre_mm", k["centre_mm"]),
                                     _number(f"{key}.radius_mm", k["radius_mm"], 0.0)))
            except InputError as exc:
                raise _fail(key, str(exc)) from None
    skin = []
    for i, raw in enumerate(data.get("skin", [])):
        key = f"skin[{i}]"
        sk = _known(key, raw, TABLES["skin"], ("from_mm", "to_mm"))
        skin.append((_point(f"{key}.from_mm", sk["from_mm"]), _point(f"{key}.to_mm", sk["to_mm"])))
    order = s.get("order", "given")
    if order not in ORDERS:
        raise _fail("session.order", f"expected one of {', '.join(ORDERS)}, got {order!r}")
    mode = s.get("mode")
    if mode is not None and not isinstance(mode, str):
        raise _fail("session.mode", f"expected a working mode such as \"+-+\" or \"auto\", got {mode!r}")
    start = None
    if "start" in s:
        st = _known("session.start", s["start"], {"x_mm", "y_mm", "phi_deg"}, ("x_mm", "y_mm", "phi_deg"))
        start = Pose.from_deg(_number("session.start.x_mm", st["x_mm"]), _number("session.start.y_mm", st["y_mm"]),
                              _number("session.start.phi_deg", st["phi_deg"]))
    robot_file = None
    if "robot" in s:
        if not isinstance(s["robot"], str) or not s["robot"].strip():
            raise _fail("session.robot", f"expected a file name, got {s['robot']!r}")
        robot_file = (folder or Path(".")) / s["robot"].strip()
    return SessionSpec(tuple(targets), body, tuple(avoid), tuple(skin), order, mode, start,
                       _number("session.standoff_mm", s.get("standoff_mm", 10.0), 0.0, 1e3),
                       _number("session.clearance_mm", s.get("clearance_mm", 2.0), 0.0, 1e3),
                       _number("session.dwell_s", s.get("dwell_s", 0.0), 0.0, 3600.0), robot_file)


def read_session(path: str | Path) -> SessionSpec:
    """Read a session file (see the module docstring).

    Raises
    ------
    InputError
        Missing, unreadable or invalid TOML; a key unknown, missing or with a bad value.
    """
    data = read_toml_file(path, "session file")
    try:
        return session_from_tables(data, Path(path).parent)
    except InputError as exc:
        raise InputError(f"session file {path}: {exc}") from None
