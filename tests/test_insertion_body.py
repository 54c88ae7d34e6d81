"""Insertions into a body with keep-outs (issue 13): the rules of every phase, checked here
with an independent computation (matplotlib's point-in-polygon and dense points along the
robot's shapes), the entry on the skin, dwell and phase times, the refusals (which part, by
how much, in which modes every part stays out) and the verifier's own checks."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

import needleplan as npl
from needleplan import kinematics as kin
from needleplan.errors import CollisionError, InputError, InsertionError
from needleplan.robot import Robot
from needleplan.samples import Samples
from needleplan.verification.scene_checks import check_scene

REPO = Path(__file__).resolve().parents[1]
BODY = ((-70, -250), (70, -250), (120, -265), (160, -300), (170, -350), (150, -410), (90, -455), (0, -470),
        (-90, -455), (-150, -410), (-170, -350), (-160, -300), (-120, -265))
URETHRA = (0.0, -300.0, 4.0)
ARCH = ((-75, -262), (-45, -262), (-40, -300), (-70, -310))
AVOID = [URETHRA, ARCH]
TARGET = (20.0, -285.0)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.from_toml(REPO / "examples" / "data" / "needle_robot.toml")


@pytest.fixture(scope="module")
def task(robot: Robot) -> npl.InsertionResult:
    return npl.plan_insertion(robot, TARGET, body=BODY, avoid=AVOID, retract=True, dwell_s=1.5)


# ---------------------------------------------------------------------------------------
# an independent check of the rules on samples
# ---------------------------------------------------------------------------------------
def _to_polygon(points: np.ndarray, poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points (N, 2) from a polygon's outline and whether they are inside it."""
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("nkd,kd->nk", points[:, None] - a[None], d) / np.sum(d * d, axis=1), 0, 1)
    near = a[None] + t[..., None] * d[None]
    dist = np.min(np.linalg.norm(points[:, None] - near, axis=-1), axis=1)
    return dist, MplPath(poly).contains_points(points)


def _shapes(robot: Robot, s: Samples, n: int = 12) -> dict[str, tuple[np.ndarray, float]]:
    """Points along every part at every sample, with the part's radius: from the samples' own
    joint angles (elbows) and poses."""
    q, th = s.poses, s.theta_rad
    c, sn = np.cos(q[:, 2]), np.sin(q[:, 2])

    def fixed(b: tuple[float, float]) -> np.ndarray:
        return np.stack([q[:, 0] + c * b[0] - sn * b[1], q[:, 1] + sn * b[0] + c * b[1]], -1)

    f = np.linspace(0, 1, n)[None, :, None]
    out = {}
    for i in range(3):
        base = robot.base_xy[i]
        elbow = base + robot.l1[i] * np.stack([np.cos(th[:, i]), np.sin(th[:, i])], -1)
        plat = fixed(tuple(robot.platform_xy[i]))
        out[f"proximal {i + 1}"] = ((base + f * (elbow[:, None] - base)).reshape(-1, 2), robot.collision.link_radius_mm)
        out[f"distal {i + 1}"] = ((elbow[:, None] + f * (plat - elbow)[:, None]).reshape(-1, 2),
                                  robot.collision.link_radius_mm)
    p = np.stack([fixed(tuple(robot.platform_xy[i])) for i in range(3)], 1)
    edges = [(p[:, k, None] + f * (p[:, (k + 1) % 3] - p[:, k])[:, None]).reshape(-1, 2) for k in range(3)]
    out["platform"] = (np.concatenate(edges), 0.0)
    out["holder"] = (fixed(robot.needle.holder_mm), robot.needle.holder_clearance_mm)
    return out


def _body_margin(robot: Robot, s: Samples, poly: np.ndarray) -> float:
    """Smallest (distance - radius) of any part's points from a polygon (negative inside)."""
    worst = math.inf
    for pts, r in _shapes(robot, s).values():
        d, inside = _to_polygon(pts, poly)
        worst = min(worst, float(np.min(np.where(inside, -d, d) - r)))
    return worst


