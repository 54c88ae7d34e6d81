"""07: a brachytherapy-like session: six seed targets, one working mode, the fastest order.

    python examples/07_brachytherapy_targets.py [OUTPUT_FOLDER]

The session file examples/data/brachytherapy.toml lists the targets (a template around the
urethra), the patient's body, the keep-outs (the urethra and the pubic arch), the stretch of
accessible skin (the perineum) and the settings (2 s dwell at every seed, order "fastest").
Its robot is examples/data/needle_robot.toml (the patient beyond the base's bottom edge).

Every target's entry on the skin is chosen, the working mode stays the robot's throughout
(it cannot change without a type-1 singularity), every approach starts where the previous
needle was retracted, and the order is the one with the least total time over all 720
(found exactly by dynamic programming on the approach times between every pair of
pre-insertion poses). Prints the summary table and the time the given order would take;
writes a CSV per target, the combined CSV with a ``target`` column, and the session figure.
OUTPUT_FOLDER defaults to $NEEDLEPLAN_OUT, else a new temporary folder.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import needleplan as npl
from needleplan.plots import save_figure
from needleplan.plots.needle import plot_session

DATA = Path(__file__).resolve().parent / "data"


def output_folder() -> Path:
    """First argument, else $NEEDLEPLAN_OUT, else a new temporary folder."""
    given = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("NEEDLEPLAN_OUT")
    out = Path(given) if given else Path(tempfile.mkdtemp(prefix="needleplan_07_"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def main(out: Path) -> None:
    spec = npl.read_session(DATA / "brachytherapy.toml")
    session = spec.plan()                                    # the file's robot, order "fastest"
    print(session.summary_table())
    given = spec.plan(order="given")
    print(f"the given order would take {given.duration_s:.2f} s ({given.duration_s - session.duration_s:.2f} s "
          f"more); session planned in {session.plan_ms:.0f} ms")
    for k in range(len(session.targets)):
        npl.write_csv(out / f"target{session.order[k] + 1}.csv", session.target_samples(k, 100.0))
    combined = session.samples(100.0)
    npl.write_csv(out / "session.csv", combined)
    save_figure(plot_session(session), str(out / "session.png"))
    print(f"{len(combined)} samples in session.csv, targets in order: {', '.join(t.name for t in session.targets)}")
    print(f"wrote target1..{len(session.targets)}.csv, session.csv and session.png to {out}")


if __name__ == "__main__":
    main(output_folder())
