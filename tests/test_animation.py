"""Animations: one frame per 1/fps s of motion, the robot drawn where the kinematics puts it,
the smallest margins "so far" as an independent computation gives them, GIF and MP4 files
that image and video tools read, and bad options refused before planning."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.cli import main
from needleplan.plots import animation
from needleplan.samples import sample_times

ROBOT = npl.Robot.default()
SEED = ["plan", "--from", "0,0,0", "--to", "60,60,30"]
LEG_RGB = np.array([31, 119, 180])          # tab:blue


@pytest.fixture(scope="module")
def seed() -> npl.PlanResult:
    return npl.plan(ROBOT, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30))


def test_frames_follow_the_motion_in_real_time(tmp_path: Path, seed: npl.PlanResult) -> None:
    s = seed.sample_rate(100.0)
    path = tmp_path / "a.gif"
    n = npl.render_animation(ROBOT, s, path, mode=seed.mode, fps=20.0, size_px=(320, 240))
    expected = len(sample_times(seed.duration_s, 20.0))
    assert n == expected
    im = Image.open(path)
    assert (im.format, im.size, im.n_frames) == ("GIF", (320, 240), expected)
    assert im.info["duration"] == 50 and im.info["loop"] == 0
    first = np.asarray(im.convert("RGB"))
    im.seek(im.n_frames - 1)
    last = np.asarray(im.convert("RGB"))
    assert np.mean(np.any(first != last, axis=-1)) > 0.005           # the robot moved
    idx = animation.frame_indices(s.t_s, 20.0)
    assert idx[0] == 0 and idx[-1] == len(s) - 1 and np.all(np.diff(idx) > 0)
    assert np.allclose(s.t_s[idx[:-1]], np.arange(len(idx) - 1) / 20.0, atol=1e-9)


def test_the_legs_are_drawn_where_the_kinematics_puts_them(seed: npl.PlanResult) -> None:
    s = seed.sample_rate(100.0)
    scene = animation.RobotScene(ROBOT, s, seed.mode, (600, 600), (), None, None, None, None)
    for k in (0, len(s) // 2, len(s) - 1):
        frame = scene.frame(k)
        theta = kin.joint_angles(ROBOT, s.poses[k], seed.mode)       # from the pose, not the samples' angles
        elbows = kin.elbow_points(ROBOT, theta)
        for i in range(3):
            middle = (ROBOT.base_xy[i] + elbows[i]) / 2                 # the middle of the proximal link
            r, c = scene.pixel(middle)
            patch = frame[r - 2:r + 3, c - 2:c + 3].reshape(-1, 3).astype(int)
            assert np.min(np.abs(patch - LEG_RGB).sum(axis=1)) < 40, (k, i)


def test_the_smallest_margins_so_far(seed: npl.PlanResult) -> None:
    s = seed.sample_rate(100.0)
    scene = animation.RobotScene(ROBOT, s, seed.mode, (400, 400), (), None, None, None, None)
    margins = kin.reach_margins(ROBOT, s.poses)
    index = np.abs(kin.type2_index(ROBOT, s.poses, seed.mode))
    for k in (0, 40, len(s) - 1):
        text = scene.status(k)
        low = margins[: k + 1].min(axis=0)
        assert f"reach margin {low.min():.2f} mm (leg {int(np.argmin(low)) + 1})" in text
        assert f"|type-2 index| {index[: k + 1].min():.4f}" in text
        assert f"t = {s.t_s[k]:6.3f} s of {seed.duration_s:.3f} s" in text
    # at the end: the plan's own smallest figures
    assert f"{min(seed.min_reach_margin_mm):.2f} mm" in scene.status(len(s) - 1)


def test_insertion_animation_from_the_command_line(tmp_path: Path) -> None:
    gif = tmp_path / "i.gif"
    rc = main(["insert", "--target", "0,50", "--entry-segment", "-30,0:30,0", "--avoid", "-300,200,4", "--retract",
               "--animate", str(gif), "--animate-fps", "4", "--animate-size", "300x200"])
    assert rc == 0
    im = Image.open(gif)
    assert im.size == (300, 200) and im.info["duration"] == 250
    res = npl.plan_insertion(ROBOT, target=(0, 50), entry_segment=((-30, 0), (30, 0)), avoid=[(-300, 200, 4)],
                             retract=True)
    assert im.n_frames == len(sample_times(res.duration_s, 4.0))


def test_mp4_when_ffmpeg_exists(tmp_path: Path, seed: npl.PlanResult, monkeypatch: pytest.MonkeyPatch) -> None:
    exe = animation.ffmpeg_path()
    assert exe is not None                        # imageio-ffmpeg is in the test extra
    out = tmp_path / "a.mp4"
    assert main([*SEED, "--animate", str(out), "--animate-size", "321x241"]) == 0
    data = out.read_bytes()
    assert data[4:8] == b"ftyp"
    probe = subprocess.run([exe, "-i", str(out)], capture_output=True, text=True)   # ffmpeg describes it
    assert "h264" in probe.stderr and "320x240" in probe.stderr                    # even sizes for yuv420p
    frames = len(sample_times(seed.duration_s, 20.0))
    assert f"{frames / seed.duration_s:.0f}".startswith("20") or "20 fps" in probe.stderr
    # no ffmpeg anywhere: exit 2 before planning, nothing written
    monkeypatch.setattr(animation, "ffmpeg_path", lambda: None)
    rc = main([*SEED, "--animate", str(tmp_path / "b.mp4"), "--out", str(tmp_path / "b.csv")])
    assert rc == 2 and not (tmp_path / "b.mp4").exists() and not (tmp_path / "b.csv").exists()


@pytest.mark.parametrize("argv, needle", [
    (["--animate", "{tmp}/a.avi"], ".gif or .mp4"),
    (["--animate", "{tmp}/missing/a.gif"], "does not exist"),
    (["--animate", "{tmp}/a.gif", "--animate-fps", "0"], "--animate-fps"),
    (["--animate", "{tmp}/a.gif", "--animate-fps", "nan"], "--animate-fps"),
    (["--animate", "{tmp}/a.gif", "--animate-size", "640"], "WIDTHxHEIGHT"),
    (["--animate", "{tmp}/a.gif", "--animate-size", "10x10"], "[120, 2000]"),
])
def test_bad_animation_options_exit_2(argv: list[str], needle: str, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    rc = main([*SEED, "--json", *(a.format(tmp=tmp_path) for a in argv)])
    out, err = capsys.readouterr()
    assert rc == 2 and needle in err and json.loads(out)["status"] == "invalid"
    assert list(tmp_path.iterdir()) == []


def test_library_checks_its_arguments(tmp_path: Path, seed: npl.PlanResult,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    s = seed.sample_rate(50.0)
    for kwargs, needle in (({"fps": 0.0}, "frame rate"), ({"fps": True}, "frame rate"),
                           ({"size_px": (100, 5000)}, "frame size"), ({"body": [[0, 0], [1, 1]]}, "polygon")):
        with pytest.raises(npl.InputError, match=needle):
            npl.render_animation(ROBOT, s, tmp_path / "x.gif", **kwargs)   # type: ignore[arg-type]
    with pytest.raises(npl.InputError, match="Samples"):
        npl.render_animation(ROBOT, seed, tmp_path / "x.gif")            # type: ignore[arg-type]
    # hooks for a body and keep-outs, and a long trajectory gets fewer frames, not millions
    n = npl.render_animation(ROBOT, s, tmp_path / "b.gif", body=[[-200, 150], [200, 150], [0, 250]],
                             keep_outs=[(100, 100, 10)], size_px=(200, 200), fps=60.0)
    assert n == len(sample_times(seed.duration_s, 60.0))
    monkeypatch.setattr(animation, "MAX_FRAMES", 30)
    long = npl.Samples(s.t_s * 2000.0, s.poses, s.theta_rad)
    assert npl.render_animation(ROBOT, long, tmp_path / "l.gif", size_px=(120, 120)) == 30
    assert math.isfinite(long.duration_s)


def test_ffmpeg_lookup_prefers_the_one_on_path(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    fake = tmp_path / "ffmpeg"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path))
    assert animation.ffmpeg_path() == shutil.which("ffmpeg") == str(fake)
