"""`needleplan workspace`: output, JSON shape, refusals (exit 2, one line) and --plot."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

from needleplan.cli import main  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(["workspace", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    rc, out, err = run(capsys, *argv, "--json")
    assert rc == 0, err
    return json.loads(out)


def test_default_is_seed_grid_at_phi0(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys)
    assert rc == 0 and err == ""
    assert "from -180 to 180 mm in 1 mm steps (361 x 361 cells)" in out
    assert "64,782" in out and "total: 64,782 mm^2" in out


def test_json_shape(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "--phi", "-30", "--phi", "30", "--grid", "-180:180:2")
    assert set(d) == {"schema_version", "status", "command", "grid", "orientations", "total_area_mm2", "total_cells"}
    assert d["grid"] == {"min_mm": -180.0, "max_mm": 180.0, "step_mm": 2.0}
    assert [o["phi_deg"] for o in d["orientations"]] == [-30.0, 30.0]
    for o in d["orientations"]:
        assert set(o) == {"phi_deg", "area_mm2", "cells"}
        assert o["area_mm2"] == o["cells"] * 4.0
    a, b = (o["area_mm2"] for o in d["orientations"])
    assert a == b                                                   # area(phi) == area(-phi)
    assert max(a, b) <= d["total_area_mm2"] <= a + b
    assert d["total_area_mm2"] == d["total_cells"] * 4.0


def test_phi_values_several_ways(capsys: pytest.CaptureFixture[str]) -> None:
    d1 = run_json(capsys, "--phi", "-10", "0", "10", "--grid", "-180:180:5")
    d2 = run_json(capsys, "--phi", "-10,0,10", "--grid", "-180:180:5")
    d3 = run_json(capsys, "--phi", "10", "--phi", "-10", "--phi", "0", "--phi", "0", "--grid", "-180:180:5")
    assert d1 == d2 == d3
    assert [o["phi_deg"] for o in d1["orientations"]] == [-10.0, 0.0, 10.0]


def test_range_sweep(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "--range", "-90:90:5", "--grid", "-180:180:6")
    phis = [o["phi_deg"] for o in d["orientations"]]
    assert phis == [float(v) for v in range(-90, 91, 5)]
    areas = [o["area_mm2"] for o in d["orientations"]]
    assert areas == areas[::-1] and areas[18] == max(areas)
    assert d["total_area_mm2"] > areas[18]


def test_range_and_phi_merge(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "--range", "0:20:10", "--phi", "5", "--grid", "-180:180:10")
    assert [o["phi_deg"] for o in d["orientations"]] == [0.0, 5.0, 10.0, 20.0]


def test_mode_adds_singularity_free_area(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "--phi", "0", "30", "--mode", "+++", "--grid", "-180:180:3")
    assert d["mode"] == "+++" and d["type2_min"] == 0.2 and d["type2_sign"] == 1
    for o in d["orientations"]:
        assert 0 < o["singularity_free_area_mm2"] < o["area_mm2"]
        assert o["singularity_free_area_mm2"] == o["singularity_free_cells"] * 9.0
    rc, out, _ = run(capsys, "--phi", "0", "--mode", "+++", "--grid", "-180:180:3")
    assert rc == 0 and "singularity-free" in out and "+++" in out


def test_text_summary_lists_every_orientation(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "--range", "-20:20:10", "--grid", "-180:180:4")
    assert rc == 0
    lines = out.splitlines()
    assert lines[1].split()[:2] == ["phi", "(deg)"]
    assert [ln.split()[0] for ln in lines[2:7]] == ["-20", "-10", "0", "10", "20"]
    assert lines[-1].startswith("total (union of 5 orientations): ") and lines[-1].endswith("cells)")


@pytest.mark.parametrize("argv, needle", [
    (["--grid", "0:0:1"], "min must be < max"),
    (["--grid", "10:-10:1"], "min must be < max"),
    (["--grid", "-180:180:0"], "step must be > 0"),
    (["--grid", "-180:180:-1"], "step must be > 0"),
    (["--grid", "nan:180:1"], "not a finite number"),
    (["--grid", "-180:inf:1"], "not a finite number"),
    (["--grid", "a:b:c"], "not a number"),
    (["--grid", "-180:180"], "expected 3 numbers"),
    (["--grid", "-180:180:0.05"], "exceeds"),
    (["--grid", "-180:180:1", "--range", "-90:90:1"], "exceeds"),
    (["--range", "-90:90:0"], "step must be > 0"),
    (["--range", "90:-90:5"], "min must be < max"),
    (["--range", "-90:90:1e-12"], "more than"),
    (["--range", "0:nan:5"], "not a finite number"),
    (["--range", "junk"], "expected 3 numbers"),
    (["--phi", "ten"], "not a number"),
    (["--phi", "nan"], "not a finite number"),
    (["--phi", "1e9"], "out of range"),
    (["--mode", "+x+"], "working mode"),
    (["--robot", "/nonexistent/robot.toml"], "robot file not found"),
    (["--plot", "out.txt"], ".png"),
    (["--plot", "/nonexistent/dir/out.png"], "does not exist"),
])
def test_bad_arguments_exit_2_with_one_line(capsys: pytest.CaptureFixture[str], argv: list[str],
                                            needle: str) -> None:
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("needleplan workspace: error: ")
    assert needle in err
    assert "Traceback" not in err


def test_unknown_option_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = run(capsys, "--phis", "3")
    assert rc == 2 and err.count("\n") == 1


def test_plot_writes_png_atomically(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for argv, name in ((["--phi", "0"], "margin.png"), (["--phi", "0", "--mode", "+-+"], "type2.png"),
                       (["--phi", "0", "10"], "overlay.png"), (["--range", "-90:90:15"], "map.png")):
        target = tmp_path / name
        rc, _, err = run(capsys, *argv, "--grid", "-180:180:6", "--plot", str(target))
        assert rc == 0, err
        assert target.read_bytes()[:8] == PNG
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.png", "margin.png", "overlay.png", "type2.png"]


def test_refused_run_leaves_existing_plot_alone(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    target = tmp_path / "keep.png"
    target.write_bytes(b"old")
    rc, _, _ = run(capsys, "--grid", "0:0:1", "--plot", str(target))
    assert rc == 2 and target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.png"]


def test_robot_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "robot.toml"
    f.write_text("[geometry]\nbase_radius_mm = 290\nplatform_radius_mm = 130\n"
                 "proximal_mm = 180\ndistal_mm = 140\n")
    bigger = run_json(capsys, "--robot", str(f), "--grid", "-200:200:4")
    seed = run_json(capsys, "--grid", "-200:200:4")
    assert bigger["total_area_mm2"] > seed["total_area_mm2"]
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry]\nbase_radius_mm = 290\n")
    rc, _, err = run(capsys, "--robot", str(bad))
    assert rc == 2 and "geometry." in err and err.count("\n") == 1


def test_help(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "--help")
    assert rc == 0 and "--range FROM:TO:STEP" in out and "--grid MIN:MAX:STEP" in out
