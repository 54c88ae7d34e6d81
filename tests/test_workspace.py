"""Workspace maps (needleplan.workspace) and their figures (needleplan.plots.workspace).

Reference values come from independent computations: kinematics.ik on the flattened grid,
a per-point loop in the coursework report's style, kinematics.type2_index at sampled cells, and the
symmetries of the coursework robot (mirror in x with phi -> -phi; 3-fold rotation).
"""

from __future__ import annotations

import math

import matplotlib
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

matplotlib.use("Agg")

import needleplan as npl  # noqa: E402
from needleplan import kinematics as kin  # noqa: E402
from needleplan.errors import InputError  # noqa: E402
from needleplan.plots import workspace as pw  # noqa: E402
from needleplan.workspace_analysis import (  # noqa: E402
    MAX_CELLS,
    SEED_GRID_MM,
    WorkspaceResult,
    inclusive_range,
    orientation_workspace,
    summary,
    workspace,
)

SEED = npl.Robot.default()
COARSE = (-180.0, 180.0, 4.0)          # 91 x 91 cells: fast, still resolves the shape
RNG = np.random.default_rng(20240603)


def odd_robot() -> npl.Robot:
    """Per-leg link lengths and an irregular layout: exercises the general code path."""
    return npl.Robot(
        base_points_mm=((240.0, -160.0), (-260.0, -130.0), (10.0, 280.0)),
        platform_points_mm=((110.0, -70.0), (-115.0, -60.0), (0.0, 125.0)),
        proximal_mm=(170.0, 160.0, 180.0),
        distal_mm=(130.0, 140.0, 120.0),
    )


def paired_robot() -> npl.Robot:
    """Legs 1 and 3 alike, leg 2 not: the margin field groups legs of equal link lengths."""
    return npl.Robot(
        base_points_mm=((240.0, -160.0), (-260.0, -130.0), (10.0, 280.0)),
        platform_points_mm=((110.0, -70.0), (-115.0, -60.0), (0.0, 125.0)),
        proximal_mm=(170.0, 160.0, 170.0),
        distal_mm=(130.0, 140.0, 130.0),
    )


def flat_poses(res: WorkspaceResult, k: int) -> np.ndarray:
    """Poses of every cell of orientation k, shape (ny, nx, 3)."""
    xx, yy = np.meshgrid(res.x_mm, res.y_mm)
    return np.stack([xx, yy, np.full_like(xx, res.phi_rad[k])], axis=-1)


# ---------------------------------------------------------------------------------------
# areas
# ---------------------------------------------------------------------------------------
def test_seed_area_at_phi0_on_seed_grid() -> None:
    res = workspace(SEED)
    assert res.reachable.shape == (1, 361, 361)
    assert res.x_mm[0] == -180 and res.x_mm[-1] == 180 and res.step_mm == 1.0
    assert res.area_mm2[0] == pytest.approx(64_800, rel=0.01)
    assert res.area_mm2[0] == 64_782                       # regression: this grid, strict bounds
    assert res.total_area_mm2 == res.area_mm2[0]


@pytest.mark.parametrize("robot", [SEED, odd_robot()], ids=["seed", "odd"])
def test_area_equals_count_of_ik_on_flattened_grid(robot: npl.Robot) -> None:
    phis = np.radians([-40.0, -5.0, 0.0, 12.5, 33.0])
    res = workspace(robot, phis, grid=(-200, 200, 2.5))
    union = np.zeros(res.reachable.shape[1:], dtype=bool)
    for k in range(phis.size):
        ok = kin.ik(robot, flat_poses(res, k)).all_reachable
        np.testing.assert_array_equal(res.reachable[k], ok)
        assert res.area_mm2[k] == np.count_nonzero(ok) * 2.5 ** 2
        union |= ok
    assert res.total_area_mm2 == np.count_nonzero(union) * 2.5 ** 2


