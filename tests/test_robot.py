"""Robot model: the coursework robot, robot files (TOML) and their validation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from needleplan.errors import InputError, RobotFileError
from needleplan.robot import JointLimits, Robot, coursework_layout

GOOD = """
[geometry]
base_radius_mm = 290
platform_radius_mm = 130
proximal_mm = 170
distal_mm = 130
"""

POINTS = """
[geometry]
base_points_mm = {base}
platform_points_mm = {platform}
proximal_mm = [170, 170, 170]
distal_mm = [130.0, 130.0, 130.0]

[limits]
max_velocity_deg_s = 30
max_acceleration_deg_s2 = 120
max_jerk_deg_s3 = 1200

[planning]
reach_margin_mm = 5
type2_min = 0.2
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "robot.toml"
    p.write_text(text, encoding="utf-8")
    return p


def _toml_points(pts: tuple[tuple[float, float], ...]) -> str:
    return "[" + ", ".join(f"[{x!r}, {y!r}]" for x, y in pts) + "]"


def test_default_is_the_seed_robot(robot: Robot) -> None:
    np.testing.assert_allclose(robot.base_xy, [[251.14736, -145.0], [-251.14736, -145.0], [0.0, 290.0]], atol=1e-5)
    np.testing.assert_allclose(robot.platform_xy, [[112.58330, -65.0], [-112.58330, -65.0], [0.0, 130.0]], atol=1e-5)
    np.testing.assert_array_equal(robot.l1, [170.0] * 3)
    np.testing.assert_array_equal(robot.l2, [130.0] * 3)
    assert robot.platform_rho_mm == pytest.approx(130.0)
    assert robot.planning.reach_margin_mm == 5.0 and robot.planning.type2_min == 0.2
    assert robot.limits.max_velocity_rad_s == pytest.approx((math.radians(30),) * 3)
    assert not robot.base_xy.flags.writeable


def test_radius_form_equals_default(tmp_path: Path, robot: Robot) -> None:
    assert Robot.from_toml(_write(tmp_path, GOOD)) == robot


def test_points_form_equals_default(tmp_path: Path, robot: Robot) -> None:
    text = POINTS.format(base=_toml_points(coursework_layout(290.0)), platform=_toml_points(coursework_layout(130.0)))
    assert Robot.from_toml(_write(tmp_path, text)) == robot


def test_rounded_points_as_in_conventions(tmp_path: Path, robot: Robot) -> None:
    text = POINTS.format(base="[[251.15, -145.0], [-251.15, -145.0], [0.0, 290.0]]",
                         platform="[[112.58, -65.0], [-112.58, -65.0], [0.0, 130.0]]")
    r = Robot.from_toml(_write(tmp_path, text))
    np.testing.assert_allclose(r.base_xy, robot.base_xy, atol=0.01)
    np.testing.assert_allclose(r.platform_xy, robot.platform_xy, atol=0.01)


def test_per_leg_lengths_and_limits(tmp_path: Path) -> None:
    text = GOOD.replace("proximal_mm = 170", "proximal_mm = [160, 170, 180]") + """
[limits]
max_velocity_deg_s = [10, 20, 30]
joint_min_deg = -90
joint_max_deg = [90, 100, 180]
[needle]
tip_mm = [0, 40]
axis_deg = 45
"""
    r = Robot.from_toml(_write(tmp_path, text))
    assert r.proximal_mm == (160.0, 170.0, 180.0)
    assert r.limits.max_velocity_rad_s == pytest.approx(tuple(math.radians(v) for v in (10, 20, 30)))
    assert r.limits.position_min_rad == pytest.approx((-math.pi / 2,) * 3)
    assert r.limits.has_position_limits
    assert r.needle.tip_mm == (0.0, 40.0) and r.needle.axis_rad == pytest.approx(math.pi / 4)


def test_to_dict_round_trips(robot: Robot) -> None:
    r = Robot(base_points_mm=((240.0, -160.0), (-260.0, -120.0), (10.0, 300.0)),
              platform_points_mm=((100.0, -70.0), (-120.0, -50.0), (5.0, 140.0)),
              proximal_mm=(150.0, 170.0, 190.0), distal_mm=(180.0, 140.0, 120.0))
    for x in (robot, r):
        back = Robot.from_dict(x.to_dict())
        assert back.base_points_mm == x.base_points_mm and back.proximal_mm == x.proximal_mm
        assert back.limits.max_velocity_rad_s == pytest.approx(x.limits.max_velocity_rad_s)


