"""Command-line front end: parse, call the library, print, map errors to exit codes.

Exit codes (docs/conventions.md): 0 done; 2 malformed input (one line, no traceback); 3 a
well-formed request with no answer. Each subcommand lives in ``needleplan/commands/`` and
imports the numerical library only when it runs, so ``needleplan --help`` is instant.

Under ``--json`` every outcome is one JSON document on stdout with ``schema_version`` and
``status``: the command's own (``ok``, or ``refused`` when it has its own refusal form), else
``{"status": "refused", ...}`` for exit 3 and ``{"status": "invalid", "reason": ...}`` for
exit 2 (docs/schemas/). SIGTERM ends a run as SIGINT does: temporaries removed, exit 143
(130 for SIGINT). A closed stdout (``needleplan ik ... | head -1``) ends the run quietly,
exit 0.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

#: Subcommands in the order ``--help`` lists them; each module defines register() and run().
COMMANDS = ("ik", "fk", "workspace", "plan", "retime", "stop", "insert", "session", "verify", "batch")

EXIT_OK, EXIT_INPUT, EXIT_INFEASIBLE, EXIT_INTERNAL = 0, 2, 3, 1
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143


class Terminated(BaseException):
    """SIGTERM arrived: unwinds like KeyboardInterrupt, so temporaries are removed on the way."""

# A value such as "-30,20,-10", "-inf" or the working mode "-+-" is data, not an option:
# argparse would take it for an unknown flag, so it gets a leading space (stripped by the
# value parsers).
_NEGATIVE_VALUE = re.compile(r"^(-(\d|\.\d|inf|nan)|[+-]{3}$)", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) instead of a usage block."""

    last_error = ""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        _Parser.last_error = f"{self.prog}: {message}"
        raise SystemExit(EXIT_INPUT)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="needleplan",
        description="Motion planning for planar 3-RRR needle-guide robots (mm and degrees).",
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"needleplan.commands.{name}").register(sub)
    return parser


def _version() -> str:
    from needleplan import __version__

    return f"needleplan {__version__}"


def protect_negative_values(argv: Sequence[str]) -> list[str]:
    """Prefix values that start with a minus sign so argparse does not read them as flags."""
    return [f" {a}" if _NEGATIVE_VALUE.match(a) else a for a in argv]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (the console script passes it to sys.exit)."""
    args_in = sys.argv[1:] if argv is None else list(argv)
    wants_json = "--json" in args_in
    raised: list[BaseException] = []
    try:
        with _signals_raise(raised) as pending:
            try:
                code = _run(args_in, wants_json, raised)
                sys.stdout.flush()
            except BrokenPipeError:
                # the reader went away (| head): what it wanted was printed; say nothing more
                # (and keep Python's flush at exit from complaining about the closed pipe)
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())
                os.close(devnull)
                return EXIT_OK
    except (Terminated, KeyboardInterrupt) as exc:
        # raised outside _run's handlers: a signal that came during the command's last import
        # is raised by the alarm after the import, and _run may have returned by then
        pending = [exc]
    if pending:          # a signal during an import at the very end, not yet raised
        return _signal_exit(next((e for e in pending if isinstance(e, Terminated)), pending[-1]))
    return code


def _signal_exit(exc: BaseException) -> int:
    """Report the signal that ended the run (Terminated or KeyboardInterrupt); its exit code."""
    terminated = isinstance(exc, Terminated)
    sys.stderr.write("needleplan: terminated\n" if terminated else "needleplan: interrupted\n")
    return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED


def _run(args_in: list[str], wants_json: bool, raised: Sequence[BaseException] = ()) -> int:
    """Run one command; its exit code. ``raised``: the signals raised so far (filled in by
    :func:`_signals_raise` meanwhile)."""
    parser = build_parser()
    try:
        args = parser.parse_args(protect_negative_values(args_in))
    except SystemExit as exc:  # --help, --version, or a parse error already printed
        code = int(exc.code) if isinstance(exc.code, int) else EXIT_INPUT
        if code == EXIT_INPUT and wants_json:
            _json_error("invalid", _command_of(args_in), "UsageError", getattr(parser, "last_error", "bad usage"))
        return code
    from needleplan.errors import InfeasibleError, InputError

    json_out = bool(getattr(args, "json", False))
    try:
        return int(args.run(args))
    except InputError as exc:
        sys.stderr.write(f"needleplan {args.command}: error: {_one_line(exc)}\n")
        if json_out and not getattr(args, "json_emitted", False):
            _json_error("invalid", args.command, type(exc).__name__, _one_line(exc))
        return EXIT_INPUT
    except InfeasibleError as exc:
        sys.stderr.write(f"needleplan {args.command}: refused: {_one_line(exc)}\n")
        if json_out and not getattr(args, "json_emitted", False):
            _json_error("refused", args.command, type(exc).__name__, _one_line(exc), exc.violations)
        return EXIT_INFEASIBLE
    except (KeyboardInterrupt, Terminated) as exc:
        return _signal_exit(exc)
    except BrokenPipeError:
        raise
    except Exception as exc:  # noqa: BLE001 - last line of defence: never a traceback
        if raised:
            # the signal's exception, raised inside a library's callback, came out as another
            # (matplotlib's C++ drawing code turns it into "ValueError: Invalid affine
            # transformation matrix"): the run was ended by the signal, not by a fault
            return _signal_exit(raised[-1])
        sys.stderr.write(f"needleplan {args.command}: internal error: {type(exc).__name__}: {_one_line(exc)}\n")
        return EXIT_INTERNAL


def _command_of(args_in: list[str]) -> str | None:
    return next((a for a in args_in if a in COMMANDS), None)


def _json_error(status: str, command: str | None, error: str, reason: str, violations: Any = ()) -> None:
    from needleplan.commands.common import document, print_json, violation_dict

    doc = document(status, command, error=error, reason=reason)
    if status == "refused":
        doc["violations"] = [violation_dict(v) for v in violations]
    print_json(doc)


#: How often a signal that came during an import is looked at again, s.
_DEFER_S = 0.01


def _importing(frame: Any) -> bool:
    """Whether ``frame`` or a caller of it is importing a module."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib._bootstrap"):
            return True
        frame = frame.f_back
    return False


