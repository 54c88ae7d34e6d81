"""Sessions (needleplan.needle.session): the fastest order is exact, one working mode, every
approach from where the previous retraction ended, the files, the session file and the CLI."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import needleplan as npl
from needleplan import cli
from needleplan.errors import InputError
from needleplan.io import read_trajectory_csv
from needleplan.needle.ordering import approach_lower_bound_s, fastest_order, lazy_fastest_order
from needleplan.verification.scene_checks import check_scene

REPO = Path(__file__).resolve().parents[1]
SESSION_FILE = REPO / "examples" / "data" / "brachytherapy.toml"


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 6), seed=st.integers(0, 10_000), holes=st.floats(0.0, 0.4))
def test_fastest_order_is_the_best_permutation(n: int, seed: int, holes: float) -> None:
    rng = np.random.default_rng(seed)
    c0 = rng.uniform(0.1, 5.0, n)
    c = rng.uniform(0.1, 5.0, (n, n))
    c[rng.uniform(size=(n, n)) < holes] = np.inf
    np.fill_diagonal(c, np.inf)
    order, total = fastest_order(c0, c)
    best = min((c0[p[0]] + sum(c[a, b] for a, b in itertools.pairwise(p)), p) for p in itertools.permutations(range(n)))
    if math.isinf(best[0]):
        assert math.isinf(total)
        return
    assert sorted(order) == list(range(n))
    assert total == pytest.approx(best[0], rel=1e-12)
    assert c0[order[0]] + sum(c[a, b] for a, b in itertools.pairwise(order)) == pytest.approx(total, rel=1e-12)


@pytest.fixture(scope="module")
def spec() -> npl.SessionSpec:
    full = npl.read_session(SESSION_FILE)
    return replace(full, targets=full.targets[:4], dwell_s=1.0)


@pytest.fixture(scope="module")
def fastest(spec: npl.SessionSpec) -> npl.SessionResult:
    return spec.plan()


@pytest.fixture(scope="module")
def given_order(spec: npl.SessionSpec) -> npl.SessionResult:
    return spec.plan(order="given")


def test_the_file_is_read(spec: npl.SessionSpec) -> None:
    full = npl.read_session(SESSION_FILE)
    assert [t.name for t in full.targets] == ["A1", "A2", "B1", "B2", "C1", "C2"]
    assert full.order == "fastest" and full.dwell_s == 2.0 and full.body is not None
    assert len(full.avoid) == 3 and full.skin == (((-60.0, -250.0), (60.0, -250.0)),)
    assert full.robot_file == SESSION_FILE.parent / "needle_robot.toml"


def test_fastest_is_exact_over_every_order(fastest: npl.SessionResult, given_order: npl.SessionResult) -> None:
    assert fastest.approach_s is not None and fastest.approach_bound_s is not None
    m, lb = fastest.approach_s, fastest.approach_bound_s
    n = len(fastest.targets)
    known = np.isfinite(m) & ~np.isnan(m)
    assert np.all(lb[known] <= m[known] + 1e-9)                      # the bounds are bounds
    mixed = np.where(np.isnan(m), lb, m)                               # what every order costs at least

    def approach_time(p: tuple[int, ...], c: np.ndarray) -> float:
        return float(c[0, p[0]] + sum(c[a + 1, b] for a, b in itertools.pairwise(p)))

    executed = sum(r.phase_durations_s["approach"] for r in fastest.insertions)
    assert approach_time(fastest.order, m) == pytest.approx(executed, rel=1e-9)
    assert all(approach_time(p, mixed) >= executed - 1e-9 for p in itertools.permutations(range(n)))
    assert np.isnan(m).sum() > 0                                       # some approaches were never planned
    # the rest of every task does not depend on the order
    rest = {t.name: r.duration_s - r.phase_durations_s["approach"] for t, r in zip(fastest.targets,
                                                                                fastest.insertions, strict=True)}
    rest_given = {t.name: r.duration_s - r.phase_durations_s["approach"] for t, r in zip(given_order.targets,
                                                                                      given_order.insertions, strict=True)}
    assert rest == pytest.approx(rest_given, rel=1e-9)
    assert fastest.duration_s <= given_order.duration_s + 1e-9
    assert given_order.order == tuple(range(n))


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 6), seed=st.integers(0, 10_000))
def test_the_lazy_search_finds_the_exact_order(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    true0, true = rng.uniform(1, 5, n), rng.uniform(1, 5, (n, n))
    np.fill_diagonal(true, np.inf)
    asked: list[tuple[int, int]] = []

    def exact(i: int, j: int) -> float:
        asked.append((i, j))
        return float(true0[j] if i < 0 else true[i, j])

    order, total, seen = lazy_fastest_order(true0 * rng.uniform(0.3, 1, n), true * rng.uniform(0.3, 1, (n, n)), exact)
    assert total == pytest.approx(fastest_order(true0, true)[1], rel=1e-12)
    assert len(set(asked)) == len(asked)                               # never asked twice


def test_lower_bounds_of_approach_times(robot: npl.Robot) -> None:
    rng = np.random.default_rng(2)
    for _ in range(6):
        a = npl.Pose(*rng.uniform([-40, -40, -0.3], [40, 40, 0.3]))
        b = npl.Pose(*rng.uniform([-40, -40, -0.3], [40, 40, 0.3]))
        r = npl.plan(robot, a, b, "+++")
        assert approach_lower_bound_s(robot, a.as_array(), b.as_array(), "+++") <= r.duration_s + 1e-9


def test_one_mode_and_each_approach_from_the_last_retraction(fastest: npl.SessionResult) -> None:
    robot = fastest.robot
    assert fastest.mode == robot.assembly.working_mode
    assert all(r.mode == fastest.mode for r in fastest.insertions)
    for a, b in itertools.pairwise(fastest.insertions):
        assert np.allclose(a.goal.as_array(), b.start.as_array(), atol=1e-12)
        assert a.retraction is not None
    s = fastest.samples(200.0)
    rep = npl.verify(robot, s, mode=fastest.mode, start=fastest.insertions[0].start,
                     goal=fastest.insertions[-1].goal)
    assert rep.ok, rep.reasons
    # joint angles continuous across the targets (no jump of a turn)
    assert np.max(np.abs(np.diff(s.theta_rad, axis=0))) < 0.01
    col = s.extra["target"]
    seen = [str(col[0])] + [str(col[k]) for k in range(1, len(col)) if col[k] != col[k - 1]]
    assert seen == [t.name for t in fastest.targets]
    for r in fastest.insertions:
        assert check_scene(robot, r.samples(200.0), r.scene, r.entry_mm) == []
    rows = fastest.rows()
    assert [row["start_s"] for row in rows[1:]] == pytest.approx([row["end_s"] for row in rows[:-1]])
    assert rows[-1]["end_s"] == pytest.approx(fastest.duration_s)
    assert "order fastest" in fastest.summary_table()


def test_the_way_back_is_the_same_motion_reversed(fastest: npl.SessionResult) -> None:
    """Approaches between targets are planned once for both directions."""
    m = fastest.approach_s
    assert m is not None
    both = ~np.isnan(m[1:]) & ~np.isnan(m[1:].T) & ~np.eye(len(fastest.targets), dtype=bool)
    assert np.allclose(m[1:][both], m[1:].T[both])


def test_bad_sessions_are_input_errors(spec: npl.SessionSpec) -> None:
    robot = npl.Robot.from_toml(spec.robot_file)
    with pytest.raises(InputError, match="at most 8 targets"):
        npl.plan_session(robot, [(0.0, -290.0 - k) for k in range(9)], body=spec.body, order="fastest")
    with pytest.raises(InputError, match="must differ"):
        npl.plan_session(robot, [npl.SessionTarget((0.0, -290.0), "a"), npl.SessionTarget((5.0, -290.0), "a")],
                         body=spec.body)
    with pytest.raises(InputError, match="order must be one of"):
        npl.plan_session(robot, [(0.0, -290.0)], body=spec.body, order="random")


@pytest.mark.parametrize("text, key", [
    ("[[target]]\nat_mm = [0, -290]\nfoo = 1\n", "target[0].foo: unknown key"),
    ("[[target]]\nname = 'x'\n", "target[0].at_mm: missing required key"),
    ("[session]\norder = 'random'\n[[target]]\nat_mm = [0, -290]\n", "session.order"),
    ("[[target]]\nat_mm = [0, 'a']\n", "target[0].at_mm[1]"),
    ("[[keep_out]]\ncentre_mm = [0, 0]\nradius_mm = 2\npoints_mm = [[0, 0], [1, 0], [0, 1]]\n[[target]]\nat_mm = [0, -290]\n",
     "keep_out[0]: give either"),
    ("[bodies]\n", "bodies: unknown table"),
    ("[session]\n", "target: a session needs at least one"),
    ("[[target]]\nat_mm = [0, -290]\n[session]\nstart = { x_mm = 0, y_mm = 0 }\n", "session.start.phi_deg"),
])
def test_session_file_errors_name_the_key(tmp_path: Path, text: str, key: str) -> None:
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(InputError, match=key.replace("[", r"\[").replace("]", r"\]")):
        npl.read_session(f)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_writes_a_csv_per_target_and_the_combined_one(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    text = SESSION_FILE.read_text().replace('robot = "needle_robot.toml"', f'robot = "{SESSION_FILE.parent}/needle_robot.toml"')
    text = text.split("[[target]]\nname = \"B2\"")[0]                 # three targets: A1, A2, B1
    f.write_text(text)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    code, out, err = run(capsys, "session", str(f), "--out-dir", str(out_dir), "--order", "given", "--json",
                         "--plot", str(tmp_path / "s.png"))
    assert code == 0, err
    doc = json.loads(out)
    assert doc["status"] == "ok" and doc["order"] == "given" and [t["name"] for t in doc["targets"]] == ["A1", "A2",
                                                                                                        "B1"]
    assert sorted(p.name for p in out_dir.iterdir()) == ["session.csv", "target1.csv", "target2.csv", "target3.csv"]
    s = read_trajectory_csv(out_dir / "session.csv")
    assert set(s.extra["target"].tolist()) == {"A1", "A2", "B1"}
    part = read_trajectory_csv(out_dir / "target2.csv")
    k = np.flatnonzero(s.extra["target"] == "A2")
    assert np.allclose(s.poses[k], part.poses[1:]) and np.allclose(s.theta_rad[k], part.theta_rad[1:])
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_refusals_name_the_target_and_write_nothing(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    text = SESSION_FILE.read_text().replace('robot = "needle_robot.toml"', f'robot = "{SESSION_FILE.parent}/needle_robot.toml"')
    f.write_text(text + "\n[[target]]\nname = \"far\"\nat_mm = [0, -440]\n")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    code, out, err = run(capsys, "session", str(f), "--out-dir", str(out_dir), "--order", "given")
    assert code == 3 and "far: " in err and list(out_dir.iterdir()) == []
    f.write_text("[[target]]\nat_mm = [0]\n")
    code, out, err = run(capsys, "session", str(f))
    assert code == 2 and "target[0].at_mm" in err and len(err.strip().splitlines()) == 1


def test_the_session_figure_numbers_each_target_once_in_the_close_up(fastest: npl.SessionResult) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from needleplan.plots.needle import plot_session

    fig = plot_session(fastest)
    whole, close = fig.axes[:2]
    numbers = sorted(t.get_text() for t in close.texts if t.get_text().startswith("#"))
    assert numbers == sorted(f"#{k + 1}" for k in range(len(fastest.targets)))
    # at the whole robot's scale they overlapped
    assert not [t for t in whole.texts if t.get_text().startswith("#")]
    one = plot_session(fastest, ax=fig.add_subplot(3, 3, 9))      # a single axes keeps them
    assert len([t for t in one.axes[-1].texts if t.get_text().startswith("#")]) == len(fastest.targets)
