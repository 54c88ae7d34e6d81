"""Outputs of one run belong together, under real kills of real processes: a run killed by
SIGTERM or SIGINT while its files are being written leaves the previous run's set whole and
no temporary; killed at any moment, the folder holds one run's set or the other's, never a
mix; after a SIGKILL (which nothing can catch) the next run sweeps the temporaries left."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from needleplan import cli

REPO = Path(__file__).resolve().parents[1]
NAMES = ("t.csv", "t.json", "a.gif")


def argv(folder: Path, goal: str) -> list[str]:
    return [sys.executable, "-m", "needleplan", "plan", "--from", "0,0,0", "--to", goal,
            "--out", str(folder / "t.csv"), "--trajectory-json", str(folder / "t.json"),
            "--animate", str(folder / "a.gif"), "--animate-size", "400x400"]


def start(folder: Path, goal: str, *, sigint_ignored: bool = False) -> subprocess.Popen[bytes]:
    """The run, started with SIGINT as this process leaves it to its children, or ignored
    (as a shell starts a background job)."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}

    def ignore_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    return subprocess.Popen(argv(folder, goal), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
                            preexec_fn=ignore_sigint if sigint_ignored else None)


def contents(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def references(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, bytes]]:
    """The complete sets of run A and run B (the outputs are deterministic, the GIF too)."""
    out = {}
    for name, goal in (("A", "30,20,10"), ("B", "60,60,30")):
        folder = tmp_path_factory.mktemp(name)
        proc = start(folder, goal)
        assert proc.wait(timeout=120) == 0, proc.stderr.read() if proc.stderr else ""
        out[name] = contents(folder)
        assert sorted(out[name]) == sorted(NAMES)
    assert all(out["A"][n] != out["B"][n] for n in NAMES)
    return out


def wait_for_temporary(folder: Path, name: str, proc: subprocess.Popen[bytes], timeout_s: float = 120.0) -> None:
    """Return as soon as the temporary of ``name`` exists (the run is writing its set)."""
    prefix = f".{name}.np{proc.pid}-"
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if any(p.startswith(prefix) for p in os.listdir(folder)):
            return
        assert proc.poll() is None, "the run ended before writing"
        time.sleep(0.002)
    raise AssertionError("no temporary appeared")


def seed_with(folder: Path, files: dict[str, bytes]) -> None:
    for n, data in files.items():
        (folder / n).write_bytes(data)


@pytest.mark.usefixtures("sigint_not_ignored")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_killed_while_writing_leaves_the_previous_set(sig: signal.Signals, tmp_path: Path,
                                                      references: dict[str, dict[str, bytes]]) -> None:
    """The animation is the last file written: when its temporary exists, the new CSV and
    JSON are complete temporaries. A kill then must not leave them beside the old GIF."""
    seed_with(tmp_path, references["A"])
    proc = start(tmp_path, "60,60,30")
    wait_for_temporary(tmp_path, "a.gif", proc)
    assert sum(n.endswith(".tmp") for n in os.listdir(tmp_path)) == 3          # csv, json and gif pending
    proc.send_signal(sig)
    rc = proc.wait(timeout=60)
    err = proc.stderr.read().decode() if proc.stderr else ""
    assert rc == 128 + sig, err
    assert err.strip() in ("needleplan: terminated", "needleplan: interrupted")
    assert contents(tmp_path) == references["A"]                                 # whole, and nothing else


def test_a_run_started_with_sigint_ignored_keeps_ignoring_it(tmp_path: Path,
                                                             references: dict[str, dict[str, bytes]]) -> None:
    """A background job of a shell starts with SIGINT ignored (so that a Ctrl-C at the
    terminal does not reach it): the run must not take SIGINT over, and writes its set."""
    seed_with(tmp_path, references["A"])
    proc = start(tmp_path, "60,60,30", sigint_ignored=True)
    wait_for_temporary(tmp_path, "a.gif", proc)
    proc.send_signal(signal.SIGINT)
    rc = proc.wait(timeout=120)
    assert rc == 0, proc.stderr.read().decode() if proc.stderr else ""
    assert contents(tmp_path) == references["B"]


