"""Every example runs as a script, quickly, prints meaningful output and writes only into the
output folder it is given (argument and $NEEDLEPLAN_OUT)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from needleplan.io import read_trajectory_csv
from needleplan.robot import Robot
from needleplan.verification import verify

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SCRIPTS = sorted(EXAMPLES.glob("*.py"))
TIMEOUT_S = 60

#: Lines each example must print (substrings), and files it must write.
EXPECTED: dict[str, tuple[list[str], list[str]]] = {
    "01_ik_fk.py": (["reach margin", " mm", "branch +: theta =", " deg", "assembly modes",
                     "<- the pose above"], []),
    "02_workspace.py": (["phi = 0 deg: 64,782 mm^2 reachable", "mm^2", "figures written to"],
                        ["workspace_phi0.png", "orientation_map.png"]),
    "03_single_move.py": (["working mode", "duration ", " s, path length ", " mm", "verified: True",
                           "joint angles at the start:", " deg", "wrote "],
                          ["single_move.csv", "single_move.json"]),
    "04_sequence.py": (["move 1:", "move 4:", "4 moves in working mode", " s in total", "verified: True"],
                       ["sequence.csv", "sequence.json"]),
    "05_batch.py": (["20 random goals", " planned, ", " refused", "plan time: median", " ms",
                     "refused x", "UnreachableError"], ["batch.csv"]),
    "06_single_insertion.py": (["needle: tip", "entry chosen on the body's outline", "dwell", "closest approach:",
                                "verified: True", "refused:", "leg 2 elbow", "with mode auto", "wrote "],
                               ["insertion.csv", "insertion.json", "insertion.png"]),
    "07_brachytherapy_targets.py": (["order fastest", "the given order would take", "targets in order:",
                                     "wrote target1..6"],
                                    [f"target{k}.csv" for k in range(1, 7)] + ["session.csv", "session.png"]),
}


def _run(script: Path, cwd: Path, args: list[str], env_out: Path | None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "NEEDLEPLAN_OUT"}
    env["MPLBACKEND"] = "Agg"
    if env_out is not None:
        env["NEEDLEPLAN_OUT"] = str(env_out)
    return subprocess.run([sys.executable, str(script), *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=TIMEOUT_S)


def test_every_example_is_covered() -> None:
    assert [s.name for s in SCRIPTS] == sorted(EXPECTED)


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_example_runs(script: Path, tmp_path: Path) -> None:
    out, cwd = tmp_path / "out", tmp_path / "cwd"
    out.mkdir()
    cwd.mkdir()
    proc = _run(script, cwd, [str(out)], env_out=out)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    lines, files = EXPECTED[script.name]
    for text in lines:
        assert text in proc.stdout, f"{script.name}: {text!r} missing from:\n{proc.stdout}"
    for name in files:
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    assert list(cwd.iterdir()) == []                       # nothing written beside the caller


@pytest.mark.parametrize("name", ["03_single_move.py", "04_sequence.py", "05_batch.py"])
def test_output_folder_from_environment_and_default(name: str, tmp_path: Path) -> None:
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    env_out = tmp_path / "env_out"
    proc = _run(EXAMPLES / name, cwd, [], env_out=env_out)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert sorted(p.name for p in env_out.iterdir()) == sorted(EXPECTED[name][1])
    assert list(cwd.iterdir()) == []


def test_single_move_files_are_a_valid_trajectory(tmp_path: Path) -> None:
    proc = _run(EXAMPLES / "03_single_move.py", tmp_path, [str(tmp_path / "o")], env_out=None)
    assert proc.returncode == 0, proc.stderr
    samples = read_trajectory_csv(tmp_path / "o" / "single_move.csv")
    assert verify(Robot.default(), samples).ok
    doc = json.loads((tmp_path / "o" / "single_move.json").read_text())
    assert len(doc["points"]) == len(samples)
    end = doc["points"][-1]["time_from_start"]
    assert end["sec"] + 1e-9 * end["nanosec"] == pytest.approx(samples.duration_s, abs=1e-9)


def test_sequence_is_one_continuous_trajectory(tmp_path: Path) -> None:
    proc = _run(EXAMPLES / "04_sequence.py", tmp_path, [str(tmp_path / "o")], env_out=None)
    assert proc.returncode == 0, proc.stderr
    samples = read_trajectory_csv(tmp_path / "o" / "sequence.csv")
    durations = [float(line.split("): ")[1].split(" s")[0]) for line in proc.stdout.splitlines()
                 if line.startswith("move ")]
    assert len(durations) == 4
    assert samples.duration_s == pytest.approx(sum(durations), abs=2e-3)
    assert verify(Robot.default(), samples).ok


def test_default_output_folder_is_a_new_temporary_folder(tmp_path: Path) -> None:
    proc = _run(EXAMPLES / "03_single_move.py", tmp_path, [], env_out=None)
    assert proc.returncode == 0, proc.stderr
    written = Path(proc.stdout.split("wrote ")[1].split(" (")[0])
    try:
        assert written.is_file() and written.parent.name.startswith("needleplan_03_")
        assert EXAMPLES.parent not in written.parents and list(tmp_path.iterdir()) == []
    finally:
        for p in written.parent.iterdir():
            p.unlink()
        written.parent.rmdir()


def test_brachytherapy_session_files(tmp_path: Path) -> None:
    """The combined CSV is one verified trajectory whose ``target`` column follows the printed
    order, and each target's CSV is its part of it."""
    proc = _run(EXAMPLES / "07_brachytherapy_targets.py", tmp_path, [str(tmp_path / "o")], env_out=None)
    assert proc.returncode == 0, proc.stderr
    robot = Robot.from_toml(EXAMPLES / "data" / "needle_robot.toml")
    combined = read_trajectory_csv(tmp_path / "o" / "session.csv")
    rep = verify(robot, combined, mode=robot.assembly.working_mode)
    assert rep.ok, rep.reasons
    order = proc.stdout.split("targets in order: ")[1].split()[0:6]
    col = combined.extra["target"]
    seen = [str(col[0])] + [str(col[k]) for k in range(1, len(col)) if col[k] != col[k - 1]]
    assert seen == [o.strip(",") for o in order]
    for k in range(1, 7):
        part = read_trajectory_csv(tmp_path / "o" / f"target{k}.csv")
        assert verify(robot, part, mode=robot.assembly.working_mode).ok
