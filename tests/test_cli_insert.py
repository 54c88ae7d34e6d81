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

JSON_KEYS = {"status", "entry_mm", "target_mm", "depth_mm", "mode", "duration_s", "phase_durations_s", "phases",
             "max_line_error_mm", "min_reach_margin_mm", "min_type2_index", "min_clearance_mm", "closest", "dwell_s"}
BASE = ["insert", "--target", "10,40"]
REPO = Path(__file__).resolve().parents[1]
NEEDLE_ROBOT = str(REPO / "examples" / "data" / "needle_robot.toml")
BODY = "-70,-250:70,-250:120,-265:160,-300:170,-350:150,-410:90,-455:0,-470:-90,-455:-150,-410:-170,-350:-160,-300:-120,-265"
PATIENT = ["--robot", NEEDLE_ROBOT, "--body", BODY, "--avoid", "0,-300,4",
           "--avoid-polygon", "-75,-262:-45,-262:-40,-300:-70,-310"]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One full run with every output (module-scoped: planned once): a body, two keep-outs, the
    entry chosen on the body's outline, a dwell and the retraction."""
    d = tmp_path_factory.mktemp("insert")
    files = {k: d / n for k, n in (("csv", "ins.csv"), ("json", "traj.json"), ("joints", "j.png"),
                                  ("margins", "m.png"), ("path", "p.png"), ("stdout", "out.txt"))}
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = cli.main(["insert", "--target", "20,-285", *PATIENT, "--retract", "--dwell", "1.5",
                         "--rate", "100", "--out", str(files["csv"]),
                         "--trajectory-json", str(files["json"]), "--plot-joints", str(files["joints"]),
                         "--plot-margins", str(files["margins"]), "--plot-path", str(files["path"])])
    assert code == 0
    files["stdout"].write_text(buf.getvalue())
    return files


def test_csv_columns_and_phases(outputs: dict[str, Path]) -> None:
    robot = Robot.from_toml(NEEDLE_ROBOT)
    header = outputs["csv"].read_text().splitlines()[0].split(",")
    assert header == list(STANDARD_COLUMNS) + ["tip_x_mm", "tip_y_mm", "needle_deg", "phase"]
    s = read_trajectory_csv(outputs["csv"])
    ph = s.extra["phase"]
    changes = [str(ph[0])] + [str(ph[k]) for k in range(1, len(ph)) if ph[k] != ph[k - 1]]
    assert changes == ["approach", "insert", "dwell", "retract"]
    assert np.allclose(s.poses[0], (0.0, 0.0, 0.0))
    dwell = np.flatnonzero(ph == "dwell")
    assert s.t_s[dwell[-1]] - s.t_s[dwell[0] - 1] == pytest.approx(1.5, abs=1e-9)
    assert np.ptp(s.poses[np.concatenate([[dwell[0] - 1], dwell])], axis=0).max() < 1e-9      # still
    # the file on its own passes the verifier (finite-difference jerk, given velocity/acceleration)
    rep = verify(robot, s, start=s.poses[0], goal=s.poses[-1])
    assert rep.ok, rep.reasons


def test_csv_tip_on_the_line_and_speed_limit(outputs: dict[str, Path]) -> None:
    robot = Robot.from_toml(NEEDLE_ROBOT)
    s = read_trajectory_csv(outputs["csv"])
    c, sn = np.cos(s.poses[:, 2]), np.sin(s.poses[:, 2])
    tx, ty = robot.needle.tip_mm
    tip = np.column_stack([s.poses[:, 0] + c * tx - sn * ty, s.poses[:, 1] + sn * tx + c * ty])
    assert np.allclose(tip, np.column_stack([s.extra["tip_x_mm"], s.extra["tip_y_mm"]]), atol=1e-9)
    on = s.extra["phase"] != "approach"
    target = np.array([20.0, -285.0])
    a = np.radians(s.extra["needle_deg"][on])
    assert np.ptp(a) < 1e-9                                     # fixed orientation along the line
    d = np.array([math.cos(a[0]), math.sin(a[0])])
    r = tip[on] - target
    assert np.max(np.abs(r[:, 0] * d[1] - r[:, 1] * d[0])) <= 0.01
    k = np.flatnonzero(s.extra["phase"] == "insert")
    speed = np.linalg.norm(np.diff(tip[k[0] - 1:k[-1] + 1], axis=0), axis=1) / np.diff(s.t_s[k[0] - 1:k[-1] + 1])
    assert np.max(speed) <= robot.needle.insertion_speed_mm_s
    # the tip enters the body (below y = -250 here) only on the line, never during the approach
    app = s.extra["phase"] == "approach"
    assert np.max(tip[app, 1]) > -250 and np.min(tip[app, 1]) > -250.0 - 1e-9


def test_plots_json_and_summary_written(outputs: dict[str, Path]) -> None:
    for k in ("joints", "margins", "path"):
        assert outputs[k].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads(outputs["json"].read_text())
    assert doc["joint_names"] == ["theta1", "theta2", "theta3"] and len(doc["points"]) > 100
    assert set(doc) == {"header", "joint_names", "points"}          # exactly the ROS 2 message
    end = doc["points"][-1]["time_from_start"]
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert cli.main(["insert", "--target", "20,-285", *PATIENT, "--retract", "--dwell", "1.5", "--json"]) == 0
    summary = json.loads(buf.getvalue())
    names = [p["name"] for p in summary["phases"]]
    assert names == ["approach", "insert", "dwell", "retract"]
    assert summary["phases"][0]["start_s"] == 0.0
    assert summary["phases"][-1]["end_s"] == pytest.approx(end["sec"] + end["nanosec"] * 1e-9, abs=1e-9)
    for a, b in zip(summary["phases"][:-1], summary["phases"][1:], strict=True):
        assert a["end_s"] == b["start_s"]
    text = outputs["stdout"].read_text()
    assert "phases: approach 0.000-" in text and "dwell" in text and "closest approach:" in text
    assert "entry chosen on the body's outline" in text and "NOT guarded" not in text
    assert "only through the entry" in text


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


