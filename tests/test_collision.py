"""The collision model (needleplan.collision): plane geometry against brute force, polygons,
the robot's parts, the NLP's slots (one formula for numpy and CasADi) and the certified
check of a path between its samples."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as MplPath

import needleplan as npl
from needleplan import collision as col
from needleplan import kinematics as kin
from needleplan.collision.formulas import SLOT_WIDTH, slot_residual
from needleplan.collision.geometry import convex_distance
from needleplan.collision.parts import HOLDER, PLATFORM, SHAFT, part_cores, part_speeds
from needleplan.collision.slots import slot_table
from needleplan.errors import InputError
from needleplan.path import Path
from needleplan.planning.path_nlp import NLPSize, get_nlp
from needleplan.robot import Robot


# ---------------------------------------------------------------------------------------
# independent plane geometry (brute force, written here)
# ---------------------------------------------------------------------------------------
def _seg_point(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    t = 0.0 if d @ d == 0 else min(max(float((p - a) @ d / (d @ d)), 0.0), 1.0)
    return float(np.linalg.norm(p - a - t * d))


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull, counter-clockwise (monotone chain)."""
    pts = sorted(map(tuple, points))

    def turn(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    for p in pts:
        while len(lower) >= 2 and turn(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple] = []
    for p in reversed(pts):
        while len(upper) >= 2 and turn(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def _densify(v: np.ndarray, n: int = 200) -> np.ndarray:
    """Points along the closed outline of a core (its vertices included)."""
    out = [v]
    for k in range(v.shape[0]):
        a, b = v[k], v[(k + 1) % v.shape[0]]
        s = np.linspace(0, 1, n)[:, None]
        out.append(a + s * (b - a))
    return np.concatenate(out)


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _edges_meet(a: np.ndarray, b: np.ndarray) -> bool:
    """Some edge of core a properly crosses some edge of core b (orientation tests)."""
    for i in range(a.shape[0]):
        p, q = a[i], a[(i + 1) % a.shape[0]]
        for j in range(b.shape[0]):
            r, t = b[j], b[(j + 1) % b.shape[0]]
            if _cross2(q - p, r - p) * _cross2(q - p, t - p) < 0 and _cross2(t - r, p - r) * _cross2(t - r, q - r) < 0:
                return True
    return False


def _brute_sd(a: np.ndarray, b: np.ndarray) -> tuple[float, bool]:
    """Distance of two convex cores by dense outlines, and whether they overlap (a point of one
    strictly inside the other, by matplotlib's point-in-polygon, or edges that cross)."""
    pa, pb = _densify(a), _densify(b)
    d = float(np.min(np.linalg.norm(pa[:, None] - pb[None], axis=-1)))
    inside = _edges_meet(a, b)
    if a.shape[0] >= 3 and abs(_cross2(a[1] - a[0], a[2] - a[0])) > 1e-9:
        inside |= bool(MplPath(a).contains_points(pb).any())
    if b.shape[0] >= 3 and abs(_cross2(b[1] - b[0], b[2] - b[0])) > 1e-9:
        inside |= bool(MplPath(b).contains_points(pa).any())
    return d, inside


def _area(v: np.ndarray) -> float:
    return 0.5 * float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))


points = st.tuples(st.floats(-50, 50), st.floats(-50, 50))


@settings(max_examples=150, deadline=None)
@given(a=st.lists(points, min_size=1, max_size=3), b=st.lists(points, min_size=3, max_size=7),
       shift=points)
def test_convex_distance_against_brute_force(a: list, b: list, shift: tuple[float, float]) -> None:
    av = np.array(a, dtype=float)
    if av.shape[0] == 3:
        av = _hull(av) if abs(_cross2(av[1] - av[0], av[2] - av[0])) > 1.0 else av[:2]
    bv = _hull(np.array(b, dtype=float) + np.array(shift))
    if bv.shape[0] < 3 or _area(bv) < 1.0:
        return
    pad = np.concatenate([av, np.repeat(av[-1:], 3 - av.shape[0], axis=0)]) if av.shape[0] < 3 else av
    sd, pa, pb, n = convex_distance(pad[None], bv[None])
    sd = float(sd[0])
    d, overlap = _brute_sd(av, bv)
    if sd > 1e-6:
        assert not overlap
        assert sd <= d + 1e-9 and sd >= d - 0.5           # the dense outlines are 1/200 of an edge apart
        assert math.isclose(float(np.linalg.norm(pa[0] - pb[0])), sd, abs_tol=1e-9)
    elif sd < -1e-6:
        assert overlap
        # moving A by the depth along the normal just separates them (the smallest translation)
        moved = pad + (-sd + 1e-6) * n[0]
        assert float(convex_distance(moved[None], bv[None])[0][0]) >= -1e-9
        short = pad + max(-sd - 1e-3, 0.0) * n[0]
        assert float(convex_distance(short[None], bv[None])[0][0]) <= 1e-9


