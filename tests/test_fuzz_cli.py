"""Fuzzed command lines and robot files: malformed input exits 2 with one line on stderr.

Every subcommand (ik, fk, workspace, plan, insert, verify) gets hypothesis-generated
command lines built from a valid one by applying one or more defects, each malformed on its
own (junk in a number, NaN, inf, empty fields, huge values, wrong counts, unknown flags,
missing required arguments, bad modes, bad rates, bad or unwritable file paths). Robot files
are generated from the coursework robot's tables with defects (unknown keys, wrong types, NaN,
negative lengths, wrong shapes, missing tables, broken TOML, non-UTF-8 bytes). Each case must
exit 2, print exactly one line on stderr and nothing on stdout, never a traceback, and write
no file. Mixed cases (random but well-formed numbers) may be answered (0) or refused (3),
again with at most one line and no traceback.

The CLI runs in this process (``needleplan.cli.main``) for speed; a few cases go through a
real subprocess.
"""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from needleplan.cli import main
from needleplan.robot import Robot

FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

# ---------------------------------------------------------------------------------------
# Building blocks
# ---------------------------------------------------------------------------------------
#: Texts that are not a finite number (float() refuses them, or gives NaN / inf). Note that
#: float() accepts "1_0" and non-ASCII digits, so those are not here.
NOT_A_NUMBER = st.one_of(
    st.sampled_from(["", " ", "nan", "NaN", "-nan", "inf", "-inf", "+inf", "Infinity", "1e999", "-1e400",
                     "abc", "1.2.3", "1e", "e5", "--", "0x10", "1,5", "1 2", "one", "None", "∞", "1e+", ".",
                     "+-1", "1..0", "12abc", "nan(0)", "[1]", "'1'"]),
    st.text(alphabet="abcxyz!?#$%&*()[]{}<>;'\"", min_size=1, max_size=6),
    st.builds(lambda a, b: f"{a}{b}", st.integers(-999, 999), st.sampled_from(["mm", "deg", "x", "#", "e", "%"])),
)
GOOD_NUMBER = st.floats(-50.0, 50.0, allow_nan=False).map(lambda v: f"{v:.3f}")
HUGE = st.sampled_from(["1e7", "-2e9", "1e300", "-1e308", "12345678901"])


def bad_tuple(count: int) -> st.SearchStrategy[str]:
    """A comma-separated tuple that is malformed by construction: a junk field, a wrong
    count, empty fields or a huge value."""
    junk = st.tuples(st.lists(GOOD_NUMBER, min_size=count, max_size=count), st.integers(0, count - 1),
                     NOT_A_NUMBER).map(lambda t: ",".join(t[0][:t[1]] + [t[2]] + t[0][t[1] + 1:]))
    wrong_count = st.integers(0, 6).filter(lambda n: n != count).flatmap(
        lambda n: st.lists(GOOD_NUMBER, min_size=n, max_size=n).map(",".join))
    huge = st.tuples(st.lists(GOOD_NUMBER, min_size=count, max_size=count), st.integers(0, count - 1),
                     HUGE).map(lambda t: ",".join(t[0][:t[1]] + [t[2]] + t[0][t[1] + 1:]))
    seps = st.lists(GOOD_NUMBER, min_size=count, max_size=count).flatmap(
        lambda v: st.sampled_from([";".join(v), " ".join(v), ",".join(v) + ",", "," + ",".join(v),
                                   ",,".join(v)]))
    return st.one_of(junk, wrong_count, huge, seps)


BAD_MODE = st.one_of(st.sampled_from(["", "++", "++++", "+-*", "abc", "AUTO", "auto2", "0", "+ +", "+++-",
                                      "pos", "---,", "1-1"]),
                     st.text(alphabet="+-01xa ", min_size=1, max_size=5).filter(
                         lambda s: s.strip() not in {"auto"} and not (len(s.strip()) == 3 and set(s.strip()) <= set("+-"))))
BAD_RATE = st.one_of(NOT_A_NUMBER, st.sampled_from(["0", "-1", "-0.5", "1e9", "100001", "0.0", "-inf"]))
UNKNOWN_FLAG = st.sampled_from(["--bogus", "--frobnicate", "-x", "--robot-file", "--speedy", "--verbose-x",
                                "--Out", "--FROM"])


