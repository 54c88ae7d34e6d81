"""Hostile input (issue 14, part 3): every input gets exit 0 with a valid result, or exit 2
(malformed) or 3 (no answer) with one line on stderr naming the problem; never a traceback,
an internal error, a hang, unbounded memory or a file written on failure.

* The cases an independent campaign broke the CLI with, each through a real process with a
  timeout: 400-digit and 5000-digit TOML numbers, arrays and tables nested thousands deep,
  ``/dev/zero``, ``/dev/urandom``, a FIFO and a folder as the robot file or the trajectory
  CSV, lengths of 1e300, limits of 1e-300 and 1e300, a velocity limit of 1e-3 deg/s, jerk
  limits of 1e8 and 1e9, an acceleration limit of 1e-3, ``workspace --grid 0:1e-300:1e-300``.
* The supported ranges (docs/conventions.md, section 6): each end is accepted, just beyond it
  is refused with the key and the range in the message; hypothesis draws numbers of every
  magnitude for every key.
* The corners of the ranges end to end: plans at the slowest and the fastest legal limits
  succeed, stay within their limits between the (sparse) samples, and their files verify.
* The sampling rule: at most ``MAX_SAMPLES`` samples of any motion, ``MAX_ROWS`` rows
  written; the CSV reader's bounds.
* Fuzz: random bytes, random TOML tables of hostile values, special files, hostile numbers
  on the command line.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from needleplan import plan, verify
from needleplan.cli import main
from needleplan.commands.common import MAX_ROWS
from needleplan.errors import InputError, RobotFileError
from needleplan.io import read_trajectory_csv
from needleplan.io.trajectory_csv import MAX_CSV_BYTES, MAX_CSV_COLUMNS, MAX_CSV_VALUES
from needleplan.kinematics import Pose
from needleplan.robot import (
    ACCELERATION_RANGE_DEG_S2,
    CLEARANCE_RANGE_MM,
    COORDINATE_RANGE_MM,
    INSERTION_ACCELERATION_RANGE_MM_S2,
    INSERTION_JERK_RANGE_MM_S3,
    INSERTION_SPEED_RANGE_MM_S,
    JERK_RANGE_DEG_S3,
    JOINT_RANGE_DEG,
    LENGTH_RANGE_MM,
    NEEDLE_AXIS_RANGE_DEG,
    REACH_MARGIN_RANGE_MM,
    TYPE2_MIN_RANGE,
    VELOCITY_RANGE_DEG_S,
    Robot,
)
from needleplan.robot_file import MAX_FILE_BYTES
from needleplan.samples import MAX_SAMPLES, capped_rate, sample_times

REPO = Path(__file__).resolve().parents[1]
TIMEOUT_S = 180
GEOMETRY = {"base_radius_mm": 290.0, "platform_radius_mm": 130.0, "proximal_mm": 170.0, "distal_mm": 130.0}
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


# ---------------------------------------------------------------------------------------
# Running the CLI
# ---------------------------------------------------------------------------------------
def cli(argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """The CLI of this checkout in a fresh process, killed after TIMEOUT_S (a hang fails)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-m", "needleplan.cli", *argv], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=TIMEOUT_S)


def assert_clean(code: int, out: str, err: str, *, expect: set[int] | int = frozenset({0, 2, 3})) -> None:
    """Exit 0, 2 or 3 (or the given ones); on 2 or 3 exactly one line on stderr; never a
    traceback or an internal error."""
    allowed = {expect} if isinstance(expect, int) else set(expect)
    assert code in allowed, (code, err)
    assert "Traceback" not in err + out and "internal error" not in err, err
    if code != 0:
        assert err.count("\n") == 1 and err.endswith("\n") and err.strip(), err
    else:
        assert err == "", err


def toml(tables: dict[str, dict[str, Any]]) -> str:
    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        return str(v)

    return "".join(f"[{name}]\n" + "".join(f"{k} = {value(v)}\n" for k, v in t.items()) for name, t in tables.items())