def test_robot_is_frozen_and_hashable(robot: Robot) -> None:
    with pytest.raises(AttributeError):
        robot.proximal_mm = (1.0, 1.0, 1.0)  # type: ignore[misc]
    assert hash(robot) == hash(Robot.default())


# (file text, expected key named in the message)
BAD_FILES = [
    # bad lengths
    (GOOD.replace("proximal_mm = 170", "proximal_mm = -170"), "geometry.proximal_mm"),
    (GOOD.replace("distal_mm = 130", "distal_mm = 0"), "geometry.distal_mm"),
    (GOOD.replace("proximal_mm = 170", "proximal_mm = [170, 0, 170]"), "geometry.proximal_mm[1]"),
    (GOOD.replace("base_radius_mm = 290", "base_radius_mm = -290"), "geometry.base_radius_mm"),
    (GOOD.replace("platform_radius_mm = 130", "platform_radius_mm = 0"), "geometry.platform_radius_mm"),
    # NaN, inf, bools, strings
    (GOOD.replace("distal_mm = 130", "distal_mm = nan"), "geometry.distal_mm"),
    (GOOD.replace("distal_mm = 130", "distal_mm = inf"), "geometry.distal_mm"),
    (GOOD.replace("proximal_mm = 170", "proximal_mm = true"), "geometry.proximal_mm"),
    (GOOD.replace("proximal_mm = 170", 'proximal_mm = "170"'), "geometry.proximal_mm"),
    (GOOD.replace("base_radius_mm = 290", 'base_radius_mm = "290"'), "geometry.base_radius_mm"),
    (GOOD + "[planning]\nreach_margin_mm = nan\n", "planning.reach_margin_mm"),
    (GOOD + "[planning]\ntype2_min = false\n", "planning.type2_min"),
    # wrong shapes
    (GOOD.replace("proximal_mm = 170", "proximal_mm = [170, 170]"), "geometry.proximal_mm"),
    (GOOD.replace("base_radius_mm = 290", "base_points_mm = [[0, 0], [1, 1]]"), "geometry.base_points_mm"),
    (GOOD.replace("base_radius_mm = 290", "base_points_mm = [[0, 0, 0], [100, 0], [0, 100]]"),
     "geometry.base_points_mm[0]"),
    (GOOD.replace("base_radius_mm = 290", "base_points_mm = 290"), "geometry.base_points_mm"),
    (GOOD.replace("base_radius_mm = 290", 'base_points_mm = [[0, 0], [100, "a"], [0, 100]]'),
     "geometry.base_points_mm[1][1]"),
    (GOOD.replace("platform_radius_mm = 130", "platform_points_mm = [[0, nan], [100, 0], [0, 100]]"),
     "geometry.platform_points_mm[0][1]"),
    ("geometry = 3\n", "geometry"),
    (GOOD + "[limits]\nmax_velocity_deg_s = [1, 2, 3, 4]\n", "limits.max_velocity_deg_s"),
    # coincident or collinear points
    (GOOD.replace("base_radius_mm = 290", "base_points_mm = [[0, 0], [0, 0], [0, 100]]"), "geometry.base_points_mm"),
    (GOOD.replace("base_radius_mm = 290", "base_points_mm = [[0, 0], [100, 0], [200, 0]]"), "geometry.base_points_mm"),
    (GOOD.replace("platform_radius_mm = 130", "platform_points_mm = [[0, 0], [50, 50], [100, 100]]"),
     "geometry.platform_points_mm"),
    # unknown keys
    (GOOD + "colour = 'red'\n", "geometry.colour"),
    ("[geometry]\n" + GOOD.split("[geometry]\n")[1] + "[extras]\na = 1\n", "extras"),
    (GOOD + "[limits]\nmax_speed_deg_s = 30\n", "limits.max_speed_deg_s"),
    (GOOD + "[planning]\nmargin = 5\n", "planning.margin"),
    (GOOD + "[needle]\nlength_m = 5\n", "needle.length_m"),
    (GOOD + "[assembly]\nworking_mode = \"+*+\"\n", "assembly.working_mode"),
    (GOOD + "[assembly]\ntype2_sign = 0\n", "assembly.type2_sign"),
    (GOOD + "[collision]\nlink_radius_mm = -1\n", "collision.link_radius_mm"),
    (GOOD + "[robot]\njoint_names = [\"a\", \"a\", \"b\"]\n", "robot.joint_names"),
    (GOOD + "[limits]\nmax_velocity_deg_s = 1e300\n", "limits.max_velocity_deg_s"),
    (GOOD + "[limits]\njoint_min_deg = [inf, 0, 0]\njoint_max_deg = 90\n", "limits.joint_min_deg[0]"),
    # missing keys
    ("[limits]\nmax_velocity_deg_s = 30\n", "geometry"),
    (GOOD.replace("proximal_mm = 170\n", ""), "geometry.proximal_mm"),
    (GOOD.replace("distal_mm = 130\n", ""), "geometry.distal_mm"),
    (GOOD.replace("base_radius_mm = 290\n", ""), "geometry.base_radius_mm"),
    (GOOD.replace("platform_radius_mm = 130\n", ""), "geometry.platform_radius_mm"),
    # both radius and points
    (GOOD + "base_points_mm = [[0, 0], [100, 0], [0, 100]]\n", "base_points_mm"),
    # limits and margins out of range
    (GOOD + "[limits]\njoint_min_deg = -90\n", "limits.joint_min_deg"),
    (GOOD + "[limits]\njoint_min_deg = 10\njoint_max_deg = 0\n", "limits.joint_min_deg"),
    (GOOD + "[limits]\nmax_jerk_deg_s3 = -5\n", "limits.max_jerk_deg_s3"),
    (GOOD + "[planning]\nreach_margin_mm = -1\n", "planning.reach_margin_mm"),
    (GOOD + "[planning]\ntype2_min = 0\n", "planning.type2_min"),
    (GOOD + "[needle]\ntip_mm = [0, 1, 2]\n", "needle.tip_mm"),
    (GOOD + "[needle]\ninsertion_speed_mm_s = 0\n", "needle.insertion_speed_mm_s"),
    (GOOD + "[needle]\naxis_deg = true\n", "needle.axis_deg"),
]


