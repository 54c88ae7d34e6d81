"""``python -m needleplan``: the command-line tool (see :mod:`needleplan.cli`)."""

from needleplan.cli import entry_point

entry_point()
