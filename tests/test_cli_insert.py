"""`needleplan insert`: files, JSON, summary, exit codes (in-process via cli.main)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from needleplan import cli
from needleplan.io import STANDARD_COLUMNS, read_trajectory_csv
from needleplan.robot import Robot
from needleplan.verification import verify

JSON_KEYS = {"status", "entry_mm", "target_mm", "depth_mm", "mode", "duration_s", "phase_durations_s",
             "max_line_error_mm", "min_reach_margin_mm", "min_type2_index", "min_clearance_mm"}
BASE = ["insert", "--target", "10,40"]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One full run with every output (module-scoped: planned once)."""
    d = tmp_path_factory.mktemp("insert")
    files = {k: d / n for k, n in (("csv", "ins.csv"), ("json", "traj.json"), ("joints", "j.png"),
                                  ("margins", "m.png"), ("path", "p.png"))}
    code = cli.main(BASE + ["--entry-segment", "-40,0:40,-10", "--avoid", "0,20,5", "--retract",
                            "--from", "-10,5,-5", "--rate", "100", "--out", str(files["csv"]),
                            "--trajectory-json", str(files["json"]), "--plot-joints", str(files["joints"]),
                            "--plot-margins", str(files["margins"]), "--plot-path", str(files["path"])])
    assert code == 0
    return files


def test_csv_columns_and_phases(outputs: dict[str, Path], robot: Robot) -> None:
    header = outputs["csv"].read_text().splitlines()[0].split(",")
    assert header == list(STANDARD_COLUMNS) + ["tip_x_mm", "tip_y_mm", "needle_deg", "phase"]
    s = read_trajectory_csv(outputs["csv"])
    ph = s.extra["phase"]
    assert set(ph.tolist()) == {"approach", "insert", "retract"}
    assert ph[0] == "approach" and ph[-1] == "retract"
    assert np.allclose(s.poses[0], (-10.0, 5.0, math.radians(-5.0)))
    # the file on its own passes the verifier (finite-difference jerk, given velocity/acceleration)
    rep = verify(robot, s, start=s.poses[0], goal=s.poses[-1])
    assert rep.ok, rep.reasons


def test_csv_tip_on_the_line_and_speed_limit(outputs: dict[str, Path], robot: Robot) -> None:
    s = read_trajectory_csv(outputs["csv"])
    tip = np.column_stack([s.poses[:, 0], s.poses[:, 1]])      # default needle: the tip is the centre
    assert np.allclose(tip, np.column_stack([s.extra["tip_x_mm"], s.extra["tip_y_mm"]]), atol=1e-9)
    on = s.extra["phase"] != "approach"
    target = np.array([10.0, 40.0])
    # the entry is where the tip crosses... recover it: the line through T along the needle direction
    a = np.radians(s.extra["needle_deg"][on])
    assert np.ptp(a) < 1e-9                                     # fixed orientation along the line
    d = np.array([math.cos(a[0]), math.sin(a[0])])
    r = tip[on] - target
    assert np.max(np.abs(r[:, 0] * d[1] - r[:, 1] * d[0])) <= 0.01
    k = np.flatnonzero(s.extra["phase"] == "insert")
    speed = np.linalg.norm(np.diff(tip[k[0] - 1:k[-1] + 1], axis=0), axis=1) / np.diff(s.t_s[k[0] - 1:k[-1] + 1])
    assert np.max(speed) <= robot.needle.insertion_speed_mm_s


def test_plots_and_json_written(outputs: dict[str, Path]) -> None:
    for k in ("joints", "margins", "path"):
        assert outputs[k].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads(outputs["json"].read_text())
    assert doc["joint_names"] == ["theta1", "theta2", "theta3"] and len(doc["points"]) > 100