class Case:
    """A command line as an ordered map option -> value (None: a flag without value),
    plus the files it would write."""

    def __init__(self, command: str, positional: list[str], options: dict[str, str | None]) -> None:
        self.command = command
        self.positional = positional
        self.options = dict(options)
        self.extra: list[str] = []

    def argv(self) -> list[str]:
        out = [self.command, *self.positional]
        for k, v in self.options.items():
            out.append(k)
            if v is not None:
                out.append(v)
        return out + self.extra


Defect = Callable[[Case, Any], None]


def set_option(name: str) -> Callable[[Case, Any], None]:
    def apply(case: Case, value: Any) -> None:
        case.options[name] = value
    return apply


def set_positional(case: Case, value: Any) -> None:
    case.positional = [value]


def drop_positional(case: Case, _: Any) -> None:
    case.positional = []


def drop(name: str) -> Callable[[Case, Any], None]:
    def apply(case: Case, _: Any) -> None:
        case.options.pop(name, None)
    return apply


def drop_entries(case: Case, _: Any) -> None:
    case.options.pop("--entry", None)
    case.options.pop("--entry-segment", None)


def both_entries(case: Case, _: Any) -> None:
    case.options["--entry"] = "0,0"
    case.options["--entry-segment"] = "-40,0:40,-10"


def add_unknown(case: Case, value: Any) -> None:
    case.extra += [value, "1"]


def add_positional(case: Case, value: Any) -> None:
    case.extra += [value, value]            # two: still one too many when the positional is dropped


