"""Animations of a sampled trajectory: the robot moving, the time and the smallest margins so far.

:func:`render_animation` draws any :class:`~needleplan.samples.Samples` (a plan, an insertion,
later a stop or a session) frame by frame and writes a GIF (Pillow, which comes with
matplotlib) or an MP4 (H.264 by ffmpeg: on ``PATH``, or the binary of the
``imageio-ffmpeg`` package). The scene that does not move is drawn once; each frame
redraws only the robot, the path so far and the text (matplotlib's blitting). Each frame shows the base, the three legs in
the trajectory's joint angles (proximal and distal links), the platform, the needle (holder
to tip) and the path of the platform centre so far; keep-out circles, a body polygon, the
skin and the insertion line when given; and the time, the phase, the smallest reach margin
and the smallest |type-2 index| reached so far (over every sample up to the frame, not
only the frames).

Frames are spaced 1 / fps in trajectory time (the animation plays in real time), the last
at the end. matplotlib is imported lazily; nothing is shown. Units: mm, s (deg on screen).
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from .figures import new_axes

if TYPE_CHECKING:
    from ..robot import Robot
    from ..samples import Samples

#: Formats by file suffix.
FORMATS = (".gif", ".mp4")
#: Bounds of the frame rate, frames/s, and of the frame size, px.
FPS_RANGE = (1.0, 60.0)
SIZE_RANGE_PX = (120, 2000)
#: Most frames one animation may have (a long or slow trajectory gets a lower frame rate).
MAX_FRAMES = 1200
DPI = 100.0
LEG_COLOR, PLATFORM_COLOR, NEEDLE_COLOR, TRACE_COLOR = "tab:blue", "0.35", "black", "tab:purple"
KEEP_OUT_COLOR, BODY_COLOR, SKIN_COLOR = "#d62728", "#f4c7a1", "#8c510a"


def ffmpeg_path() -> str | None:
    """The ffmpeg that MP4 output uses: matplotlib's ``animation.ffmpeg_path`` when it is a
    program on ``PATH`` (default ``ffmpeg``), else the binary of ``imageio-ffmpeg`` when
    installed, else None."""
    import matplotlib

    found = shutil.which(str(matplotlib.rcParams["animation.ffmpeg_path"]))
    if found:
        return found
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    exe: str = imageio_ffmpeg.get_ffmpeg_exe()
    return exe if os.path.isfile(exe) else None


def check_format(path: str | os.PathLike[str]) -> str:
    """The format of an animation file name, ``".gif"`` or ``".mp4"`` (InputError for another
    suffix, or for MP4 when no ffmpeg is found)."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"an animation is a .gif or .mp4 file, got {os.fspath(path)!r}")
    if suffix == ".mp4" and ffmpeg_path() is None:
        raise InputError("writing .mp4 needs ffmpeg (on PATH, or pip install imageio-ffmpeg); write a .gif instead")
    return suffix


def check_fps(fps: float) -> float:
    """A frame rate in :data:`FPS_RANGE` frames/s (InputError otherwise)."""
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not (FPS_RANGE[0] <= fps <= FPS_RANGE[1]):
        raise InputError(f"frame rate must be a number in [{FPS_RANGE[0]:g}, {FPS_RANGE[1]:g}] frames/s, got {fps!r}")
    return float(fps)


def check_size(size_px: Sequence[int]) -> tuple[int, int]:
    """A frame size (width, height) in px, each in :data:`SIZE_RANGE_PX` (InputError otherwise)."""
    lo, hi = SIZE_RANGE_PX
    if (isinstance(size_px, str) or len(size_px) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi for v in size_px)):
        raise InputError(f"frame size must be two whole numbers of px in [{lo}, {hi}], got {size_px!r}")
    return int(size_px[0]), int(size_px[1])