def test_json_summary(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, *BASE, "--entry", "0,0", "--json", "--standoff", "5")
    assert code == 0 and err == ""
    doc = json.loads(out)
    assert JSON_KEYS <= set(doc)
    assert doc["status"] == "ok" and doc["entry_mm"] == [0.0, 0.0] and doc["target_mm"] == [10.0, 40.0]
    assert math.isclose(doc["depth_mm"], math.hypot(10, 40))
    assert list(doc["phase_durations_s"]) == ["approach", "insert"]
    assert math.isclose(doc["duration_s"], sum(doc["phase_durations_s"].values()))
    assert doc["max_line_error_mm"] <= 0.01 and doc["min_clearance_mm"] is None
    assert len(doc["min_reach_margin_mm"]) == 3 and min(doc["min_reach_margin_mm"]) >= 5.0   # per leg
    assert doc["min_type2_index"] >= 0.2 and doc["schema_version"] == 1 and doc["command"] == "insert"
    assert doc["standoff_mm"] == 5.0


def test_text_summary(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, *BASE, "--entry-segment", "-40,0:40,-10", "--avoid", "0,20,5", "--mode", "auto")
    assert code == 0
    assert "insertion: entry (40.00, -10.00) mm -> target (10.00, 40.00) mm" in out
    assert "keep-out clearance" in out and "runner-up region" in out


@pytest.mark.parametrize("argv, text", [
    (["--entry", "0,0", "--entry-segment", "1,2:3,4"], "exactly one of"),
    ([], "exactly one of"),
    (["--entry", "0,x"], "'x' is not a number"),
    (["--entry", "0,nan"], "not a finite number"),
    (["--entry", "0,0,0"], "expected 2 numbers"),
    (["--entry-segment", "1,2"], "X1,Y1:X2,Y2"),
    (["--entry-segment", "1,2:3"], "expected 2 numbers"),
    (["--entry", "0,0", "--avoid", "1,2,0"], "radius must be > 0"),
    (["--entry", "0,0", "--avoid", "1,2"], "expected 3 numbers"),
    (["--entry", "0,0", "--standoff", "-1"], "must be >= 0"),
    (["--entry", "0,0", "--from", "0,0"], "expected 3 numbers"),
    (["--entry", "0,0", "--mode", "++"], "working mode"),
    (["--entry", "0,0", "--rate", "0"], "--rate"),
    (["--entry", "0,0", "--plot-path", "x.svg"], "must end in .png"),
    (["--entry", "0,0", "--out", "/no/such/folder/a.csv"], "does not exist"),
])
def test_malformed_input_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str], text: str) -> None:
    code, out, err = run(capsys, *BASE, *argv)
    assert code == 2 and text in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_same_file_twice_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = str(tmp_path / "a.png")
    code, _, err = run(capsys, *BASE, "--entry", "0,0", "--plot-joints", p, "--plot-path", p)
    assert code == 2 and "also the file of --plot-joints" in err


@pytest.mark.parametrize("argv, text", [
    (["--target", "0,250", "--entry-segment", "-40,0:40,0"], "leg 1 is too far from depth"),
    (["--target", "0,116", "--entry", "0,90"], "leg 3 reach margin drops to 4.00 mm"),
    (["--target", "0,40", "--entry", "0,0", "--from", "-35.13459872,-2.36944409,44.0707", "--mode", "+++"],
     "opposite sides of a type-2 singularity"),
    (["--target", "10,40", "--entry-segment", "5,0:5,0"], "zero length"),
    (["--target", "10,40", "--entry-segment", "-40,0:40,0", "--avoid", "10,30,12"],
     "circle 1 (centre (10, 30) mm, radius 12 mm)"),
])
def test_refusals_exit_3_and_write_nothing(capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str],
                                           text: str) -> None:
    out_csv = tmp_path / "never.csv"
    code, out, err = run(capsys, "insert", *argv, "--out", str(out_csv), "--json")
    assert code == 3 and text in err and "refused" in err
    assert not out_csv.exists() and list(tmp_path.iterdir()) == []
    doc = json.loads(out)
    assert doc["status"] == "refused" and text in doc["reason"]


def test_negative_numbers_as_written(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "insert", "--target", "-10,40", "--entry", "-5,-2", "--from", "-20,-10,-5", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["entry_mm"] == [-5.0, -2.0] and doc["target_mm"] == [-10.0, 40.0]
