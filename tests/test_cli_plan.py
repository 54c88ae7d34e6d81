"""`needleplan plan`: summary, --json, CSV / JointTrajectory JSON / PNG outputs, negative
numbers, malformed input (exit 2, one line, nothing written) and refusals (exit 3, the
reason on stderr, nothing written or overwritten)."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from needleplan import kinematics as kin
from needleplan.cli import main
from needleplan.io import STANDARD_COLUMNS
from needleplan.planning import plan as npl_plan
from needleplan.planning.diagnosis import mode_violations, pose_violations
from needleplan.robot import Robot

SEED = ["--from", "0,0,0", "--to", "60,60,30"]
PNG = b"\x89PNG\r\n\x1a\n"


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(["plan", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    rc, out, err = run(capsys, *argv, "--json")
    assert rc == 0, err
    return json.loads(out)


def read_rows(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def files_in(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# ---------------------------------------------------------------------------------------
# success
# ---------------------------------------------------------------------------------------
def test_summary_has_units_and_agrees_with_json(capsys: pytest.CaptureFixture[str], robot: Robot) -> None:
    d = run_json(capsys, *SEED)
    rc, out, err = run(capsys, *SEED)
    assert rc == 0 and err == ""
    assert out.startswith(f"planned: mode {d['mode']} (the robot's)") and d["mode"] == "+++"
    assert f"duration: {d['duration_s']:.3f} s" in out
    assert f"path length: {d['path_length_mm']:.2f} mm" in out
    margins = ", ".join(f"{m:.2f}" for m in d["min_reach_margin_mm"])
    assert f"smallest reach margin per leg: {margins} mm (required 5 mm)" in out
    assert f"smallest |type-2 index|: {d['min_type2_index']:.4f} (required 0.2)" in out
    assert "plan time: " in out and " ms " in out
    # joint angles at the ends: the IK of the end poses in the plan's mode
    th0 = np.degrees(kin.joint_angles(robot, kin.Pose.from_deg(0, 0, 0), d["mode"]))
    th1 = np.degrees(kin.joint_angles(robot, kin.Pose.from_deg(60, 60, 30), d["mode"]))
    assert "start joint angles: theta = (" + ", ".join(f"{v:.2f}" for v in th0) + ") deg" in out
    assert "end joint angles:   theta = (" + ", ".join(f"{v:.2f}" for v in th1) + ") deg" in out
    assert "wrote" not in out


def test_json_document(capsys: pytest.CaptureFixture[str], robot: Robot) -> None:
    d = run_json(capsys, *SEED, "--rate", "50")
    required = {"schema_version", "status", "command", "mode", "duration_s", "path_length_mm",
                "min_reach_margin_mm", "min_type2_index", "plan_ms", "samples"}
    assert required <= set(d)
    assert d["schema_version"] == 1 and d["command"] == "plan"
    assert d["status"] == "ok" and d["mode"] == "+++" and d["mode_chosen"] == "robot"
    assert d["robot_mode"] == "+++" and d["mode_differs"] is False and d["recovered"] == []
    assert 0.5 < d["duration_s"] < 20.0
    # the straight line is 84.85 mm long; the path cannot be shorter
    assert d["path_length_mm"] >= math.hypot(60, 60) - 1e-6
    per_leg = d["min_reach_margin_mm"]                     # per leg, the shape of PlanResult's
    assert len(per_leg) == 3
    result = npl_plan(robot, kin.Pose.from_deg(0, 0, 0), kin.Pose.from_deg(60, 60, 30))
    assert per_leg == pytest.approx([float(m) for m in result.min_reach_margin_mm], abs=1e-9)
    assert min(per_leg) >= robot.planning.reach_margin_mm
    assert d["min_type2_index"] >= robot.planning.type2_min
    assert d["plan_ms"] > 0
    assert d["samples"] == math.floor(d["duration_s"] * 50 + 1e-9) + 1 + \
        (1 if d["duration_s"] * 50 % 1 > 1e-9 else 0)
    assert d["start"] == {"x_mm": 0.0, "y_mm": 0.0, "phi_deg": 0.0}
    assert max(max(d[k]) for k in ("peak_velocity_ratio", "peak_acceleration_ratio", "peak_jerk_ratio")) <= 1.0


def test_explicit_mode_is_kept(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, *SEED, "--mode", "+++")
    assert d["mode"] == "+++" and d["mode_chosen"] == "given"


def test_csv_and_trajectory_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_csv, out_json = tmp_path / "t.csv", tmp_path / "t.json"
    d = run_json(capsys, *SEED, "--rate", "40", "--out", str(out_csv), "--trajectory-json", str(out_json))
    assert files_in(tmp_path) == ["t.csv", "t.json"]
    assert d["files"] == {"out": str(out_csv), "trajectory_json": str(out_json)}

    header, rows = read_rows(out_csv)
    assert tuple(header) == STANDARD_COLUMNS
    assert header[:4] == ["t_s", "x_mm", "y_mm", "phi_deg"] and header[-1] == "ddtheta3_deg_s2"
    t = rows[:, 0]
    assert len(rows) == d["samples"]
    assert t[0] == 0.0
    assert t[-1] == pytest.approx(d["duration_s"], abs=1e-12)
    assert np.allclose(np.diff(t)[:-1], 1 / 40, rtol=1e-9)
    assert 0 < t[-1] - t[-2] <= 1 / 40 + 1e-12
    assert rows[0, 1:4] == pytest.approx([0, 0, 0], abs=1e-9)
    assert rows[-1, 1:4] == pytest.approx([60, 60, 30], abs=1e-6)
    assert np.all(np.abs(rows[[0, -1], 7:]) < 1e-6)            # at rest at both ends

    doc = json.loads(out_json.read_text())
    assert set(doc) == {"header", "joint_names", "points"}
    assert doc["joint_names"] == ["theta1", "theta2", "theta3"]
    pts = doc["points"]
    assert len(pts) == len(rows)
    assert set(pts[0]) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
    end = pts[-1]["time_from_start"]
    assert end["sec"] + end["nanosec"] * 1e-9 == pytest.approx(t[-1], abs=1e-9)
    assert np.allclose([p["positions"] for p in pts], np.radians(rows[:, 4:7]), atol=1e-12)
    assert np.allclose([p["velocities"] for p in pts], np.radians(rows[:, 7:10]), atol=1e-12)


def test_csv_round_trips_through_verify(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_csv = tmp_path / "t.csv"
    d = run_json(capsys, *SEED, "--rate", "200", "--out", str(out_csv))
    assert main(["verify", str(out_csv), "--mode", d["mode"]]) == 0
    out, err = capsys.readouterr()
    assert err == "" and out.startswith(f"valid: {d['samples']} samples")


def test_plots_and_summary_lists_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    names = {"--plot-joints": "j.png", "--plot-margins": "m.png", "--plot-path": "p.png", "--out": "t.csv"}
    argv = [a for flag, name in names.items() for a in (flag, str(tmp_path / name))]
    rc, out, err = run(capsys, *SEED, *argv)
    assert rc == 0, err
    assert files_in(tmp_path) == sorted(names.values())
    for name in names.values():
        assert f"wrote {tmp_path / name}" in out
        if name.endswith(".png"):
            assert (tmp_path / name).read_bytes()[:8] == PNG


@pytest.mark.parametrize("argv", [
    ["--from", "-30,0,-10", "--to", "-20,-10,-5", "--mode", "-+-"],
    ["--from=-30,0,-10", "--to=-20,-10,-5", "--mode=-+-"],
])
def test_negative_numbers_both_forms(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, *argv)
    assert d["start"] == pytest.approx({"x_mm": -30.0, "y_mm": 0.0, "phi_deg": -10.0})
    assert d["goal"] == pytest.approx({"x_mm": -20.0, "y_mm": -10.0, "phi_deg": -5.0})
    assert d["mode"] == "-+-"


def test_console_script_subprocess() -> None:
    exe = shutil.which("needleplan", path=str(Path(sys.executable).parent)) or shutil.which("needleplan")
    assert exe, "console script needleplan not installed"
    proc = subprocess.run([exe, "plan", "--from", "0,0,0", "--to", "60,60,30"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("planned: mode ")
    assert "duration:" in proc.stdout and " s, path length:" in proc.stdout


# ---------------------------------------------------------------------------------------
# malformed input: exit 2, one line, nothing written
# ---------------------------------------------------------------------------------------
BAD = {
    "two numbers": (["--from", "1,2", "--to", "60,60,30"], "expected 3 numbers"),
    "letters": (["--from", "a,b,c", "--to", "60,60,30"], "not a number"),
    "nan": (["--from", "nan,0,0", "--to", "60,60,30"], "not a finite number"),
    "inf goal": (["--from", "0,0,0", "--to", "-inf,0,0"], "not a finite number"),
    "rate 0": (SEED + ["--rate", "0"], "--rate"),
    "rate negative": (SEED + ["--rate", "-5"], "--rate"),
    "rate text": (SEED + ["--rate", "abc"], "--rate"),
    "rate inf": (SEED + ["--rate", "inf"], "--rate"),
    "rate too high": (SEED + ["--rate", "1e6"], "--rate"),
    "mode two signs": (SEED + ["--mode", "++"], "working mode"),
    "mode star": (SEED + ["--mode", "+*+"], "working mode"),
    "unknown flag": (SEED + ["--bogus"], "unrecognized arguments"),
    "missing --to": (["--from", "0,0,0"], "--to"),
    "missing --from": (["--to", "0,0,0"], "--from"),
    "robot file missing": (SEED + ["--robot", "no/such/robot.toml"], "robot"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_input_exit_2(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, needle = BAD[case]
    rc, out, err = run(capsys, *argv, "--out", str(tmp_path / "t.csv"), "--plot-path", str(tmp_path / "p.png"))
    assert rc == 2
    assert out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert needle in err
    assert files_in(tmp_path) == []


BAD_OUTPUTS = {
    "folder missing": (["--out", "{tmp}/missing/t.csv"], "does not exist"),
    "csv extension": (["--out", "{tmp}/t.txt"], ".csv"),
    "json extension": (["--trajectory-json", "{tmp}/t.csv"], ".json"),
    "png extension": (["--plot-joints", "{tmp}/j.jpg"], ".png"),
    "bare extension": (["--out", "{tmp}/.csv"], ".csv"),
    "output is a folder": (["--out", "{tmp}/dir.csv"], "is a folder"),
    "same file twice": (["--plot-joints", "{tmp}/a.png", "--plot-path", "{tmp}/a.png"], "also the file"),
}


@pytest.mark.parametrize("case", sorted(BAD_OUTPUTS))
def test_bad_output_paths_exit_2_before_planning(case: str, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    argv, needle = BAD_OUTPUTS[case]
    (tmp_path / "dir.csv").mkdir()
    rc, out, err = run(capsys, *SEED, *(a.format(tmp=tmp_path) for a in argv), "--json")
    assert rc == 2
    assert err.count("\n") == 1 and needle in err
    doc = json.loads(out)
    assert doc["status"] == "invalid" and doc["schema_version"] == 1 and needle in doc["reason"]
    assert files_in(tmp_path) == ["dir.csv"]
    assert files_in(tmp_path / "dir.csv") == []


# ---------------------------------------------------------------------------------------
# refusals: exit 3, the reason on stderr, nothing written or overwritten
# ---------------------------------------------------------------------------------------
def _all_outputs(folder: Path) -> list[str]:
    return ["--out", str(folder / "t.csv"), "--trajectory-json", str(folder / "t.json"),
            "--plot-joints", str(folder / "j.png"), "--plot-margins", str(folder / "m.png"),
            "--plot-path", str(folder / "p.png")]


def test_unreachable_goal_exit_3(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, "--from", "0,0,0", "--to", "400,0,0", *_all_outputs(tmp_path))
    assert rc == 3 and out == ""
    assert err.startswith("needleplan plan: refused: ") and err.count("\n") == 1
    assert "goal" in err and "leg 2" in err and "too far" in err
    assert files_in(tmp_path) == []


def test_refusal_json_on_stdout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, "--from", "0,0,0", "--to", "400,0,0", "--json", "--out", str(tmp_path / "t.csv"))
    assert rc == 3
    d = json.loads(out)
    assert d["status"] == "refused" and "too far" in d["reason"]
    assert d["reason"] in err
    assert {v["leg"] for v in d["violations"]} >= {2}
    assert files_in(tmp_path) == []


def test_start_inside_margin_recovers_or_exit_3_when_strict(capsys: pytest.CaptureFixture[str],
                                                             robot: Robot) -> None:
    # along +x leg 2 gets too far at about 127 mm: find a start whose leg 2 margin is 2 mm
    xs = np.linspace(100.0, 160.0, 6001)
    m2 = kin.reach_margins(robot, np.column_stack([xs, 0 * xs, 0 * xs]))[:, 1]
    x = float(xs[np.argmin(np.abs(m2 - 2.0))])
    rc, _, err = run(capsys, "--from", f"{x!r},0,0", "--to", "0,0,0", "--mode", "auto", "--strict-start")
    assert rc == 3
    assert "leg 2 reach margin" in err and "below 5 mm" in err
    rc, out, err = run(capsys, "--from", f"{x!r},0,0", "--to", "0,0,0", "--mode", "auto")
    phrase = f"leg 2 reach margin {m2[np.argmin(np.abs(m2 - 2.0))]:.3f} mm -> 5 mm"
    assert rc == 0 and f"recovered from a start inside its margins: {phrase}" in out
    d = run_json(capsys, "--from", f"{x!r},0,0", "--to", "0,0,0", "--mode", "auto")
    assert d["recovered"] == [phrase]


def _other_side_goal(robot: Robot, mode: str, start: np.ndarray) -> np.ndarray:
    """A goal that is feasible in ``mode`` but on the other side of a type-2 singularity."""
    xs = np.arange(-100.0, 101.0, 20.0)
    phis = np.radians(np.arange(-60.0, 61.0, 10.0))
    grid = np.stack(np.meshgrid(xs, xs, phis, indexing="ij"), axis=-1).reshape(-1, 3)
    s0 = float(kin.type2_index(robot, start, mode))
    with np.errstate(invalid="ignore"):
        idx = kin.type2_index(robot, grid, mode)
    cand = grid[np.isfinite(idx) & (idx * s0 < 0) & (np.abs(idx) > 2 * robot.planning.type2_min)]
    for q in cand[np.argsort(np.linalg.norm(cand[:, :2], axis=1))]:
        if not pose_violations(robot, q, "goal") and \
                not mode_violations(robot, q, "goal", mode, float(kin.type2_index(robot, q, mode))):
            return q
    raise AssertionError("no goal on the other side of a type-2 singularity found")


def test_opposite_sides_of_type2_singularity_exit_3(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                    robot: Robot) -> None:
    q = _other_side_goal(robot, "+++", np.zeros(3))
    goal = f"{q[0]:g},{q[1]:g},{math.degrees(q[2]):.6g}"
    rc, out, err = run(capsys, "--from", "0,0,0", "--to", goal, "--mode", "+++", *_all_outputs(tmp_path))
    assert rc == 3 and out == ""
    assert "opposite sides" in err and "type-2 singularity" in err and "+++" in err
    assert files_in(tmp_path) == []


def test_refusal_leaves_existing_files_untouched(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sentinels = {"t.csv": "sentinel csv\n", "t.json": "{\"sentinel\": true}\n", "p.png": "not a png"}
    for name, text in sentinels.items():
        (tmp_path / name).write_text(text)
    rc, _, err = run(capsys, "--from", "0,0,0", "--to", "400,0,0", "--out", str(tmp_path / "t.csv"),
                     "--trajectory-json", str(tmp_path / "t.json"), "--plot-path", str(tmp_path / "p.png"))
    assert rc == 3 and "too far" in err
    assert files_in(tmp_path) == sorted(sentinels)           # no temporary file left behind
    for name, text in sentinels.items():
        assert (tmp_path / name).read_text() == text


def test_success_overwrites_existing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_csv = tmp_path / "t.csv"
    out_csv.write_text("old\n")
    rc, _, err = run(capsys, *SEED, "--out", str(out_csv))
    assert rc == 0, err
    assert out_csv.read_text().startswith("t_s,x_mm,y_mm,phi_deg,")
    assert files_in(tmp_path) == ["t.csv"]


_THREADS_AFTER_IK = """
import os, sys
from needleplan import cli
sys.argv = ["needleplan", "ik", "60,60,30"]
try:
    cli.entry_point()
except SystemExit:
    pass
threads = next(line.split()[1] for line in open("/proc/self/status") if line.startswith("Threads:"))
print(os.environ.get("OMP_NUM_THREADS"), os.environ.get("OPENBLAS_NUM_THREADS"), os.environ.get("MKL_NUM_THREADS"),
      threads, file=sys.stderr)
"""


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the thread count from /proc")
def test_the_console_script_runs_numpy_on_one_thread_unless_the_caller_chose() -> None:
    # OpenBLAS would start a pool of one thread per core with every process (the arrays
    # here are small); a caller's own setting is kept
    env = {k: v for k, v in os.environ.items()
           if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", _THREADS_AFTER_IK], capture_output=True, text=True, timeout=60,
                          env={**env, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    assert done.stderr.split() == ["1", "1", "1", "1"], done.stderr
    done = subprocess.run([sys.executable, "-c", _THREADS_AFTER_IK], capture_output=True, text=True, timeout=60,
                          env={**env, "OPENBLAS_NUM_THREADS": "2",
                               "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    assert done.stderr.split()[:3] == ["1", "2", "1"], done.stderr