def robot_text(**tables: dict[str, Any]) -> str:
    return toml({"geometry": {**GEOMETRY, **tables.pop("geometry", {})}, **tables})


def limits_text(v: float = 30.0, a: float = 120.0, j: float = 1200.0) -> str:
    return robot_text(limits={"max_velocity_deg_s": v, "max_acceleration_deg_s2": a, "max_jerk_deg_s3": j})


# ---------------------------------------------------------------------------------------
# The campaign's cases, each through a real process
# ---------------------------------------------------------------------------------------
def _write(text: str) -> Callable[[Path], str]:
    def make(folder: Path) -> str:
        (folder / "robot.toml").write_text(text)
        return str(folder / "robot.toml")
    return make


def _fifo(folder: Path) -> str:
    os.mkfifo(folder / "pipe")
    return str(folder / "pipe")


def _special(path: str) -> Callable[[Path], str]:
    return lambda folder: path


DEEP_ARRAY = "x = " + "[" * 5000 + "]" * 5000 + "\n"
DEEP_TABLE = "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n"
ROBOT_CASES: dict[str, tuple[Callable[[Path], str], str]] = {
    "400-digit number": (_write(robot_text(geometry={"proximal_mm": int("1" + "0" * 400)})), "geometry.proximal_mm"),
    "5000-digit number": (_write(robot_text().replace("proximal_mm = 170.0", "proximal_mm = " + "1" * 5000)),
                          "digits"),
    "array nested 5000 deep": (_write(DEEP_ARRAY), "nests too deeply"),
    "table nested 3000 deep": (_write(DEEP_TABLE), "nests too deeply"),
    "/dev/zero": (_special("/dev/zero"), "not a regular file"),
    "/dev/urandom": (_special("/dev/urandom"), "not a regular file"),
    "/dev/null": (_special("/dev/null"), "not a regular file"),
    "a FIFO": (_fifo, "not a regular file"),
    "a folder": (lambda folder: str(folder), "not a regular file"),
    "too large": (_write("# " + "x" * MAX_FILE_BYTES + "\n"), "too large"),
    "lengths of 1e300": (_write(robot_text(geometry={"proximal_mm": 1e300, "distal_mm": 1e300})),
                         "geometry.proximal_mm: must be in [0.1, 10000]"),
    "velocity 1e-300": (_write(limits_text(v=1e-300)), "limits.max_velocity_deg_s: must be in [0.01, 100000]"),
    "velocity 1e300": (_write(limits_text(v=1e300)), "limits.max_velocity_deg_s: must be in [0.01, 100000]"),
    "acceleration 1e-300": (_write(limits_text(a=1e-300)), "limits.max_acceleration_deg_s2: must be in"),
    "jerk 1e300": (_write(limits_text(j=1e300)), "limits.max_jerk_deg_s3: must be in [0.1, 1e+07]"),
    "velocity 1e-3": (_write(limits_text(v=1e-3)), "limits.max_velocity_deg_s: must be in [0.01, 100000], got 0.001"),
    "jerk 1e8": (_write(limits_text(j=1e8)), "limits.max_jerk_deg_s3"),
    "jerk 1e9": (_write(limits_text(j=1e9)), "limits.max_jerk_deg_s3"),
    "acceleration 1e-3": (_write(limits_text(a=1e-3)), "limits.max_acceleration_deg_s2: must be in [0.01, 1e+06]"),
}


@pytest.mark.parametrize("case", list(ROBOT_CASES))
def test_campaign_robot_file_case_exits_2(case: str, tmp_path: Path) -> None:
    make, words = ROBOT_CASES[case]
    robot = make(tmp_path)
    out = tmp_path / "out.csv"
    res = cli(["plan", "--from", "0,0,0", "--to", "0.5,0,0", "--robot", robot, "--out", str(out)], tmp_path)
    assert_clean(res.returncode, res.stdout, res.stderr, expect=2)
    assert words in res.stderr, res.stderr
    assert not out.exists()


