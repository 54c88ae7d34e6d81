"""Every output (CSV, JSON, PNG, animation, rosbag2) is written to a temporary beside it, and
the files of one run are renamed into place together once all are complete: a refused or
failed run writes nothing and never overwrites a good file, an interrupted write leaves
neither a partial file nor a temporary one nor a mix of two runs, and created files get the
usual permissions (0666 less the umask), replaced files keep theirs. (Real kills of real
processes: tests/test_output_kills.py.)"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

import needleplan.io as npio
from needleplan.cli import main
from needleplan.io import OutputSet, atomic, output_set

SENTINEL = b"good file from an earlier run\n"


def run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def listing(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


# requests with outputs, by command: (argv builder, refused argv builder)
def plan_ok(d: Path) -> list[str]:
    return ["plan", "--from", "0,0,0", "--to", "30,20,10", "--out", str(d / "t.csv"),
            "--trajectory-json", str(d / "t.json"), "--plot-path", str(d / "p.png")]


def plan_refused(d: Path) -> list[str]:
    return ["plan", "--from", "0,0,0", "--to", "400,0,0", "--out", str(d / "t.csv"),
            "--trajectory-json", str(d / "t.json"), "--plot-path", str(d / "p.png")]


def insert_ok(d: Path) -> list[str]:
    return ["insert", "--target", "10,40", "--entry", "0,0", "--out", str(d / "t.csv"),
            "--trajectory-json", str(d / "t.json"), "--plot-path", str(d / "p.png")]


def insert_refused(d: Path) -> list[str]:
    return ["insert", "--target", "400,0", "--entry", "390,-10", "--out", str(d / "t.csv"),
            "--trajectory-json", str(d / "t.json"), "--plot-path", str(d / "p.png")]


def ik_ok(d: Path) -> list[str]:
    return ["ik", "10,-20,5", "--plot", str(d / "p.png")]


def ik_refused(d: Path) -> list[str]:
    return ["ik", "400,0,0", "--plot", str(d / "p.png")]


def workspace_ok(d: Path) -> list[str]:
    return ["workspace", "--grid", "-150:150:15", "--plot", str(d / "p.png")]


def workspace_refused(d: Path) -> list[str]:
    return ["workspace", "--grid", "-150:150:0", "--plot", str(d / "p.png")]     # malformed: exit 2


CASES = {
    "plan": (plan_ok, plan_refused, 3, ("t.csv", "t.json", "p.png")),
    "insert": (insert_ok, insert_refused, 3, ("t.csv", "t.json", "p.png")),
    "ik": (ik_ok, ik_refused, 3, ("p.png",)),
    "workspace": (workspace_ok, workspace_refused, 2, ("p.png",)),
}


@pytest.mark.parametrize("command", list(CASES))
def test_refused_run_writes_nothing(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, refused, code, names = CASES[command]
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    rc, _, err = run(capsys, refused(fresh))
    assert rc == code, err
    assert listing(fresh) == {}
    kept = tmp_path / "kept"
    kept.mkdir()
    for n in names:
        (kept / n).write_bytes(SENTINEL)
    rc, _, err = run(capsys, refused(kept))
    assert rc == code, err
    assert listing(kept) == {n: SENTINEL for n in names}


@pytest.mark.parametrize("command", list(CASES))
def test_successful_run_replaces_and_sets_permissions(command: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    ok, _, _, names = CASES[command]
    rc, _, err = run(capsys, ok(tmp_path))
    assert rc == 0, err
    files = listing(tmp_path)
    assert sorted(files) == sorted(names)                           # no temporary file left
    expected = 0o666 & ~umask()
    for n in names:
        mode = stat.S_IMODE((tmp_path / n).stat().st_mode)
        assert mode == expected, (n, oct(mode))
        if umask() == 0o022:
            assert mode == 0o644
        assert files[n] != SENTINEL
    if "p.png" in files:
        assert files["p.png"].startswith(b"\x89PNG\r\n\x1a\n")
    # a replaced file keeps its permissions (as a plain open() would) and gets the new content
    for n in names:
        (tmp_path / n).write_bytes(SENTINEL)
        os.chmod(tmp_path / n, 0o640)
    rc, _, err = run(capsys, ok(tmp_path))
    assert rc == 0, err
    for n in names:
        assert stat.S_IMODE((tmp_path / n).stat().st_mode) == 0o640
        assert (tmp_path / n).read_bytes() != SENTINEL
    assert sorted(listing(tmp_path)) == sorted(names)


# ---------------------------------------------------------------------------------------
# interrupted writes
# ---------------------------------------------------------------------------------------
class Boom(RuntimeError):
    pass


def _half_then_die(exc: BaseException, seen: list[tuple[str, bytes]], which: str):
    """A replacement of OutputSet.add_text / add_bytes that writes half of the temporary
    of the file named ``which`` and then raises ``exc``; the other files are written."""
    real_text, real_bytes = OutputSet.add_text, OutputSet.add_bytes

    def text(self: OutputSet, path: str | os.PathLike[str], data: str) -> None:
        if Path(path).name != which:
            return real_text(self, path, data)

        def write(tmp: Path) -> None:
            tmp.write_text(data[: len(data) // 2])
            seen.append((tmp.name, tmp.read_bytes()))
            raise exc

        return self.add_file(path, write)

    def binary(self: OutputSet, path: str | os.PathLike[str], data: bytes) -> None:
        if Path(path).name != which:
            return real_bytes(self, path, data)

        def write(tmp: Path) -> None:
            tmp.write_bytes(data[: len(data) // 2])
            seen.append((tmp.name, tmp.read_bytes()))
            raise exc

        return self.add_file(path, write)

    return text, binary


@pytest.mark.parametrize("which", ["t.csv", "t.json", "p.png"])
@pytest.mark.parametrize("exc, code", [(Boom("disk on fire"), 1), (KeyboardInterrupt(), 130)])
@pytest.mark.parametrize("command", ["plan", "insert"])
def test_a_write_interrupted_midway_leaves_the_previous_set(command: str, exc: BaseException, code: int,
                                                            which: str, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str],
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """One file of the run dies half written (the others complete or not yet begun): every
    target keeps its previous content (or does not appear), and no temporary is left."""
    ok, _, _, names = CASES[command]
    seen: list[tuple[str, bytes]] = []
    text, binary = _half_then_die(exc, seen, which)
    monkeypatch.setattr(OutputSet, "add_text", text)
    monkeypatch.setattr(OutputSet, "add_bytes", binary)
    for folder, sentinel in ((tmp_path / "new", False), (tmp_path / "old", True)):
        folder.mkdir()
        if sentinel:
            for n in names:
                (folder / n).write_bytes(SENTINEL)
        rc, _, err = run(capsys, ok(folder))
        assert rc == code
        assert err.count("\n") == 1 and "Traceback" not in err
        # the half-written temporary existed beside its target, then went away
        assert seen and seen[-1][0].startswith(f".{which}.np{os.getpid()}-") and seen[-1][0].endswith(".tmp")
        assert 0 < len(seen[-1][1])
        assert listing(folder) == ({n: SENTINEL for n in names} if sentinel else {})


def _broken_savefig(self, fname, *args, **kwargs) -> None:
    fname.write(b"\x89PNG\r\n\x1a\n" + b"\0" * 100)      # part of a PNG, then a failure
    raise Boom("renderer crashed")


@pytest.mark.parametrize("command", list(CASES))
def test_figure_rendering_fails(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Drawing fails: no output of the run is written or replaced."""
    from matplotlib.figure import Figure

    ok, _, _, names = CASES[command]
    monkeypatch.setattr(Figure, "savefig", _broken_savefig)
    for n in names:
        (tmp_path / n).write_bytes(SENTINEL)
    rc, _, err = run(capsys, ok(tmp_path))
    assert rc == 1 and "renderer crashed" in err and err.count("\n") == 1
    assert listing(tmp_path) == {n: SENTINEL for n in names}


