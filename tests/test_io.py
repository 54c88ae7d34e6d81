"""Trajectory files: CSV out and in (round trip, determinism, bad input), the JointTrajectory JSON out."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from test_verify import base, smooth_trajectory

from needleplan.errors import InputError
from needleplan.io import (
    STANDARD_COLUMNS,
    read_trajectory_csv,
    ros_time,
    samples_to_csv_text,
    trajectory_message,
    write_csv,
    write_trajectory_json,
)
from needleplan.samples import Samples

HEADER = ("t_s,x_mm,y_mm,phi_deg,theta1_deg,theta2_deg,theta3_deg,dtheta1_deg_s,dtheta2_deg_s,"
          "dtheta3_deg_s,ddtheta1_deg_s2,ddtheta2_deg_s2,ddtheta3_deg_s2")


def small() -> Samples:
    s = base()
    k = slice(0, 5)
    return Samples(s.t_s[k], s.poses[k], s.theta_rad[k], s.dtheta_rad_s[k], s.ddtheta_rad_s2[k],
                   extra={"tip_x_mm": np.arange(5) * 0.5, "phase": np.array(["approach"] * 3 + ["insert, slow"] * 2)})


# ---------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------
def test_header_units_and_extra_columns_in_order(tmp_path: Path) -> None:
    s = small()
    path = tmp_path / "t.csv"
    write_csv(path, s)
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[0] == HEADER + ",tip_x_mm,phase"
    assert len(lines) == 6
    first = lines[1].split(",")
    assert first[0] == "0.0"
    assert float(first[4]) == pytest.approx(math.degrees(s.theta_rad[0, 0]), rel=1e-15)  # degrees
    assert lines[-1].endswith(',"insert, slow"')  # a comma inside a text value is quoted


def test_output_is_deterministic_and_matches_the_text(tmp_path: Path) -> None:
    s = base()
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    write_csv(a, s)
    write_csv(b, s)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() == samples_to_csv_text(s).encode("utf-8")
    assert samples_to_csv_text(s) == samples_to_csv_text(base())
    assert b"\r" not in a.read_bytes()


def test_no_derivative_columns_when_the_samples_have_none(tmp_path: Path) -> None:
    s = smooth_trajectory(derivatives="")
    text = samples_to_csv_text(s)
    assert text.splitlines()[0] == "t_s,x_mm,y_mm,phi_deg,theta1_deg,theta2_deg,theta3_deg"
    back = read_trajectory_csv(_write(tmp_path, text))
    assert back.dtheta_rad_s is None and back.ddtheta_rad_s2 is None


def test_rate_must_match_the_sample_spacing(tmp_path: Path) -> None:
    s = base()  # 250 Hz
    write_csv(tmp_path / "ok.csv", s, rate_hz=250)
    with pytest.raises(InputError, match="250|1000"):
        write_csv(tmp_path / "bad.csv", s, rate_hz=1000)
    assert not (tmp_path / "bad.csv").exists()


def test_write_is_atomic_a_refused_write_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    write_csv(path, small())
    before = path.read_bytes()
    s = small()
    bad = Samples(s.t_s, s.poses, np.where(np.arange(5)[:, None] == 2, np.nan, s.theta_rad))
    with pytest.raises(InputError, match="NaN"):
        write_csv(path, bad)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]  # no temporary left behind
    with pytest.raises(InputError, match="does not exist"):
        write_csv(tmp_path / "missing" / "t.csv", s)


def test_extra_column_may_not_shadow_a_standard_one() -> None:
    s = small()
    with pytest.raises(InputError, match="t_s"):
        samples_to_csv_text(Samples(s.t_s, s.poses, s.theta_rad, extra={"t_s": s.t_s}))


# ---------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------
def test_round_trip_of_a_trajectory(tmp_path: Path) -> None:
    s = small()
    back = read_trajectory_csv(_write(tmp_path, samples_to_csv_text(s)))
    assert np.array_equal(back.t_s, s.t_s)
    assert np.allclose(back.poses, s.poses, rtol=1e-14, atol=0)
    assert np.allclose(back.theta_rad, s.theta_rad, rtol=1e-14, atol=0)
    assert np.allclose(back.dtheta_rad_s, s.dtheta_rad_s, rtol=1e-14, atol=0)
    assert np.allclose(back.ddtheta_rad_s2, s.ddtheta_rad_s2, rtol=1e-14, atol=0)
    assert list(back.extra) == ["tip_x_mm", "phase"]
    assert back.extra["tip_x_mm"].dtype == float and np.array_equal(back.extra["tip_x_mm"], s.extra["tip_x_mm"])
    assert back.extra["phase"].tolist() == s.extra["phase"].tolist()


def test_reads_files_from_other_tools(tmp_path: Path) -> None:
    # other column order, spaces, a comment, CRLF line ends, a BOM, no derivative columns
    text = ("\ufeff# exported by another tool\r\n"
            "theta3_deg, theta2_deg, theta1_deg, t_s, x_mm, y_mm, phi_deg, note\r\n"
            "-136.27669099, -16.27669099, 103.72330901, 0, 0, 0, 0, a\r\n"
            "\r\n"
            "-136.27669099, -16.27669099, 103.72330901, 0.5, 0, 0, 0, b\r\n")
    s = read_trajectory_csv(_write(tmp_path, text))
    assert s.t_s.tolist() == [0.0, 0.5]
    assert s.theta_rad[0] == pytest.approx(np.radians([103.72330901, -16.27669099, -136.27669099]))
    assert s.dtheta_rad_s is None
    assert s.extra["note"].tolist() == ["a", "b"]


@settings(max_examples=60, deadline=None)
@given(
    hnp.arrays(float, st.tuples(st.integers(1, 6), st.just(13)),
               elements=st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False, allow_subnormal=False)),
)
def test_csv_round_trip_of_numbers(values: np.ndarray) -> None:
    t = np.arange(values.shape[0], dtype=float)
    s = Samples(t, values[:, 1:4], values[:, 4:7], values[:, 7:10], values[:, 10:13],
                extra={"w": values[:, 0]})
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        back = read_trajectory_csv(_write(Path(d), samples_to_csv_text(s)))
    for name in ("poses", "theta_rad", "dtheta_rad_s", "ddtheta_rad_s2"):
        assert np.allclose(getattr(back, name), getattr(s, name), rtol=1e-9, atol=1e-300), name
    assert np.array_equal(back.extra["w"], s.extra["w"])  # plain numbers: exact
    assert np.array_equal(back.poses[:, :2], s.poses[:, :2])


GOOD = "t_s,x_mm,y_mm,phi_deg,theta1_deg,theta2_deg,theta3_deg\n0,0,0,0,1,2,3\n"

BAD_INPUT = [
    ("missing", None, "not found"),
    ("empty", "", "empty"),
    ("blank", "\n\n  \n", "empty"),
    ("no header", "0,0,0,0,1,2,3\n", "no header"),
    ("header only", GOOD.splitlines()[0] + "\n", "no data"),
    ("missing column", "t_s,x_mm,y_mm,theta1_deg,theta2_deg,theta3_deg\n0,0,0,1,2,3\n", "phi_deg"),
    ("duplicate column", GOOD.splitlines()[0] + ",x_mm\n0,0,0,0,1,2,3,4\n", "duplicate column 'x_mm'"),
    ("non-numeric", GOOD + "0.1,0,zero,0,1,2,3\n", "line 3, column y_mm: 'zero'"),
    ("empty value", GOOD + "0.1,0,,0,1,2,3\n", "line 3, column y_mm"),
    ("ragged", GOOD + "0.1,0,0,0,1,2\n", "line 3: 6 fields"),
    ("nan", GOOD + "0.1,0,0,nan,1,2,3\n", "line 3, column phi_deg"),
    ("inf", GOOD + "0.1,0,0,0,1,-inf,3\n", "line 3, column theta2_deg"),
    ("partial velocity", GOOD.splitlines()[0] + ",dtheta1_deg_s,dtheta2_deg_s\n0,0,0,0,1,2,3,0,0\n",
     "dtheta3_deg_s"),
    ("nan in extra", GOOD.splitlines()[0] + ",w\n0,0,0,0,1,2,3,nan\n", "column w"),
    ("not utf-8", b"t_s,x\xff\n", "UTF-8"),
]


@pytest.mark.parametrize(("name", "content", "needle"), BAD_INPUT, ids=[b[0] for b in BAD_INPUT])
def test_unreadable_input_is_a_one_line_input_error(tmp_path: Path, name: str, content: str | bytes | None,
                                                    needle: str) -> None:
    path = tmp_path / "bad.csv"
    if content is not None:
        _write(tmp_path, content, "bad.csv")
    with pytest.raises(InputError) as exc:
        read_trajectory_csv(path)
    msg = str(exc.value)
    assert "\n" not in msg
    assert str(path) in msg
    assert needle in msg


def test_good_minimal_file_reads() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        s = read_trajectory_csv(_write(Path(d), GOOD))
    assert len(s) == 1 and s.theta_rad[0, 2] == pytest.approx(math.radians(3))


# ---------------------------------------------------------------------------------------
# JSON
# ---------------------------------------------------------------------------------------
def test_joint_trajectory_json(tmp_path: Path) -> None:
    s = smooth_trajectory(mode="---", rate_hz=50.0)  # joint 1 passes +-180 deg
    path = tmp_path / "t.json"
    write_trajectory_json(path, s, joint_names=("j1", "j2", "j3"))
    data = json.loads(path.read_text(encoding="utf-8"))
    assert set(data) == {"header", "joint_names", "points"}               # the message's fields only
    assert data["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    assert data["joint_names"] == ["j1", "j2", "j3"]
    pts = data["points"]
    assert len(pts) == len(s)
    assert all(set(p) == {"positions", "velocities", "accelerations", "effort", "time_from_start"} for p in pts)
    assert pts[0]["time_from_start"] == {"sec": 0, "nanosec": 0}
    assert pts[-1]["time_from_start"] == {"sec": 4, "nanosec": 0}
    ns = [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"] for p in pts]
    assert ns == [round(t * 1e9) for t in s.t_s]
    assert all(0 <= p["time_from_start"]["nanosec"] < 10**9 and p["effort"] == [] for p in pts)
    pos = np.array([p["positions"] for p in pts])
    # continuous positions: equal to the stored angles modulo 2 pi, no jump between points
    assert np.allclose(np.remainder(pos - s.theta_rad + np.pi, 2 * np.pi) - np.pi, 0.0, atol=1e-12)
    assert np.max(np.abs(np.diff(pos, axis=0))) < 0.5
    assert np.array_equal([p["velocities"] for p in pts], s.dtheta_rad_s)
    assert np.array_equal([p["accelerations"] for p in pts], s.ddtheta_rad_s2)
    path2 = tmp_path / "u.json"
    write_trajectory_json(path2, s, joint_names=("j1", "j2", "j3"))
    assert path.read_bytes() == path2.read_bytes()


def test_joint_trajectory_positions_are_the_continuous_angles_as_given() -> None:
    """Angles past +-180 deg (turns included) are written as they are, bit for bit."""
    s = smooth_trajectory(rate_hz=20.0)
    turned = Samples(s.t_s, s.poses, s.theta_rad + np.array([2 * np.pi, 0.0, -4 * np.pi]), s.dtheta_rad_s,
                     s.ddtheta_rad_s2)
    msg = trajectory_message(turned)
    assert np.array_equal([p["positions"] for p in msg["points"]], turned.theta_rad)


def test_ros_time_rounds_to_nanoseconds_and_refuses_what_it_cannot_hold() -> None:
    assert ros_time(0.0) == {"sec": 0, "nanosec": 0}
    assert ros_time(1.25) == {"sec": 1, "nanosec": 250_000_000}
    assert ros_time(2.9999999999) == {"sec": 3, "nanosec": 0}                 # rounds up into the next second
    assert ros_time(0.1234567894) == {"sec": 0, "nanosec": 123456789}
    for bad in (-1e-3, math.inf, math.nan, 2.0**31):
        with pytest.raises(InputError):
            ros_time(bad)


def test_a_last_point_within_a_nanosecond_of_the_previous_one_is_merged() -> None:
    """The end time may follow the last regular sample by less than 1 ns: one stamp, the end kept."""
    s = smooth_trajectory(rate_hz=10.0)
    t = s.t_s.copy()
    t[-1] = t[-2] + 2e-10
    msg = trajectory_message(Samples(t, s.poses, s.theta_rad))
    assert len(msg["points"]) == len(s) - 1
    assert msg["points"][-1]["positions"] == s.theta_rad[-1].tolist()
    with pytest.raises(InputError, match="increase"):
        trajectory_message(Samples(t[::-1].copy(), s.poses, s.theta_rad))


def test_joint_trajectory_json_without_derivatives_and_bad_names(tmp_path: Path) -> None:
    s = smooth_trajectory(derivatives="", rate_hz=10.0)
    path = tmp_path / "t.json"
    write_trajectory_json(path, s)
    data = json.loads(path.read_text(encoding="utf-8"))
    assert data["joint_names"] == ["theta1", "theta2", "theta3"]
    assert data["points"][3]["velocities"] == [] and data["points"][3]["accelerations"] == []
    for names in (("a", "a", "b"), ("a", "b"), ("a", "b", ""), ("a", "b", " c"), "abc"):
        with pytest.raises(InputError, match="joint names"):
            write_trajectory_json(tmp_path / "x.json", s, joint_names=names)
    assert not (tmp_path / "x.json").exists()


def test_standard_columns_constant_matches_the_documented_header() -> None:
    assert ",".join(STANDARD_COLUMNS) == HEADER


def _write(folder: Path, content: str | bytes, name: str = "t.csv") -> Path:
    path = folder / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_bytes(content.encode("utf-8"))
    return path


def test_write_csv_samples_a_trajectory_object_at_the_rate(tmp_path: Path) -> None:
    calls: list[float] = []

    class FakeTrajectory:
        def sample_rate(self, rate_hz: float) -> Samples:
            calls.append(rate_hz)
            return small()

    write_csv(tmp_path / "t.csv", FakeTrajectory(), rate_hz=500)
    assert calls == [500.0]
    assert (tmp_path / "t.csv").read_text(encoding="utf-8") == samples_to_csv_text(small())
    with pytest.raises(InputError, match="rate_hz"):
        write_csv(tmp_path / "u.csv", FakeTrajectory())
    with pytest.raises(InputError, match="rate_hz"):
        write_csv(tmp_path / "u.csv", FakeTrajectory(), rate_hz=-1)
    with pytest.raises(InputError, match="sample_rate"):
        write_csv(tmp_path / "u.csv", object(), rate_hz=100)
    assert not (tmp_path / "u.csv").exists()