def _seed_ik_state(tx: float, ty: float, l1: float, l2: float) -> int:
    """The coursework report's IK.m reach test."""
    cos_t2 = (tx * tx + ty * ty - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if tx * tx + ty * ty >= (l1 + l2) ** 2 or cos_t2 < -1:
        return 0
    return 1


def test_mask_matches_seed_style_loop_on_coarse_grid() -> None:
    """The coursework report rotates its platform points by angle = 120 i + z (clockwise in z): its z is
    our -phi. On a 10 mm grid no cell lies on a boundary, so the masks agree exactly."""
    z_deg = 10.0
    res = workspace(SEED, math.radians(-z_deg), grid=(-180, 180, 10))
    mask = np.zeros_like(res.reachable[0])
    for ix, x in enumerate(range(-180, 181, 10)):
        for iy, y in enumerate(range(-180, 181, 10)):
            ok = 1
            for i in (1, 2, 3):
                a = math.radians(120 * i)
                bx, by = 290 * math.sin(a), 290 * math.cos(a)
                px = 130 * math.sin(a + math.radians(z_deg)) + x
                py = 130 * math.cos(a + math.radians(z_deg)) + y
                ok &= _seed_ik_state(px - bx, py - by, 170.0, 130.0)
            mask[iy, ix] = bool(ok)
    np.testing.assert_array_equal(res.reachable[0], mask)


def test_area_shrinks_away_from_phi0_and_union_is_larger() -> None:
    res = orientation_workspace(SEED, grid=COARSE)
    assert res.phi_rad.size == 37
    assert np.isclose(res.phi_rad[0], -math.pi / 2) and np.isclose(res.phi_rad[-1], math.pi / 2)
    k0 = int(np.argmin(np.abs(res.phi_rad)))
    assert res.phi_rad[k0] == 0.0
    assert np.argmax(res.area_mm2) == k0
    assert np.all(np.diff(res.area_mm2[k0:]) <= 0) and np.all(np.diff(res.area_mm2[: k0 + 1]) >= 0)
    assert res.total_area_mm2 > res.area_mm2[k0]
    assert res.total_area_mm2 == np.count_nonzero(np.any(res.reachable, axis=0)) * 16.0


# ---------------------------------------------------------------------------------------
# symmetries of the coursework robot
# ---------------------------------------------------------------------------------------
def test_mirror_symmetry_area_phi_equals_area_minus_phi() -> None:
    """Mirroring x -> -x swaps legs 1 and 2 and maps (x, y, phi) to (-x, y, -phi)."""
    phis = np.radians(np.arange(-85.0, 86.0, 5.0))
    res = workspace(SEED, phis, grid=(-180, 180, 1))
    np.testing.assert_array_equal(res.area_mm2, res.area_mm2[::-1])
    mirrored = res.reachable[::-1, :, ::-1]
    clear = np.abs(res.margin_mm) > 1e-9                   # cells not on a boundary
    assert np.array_equal(res.reachable[clear], mirrored[clear])
    np.testing.assert_allclose(res.margin_mm, res.margin_mm[::-1, :, ::-1], atol=1e-9)


def test_three_fold_rotational_symmetry() -> None:
    """Rotating CP by 120 deg about the base centre (same phi) permutes the legs, so the
    margin field is invariant. The margin is 1-Lipschitz in CP, so the grid cell nearest
    to the rotated point differs by at most step/sqrt(2) from the cell's own margin, and a
    cell farther than that inside (outside) maps to a reachable (unreachable) cell."""
    step = 2.0
    res = workspace(SEED, np.radians([0.0, 25.0]), grid=(-180, 180, step))
    xx, yy = np.meshgrid(res.x_mm, res.y_mm)
    tol = step / math.sqrt(2) + 1e-9
    for ang in (120.0, 240.0):
        c, s = math.cos(math.radians(ang)), math.sin(math.radians(ang))
        rx, ry = c * xx - s * yy, s * xx + c * yy
        ix = np.rint((rx - res.x_mm[0]) / step).astype(int)
        iy = np.rint((ry - res.y_mm[0]) / step).astype(int)
        inside = (ix >= 0) & (ix < res.x_mm.size) & (iy >= 0) & (iy < res.y_mm.size)
        for k in range(res.phi_rad.size):
            m = res.margin_mm[k]
            m_rot = m[iy[inside], ix[inside]]
            assert np.max(np.abs(m_rot - m[inside])) <= tol
            deep = m[inside] > tol
            far = m[inside] < -tol
            assert np.all(res.reachable[k][iy[inside], ix[inside]][deep])
            assert not np.any(res.reachable[k][iy[inside], ix[inside]][far])
            assert deep.sum() > 1000                        # the check is not vacuous
        # sector areas: each 120 deg sector holds a third of the workspace
        sector = np.floor(np.mod(np.arctan2(yy, xx) + math.pi / 2, 2 * math.pi) / (2 * math.pi / 3))
        counts = [np.count_nonzero(res.reachable[0] & (sector == j)) for j in range(3)]
        assert max(counts) - min(counts) <= 0.01 * sum(counts)


# ---------------------------------------------------------------------------------------
# fields against direct kinematics
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("robot", [SEED, odd_robot(), paired_robot()], ids=["seed", "odd", "paired"])
def test_margin_field_matches_ik_at_random_cells(robot: npl.Robot) -> None:
    phis = np.radians([-60.0, -7.0, 0.0, 45.0])
    res = workspace(robot, phis, grid=(-190, 190, 1.0))
    k = RNG.integers(0, phis.size, 400)
    j = RNG.integers(0, res.y_mm.size, 400)
    i = RNG.integers(0, res.x_mm.size, 400)
    poses = np.stack([res.x_mm[i], res.y_mm[j], res.phi_rad[k]], axis=-1)
    direct = kin.ik(robot, poses).margin_mm.min(axis=-1)
    np.testing.assert_allclose(res.margin_mm[k, j, i], direct, rtol=0, atol=1e-9)
    assert np.any(direct > 0) and np.any(direct < 0)


@settings(max_examples=25, deadline=None)
@given(x=st.floats(-200, 200), y=st.floats(-200, 200), phi_deg=st.floats(-120, 120),
       step=st.floats(0.5, 40))
def test_margin_at_grid_origin_matches_reach_margins(x: float, y: float, phi_deg: float,
                                                     step: float) -> None:
    """Any grid: the cell at min_mm (both axes) has the margin of kinematics.reach_margins."""
    res = workspace(SEED, math.radians(phi_deg), grid=(x, x + 3 * step, step))
    assert res.x_mm.size == 4 and res.y_mm[0] == x
    direct = kin.reach_margins(SEED, [res.x_mm[2], res.y_mm[1], res.phi_rad[0]]).min()
    assert res.margin_mm[0, 1, 2] == pytest.approx(direct, abs=1e-9)
    assert res.reachable[0, 1, 2] == (direct > 0)


@pytest.mark.parametrize("mode", ["+++", "+-+", "--+", "---"])
def test_type2_field_matches_kinematics_at_random_cells(mode: str) -> None:
    phis = np.radians([-30.0, 0.0, 20.0])
    res = workspace(SEED, phis, grid=(-180, 180, 2.0), mode=mode)
    assert res.type2_index is not None and res.type2_index.shape == res.margin_mm.shape
    kk, jj, ii = np.nonzero(res.reachable)
    pick = RNG.choice(kk.size, 300, replace=False)
    k, j, i = kk[pick], jj[pick], ii[pick]
    poses = np.stack([res.x_mm[i], res.y_mm[j], res.phi_rad[k]], axis=-1)
    np.testing.assert_allclose(res.type2_index[k, j, i], kin.type2_index(SEED, poses, mode),
                               rtol=1e-9, atol=1e-9)
    assert np.all(np.isnan(res.type2_index[~res.reachable]))
    assert np.all(np.isfinite(res.type2_index[res.reachable]))


def test_type2_seed_reference_values() -> None:
    res = workspace(SEED, np.radians([0.0, 30.0]), grid=(0, 60, 60), mode="+++")
    assert res.type2_index is not None
    assert res.type2_index[0, 0, 0] == pytest.approx(2.4553, abs=1e-4)      # (0, 0, 0)
    assert res.type2_index[1, 1, 1] == pytest.approx(0.5030, abs=1e-4)      # (60, 60, 30 deg)


def test_singularity_free_region() -> None:
    res = workspace(SEED, np.radians([0.0, 30.0, 60.0]), grid=COARSE, mode="+++")
    t2, free = res.type2_index, res.singularity_free
    assert t2 is not None and free is not None and res.singularity_free_area_mm2 is not None
    assert res.type2_min == SEED.planning.type2_min and res.type2_sign == 1
    assert not np.any(free & ~res.reachable)
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(free, t2 >= res.type2_min)
    np.testing.assert_array_equal(res.singularity_free_area_mm2, free.sum(axis=(1, 2)) * 16.0)
    assert np.all(res.singularity_free_area_mm2 < res.area_mm2[res.area_mm2 > 0])
    # at phi = 0 the mode has both signs: loci exist inside the workspace
    assert np.nanmin(t2[0]) < 0 < np.nanmax(t2[0])
    neg = workspace(SEED, np.radians([0.0, 30.0, 60.0]), grid=COARSE, mode="+++", type2_sign=-1)
    assert neg.type2_sign == -1 and neg.singularity_free is not None
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(neg.singularity_free, t2 <= -res.type2_min)


def test_no_type2_without_mode() -> None:
    res = workspace(SEED, 0.0, grid=COARSE)
    assert res.mode is None and res.type2_index is None and res.singularity_free is None
    assert "mode" not in summary(res)


# ---------------------------------------------------------------------------------------
# orientation map
# ---------------------------------------------------------------------------------------
def test_orientation_map_against_brute_force() -> None:
    phis = np.radians(np.array([-50.0, -20.0, 0.0, 10.0, 35.0, 70.0]))
    res = workspace(SEED, phis[::-1], grid=(-180, 180, 6))       # order does not matter
    np.testing.assert_array_equal(res.phi_rad, np.sort(phis))
    r = res.reachable
    for j in range(r.shape[1]):
        for i in range(r.shape[2]):
            ks = np.flatnonzero(r[:, j, i])
            assert res.orientation_count[j, i] == ks.size
            if ks.size == 0:
                assert np.isnan(res.max_abs_phi_rad[j, i]) and np.isnan(res.phi_min_rad[j, i])
                assert np.isnan(res.phi_max_rad[j, i])
            else:
                assert res.max_abs_phi_rad[j, i] == np.max(np.abs(res.phi_rad[ks]))
                assert res.phi_min_rad[j, i] == res.phi_rad[ks[0]]
                assert res.phi_max_rad[j, i] == res.phi_rad[ks[-1]]
    assert np.any(res.orientation_count == 6) and np.any(res.orientation_count == 1)


def test_orientation_map_of_default_sweep_centre() -> None:
    res = orientation_workspace(SEED, grid=(-180, 180, 10))
    j = i = int(np.argmin(np.abs(res.x_mm)))
    assert res.phi_min_rad[j, i] == pytest.approx(-res.phi_max_rad[j, i])
    # closed form at CP = 0: d^2 = 290^2 + 130^2 - 2 290 130 cos(phi) < (170 + 130)^2
    limit_deg = math.degrees(math.acos((290**2 + 130**2 - 300**2) / (2 * 290 * 130)))   # 81.6
    assert res.max_abs_phi_rad[j, i] == pytest.approx(math.radians(5 * math.floor(limit_deg / 5)))
    assert res.total_area_mm2 == np.count_nonzero(res.reachable_any) * 100.0


def test_orientation_interval_can_have_gaps() -> None:
    """Regression: in the notch below B3 the platform reaches +-10..30 deg but not 0 deg."""
    res = orientation_workspace(SEED, grid=(-180, 180, 5))
    j, i = int(np.argmin(np.abs(res.y_mm - 125))), int(np.argmin(np.abs(res.x_mm)))
    got = np.round(np.degrees(res.phi_rad[res.reachable[:, j, i]]))
    np.testing.assert_array_equal(got, [-30, -25, -20, -15, -10, 10, 15, 20, 25, 30])
    assert res.phi_min_rad[j, i] == pytest.approx(math.radians(-30))
    assert res.orientation_count[j, i] == 10 < 13                 # 13 samples in the hull


# ---------------------------------------------------------------------------------------
# inputs and result
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("grid", [
    (0, 0, 1), (10, -10, 1), (-180, 180, 0), (-180, 180, -1), (float("nan"), 1, 1),
    (0, float("inf"), 1), ("a", 1, 1), (True, 2, 1), (0, 1), "0:1:1", (-1e6, 1e6, 0.01),
])
def test_bad_grid_is_input_error(grid: object) -> None:
    with pytest.raises(InputError, match="grid"):
        workspace(SEED, 0.0, grid=grid)  # type: ignore[arg-type]


def test_too_many_cells_is_input_error() -> None:
    n = int(math.sqrt(MAX_CELLS / 3)) + 10
    with pytest.raises(InputError, match="exceeds"):
        workspace(SEED, [0.0, 0.1, 0.2], grid=(0, n - 1, 1))


@pytest.mark.parametrize("phi", [float("nan"), [], [[0.0, 1.0]], "x", 100.0])
def test_bad_orientations_are_input_errors(phi: object) -> None:
    with pytest.raises(InputError, match="phi"):
        workspace(SEED, phi, grid=COARSE)  # type: ignore[arg-type]


@pytest.mark.parametrize("rng", [(0, 1, 0), (1, 0, 0.1), (0, 1), (0, float("nan"), 0.1)])
def test_bad_orientation_range_is_input_error(rng: tuple[float, ...]) -> None:
    with pytest.raises(InputError):
        orientation_workspace(SEED, rng, grid=COARSE)


def test_bad_mode_and_sign() -> None:
    with pytest.raises(InputError, match="mode"):
        workspace(SEED, 0.0, grid=COARSE, mode="++")
    with pytest.raises(InputError, match="type2_sign"):
        workspace(SEED, 0.0, grid=COARSE, mode="+++", type2_sign=2)
    with pytest.raises(InputError, match="Robot"):
        workspace("seed", 0.0)  # type: ignore[arg-type]


@settings(max_examples=50, deadline=None)
@given(a=st.floats(-1e3, 1e3), n=st.integers(1, 500), h=st.floats(1e-3, 50))
def test_inclusive_range_includes_both_ends(a: float, n: int, h: float) -> None:
    v = inclusive_range(a, a + n * h, h)
    assert v.size == n + 1 and v[0] == a
    assert v[-1] == pytest.approx(a + n * h, abs=1e-9 * (abs(a) + n * h))
    assert np.all(np.diff(v) > 0)


def test_result_is_frozen_and_read_only() -> None:
    res = workspace(SEED, [0.0, 0.2], grid=COARSE, mode="+-+")
    with pytest.raises(AttributeError):
        res.step_mm = 2.0  # type: ignore[misc]
    for name in ("x_mm", "y_mm", "phi_rad", "margin_mm", "reachable", "area_mm2", "type2_index",
                 "singularity_free", "max_abs_phi_rad", "orientation_count"):
        with pytest.raises(ValueError):
            getattr(res, name)[..., 0] = 0
    assert res.grid == (-180.0, 180.0, 4.0)
    assert res.extent_mm == (-182.0, 182.0, -182.0, 182.0)
    assert res.index_of(0.2) == 1
    with pytest.raises(InputError, match="not computed"):
        res.index_of(0.3)


def test_summary_is_json_ready() -> None:
    import json

    res = workspace(SEED, np.radians([-30.0, 30.0]), grid=COARSE, mode="+++")
    s = summary(res)
    json.dumps(s, allow_nan=False)
    assert s["grid"] == {"min_mm": -180.0, "max_mm": 180.0, "step_mm": 4.0}
    assert [o["phi_deg"] for o in s["orientations"]] == [-30.0, 30.0]
    assert all(o["cells"] * 16.0 == o["area_mm2"] for o in s["orientations"])
    assert s["mode"] == "+++" and s["type2_sign"] == 1


def test_package_level_call() -> None:
    """``needleplan.workspace(robot)`` works although the submodule of that name is loaded."""
    import needleplan.workspace_analysis  # noqa: F401

    res = npl.workspace(SEED, 0.0, grid=COARSE)
    assert isinstance(res, WorkspaceResult) and npl.WorkspaceResult is WorkspaceResult
    assert res.area_mm2[0] == workspace(SEED, 0.0, grid=COARSE).area_mm2[0]
    assert SEED_GRID_MM == (-180.0, 180.0, 1.0)


# ---------------------------------------------------------------------------------------
# figures (headless)
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sweep() -> WorkspaceResult:
    return workspace(SEED, np.radians(np.arange(-90.0, 91.0, 15.0)), grid=(-180, 180, 5), mode="+++")


def _labels(ax: object) -> tuple[str, str]:
    return ax.get_xlabel(), ax.get_ylabel()  # type: ignore[attr-defined]


def test_plot_orientation_reachable(sweep: WorkspaceResult) -> None:
    from matplotlib.figure import Figure

    fig = pw.plot_orientation(sweep, 0.0)
    assert isinstance(fig, Figure) and len(fig.axes) == 1          # no colour bar
    ax = fig.axes[0]
    assert _labels(ax) == ("x (mm)", "y (mm)") and ax.get_aspect() == 1.0
    assert "phi = 0 deg" in ax.get_title() and "mm²" in ax.get_title()
    assert len(ax.images) == 1 and len(ax.collections) >= 1        # fill + boundary contour
    assert [t.get_text() for t in ax.texts] == ["B1", "B2", "B3"]
    assert len(ax.get_legend().get_texts()) == 1


def test_plot_orientation_with_mode_shows_free_region_and_loci(sweep: WorkspaceResult) -> None:
    fig = pw.plot_orientation(sweep, 0.0, mode="+++")
    ax = fig.axes[0]
    assert len(ax.images) == 2                                      # reachable + free
    assert len(ax.collections) >= 2                                 # boundary + locus
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("singularity-free" in t for t in texts) and any("index = 0" in t for t in texts)


def test_backdrop_on_given_axes_keeps_title_and_stays_below(sweep: WorkspaceResult) -> None:
    from needleplan.plots.figures import new_axes

    fig0, ax = new_axes()
    ax.set_title("path")
    line = ax.plot([0, 50], [0, 50])[0]
    fig = pw.plot_orientation(SEED, math.radians(10), ax=ax, mode="+-+", grid=(-180, 180, 6),
                              legend=False, colorbar=False)
    assert fig is fig0 and ax.get_title() == "path" and ax.get_legend() is None
    assert len(fig.axes) == 1
    assert all(im.get_zorder() < line.get_zorder() for im in ax.images)
    assert all(c.get_zorder() < line.get_zorder() for c in ax.collections)


def test_margin_and_type2_heat_maps_have_colour_bars(sweep: WorkspaceResult) -> None:
    fig = pw.plot_margin(sweep, math.radians(30))
    assert len(fig.axes) == 2 and "reach margin (mm)" in fig.axes[1].get_ylabel()
    assert len(fig.axes[0].collections) >= 1
    fig = pw.plot_type2(sweep, 0.0)
    assert len(fig.axes) == 2 and "type-2 index" in fig.axes[1].get_ylabel()
    ax = fig.axes[0]
    assert len(ax.collections) >= 3                                 # boundary, locus, +-min, free
    assert any("index = 0" in t.get_text() for t in ax.get_legend().get_texts())
    assert _labels(ax) == ("x (mm)", "y (mm)")


def test_plot_type2_needs_mode() -> None:
    res = workspace(SEED, 0.0, grid=COARSE)
    with pytest.raises(InputError, match="mode"):
        pw.plot_type2(res, 0.0)
    fig = pw.plot_type2(res, 0.0, mode="+++")                      # recomputed for the mode
    assert len(fig.axes) == 2
    with pytest.raises(InputError, match="field"):
        pw.plot_orientation(res, 0.0, field="speed")


def test_overlay_of_orientations(sweep: WorkspaceResult) -> None:
    fig = pw.plot_orientations(sweep, np.radians([0.0, 15.0]))
    ax = fig.axes[0]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len(texts) == 2 and texts[0].startswith("phi = 0 deg") and "mm²" in texts[1]
    assert len(ax.collections) >= 4                                 # fill + outline each
    fig = pw.plot_orientations(sweep)                               # 13 > 10: colour bar
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "phi (deg)"


def test_orientation_map_has_colour_bar(sweep: WorkspaceResult) -> None:
    fig = pw.plot_orientation_map(sweep)
    assert len(fig.axes) == 2
    assert fig.axes[1].get_ylabel() == "largest reachable |phi| (deg)"
    ax = fig.axes[0]
    assert len(ax.images) == 1 and "Orientation map" in ax.get_title()
    assert _labels(ax) == ("x (mm)", "y (mm)")


def test_figures_render_to_png(tmp_path: object, sweep: WorkspaceResult) -> None:
    from pathlib import Path

    from needleplan.plots.figures import save_figure

    out = Path(str(tmp_path)) / "map.png"
    save_figure(pw.plot_orientation_map(sweep), str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in out.parent.iterdir()] == ["map.png"]