def test_the_readmes_old_example_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    # the platform (centred on the default needle's tip) covers the keep-out at the start
    code, out, err = run(capsys, "insert", "--target", "-25,70", "--entry-segment", "-80,-30:80,-30", "--avoid",
                         "0,25,5")
    assert code == 3 and "the platform enters keep-out circle 1" in err and "NOT guarded" not in out + err
    # without the keep-out: the start has the needle tip inside the patient
    code, out, err = run(capsys, "insert", "--target", "-25,70", "--entry-segment", "-80,-30:80,-30")
    assert code == 3 and "needle tip 30.00 mm beyond the skin line" in err


def test_a_part_in_the_body_is_refused_with_the_modes(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "insert", "--target", "-30,-330", *PATIENT, "--mode", "+++", "--json")
    assert code == 3
    assert "leg 2 elbow (its links of radius 12 mm) enters the body by" in err
    assert "working modes in which every part stays out: +-+" in err
    assert json.loads(out)["status"] == "refused"


@pytest.mark.parametrize("argv, text", [
    (["--entry", "0,0", "--entry-segment", "1,2:3,4"], "at most one of"),
    ([], "give --entry X,Y or --entry-segment"),
    (["--body", "0,0:1,0"], "at least 3 points"),
    (["--body", "0,0:10,0:0,10:10,10"], "crosses itself"),
    (["--body", "-50,-10:50,-10:0,60", "--entry", "0,5"], "must lie on the skin within 0.5 mm"),
    (["--body", "-50,-10:50,-10:0,60", "--entry-segment", "-50,-10:10,30"], "does not run along"),
    (["--entry", "0,0", "--avoid-polygon", "1,2:3,4"], "at least 3 points"),
    (["--entry", "0,0", "--dwell", "-1"], "must be >= 0"),
    (["--entry", "0,0", "--dwell", "5000"], "at most 3600 s"),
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
    (["--entry", "0,0", "--velocity-scaling", "0"], "--velocity-scaling"),
    (["--entry", "0,0", "--jerk-scaling", "1.5"], "--jerk-scaling"),
    (["--entry", "0,0", "--deadline", "-1"], "--deadline"),
    (["--entry", "0,0", "--objective", "fast"], "--objective"),
    (["--entry", "0,0", "--near", "0,0,0"], "--near goes with --from-joints"),
    (["--entry", "0,0", "--from-joints", "1,2"], "expected 3 numbers"),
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


def test_speed_scaling_runs_every_moving_phase_exactly_twice_as_long(capsys: pytest.CaptureFixture[str],
                                                                     tmp_path: Path) -> None:
    args = [*BASE, "--entry", "0,0", "--retract", "--dwell", "0.5", "--json"]
    code, out, _ = run(capsys, *args)
    assert code == 0
    full = json.loads(out)
    csv = tmp_path / "slow.csv"
    code, out, _ = run(capsys, *args, "--velocity-scaling", "0.5", "--acceleration-scaling", "0.25",
                       "--jerk-scaling", "0.125", "--out", str(csv))
    assert code == 0
    slow = json.loads(out)
    for phase in ("approach", "insert", "retract"):
        assert slow["phase_durations_s"][phase] == pytest.approx(2.0 * full["phase_durations_s"][phase], rel=1e-9)
    assert slow["dwell_s"] == pytest.approx(0.5)
    assert slow["max_tip_speed_mm_s"] <= 0.5 * full["max_tip_speed_mm_s"] * (1 + 1e-6)
    smp = read_trajectory_csv(csv)
    limit = np.asarray(Robot.default().limits.max_velocity_rad_s)
    assert np.all(np.max(np.abs(smp.dtheta_rad_s), axis=0) <= 0.5 * limit * (1 + 1e-6))


def test_an_insertion_starts_at_the_encoders_angles_turns_included(capsys: pytest.CaptureFixture[str],
                                                                   tmp_path: Path) -> None:
    csv = tmp_path / "joints.csv"
    code, _, err = run(capsys, *BASE, "--entry", "0,0", "--retract", "--from-joints", "463.72,-16.28,-136.28",
                       "--out", str(csv))
    assert code == 0, err
    smp = read_trajectory_csv(csv)
    assert np.degrees(smp.theta_rad[0]).tolist() == pytest.approx([463.72, -16.28, -136.28], abs=1e-9)
    # continuous: no step of more than a few degrees between rows anywhere
    assert float(np.max(np.abs(np.diff(smp.theta_rad, axis=0)))) < math.radians(5.0)
    robot = Robot.default()
    rep = verify(robot, smp, mode="+++")
    assert rep.ok, rep.reasons
    # the library: the same start as a JointState gives the same first angles
    import needleplan as npl

    res = npl.plan_insertion(robot, (10.0, 40.0), entry=(0.0, 0.0), retract=True,
                             start=npl.JointState.from_deg(463.72, -16.28, -136.28))
    first = res.samples(250.0).theta_rad[0]
    assert np.degrees(first).tolist() == pytest.approx([463.72, -16.28, -136.28], abs=1e-9)
    with pytest.raises(npl.InputError, match="joint start fixes the working mode"):
        npl.plan_insertion(robot, (10.0, 40.0), entry=(0.0, 0.0), mode="auto",
                           start=npl.JointState.from_deg(463.72, -16.28, -136.28))
