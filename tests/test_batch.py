"""Batch planning: ``needleplan batch`` (results in request order, bad lines reported and the
rest planned, CSVs that verify, exit 0/3/2, one run per folder, a progress bar on a real
pseudo-terminal only) and ``plan_many`` on a process pool, a thread pool and a real Dask
LocalCluster, with the same results as one plan() at a time."""

from __future__ import annotations

import json
import os
import pty
import select
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import needleplan as npl
from needleplan.batch import parse_request
from needleplan.cli import main
from needleplan.io import read_trajectory_csv

REPO = Path(__file__).resolve().parents[1]
ROBOT = npl.Robot.default()

LINES = [
    '{"from": [0, 0, 0], "to": [60, 60, 30], "id": "reference"}',
    '{"from": [0, 0, 0], "to": [400, 0, 0]}',
    "",
    '{"frm": [0, 0, 0], "to": [1, 2, 3]}',
    '{"from_joints": [103.72, -16.28, -136.28], "to": [10, 10, 0]}',
    '{"from": [0, 0, 0], "to": [10, "x", 0]}',
    "not json",
    '{"from": [10, 0, 0], "to": [20, 20, 10], "mode": "+++", "id": 8}',
    '{"from": [0, 0, 0], "to": [1, 2, 3], "mode": "+*+"}',
    '{"to": [1, 2, 3]}',
    "[1, 2, 3]",
    '{"from": [-30, 0, -10], "to": [30, 20, 10], "mode": "auto"}',
]


def write_requests(folder: Path, lines: list[str] = LINES) -> Path:
    p = folder / "requests.jsonl"
    p.write_text("\n".join(lines) + "\n")
    return p


def results(out: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]