VERIFY_CASES: dict[str, tuple[Callable[[Path], str], str]] = {
    "/dev/zero": (_special("/dev/zero"), "not a regular file"),
    "/dev/urandom": (_special("/dev/urandom"), "not a regular file"),
    "a FIFO": (_fifo, "not a regular file"),
    "a folder": (lambda folder: str(folder), "not a regular file"),
}


@pytest.mark.parametrize("case", list(VERIFY_CASES))
def test_campaign_verify_case_exits_2(case: str, tmp_path: Path) -> None:
    make, words = VERIFY_CASES[case]
    res = cli(["verify", make(tmp_path)], tmp_path)
    assert_clean(res.returncode, res.stdout, res.stderr, expect=2)
    assert words in res.stderr


@pytest.mark.parametrize("grid, words", [
    ("0:1e-300:1e-300", "the step must be at least 0.001 mm"),
    ("-180:180:0.001", "cells per orientation exceeds"),
    ("-501:501:1", "cells per orientation exceeds"),
])
def test_workspace_grid_is_bounded(grid: str, words: str, tmp_path: Path) -> None:
    res = cli(["workspace", "--grid", grid, "--plot", str(tmp_path / "w.png")], tmp_path)
    assert_clean(res.returncode, res.stdout, res.stderr, expect=2)
    assert "--grid" in res.stderr and words in res.stderr
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------
# The supported ranges: both ends accepted, beyond them refused with the key and the range
# ---------------------------------------------------------------------------------------
#: key -> (table, supported range, make the tables from one value)
RANGES: dict[str, tuple[tuple[float, float], Callable[[float], dict[str, dict[str, Any]]]]] = {
    "geometry.proximal_mm": (LENGTH_RANGE_MM, lambda v: {"geometry": {"proximal_mm": v}}),
    "geometry.distal_mm": (LENGTH_RANGE_MM, lambda v: {"geometry": {"distal_mm": v}}),
    "geometry.base_radius_mm": (LENGTH_RANGE_MM, lambda v: {"geometry": {"base_radius_mm": v}}),
    "geometry.base_points_mm[2][1]": (COORDINATE_RANGE_MM, lambda v: {"geometry": {
        "base_radius_mm": None, "base_points_mm": [[-200.0, -100.0], [200.0, -100.0], [0.0, v]]}}),
    "limits.max_velocity_deg_s": (VELOCITY_RANGE_DEG_S, lambda v: {"limits": {"max_velocity_deg_s": v}}),
    "limits.max_acceleration_deg_s2": (ACCELERATION_RANGE_DEG_S2,
                                       lambda v: {"limits": {"max_acceleration_deg_s2": v}}),
    "limits.max_jerk_deg_s3[1]": (JERK_RANGE_DEG_S3, lambda v: {"limits": {"max_jerk_deg_s3": [1200.0, v, 1200.0]}}),
    "limits.joint_max_deg": (JOINT_RANGE_DEG, lambda v: {"limits": {"joint_min_deg": -math.inf, "joint_max_deg": v}}),
    "planning.reach_margin_mm": (REACH_MARGIN_RANGE_MM, lambda v: {"planning": {"reach_margin_mm": v}}),
    "planning.type2_min": (TYPE2_MIN_RANGE, lambda v: {"planning": {"type2_min": v}}),
    "collision.link_radius_mm": (CLEARANCE_RANGE_MM, lambda v: {"collision": {"link_radius_mm": v}}),
    "needle.axis_deg": (NEEDLE_AXIS_RANGE_DEG, lambda v: {"needle": {"axis_deg": v}}),
    "needle.holder_clearance_mm": (CLEARANCE_RANGE_MM, lambda v: {"needle": {"holder_clearance_mm": v}}),
    "needle.insertion_speed_mm_s": (INSERTION_SPEED_RANGE_MM_S, lambda v: {"needle": {"insertion_speed_mm_s": v}}),
    "needle.insertion_acceleration_mm_s2": (INSERTION_ACCELERATION_RANGE_MM_S2,
                                            lambda v: {"needle": {"insertion_acceleration_mm_s2": v}}),
    "needle.insertion_jerk_mm_s3": (INSERTION_JERK_RANGE_MM_S3, lambda v: {"needle": {"insertion_jerk_mm_s3": v}}),
    "needle.tip_mm[0]": (COORDINATE_RANGE_MM, lambda v: {"needle": {"tip_mm": [v, 0.0]}}),
}


