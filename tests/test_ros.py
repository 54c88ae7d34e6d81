"""ROS 2 outputs, checked with a real ROS 2 message library (rosbags): --trajectory-json is
exactly a trajectory_msgs/msg/JointTrajectory that survives a CDR round trip, with the
joint names of --joint-names or the robot file; --rosbag writes a rosbag2 that rosbags'
reader plays back; bad ROS options exit 2 before planning."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from needleplan.cli import main

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
MSG = "trajectory_msgs/msg/JointTrajectory"
SEED = ["plan", "--from", "0,0,0", "--to", "60,60,30"]
TOML = """[geometry]
base_radius_mm = 290
platform_radius_mm = 130
proximal_mm = 170
distal_mm = 130

[robot]
joint_names = ["base_left", "base_right", "base_top"]
"""


def fields(msgtype: str) -> list[str]:
    """The field names of a ROS 2 message type, from the message library's definition."""
    return [f.name for f in dataclasses.fields(TYPESTORE.types[msgtype]) if f.name != "__msgtype__"]


def build(doc: dict[str, Any]) -> Any:
    """The JointTrajectory message object of a JSON document, field by field, refusing any
    key that is not a field of the message."""
    t = TYPESTORE.types
    assert set(doc) == set(fields(MSG))
    assert set(doc["header"]) == set(fields("std_msgs/msg/Header"))
    assert set(doc["header"]["stamp"]) == set(fields("builtin_interfaces/msg/Time"))
    points = []
    for p in doc["points"]:
        assert set(p) == set(fields("trajectory_msgs/msg/JointTrajectoryPoint"))
        assert set(p["time_from_start"]) == set(fields("builtin_interfaces/msg/Duration"))
        points.append(t["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=np.array(p["positions"], dtype=np.float64), velocities=np.array(p["velocities"], dtype=np.float64),
            accelerations=np.array(p["accelerations"], dtype=np.float64), effort=np.array(p["effort"], dtype=np.float64),
            time_from_start=t["builtin_interfaces/msg/Duration"](**p["time_from_start"])))
    h = doc["header"]
    return t[MSG](header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](**h["stamp"]),
                                                  frame_id=h["frame_id"]),
                  joint_names=doc["joint_names"], points=points)


def assert_same(msg: Any, doc: dict[str, Any]) -> None:
    assert list(msg.joint_names) == doc["joint_names"]
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (0, 0, "")
    assert len(msg.points) == len(doc["points"])
    for m, p in zip(msg.points, doc["points"], strict=True):
        for key in ("positions", "velocities", "accelerations", "effort"):
            assert np.array_equal(getattr(m, key), np.array(p[key], dtype=np.float64)), key   # bit for bit
        assert (m.time_from_start.sec, m.time_from_start.nanosec) == (p["time_from_start"]["sec"],
                                                                      p["time_from_start"]["nanosec"])