def test_every_part_stays_out_and_the_needle_enters_only_at_the_entry(robot: Robot,
                                                                      task: npl.InsertionResult) -> None:
    s = task.samples(500.0)
    body = np.array(BODY, dtype=float)
    # the dense points of every part stay out of the body (their discs included) ...
    assert _body_margin(robot, s, body) >= -1e-6
    # ... and out of the keep-out polygon, and the needle keeps its clearance from both keep-outs
    assert _body_margin(robot, s, np.array(ARCH, dtype=float)) >= -1e-6
    tip = np.column_stack([s.extra["tip_x_mm"], s.extra["tip_y_mm"]])
    holder = tip - robot.needle.shaft_length_mm * np.column_stack([np.cos(np.radians(s.extra["needle_deg"])),
                                                                   np.sin(np.radians(s.extra["needle_deg"]))])
    shaft = (holder[:, None] + np.linspace(0, 1, 300)[None, :, None] * (tip - holder)[:, None]).reshape(-1, 2)
    d_ure = np.linalg.norm(shaft - URETHRA[:2], axis=1) - URETHRA[2]
    assert np.min(d_ure) >= 2.0 - 1e-6
    d, inside = _to_polygon(shaft, np.array(ARCH, dtype=float))
    assert np.min(np.where(inside, -d, d)) >= 2.0 - 1e-3          # 300 points along 150 mm: 0.5 mm apart
    # during the approach the tip is outside the body; on the line the shaft is inside only beyond E
    app = s.extra["phase"] == "approach"
    assert not MplPath(body).contains_points(tip[app]).any()
    e, dvec = task.entry_mm, task.direction
    along = (shaft.reshape(len(s), 300, 2) - e) @ dvec                  # depth of each shaft point
    ins = MplPath(body).contains_points(shaft).reshape(len(s), 300)
    assert not np.any(ins & (along < -1e-3))                           # nothing of it inside before E
    assert np.all(ins[~app] | (along[~app] <= 1e-3) | (along[~app] > task.depth_mm + 1e-6))


def test_entry_on_the_outline_phases_and_dwell(task: npl.InsertionResult) -> None:
    body = npl.Polygon(BODY)
    assert float(body.boundary_distance(task.entry_mm)) < 1e-9
    assert task.entry_choice.skin is not None and task.entry_choice.skin.closed
    times = task.phase_times_s
    assert list(times) == ["approach", "insert", "dwell", "retract"]
    assert times["dwell"][1] - times["dwell"][0] == pytest.approx(1.5)
    assert [a for a, _ in times.values()][1:] == [b for _, b in times.values()][:-1]
    assert times["retract"][1] == pytest.approx(task.duration_s)
    s = task.samples(200.0)
    k = np.flatnonzero(s.extra["phase"] == "dwell")
    assert np.max(np.abs(s.dtheta_rad_s[k])) == 0.0 and np.allclose(s.poses[k], task.final_pose.as_array())
    assert task.closest is not None and task.closest.margin_mm >= 0
    assert task.rule_margins_mm.shape == (9, 3) and np.min(task.rule_margins_mm) >= -0.01
    # the shaft's smallest distance from a keep-out, measured independently on the line
    assert task.min_clearance_mm >= 2.0


def test_the_verifier_catches_broken_rules(robot: Robot, task: npl.InsertionResult) -> None:
    s = task.samples(100.0)
    scene = task.scene
    assert check_scene(robot, s, scene, task.entry_mm) == []
    # the same samples 40 mm lower: the needle enters during the approach, parts touch the body
    low = Samples(s.t_s, s.poses + np.array([0.0, -40.0, 0.0]), kin.joint_angles(robot, s.poses + [0, -40, 0],
                                                                                 task.mode), extra=dict(s.extra))
    found = {v.constraint for v in check_scene(robot, low, scene, task.entry_mm)}
    assert {"skin"} <= found
    # the needle across the skin away from the entry (the line shifted 15 mm sideways)
    side = Samples(s.t_s, s.poses + np.array([15.0, 0.0, 0.0]), kin.joint_angles(robot, s.poses + [15, 0, 0],
                                                                                 task.mode), extra=dict(s.extra))
    msgs = [v.message for v in check_scene(robot, side, scene, task.entry_mm)]
    assert any("away from the entry point" in m for m in msgs)
    # a keep-out on the shaft's way
    mid = task.entry_mm + 0.5 * task.depth_mm * task.direction
    blocked = npl.Scene(scene.body, (npl.KeepOut((float(mid[0]), float(mid[1])), 3.0),))
    assert any(v.constraint == "keep_out" for v in check_scene(robot, s, blocked, task.entry_mm))


