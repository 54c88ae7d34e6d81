"""`needleplan ik` and `needleplan fk`: output, JSON shapes, exit codes, messages."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from needleplan import cli
from needleplan import kinematics as kin
from needleplan.robot import Robot

SIX_MODES = "163.5579,39.0496,-104.6622"


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _robot_file(tmp_path: Path, text: str) -> str:
    p = tmp_path / "robot.toml"
    p.write_text(text, encoding="utf-8")
    return str(p)


# ---------------------------------------------------------------------------------------
# ik
# ---------------------------------------------------------------------------------------
def test_ik_table_matches_seed(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "ik", "0,0,0")
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert "x = 0.00 mm" in lines[0] and "phi = 0.00 deg" in lines[0] and "reachable" in lines[0]
    body = "\n".join(lines[2:])
    for want in ("103.72", "117.19", "-163.72", "-117.19", "-16.28", "76.28", "-136.28", "-43.72", "120.00"):
        assert want in body
    assert len(lines) == 2 + 6          # header, column titles, 2 rows per leg


def test_ik_json_shape(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "ik", "60,60,30", "--json")
    assert code == 0
    doc = json.loads(out)
    assert set(doc) == {"schema_version", "status", "command", "pose", "reachable", "legs"}
    assert (doc["schema_version"], doc["status"], doc["command"]) == (1, "ok", "ik")
    assert doc["pose"] == {"x_mm": 60.0, "y_mm": 60.0, "phi_deg": 30.0}
    assert doc["reachable"] is True
    assert [leg["leg"] for leg in doc["legs"]] == [1, 2, 3]
    for leg in doc["legs"]:
        assert set(leg) == {"leg", "reachable", "margin_mm", "solutions"}
        assert leg["reachable"] is True and leg["margin_mm"] > 0
        assert set(leg["solutions"]) == {"+", "-"}
        for s in leg["solutions"].values():
            assert set(s) == {"theta_deg", "psi_deg"}
    assert doc["legs"][0]["solutions"]["+"]["theta_deg"] == pytest.approx(69.19, abs=0.005)
    assert doc["legs"][1]["solutions"]["-"]["psi_deg"] == pytest.approx(-58.14, abs=0.005)
    assert doc["legs"][1]["margin_mm"] == pytest.approx(float(kin.ik(Robot.default(), kin.Pose.from_deg(60, 60, 30)).margin_mm[1]))


def test_ik_negative_numbers(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "ik", "-30,20,-10", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["pose"] == {"x_mm": -30.0, "y_mm": 20.0, "phi_deg": -10.0}
    theta = kin.ik(Robot.default(), kin.Pose.from_deg(-30, 20, -10)).theta_rad
    assert doc["legs"][2]["solutions"]["-"]["theta_deg"] == pytest.approx(math.degrees(theta[2, 1]))


def test_ik_unreachable_exit_3(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "ik", "200,0,0")
    assert code == 3
    assert "UNREACHABLE" in out
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "leg 2 is too far by 47.89 mm" in err


def test_ik_unreachable_too_close(capsys: pytest.CaptureFixture[str]) -> None:
    # leg 3's platform point P3 = (0, y + 130) right next to its base point B3 = (0, 290)
    code, out, err = run(capsys, "ik", "0,150,0", "--json")
    assert code == 3
    doc = json.loads(out)
    assert doc["reachable"] is False
    leg3 = doc["legs"][2]
    assert leg3["reachable"] is False and leg3["solutions"] is None
    assert leg3["margin_mm"] == pytest.approx(-30.0)        # d = 10 mm, |l1 - l2| = 40 mm
    assert "leg 3 is too close by 30.00 mm" in err
    assert "leg 1" not in err and "leg 2" not in err


def test_ik_unreachable_json_still_printed(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "ik", "200,0,0", "--json")
    assert code == 3
    doc = json.loads(out)
    assert doc["reachable"] is False
    assert [leg["reachable"] for leg in doc["legs"]] == [True, False, True]
    assert doc["legs"][1]["solutions"] is None
    assert doc["legs"][1]["margin_mm"] == pytest.approx(-47.89, abs=0.005)
    assert doc["legs"][0]["solutions"] is not None
    assert "leg 2" in err


def test_ik_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "robot.png"
    code, _, err = run(capsys, "ik", "60,60,30", "--plot", str(png))
    assert code == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["robot.png"]     # no temporary left


def test_ik_plot_refused_when_unreachable(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "robot.png"
    code, _, err = run(capsys, "ik", "200,0,0", "--plot", str(png))
    assert code == 3 and "no plot written" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("plot", ["robot.jpg", "missing_dir/robot.png"])
def test_ik_plot_bad_path(tmp_path: Path, capsys: pytest.CaptureFixture[str], plot: str) -> None:
    code, out, err = run(capsys, "ik", "0,0,0", "--plot", str(tmp_path / plot))
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err


def test_ik_with_robot_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _robot_file(tmp_path, "[geometry]\nbase_radius_mm = 290\nplatform_radius_mm = 130\n"
                                 "proximal_mm = 200\ndistal_mm = 150\n")
    code, out, _ = run(capsys, "ik", "0,0,0", "--robot", path, "--json")
    assert code == 0
    doc = json.loads(out)
    d = 290 - 130                           # coursework layout: P_i on the line CB -> B_i
    assert doc["legs"][0]["margin_mm"] == pytest.approx(min(350 - d, d - 50))


# ---------------------------------------------------------------------------------------
# Malformed input: exit 2, one line, no traceback
# ---------------------------------------------------------------------------------------
BAD_ROBOT = "[geometry]\nbase_radius_mm = 290\nplatform_radius_mm = 130\nproximal_mm = -1\ndistal_mm = 130\n"

BAD_INPUTS = [
    ("ik", "1,2"), ("ik", "a,b,c"), ("ik", "nan,0,0"), ("ik", "1,,2"), ("ik", "inf,0,0"),
    ("ik", "-inf,0,0"), ("ik", "1,2,3,4"), ("ik", ""), ("ik", "1e400,0,0"), ("ik", "1e7,0,0"),
    ("fk", "1,2"), ("fk", "x,0,0"), ("fk", "0,nan,0"), ("fk", "0,,0"), ("fk", "-inf,0,0"), ("fk", "1e9,0,0"),
]


@pytest.mark.parametrize(("cmd", "value"), BAD_INPUTS)
def test_malformed_input_exit_2(capsys: pytest.CaptureFixture[str], cmd: str, value: str) -> None:
    code, out, err = run(capsys, cmd, value)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.endswith("\n")
    assert "Traceback" not in err and "error" in err


@pytest.mark.parametrize("cmd", [["ik", "0,0,0"], ["fk", "0,0,0"]])
def test_missing_and_bad_robot_file(tmp_path: Path, capsys: pytest.CaptureFixture[str], cmd: list[str]) -> None:
    code, _, err = run(capsys, *cmd, "--robot", str(tmp_path / "none.toml"))
    assert code == 2 and "not found" in err and err.count("\n") == 1
    code, _, err = run(capsys, *cmd, "--robot", _robot_file(tmp_path, BAD_ROBOT))
    assert code == 2 and "geometry.proximal_mm" in err and err.count("\n") == 1
    code, _, err = run(capsys, *cmd, "--robot", _robot_file(tmp_path, "[geometry\n"))
    assert code == 2 and "TOML" in err and err.count("\n") == 1


def test_missing_argument_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "ik")
    assert code == 2 and err.count("\n") == 1


# ---------------------------------------------------------------------------------------
# fk
# ---------------------------------------------------------------------------------------
def test_fk_six_modes_table(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "fk", SIX_MODES)
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert "6 assembly modes" in lines[0]
    assert len(lines) == 2 + 6
    assert {ln.split()[4] for ln in lines[2:]} == {"+++", "+-+", "-++", "--+", "-+-", "---"}


def test_fk_json_shape(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "fk", SIX_MODES, "--json")
    assert code == 0
    doc = json.loads(out)
    assert set(doc) == {"schema_version", "status", "command", "theta_deg", "poses"}
    assert doc["theta_deg"] == [163.5579, 39.0496, -104.6622]
    assert len(doc["poses"]) == 6
    robot = Robot.default()
    for p in doc["poses"]:
        assert set(p) == {"x_mm", "y_mm", "phi_deg", "mode", "type2_index"}
        q = kin.Pose.from_deg(p["x_mm"], p["y_mm"], p["phi_deg"])
        np.testing.assert_allclose(np.degrees(kin.joint_angles(robot, q, p["mode"])), doc["theta_deg"], atol=1e-6)
        assert p["type2_index"] == pytest.approx(float(kin.type2_index(robot, q, p["mode"])), abs=1e-9)


def test_fk_of_ik_via_cli(capsys: pytest.CaptureFixture[str]) -> None:
    _, out, _ = run(capsys, "ik", "-30,20,-10", "--json")
    legs = json.loads(out)["legs"]
    theta = ",".join(f"{leg['solutions'][b]['theta_deg']!r}" for leg, b in zip(legs, "+-+", strict=True))
    code, out, _ = run(capsys, "fk", theta, "--json")
    assert code == 0
    hits = [p for p in json.loads(out)["poses"] if p["mode"] == "+-+"
            and abs(p["x_mm"] + 30) < 1e-6 and abs(p["y_mm"] - 20) < 1e-6 and abs(p["phi_deg"] + 10) < 1e-6]
    assert len(hits) == 1


def test_fk_no_assembly_exit_3(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "fk", "-90,10,-45")
    assert code == 3
    assert "0 assembly modes" in out
    assert "no assembly" in err and err.count("\n") == 1 and "Traceback" not in err
    code, out, err = run(capsys, "fk", "-90,10,-45", "--json")
    assert code == 3
    doc = json.loads(out)
    assert {k: doc[k] for k in ("schema_version", "status", "command", "theta_deg", "poses")} == {
        "schema_version": 1, "status": "refused", "command": "fk", "theta_deg": [-90.0, 10.0, -45.0], "poses": []}
    assert "no assembly" in doc["reason"] and doc["error"] == "AssemblyError"


# ---------------------------------------------------------------------------------------
# The console script and import cost
# ---------------------------------------------------------------------------------------
def test_help_does_not_import_numpy() -> None:
    code = "import sys; from needleplan import cli; cli.build_parser(); print('numpy' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False"


def _script() -> list[str]:
    exe = Path(sys.executable).with_name("needleplan")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "needleplan.cli"]


def test_console_script_ik_negative(tmp_path: Path) -> None:
    res = subprocess.run([*_script(), "ik", "-30,20,-10", "--json"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["pose"]["x_mm"] == -30.0


def test_console_script_fk_errors() -> None:
    res = subprocess.run([*_script(), "fk", "-90,10,-45"], capture_output=True, text=True)
    assert res.returncode == 3 and "no assembly" in res.stderr
    res = subprocess.run([*_script(), "fk", "a,b"], capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    res = subprocess.run([*_script(), "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "ik" in res.stdout and "fk" in res.stdout


# ---------------------------------------------------------------------------------------
# plots.robot.draw_robot (the figure behind --plot, reused by the path plot)
# ---------------------------------------------------------------------------------------
def _leg_lines(ax: object) -> list:
    return [ln for ln in ax.get_lines() if ln.get_marker() == "o"]  # type: ignore[attr-defined]


def test_draw_robot_both_solutions() -> None:
    from needleplan.plots.robot import draw_robot

    robot = Robot.default()
    pose = kin.Pose.from_deg(60, 60, 30)
    fig = draw_robot(robot, pose)
    ax = fig.axes[0]
    legs = _leg_lines(ax)
    assert len(legs) == 6
    assert sorted({ln.get_color() for ln in legs}) == ["magenta", "red"]
    sol = kin.ik(robot, pose)
    m = kin.elbow_points(robot, sol.theta_rad[:, 0])            # '+' elbows
    red = [ln for ln in legs if ln.get_color() == "red"]
    np.testing.assert_allclose([ln.get_xydata()[1] for ln in red], m, atol=1e-9)
    assert ax.get_xlabel() == "x (mm)" and ax.get_ylabel() == "y (mm)"
    assert "60.00" in ax.get_title() and "30.00 deg" in ax.get_title()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "solution 1 (+)" in labels and "solution 2 (-)" in labels


def test_draw_robot_one_working_mode_on_shared_axes() -> None:
    from needleplan.plots.robot import draw_robot

    robot = Robot.default()
    fig = draw_robot(robot, kin.Pose.from_deg(-40, -20, -15), modes="+-+", color="tab:blue", alpha=0.4, label="start")
    ax = fig.axes[0]
    again = draw_robot(robot, kin.Pose.from_deg(50, 40, 20), ax=ax, modes="+-+", color="tab:green",
                       label="goal", draw_base=False)
    assert again is fig
    legs = _leg_lines(ax)
    assert len(legs) == 6
    start = [ln for ln in legs if ln.get_label() == "start" or ln.get_color() == "tab:blue"]
    assert len(start) == 3 and all(ln.get_alpha() == 0.4 for ln in start)
    theta = kin.joint_angles(robot, kin.Pose.from_deg(-40, -20, -15), "+-+")
    np.testing.assert_allclose([ln.get_xydata()[1] for ln in start], kin.elbow_points(robot, theta), atol=1e-9)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "start" in labels and "goal" in labels


def test_draw_robot_refuses() -> None:
    from needleplan.errors import InputError, UnreachableError
    from needleplan.plots.robot import draw_robot

    robot = Robot.default()
    with pytest.raises(UnreachableError, match="leg 2 is too far"):
        draw_robot(robot, kin.Pose.from_deg(200, 0, 0))
    for bad in ("++", "x", ("+", "+-"), ()):
        with pytest.raises(InputError):
            draw_robot(robot, kin.Pose.from_deg(0, 0, 0), modes=bad)