@pytest.mark.parametrize("delay_s", [0.5, 1.2, 1.9, 2.6, 3.3])
def test_killed_at_any_moment_leaves_one_set(delay_s: float, tmp_path: Path,
                                             references: dict[str, dict[str, bytes]]) -> None:
    seed_with(tmp_path, references["A"])
    proc = start(tmp_path, "60,60,30")
    time.sleep(delay_s)
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=60)
    # 143: the CLI caught it; -15: it came before the CLI began (importing) or after it ended
    assert rc in (0, 128 + signal.SIGTERM, -signal.SIGTERM)
    assert contents(tmp_path) in (references["A"], references["B"])


def test_after_a_sigkill_the_next_run_sweeps_the_temporaries(tmp_path: Path,
                                                             references: dict[str, dict[str, bytes]]) -> None:
    seed_with(tmp_path, references["A"])
    proc = start(tmp_path, "60,60,30")
    wait_for_temporary(tmp_path, "a.gif", proc)
    proc.kill()
    proc.wait(timeout=60)
    files = contents(tmp_path)
    assert {n: files[n] for n in NAMES} == references["A"]                      # the previous set is whole
    assert len(files) == len(NAMES) + 3                                         # and what SIGKILL left
    again = start(tmp_path, "60,60,30")
    assert again.wait(timeout=120) == 0
    assert contents(tmp_path) == references["B"]                                # swept