def run_case(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def assert_malformed(code: int, out: str, err: str, argv: list[str]) -> None:
    assert code == 2, (argv, code, out, err)
    assert "Traceback" not in err and "Traceback" not in out
    assert err.endswith("\n") and err.count("\n") == 1 and err.strip(), (argv, err)
    assert out == "", (argv, out)


def fresh_dir(tmp_path: Path) -> Path:
    return Path(tempfile.mkdtemp(dir=tmp_path))


def defects_strategy(table: list[tuple[Defect, st.SearchStrategy[Any]]]) -> st.SearchStrategy[list[tuple[Defect, Any]]]:
    one = st.sampled_from(range(len(table))).flatmap(lambda i: table[i][1].map(lambda v, i=i: (table[i][0], v)))
    return st.lists(one, min_size=1, max_size=3)


# ---------------------------------------------------------------------------------------
# Command lines, per subcommand (each defect is malformed on its own)
# ---------------------------------------------------------------------------------------
MISSING_FOLDER = "no_such_folder/out"

IK_DEFECTS: list[tuple[Defect, st.SearchStrategy[Any]]] = [
    (set_positional, bad_tuple(3)),
    (drop_positional, st.none()),
    (set_option("--plot"), st.sampled_from(["x.txt", "x.png.csv", "x", ".png"]).map(lambda s: "@" + s)),
    (set_option("--plot"), st.just("@" + MISSING_FOLDER + ".png")),
    (set_option("--robot"), st.sampled_from(["@missing.toml", "@"])),
    (add_unknown, UNKNOWN_FLAG),
    (add_positional, st.just("1,2,3")),
]

FK_DEFECTS: list[tuple[Defect, st.SearchStrategy[Any]]] = [
    (set_positional, bad_tuple(3)),
    (drop_positional, st.none()),
    (set_option("--robot"), st.sampled_from(["@missing.toml", "@"])),
    (add_unknown, UNKNOWN_FLAG),
    (add_positional, st.just("1,2,3")),
]

BAD_GRID = st.one_of(bad_tuple(3).map(lambda s: s.replace(",", ":")),
                     st.sampled_from(["-10:10:0", "-10:10:-1", "10:-10:1", "5:5:1", "-180:180:0.001",
                                      "-1e7:1e7:1", "0:1:nan", "-10,10,1", "-10:10"]))
WORKSPACE_DEFECTS: list[tuple[Defect, st.SearchStrategy[Any]]] = [
    (set_option("--grid"), BAD_GRID),
    (set_option("--phi"), st.one_of(NOT_A_NUMBER.filter(lambda s: "," not in s),    # "1,5" is two angles
                                    st.sampled_from(["1000", "-721", "1,2,,3", "0,nan"]))),
    (set_option("--range"), st.one_of(BAD_GRID, st.sampled_from(["-800:0:1", "0:90:0", "0:10:-1", "0:360:1e-6"]))),
    (set_option("--mode"), BAD_MODE.filter(lambda s: s.strip() != "")),
    (set_option("--mode"), st.just("auto")),                    # workspace takes an explicit mode only
    (set_option("--plot"), st.sampled_from(["@x.txt", "@x", "@" + MISSING_FOLDER + ".png"])),
    (set_option("--robot"), st.sampled_from(["@missing.toml", "@"])),
    (add_unknown, UNKNOWN_FLAG),
    (add_positional, st.just("0")),
]

PLAN_DEFECTS: list[tuple[Defect, st.SearchStrategy[Any]]] = [
    (set_option("--from"), bad_tuple(3)),
    (set_option("--to"), bad_tuple(3)),
    (drop("--from"), st.none()),
    (drop("--to"), st.none()),
    (set_option("--mode"), BAD_MODE),
    (set_option("--rate"), BAD_RATE),
    (set_option("--out"), st.sampled_from(["@x.txt", "@x.png", "@.csv", "@" + MISSING_FOLDER + ".csv", "@"])),
    (set_option("--plot-path"), st.sampled_from(["@x.csv", "@x", "@" + MISSING_FOLDER + ".png"])),
    (set_option("--trajectory-json"), st.sampled_from(["@x.csv", "@out.csv", "@" + MISSING_FOLDER + ".json"])),
    (set_option("--robot"), st.sampled_from(["@missing.toml", "@"])),
    (add_unknown, UNKNOWN_FLAG),
    (add_positional, st.just("extra")),
]

INSERT_DEFECTS: list[tuple[Defect, st.SearchStrategy[Any]]] = [
    (set_option("--target"), bad_tuple(2)),
    (drop("--target"), st.none()),
    (set_option("--entry"), bad_tuple(2)),
    (drop_entries, st.none()),                                    # neither entry nor segment
    (both_entries, st.none()),                                    # both
    (set_option("--entry-segment"), st.one_of(                    # a malformed segment
        st.sampled_from(["-40,0", "-40,0:40", "1,2:3,4:5,6", ":", "a,b:c,d", "-40,0;40,-10"]),
        bad_tuple(2).map(lambda s: f"{s}:1,2"))),
    (set_option("--avoid"), st.one_of(bad_tuple(3), st.sampled_from(["0,20,0", "0,20,-5", "0,20", "0,20,1e7"]))),
    (set_option("--clearance"), st.one_of(NOT_A_NUMBER, st.sampled_from(["-1", "1e7", "1,2"]))),
    (set_option("--standoff"), st.one_of(NOT_A_NUMBER, st.sampled_from(["-0.5", "2e6", "1,2"]))),
    (set_option("--from"), bad_tuple(3)),
    (set_option("--mode"), BAD_MODE),
    (set_option("--rate"), BAD_RATE),
    (set_option("--out"), st.sampled_from(["@", "@" + MISSING_FOLDER + ".csv"])),
    (set_option("--plot-joints"), st.sampled_from(["@x.csv", "@" + MISSING_FOLDER + ".png"])),
    (set_option("--trajectory-json"), st.sampled_from(["@out.csv", "@" + MISSING_FOLDER + ".json"])),
    (set_option("--robot"), st.sampled_from(["@missing.toml", "@"])),
    (add_unknown, UNKNOWN_FLAG),
    (add_positional, st.just("extra")),
]

VERIFY_DEFECTS: list[tuple[Defect, st.SearchStrategy[Any]]] = [
    (set_positional, st.sampled_from(["@missing.csv", "@", "@bad.csv"])),
    (drop_positional, st.none()),
    (set_option("--mode"), BAD_MODE),
    (set_option("--robot"), st.sampled_from(["@missing.toml", "@"])),
    (add_unknown, UNKNOWN_FLAG),
]

BASES: dict[str, Callable[[], Case]] = {
    "ik": lambda: Case("ik", ["10,-20,5"], {"--plot": "@out.png"}),
    "fk": lambda: Case("fk", ["102.16,-27.88,-133.84"], {}),
    "workspace": lambda: Case("workspace", [], {"--grid": "-150:150:30", "--phi": "0", "--plot": "@out.png"}),
    "plan": lambda: Case("plan", [], {"--from": "0,0,0", "--to": "60,60,30", "--out": "@out.csv",
                                      "--plot-joints": "@out.png"}),
    "insert": lambda: Case("insert", [], {"--target": "10,40", "--entry": "0,0", "--out": "@out.csv",
                                          "--plot-path": "@out.png"}),
    "verify": lambda: Case("verify", ["@good.csv"], {}),
}
DEFECTS = {"ik": IK_DEFECTS, "fk": FK_DEFECTS, "workspace": WORKSPACE_DEFECTS, "plan": PLAN_DEFECTS,
           "insert": INSERT_DEFECTS, "verify": VERIFY_DEFECTS}


def materialise(argv: list[str], folder: Path) -> list[str]:
    """'@name' stands for a path in ``folder`` (so every output lands in the test's folder)."""
    return [str(folder / a[1:]) if a.startswith("@") else a for a in argv]


class CsvText(str):
    def __repr__(self) -> str:                 # keep hypothesis' failure reports short
        return "<valid trajectory CSV>"


@pytest.fixture(scope="module")
def good_csv() -> str:
    """A valid trajectory CSV (the verify command's valid base)."""
    from needleplan import plan
    from needleplan.io import samples_to_csv_text

    r = plan(Robot.default(), (0.0, 0.0, 0.0), (20.0, 10.0, 0.1))
    return CsvText(samples_to_csv_text(r.sample_rate(50.0)))


@pytest.mark.parametrize("command", list(BASES))
def test_valid_base_command_works(command: str, tmp_path: Path, good_csv: str,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    """The bases the defects are applied to are valid (so exit 2 is the defects' doing)."""
    (tmp_path / "good.csv").write_text(good_csv)
    argv = materialise(BASES[command]().argv(), tmp_path)
    code, out, err = run_case(capsys, argv)
    assert code == 0, err
    assert err == ""


def _fuzz(command: str, defects: list[tuple[Defect, Any]], tmp_path: Path, good_csv: str,
          capsys: pytest.CaptureFixture[str]) -> None:
    folder = fresh_dir(tmp_path)
    (folder / "good.csv").write_text(good_csv)
    (folder / "bad.csv").write_text("t_s,x_mm\n0,1\n")
    case = BASES[command]()
    for apply, value in defects:
        apply(case, value)
    argv = materialise(case.argv(), folder)
    before = sorted(p.name for p in folder.iterdir())
    code, out, err = run_case(capsys, argv)
    assert_malformed(code, out, err, argv)
    assert sorted(p.name for p in folder.iterdir()) == before, "a file was written"


@pytest.mark.parametrize("command", list(BASES))
@FUZZ
@given(data=st.data())
def test_malformed_command_line_exits_2(command: str, data: st.DataObject, tmp_path: Path, good_csv: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    defects = data.draw(defects_strategy(DEFECTS[command]))
    _fuzz(command, defects, tmp_path, good_csv, capsys)


# ---------------------------------------------------------------------------------------
# Robot files
# ---------------------------------------------------------------------------------------
def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def toml_text(data: dict[str, Any]) -> str:
    lines = []
    for name, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{name}]")
            lines += [f"{k} = {toml_value(v)}" for k, v in table.items()]
        else:
            lines.insert(0, f"{name} = {toml_value(table)}")
    return "\n".join(lines) + "\n"


def seed_tables() -> dict[str, Any]:
    return {
        "geometry": {"base_radius_mm": 290.0, "platform_radius_mm": 130.0, "proximal_mm": 170.0, "distal_mm": 130.0},
        "limits": {"max_velocity_deg_s": 30.0, "max_acceleration_deg_s2": 120.0, "max_jerk_deg_s3": 1200.0},
        "planning": {"reach_margin_mm": 5.0, "type2_min": 0.2},
        "needle": {"tip_mm": [0.0, 0.0], "axis_deg": 90.0, "insertion_speed_mm_s": 5.0},
    }


NOT_NUMBER_VALUES = st.sampled_from([math.nan, math.inf, -math.inf, "170", "abc", True, {}, {"a": 1}])
NON_POSITIVE = st.sampled_from([0.0, -1.0, -170.0, 0, -1e-9])
LEG_KEYS = [("geometry", "proximal_mm"), ("geometry", "distal_mm"), ("limits", "max_velocity_deg_s"),
            ("limits", "max_acceleration_deg_s2"), ("limits", "max_jerk_deg_s3")]
BAD_PER_LEG = st.one_of(NOT_NUMBER_VALUES, NON_POSITIVE,
                        st.sampled_from([[170.0, 170.0], [170.0] * 4, [], [[170.0, 170.0, 170.0]],
                                         [170.0, "x", 170.0], [170.0, math.nan, 170.0], [170.0, -1.0, 170.0]]))
BAD_POINTS = st.sampled_from([
    [[1.0, 2.0], [3.0, 4.0]], [[1.0, 2.0, 0.0], [3.0, 4.0, 0.0], [5.0, 6.0, 0.0]], [[0.0, 0.0]] * 3,
    [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], [[0.0, math.nan], [100.0, 0.0], [0.0, 100.0]], "points", 3.0,
    [[251.15, -145.0], [-251.15, -145.0], [0.0, "290"]], [], [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]],
])


def _set(t: str, k: str) -> Callable[[dict[str, Any], Any], None]:
    def apply(d: dict[str, Any], v: Any) -> None:
        d.setdefault(t, {})
        d[t][k] = v
    return apply


def _del_table(t: str) -> Callable[[dict[str, Any], Any], None]:
    def apply(d: dict[str, Any], _: Any) -> None:
        d.pop(t, None)
    return apply


def _del_key(t: str, k: str) -> Callable[[dict[str, Any], Any], None]:
    def apply(d: dict[str, Any], _: Any) -> None:
        d[t].pop(k, None)
        if k.endswith("_radius_mm"):   # the layout must go entirely, or another defect's
            d[t].pop(k.replace("_radius_mm", "_points_mm"), None)   # points could repair it
    return apply


def _points_instead(which: str) -> Callable[[dict[str, Any], Any], None]:
    def apply(d: dict[str, Any], v: Any) -> None:
        d["geometry"].pop(f"{which}_radius_mm", None)
        d["geometry"][f"{which}_points_mm"] = v
    return apply


def _both_layouts(d: dict[str, Any], _: Any) -> None:
    d["geometry"]["base_points_mm"] = [[251.15, -145.0], [-251.15, -145.0], [0.0, 290.0]]
    d["geometry"]["base_radius_mm"] = 290.0


def _table_to_scalar(d: dict[str, Any], v: Any) -> None:
    d[v[0]] = v[1]


def _joint_limits(d: dict[str, Any], v: Any) -> None:
    d["limits"].update(v)


IDENT = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12)
KNOWN = {"geometry": {"base_radius_mm", "platform_radius_mm", "base_points_mm", "platform_points_mm",
                      "proximal_mm", "distal_mm"},
         "limits": {"max_velocity_deg_s", "max_acceleration_deg_s2", "max_jerk_deg_s3", "joint_min_deg",
                    "joint_max_deg"},
         "planning": {"reach_margin_mm", "type2_min"},
         "needle": {"tip_mm", "axis_deg", "insertion_speed_mm_s", "insertion_acceleration_mm_s2",
                    "insertion_jerk_mm_s3"}}