def tables_with(key: str, value: Any) -> dict[str, Any]:
    tables: dict[str, Any] = {"geometry": dict(GEOMETRY)}
    for name, table in RANGES[key][1](value).items():
        tables.setdefault(name, {}).update(table)
    tables["geometry"] = {k: v for k, v in tables["geometry"].items() if v is not None}
    return tables


def beyond(x: float, up: bool) -> float:
    """The next float past ``x`` by a relative 1e-9 (0 goes to -1e-9)."""
    return x + (abs(x) * 1e-9 or 1e-9) * (1 if up else -1)


@pytest.mark.parametrize("key", list(RANGES))
def test_range_ends_accepted_and_beyond_refused(key: str) -> None:
    lo, hi = RANGES[key][0]
    for v in (lo, hi):
        Robot.from_dict(tables_with(key, v))
    for v, up in ((lo, False), (hi, True)):
        with pytest.raises(RobotFileError) as e:
            Robot.from_dict(tables_with(key, beyond(v, up)))
        assert str(e.value).startswith(f"{key}: must be in [{lo:g}, {hi:g}]"), str(e.value)


@settings(max_examples=300, deadline=None)
@given(key=st.sampled_from(list(RANGES)),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 500, 10 ** 500),
                       st.floats(-1e-300, 1e-300), st.sampled_from([5e-324, -0.0, 1.7976931348623157e308])))
def test_any_number_is_in_range_or_refused_naming_key_and_range(key: str, value: float | int) -> None:
    lo, hi = RANGES[key][0]
    inside = lo <= float(value) <= hi if abs(value) < 1e308 or isinstance(value, float) else False
    if key == "limits.joint_max_deg" and value == math.inf and isinstance(value, float):
        inside = True                                     # inf: no upper bound
    try:
        Robot.from_dict(tables_with(key, value))
    except RobotFileError as exc:
        assert not inside, (value, exc)
        assert str(exc).startswith(f"{key}: must be in [{lo:g}, {hi:g}]"), str(exc)
        assert len(str(exc)) < 200
    except InputError as exc:       # a value in range that makes the base points collinear
        assert inside and "collinear" in str(exc), exc
    else:
        assert inside, value


# ---------------------------------------------------------------------------------------
# The corners of the ranges, end to end
# ---------------------------------------------------------------------------------------
def limits_robot(v: float, a: float, j: float) -> Robot:
    return Robot.from_dict({"geometry": GEOMETRY, "limits": {
        "max_velocity_deg_s": v, "max_acceleration_deg_s2": a, "max_jerk_deg_s3": j}})


def assert_within_limits_between_samples(robot: Robot, result: Any) -> None:
    """The certified law meets the limits at 200,000 points the certify step did not use
    (uniform and at random): sparse samples of a long plan must not hide an excess."""
    traj = result.trajectory
    rng = np.random.default_rng(7)
    t = np.sort(np.concatenate([np.linspace(0.0, traj.duration_s, 100_001), rng.uniform(0, traj.duration_s, 100_000)]))
    lim = robot.limits
    bounds = [np.array(b) for b in (lim.max_velocity_rad_s, lim.max_acceleration_rad_s2, lim.max_jerk_rad_s3)]
    for chunk in np.array_split(t, 8):
        s = traj.sample(chunk)
        for d, b in zip((s.dtheta_rad_s, s.ddtheta_rad_s2, s.jerk_rad_s3), bounds, strict=True):
            assert np.max(np.abs(d) / b) <= 1.0 + 1e-6


