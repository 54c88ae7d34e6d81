"""Determinism: the same request gives byte-identical CSV output, in one process (repeated,
and after other requests have filled the caches), across processes (the CLI run twice with
different hash seeds) and between the CLI and the library."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from needleplan import plan
from needleplan.cli import main
from needleplan.io import samples_to_csv_text
from needleplan.kinematics import Pose
from needleplan.needle import plan_insertion
from needleplan.robot import Robot

RATE_HZ = 100.0
PLAN = (Pose.from_deg(-30.0, 10.0, -10.0), Pose.from_deg(50.0, 40.0, 20.0))
#: requests that exercise other modes, detours and the caches between two repeats
OTHERS = [
    (Pose.from_deg(0, 0, 0), Pose.from_deg(60, 60, 30), None),
    (Pose.from_deg(-60, -20, 15), Pose.from_deg(70, -10, -25), None),
    (Pose.from_deg(10, 80, 0), Pose.from_deg(-70, -40, 10), "+++"),
    (Pose.from_deg(20, -30, 5), Pose.from_deg(-20, 30, -5), "-+-"),
]
INSERT = dict(target=(10.0, 40.0), entry_segment=((-40.0, 0.0), (40.0, -10.0)), avoid=[(-300.0, 200.0, 5.0)],
              retract=True, start=Pose.from_deg(-10, -20, -5))
PLAN_ARGS = ["--from", "-30,10,-10", "--to", "50,40,20", "--rate", "100"]
INSERT_ARGS = ["--target", "10,40", "--entry-segment", "-40,0:40,-10", "--avoid", "-300,200,5", "--retract",
               "--from", "-10,-20,-5", "--rate", "100"]


def plan_text(robot: Robot, start: Pose, goal: Pose, mode: str | None = None) -> str:
    return samples_to_csv_text(plan(robot, start, goal, mode).sample_rate(RATE_HZ))


def insert_text(robot: Robot) -> str:
    return samples_to_csv_text(plan_insertion(robot, **INSERT).sample_rate(RATE_HZ))


def _others(robot: Robot) -> None:
    for s, g, m in OTHERS:
        plan(robot, s, g, m)


def test_plan_repeats_byte_identical(robot: Robot) -> None:
    first = plan_text(robot, *PLAN)
    assert first.count("\n") > 10
    assert plan_text(robot, *PLAN) == first
    _others(robot)
    assert plan_text(robot, *PLAN) == first
    # an equal but distinct Robot object (a cache miss by identity, a hit by value)
    assert plan_text(Robot.from_dict(robot.to_dict()), *PLAN) == first


def test_every_other_request_repeats(robot: Robot) -> None:
    texts = [plan_text(robot, s, g, m) for s, g, m in OTHERS]
    insert_text(robot)
    assert [plan_text(robot, s, g, m) for s, g, m in reversed(OTHERS)][::-1] == texts


def test_insertion_repeats_byte_identical(robot: Robot) -> None:
    first = insert_text(robot)
    _others(robot)
    assert insert_text(robot) == first
    assert "approach" in first and "insert" in first and "retract" in first


def _cli() -> list[str]:
    exe = Path(sys.executable).with_name("needleplan")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "needleplan.cli"]


def test_cli_across_processes(tmp_path: Path, robot: Robot, capsys: pytest.CaptureFixture[str]) -> None:
    """Two fresh processes per command, with different hash seeds (so set and dict order
    of str keys differ), run side by side; their files are byte-identical and equal the
    in-process CLI output and the library's CSV text."""
    jobs = []
    for cmd, args in (("plan", PLAN_ARGS), ("insert", INSERT_ARGS)):
        for k in (1, 2):
            out = tmp_path / f"{cmd}{k}.csv"
            env = dict(os.environ, PYTHONHASHSEED=str(k * 7919))
            jobs.append((cmd, out, subprocess.Popen([*_cli(), cmd, *args, "--out", str(out)], env=env,
                                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
    for _, _, p in jobs:
        _, err = p.communicate(timeout=240)
        assert p.returncode == 0, err
        assert err == ""
    files = {(cmd, out.name): out.read_bytes() for cmd, out, _ in jobs}
    assert files[("plan", "plan1.csv")] == files[("plan", "plan2.csv")]
    assert files[("insert", "insert1.csv")] == files[("insert", "insert2.csv")]
    assert files[("plan", "plan1.csv")] != files[("insert", "insert1.csv")]
    # in this process, through the CLI and through the library
    here = tmp_path / "here.csv"
    assert main(["plan", *PLAN_ARGS, "--out", str(here)]) == 0
    capsys.readouterr()
    assert here.read_bytes() == files[("plan", "plan1.csv")]
    assert plan_text(robot, *PLAN).encode() == files[("plan", "plan1.csv")]
    assert insert_text(robot).encode() == files[("insert", "insert1.csv")]


def test_library_in_a_fresh_process(robot: Robot) -> None:
    """The library in a fresh process (no NLP cached) gives the same text as this one."""
    code = ("import sys; from needleplan import plan; from needleplan.robot import Robot; "
            "from needleplan.kinematics import Pose; from needleplan.io import samples_to_csv_text; "
            "r = plan(Robot.default(), Pose.from_deg(-60, -20, 15), Pose.from_deg(70, -10, -25)); "
            "sys.stdout.write(samples_to_csv_text(r.sample_rate(100.0)))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240,
                         env=dict(os.environ, PYTHONHASHSEED="12345"))
    assert res.returncode == 0, res.stderr
    assert res.stdout == plan_text(robot, *OTHERS[1][:2])
    assert math.isfinite(float(res.stdout.splitlines()[-1].split(",")[0]))
