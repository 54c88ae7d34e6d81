"""The dense path check (:func:`needleplan.check_path`): what it accepts holds at every point
(against an independent scan many times finer), and an interval whose conservative bound
fails while the path keeps its margins is split and checked again instead of refused."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import reverify
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.path import straight_control_points
from needleplan.planning import path_check
from needleplan.robot import coursework_layout
from needleplan.verification import RECOVERY_SLACK_MM, RECOVERY_SLACK_TYPE2, required_floor

SEED = npl.Robot.default()
TMIN = SEED.planning.type2_min


def fine_scan(robot: npl.Robot, path: npl.Path, mode: str, sign: float, recover: bool,
              samples: int = 200_001) -> tuple[float, float]:
    """Smallest (reach margin - its requirement, mm) and (type-2 index - its requirement) on a
    uniform scan, by the recovery rule's own definition when ``recover``."""
    u = np.linspace(0.0, path.spans, samples)
    q = path.evaluate(u)
    m = kin.reach_margins(robot, q)
    idx = sign * kin.type2_index(robot, q, mode)
    need_mm, tmin = robot.planning.reach_margin_mm, robot.planning.type2_min
    need_m = required_floor(m, need_mm, RECOVERY_SLACK_MM) if recover else np.full_like(m, need_mm)
    need_t = required_floor(idx, tmin, RECOVERY_SLACK_TYPE2) if recover else np.full_like(idx, tmin)
    return float(np.min(m - need_m)), float(np.min(idx - need_t))


#: A robot with distal links nearly as long as the proximal ones, and a path the path NLP
#: gave on it (campaign seed 9, request 2793): from a start inside the type-2 margin
#: (|index| 0.167 against 0.2) the index rises steadily; the interval bound next to the
#: sample where it first clears 0.2 + the recovery slack fell below 0.2, and every re-solve
#: was refused the same way (a feasible move refused).
LONG_DISTAL = npl.Robot(coursework_layout(290.0), coursework_layout(130.0), (170.0,) * 3, (160.0,) * 3)
LEAVING_THE_MARGIN = np.array([
    (58.67762343674896, -83.35688399446259, 0.49696019274462416),
    (57.238194749544505, -79.61871203619062, 0.4337482447538269),
    (53.85796106565748, -72.15706675414415, 0.31696329294195186),
    (46.685414547151304, -61.827580518246265, 0.16153192668161212),
    (36.70314736040811, -54.003237089844944, 0.020516980487565773),
    (24.502408273787317, -49.4844451565248, -0.1113889371057308),
    (10.836665017498229, -48.2077423215717, -0.23670109429569824),
    (-3.7017832462383047, -49.563023672, -0.3565024193457506),
    (-13.669758439985722, -51.48361005378485, -0.43372669859249735),
    (-18.70152582577053, -52.63198257066967, -0.47174822213615614)
])


def test_leaving_a_margin_the_start_is_inside_is_not_refused_for_the_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    """The index clears the required value by only the recovery slack, so the interval bound
    next to that sample falls below the requirement although the path keeps it: the split
    intervals show that it does."""
    path = npl.Path(LEAVING_THE_MARGIN)
    s = LEAVING_THE_MARGIN[0]
    assert 0.8 * TMIN < kin.type2_index(LONG_DISTAL, s, "+++") < TMIN
    _, t2_room = fine_scan(LONG_DISTAL, path, "+++", 1.0, recover=True)
    assert t2_room > 0.0                                     # the path keeps the rule
    calls = []
    real = path_check.refined_shortfall

    def counted(*a: object, **k: object) -> np.ndarray:
        calls.append(1)
        return real(*a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(path_check, "refined_shortfall", counted)
    chk = npl.check_path(LONG_DISTAL, path, "+++", 1.0, recover=True)
    assert chk.ok, chk.violations
    assert calls                                             # the bound alone refused it
    monkeypatch.setattr(path_check, "REFINE_SPLIT", 1)       # no split: refused, as before
    assert not npl.check_path(LONG_DISTAL, path, "+++", 1.0, recover=True).ok


def test_the_planner_plans_that_move() -> None:
    r = npl.plan(LONG_DISTAL, npl.Pose(*LEAVING_THE_MARGIN[0]), npl.Pose(*LEAVING_THE_MARGIN[-1]), "+++")
    assert not reverify(LONG_DISTAL, r)
    assert r.recovered                                       # out of the type-2 margin it started in


def test_a_path_through_an_unreachable_pose_is_still_refused() -> None:
    q = straight_control_points(np.zeros(3), np.array([150.0, 0.0, 0.0]), 12)
    chk = npl.check_path(SEED, npl.Path(q), "+++", 1.0)
    assert not chk.ok
    v = next(v for v in chk.violations if v.constraint == "reach_margin")
    assert v.leg in (1, 2, 3) and v.amount > 0.0


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(-60, 60), st.floats(-60, 60), st.floats(-0.6, 0.6), st.floats(-150, 150), st.floats(-150, 150),
       st.floats(-0.9, 0.9), st.floats(-40, 40), st.floats(-40, 40), st.booleans())