def test_csv_formatting_failure_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(_samples) -> str:
        raise Boom("formatting failed")

    monkeypatch.setattr(npio, "samples_to_csv_text", fail)
    (tmp_path / "t.csv").write_bytes(SENTINEL)
    rc, _, err = run(capsys, ["plan", "--from", "0,0,0", "--to", "30,20,10", "--out", str(tmp_path / "t.csv")])
    assert rc == 1 and "formatting failed" in err
    assert listing(tmp_path) == {"t.csv": SENTINEL}


def test_rename_failure_leaves_no_temporary(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Even when the final rename fails, the temporary file is removed."""
    def no_replace(src, dst) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", no_replace)
    with pytest.raises(OSError):
        npio.atomic_write_text(tmp_path / "x.csv", lambda fh: fh.write("a,b\n"))
    assert listing(tmp_path) == {}
    with pytest.raises(OSError), OutputSet() as out:
        out.add_text(tmp_path / "a.csv", "a\n")
        out.add_text(tmp_path / "b.csv", "b\n")
    assert listing(tmp_path) == {}


def test_output_that_is_a_folder_is_an_input_error(tmp_path: Path) -> None:
    from needleplan.errors import InputError

    (tmp_path / "x.csv").mkdir()
    with pytest.raises(InputError, match="folder"):
        npio.atomic_write_text(tmp_path / "x.csv", lambda fh: fh.write("a\n"))
    assert listing(tmp_path / "x.csv") == {}


def test_nothing_is_renamed_before_the_commit(tmp_path: Path) -> None:
    """Within an OutputSet every target keeps its previous content until the commit; then all
    are new; the same target twice is refused."""
    from needleplan.errors import InputError

    for n in ("a.csv", "b.json"):
        (tmp_path / n).write_bytes(SENTINEL)
    with OutputSet() as out:
        out.add_text(tmp_path / "a.csv", "new a\n")
        out.add_bytes(tmp_path / "b.json", b"new b\n")
        assert {n: v for n, v in listing(tmp_path).items() if not n.startswith(".")} == {
            "a.csv": SENTINEL, "b.json": SENTINEL}
        assert len(listing(tmp_path)) == 4                       # two temporaries beside them
        with pytest.raises(InputError, match="twice"):
            out.add_text(tmp_path / "a.csv", "again\n")
    assert listing(tmp_path) == {"a.csv": b"new a\n", "b.json": b"new b\n"}   # the set survives the refusal


@pytest.mark.usefixtures("sigint_not_ignored")
def test_a_signal_during_the_renames_waits_until_all_are_done(tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """SIGINT arriving after the first rename is delivered after the last: the folder never
    holds one new file beside an old one, and the interrupt still ends the run."""
    import signal

    real = atomic.finish_file
    calls: list[str] = []

    def finish_then_signal(tmp: Path, target: Path) -> None:
        real(tmp, target)
        calls.append(target.name)
        if len(calls) == 1:
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(output_set, "finish_file", finish_then_signal)
    for n in ("a.csv", "b.json", "c.png"):
        (tmp_path / n).write_bytes(SENTINEL)
    with pytest.raises(KeyboardInterrupt), OutputSet() as out:
        for n in ("a.csv", "b.json", "c.png"):
            out.add_bytes(tmp_path / n, b"new\n")
    assert calls == ["a.csv", "b.json", "c.png"]
    assert listing(tmp_path) == {n: b"new\n" for n in ("a.csv", "b.json", "c.png")}


def test_stale_temporaries_of_a_killed_process_are_swept(tmp_path: Path) -> None:
    """A SIGKILL leaves temporaries behind; the next write of the same target removes those
    whose process is gone and keeps a live process's."""
    import subprocess
    import sys

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    pid = int(dead.stdout)
    stale = tmp_path / f".t.csv.np{pid}-0123abcd.tmp"
    stale.write_bytes(b"half")
    stale_dir = tmp_path / f".bag.np{pid}-0123abcd.tmp"
    stale_dir.mkdir()
    live = tmp_path / f".t.csv.np{os.getppid()}-0123abcd.tmp"     # our parent: alive
    live.write_bytes(b"someone else's")
    npio.atomic_write_text(tmp_path / "t.csv", lambda fh: fh.write("a\n"))
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, "t.csv", stale_dir.name])
    assert atomic.sweep_folder(tmp_path) == [stale_dir]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, "t.csv"])


def test_no_direct_writes_in_commands() -> None:
    """Audit: the commands and plot modules write files only through needleplan.io's atomic
    helpers (no open(..., "w") on a final path, no savefig but plots/figures.py's to memory)."""
    import re

    root = Path(npio.__file__).parents[1]
    pattern = re.compile(r"""open\([^)]*['"][wax]b?['"]|\.savefig\(|\.write_text\(|\.write_bytes\(""")
    offenders = []
    for p in sorted([*root.glob("commands/*.py"), *root.glob("plots/*.py"), root / "cli.py"]):
        for k, line in enumerate(p.read_text().splitlines(), 1):
            if pattern.search(line) and not (p.name == "figures.py" and "savefig(buf" in line):
                offenders.append(f"{p.relative_to(root)}:{k}: {line.strip()}")
    assert offenders == []
