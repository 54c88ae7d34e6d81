"""A reduced random campaign (benchmarks/campaign.py): random plan and insertion requests on
four geometries, run in a worker pool with a per-request deadline. Every returned
trajectory must pass the independent checks, every refusal must be an InfeasibleError with
a reason, and nothing may crash or hang."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from needleplan import kinematics as kin
from needleplan.workspace_analysis import workspace

CAMPAIGN = Path(__file__).resolve().parents[1] / "benchmarks" / "campaign.py"


@pytest.fixture(scope="module")
def campaign() -> ModuleType:
    spec = importlib.util.spec_from_file_location("needleplan_campaign", CAMPAIGN)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod          # dataclasses/pickling look modules up by name
    spec.loader.exec_module(mod)
    return mod


def test_geometries_are_valid_and_have_a_workspace(campaign: ModuleType) -> None:
    robots = campaign.geometries()
    assert len(robots) >= 4 and "seed" in robots
    layouts = {(r.base_points_mm, r.platform_points_mm, r.proximal_mm, r.distal_mm) for r in robots.values()}
    assert len(layouts) == len(robots)                          # all different
    for name, r in robots.items():
        w = workspace(r, 0.0, grid=(-200.0, 200.0, 2.0))
        assert w.area_mm2[0] > 30_000.0, name                   # the coursework robot has about 65,000 mm^2


def test_requests_are_deterministic_and_mixed(campaign: ModuleType) -> None:
    a = campaign.make_requests(200, seed=3)
    assert a == campaign.make_requests(200, seed=3)
    assert a != campaign.make_requests(200, seed=4)
    kinds = {r["kind"] for r in a}
    assert kinds == {"plan", "insert"}
    assert {r["geometry"] for r in a} == set(campaign.geometries())
    modes = {r["mode"] for r in a}
    assert "auto" in modes and len(modes & set(kin.MODES)) >= 4
    # mostly inside the workspace, some outside or near its boundary
    robots = campaign.geometries()
    starts = [(robots[r["geometry"]], r["start_deg"]) for r in a if r["kind"] == "plan"]
    m = np.array([np.min(kin.reach_margins(rb, (p[0], p[1], np.radians(p[2])))) for rb, p in starts])
    assert np.mean(m > 5.0) > 0.6 and np.any(m < 5.0)


def test_reduced_campaign(campaign: ModuleType) -> None:
    s = campaign.run_campaign(200, seed=1, workers=2, timeout_s=60.0)
    t = s["total"]
    assert t["requests"] == 200
    problems = "\n".join(f"{p['status']} #{p['id']}: {p['reason']} {p.get('request')}" for p in s["problems"])
    assert t["failed_verification"] == 0, problems
    assert t["crashes"] == 0, problems
    assert t["timeouts"] == 0, problems
    assert t["planned"] > 0 and t["refused"] > 0
    assert t["planned"] + t["refused"] == 200
    assert s["kind"]["insert"]["planned"] > 0 and s["kind"]["plan"]["planned"] > 0
    for g, b in s["geometry"].items():
        assert b["planned"] > 0, g


def test_checks_catch_a_bad_trajectory(campaign: ModuleType) -> None:
    """The campaign's own check fails a trajectory that does not end at the requested goal
    (so a 0 in the failure count means something)."""
    from needleplan import plan

    robot = campaign.robots()["seed"]
    req = {"kind": "plan", "start_deg": [0.0, 0.0, 0.0], "goal_deg": [20.0, 10.0, 5.0], "mode": "auto",
           "id": 0, "geometry": "seed"}
    res = plan(robot, (0.0, 0.0, 0.0), (20.0, 10.0, np.radians(5.0)))
    assert campaign._check_plan(robot, req, res) == []
    wrong = dict(req, goal_deg=[20.0, 10.5, 5.0])
    assert any("goal" in p for p in campaign._check_plan(robot, wrong, res))


def test_timeout_kills_a_hanging_request(campaign: ModuleType, monkeypatch: pytest.MonkeyPatch) -> None:
    """A request that hangs is reported as a timeout and the pool carries on."""
    import time

    real = campaign.run_request

    def slow(req: dict) -> dict:
        if req["id"] == 1:
            time.sleep(600)
        return real(req)

    monkeypatch.setattr(campaign, "run_request", slow)
    monkeypatch.setattr(campaign, "_warm_up", lambda: None)
    reqs = campaign.make_requests(4, seed=0)
    out = campaign.run_pool(reqs, workers=2, timeout_s=20.0)
    assert [r["id"] for r in out] == [0, 1, 2, 3]
    assert out[1]["status"] == "timeout"
    assert all(r["status"] in ("planned", "refused") for k, r in enumerate(out) if k != 1)


# Two micrometre-scale moves the 10,000-request campaign once returned with a jerk between
# two 1 kHz samples 0.2 % over its limit: the minimum-time law's pieces were shorter than a
# sampling interval, so the check at the samples missed the one in between (it now also
# checks every piece's ends and middle).
SHORT_PIECES = [
    {"kind": "plan", "start_deg": [-109.83950093303895, 17.687656793765637, -20.603362866139804],
     "goal_deg": [-109.83851982037673, 17.687656793765637, -20.603362866139804], "mode": "auto", "id": 1931,
     "geometry": "irregular"},
    {"kind": "plan", "start_deg": [-147.37815888244094, -120.5227019587381, -6.209671742041422],
     "goal_deg": [-147.37822616756517, -120.5227019587381, -6.209671742041422], "mode": "auto", "id": 7809,
     "geometry": "long_distal"},
]


# A move of the coursework report-1 campaign whose sectioned law reached 1440 deg/s^3 (limit 1200) for
# half a millisecond between a ruckig phase boundary and a knot of the path, both between
# two 1 kHz samples; the verifier saw the mean jerk, 1220 deg/s^3. The check now also looks
# at every piece's ends and middle and at both sides of every knot.
KNOT_BETWEEN_SAMPLES = [
    {"kind": "plan", "start_deg": [-107.41572295982711, -14.921697889114501, 25.4943657759337],
     "goal_deg": [4.545816319477571, 52.040449755619115, 9.74112894972589], "mode": "--+", "id": 307,
     "geometry": "irregular"},
]


@pytest.mark.parametrize("request_", SHORT_PIECES + KNOT_BETWEEN_SAMPLES, ids=lambda r: f"#{r['id']}")
def test_moves_with_excesses_between_two_samples_verify(campaign: ModuleType, request_: dict[str, object]) -> None:
    out = campaign.run_request(request_)
    assert out["status"] == "planned", out.get("reason")
