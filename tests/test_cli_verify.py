"""`needleplan verify`: exit codes 0 (valid), 3 (invalid, every reason), 2 (unreadable)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from test_verify import base, smooth_trajectory

from needleplan.cli import main
from needleplan.io import write_csv
from needleplan.robot import Robot
from needleplan.verification import verify


def _csv(tmp_path: Path, samples, name: str = "t.csv") -> str:  # type: ignore[no-untyped-def]
    path = tmp_path / name
    write_csv(path, samples)
    return str(path)


def _broken(tmp_path: Path) -> str:
    """Closure broken on leg 3 at one sample, and the trajectory stops while moving."""
    s = base()
    k = 400
    th = s.theta_rad[:k].copy()
    th[200, 2] += 1e-4
    bad = dataclasses.replace(s, t_s=s.t_s[:k], poses=s.poses[:k], theta_rad=th,
                              dtheta_rad_s=s.dtheta_rad_s[:k], ddtheta_rad_s2=s.ddtheta_rad_s2[:k])
    return _csv(tmp_path, bad, "bad.csv")


def test_valid_file_exit_0_with_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _csv(tmp_path, base())
    assert main(["verify", path]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert out.startswith("valid: 1001 samples, 4.000 s, mode +++")
    report = verify(Robot.default(), base())
    assert ", ".join(f"{v:.2f}" for v in report.min_reach_margin_mm) in out


def test_valid_file_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _csv(tmp_path, smooth_trajectory(mode="-+-", q1=np.array([10.0, -10.0, 0.1])))
    # a mode that starts with "-" needs the "=" form (argparse would take it for an option)
    assert main(["verify", path, "--json", "--mode=-+-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["status"] == "ok" and data["valid"] is True and data["reasons"] == []
    assert data["samples"] == 1001 and data["mode"] == "-+-"
    assert data["duration_s"] == pytest.approx(4.0)
    assert len(data["min_reach_margin_mm"]) == 3 and data["min_type2_index"] > 0.2


def test_invalid_file_exit_3_lists_every_reason(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _broken(tmp_path)
    assert main(["verify", path]) == 3
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert out == ""
    assert any("loop closure" in ln and "leg 3" in ln for ln in lines)
    assert sum("rest:" in ln for ln in lines) == 6  # velocity and acceleration of 3 joints
    assert len(lines) == 8  # closure, velocity consistency of joint 3, 6 rest
    assert all(ln.startswith("needleplan verify: invalid: ") for ln in lines)


def test_invalid_file_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _broken(tmp_path)
    assert main(["verify", path, "--json"]) == 3
    out, err = capsys.readouterr()
    data = json.loads(out)
    assert data["status"] == "refused" and data["valid"] is False and data["reason"] == "; ".join(data["reasons"])
    assert len(data["reasons"]) == len(err.splitlines()) == len(data["violations"])
    assert {"constraint": "closure", "leg": 3} in [{k: v[k] for k in ("constraint", "leg")} for v in data["violations"]]


def test_wrong_mode_is_invalid(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _csv(tmp_path, base())
    assert main(["verify", path, "--mode", "++-"]) == 3
    err = capsys.readouterr().err
    assert "working mode: leg 3" in err


def test_robot_file_with_tighter_limits(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    robot = tmp_path / "robot.toml"
    robot.write_text("[geometry]\nbase_radius_mm = 290\nplatform_radius_mm = 130\nproximal_mm = 170\n"
                     "distal_mm = 130\n[limits]\nmax_velocity_deg_s = [5, 30, 30]\n", encoding="utf-8")
    path = _csv(tmp_path, base())
    assert main(["verify", path, "--robot", str(robot)]) == 3
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "velocity limit: joint 1" in lines[0]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["verify", "{missing}"], "not found"),
        (["verify", "{garbage}"], "no header"),
        (["verify", "{good}", "--mode", "+x+"], "working mode"),
        (["verify", "{good}", "--robot", "{missing}"], "robot file not found"),
        (["verify"], "required"),
    ],
)
def test_unreadable_input_exit_2_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
                                          needle: str) -> None:
    garbage = tmp_path / "garbage.csv"
    garbage.write_text("1,2,3\n4,5,6\n", encoding="utf-8")
    names = {"missing": str(tmp_path / "nope.csv"), "garbage": str(garbage), "good": _csv(tmp_path, base())}
    argv = [a.format(**names) for a in args]
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert len(err.strip().splitlines()) == 1
    assert needle in err
    assert "Traceback" not in err