def test_lower_bounds_never_exceed_the_distance() -> None:
    rng = np.random.default_rng(3)
    body = npl.Polygon(((-70, -250), (70, -250), (160, -300), (0, -470), (-160, -300)))
    scene = col.Scene(body, (npl.KeepOut((0, -300), 4), npl.Polygon(((-75, -262), (-45, -262), (-40, -300)))))
    pcs = scene.pieces
    p = rng.uniform(-300, 300, (3000, 2))
    exact = convex_distance(np.repeat(p[:, None, None, :], 3, axis=2), pcs.vertices[None])[0]
    assert np.all(pcs.lower_distance(p) <= exact + 1e-9)


# ---------------------------------------------------------------------------------------
# polygons
# ---------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(radii=st.lists(st.floats(5, 60), min_size=3, max_size=14), cw=st.booleans())
def test_star_polygons_cut_into_convex_pieces_that_cover_them(radii: list[float], cw: bool) -> None:
    n = len(radii)
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.stack([np.array(radii) * np.cos(ang), np.array(radii) * np.sin(ang)], axis=-1)
    if cw:
        pts = pts[::-1]
    poly = npl.Polygon(tuple(map(tuple, pts)))
    assert poly.area_mm2 > 0                                  # stored counter-clockwise
    area = sum(npl.Polygon(tuple(map(tuple, q))).area_mm2 for q in poly.pieces)
    assert math.isclose(area, poly.area_mm2, rel_tol=1e-9)
    for q in poly.pieces:
        e = np.roll(q, -1, axis=0) - q
        assert all(_cross2(e[k], e[(k + 1) % e.shape[0]]) >= -1e-9 for k in range(e.shape[0]))
    probe = np.random.default_rng(n).uniform(-70, 70, (500, 2))
    ref = MplPath(poly.xy).contains_points(probe)
    far = poly.boundary_distance(probe) > 1e-6
    assert np.array_equal(poly.contains(probe)[far], ref[far])


@pytest.mark.parametrize("pts, text", [
    (((0, 0), (10, 0)), "3 to 200 points"),
    (((0, 0), (10, 0), (0, 10), (10, 10)), "crosses itself"),
    (((0, 0), (10, 0), (10, 0), (0, 10)), "coincide"),
    (((0, 0), (10, 0), (20, 0)), "crosses itself|zero area"),
    (((0, 0), (10, math.nan), (0, 10)), "finite"),
])
def test_bad_polygons_are_input_errors(pts: tuple, text: str) -> None:
    with pytest.raises(InputError, match=text):
        npl.Polygon(pts)


def test_keep_outs_from_plain_values() -> None:
    ko = col.as_keep_outs([(1, 2, 3), [(0, 0), (4, 0), (0, 4)], npl.KeepOut((5, 5), 1)])
    assert isinstance(ko[0], npl.KeepOut) and ko[0].radius_mm == 3.0
    assert isinstance(ko[1], npl.Polygon) and isinstance(ko[2], npl.KeepOut)
    with pytest.raises(InputError):
        col.as_keep_outs([(1, 2)])


# ---------------------------------------------------------------------------------------
# the robot's parts
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def needle_robot() -> Robot:
    return Robot.from_toml(__import__("pathlib").Path(__file__).resolve().parents[1] / "examples" / "data"
                           / "needle_robot.toml")


def test_part_cores_follow_the_kinematics(needle_robot: Robot) -> None:
    r = needle_robot
    q = np.array([[0.0, -40.0, 0.2], [20.0, -70.0, -0.1]])
    c = part_cores(r, q, "+-+")
    theta = kin.joint_angles(r, q, "+-+")
    for i in range(3):
        m = r.base_xy[i] + r.l1[i] * np.stack([np.cos(theta[:, i]), np.sin(theta[:, i])], -1)
        assert np.allclose(c[:, i, 1], m) and np.allclose(c[:, i, 0], r.base_xy[i])
        assert np.allclose(np.linalg.norm(c[:, 3 + i, 1] - c[:, 3 + i, 0], axis=-1), r.l2[i])
    tip = c[:, SHAFT, 1]
    assert np.allclose(np.linalg.norm(tip - c[:, HOLDER, 0], axis=-1), r.needle.shaft_length_mm)
    assert np.allclose(tip, npl.needle.tip_position(r, q))
    tri = c[:, PLATFORM]
    assert all(_cross2(t[1] - t[0], t[2] - t[0]) > 0 for t in tri)      # counter-clockwise


