"""Smoke test of the benchmark table: ``benchmarks/run_all.py --quick`` runs and writes every row.

No timing is asserted here: the goals are judged by the benchmark itself (its status column),
against baselines run in the same process.
"""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]

sys.path.insert(0, str(REPO / "benchmarks"))
from run_all import ROWS  # noqa: E402 - the benchmark scripts are not a package

STATUSES = {"meets", "**misses**", "info", "not measured"}
#: A guard against a hang, not a speed goal: the quick run is CPU-bound, so on a 2-core
#: machine shared with other work it takes several times as long as on an idle one.
TIMEOUT_S = 1200


def test_quick_run_writes_the_whole_table(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "results.md"
    done = subprocess.run([sys.executable, "benchmarks/run_all.py", "--quick", "--out", str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    assert done.returncode == 0, done.stderr[-3000:]
    md = out.read_text()
    assert md.strip() in done.stdout                       # what is written is what is printed

    assert re.match(r"Benchmarks run \d{4}-\d\d-\d\d \d\d:\d\d UTC", md)
    machine = re.search(r"^- machine: (.+)$", md, re.M)
    assert machine and re.search(r"\d+ cores, [\d.]+ GiB RAM", machine.group(1))
    for part in ("Python ", "numpy ", "casadi ", "ruckig "):
        assert part in machine.group(1)
    assert "- command: `python benchmarks/run_all.py --quick --out " in md
    assert "OMP_NUM_THREADS=1" in md and "load average" in md

    cells = [[c.strip() for c in line.strip().strip("|").split("|")]
             for line in md.splitlines() if line.startswith("| ") and not line.startswith("| what ")]
    assert all(len(c) == 5 for c in cells), cells
    whats = [c[0] for c in cells]
    labels = [max((r for r in ROWS if w.startswith(r)), key=len, default=None) for w in whats]
    # every row in order; "Time law branch" once per branch
    assert [x for i, x in enumerate(labels) if i == 0 or x != labels[i - 1]] == list(ROWS), whats
    for what, figure, _goal, _baseline, status in cells:
        assert status in STATUSES, (what, status)
        assert figure and figure != "—", what
