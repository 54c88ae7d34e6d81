"""Files in and out: atomic writes; trajectory CSV and JointTrajectory-like JSON.

Every output goes to a temporary file in the target folder and is renamed into place, so
an interrupted or refused run never leaves a partial file and never overwrites a good file
with a bad one.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from .errors import InputError
from .samples import Samples


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {target}: folder {folder} does not exist")
    if target.is_dir():
        raise InputError(f"cannot write {target}: it is a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise InputError(f"cannot write {target}: {exc.strerror or exc}") from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp makes the file owner-only; give it the permissions a plain open() would:
        # those of the file it replaces, else the default ones (0666 less the umask)
        try:
            mode = target.stat().st_mode & 0o7777
        except OSError:
            mode = 0o666 & ~_UMASK
        os.chmod(tmp_path, mode)
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()   # read once at import: os.umask is process-wide, not thread-safe


def atomic_write_text(path: str | os.PathLike[str], write: Callable[[IO[str]], None]) -> None:
    """Write a text file atomically; ``write`` receives the open file."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        write(fh)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write a binary file atomically (temporary file beside it, then rename)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)


def _write_all(path: str | os.PathLike[str], text: str) -> None:
    def write(fh: IO[str]) -> None:
        fh.write(text)

    atomic_write_text(path, write)


# ---------------------------------------------------------------------------------------
# Trajectory CSV (mm, degrees, seconds; the unit in every column name)
# ---------------------------------------------------------------------------------------
#: Required columns, in file order.
BASE_COLUMNS = ("t_s", "x_mm", "y_mm", "phi_deg", "theta1_deg", "theta2_deg", "theta3_deg")
#: Optional derivative columns: all three of a group or none.
VELOCITY_COLUMNS = ("dtheta1_deg_s", "dtheta2_deg_s", "dtheta3_deg_s")
ACCELERATION_COLUMNS = ("ddtheta1_deg_s2", "ddtheta2_deg_s2", "ddtheta3_deg_s2")
STANDARD_COLUMNS = BASE_COLUMNS + VELOCITY_COLUMNS + ACCELERATION_COLUMNS


def _fmt(values: Any) -> list[str]:
    """Shortest repr that reads back to the same float (deterministic, exact round trip)."""
    return [repr(float(v)) for v in np.asarray(values, dtype=float).tolist()]


def _csv_columns(samples: Samples) -> list[tuple[str, list[str]]]:
    if not isinstance(samples, Samples):
        raise InputError(f"expected Samples, got {type(samples).__name__}")
    cols: list[tuple[str, Any]] = [
        ("t_s", samples.t_s),
        ("x_mm", samples.poses[:, 0]),
        ("y_mm", samples.poses[:, 1]),
        ("phi_deg", np.degrees(samples.poses[:, 2])),
    ]
    cols += [(f"theta{i + 1}_deg", np.degrees(samples.theta_rad[:, i])) for i in range(3)]
    if samples.dtheta_rad_s is not None:
        cols += [(VELOCITY_COLUMNS[i], np.degrees(samples.dtheta_rad_s[:, i])) for i in range(3)]
    if samples.ddtheta_rad_s2 is not None:
        cols += [(ACCELERATION_COLUMNS[i], np.degrees(samples.ddtheta_rad_s2[:, i])) for i in range(3)]
    out: list[tuple[str, list[str]]] = []
    for name, v in cols:
        a = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(a)):
            raise InputError(f"column {name} has NaN or inf values; refusing to write them")
        out.append((name, _fmt(a)))
    for name, v in samples.extra.items():
        if not isinstance(name, str) or not name or name != name.strip():
            raise InputError(f"extra column name {name!r} must be a non-empty string without surrounding spaces")
        if name in STANDARD_COLUMNS or name in (c for c, _ in out):
            raise InputError(f"extra column {name!r} clashes with a standard column")
        a = np.asarray(v)
        if a.dtype.kind in "biuf":
            af = a.astype(float)
            if not np.all(np.isfinite(af)):
                raise InputError(f"extra column {name} has NaN or inf values; refusing to write them")
            out.append((name, _fmt(af)))
        else:
            out.append((name, [str(x) for x in a.tolist()]))
    return out


def samples_to_csv_text(samples: Samples) -> str:
    """The trajectory CSV of :func:`write_csv` as a string (byte-identical for equal input).

    Columns: ``t_s, x_mm, y_mm, phi_deg, theta1_deg..theta3_deg``, then
    ``dtheta1_deg_s..`` and ``ddtheta1_deg_s2..`` when the samples carry them, then the
    ``extra`` columns in insertion order. Numbers use the shortest repr that reads back
    to the same float, so a round trip changes values only by the degree/radian
    conversion (about 1e-16 relative).
    """
    cols = _csv_columns(samples)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([c for c, _ in cols])
    w.writerows(zip(*(v for _, v in cols), strict=True))
    return buf.getvalue()


