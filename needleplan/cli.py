"""Command-line front end: parse, call the library, print, map errors to exit codes.

Exit codes (docs/conventions.md): 0 done; 2 malformed input (one line, no traceback); 3 a
well-formed request with no answer. Each subcommand lives in ``needleplan/commands/`` and
imports the numerical library only when it runs, so ``needleplan --help`` is instant.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence

#: Subcommands in the order ``--help`` lists them; each module defines register() and run().
COMMANDS = ("ik", "fk", "workspace", "plan", "insert", "session", "verify")

EXIT_OK, EXIT_INPUT, EXIT_INFEASIBLE, EXIT_INTERNAL = 0, 2, 3, 1

# A value such as "-30,20,-10", "-inf" or the working mode "-+-" is data, not an option:
# argparse would take it for an unknown flag, so it gets a leading space (stripped by the
# value parsers).
_NEGATIVE_VALUE = re.compile(r"^(-(\d|\.\d|inf|nan)|[+-]{3}$)", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) instead of a usage block."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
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
    parser = build_parser()
    try:
        args = parser.parse_args(protect_negative_values(args_in))
    except SystemExit as exc:  # --help, --version, or a parse error already printed
        return int(exc.code) if isinstance(exc.code, int) else EXIT_INPUT
    from needleplan.errors import InfeasibleError, InputError

    try:
        return int(args.run(args))
    except InputError as exc:
        sys.stderr.write(f"needleplan {args.command}: error: {_one_line(exc)}\n")
        return EXIT_INPUT
    except InfeasibleError as exc:
        sys.stderr.write(f"needleplan {args.command}: refused: {_one_line(exc)}\n")
        return EXIT_INFEASIBLE
    except KeyboardInterrupt:
        sys.stderr.write("needleplan: interrupted\n")
        return 130
    except Exception as exc:  # noqa: BLE001 - last line of defence: never a traceback
        sys.stderr.write(f"needleplan {args.command}: internal error: {type(exc).__name__}: {_one_line(exc)}\n")
        return EXIT_INTERNAL


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def entry_point() -> None:
    """Console-script entry."""
    sys.exit(main())


if __name__ == "__main__":
    entry_point()
