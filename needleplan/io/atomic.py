"""Atomic writes: a temporary file beside the target, renamed onto it only when complete.

Temporary names are ``.<target name>.np<pid>-<random>.tmp`` (a directory output gets the
same name as a folder), hidden beside their target so that a rename never crosses a file
system. A process killed with SIGKILL cannot remove its temporaries; the next write of
the same target removes those whose process is gone (:func:`sweep_stale`).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from ..errors import InputError


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()   # read once at import: os.umask is process-wide, not thread-safe
#: Permissions of a new file, as a plain open() would give it (0666 less the umask).
NEW_FILE_MODE = 0o666 & ~_UMASK


def temporary_name(target: Path) -> Path:
    """A fresh temporary name beside ``target`` that names this process."""
    return target.with_name(f".{target.name}.np{os.getpid()}-{os.urandom(4).hex()}.tmp")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:    # another user's process: alive
        return True
    except OSError:
        return True
    return True


def sweep_stale(target: Path) -> list[Path]:
    """Remove the temporaries of ``target`` left by processes that no longer run (a SIGKILL
    cannot be caught); returns what was removed. Another live process's temporaries stay."""
    folder = target.parent if str(target.parent) else Path(".")
    return sweep_folder(folder, target.name)


def sweep_folder(folder: Path, name: str | None = None) -> list[Path]:
    """Remove the temporaries in ``folder`` (of the target ``name``, or of any target) whose
    process no longer runs; returns what was removed."""
    target = re.escape(name) if name is not None else r".+"
    pattern = re.compile(rf"^\.{target}\.np(\d+)-[0-9a-f]{{8}}\.tmp$")
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        m = pattern.match(entry.name)
        if m is None or int(m.group(1)) == os.getpid() or _pid_alive(int(m.group(1))):
            continue
        p = Path(entry.path)
        with contextlib.suppress(OSError):
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(p)
            else:
                p.unlink()
            removed.append(p)
    return removed


def check_target(target: Path, *, folder_ok: bool = False) -> None:
    """InputError unless ``target``'s folder exists and ``target`` is not a folder (unless
    ``folder_ok``: a directory output replaces a folder)."""
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {target}: folder {folder} does not exist")
    if target.is_dir() and not folder_ok:
        raise InputError(f"cannot write {target}: it is a folder")


def new_temporary(target: Path, *, sweep: bool = True) -> Path:
    """Create an empty temporary file beside ``target`` (after sweeping stale ones, unless
    ``sweep`` is false: a batch sweeps its folder once)."""
    check_target(target)
    if sweep:
        sweep_stale(target)
    tmp = temporary_name(target)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as exc:
        raise InputError(f"cannot write {target}: {exc.strerror or exc}") from None
    os.close(fd)
    return tmp


def write_temporary(target: Path, text: str) -> Path:
    """Write ``text`` to a new temporary beside ``target`` and return its path (for another
    process to rename, e.g. the batch command's parent); removed again if the write fails.
    The folder is not swept (the caller sweeps it once)."""
    tmp = new_temporary(target, sweep=False)
    try:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
    except BaseException:
        remove_temporary(tmp)
        raise
    return tmp


def finish_file(tmp: Path, target: Path) -> None:
    """Give ``tmp`` the permissions a plain open() would (those of the file it replaces, else
    0666 less the umask), flush it to disk, and rename it onto ``target``."""
    try:
        mode = target.stat().st_mode & 0o7777
    except OSError:
        mode = NEW_FILE_MODE
    os.chmod(tmp, mode)
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, target)


def remove_temporary(tmp: Path) -> None:
    """Remove a temporary file or folder; never raises."""
    with contextlib.suppress(OSError):
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp)
        else:
            tmp.unlink()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    One file on its own; several files of one run go through an
    :class:`~needleplan.io.OutputSet`, which renames them together.
    """
    target = Path(path)
    tmp = new_temporary(target)
    try:
        yield tmp
        finish_file(tmp, target)
    except BaseException:
        remove_temporary(tmp)
        raise


def atomic_write_text(path: str | os.PathLike[str], write: Callable[[IO[str]], object]) -> None:
    """Write a text file atomically; ``write`` receives the open file."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        write(fh)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write a binary file atomically (temporary file beside it, then rename)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)


def write_all(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8, ``\\n`` line ends)."""
    def write(fh: IO[str]) -> None:
        fh.write(text)

    atomic_write_text(path, write)
