"""A reader that goes away (``needleplan ik ... | head -1``) ends the run quietly: exit 0,
nothing on stderr, whether the pipe closes before the first write or in the middle."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}


@pytest.mark.parametrize("args", [["ik", "60,60,30"], ["ik", "60,60,30", "--json"],
                                  ["workspace", "--grid", "-180:180:2", "--range", "-90:90:1"]])
def test_reader_gone_before_the_first_write(args: list[str]) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "needleplan", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=ENV)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()                                   # no reader left: every write fails with EPIPE
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0 and err == ""


def test_head_reads_one_line() -> None:
    script = f"set -o pipefail; {sys.executable} -m needleplan workspace --grid -180:180:2 --range -90:90:1 | head -1"
    for _ in range(3):
        done = subprocess.run(["bash", "-c", script], capture_output=True, text=True, env=ENV, timeout=120)
        assert done.returncode == 0 and done.stderr == ""
        assert done.stdout.startswith("grid: x and y from -180 to 180 mm")
