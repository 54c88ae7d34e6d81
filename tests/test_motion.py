"""Plans as files, re-timing and stopping: what a controller does with a plan after it is made."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.cli import main
from needleplan.errors import InputError
from needleplan.robot import Robot

ROBOT = Robot.default()


@pytest.fixture(scope="module")
def motion() -> npl.Motion:
    return npl.Motion.of(npl.plan(ROBOT, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)))


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory: pytest.TempPathFactory, motion: npl.Motion) -> Path:
    p = tmp_path_factory.mktemp("plans") / "seed.json"
    npl.save_plan(motion, p)
    return p


# ---------------------------------------------------------------------------------------
# plan files
# ---------------------------------------------------------------------------------------
def test_a_plan_file_round_trips_exactly(plan_file: Path, motion: npl.Motion) -> None:
    back = npl.load_plan(plan_file)
    assert back.kind == "plan" and back.mode == motion.mode and back.duration_s == motion.duration_s
    t = np.linspace(0.0, motion.duration_s, 301)
    a, b = motion.sample(t), back.sample(t)
    for x, y in ((a.poses, b.poses), (a.theta_rad, b.theta_rad), (a.dtheta_rad_s, b.dtheta_rad_s),
                 (a.jerk_rad_s3, b.jerk_rad_s3)):
        assert np.array_equal(x, y)
    doc = json.loads(plan_file.read_text())
    assert doc["schema"] == "needleplan.plan" and doc["schema_version"] == 1
    assert doc["robot_fingerprint"] == ROBOT.fingerprint


def test_a_joint_range_with_infinities_round_trips(tmp_path: Path) -> None:
    import dataclasses

    robot = dataclasses.replace(ROBOT, limits=npl.JointLimits(position_min_rad=(-4.0, -math.inf, -math.inf),
                                                              position_max_rad=(4.0, math.inf, math.inf)))
    m = npl.Motion.of(npl.plan(robot, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(10, 0, 0)))
    npl.save_plan(m, tmp_path / "p.json")
    assert "Infinity" not in (tmp_path / "p.json").read_text()
    assert npl.load_plan(tmp_path / "p.json").robot == robot


def _changed(doc: dict, path: list, value: object) -> dict:
    d = json.loads(json.dumps(doc))
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


CORRUPTIONS = [
    (["schema"], "other", "not a needleplan plan"),
    (["schema_version"], 2, "newer than this needleplan reads"),
    (["schema_version"], "1", "schema_version must be an integer"),
    (["law"], KeyError, "missing key 'law'"),
    (["mode"], "+*+", "working mode"),
    (["start_theta_rad"], [0.0, 0.0], "shape"),
    (["path", "control_points", 3, 0], 1e300, "must lie within"),
    (["path", "control_points", 3, 0], 500.0, "fails verification"),
    (["law", "jerk", 2], 123.0, "do not join up"),
    (["robot", "geometry", "proximal_mm"], [171.0, 170.0, 170.0], "fingerprint"),
    (["surprise"], 1, "unknown key"),
    (["scaling", "velocity"], 2.0, "scaling"),
]


@pytest.mark.parametrize(("path", "value", "words"), CORRUPTIONS, ids=[c[2] for c in CORRUPTIONS])
def test_a_corrupted_plan_file_is_refused_in_one_line(tmp_path: Path, plan_file: Path, path: list, value: object,
                                                      words: str, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_changed(json.loads(plan_file.read_text()), path, value)))
    with pytest.raises(InputError, match=words):
        npl.load_plan(bad)
    out = tmp_path / "out.csv"
    assert main(["retime", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and not out.exists()


@pytest.mark.parametrize("content", [b"", b"{", b"\xff\xfe", b"[1, 2]", b"null"])
def test_garbage_plan_files_exit_2(tmp_path: Path, content: bytes, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "g.json"
    p.write_bytes(content)
    assert main(["stop", str(p), "--at", "0.5"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_special_files_and_folders_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for p in (str(fifo), str(tmp_path), "/dev/zero", str(tmp_path / "missing.json")):
        assert main(["retime", p]) == 2
        assert capsys.readouterr().err.count("\n") == 1


def test_a_plan_for_another_robot_is_refused(tmp_path: Path, plan_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "other.toml"
    other.write_text("[geometry]\nbase_radius_mm = 290\nplatform_radius_mm = 130\nproximal_mm = 170\n"
                     "distal_mm = 130\n[planning]\nreach_margin_mm = 6\n")
    assert main(["stop", str(plan_file), "--at", "0.5", "--robot", str(other)]) == 2
    assert "another robot" in capsys.readouterr().err
    with pytest.raises(InputError, match="another robot"):
        npl.load_plan(plan_file, Robot.from_toml(other))


def test_the_cli_saves_a_plan_that_the_library_loads(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "p.json"
    assert main(["plan", "--from-joints", "463.72,-16.28,-136.28", "--to", "60,60,30", "--save-plan", str(p)]) == 0
    capsys.readouterr()
    m = npl.load_plan(p)
    assert m.start_theta_rad == pytest.approx(np.radians([463.72, -16.28, -136.28]), abs=1e-12)


# ---------------------------------------------------------------------------------------
# retime
# ---------------------------------------------------------------------------------------
def test_half_speed_is_exactly_twice_as_long(motion: npl.Motion, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str], plan_file: Path) -> None:
    slow = npl.retime(motion, npl.Scaling(0.5, 0.25, 0.125))
    assert slow.duration_s == pytest.approx(2.0 * motion.duration_s, rel=1e-12)
    t = np.linspace(0.0, motion.duration_s, 200)
    a, b = motion.sample(t), slow.sample(2.0 * t)
    assert np.allclose(a.poses, b.poses, atol=1e-9) and np.allclose(a.theta_rad, b.theta_rad, atol=1e-9)
    assert np.allclose(a.dtheta_rad_s / 2, b.dtheta_rad_s, atol=1e-9)
    assert np.allclose(a.jerk_rad_s3 / 8, b.jerk_rad_s3, atol=1e-9)
    back = npl.retime(slow, npl.Scaling())
    assert back.duration_s == pytest.approx(motion.duration_s, rel=1e-12)
    assert main(["retime", str(plan_file), "--velocity-scaling", "0.5", "--acceleration-scaling", "0.25",
                 "--jerk-scaling", "0.125", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["kind"] == "retime" and d["duration_s"] == pytest.approx(2 * motion.duration_s, rel=1e-12)


@settings(max_examples=8, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(sv=st.floats(0.2, 1.0), sa=st.floats(0.2, 1.0), sj=st.floats(0.2, 1.0))
def test_retimed_motions_keep_the_path_and_the_scaled_limits(motion: npl.Motion, sv: float, sa: float,
                                                             sj: float) -> None:
    r = npl.retime(motion, npl.Scaling(sv, sa, sj))
    assert np.array_equal(r.path.control_points, motion.path.control_points)
    smp = r.sample_rate(1000.0)
    lim = ROBOT.limits
    for x, bound, f in ((smp.dtheta_rad_s, lim.max_velocity_rad_s, sv), (smp.ddtheta_rad_s2, lim.max_acceleration_rad_s2, sa),
                        (smp.jerk_rad_s3, lim.max_jerk_rad_s3, sj)):
        assert np.all(np.abs(x) <= np.array(bound) * f * (1 + 1e-6))
    assert r.duration_s <= motion.duration_s * max(1 / sv, sa ** -0.5, sj ** (-1 / 3)) * (1 + 1e-9)


def test_a_stop_cannot_be_retimed(motion: npl.Motion) -> None:
    with pytest.raises(InputError, match="cannot be re-timed"):
        npl.retime(npl.stop(motion, 0.5))


# ---------------------------------------------------------------------------------------
# stop
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("frac", [0.0, 0.02, 0.2, 0.45, 0.7, 0.9, 0.99, 1.0])
def test_a_stop_takes_over_the_state_and_brakes_along_the_path(motion: npl.Motion, frac: float) -> None:
    at = frac * motion.duration_s
    s = npl.stop(motion, at)
    assert s.kind == "stop" and s.start_offset_s == pytest.approx(at)
    here, first = motion.sample([at]), s.sample([0.0])
    assert np.allclose(first.poses, here.poses, atol=1e-9)
    assert np.allclose(first.theta_rad, here.theta_rad, atol=1e-9)       # continuous, turns included
    assert np.allclose(first.dtheta_rad_s, here.dtheta_rad_s, atol=1e-9)
    assert np.allclose(first.ddtheta_rad_s2, here.ddtheta_rad_s2, atol=1e-9)
    smp = s.sample_rate(1000.0)
    assert np.allclose(smp.dtheta_rad_s[-1], 0.0, atol=1e-9) and np.allclose(smp.ddtheta_rad_s2[-1], 0.0, atol=1e-9)
    rep = npl.verify(ROBOT, smp, mode=motion.mode, require_rest="end")
    assert rep.ok, rep.reasons
    # it never runs past the rest of the plan, and never leaves the path
    assert s.duration_s <= motion.duration_s - at + 1e-12
    dense = motion.sample_rate(4000.0).poses
    gap = np.min(np.linalg.norm(smp.poses[:, None, :2] - dense[None, :, :2], axis=-1), axis=1)
    assert np.max(gap) < 0.05
    # a lower bound on any stop: each joint's speed falls at most at its acceleration limit
    acc = np.array(ROBOT.limits.max_acceleration_rad_s2)
    assert s.duration_s >= float(np.max(np.abs(here.dtheta_rad_s[0]) / acc)) - 1e-9


def test_stopping_mid_cruise_is_faster_than_running_on(motion: npl.Motion) -> None:
    s = npl.stop(motion, 0.4 * motion.duration_s)
    assert s.duration_s < 0.6 * (motion.duration_s - 0.4 * motion.duration_s)


def test_a_stop_of_a_slowed_plan_keeps_its_slower_limits(motion: npl.Motion) -> None:
    slow = npl.retime(motion, npl.Scaling(0.5, 0.25, 0.125))
    s = npl.stop(slow, 0.5 * slow.duration_s)
    smp = s.sample_rate(1000.0)
    assert np.all(np.abs(smp.ddtheta_rad_s2) <= np.array(ROBOT.limits.max_acceleration_rad_s2) * 0.25 * (1 + 1e-6))
    assert np.all(np.abs(smp.jerk_rad_s3) <= np.array(ROBOT.limits.max_jerk_rad_s3) * 0.125 * (1 + 1e-6))


@pytest.mark.parametrize("at", ["-0.1", "99", "nan", "inf", "abc"])
def test_a_stop_outside_the_plan_exits_2(plan_file: Path, at: str, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.csv"
    assert main(["stop", str(plan_file), "--at", at, "--out", str(out)]) == 2
    assert capsys.readouterr().err.count("\n") == 1 and not out.exists()


def test_stop_outputs_and_its_verification(plan_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, saved = tmp_path / "s.csv", tmp_path / "s.json"
    assert main(["stop", str(plan_file), "--at", "0.8", "--out", str(out), "--save-plan", str(saved), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["kind"] == "stop" and d["start_offset_s"] == 0.8
    assert main(["verify", str(out), "--moving-start"]) == 0
    assert main(["verify", str(out)]) == 3                     # not at rest at its start
    capsys.readouterr()
    again = npl.load_plan(saved)
    assert again.kind == "stop" and again.duration_s == pytest.approx(d["duration_s"], rel=1e-12)


def test_the_stopped_joint_angles_count_turns(tmp_path: Path) -> None:
    js = npl.JointState.from_deg(103.72330901 + 720.0, -16.27669099, -136.27669099 - 360.0)
    m = npl.Motion.of(npl.plan(ROBOT, js, npl.Pose.from_deg(60, 60, 30)))
    s = npl.stop(m, 0.6)
    th = m.sample([0.6]).theta_rad[0]
    assert s.start_theta_rad == pytest.approx(th, abs=1e-9)
    assert th[0] > math.radians(700.0) and th[2] < math.radians(-400.0)
    assert kin.joint_angles(ROBOT, s.start.as_array(), "+++") == pytest.approx(
        np.remainder(th + math.pi, 2 * math.pi) - math.pi, abs=1e-9)