ROBOT_DEFECTS: list[tuple[Callable[[dict[str, Any], Any], None], st.SearchStrategy[Any]]] = [
    *[(_set(t, k), BAD_PER_LEG) for t, k in LEG_KEYS],
    (_set("geometry", "base_radius_mm"), st.one_of(NOT_NUMBER_VALUES, NON_POSITIVE, st.just([290.0]))),
    (_set("geometry", "platform_radius_mm"), st.one_of(NOT_NUMBER_VALUES, NON_POSITIVE)),
    (_points_instead("base"), BAD_POINTS),
    (_points_instead("platform"), BAD_POINTS),
    (_both_layouts, st.none()),
    (_set("planning", "reach_margin_mm"), st.sampled_from([-1.0, -0.001, math.nan, math.inf, "5", True, [5.0]])),
    (_set("planning", "type2_min"), st.sampled_from([0.0, -0.2, 10.0, 11.0, math.nan, "0.2", False])),
    (_set("needle", "tip_mm"), st.sampled_from([[0.0], [0.0, 0.0, 0.0], "tip", [math.nan, 0.0], 0.0, [0.0, "1"]])),
    (_set("needle", "axis_deg"), st.sampled_from([math.nan, math.inf, "90", True, [90.0]])),
    (_set("needle", "insertion_speed_mm_s"), st.one_of(NOT_NUMBER_VALUES, NON_POSITIVE)),
    (_joint_limits, st.sampled_from([{"joint_min_deg": -90.0}, {"joint_max_deg": 90.0},
                                     {"joint_min_deg": 10.0, "joint_max_deg": -10.0},
                                     {"joint_min_deg": -200.0, "joint_max_deg": 90.0},
                                     {"joint_min_deg": [-90.0, -90.0], "joint_max_deg": [90.0, 90.0]},
                                     {"joint_min_deg": math.nan, "joint_max_deg": 90.0}])),
    (_del_table("geometry"), st.none()),
    (_del_key("geometry", "proximal_mm"), st.none()),
    (_del_key("geometry", "distal_mm"), st.none()),
    (_del_key("geometry", "base_radius_mm"), st.none()),
    (_del_key("geometry", "platform_radius_mm"), st.none()),
    (_table_to_scalar, st.tuples(st.sampled_from(["geometry", "limits", "planning", "needle"]),
                                 st.sampled_from([5, "x", [1, 2], True]))),
]


