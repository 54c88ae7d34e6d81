"""The files of one run, written together: every one complete before any is renamed.

A run that writes a CSV, a trajectory JSON, figures and an animation must never leave a new
CSV beside the previous run's JSON. :class:`OutputSet` writes each file to a temporary
beside its target and renames them all into place at :meth:`OutputSet.commit`, one after
the other with SIGINT and SIGTERM held back, so that the folder holds either the previous
set or the new one (but for the instant of the renames). A run that fails, is refused or is
interrupted before the commit removes its temporaries and leaves the previous set whole.

The command line turns SIGTERM into an exception (:mod:`needleplan.cli`), so that the
temporaries of a terminated run are removed as they are on SIGINT.
"""

from __future__ import annotations

import os
import shutil
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from ..errors import InputError
from .atomic import (
    check_target,
    finish_file,
    new_temporary,
    remove_temporary,
    sweep_stale,
    temporary_name,
)


@dataclass
class _Pending:
    tmp: Path
    target: Path
    holder: Path | None = None   # a folder output: the temporary folder that holds ``tmp``


class OutputSet:
    """Files of one run, renamed into place together (use as a context manager).

    >>> with OutputSet() as out:                       # doctest: +SKIP
    ...     out.add_text("move.csv", csv_text)
    ...     out.add_bytes("move.png", png)
    ... # both renamed into place here; on an exception neither is touched

    Every ``add_*`` call writes its temporary at once (so the memory of a large output is
    freed); nothing replaces a target before :meth:`commit`. Leaving the ``with`` block
    normally commits, by an exception discards. Not shared between threads.
    """

    def __init__(self) -> None:
        self._pending: list[_Pending] = []
        self._targets: dict[str, str] = {}
        self._closed = False

    # -- context manager ------------------------------------------------------------------
    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()

    # -- adding files ---------------------------------------------------------------------
    def _claim(self, path: str | os.PathLike[str]) -> Path:
        if self._closed:
            raise RuntimeError("this OutputSet was already committed or discarded")
        target = Path(path)
        key = os.path.realpath(target)
        if key in self._targets:
            raise InputError(f"{target} is written twice in one run")
        self._targets[key] = str(target)
        return target

    def add_file(self, path: str | os.PathLike[str], write: Callable[[Path], object]) -> None:
        """Write ``path`` through ``write(temporary_path)`` (a writer that takes a file name).

        The temporary is removed when ``write`` raises.
        """
        target = self._claim(path)
        tmp = new_temporary(target)
        self._pending.append(_Pending(tmp, target))
        try:
            write(tmp)
        except BaseException:
            self.discard()
            raise

    def add_text(self, path: str | os.PathLike[str], text: str) -> None:
        """A text file (UTF-8, ``\\n`` line ends)."""
        def write(tmp: Path) -> None:
            with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)

        self.add_file(path, write)

    def add_stream(self, path: str | os.PathLike[str], write: Callable[[IO[str]], object]) -> None:
        """A text file that ``write`` fills through its open handle."""
        def opened(tmp: Path) -> None:
            with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
                write(fh)

        self.add_file(path, opened)

    def add_bytes(self, path: str | os.PathLike[str], data: bytes) -> None:
        """A binary file."""
        def write(tmp: Path) -> None:
            with open(tmp, "wb") as fh:
                fh.write(data)

        self.add_file(path, write)

    def add_folder(self, path: str | os.PathLike[str], write: Callable[[Path], object]) -> None:
        """A folder output (a rosbag2): ``write(new_folder)`` creates a folder of the target's
        name inside a temporary folder beside it (so files named after the folder are named
        right); at the commit it replaces the previous folder of that name."""
        target = self._claim(path)
        check_target(target, folder_ok=True)
        sweep_stale(target)
        holder = temporary_name(target)
        try:
            holder.mkdir(mode=0o700)
        except OSError as exc:
            raise InputError(f"cannot write {target}: {exc.strerror or exc}") from None
        self._pending.append(_Pending(holder / target.name, target, holder))
        try:
            write(holder / target.name)
        except BaseException:
            self.discard()
            raise

    def adopt(self, tmp: str | os.PathLike[str], path: str | os.PathLike[str]) -> None:
        """Take over a complete temporary file that another process wrote beside ``path``
        (a batch worker); it is renamed at the commit or removed on discard."""
        target = self._claim(path)
        self._pending.append(_Pending(Path(tmp), target))

    @property
    def targets(self) -> list[str]:
        """The files of the set, in the order they were added."""
        return [str(p.target) for p in self._pending]

    # -- ending ---------------------------------------------------------------------------
    def commit(self) -> None:
        """Rename every temporary onto its target, SIGINT and SIGTERM held back meanwhile."""
        if self._closed:
            return
        try:
            with _signals_held():
                for p in self._pending:
                    if p.holder is not None:
                        _replace_folder(p.tmp, p.target)
                        remove_temporary(p.holder)
                    else:
                        finish_file(p.tmp, p.target)
        except BaseException:
            self.discard()
            raise
        self._closed = True

    def discard(self) -> None:
        """Remove every temporary not yet renamed (never raises)."""
        for p in self._pending:
            remove_temporary(p.holder or p.tmp)
        self._pending.clear()
        self._closed = True


def _replace_folder(tmp: Path, target: Path) -> None:
    """Put the folder ``tmp`` at ``target``; a previous folder there is moved aside first and
    then removed (a folder cannot be renamed over a non-empty one)."""
    old = None
    if target.exists() or target.is_symlink():
        if not target.is_dir() or target.is_symlink():
            raise InputError(f"cannot write {target}: it exists and is not a folder")
        old = temporary_name(target)
        os.replace(target, old)
    try:
        os.replace(tmp, target)
    except BaseException:
        if old is not None:
            os.replace(old, target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGALRM back for the duration (main thread only; elsewhere
    Python delivers no signals anyway), then deliver what arrived. SIGALRM too: the CLI
    delivers a signal that came during an import on its next alarm."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM, signal.SIGALRM)
    previous: dict[int, Any] = {}

    def remember(signum: int, frame: object) -> None:
        arrived.append(signum)

    for s in held:
        previous[s] = signal.signal(s, remember)
    try:
        yield
    finally:
        for s in held:
            signal.signal(s, previous[s])
        for signum in dict.fromkeys(arrived):
            signal.raise_signal(signum)
