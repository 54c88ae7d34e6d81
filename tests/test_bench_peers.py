"""The benchmark's peers section without the bench extra: its modules import, it runs the
needleplan rows and says what is missing (CI installs only the test and docs extras), and
needleplan itself never imports a peer."""

from __future__ import annotations

import ast
import json
import pathlib
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]

# ompl and toppra made unimportable (None in sys.modules), whether or not they are installed
SCRIPT = """
import json, sys
sys.modules["ompl"] = None
sys.modules["toppra"] = None
sys.path.insert(0, "benchmarks")
import bench_peers, run_all
f = bench_peers.measure(pairs=0, short=1, reference=False)
rows = run_all.peers_rows(f, "")
print(json.dumps({"missing": f["ompl_missing"], "summary": f["summary"], "counts": f["counts"],
                  "rows": [[r.what, r.figure, r.baseline, r.status] for r in rows]}))
"""


def test_peers_run_without_the_bench_extra() -> None:
    done = subprocess.run([sys.executable, "-c", SCRIPT], cwd=REPO, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["missing"] == "ompl and toppra not installed: pip install -e '.[bench]'"
    assert out["counts"] == {"ref_move": 2, "pair": 0, "short": 1}
    assert set(out["summary"]) == {"needleplan smooth", "needleplan time"}
    for method in ("needleplan smooth", "needleplan time"):
        s = out["summary"][method]
        assert (s["ran"], s["found"], s["valid"]) == (3, 3, 3)
        assert s["vs_reference"] is None
    assert out["summary"]["needleplan smooth"]["vs_smooth"]["max"] == 1.0
    rows = {r[0].split(" (")[0]: r for r in out["rows"]}
    for name in ("Peers: OMPL RRTConnect + TOPP-RA", "Peers: OMPL RRTConnect + TOPP-RA, stretched for jerk"):
        assert rows[name][1:] == ["not measured", out["missing"], "not measured"]
    assert rows["Peers: optimal-control reference"][1] == "not measured"
    assert rows["Peers: needleplan, smooth objective"][1].startswith("3/3 valid")


def test_needleplan_never_imports_a_peer() -> None:
    peers = {"ompl", "toppra", "rockit", "bench_peers", "ompl_pipeline", "optimal_control"}
    found = []
    for p in sorted((REPO / "needleplan").rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            found += [f"{p.relative_to(REPO)}: {n}" for n in names if n.split(".")[0] in peers]
    assert not found, found