def run_batch(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(["batch", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_results_in_request_order_bad_lines_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc, stdout, err = run_batch(capsys, str(write_requests(tmp_path)), "--out-dir", str(out), "--workers", "2")
    assert rc == 3
    assert "4 planned, 1 refused, 6 invalid" in stdout and "1 refused, 6 invalid" in err
    r = results(out)
    assert [x["line"] for x in r] == [1, 2, 4, 5, 6, 7, 8, 9, 10, 11, 12]       # the blank line is no request
    assert [x["index"] for x in r] == list(range(1, 12))
    assert [x["status"] for x in r] == ["ok", "refused", "invalid", "ok", "invalid", "invalid", "ok",
                                        "invalid", "invalid", "invalid", "ok"]
    reasons = {x["line"]: x.get("reason", "") for x in r}
    assert "too far" in reasons[2] and r[1]["error"] == "UnreachableError" and r[1]["violations"][0]["leg"] == 2
    assert "unknown key 'frm'" in reasons[4]
    # a joint start: planned from exactly the encoders' angles
    first = read_trajectory_csv(out / r[3]["csv"]).theta_rad[0]
    assert first == pytest.approx(np.radians([103.72, -16.28, -136.28]), abs=1e-9)
    assert "'to' must be a list of 3 finite numbers" in reasons[6]
    assert "not JSON" in reasons[7]
    assert "+*+" in reasons[9] and "exactly one of 'from'" in reasons[10]
    assert "JSON object" in reasons[11]
    assert r[0]["id"] == "reference" and r[6]["id"] == 8 and r[6]["mode"] == "+++"
    assert "id" not in r[2]
    # every planned request has its CSV, and each CSV is a trajectory the verifier accepts
    names = sorted(p.name for p in out.iterdir())
    assert names == ["request-00001.csv", "request-00004.csv", "request-00007.csv", "request-00011.csv",
                     "results.jsonl"]
    for x in r:
        if x["status"] != "ok":
            assert "csv" not in x
            continue
        s = read_trajectory_csv(out / x["csv"])
        rep = npl.verify(ROBOT, s, mode=x["mode"])
        assert rep.ok, rep.reasons
        assert s.duration_s == pytest.approx(x["duration_s"], abs=1e-12)
        assert x["min_reach_margin_mm"] == pytest.approx(list(rep.min_reach_margin_mm), abs=0.5)


def test_one_worker_and_two_give_the_same_results(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    req = write_requests(tmp_path)
    runs = []
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        assert run_batch(capsys, str(req), "--out-dir", str(out), "--workers", workers)[0] == 3
        runs.append(([{k: v for k, v in x.items() if k != "plan_ms"} for x in results(out)],
                     {p.name: p.read_bytes() for p in out.glob("*.csv")}))
    assert runs[0] == runs[1]


def test_all_planned_exit_0_and_a_rerun_leaves_one_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    first = write_requests(tmp_path, ['{"from": [0, 0, 0], "to": [10, 0, 0]}'] * 3)
    rc, stdout, _ = run_batch(capsys, str(first), "--out-dir", str(out), "--workers", "1", "--json")
    assert rc == 0 and json.loads(stdout)["ok"] == 3
    (out / "mine.txt").write_text("not the batch's")
    second = write_requests(tmp_path, ['{"from": [0, 0, 0], "to": [0, 10, 0]}'])
    assert run_batch(capsys, str(second), "--out-dir", str(out), "--workers", "1")[0] == 0
    # the previous run's CSVs 2 and 3 went with it; a file that is not the batch's stays
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt", "request-00001.csv", "results.jsonl"]
    assert read_trajectory_csv(out / "request-00001.csv").poses[-1, 1] == pytest.approx(10.0)


@pytest.mark.parametrize("argv, needle", [
    (["{tmp}/missing.jsonl", "--out-dir", "{tmp}/o"], "cannot read request file"),
    (["{tmp}/empty.jsonl", "--out-dir", "{tmp}/o"], "no request"),
    (["{tmp}/ok.jsonl", "--out-dir", "{tmp}/no/such/dir"], "does not exist"),
    (["{tmp}/ok.jsonl", "--out-dir", "{tmp}/ok.jsonl"], "not a folder"),
    (["{tmp}/ok.jsonl", "--out-dir", "{tmp}/o", "--workers", "0"], "--workers"),
    (["{tmp}/ok.jsonl", "--out-dir", "{tmp}/o", "--rate", "-1"], "--rate"),
    (["{tmp}", "--out-dir", "{tmp}/o"], "not a regular file"),
])
def test_unreadable_input_exits_2_and_writes_nothing(argv: list[str], needle: str, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty.jsonl").write_text("\n  \n")
    (tmp_path / "ok.jsonl").write_text('{"from": [0, 0, 0], "to": [10, 0, 0]}\n')
    rc, _, err = run_batch(capsys, *(a.format(tmp=tmp_path) for a in argv))
    assert rc == 2 and needle in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.jsonl", "ok.jsonl"]


def test_request_parser_recognises_a_joint_start() -> None:
    r = parse_request('{"from_joints": [463.72, -16.28, -136.28], "to": [1, 2, 3], "mode": "+++"}', 4, 2)
    assert r.start is None and r.start_joints_deg == (463.72, -16.28, -136.28)
    assert (r.line, r.index, r.mode) == (4, 2, "+++")
    assert r.goal.phi_rad == pytest.approx(np.radians(3))
    for text, needle in (('{"from": [0, 0, 0], "from_joints": [0, 0, 0], "to": [1, 2, 3]}', "exactly one"),
                         ('{"from": [0, 0, true], "to": [1, 2, 3]}', "finite numbers"),
                         ('{"from": [0, 0, 1e400], "to": [1, 2, 3]}', "finite numbers"),
                         ('{"from": [0, 0, 0], "to": [1, 2, 3], "id": [1]}', "'id'"),
                         ('{"from": [0, 0, 0], "to": [1, 2, 3], "mode": 3}', "'mode'")):
        with pytest.raises(npl.InputError, match=needle):
            parse_request(text, 1, 1)


# ---------------------------------------------------------------------------------------
# the progress bar: on a terminal only
# ---------------------------------------------------------------------------------------
def _batch_process(tmp_path: Path, stderr: Any) -> subprocess.Popen[bytes]:
    req = write_requests(tmp_path, [json.dumps({"from": [0, 0, 0], "to": [5 + k, 0, 0]}) for k in range(6)])
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen([sys.executable, "-m", "needleplan", "batch", str(req), "--out-dir", str(tmp_path / "o"),
                             "--workers", "1"], stdout=subprocess.PIPE, stderr=stderr, env=env)


def test_progress_bar_on_a_pseudo_terminal(tmp_path: Path) -> None:
    master, slave = pty.openpty()
    proc = _batch_process(tmp_path, slave)
    os.close(slave)
    seen = b""
    while True:
        ready, _, _ = select.select([master], [], [], 60)
        if not ready:
            break
        try:
            chunk = os.read(master, 4096)
        except OSError:                  # the child closed the terminal
            break
        if not chunk:
            break
        seen += chunk
    os.close(master)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0
    text = seen.decode()
    assert "\r[" in text and "6/6 requests" in text and text.endswith("\n")
    assert text.count("\r[") >= 2                       # it moved: at least a start and the end
    assert b"requests" not in out.replace(b"6 requests", b"")          # stdout has the summary only


def test_no_progress_bar_without_a_terminal(tmp_path: Path) -> None:
    proc = _batch_process(tmp_path, subprocess.PIPE)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and err == b""
    assert out.startswith(b"batch: 6 requests: 6 planned")


# ---------------------------------------------------------------------------------------
# plan_many
# ---------------------------------------------------------------------------------------
PAIRS: list[tuple[Any, Any]] = [
    (npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(60, 60, 30)),
    (npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(400, 0, 0)),            # unreachable
    ((0.0, 0.0, 0.0), (20.0, -10.0, 0.2)),
    ("0,0,0", (1.0, 2.0, 0.0)),                                            # malformed
    (npl.Pose.from_deg(-30, 0, -10), npl.Pose.from_deg(30, 20, 10)),
]


def _check_against_serial(got: list[Any], mode: str | None = None) -> None:
    assert len(got) == len(PAIRS)
    for (start, goal), r in zip(PAIRS, got, strict=True):
        try:
            ref = npl.plan(ROBOT, start, goal, mode)
        except npl.NeedlePlanError as exc:
            assert type(r) is type(exc) and str(r) == str(exc)
            continue
        assert isinstance(r, npl.PlanResult)
        assert r.mode == ref.mode and r.duration_s == ref.duration_s
        assert np.array_equal(r.sample_rate(100.0).theta_rad, ref.sample_rate(100.0).theta_rad)
        assert r.verification.ok and r.robot == ROBOT


def test_plan_many_default_process_pool() -> None:
    got = npl.plan_many(ROBOT, PAIRS)
    assert [type(r).__name__ for r in got] == ["PlanResult", "UnreachableError", "PlanResult", "InputError",
                                               "PlanResult"]
    _check_against_serial(got)


def test_plan_many_on_a_thread_pool_with_a_mode() -> None:
    with ThreadPoolExecutor(max_workers=2) as ex:
        got = npl.plan_many(ROBOT, PAIRS, mode="+++", executor=ex)
    _check_against_serial(got, "+++")


def test_plan_many_on_a_dask_cluster() -> None:
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        got = npl.plan_many(ROBOT, PAIRS, executor=client.get_executor())
        pids = set(client.run(os.getpid).values())
    assert len(pids) == 2 and os.getpid() not in pids                  # the plans ran in the workers
    _check_against_serial(got)


def test_plan_many_refuses_bad_arguments() -> None:
    with pytest.raises(npl.InputError, match="robot"):
        npl.plan_many("robot", PAIRS)  # type: ignore[arg-type]
    with pytest.raises(npl.InputError, match="executor"):
        npl.plan_many(ROBOT, PAIRS, executor="pool")  # type: ignore[arg-type]
    with pytest.raises(npl.InputError):
        npl.plan_many(ROBOT, PAIRS, mode="+*+")
    with pytest.raises(npl.InputError, match="iterable"):
        npl.plan_many(ROBOT, 3)  # type: ignore[arg-type]
    assert npl.plan_many(ROBOT, []) == []
