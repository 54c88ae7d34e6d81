"""``python -m needleplan``: the command line (same as the ``needleplan`` script)."""

from needleplan.cli import entry_point

if __name__ == "__main__":
    entry_point()
