"""`needleplan batch REQUESTS.jsonl --out-dir DIR`: plan many motions, one request per line.

Each line is a JSON object ``{"from": [x_mm, y_mm, phi_deg], "to": [...], "mode": "+++",
"id": ...}`` (``from_joints`` [deg] instead of ``from`` is recognised; see
:func:`needleplan.batch.parse_request`). ``DIR/results.jsonl`` gets one line per request, in
request order: ``status`` ``ok`` (with the figures and the CSV's file name), ``refused`` (the
reason and the violations) or ``invalid`` (the line could not be read: the key or value is
named). A bad line is reported and the rest go on. The CSVs (``request-00001.csv``, ...,
sampled at ``--rate``) and results.jsonl are renamed into place together when all are
complete; an interrupted run leaves the previous results whole.

Plans run in ``--workers`` processes (default: one per core; 1: in this process). On a
terminal a progress bar goes to stderr. Exit 0 when every request was planned, 3 when any
was refused or invalid, 2 when the request file or the options are unreadable.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from needleplan.commands import common

if TYPE_CHECKING:
    from needleplan.batch import BatchRequest
    from needleplan.robot import Robot

#: Largest request file, bytes, and most requests in one file.
MAX_FILE_BYTES = 64 * 2**20
MAX_REQUESTS = 1_000_000
MAX_WORKERS = 256
RESULTS = "results.jsonl"
_CSV_NAME = re.compile(r"^request-\d{5,}\.csv$")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch",
        help="plan many motions from a JSON-lines file of requests, in parallel",
        description="Plan every request of REQUESTS.jsonl (one JSON object per line: "
                    '{"from": [x_mm, y_mm, phi_deg], "to": [...], "mode": "+++"}) into --out-dir: '
                    "results.jsonl (one line per request, in order: ok / refused / invalid) and a CSV "
                    "per planned request. Exit 0 all planned, 3 any refused or invalid, 2 unreadable input.",
    )
    p.add_argument("requests", metavar="REQUESTS.jsonl", help="one request per line (JSON)")
    p.add_argument("--out-dir", metavar="DIR", required=True,
                   help="folder of results.jsonl and the CSVs (made when missing; its parent must exist)")
    p.add_argument("--workers", metavar="N", default=None,
                   help="worker processes (default: one per core; 1: plan in this process)")
    common.add_robot_option(p)
    p.add_argument("--rate", metavar="HZ", default="100", help="sampling rate of the CSVs, Hz (default 100)")
    common.add_json_option(p)
    p.set_defaults(run=run)


def _workers(text: str | None) -> int:
    from needleplan.errors import InputError

    if text is None:
        return os.cpu_count() or 1
    t = text.strip()
    if not t.isdigit() or not 1 <= int(t) <= MAX_WORKERS:
        raise InputError(f"--workers: expected a whole number in [1, {MAX_WORKERS}], got {t!r}")
    return int(t)


def _out_dir(text: str) -> Path:
    from needleplan.errors import InputError

    path = Path(text.strip())
    if not text.strip():
        raise InputError("--out-dir: expected a folder name")
    parent = path.parent
    if not parent.is_dir():
        raise InputError(f"--out-dir: cannot make {str(path)!r}: folder {str(parent)!r} does not exist")
    if path.exists() and not path.is_dir():
        raise InputError(f"--out-dir: {str(path)!r} exists and is not a folder")
    if not os.access(path if path.exists() else parent, os.W_OK):
        raise InputError(f"--out-dir: {str(path)!r} is not writable")
    return path


def read_lines(path: str) -> list[tuple[int, str]]:
    """The non-blank lines of a request file with their 1-based numbers (InputError: missing,
    not a regular file, too large, not UTF-8, no request)."""
    from needleplan.errors import InputError

    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise InputError(f"cannot read request file {path}: {exc.strerror or exc}") from None
    import stat as stat_mod

    if not stat_mod.S_ISREG(st.st_mode):
        raise InputError(f"request file {path} is not a regular file")
    if st.st_size > MAX_FILE_BYTES:
        raise InputError(f"request file {path} is {st.st_size} bytes, more than {MAX_FILE_BYTES}")
    try:
        text = p.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise InputError(f"cannot read request file {path}: {exc.strerror or exc}") from None
    lines = [(k, line) for k, line in enumerate(text.splitlines(), 1) if line.strip()]
    if not lines:
        raise InputError(f"{path}: no request (one JSON object per line)")
    if len(lines) > MAX_REQUESTS:
        raise InputError(f"{path}: {len(lines)} requests, more than {MAX_REQUESTS}")
    return lines


def csv_name(index: int) -> str:
    """The CSV of request ``index`` (1-based)."""
    return f"request-{index:05d}.csv"


def _head(req: BatchRequest | None, line: int, index: int) -> dict[str, Any]:
    """The start of a result line (its ``status`` ``ok`` until told otherwise)."""
    doc: dict[str, Any] = {"schema_version": common.SCHEMA_VERSION, "status": "ok", "line": line, "index": index}
    if req is not None and req.id is not None:
        doc["id"] = req.id
    return doc


@dataclass(frozen=True)
class PlanTask:
    """Plan one request and write its CSV to a temporary beside its target (runs in a worker;
    picklable). Returns the result line, with the temporary's path under ``"_tmp"``."""

    robot: Robot
    out_dir: str
    rate_hz: float

    def __call__(self, req: BatchRequest) -> dict[str, Any]:
        from needleplan.errors import InfeasibleError, InputError
        from needleplan.io import samples_to_csv_text
        from needleplan.io.atomic import write_temporary
        from needleplan.kinematics import JointState
        from needleplan.planning import plan

        doc = _head(req, req.line, req.index)
        try:
            start = req.start if req.start is not None else JointState.from_deg(*req.start_joints_deg or (0, 0, 0))
            res = plan(self.robot, start, req.goal, req.mode)
        except InfeasibleError as exc:
            return {**doc, "status": "refused", "error": type(exc).__name__, "reason": " ".join(str(exc).split()),
                    "violations": [common.violation_dict(v) for v in exc.violations]}
        except InputError as exc:
            return {**doc, "status": "invalid", "error": type(exc).__name__, "reason": " ".join(str(exc).split())}
        samples = res.sample_rate(self.rate_hz)
        name = csv_name(req.index)
        tmp = write_temporary(Path(self.out_dir) / name, samples_to_csv_text(samples))
        return {**doc, "mode": res.mode, "duration_s": float(res.duration_s),
                "path_length_mm": float(res.path_length_mm),
                "min_reach_margin_mm": [float(m) for m in res.min_reach_margin_mm],
                "min_type2_index": float(res.min_type2_index), "plan_ms": float(res.plan_ms),
                "samples": len(samples), "csv": name, "_tmp": str(tmp)}