def _unknown_key(d: dict[str, Any], v: Any) -> None:
    table, key = v
    if table == "":
        d[key] = {"a": 1.0}
    else:
        d.setdefault(table, {})[key] = 1.0


UNKNOWN_KEY = st.tuples(st.sampled_from(["", "geometry", "limits", "planning", "needle"]), IDENT).filter(
    lambda v: v[1] not in (KNOWN.get(v[0], set()) | set(KNOWN)))
ROBOT_DEFECTS.append((_unknown_key, UNKNOWN_KEY))

BROKEN_TEXT = st.sampled_from([
    b"[geometry\nproximal_mm = 170\n", b"[geometry]\nproximal_mm = = 170\n", b"[geometry]\nproximal_mm = 1\nproximal_mm = 2\n",
    b"", b"\xff\xfe\x00g\x00", b"[geometry]\nbase_radius_mm = 290\xe9\n", b"geometry = \n", b"[[geometry]]\n",
    b"[geometry]\nproximal_mm = 170 mm\n", b"just text", b"[geometry]\ndistal_mm = 1_\n",
])


def robot_file_strategy() -> st.SearchStrategy[bytes]:
    def build(defects: list[tuple[Callable[[dict[str, Any], Any], None], Any]]) -> bytes:
        d = seed_tables()
        for k, (apply, v) in enumerate(defects):
            try:
                apply(d, v)
            except (TypeError, AttributeError, KeyError):
                assert k > 0                    # an earlier defect removed or replaced the table
        return toml_text(d).encode()

    one = st.sampled_from(range(len(ROBOT_DEFECTS))).flatmap(
        lambda i: ROBOT_DEFECTS[i][1].map(lambda v, i=i: (ROBOT_DEFECTS[i][0], v)))
    return st.one_of(st.lists(one, min_size=1, max_size=3).map(build), BROKEN_TEXT)


