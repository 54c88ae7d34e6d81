"""`needleplan session`: plan a session of insertions from a session file (TOML).

The file lists the targets, the body, the keep-outs, the stretches of skin and the settings
(:mod:`needleplan.needle.session_file`); the options here override its order and mode. One
working mode throughout; every approach starts where the previous needle was retracted.
Prints a summary table (or ``--json``); ``--out-dir`` gets a CSV per target
(``target<k>.csv``, k the target's place in the file) and ``session.csv`` with a ``target``
column, written only after the whole session was planned and verified, each atomically.
Exit 2: malformed input; exit 3: a refusal naming the target.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from needleplan.commands import common

DEFAULT_RATE_HZ = 100.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "session",
        help="plan a session of insertions (several targets, one working mode) from a TOML file",
        description="Plan every target of a session file: the entries, one working mode, the order (given or "
                    "fastest), and each task (approach from the previous retraction, insertion, dwell, "
                    "retraction), verified. mm, degrees, seconds.",
    )
    p.add_argument("file", metavar="FILE.toml", help="the session file")
    common.add_robot_option(p)
    p.add_argument("--order", choices=("given", "fastest"), help="override the file's order")
    p.add_argument("--mode", metavar="MODE", help="override the file's working mode ('+-+', or 'auto')")
    p.add_argument("--out-dir", metavar="DIR", help="write target<k>.csv per target and session.csv into DIR")
    p.add_argument("--rate", metavar="HZ", default=str(DEFAULT_RATE_HZ),
                   help=f"sampling rate of the written trajectories, Hz (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--plot", metavar="FILE.png", help="the session over the patient: lines, entries, order")
    common.add_json_option(p)
    p.set_defaults(run=run)


def _folder(value: str) -> str:
    from needleplan.errors import InputError

    path = value.strip()
    if not path or not os.path.isdir(path):
        raise InputError(f"--out-dir: {value!r} is not an existing folder")
    if not os.access(path, os.W_OK):
        raise InputError(f"--out-dir: folder {path!r} is not writable")
    return path


def run(args: argparse.Namespace) -> int:
    from needleplan.errors import InfeasibleError
    from needleplan.needle.session_file import read_session

    spec = read_session(args.file.strip())
    robot = common.load_robot(args.robot) if args.robot is not None else (
        common.load_robot(str(spec.robot_file)) if spec.robot_file is not None else common.load_robot(None))
    rate = common.rate_arg(args.rate)
    folder = _folder(args.out_dir) if args.out_dir is not None else None
    plot = common.output_path("--plot", args.plot, ".png") if args.plot is not None else None
    over: dict[str, Any] = {}
    if args.order is not None:
        over["order"] = args.order
    if args.mode is not None:
        over["mode"] = "auto" if args.mode.strip() == "auto" else common.mode_arg(args.mode, allow_auto=False)
    try:
        res = spec.plan(robot, **over)
    except InfeasibleError as exc:
        if args.json:
            common.print_json({"status": "refused", "reason": " ".join(str(exc).split()),
                               "violations": [v.message for v in exc.violations]})
        raise
    files = _write(res, spec, folder, plot, rate)
    if args.json:
        common.print_json({"status": "ok", "mode": res.mode, "robot_mode": robot.assembly.working_mode,
                           "order": res.order_kind, "duration_s": res.duration_s, "plan_ms": res.plan_ms,
                           "targets": res.rows(), "files": files})
    else:
        sys.stdout.write(res.summary_table() + "\n")
        for f in files:
            sys.stdout.write(f"wrote {f}\n")
    return 0


def _write_text(path: str, text: str) -> None:
    from needleplan.io import atomic_write_text

    def write(fh: Any) -> None:
        fh.write(text)

    atomic_write_text(path, write)


def _write(res: Any, spec: Any, folder: str | None, plot: str | None, rate: float) -> list[str]:
    """Render everything first, then write each file atomically; returns the paths."""
    from needleplan.io import samples_to_csv_text
    from needleplan.plots.figures import png_bytes, write_png

    texts: list[tuple[str, str]] = []
    if folder is not None:
        for k in range(len(res.targets)):          # named by the target's place in the file
            texts.append((os.path.join(folder, f"target{res.order[k] + 1}.csv"),
                          samples_to_csv_text(res.target_samples(k, rate))))
        texts.append((os.path.join(folder, "session.csv"), samples_to_csv_text(res.samples(rate))))
    png = None
    if plot is not None:
        from needleplan.plots.needle import plot_session

        png = png_bytes(plot_session(res))
    for path, text in texts:
        _write_text(path, text)
    if png is not None and plot is not None:
        write_png(png, plot)
    return [p for p, _ in texts] + ([plot] if plot is not None else [])