def write_csv(path: str | os.PathLike[str], samples: Any, rate_hz: float | None = None) -> None:
    """Write a trajectory CSV atomically (see :func:`samples_to_csv_text` for the columns).

    Parameters
    ----------
    path : str or path-like
        Output file; written to a temporary file beside it and renamed into place.
    samples : Samples, or an object with ``sample_rate(rate_hz) -> Samples``
        The trajectory. A sampleable object (the planner's ``timing.Trajectory``) is
        sampled at ``rate_hz`` first.
    rate_hz : float, optional
        Sampling rate for a sampleable object, Hz. With a :class:`Samples` it must be
        None or match the spacing of its time stamps (all but the last interval, which
        may be shorter).

    Raises
    ------
    InputError
        Bad rate, unwritable folder, non-finite values, clashing extra column names.
    """
    if not isinstance(samples, Samples):
        sample = getattr(samples, "sample_rate", None)
        if sample is None or not callable(sample):
            raise InputError(f"write_csv needs Samples or an object with sample_rate(rate_hz), got "
                             f"{type(samples).__name__}")
        if rate_hz is None:
            raise InputError("write_csv: rate_hz is required to sample a trajectory")
        samples = sample(_rate(rate_hz))
    elif rate_hz is not None:
        r = _rate(rate_hz)
        dt = np.diff(np.asarray(samples.t_s, dtype=float))[:-1]  # the last interval may be shorter
        if dt.size and not np.allclose(dt, 1.0 / r, rtol=1e-6, atol=0.0):
            raise InputError(f"write_csv: samples are not spaced at {r:g} Hz (spacing "
                             f"{float(dt.min()):.6g}..{float(dt.max()):.6g} s); resample them first")
    text = samples_to_csv_text(samples)
    _write_all(path, text)


def _rate(rate_hz: Any) -> float:
    try:
        r = float(rate_hz)
    except (TypeError, ValueError):
        raise InputError(f"rate_hz must be a number, got {rate_hz!r}") from None
    if not (math.isfinite(r) and r > 0):
        raise InputError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
    return r