@pytest.mark.parametrize(("text", "key"), BAD_FILES, ids=[k for _, k in BAD_FILES])
def test_bad_robot_file_names_the_key(tmp_path: Path, text: str, key: str) -> None:
    with pytest.raises(RobotFileError) as info:
        Robot.from_toml(_write(tmp_path, text))
    assert key in info.value.key
    assert key in str(info.value)
    assert isinstance(info.value, InputError) and isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)


def test_missing_file_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        Robot.from_toml(tmp_path / "nope.toml")


def test_invalid_toml_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not valid TOML"):
        Robot.from_toml(_write(tmp_path, "[geometry\nproximal_mm = 1\n"))


def test_not_utf8_is_an_input_error(tmp_path: Path) -> None:
    p = tmp_path / "robot.toml"
    p.write_bytes(b"\xff\xfe[geometry]\n")
    with pytest.raises(InputError, match="not UTF-8"):
        Robot.from_toml(p)


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"proximal_mm": (170.0, -1.0, 170.0)}, "geometry.proximal_mm[1]"),
    ({"distal_mm": float("nan")}, "geometry.distal_mm"),
    ({"base_points_mm": ((0.0, 0.0), (1.0, 1.0), (2.0, 2.0))}, "geometry.base_points_mm"),
])
def test_constructor_validates(robot: Robot, kwargs: dict, key: str) -> None:
    args = {"base_points_mm": robot.base_points_mm, "platform_points_mm": robot.platform_points_mm,
            "proximal_mm": robot.proximal_mm, "distal_mm": robot.distal_mm} | kwargs
    with pytest.raises(RobotFileError) as info:
        Robot(**args)
    assert info.value.key == key


def test_joint_limits_validate() -> None:
    with pytest.raises(RobotFileError):
        JointLimits(position_min_rad=(0.0, 0.0, 0.0), position_max_rad=None)
    with pytest.raises(RobotFileError):
        JointLimits(max_velocity_rad_s=(1.0, 0.0, 1.0))
    assert not JointLimits().has_position_limits


def test_the_documented_complete_robot_file_is_the_default_robot() -> None:
    import tomllib

    doc = (Path(__file__).resolve().parents[1] / "docs" / "conventions.md").read_text()
    block = doc.split("**Complete example.**")[1].split("```toml")[1].split("```")[0]
    robot = Robot.from_dict(tomllib.loads(block))
    assert robot == Robot.default() and robot.fingerprint == Robot.default().fingerprint
    assert robot.assembly.working_mode == "+++" and robot.joint_names == ("theta1", "theta2", "theta3")