def test_trajectory_json_is_a_joint_trajectory_message(tmp_path: Path) -> None:
    out, csv = tmp_path / "t.json", tmp_path / "t.csv"
    assert main([*SEED, "--rate", "50", "--trajectory-json", str(out), "--out", str(csv)]) == 0
    doc = json.loads(out.read_text())
    msg = build(doc)
    back = TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(msg, MSG), MSG)
    assert_same(back, doc)
    # the positions are the trajectory's joint angles (the CSV's, in degrees there), times increase
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert np.allclose(np.degrees([p["positions"] for p in doc["points"]]), rows[:, 4:7], atol=1e-9)
    ns = [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"] for p in doc["points"]]
    assert ns[0] == 0 and all(b > a for a, b in zip(ns, ns[1:], strict=False))
    assert ns[-1] == round(rows[-1, 0] * 1e9)


def test_joint_names_from_the_robot_file_and_the_option(tmp_path: Path) -> None:
    robot = tmp_path / "robot.toml"
    robot.write_text(TOML)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main([*SEED, "--robot", str(robot), "--trajectory-json", str(a)]) == 0
    assert json.loads(a.read_text())["joint_names"] == ["base_left", "base_right", "base_top"]
    assert main([*SEED, "--robot", str(robot), "--joint-names", "j1, j2,j3", "--trajectory-json", str(b)]) == 0
    assert json.loads(b.read_text())["joint_names"] == ["j1", "j2", "j3"]


def read_bag(folder: Path) -> list[tuple[str, str, Any]]:
    out = []
    with Reader(folder) as reader:
        for conn, _stamp, raw in reader.messages():
            out.append((conn.topic, conn.msgtype, TYPESTORE.deserialize_cdr(raw, conn.msgtype)))
    return out


def test_rosbag_reads_back_with_the_trajectory(tmp_path: Path) -> None:
    bag, js = tmp_path / "bag", tmp_path / "t.json"
    assert main([*SEED, "--rosbag", str(bag), "--trajectory-json", str(js), "--joint-names", "a,b,c"]) == 0
    messages = read_bag(bag)
    assert [(t, m) for t, m, _ in messages] == [("/joint_trajectory_controller/joint_trajectory", MSG)]
    assert_same(messages[0][2], json.loads(js.read_text()))
    # another run replaces the bag whole, on another topic
    assert main(["plan", "--from", "0,0,0", "--to", "20,0,0", "--rosbag", str(bag), "--rosbag-topic",
                 "/arm/follow_joint_trajectory"]) == 0
    messages = read_bag(bag)
    assert [(t, m) for t, m, _ in messages] == [("/arm/follow_joint_trajectory", MSG)]
    end = messages[0][2].points[-1].positions
    assert not np.allclose(end, json.loads(js.read_text())["points"][-1]["positions"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "t.json"]        # nothing left beside


@pytest.mark.parametrize("argv, needle", [
    (["--joint-names", "a,b"], "expected 3 names"),
    (["--joint-names", "a,a,b"], "must differ"),
    (["--joint-names", "a,,b"], "not a name"),
    (["--rosbag-topic", "joint trajectory", "--rosbag", "{tmp}/bag"], "not a ROS 2 topic name"),
    (["--rosbag-topic", "/a//b", "--rosbag", "{tmp}/bag"], "not a ROS 2 topic name"),
    (["--rosbag", "{tmp}/missing/bag"], "does not exist"),
    (["--rosbag", "{tmp}/plain"], "not a rosbag2 folder"),
    (["--rosbag", "{tmp}/file.txt"], "not a rosbag2 folder"),
    (["--rosbag", "{tmp}/same.gif", "--animate", "{tmp}/same.gif"], "also the file"),
])
def test_bad_ros_options_exit_2_before_planning(argv: list[str], needle: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "keep.txt").write_text("mine")
    (tmp_path / "file.txt").write_text("mine")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    rc = main([*SEED, "--out", str(tmp_path / "t.csv"), *(a.format(tmp=tmp_path) for a in argv)])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_rosbag_without_the_ros_extra_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    import needleplan.io.rosbag as rosbag

    monkeypatch.setattr(rosbag, "rosbags_available", lambda: False)
    rc = main([*SEED, "--rosbag", str(tmp_path / "bag")])
    err = capsys.readouterr().err
    assert rc == 2 and "pip install 'needleplan[ros]'" in err
    assert list(tmp_path.iterdir()) == []


def test_library_write_rosbag(tmp_path: Path) -> None:
    import needleplan as npl

    robot = npl.Robot.default()
    res = npl.plan(robot, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(20, 10, 5))
    s = res.sample_rate(20.0)
    npl.write_rosbag(tmp_path / "b", s, robot.joint_names, topic="/x")
    (topic, msgtype, msg), = read_bag(tmp_path / "b")
    assert (topic, msgtype) == ("/x", MSG)
    assert_same(msg, npl.trajectory_message(s, robot.joint_names))