def test_a_terminated_batch_leaves_the_previous_results(tmp_path: Path) -> None:
    """SIGTERM while two workers write their CSVs: exit 143, the workers stop, the previous
    run's results.jsonl and CSVs stay whole and no temporary is left."""
    import json

    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = tmp_path / "out"
    small, big = tmp_path / "small.jsonl", tmp_path / "big.jsonl"
    small.write_text(json.dumps({"from": [0, 0, 0], "to": [10, 0, 0]}) + "\n")
    big.write_text("".join(json.dumps({"from": [0, 0, 0], "to": [k % 50, 20, 0]}) + "\n" for k in range(400)))
    cmd = [sys.executable, "-m", "needleplan", "batch", "--out-dir", str(out), "--workers", "2"]
    assert subprocess.run([*cmd, str(small)], env=env, capture_output=True).returncode == 0
    before = contents(out)
    proc = subprocess.Popen([*cmd, str(big)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    end = time.monotonic() + 120
    while not any(n.startswith(".request-") for n in os.listdir(out)):            # workers are writing
        assert proc.poll() is None and time.monotonic() < end
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) == 128 + signal.SIGTERM
    assert contents(out) == before


_IMPORT_KILL = """
import os, signal, sys, time
sys.path.insert(0, sys.argv[1])
import needleplan.cli as cli
try:
    with cli._signals_raise():
        import kills_itself          # sends SIGTERM (or SIGINT) to this process while it is imported
        time.sleep(5.0)
        print("not interrupted", flush=True)
except (cli.Terminated, KeyboardInterrupt) as exc:
    # the signal may come any time after the import is done, so what the import left is read
    # here: an import that an exception ended leaves no module behind
    print("imported", getattr(sys.modules.get("kills_itself"), "DONE", False), flush=True)
    print("raised", type(exc).__name__, flush=True)
"""


@pytest.mark.usefixtures("sigint_not_ignored")
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_during_an_import_is_raised_once_the_import_is_done(sig: str, tmp_path: Path) -> None:
    # ruckig, casadi and matplotlib are imported on first use; an exception raised inside an
    # extension module's initialisation failed the import ("initialization failed", exit 1)
    # or aborted the process
    (tmp_path / "kills_itself.py").write_text(
        "import os, signal, time\n"
        f"os.kill(os.getpid(), signal.{sig})\n"
        "t = time.perf_counter()\n"
        "while time.perf_counter() - t < 0.1:\n"
        "    sum(range(100))          # Python code runs here, so a handler would run here too\n"
        "DONE = True\n")
    done = subprocess.run([sys.executable, "-c", _IMPORT_KILL, str(tmp_path)], capture_output=True, text=True,
                          timeout=60, env={**os.environ, "PYTHONPATH": str(REPO)})
    expected = "Terminated" if sig == "SIGTERM" else "KeyboardInterrupt"
    assert done.stdout.split("\n")[:2] == ["imported True", f"raised {expected}"], (done.stdout, done.stderr)


_IMPORT_KILL_AT_END = """
import sys
sys.path.insert(0, sys.argv[1])
import needleplan.cli as cli
cli._DEFER_S = 60.0       # the alarm that would raise it cannot come before the context ends
with cli._signals_raise() as pending:
    import kills_itself          # sends SIGTERM while it is imported; the context ends at once
print("pending", [type(e).__name__ for e in pending], flush=True)
"""


def test_a_signal_during_a_last_import_is_kept_for_the_caller(tmp_path: Path) -> None:
    # main() reports it (exit 143) instead of losing it
    (tmp_path / "kills_itself.py").write_text("import os, signal\nos.kill(os.getpid(), signal.SIGTERM)\nDONE = True\n")
    done = subprocess.run([sys.executable, "-c", _IMPORT_KILL_AT_END, str(tmp_path)], capture_output=True,
                          text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert done.stdout.strip() == "pending ['Terminated']", (done.stdout, done.stderr)
    assert done.returncode == 0


_IMPORT_KILL_AFTER_RUN = """
import sys, time
sys.path.insert(0, sys.argv[1])
import needleplan.cli as cli

def run(args, wants_json, raised=()):
    import kills_itself          # sends SIGTERM while it is imported
    time.sleep(5.0)              # outside a command's handlers: the alarm raises it here
    return 0

cli._run = run
print("exit", cli.main([]), flush=True)
"""


def test_a_signal_raised_outside_the_commands_handlers_ends_the_run_as_terminated(tmp_path: Path) -> None:
    # the alarm that raises a signal deferred past the command's last import may come after
    # the command returned, while main() ends its context: exit 143 and one line, no traceback
    (tmp_path / "kills_itself.py").write_text("import os, signal\nos.kill(os.getpid(), signal.SIGTERM)\nDONE = True\n")
    done = subprocess.run([sys.executable, "-c", _IMPORT_KILL_AFTER_RUN, str(tmp_path)], capture_output=True,
                          text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert (done.stdout, done.stderr) == ("exit 143\n", "needleplan: terminated\n")


_ALARM_AT_THE_END = """
import signal, sys
sys.path.insert(0, sys.argv[1])
import needleplan.cli as cli
cli._DEFER_S = 60.0              # the real alarm never comes; the one below stands for it
setitimer = signal.setitimer

def alarm_just_before_cancel(which, seconds, interval=0.0):
    if seconds == 0.0:           # the context is ending: the alarm fires before it is cancelled
        signal.raise_signal(signal.SIGALRM)
    return setitimer(which, seconds, interval)

signal.setitimer = alarm_just_before_cancel

def run(args, wants_json, raised=()):
    import kills_itself          # sends SIGTERM while it is imported
    return 0

cli._run = run
print("exit", cli.main([]), flush=True)
print("restored", signal.getsignal(signal.SIGTERM) is signal.SIG_DFL,
      signal.getsignal(signal.SIGALRM) is signal.SIG_DFL, flush=True)
"""


def test_an_alarm_as_the_context_ends_still_restores_the_handlers(tmp_path: Path) -> None:
    # main() may be called from Python: after it returns, SIGTERM and SIGALRM are the
    # caller's again even when the deferred signal was raised while the timer was cancelled
    (tmp_path / "kills_itself.py").write_text("import os, signal\nos.kill(os.getpid(), signal.SIGTERM)\nDONE = True\n")
    done = subprocess.run([sys.executable, "-c", _ALARM_AT_THE_END, str(tmp_path)], capture_output=True,
                          text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert (done.stdout, done.stderr) == ("exit 143\nrestored True True\n", "needleplan: terminated\n")


def test_a_signal_that_a_library_turns_into_another_error_still_ends_the_run_as_terminated(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    # matplotlib's C++ drawing code turned the Terminated raised in its callback into
    # "ValueError: Invalid affine transformation matrix": the CLI said "internal error", exit 1
    from needleplan.commands import ik

    def converts(args: object) -> int:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5.0)                      # the handler raises Terminated in here
        except BaseException:                    # noqa: BLE001 - as the library does
            raise ValueError("Invalid affine transformation matrix") from None
        return 0

    monkeypatch.setattr(ik, "run", converts)
    assert cli.main(["ik", "60,60,30"]) == 128 + signal.SIGTERM
    assert capsys.readouterr().err == "needleplan: terminated\n"
    # a fault with no signal behind it is still an internal error
    monkeypatch.setattr(ik, "run", lambda args: int("not a number"))
    assert cli.main(["ik", "60,60,30"]) == 1
    assert "internal error: ValueError" in capsys.readouterr().err