def test_seed_tables_are_valid(tmp_path: Path) -> None:
    p = tmp_path / "r.toml"
    p.write_text(toml_text(seed_tables()))
    assert Robot.from_toml(p) == Robot.default()


ROBOT_COMMANDS = {
    "ik": lambda f: ["ik", "10,-20,5", "--robot", f, "--plot", "@out.png"],
    "fk": lambda f: ["fk", "102.16,-27.88,-133.84", "--robot", f],
    "workspace": lambda f: ["workspace", "--grid", "-150:150:30", "--robot", f, "--plot", "@out.png"],
    "plan": lambda f: ["plan", "--from", "0,0,0", "--to", "60,60,30", "--robot", f, "--out", "@out.csv"],
    "insert": lambda f: ["insert", "--target", "10,40", "--entry", "0,0", "--robot", f, "--out", "@out.csv"],
    "verify": lambda f: ["verify", "@good.csv", "--robot", f],
}


@FUZZ
@given(text=robot_file_strategy(), command=st.sampled_from(list(ROBOT_COMMANDS)))
def test_malformed_robot_file_exits_2(text: bytes, command: str, tmp_path: Path, good_csv: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    folder = fresh_dir(tmp_path)
    (folder / "good.csv").write_text(good_csv)
    robot = folder / "robot.toml"
    robot.write_bytes(text)
    argv = materialise(ROBOT_COMMANDS[command](str(robot)), folder)
    before = sorted(p.name for p in folder.iterdir())
    code, out, err = run_case(capsys, argv)
    assert_malformed(code, out, err, argv)
    assert sorted(p.name for p in folder.iterdir()) == before


def test_robot_file_that_is_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_case(capsys, ["ik", "0,0,0", "--robot", str(tmp_path)])
    assert_malformed(code, out, err, [])


# ---------------------------------------------------------------------------------------
# Mixed cases: well-formed numbers, maybe answered, maybe refused
# ---------------------------------------------------------------------------------------
def assert_clean(code: int, err: str, argv: list[str]) -> None:
    assert "Traceback" not in err
    if code == 0:
        assert err == "", (argv, err)
    else:
        assert code == 3, (argv, code, err)
        assert err.count("\n") == 1 and err.strip(), (argv, err)


POSE = st.tuples(st.floats(-400, 400), st.floats(-400, 400), st.floats(-720, 720)).map(
    lambda p: ",".join(f"{v:.6g}" for v in p))


@FUZZ
@given(pose=POSE, json_flag=st.booleans())
def test_ik_any_pose(pose: str, json_flag: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = fresh_dir(tmp_path)
    argv = ["ik", pose, "--plot", str(folder / "r.png")] + (["--json"] if json_flag else [])
    code, out, err = run_case(capsys, argv)
    assert_clean(code, err, argv)
    assert (folder / "r.png").exists() == (code == 0)


@FUZZ
@given(theta=st.tuples(*[st.floats(-720, 720)] * 3).map(lambda t: ",".join(f"{v:.6g}" for v in t)))
def test_fk_any_angles(theta: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_case(capsys, ["fk", theta])
    assert_clean(code, err, ["fk", theta])


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(start=POSE, goal=POSE, mode=st.sampled_from(["auto", "+++", "-+-", "--+"]))
def test_plan_any_poses(start: str, goal: str, mode: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = fresh_dir(tmp_path)
    argv = ["plan", "--from", start, "--to", goal, "--mode", mode, "--out", str(folder / "p.csv")]
    code, out, err = run_case(capsys, argv)
    assert_clean(code, err, argv)
    assert (folder / "p.csv").exists() == (code == 0)


# ---------------------------------------------------------------------------------------
# A few through a real process
# ---------------------------------------------------------------------------------------
def _cli() -> list[str]:
    exe = Path(sys.executable).with_name("needleplan")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "needleplan.cli"]


@pytest.mark.parametrize("argv", [
    ["plan", "--from", "nan,0,0", "--to", "0,0,0"],
    ["plan", "--from", "0,0,0"],
    ["ik", "0,0,0", "--robot", "no_such_robot.toml"],
    ["insert", "--target", "1e999,0", "--entry", "0,0"],
    ["workspace", "--grid", "0:1:0"],
    ["verify", "no_such_file.csv"],
    ["fk", "--bogus", "1"],
])
def test_subprocess_malformed(argv: list[str], tmp_path: Path) -> None:
    res = subprocess.run([*_cli(), *argv], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert res.stderr.count("\n") == 1
    assert res.stdout == ""
    assert list(tmp_path.iterdir()) == []