class Progress:
    """A one-line progress bar on stderr, only when stderr is a terminal."""

    def __init__(self, total: int, stream: Any = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.total = total
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last = -1.0

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if done < self.total and now - self.last < 0.1:
            return
        self.last = now
        width = 30
        fill = int(round(width * done / self.total))
        self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{self.total} requests, "
                          f"{now - self.t0:.1f} s")
        if done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def run(args: argparse.Namespace) -> int:
    from needleplan.batch import joint_start_supported, parse_request
    from needleplan.errors import InputError

    workers = _workers(args.workers)
    rate = common.rate_arg(args.rate)
    out_dir = _out_dir(args.out_dir)
    lines = read_lines(args.requests.strip())
    robot = common.load_robot(args.robot)

    results: list[dict[str, Any] | None] = []
    todo: list[BatchRequest] = []
    for index, (line, text) in enumerate(lines, 1):
        try:
            req = parse_request(text, line, index)
            if req.start_joints_deg is not None and not joint_start_supported():
                raise InputError("from_joints is not supported yet")
        except InputError as exc:
            results.append({**_head(None, line, index), **_given_id(text), "status": "invalid",
                            "error": type(exc).__name__, "reason": " ".join(str(exc).split())})
            continue
        results.append(None)
        todo.append(req)

    t0 = time.perf_counter()
    created = not out_dir.exists()
    out_dir.mkdir(exist_ok=True)
    try:
        planned = _plan_all(todo, PlanTask(robot, str(out_dir), rate), workers)
        _commit(out_dir, results, todo, planned)
    except BaseException:
        if created:
            _remove_if_empty(out_dir)
        raise
    wall = time.perf_counter() - t0
    final = [r for r in results if r is not None]
    counts = {s: sum(1 for r in final if r["status"] == s) for s in ("ok", "refused", "invalid")}
    code = 0 if counts["ok"] == len(final) else 3
    if args.json:
        common.emit_json(args, common.document(
            "ok" if code == 0 else "refused", "batch", requests=len(final), **counts, workers=workers,
            wall_s=wall, out_dir=str(out_dir), results=str(out_dir / RESULTS),
            **({} if code == 0 else {"reason": f"{counts['refused']} refused, {counts['invalid']} invalid"})))
    else:
        print(f"batch: {len(final)} requests: {counts['ok']} planned, {counts['refused']} refused, "
              f"{counts['invalid']} invalid, in {wall:.1f} s ({workers} worker{'s' if workers != 1 else ''}); "
              f"results in {out_dir / RESULTS}")
    if code != 0:
        sys.stderr.write(f"needleplan batch: {counts['refused']} refused, {counts['invalid']} invalid "
                         f"(see {out_dir / RESULTS})\n")
    return code