def test_part_speed_bounds_hold(needle_robot: Robot) -> None:
    """No point of any part moves faster than part_speeds says (per unit of the path)."""
    r = needle_robot
    rng = np.random.default_rng(5)
    for _ in range(5):
        ctrl = np.array([0.0, -40.0, 0.0]) + rng.uniform([-30, -30, -0.3], [30, 30, 0.3], (6, 3))
        path = Path(ctrl)
        u = np.linspace(0, path.spans, 20001)
        q = path.evaluate(u)
        if np.min(kin.reach_margins(r, q)) < r.planning.reach_margin_mm:
            continue
        c = part_cores(r, q, "+-+")
        du = u[1] - u[0]
        seen = np.max(np.linalg.norm(np.diff(c, axis=0), axis=-1), axis=(0, 2)) / du      # (9,)
        bound = part_speeds(r, *path.derivative_bounds(r.platform_rho_mm))
        assert np.all(seen <= bound * (1 + 1e-6) + 1e-9), (seen, bound)


# ---------------------------------------------------------------------------------------
# the NLP's slots: one formula, conservative lines
# ---------------------------------------------------------------------------------------
SCENE = col.Scene(npl.Polygon(((-70, -250), (70, -250), (160, -300), (0, -470), (-160, -300))),
                  (npl.KeepOut((40, -200), 6), npl.Polygon(((-75, -262), (-45, -262), (-40, -300)))))


def test_the_nlps_slot_rows_are_the_numpy_formula(needle_robot: Robot) -> None:
    r = needle_robot
    size = NLPSize()
    nlp = get_nlp(r, size, 12)
    start, goal = np.array([0.0, 0.0, 0.0]), np.array([10.0, -30.0, 0.15])
    ctrl = np.linspace(start, goal, size.n_ctrl) + np.array([[0.0, 0.0, 0.0]] + [[5.0, -3.0, 0.02]] * 8 + [[0, 0, 0]])
    u = size.collocation_u()
    q = Path(ctrl).evaluate(u)
    params, lower = slot_table(r, SCENE, q, "+-+", "approach", np.zeros(u.size), slots=12, near_mm=500.0)
    assert np.isfinite(lower).sum() > 20
    g, _ = nlp.evaluate(ctrl, start, goal, kin.parse_mode("+-+"), -1.0, None, slot_params=params.ravel())
    rows = g[-u.size * 12:].reshape(u.size, 12)
    theta = kin.joint_angles(r, q, "+-+")
    m = kin.elbow_points(r, theta)
    elbows = [(m[:, i, 0][:, None], m[:, i, 1][:, None]) for i in range(3)]
    c, s = np.cos(q[:, 2])[:, None], np.sin(q[:, 2])[:, None]
    ref = slot_residual([params[..., k] for k in range(SLOT_WIDTH)], elbows, q[:, 0, None], q[:, 1, None], c, s)
    assert np.allclose(rows, ref, atol=1e-7)