@contextmanager
def _signals_raise(raised: list[BaseException] | None = None) -> Iterator[list[BaseException]]:
    """SIGTERM raises :class:`Terminated` and SIGINT KeyboardInterrupt while the CLI runs
    (main thread only), each once no module is being imported: an exception raised inside
    an extension module's initialisation (ruckig, casadi and matplotlib are imported on
    first use) fails the import ("initialization failed") or aborts the process. A signal
    that comes during an import is raised when the import is done (SIGALRM looks again
    every ``_DEFER_S``; SIGALRM and its timer are taken only then). The yielded list holds
    a signal still waiting when the context ends (the caller reports it); ``raised``, when
    given, gets every signal's exception as it is raised."""
    pending: list[BaseException] = []
    if threading.current_thread() is not threading.main_thread():
        yield pending
        return
    alarm: list[Any] = []            # SIGALRM's previous handler, once taken

    def deliver(frame: Any) -> None:
        if _importing(frame):
            if not alarm:
                alarm.append(signal.signal(signal.SIGALRM, on_alarm))
            signal.setitimer(signal.ITIMER_REAL, _DEFER_S)
            return
        # SIGTERM first: two signals during one import end the run as terminated
        exc = next((e for e in pending if isinstance(e, Terminated)), pending[-1])
        pending.clear()
        if raised is not None:
            raised.append(exc)
        raise exc

    def on_signal(signum: int, frame: Any) -> None:
        pending.append(Terminated() if signum == signal.SIGTERM else KeyboardInterrupt())
        deliver(frame)

    def on_alarm(signum: int, frame: Any) -> None:
        if pending:
            deliver(frame)

    wanted = [(signal.SIGTERM, on_signal)]
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:     # a background job keeps ignoring it
        wanted.append((signal.SIGINT, on_signal))
    previous = {s: signal.signal(s, h) for s, h in wanted}
    try:
        yield pending
    finally:
        try:
            if alarm:
                signal.setitimer(signal.ITIMER_REAL, 0.0)
        finally:
            # the alarm may fire just before it is cancelled and raise the waiting signal
            # here: the handlers are put back all the same (SIGALRM's first, so that an
            # alarm already fired is not handled again)
            if alarm:
                signal.signal(signal.SIGALRM, alarm[0])
            for s, h in previous.items():
                signal.signal(s, h)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def entry_point() -> None:
    """Console-script entry (and ``python -m needleplan``)."""
    from needleplan.commands.common import one_thread_per_process

    one_thread_per_process()           # before numpy is first imported
    sys.exit(main())


if __name__ == "__main__":
    entry_point()