def test_a_given_entry_is_moved_onto_the_skin_or_refused(robot: Robot) -> None:
    r = npl.plan_insertion(robot, TARGET, entry=(13.0, -250.3), body=BODY, avoid=AVOID)
    assert np.allclose(r.entry_mm, (13.0, -250.0))
    with pytest.raises(InputError, match=r"0\.70 mm outside the body's boundary"):
        npl.plan_insertion(robot, TARGET, entry=(13.0, -249.3), body=BODY)
    with pytest.raises(InputError, match="does not run along the body's boundary"):
        npl.plan_insertion(robot, TARGET, entry_segment=((-60, -250), (60, -240)), body=BODY)
    r = npl.plan_insertion(robot, TARGET, entry_segment=((-60, -250.2), (60, -250.2)), body=BODY, avoid=AVOID)
    assert r.entry_mm[1] == pytest.approx(-250.0) and -60 <= r.entry_mm[0] <= 60


def test_refusals_name_the_part_the_amount_and_the_modes(robot: Robot) -> None:
    with pytest.raises(CollisionError) as exc:
        npl.plan_insertion(robot, (-30.0, -330.0), body=BODY, avoid=AVOID, mode="+++")
    msg = str(exc.value)
    assert "leg 2 elbow (its links of radius 12 mm) enters the body by" in msg and "working mode +++" in msg
    assert "working modes in which every part stays out: +-+" in msg
    v = exc.value.violations[0]
    assert v.constraint == "collision" and v.leg == 2 and v.amount > 0
    # that mode really keeps every part out along that line
    ok = npl.plan_insertion(robot, (-30.0, -330.0), body=BODY, avoid=AVOID, mode="+-+")
    assert _body_margin(robot, ok.samples(200.0), np.array(BODY, dtype=float)) >= -1e-6


def test_the_holder_limits_the_depth(robot: Robot) -> None:
    short = Robot.from_dict({**robot.to_dict(), "needle": {**robot.to_dict()["needle"], "length_mm": 40.0}})
    with pytest.raises(CollisionError, match="the needle holder would come within") as exc:
        npl.plan_insertion(short, (0.0, -285.0), entry=(0.0, -250.0), body=BODY)
    assert "cannot reach 35.00 mm deep" in str(exc.value) and "length_mm" in str(exc.value)
    # 25 mm deep fits (40 - 10 = 30 mm straight in)
    r = npl.plan_insertion(short, (0.0, -275.0), entry=(0.0, -250.0), body=BODY)
    assert r.depth_mm == pytest.approx(25.0)


def test_the_needle_may_not_leave_the_body(robot: Robot) -> None:
    # a body with a slit from its left side to x = 0 between y = -270 and -275: a vertical needle
    # at x = -20 would leave the body through the slit and enter it again
    slit = ((-70, -250), (-120, -270), (0, -270), (0, -275), (-125, -275), (-160, -300), (0, -470), (160, -300),
            (70, -250))
    with pytest.raises(CollisionError, match=r"would leave the body on its way to the target \(5\.00 mm"):
        npl.plan_insertion(robot, (-20.0, -290.0), entry=(-20.0, -250.0), body=slit)


def test_every_entry_blocked_by_a_keep_out(robot: Robot) -> None:
    wall = ((-80, -262), (80, -262), (80, -266), (-80, -266))
    with pytest.raises(InsertionError, match="every entry is blocked by a keep-out") as exc:
        npl.plan_insertion(robot, TARGET, body=BODY, avoid=[wall], entry_segment=((-60, -250), (60, -250)))
    assert "keep-out polygon 1" in str(exc.value)


def test_no_approach_starts_with_the_needle_in_the_body(robot: Robot) -> None:
    with pytest.raises(CollisionError, match=r"at the start pose \(0, -60, 0 deg\) the needle shaft enters the body by "
                                             r"25\.00 mm"):
        npl.plan_insertion(robot, TARGET, body=BODY, start=(0.0, -60.0, 0.0))


def test_auto_chooses_among_modes_where_every_rule_holds(robot: Robot) -> None:
    r = npl.plan_insertion(robot, (-30.0, -330.0), body=BODY, avoid=AVOID, mode="auto")
    assert r.mode != "+++" and not r.verification.violations
    assert check_scene(robot, r.samples(300.0), r.scene, r.entry_mm) == []