def test_what_the_check_accepts_holds_on_a_far_finer_scan(x0: float, y0: float, p0: float, x1: float, y1: float,
                                                          p1: float, bx: float, by: float, recover: bool) -> None:
    """Bent paths between random poses, many near a margin: every path the check accepts
    keeps the margins on a scan 200,001 points fine (the refinement never accepts a dip),
    and a path whose scan breaks a margin is refused."""
    s, g = np.array([x0, y0, p0]), np.array([x1, y1, p1])
    cp = straight_control_points(s, g, 12)
    cp[3:9, :2] += np.array([bx, by]) * np.sin(np.linspace(0.3, np.pi - 0.3, 6))[:, None]
    path = npl.Path(cp)
    q_s = path.evaluate(np.array([0.0]))
    if not np.all(np.isfinite(kin.type2_index(SEED, q_s, "+++"))):
        return
    sign = float(np.sign(kin.type2_index(SEED, q_s, "+++")[0])) or 1.0
    chk = npl.check_path(SEED, path, "+++", sign, recover=recover)
    reach_room, t2_room = fine_scan(SEED, path, "+++", sign, recover)
    if chk.ok:
        assert reach_room >= -1e-6 and t2_room >= -1e-9
    if reach_room < -1e-3 or t2_room < -1e-3:
        assert not chk.ok


def test_leaving_the_margin_paths_the_split_accepts_hold_on_a_finer_scan(monkeypatch: pytest.MonkeyPatch) -> None:
    """Random bent paths from starts inside the type-2 margin (where the split matters): every
    one the check accepts keeps the recovery rule on a scan 100,001 points fine, and some of
    them were accepted only after a split (so the sweep tests the split)."""
    rng = np.random.default_rng(1)
    g = rng.uniform([-120.0, -120.0, -0.8], [120.0, 120.0, 0.8], size=(50_000, 3))
    t = np.abs(kin.type2_index(LONG_DISTAL, g, "+++"))
    tmin = LONG_DISTAL.planning.type2_min
    starts = g[(t > 0.8 * tmin) & (t < tmin) & (np.min(kin.reach_margins(LONG_DISTAL, g), axis=1) > 10.0)]
    split: list[int] = []
    real = path_check.refined_shortfall

    def counted(*a: object, **k: object) -> np.ndarray:
        split.append(1)
        return real(*a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(path_check, "refined_shortfall", counted)
    accepted_after_split = 0
    for s in starts[:150]:
        cp = straight_control_points(s, s + rng.uniform([-60.0, -60.0, -0.5], [60.0, 60.0, 0.5]), 12)
        cp[3:9, :2] += rng.uniform(-15.0, 15.0, 2) * np.sin(np.linspace(0.3, np.pi - 0.3, 6))[:, None]
        path = npl.Path(cp)
        sign = float(np.sign(kin.type2_index(LONG_DISTAL, s, "+++")))
        split.clear()
        chk = npl.check_path(LONG_DISTAL, path, "+++", sign, recover=True)
        if chk.ok:
            reach_room, t2_room = fine_scan(LONG_DISTAL, path, "+++", sign, True, samples=100_001)
            assert reach_room >= -1e-6 and t2_room >= -1e-9
            accepted_after_split += bool(split)
    assert accepted_after_split >= 3