def _residuals(robot: Robot, params: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Every slot's residual (numpy side of the shared formula) at poses q (K, 3): (K, S)."""
    theta = kin.joint_angles(robot, q, "+-+")
    m = kin.elbow_points(robot, theta)
    elbows = [(m[:, i, 0][:, None], m[:, i, 1][:, None]) for i in range(3)]
    c, s = np.cos(q[:, 2])[:, None], np.sin(q[:, 2])[:, None]
    return slot_residual([params[None, :, k] for k in range(SLOT_WIDTH)], elbows, q[:, 0, None], q[:, 1, None], c, s)


def test_slots_are_a_safe_form_of_the_rules(needle_robot: Robot) -> None:
    """Poses near a clear one that keep every slot (chosen there for every pair) keep every rule."""
    r = needle_robot
    rng = np.random.default_rng(11)
    base = np.array([0.0, -40.0, 0.0]) + rng.uniform([-40, -40, -0.3], [40, 40, 0.3], (60, 3))
    base = base[np.min(kin.reach_margins(r, base), axis=1) > 5]
    base = base[np.min(col.pose_margins(r, SCENE, base, "+-+", "approach"), axis=(1, 2)) > 0]
    assert base.shape[0] >= 10
    kept = 0
    for q0 in base[:10]:
        params, lower = slot_table(r, SCENE, q0[None], "+-+", "approach", np.zeros(1), slots=120, near_mm=1e4)
        near = q0 + rng.normal(0.0, [8.0, 8.0, 0.05], (300, 3))
        near = near[np.min(kin.reach_margins(r, near), axis=1) > 5]
        ok = np.all(_residuals(r, params[0], near) >= lower[0][None] - 1e-12, axis=1)
        kept += int(ok.sum())
        if ok.any():
            assert np.min(col.pose_margins(r, SCENE, near[ok], "+-+", "approach")) >= -1e-9
    assert kept > 100


# ---------------------------------------------------------------------------------------
# the certified path check
# ---------------------------------------------------------------------------------------
def _dense_min(robot: Robot, scene: col.Scene, path: Path, mode: str, n: int = 20001) -> float:
    u = np.linspace(0, path.spans, n)
    return float(np.nanmin(col.pose_margins(robot, scene, path.evaluate(u), mode, "approach")))


@settings(max_examples=25, deadline=None)
@given(cx=st.floats(-60, 60), cy=st.floats(-90, 40), r=st.floats(1, 15), bend=st.floats(-40, 40))
def test_certified_check_agrees_with_a_dense_scan(cx: float, cy: float, r: float, bend: float) -> None:
    """Whenever a dense scan finds a part in the keep-out, the check says so; whenever the check
    passes, no point of the path breaks a rule (the check bounds what happens between its samples)."""
    robot = Robot.from_toml(__import__("pathlib").Path(__file__).resolve().parents[1] / "examples" / "data"
                            / "needle_robot.toml")
    scene = col.Scene(None, (npl.KeepOut((cx, cy), r),))
    a, b = np.array([-40.0, -20.0, 0.1]), np.array([40.0, -50.0, -0.1])
    mid = (a + b) / 2 + np.array([0.0, bend, 0.0])
    path = Path(np.array([a, (a + mid) / 2, mid, (mid + b) / 2, b]))
    if np.min(kin.reach_margins(robot, path.evaluate(np.linspace(0, path.spans, 2001)))) < 5.5:
        return
    chk = col.certify_path(robot, scene, path, "+-+", "approach")
    dense = _dense_min(robot, scene, path, "+-+")
    if dense < -1e-9:
        assert not chk.ok
    if chk.ok:
        assert dense >= -1e-9


def test_a_plan_with_obstacles_goes_around_them(needle_robot: Robot) -> None:
    """A keep-out across the needle's sweep: the straight line cannot pass (the slots push the
    shaft sideways at every point), a path bent around it (a detour guess) can; the result keeps
    every rule at every point (a dense scan, the independent check)."""
    from needleplan.collision.detours import detour_guesses
    from needleplan.needle.stages import plan_around
    from needleplan.planning import get_planner
    from needleplan.verification.scene_checks import check_scene

    r = needle_robot
    start, goal = np.array([-40.0, -20.0, 0.0]), np.array([40.0, -20.0, 0.0])
    # a keep-out on the tip's straight way (215 mm below the platform centre)
    scene = col.Scene(None, (npl.KeepOut((0.0, -235.0), 8.0),))
    rules = col.SceneRules(scene)
    straight = Path(np.linspace(start, goal, 4))
    assert not col.certify_path(r, scene, straight, "+-+", "approach").ok
    guesses = detour_guesses(r, scene, start, goal, "+-+", NLPSize().n_ctrl)
    assert guesses and _dense_min(r, scene, Path(guesses[0]), "+-+", 2001) > _dense_min(r, scene, straight, "+-+", 2001)
    res = plan_around(get_planner(r), start, goal, "+-+", None, rules)
    assert _dense_min(r, scene, res.path, "+-+", 50001) >= -0.01
    s = res.sample_rate(2000.0)
    assert np.min(col.pose_margins(r, scene, s.poses, "+-+", "approach")) >= -0.01
    assert check_scene(r, s, scene) == []


def test_ends_inside_an_obstacle_are_refused(needle_robot: Robot) -> None:
    scene = col.Scene(None, (npl.KeepOut((0.0, -215.0), 8.0),))          # on the tip at the start
    with pytest.raises(npl.CollisionError, match="start: the needle shaft"):
        npl.plan(needle_robot, npl.Pose(0.0, 0.0, 0.0), npl.Pose(40.0, -20.0, 0.0), "+-+",
                 obstacles=col.SceneRules(scene))