def _given_id(text: str) -> dict[str, Any]:
    """``{"id": ...}`` of a line that is a JSON object with a usable id, else empty (so an
    invalid line still carries its id when it has one)."""
    try:
        rid = json.loads(text).get("id")
    except (ValueError, AttributeError, RecursionError):
        return {}
    ok = isinstance(rid, str | int) and not isinstance(rid, bool) and len(str(rid)) <= 200
    return {"id": rid} if ok else {}


def _plan_all(todo: list[BatchRequest], task: PlanTask, workers: int) -> list[dict[str, Any] | Exception]:
    """Every request planned (in this process for one worker), with the progress bar."""
    from needleplan.batch import default_executor, map_ordered
    from needleplan.io.atomic import sweep_folder

    sweep_folder(Path(task.out_dir))
    progress = Progress(len(todo))
    if not todo:
        return []
    if workers == 1:
        out: list[dict[str, Any] | Exception] = []
        try:
            for k, req in enumerate(todo, 1):
                out.append(task(req))
                progress.update(k)
        except BaseException:
            _remove_temporaries(out)
            raise
        return out
    # one thread per worker (the console script has set this already; main() may be called
    # from Python)
    common.one_thread_per_process()
    pool = default_executor(min(workers, len(todo)))
    try:
        done = map_ordered(task, todo, pool, on_done=progress.update)
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        sweep_folder(Path(task.out_dir))        # the temporaries of the workers, now ended
        raise
    pool.shutdown(wait=True)
    return done


def _remove_temporaries(done: list[Any]) -> None:
    from needleplan.io.atomic import remove_temporary

    for r in done:
        if isinstance(r, dict) and "_tmp" in r:
            remove_temporary(Path(r["_tmp"]))


def _commit(out_dir: Path, results: list[dict[str, Any] | None], todo: list[BatchRequest],
            planned: list[dict[str, Any] | Exception]) -> None:
    """results.jsonl and the CSVs into place together; then the previous run's CSVs that this
    run did not write go (so the folder holds one run)."""
    from needleplan.io import OutputSet

    old = _previous_csvs(out_dir)
    out = OutputSet()
    try:
        slots = iter(k for k, r in enumerate(results) if r is None)
        for req, r in zip(todo, planned, strict=True):
            k = next(slots)
            if isinstance(r, Exception):       # a worker died or the task raised unexpectedly
                results[k] = {**_head(req, req.line, req.index), "status": "refused", "error": type(r).__name__,
                              "reason": f"internal error: {' '.join(str(r).split())}", "violations": []}
                continue
            tmp = r.pop("_tmp", None)
            if tmp is not None:
                out.adopt(tmp, out_dir / r["csv"])
            results[k] = r
        text = "".join(json.dumps(r, allow_nan=False) + "\n" for r in results)
        out.add_text(out_dir / RESULTS, text)
    except BaseException:
        out.discard()
        _remove_temporaries([r for r in planned if isinstance(r, dict)])
        raise
    out.commit()
    written = {Path(t).name for t in out.targets}
    for name in old - written:
        try:
            (out_dir / name).unlink()
        except OSError:
            pass


def _previous_csvs(out_dir: Path) -> set[str]:
    """The CSV names listed in a previous results.jsonl of ``out_dir`` (ours only)."""
    names: set[str] = set()
    try:
        text = (out_dir / RESULTS).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return names
    for line in text.splitlines():
        try:
            name = json.loads(line).get("csv")
        except (json.JSONDecodeError, AttributeError):
            continue
        if isinstance(name, str) and _CSV_NAME.match(name):
            names.add(name)
    return names


def _remove_if_empty(folder: Path) -> None:
    try:
        folder.rmdir()
    except OSError:
        pass