SLOW, FAST = (VELOCITY_RANGE_DEG_S[0], ACCELERATION_RANGE_DEG_S2[0], JERK_RANGE_DEG_S3[0]), (
    VELOCITY_RANGE_DEG_S[1], ACCELERATION_RANGE_DEG_S2[1], JERK_RANGE_DEG_S3[1])
CORNERS = [tuple(SLOW[i] if (k >> i) & 1 == 0 else FAST[i] for i in range(3)) for k in range(8)]
MOVES = {"0.5 mm": ((0.0, 0.0, 0.0), (0.5, 0.0, 0.0)), "60, 60, 30": ((0.0, 0.0, 0.0), (60.0, 60.0, 30.0)),
         "long": ((-60.0, -40.0, -20.0), (60.0, 60.0, 30.0))}


@pytest.mark.parametrize("limits", CORNERS, ids=[f"v{v:g}-a{a:g}-j{j:g}" for v, a, j in CORNERS])
@pytest.mark.parametrize("move", list(MOVES))
def test_plan_at_every_corner_of_the_limits(limits: tuple[float, float, float], move: str) -> None:
    robot = limits_robot(*limits)
    s, g = MOVES[move]
    res = plan(robot, Pose.from_deg(*s), Pose.from_deg(*g))
    assert res.verification.ok and res.verification.samples <= MAX_SAMPLES
    rep = verify(robot, res.sample_rate(1000.0), mode=res.mode, start=res.start, goal=res.goal)
    assert rep.ok, rep.reasons
    assert_within_limits_between_samples(robot, res)


@pytest.mark.parametrize("limits", [SLOW, FAST, (SLOW[0], SLOW[1], FAST[2]), (SLOW[0], FAST[1], FAST[2])],
                         ids=["slowest", "fastest", "slow-v-a-fast-j", "slow-v-fast-a-j"])
def test_cli_plan_at_the_corners_writes_a_file_that_verifies(limits: tuple[float, float, float],
                                                           tmp_path: Path) -> None:
    robot = tmp_path / "robot.toml"
    robot.write_text(limits_text(*limits))
    out = tmp_path / "plan.csv"
    res = cli(["plan", "--from", "-60,-40,-20", "--to", "60,60,30", "--robot", str(robot), "--out", str(out),
               "--json"], tmp_path)
    assert_clean(res.returncode, res.stdout, res.stderr, expect=0)
    import json

    doc = json.loads(res.stdout)
    rows = out.read_text().count("\n") - 1
    assert rows == doc["samples"] <= MAX_ROWS
    if doc["duration_s"] * 100.0 > MAX_ROWS:       # a long plan: the rate is lowered, and said so
        assert doc["rate_hz"] < 100.0 and rows > 0.99 * MAX_ROWS - 10
    check = cli(["verify", str(out), "--robot", str(robot)], tmp_path)
    assert_clean(check.returncode, check.stdout, check.stderr, expect=0)


@pytest.mark.parametrize("needle", [
    {"insertion_speed_mm_s": INSERTION_SPEED_RANGE_MM_S[0], "insertion_acceleration_mm_s2": INSERTION_ACCELERATION_RANGE_MM_S2[0],
     "insertion_jerk_mm_s3": INSERTION_JERK_RANGE_MM_S3[0]},
    {"insertion_speed_mm_s": INSERTION_SPEED_RANGE_MM_S[1], "insertion_acceleration_mm_s2": INSERTION_ACCELERATION_RANGE_MM_S2[1],
     "insertion_jerk_mm_s3": INSERTION_JERK_RANGE_MM_S3[1]},
], ids=["slowest", "fastest"])
def test_cli_insert_at_the_corners_writes_a_file_that_verifies(needle: dict[str, float], tmp_path: Path) -> None:
    robot = tmp_path / "robot.toml"
    robot.write_text(robot_text(needle=needle))
    out = tmp_path / "insert.csv"
    res = cli(["insert", "--target", "10,40", "--entry", "0,0", "--retract", "--robot", str(robot),
               "--out", str(out)], tmp_path)
    assert_clean(res.returncode, res.stdout, res.stderr, expect=0)
    assert out.read_text().count("\n") - 1 <= MAX_ROWS
    check = cli(["verify", str(out), "--robot", str(robot)], tmp_path)
    assert_clean(check.returncode, check.stdout, check.stderr, expect=0)