def read_trajectory_csv(path: str | os.PathLike[str]) -> Samples:
    """Read a trajectory CSV written by :func:`write_csv` or by another tool.

    Required columns (any order): ``t_s, x_mm, y_mm, phi_deg, theta1_deg, theta2_deg,
    theta3_deg``. Optional: the three ``dtheta*_deg_s`` and/or the three
    ``ddtheta*_deg_s2`` columns (each group all or none). Any other column goes to
    ``extra``: a float array when every value is a number, else a str array. Blank lines
    and lines starting with ``#`` are skipped; spaces around fields are ignored.

    Returns
    -------
    Samples
        mm, radians, seconds. Time order is not checked here (that is :func:`verify`'s job).

    Raises
    ------
    InputError
        One line naming the file and the line/column: missing or unreadable file, empty
        file, no header, missing or duplicate column, partial derivative group, ragged row,
        non-numeric, NaN or infinite value in a numeric column.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"trajectory file not found: {p}") from None
    except OSError as exc:
        raise InputError(f"cannot read trajectory file {p}: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{p}: not UTF-8 text (byte {exc.start})") from None

    rows: list[tuple[int, list[str]]] = []
    try:
        reader = csv.reader(io.StringIO(text, newline=""))
        for fields in reader:
            if not fields or all(not f.strip() for f in fields):
                continue
            if fields[0].lstrip().startswith("#"):
                continue
            rows.append((reader.line_num, [f.strip() for f in fields]))
    except csv.Error as exc:
        raise InputError(f"{p}: line {reader.line_num}: malformed CSV: {exc}") from None
    if not rows:
        raise InputError(f"{p}: empty file, expected a header line {','.join(BASE_COLUMNS)},...")
    header_line, header = rows[0]
    if all(_is_number(h) for h in header):
        raise InputError(f"{p}: line {header_line}: no header, the first line holds numbers; expected column "
                         f"names {','.join(BASE_COLUMNS)},...")
    seen: dict[str, int] = {}
    for i, h in enumerate(header):
        if not h:
            raise InputError(f"{p}: line {header_line}: column {i + 1} has an empty name")
        if h in seen:
            raise InputError(f"{p}: line {header_line}: duplicate column {h!r} (columns {seen[h] + 1} and {i + 1})")
        seen[h] = i
    missing = [c for c in BASE_COLUMNS if c not in seen]
    if missing:
        raise InputError(f"{p}: line {header_line}: missing required column(s) {', '.join(missing)}")
    groups = {}
    for gname, group in (("velocity", VELOCITY_COLUMNS), ("acceleration", ACCELERATION_COLUMNS)):
        present = [c for c in group if c in seen]
        if present and len(present) != 3:
            absent = [c for c in group if c not in seen]
            raise InputError(f"{p}: line {header_line}: {gname} columns come all three or none; have "
                             f"{', '.join(present)}, missing {', '.join(absent)}")
        groups[gname] = bool(present)
    data = rows[1:]
    if not data:
        raise InputError(f"{p}: no data rows after the header")
    width = len(header)
    for line, fields in data:
        if len(fields) != width:
            raise InputError(f"{p}: line {line}: {len(fields)} fields, the header has {width}")
    lines = [line for line, _ in data]
    columns = list(zip(*(f for _, f in data), strict=True))

    def numeric(name: str) -> np.ndarray:
        col = columns[seen[name]]
        try:
            a = np.array([float(v) for v in col])
        except ValueError:
            for line, v in zip(lines, col, strict=True):
                if not _is_number(v):
                    raise InputError(f"{p}: line {line}, column {name}: {v!r} is not a number") from None
            raise
        bad = ~np.isfinite(a)
        if bad.any():
            k = int(np.argmax(bad))
            raise InputError(f"{p}: line {lines[k]}, column {name}: {col[k]!r} is not a finite number")
        return a

    t = numeric("t_s")
    poses = np.column_stack([numeric("x_mm"), numeric("y_mm"), np.radians(numeric("phi_deg"))])
    theta = np.radians(np.column_stack([numeric(f"theta{i}_deg") for i in (1, 2, 3)]))
    vel = np.radians(np.column_stack([numeric(c) for c in VELOCITY_COLUMNS])) if groups["velocity"] else None
    acc = np.radians(np.column_stack([numeric(c) for c in ACCELERATION_COLUMNS])) if groups["acceleration"] else None
    extra: dict[str, np.ndarray] = {}
    for name in header:
        if name in STANDARD_COLUMNS:
            continue
        col = columns[seen[name]]
        if all(_is_number(v) for v in col):
            extra[name] = numeric(name)
        else:
            extra[name] = np.array(col, dtype=str)
    return Samples(t_s=t, poses=poses, theta_rad=theta, dtheta_rad_s=vel, ddtheta_rad_s2=acc, extra=extra)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# ---------------------------------------------------------------------------------------
# JointTrajectory-like JSON (radians and seconds, as that convention has it)
# ---------------------------------------------------------------------------------------
def trajectory_json_text(samples: Samples, joint_names: Sequence[str] = ("theta1", "theta2", "theta3"),
                         extra: Mapping[str, Any] | None = None) -> str:
    """The JSON of :func:`write_trajectory_json` as a string (deterministic); ``extra``:
    more top-level entries (JSON values, e.g. an insertion's ``phases``), after ``duration_s``."""
    if not isinstance(samples, Samples):
        raise InputError(f"expected Samples, got {type(samples).__name__}")
    names = [str(n) for n in joint_names]
    if len(names) != 3 or len(set(names)) != 3:
        raise InputError(f"joint_names must be 3 distinct names, got {list(joint_names)!r}")
    pos = np.unwrap(np.asarray(samples.theta_rad, dtype=float), axis=0)
    fields = [("positions", pos), ("velocities", samples.dtheta_rad_s), ("accelerations", samples.ddtheta_rad_s2)]
    for key, a in fields:
        if a is not None and not np.all(np.isfinite(a)):
            raise InputError(f"{key} have NaN or inf values; refusing to write them")
    if not np.all(np.isfinite(samples.t_s)):
        raise InputError("t_s has NaN or inf values; refusing to write them")
    cols = [(key, None if a is None else np.asarray(a, dtype=float).tolist()) for key, a in fields]
    t = np.asarray(samples.t_s, dtype=float).tolist()
    head: dict[str, Any] = {
        "joint_names": names,
        "units": {"positions": "rad", "velocities": "rad/s", "accelerations": "rad/s^2", "time_from_start": "s"},
        "duration_s": float(t[-1]),
    }
    for key, value in (extra or {}).items():
        if key in head or key == "points":
            raise InputError(f"extra entry {key!r} clashes with a standard entry of the trajectory JSON")
        head[str(key)] = value
    lines = ["{"]
    for key, value in head.items():
        lines.append(f"  {json.dumps(key)}: {json.dumps(value, allow_nan=False)},")
    lines.append('  "points": [')
    pts = []
    for k, tk in enumerate(t):
        point = {key: ([] if a is None else a[k]) for key, a in cols}
        point["time_from_start"] = tk
        pts.append("    " + json.dumps(point, allow_nan=False))
    lines.append(",\n".join(pts))
    lines.append("  ]")
    lines.append("}")
    return "\n".join(lines) + "\n"


def write_trajectory_json(
    path: str | os.PathLike[str],
    samples: Samples,
    joint_names: Sequence[str] = ("theta1", "theta2", "theta3"),
    extra: Mapping[str, Any] | None = None,
) -> None:
    """Write a JointTrajectory-like JSON file atomically.

    Layout: ``{"joint_names": [...], "units": {...}, "duration_s": T, "points": [{"positions":
    [rad x3], "velocities": [rad/s x3], "accelerations": [rad/s^2 x3], "time_from_start": s},
    ...]}``. Positions are unwrapped along time (continuous, so a follower never sees a
    jump of 2 pi at +-180 deg); missing velocities/accelerations are written as ``[]`` (the
    JointTrajectory convention for "not given"). ``extra`` adds top-level entries after
    ``duration_s`` (an insertion writes its ``phases``: name, start and end time in s).

    Raises
    ------
    InputError
        Bad joint names, non-finite values, unwritable folder, an ``extra`` key that clashes.
    """
    text = trajectory_json_text(samples, joint_names, extra)
    _write_all(path, text)
