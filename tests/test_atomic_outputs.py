"""Every output (CSV, JSON, PNG) is written to a temporary file beside it and renamed into
place: a refused or failed run writes nothing and never overwrites a good file, an
interrupted write leaves neither a partial file nor a temporary one, and created files get
the usual permissions (0666 less the umask), replaced files keep theirs."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

import needleplan.io as npio
from needleplan.cli import main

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


@pytest.mark.parametrize("exc, code", [(Boom("disk on fire"), 1), (KeyboardInterrupt(), 130)])
@pytest.mark.parametrize("command", ["plan", "insert"])
def test_text_write_interrupted_midway(command: str, exc: BaseException, code: int, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """The CSV writer dies after writing half of the temporary file: the target keeps its
    old content (or does not appear), and the temporary file is removed."""
    ok, _, _, _ = CASES[command]
    seen: list[tuple[str, bytes]] = []

    def half_then_die(path: str | os.PathLike[str], text: str) -> None:
        def write(fh) -> None:
            fh.write(text[: len(text) // 2])
            fh.flush()
            tmp = Path(fh.name)
            seen.append((tmp.name, tmp.read_bytes()))
            raise exc

        npio.atomic_write_text(path, write)

    monkeypatch.setattr(npio, "_write_all", half_then_die)
    for folder, sentinel in ((tmp_path / "new", False), (tmp_path / "old", True)):
        folder.mkdir()
        if sentinel:
            (folder / "t.csv").write_bytes(SENTINEL)
        rc, _, err = run(capsys, ok(folder))
        assert rc == code
        assert err.count("\n") == 1 and "Traceback" not in err
        # the half-written temporary file existed beside the target, then went away
        assert seen and seen[-1][0].startswith(".t.csv.") and seen[-1][0].endswith(".tmp")
        assert 0 < len(seen[-1][1])
        assert listing(folder) == ({"t.csv": SENTINEL} if sentinel else {})


def _broken_savefig(self, fname, *args, **kwargs) -> None:
    fname.write(b"\x89PNG\r\n\x1a\n" + b"\0" * 100)      # part of a PNG, then a failure
    raise Boom("renderer crashed")


@pytest.mark.parametrize("command", list(CASES))
def test_figure_rendering_fails(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Drawing fails: no output of the run is written or replaced (figures are rendered in
    memory before any file is written)."""
    from matplotlib.figure import Figure

    ok, _, _, names = CASES[command]
    monkeypatch.setattr(Figure, "savefig", _broken_savefig)
    for n in names:
        (tmp_path / n).write_bytes(SENTINEL)
    rc, _, err = run(capsys, ok(tmp_path))
    assert rc == 1 and "renderer crashed" in err and err.count("\n") == 1
    assert listing(tmp_path) == {n: SENTINEL for n in names}


@pytest.mark.parametrize("command", list(CASES))
def test_figure_write_interrupted_midway(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """The PNG writer dies after writing half of the temporary file: the old PNG is kept and
    the temporary file removed."""
    import needleplan.plots.figures as mpl

    ok, _, _, names = CASES[command]
    seen: list[int] = []

    def half_then_die(data: bytes, path: str) -> None:
        with npio.atomic_path(path) as tmp, open(tmp, "wb") as fh:
            fh.write(data[: len(data) // 2])
            fh.flush()
            seen.append(tmp.stat().st_size)
            raise Boom("disk on fire")

    monkeypatch.setattr(mpl, "write_png", half_then_die)
    (tmp_path / "p.png").write_bytes(SENTINEL)
    rc, _, err = run(capsys, ok(tmp_path))
    assert rc == 1 and "disk on fire" in err and err.count("\n") == 1
    assert seen and seen[0] > 0
    files = listing(tmp_path)
    assert files["p.png"] == SENTINEL
    assert not [n for n in files if n.endswith(".tmp")]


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

    monkeypatch.setattr(npio.os, "replace", no_replace)
    with pytest.raises(OSError):
        npio.atomic_write_text(tmp_path / "x.csv", lambda fh: fh.write("a,b\n"))
    assert listing(tmp_path) == {}


def test_output_that_is_a_folder_is_an_input_error(tmp_path: Path) -> None:
    from needleplan.errors import InputError

    (tmp_path / "x.csv").mkdir()
    with pytest.raises(InputError, match="folder"):
        npio.atomic_write_text(tmp_path / "x.csv", lambda fh: fh.write("a\n"))
    assert listing(tmp_path / "x.csv") == {}


def test_no_direct_writes_in_commands() -> None:
    """Audit: the commands and plot modules write files only through needleplan.io's atomic
    helpers (no open(..., "w") on a final path, no savefig but plots/figures.py's to memory)."""
    import re

    root = Path(npio.__file__).parent
    pattern = re.compile(r"""open\([^)]*['"][wax]b?['"]|\.savefig\(|\.write_text\(|\.write_bytes\(""")
    offenders = []
    for p in sorted([*root.glob("commands/*.py"), *root.glob("plots/*.py"), root / "cli.py"]):
        for k, line in enumerate(p.read_text().splitlines(), 1):
            if pattern.search(line) and not (p.name == "figures.py" and "savefig(buf" in line):
                offenders.append(f"{p.relative_to(root)}:{k}: {line.strip()}")
    assert offenders == []