# ---------------------------------------------------------------------------------------
# The sampling rule and the CSV reader's bounds
# ---------------------------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(duration=st.floats(0.0, 1e7), rate=st.floats(1e-3, 1e5))
def test_sample_times_never_exceed_the_cap(duration: float, rate: float) -> None:
    t = sample_times(duration, rate)
    assert 1 <= t.size <= MAX_SAMPLES
    assert t[0] == 0.0 and t[-1] == duration
    assert np.all(np.diff(t) > 0)
    if duration * rate <= MAX_SAMPLES - 2:           # within the cap: the rate asked for
        assert capped_rate(duration, rate) == rate
        if t.size > 2:
            np.testing.assert_allclose(np.diff(t)[:-1], 1.0 / rate, rtol=1e-6)
    else:
        assert t.size >= MAX_SAMPLES - 2


def _csv_file(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "t.csv"
    p.write_text(text)
    return p


HEADER = "t_s,x_mm,y_mm,phi_deg,theta1_deg,theta2_deg,theta3_deg\n"


@pytest.mark.parametrize("make, words", [
    (lambda d: _csv_file(d, ",".join(f"c{i}" for i in range(MAX_CSV_COLUMNS + 1)) + "\n"), "too large"),
    (lambda d: _csv_file(d, HEADER + "0," * (MAX_CSV_VALUES + 1)), "too large"),
    (lambda d: _csv_file(d, HEADER + "0,0,0,0,0,0,0\n" * (MAX_CSV_VALUES // 7 + 1)), "too large"),
])
def test_csv_reader_bounds(make: Callable[[Path], Path], words: str, tmp_path: Path) -> None:
    with pytest.raises(InputError, match=words):
        read_trajectory_csv(make(tmp_path))


def test_csv_larger_than_the_bound_is_refused_unread(tmp_path: Path) -> None:
    p = tmp_path / "t.csv"
    with open(p, "wb") as f:                          # sparse: no disk space, but the size
        f.truncate(MAX_CSV_BYTES + 1)
    res = cli(["verify", str(p)], tmp_path)
    assert_clean(res.returncode, res.stdout, res.stderr, expect=2)
    assert "too large" in res.stderr


# ---------------------------------------------------------------------------------------
# Fuzz: random bytes, hostile TOML, hostile numbers on the command line
# ---------------------------------------------------------------------------------------
def run_in_process(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@FUZZ
@given(data=st.binary(max_size=400))
def test_random_bytes_as_robot_file(data: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "robot.toml"
    p.write_bytes(data)
    code, out, err = run_in_process(capsys, ["fk", "0,0,0", "--robot", str(p)])
    assert_clean(code, out, err, expect=2)


HOSTILE_SCALAR = st.one_of(
    st.floats(), st.integers(-10 ** 400, 10 ** 400), st.booleans(), st.text(max_size=20),
    st.sampled_from([1e-300, 1e300, 5e-324, -0.0, 1e308, float("inf"), float("-inf"), float("nan")]))


def hostile_value(depth: int) -> st.SearchStrategy[str]:
    """TOML text of a hostile value: a scalar, or a list nested up to ``depth`` levels deep."""
    scalar = HOSTILE_SCALAR.map(lambda v: toml({"t": {"k": v}}).split(" = ", 1)[1].strip())
    return st.one_of(scalar, st.tuples(st.integers(1, depth), scalar).map(lambda t: "[" * t[0] + t[1] + "]" * t[0]),
                     st.lists(scalar, max_size=5).map(lambda v: "[" + ", ".join(v) + "]"))


KEYS = ["geometry.proximal_mm", "geometry.distal_mm", "geometry.base_radius_mm", "geometry.platform_radius_mm",
        "geometry.base_points_mm", "limits.max_velocity_deg_s", "limits.max_acceleration_deg_s2",
        "limits.max_jerk_deg_s3", "limits.joint_min_deg", "limits.joint_max_deg", "planning.reach_margin_mm",
        "planning.type2_min", "needle.tip_mm", "needle.axis_deg", "needle.length_mm", "robot.name",
        "robot.joint_names", "assembly.working_mode", "assembly.type2_sign", "collision.link_radius_mm",
        "geometry.unknown_key", "nonsense.table_key"]


@FUZZ
@given(changes=st.lists(st.tuples(st.sampled_from(KEYS), hostile_value(3000)), min_size=1, max_size=4))
def test_hostile_values_in_a_robot_file(changes: list[tuple[str, str]], tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    tables: dict[str, dict[str, str]] = {"geometry": {k: repr(v) for k, v in GEOMETRY.items()}}
    for key, text in changes:
        table, name = key.split(".")
        tables.setdefault(table, {})[name] = text
        if name == "base_points_mm":
            tables["geometry"].pop("base_radius_mm", None)
    body = "".join(f"[{t}]\n" + "".join(f"{k} = {v}\n" for k, v in kv.items()) for t, kv in tables.items())
    p = tmp_path / "robot.toml"
    p.write_text(body)
    code, out, err = run_in_process(capsys, ["ik", "10,-20,5", "--robot", str(p)])
    assert_clean(code, out, err)


HOSTILE_NUMBER = st.one_of(st.floats().map(repr), st.integers(-10 ** 30, 10 ** 30).map(str),
                           st.sampled_from(["1e-300", "-1e-300", "1e308", "4.9e-324", "-0", "1e400", "0x10", "1_0"]))


@FUZZ
@given(rate=HOSTILE_NUMBER)
def test_hostile_rate(rate: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = Path(tempfile.mkdtemp(dir=tmp_path)) / "p.csv"
    code, o, err = run_in_process(capsys, ["plan", "--from", "0,0,0", "--to", "5,5,1", "--rate", rate,
                                           "--out", str(out)])
    assert_clean(code, o, err)
    assert out.exists() == (code == 0)
    if code == 0:
        assert out.read_text().count("\n") - 1 <= MAX_ROWS


@FUZZ
@given(lo=HOSTILE_NUMBER, hi=HOSTILE_NUMBER, step=HOSTILE_NUMBER)
def test_hostile_grid(lo: str, hi: str, step: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_in_process(capsys, ["workspace", "--grid", f"{lo}:{hi}:{step}"])
    assert_clean(code, out, err)


@FUZZ
@given(pose=st.tuples(HOSTILE_NUMBER, HOSTILE_NUMBER, HOSTILE_NUMBER).map(",".join))
def test_hostile_pose(pose: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_in_process(capsys, ["ik", pose])
    assert_clean(code, out, err)


@pytest.mark.parametrize("special", ["/dev/zero", "/dev/urandom", "/dev/null", "fifo", "folder", "link-to-zero"])
@pytest.mark.parametrize("command", ["robot", "verify"])
def test_special_files(special: str, command: str, tmp_path: Path) -> None:
    path = {"fifo": str(tmp_path / "pipe"), "folder": str(tmp_path), "link-to-zero": str(tmp_path / "link")}.get(
        special, special)
    if special == "fifo":
        os.mkfifo(path)
    if special == "link-to-zero":
        os.symlink("/dev/zero", path)
    argv = ["verify", path] if command == "verify" else ["ik", "0,0,0", "--robot", path]
    res = cli(argv, tmp_path)
    assert_clean(res.returncode, res.stdout, res.stderr, expect=2)
    assert "not a regular file" in res.stderr