def frame_indices(t_s: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the samples shown: the last sample at or before each frame time 0, 1/fps,
    ..., the last frame at the end (shape (F,))."""
    from ..samples import sample_times

    t = np.asarray(t_s, dtype=float)
    frames = sample_times(float(t[-1] - t[0]), fps) + float(t[0])
    return np.clip(np.searchsorted(t, frames + 1e-9, side="right") - 1, 0, t.size - 1)


def _points(robot: Robot, q: np.ndarray, local: tuple[float, float]) -> np.ndarray:
    from ..kinematics import platform_point

    x, y = platform_point(q[:, 0], q[:, 1], np.cos(q[:, 2]), np.sin(q[:, 2]), local[0], local[1])
    return np.stack([x, y], axis=-1)


def _circles(keep_outs: Sequence[Any]) -> list[tuple[float, float, float]]:
    """(x, y, r) of keep-out circles given as triples or as objects with centre_mm/radius_mm."""
    out = []
    for c in keep_outs:
        if hasattr(c, "centre_mm") and hasattr(c, "radius_mm"):
            out.append((float(c.centre_mm[0]), float(c.centre_mm[1]), float(c.radius_mm)))
        else:
            x, y, r = (float(v) for v in c)
            out.append((x, y, r))
    return out


class RobotScene:
    """The figure of an animation: what does not move drawn once, the robot redrawn per frame.

    Parameters as :func:`render_animation` (``size_px`` checked). :meth:`frame` gives the
    pixels of one sample, :meth:`status` its text, :meth:`pixel` where a point (mm) lands.
    """

    def __init__(self, robot: Robot, s: Samples, mode: str | None, size_px: tuple[int, int],
                 keep_outs: Sequence[Any], body: Any, skin_mm: Any, line_mm: Any, title: str | None) -> None:
        from .. import kinematics as kin

        self.s = s
        self.base = robot.base_xy
        q = np.asarray(s.poses, dtype=float)
        self.q = q
        self.elbows = kin.elbow_points(robot, np.asarray(s.theta_rad, dtype=float))          # (K, 3, 2)
        self.plat = kin.platform_points(robot, q)                                            # (K, 3, 2)
        self.tip = _points(robot, q, robot.needle.tip_mm)
        self.holder = _points(robot, q, robot.needle.holder_mm)
        margins = kin.reach_margins(robot, q)                                                # (K, 3)
        self.min_margin = np.minimum.accumulate(np.min(margins, axis=1))
        self.min_leg = np.argmin(np.minimum.accumulate(margins, axis=0), axis=1) + 1          # 1..3
        if mode is None:
            branches, _ = kin.working_mode_of(robot, q[:1], np.asarray(s.theta_rad)[:1])
            mode = "".join("+" if b > 0 else "-" for b in np.ravel(branches)[:3])
        self.mode = mode
        self.min_type2 = np.minimum.accumulate(np.abs(kin.type2_index(robot, q, mode)))
        phase = s.extra.get("phase")
        self.phase = None if phase is None else np.asarray(phase).astype(str)

        w, h = size_px
        self.size = (w, h)
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.fig, ax = new_axes(None, figsize=(w / DPI, h / DPI), dpi=DPI)
        FigureCanvasAgg(self.fig)                 # pixels in memory, for blitting
        top = 1.0 - 78.0 / h                      # room for the title and four lines of text
        ax.set_position((0.01, 0.01, 0.98, top - 0.01))
        self.ax = ax
        self._static(robot, _circles(keep_outs), body, skin_mm, line_mm)
        (self.trace,) = ax.plot([], [], color=TRACE_COLOR, lw=1.4, zorder=7)
        self.legs = [ax.plot([], [], color=LEG_COLOR, lw=2.2, marker="o", ms=5, mfc="white", mec=LEG_COLOR,
                             zorder=5)[0] for _ in range(3)]
        # translucent, so that keep-outs, the skin and the target beneath stay in sight
        self.platform = ax.fill([0, 0, 0], [0, 0, 0], fc=(0.7, 0.7, 0.7, 0.3), ec=PLATFORM_COLOR, lw=1.6, zorder=4)[0]
        (self.needle,) = ax.plot([], [], color=NEEDLE_COLOR, lw=2.0, solid_capstyle="butt", zorder=6)
        (self.tip_mark,) = ax.plot([], [], ls="none", marker="v", ms=5, color=NEEDLE_COLOR, zorder=7)
        self.clock = self.fig.text(0.02, top + 0.005, "", va="bottom", ha="left", fontsize=8, family="monospace")
        self.fig.text(0.5, 1.0 - 4.0 / h, title if title is not None else f"mode {mode}, {s.duration_s:.3f} s",
                      va="top", ha="center", fontsize=10)
        self.dynamic = [self.platform, *self.legs, self.needle, self.tip_mark, self.trace, self.clock]
        for a in self.dynamic:
            a.set_animated(True)
        self.fig.canvas.draw()                    # everything that does not move, once
        self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def _static(self, robot: Robot, circles: list[tuple[float, float, float]], body: Any, skin_mm: Any,
                line_mm: Any) -> None:
        from matplotlib.patches import Circle, Polygon

        ax = self.ax
        base = robot.base_xy
        tri = np.vstack([base, base[:1]])
        ax.plot(tri[:, 0], tri[:, 1], color="black", lw=1.2, zorder=1)
        ax.plot(base[:, 0], base[:, 1], ls="none", marker="s", ms=7, color="black", zorder=6)
        pts = [base, self.elbows.reshape(-1, 2), self.plat.reshape(-1, 2), self.tip, self.holder]
        if body is not None:
            poly = np.asarray(body, dtype=float)
            if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3 or not np.all(np.isfinite(poly)):
                raise InputError(f"body must be a polygon of shape (N >= 3, 2), got shape {poly.shape}")
            ax.add_patch(Polygon(poly, closed=True, fc=BODY_COLOR, ec=SKIN_COLOR, lw=1.2, alpha=0.6, zorder=0))
            pts.append(poly)
        for x, y, r in circles:
            ax.add_patch(Circle((x, y), r, fc=KEEP_OUT_COLOR, ec=KEEP_OUT_COLOR, alpha=0.35, zorder=2))
            pts.append(np.array([[x - r, y - r], [x + r, y + r]]))
        if skin_mm is not None:
            seg = np.asarray(skin_mm, dtype=float).reshape(-1, 2)
            ax.plot(seg[:, 0], seg[:, 1], color=SKIN_COLOR, lw=4, solid_capstyle="round", zorder=2)
        if line_mm is not None:
            ln = np.asarray(line_mm, dtype=float).reshape(2, 2)
            ax.plot(ln[:, 0], ln[:, 1], color="black", lw=1.0, ls="--", zorder=2)
            ax.plot(ln[1:, 0], ln[1:, 1], ls="none", marker="x", ms=8, color=KEEP_OUT_COLOR, zorder=7)
        allp = np.vstack(pts)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        centre, span = (lo + hi) / 2, (hi - lo) * 1.08 + 10.0
        box = ax.get_position()
        box_w, box_h = box.width * self.size[0], box.height * self.size[1]       # px
        scale = max(span[0] / box_w, span[1] / box_h)                            # mm per px
        ax.set_xlim(centre[0] - scale * box_w / 2, centre[0] + scale * box_w / 2)
        ax.set_ylim(centre[1] - scale * box_h / 2, centre[1] + scale * box_h / 2)
        ax.set_aspect("equal", adjustable="box")
        ax.tick_params(labelleft=False, labelbottom=False, length=0)
        ax.xaxis.set_major_locator(_locator())
        ax.yaxis.set_major_locator(_locator())
        ax.grid(True, alpha=0.25)
        ax.text(0.99, 0.01, "grid 50 mm", transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="0.4")

    def frame(self, k: int) -> np.ndarray:
        """The frame of sample ``k``: RGB pixels, shape (height, width, 3), uint8."""
        for i, leg in enumerate(self.legs):
            pts = np.array([self.base[i], self.elbows[k, i], self.plat[k, i]])
            leg.set_data(pts[:, 0], pts[:, 1])
        self.platform.set_xy(np.vstack([self.plat[k], self.plat[k, :1]]))
        self.needle.set_data([self.holder[k, 0], self.tip[k, 0]], [self.holder[k, 1], self.tip[k, 1]])
        self.tip_mark.set_data([self.tip[k, 0]], [self.tip[k, 1]])
        self.trace.set_data(self.q[: k + 1, 0], self.q[: k + 1, 1])
        self.clock.set_text(self.status(k))
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        for a in self.dynamic:
            self.fig.draw_artist(a)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


    def status(self, k: int) -> str:
        """The text of sample ``k``: time (and phase), pose, smallest margins up to it."""
        t = float(self.s.t_s[k])
        phase = "" if self.phase is None else f", {self.phase[k]}"
        return (f"t = {t:6.3f} s of {self.s.duration_s:.3f} s{phase}\n"
                f"x = {self.q[k, 0]:7.2f} mm, y = {self.q[k, 1]:7.2f} mm, phi = {math.degrees(self.q[k, 2]):7.2f} deg\n"
                f"smallest so far: reach margin {self.min_margin[k]:.2f} mm (leg {self.min_leg[k]}),\n"
                f"                 |type-2 index| {self.min_type2[k]:.4f}")

    def pixel(self, xy_mm: Any) -> tuple[int, int]:
        """(row, column) of the frame pixel where the point ``xy_mm`` (base frame) is drawn."""
        x, y = self.ax.transData.transform(np.asarray(xy_mm, dtype=float))
        return int(round(self.size[1] - y)), int(round(x))


def _locator() -> Any:
    from matplotlib.ticker import MultipleLocator

    return MultipleLocator(50.0)


def render_animation(robot: Robot, samples: Samples, path: str | os.PathLike[str], *, mode: str | None = None,
                     fps: float = 20.0, size_px: Sequence[int] = (640, 640), keep_outs: Sequence[Any] = (),
                     body: Any = None, skin_mm: Any = None, line_mm: Any = None, title: str | None = None,
                     fmt: str | None = None) -> int:
    """Write an animation of ``samples`` to ``path`` (``.gif`` or ``.mp4``, by its suffix).

    Parameters
    ----------
    robot : Robot
    samples : Samples
        The trajectory (mm, rad, s); any sampling: frame k shows the last sample at or before
        k / fps, and the margins "so far" use every sample up to it. An extra ``phase``
        column (an insertion's) is shown beside the time.
    path : str or path-like
        Written directly (the command line writes it through an
        :class:`~needleplan.io.OutputSet`); the format follows ``fmt`` or, by default, the
        suffix.
    mode : str, optional
        Working mode of the type-2 index; default the mode of the first sample.
    fps : float
        Frames per second of trajectory time, in :data:`FPS_RANGE`; lowered so that there are
        at most :data:`MAX_FRAMES` frames.
    size_px : (width, height)
        Frame size, px.
    keep_outs : sequence of (x_mm, y_mm, r_mm) or KeepOut
        Circles to draw (red).
    body : array_like, shape (N, 2), optional
        A body polygon to draw (mm).
    skin_mm : array_like, shape (2, 2), optional
        A stretch of skin (an insertion's entry segment).
    line_mm : array_like, shape (2, 2), optional
        The insertion line from entry to target.
    title : str, optional
        Default "mode M, T s".
    fmt : {"gif", "mp4"}, optional
        Format; default from the suffix of ``path``.

    Returns
    -------
    int
        The number of frames written.

    Raises
    ------
    InputError
        Bad suffix, frame rate, size or shapes; MP4 without ffmpeg.
    """
    from ..samples import Samples

    if not isinstance(samples, Samples):
        raise InputError(f"expected Samples, got {type(samples).__name__}")
    suffix = check_format(path if fmt is None else f"animation.{fmt.lstrip('.')}")
    fps = check_fps(fps)
    size = check_size(tuple(size_px))
    duration = samples.duration_s - float(samples.t_s[0])
    if duration * fps + 1 > MAX_FRAMES:
        fps = (MAX_FRAMES - 1) / duration
    if suffix == ".mp4":
        size = (size[0] - size[0] % 2, size[1] - size[1] % 2)       # H.264 in yuv420p: even sizes
    scene = RobotScene(robot, samples, mode, size, keep_outs, body, skin_mm, line_mm, title)
    frames = [scene.frame(int(k)) for k in frame_indices(np.asarray(samples.t_s), fps)]
    if suffix == ".gif":
        _write_gif(path, frames, fps)
    else:
        _write_mp4(path, frames, fps)
    return len(frames)


def _write_gif(path: str | os.PathLike[str], frames: list[np.ndarray], fps: float) -> None:
    """GIF with one palette for every frame (the scene keeps its colours), which encodes
    several times faster than a palette per frame."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    # the first and the last frame hold every colour: the robot, the whole path, the text
    sample = Image.fromarray(np.vstack([frames[0], frames[-1]]))
    palette = sample.quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    paletted = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    paletted[0].save(os.fspath(path), format="GIF", save_all=True, append_images=paletted[1:],
                     duration=max(int(round(1000.0 / fps)), 10), loop=0, optimize=False)


def _write_mp4(path: str | os.PathLike[str], frames: list[np.ndarray], fps: float) -> None:
    """H.264 MP4 through ffmpeg, the frames piped in raw (as matplotlib's ffmpeg writer does)."""
    import subprocess

    exe = ffmpeg_path()
    if exe is None:
        raise InputError("writing .mp4 needs ffmpeg (on PATH, or pip install imageio-ffmpeg)")
    h, w = frames[0].shape[:2]
    cmd = [exe, "-loglevel", "error", "-f", "rawvideo", "-vcodec", "rawvideo", "-s", f"{w}x{h}", "-pix_fmt", "rgb24",
           "-framerate", f"{fps:g}", "-i", "pipe:", "-vcodec", "h264", "-pix_fmt", "yuv420p", "-preset", "veryfast",
           "-f", "mp4", "-y", os.fspath(path)]
    done = subprocess.run(cmd, input=b"".join(f.tobytes() for f in frames), capture_output=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"ffmpeg failed (exit {done.returncode}): {done.stderr.decode(errors='replace').strip()}")


__all__ = ["RobotScene", "check_format", "check_fps", "check_size", "ffmpeg_path", "frame_indices", "render_animation"]
