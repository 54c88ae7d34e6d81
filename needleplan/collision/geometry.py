"""Plane geometry of the collision model, vectorised over leading axes (numpy; mm).

A convex *core* is given by its vertices in counter-clockwise order, padded to a fixed count
by repeating the last one: a point is ``(p, p, p)``, a segment ``(a, b, b)``, a triangle
``(a, b, c)``. A shape is its core swept by a disc of radius r: a capsule, a rounded
polygon, a circle. :func:`convex_distance` gives the signed distance of two cores (the
distance when they are apart, minus the penetration depth when they overlap), with the
normal that separates them. Polygons (:func:`convex_pieces`) are cut into convex pieces
for it; :func:`points_in_polygon` and :func:`boundary_distance` work on whole polygons.
"""

from __future__ import annotations

import numpy as np

#: Edges shorter than this are degenerate (padding), mm.
EDGE_EPS_MM = 1e-9
#: Two cores whose projections overlap by no more than this on some axis are apart, mm.
OVERLAP_EPS_MM = 1e-9


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """2-D cross product ``a_x b_y - a_y b_x`` over the last axis."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points p from segments a-b and the closest points (broadcast, (..., 2)).

    Returns
    -------
    dist : ndarray, shape (...), mm
    closest : ndarray, shape (..., 2)
    """
    ab = b - a
    den = np.maximum(np.sum(ab * ab, axis=-1), 1e-300)
    s = np.clip(np.sum((p - a) * ab, axis=-1) / den, 0.0, 1.0)
    c = a + s[..., None] * ab
    return np.sqrt(np.sum((p - c) ** 2, axis=-1)), c


def segment_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Distance between segments a-b and c-d (broadcast, (..., 2) each), 0 where they cross, mm."""
    dist = np.minimum(np.minimum(point_segment(a, c, d)[0], point_segment(b, c, d)[0]),
                      np.minimum(point_segment(c, a, b)[0], point_segment(d, a, b)[0]))
    o1, o2 = cross(b - a, c - a), cross(b - a, d - a)
    o3, o4 = cross(d - c, a - c), cross(d - c, b - c)
    crossing = (o1 * o2 < 0) & (o3 * o4 < 0)
    return np.where(crossing, 0.0, dist)


def _vertex_edge(px: np.ndarray, py: np.ndarray, qx: np.ndarray, qy: np.ndarray) -> tuple[np.ndarray, ...]:
    """Squared distances of vertices p (..., n) from the closed edges of q (..., m): (..., n, m),
    with the edge parameters of the closest points."""
    ex, ey = np.roll(qx, -1, axis=-1) - qx, np.roll(qy, -1, axis=-1) - qy
    den = np.maximum(ex * ex + ey * ey, 1e-300)[..., None, :]
    dx, dy = px[..., :, None] - qx[..., None, :], py[..., :, None] - qy[..., None, :]
    s = np.clip((dx * ex[..., None, :] + dy * ey[..., None, :]) / den, 0.0, 1.0)
    rx, ry = dx - s * ex[..., None, :], dy - s * ey[..., None, :]
    return rx * rx + ry * ry, s, ex, ey


def _at(a: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``a[..., k]`` per leading index."""
    return np.take_along_axis(a, k[..., None], -1)[..., 0]


def convex_distance(a_v: np.ndarray, b_v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Signed distance of two convex cores and the normal that separates them.

    Parameters
    ----------
    a_v : ndarray, shape (..., na, 2)
    b_v : ndarray, shape (..., nb, 2)
        Vertices (counter-clockwise, padded by repetition); leading axes broadcast.

    Returns
    -------
    sd : ndarray, shape (...)
        Distance between the cores when they are apart; minus the penetration depth (the
        smallest translation that separates them, by the separating-axis theorem over the
        edge normals of both) when they overlap, mm.
    pa, pb : ndarray, shape (..., 2)
        Closest points on A and on B when apart (meaningless when they overlap).
    normal : ndarray, shape (..., 2)
        Unit vector along which A leaves B: from pb to pa when apart, the axis of least
        overlap when they overlap (or touch).
    """
    lead = np.broadcast_shapes(a_v.shape[:-2], b_v.shape[:-2])
    ax, ay = np.broadcast_to(a_v[..., 0], lead + a_v.shape[-2:-1]), np.broadcast_to(a_v[..., 1], lead + a_v.shape[-2:-1])
    bx, by = np.broadcast_to(b_v[..., 0], lead + b_v.shape[-2:-1]), np.broadcast_to(b_v[..., 1], lead + b_v.shape[-2:-1])
    na, nb = ax.shape[-1], bx.shape[-1]
    # vertices of A against edges of B, and the other way round
    d_ab, s_ab, bex, bey = _vertex_edge(ax, ay, bx, by)                       # (..., na, nb)
    d_ba, s_ba, aex, aey = _vertex_edge(bx, by, ax, ay)                       # (..., nb, na)
    k_ab = np.argmin(d_ab.reshape(lead + (na * nb,)), axis=-1)
    k_ba = np.argmin(d_ba.reshape(lead + (nb * na,)), axis=-1)
    m_ab = _at(d_ab.reshape(lead + (na * nb,)), k_ab)
    m_ba = _at(d_ba.reshape(lead + (nb * na,)), k_ba)
    first = m_ab <= m_ba
    dist = np.sqrt(np.where(first, m_ab, m_ba))
    ia, jb = k_ab // nb, k_ab % nb
    s1 = _at(s_ab.reshape(lead + (na * nb,)), k_ab)
    pa1 = np.stack([_at(ax, ia), _at(ay, ia)], -1)
    pb1 = np.stack([_at(bx, jb) + s1 * _at(bex, jb), _at(by, jb) + s1 * _at(bey, jb)], -1)
    ib, ja = k_ba // na, k_ba % na
    s2 = _at(s_ba.reshape(lead + (nb * na,)), k_ba)
    pb2 = np.stack([_at(bx, ib), _at(by, ib)], -1)
    pa2 = np.stack([_at(ax, ja) + s2 * _at(aex, ja), _at(ay, ja) + s2 * _at(aey, ja)], -1)
    pa = np.where(first[..., None], pa1, pa2)
    pb = np.where(first[..., None], pb1, pb2)

    normal = (pa - pb) / np.maximum(dist, 1e-300)[..., None]
    sd = dist.copy()
    # overlapping cores touch (distance 0) or one holds a vertex of the other: those go to
    # the separating-axis test over the normals of every proper edge of both
    maybe = (dist <= 1e-9) | _inside(ax[..., 0], ay[..., 0], bx, by, bex, bey) | \
        _inside(bx[..., 0], by[..., 0], ax, ay, aex, aey) | _edges_cross(ax, ay, aex, aey, bx, by, bex, bey)
    idx = np.nonzero(maybe)
    if idx[0].size:
        least, sat_normal, finite = _sat(ax[idx], ay[idx], bx[idx], by[idx], aex[idx], aey[idx], bex[idx], bey[idx])
        over = finite & (least > OVERLAP_EPS_MM)
        sd[idx] = np.where(over, -least, sd[idx])
        # touching cores take the axis of least overlap; two touching points any direction
        normal[idx] = np.where(finite[:, None], sat_normal, np.array([1.0, 0.0]))
    return sd, pa, pb, normal


def convex_sd(a_v: np.ndarray, b_v: np.ndarray) -> np.ndarray:
    """The signed distance of :func:`convex_distance` alone (no witness points, no normal),
    shape (...), mm."""
    lead = np.broadcast_shapes(a_v.shape[:-2], b_v.shape[:-2])
    ax, ay = np.broadcast_to(a_v[..., 0], lead + a_v.shape[-2:-1]), np.broadcast_to(a_v[..., 1], lead + a_v.shape[-2:-1])
    bx, by = np.broadcast_to(b_v[..., 0], lead + b_v.shape[-2:-1]), np.broadcast_to(b_v[..., 1], lead + b_v.shape[-2:-1])
    d_ab, _, bex, bey = _vertex_edge(ax, ay, bx, by)
    d_ba, _, aex, aey = _vertex_edge(bx, by, ax, ay)
    sd = np.sqrt(np.minimum(np.min(d_ab, axis=(-2, -1)), np.min(d_ba, axis=(-2, -1))))
    maybe = (sd <= 1e-9) | _inside(ax[..., 0], ay[..., 0], bx, by, bex, bey) | \
        _inside(bx[..., 0], by[..., 0], ax, ay, aex, aey) | _edges_cross(ax, ay, aex, aey, bx, by, bex, bey)
    idx = np.nonzero(maybe)
    if idx[0].size:
        least, _, finite = _sat(ax[idx], ay[idx], bx[idx], by[idx], aex[idx], aey[idx], bex[idx], bey[idx])
        sd[idx] = np.where(finite & (least > OVERLAP_EPS_MM), -least, sd[idx])
    return sd


def _inside(px: np.ndarray, py: np.ndarray, qx: np.ndarray, qy: np.ndarray, ex: np.ndarray,
            ey: np.ndarray) -> np.ndarray:
    """Points p (...) strictly inside the convex cores q (..., m) with edges e (left of every
    proper edge; a core without two proper edges holds nothing)."""
    proper = ex * ex + ey * ey > EDGE_EPS_MM ** 2
    side = ex * (py[..., None] - qy) - ey * (px[..., None] - qx)
    return np.all((side > 0) | ~proper, axis=-1) & (np.sum(proper, axis=-1) >= 2)


def _edges_cross(ax: np.ndarray, ay: np.ndarray, aex: np.ndarray, aey: np.ndarray, bx: np.ndarray,
                 by: np.ndarray, bex: np.ndarray, bey: np.ndarray) -> np.ndarray:
    """Some edge of A crosses some edge of B at a point inside both (orientation tests), (...)."""
    dx, dy = bx[..., None, :] - ax[..., :, None], by[..., None, :] - ay[..., :, None]     # b_j - a_i
    o1 = aex[..., :, None] * dy - aey[..., :, None] * dx
    o2 = o1 + aex[..., :, None] * bey[..., None, :] - aey[..., :, None] * bex[..., None, :]
    o3 = bex[..., None, :] * (-dy) - bey[..., None, :] * (-dx)
    o4 = o3 + bex[..., None, :] * aey[..., :, None] - bey[..., None, :] * aex[..., :, None]
    return np.any((o1 * o2 < 0) & (o3 * o4 < 0), axis=(-2, -1))


def _sat(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray, aex: np.ndarray, aey: np.ndarray,
         bex: np.ndarray, bey: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least overlap of pairs of cores (M, n) over the normals of their proper edges, the
    axis it is on (oriented to move A out of B), and whether there was an axis at all."""
    ex, ey = np.concatenate([aex, bex], axis=-1), np.concatenate([aey, bey], axis=-1)
    length = np.sqrt(ex * ex + ey * ey)
    valid = length > EDGE_EPS_MM
    inv = 1.0 / np.maximum(length, 1e-300)
    nx, ny = ey * inv, -ex * inv                                               # (M, axes)
    proj_a = nx[..., :, None] * ax[..., None, :] + ny[..., :, None] * ay[..., None, :]
    proj_b = nx[..., :, None] * bx[..., None, :] + ny[..., :, None] * by[..., None, :]
    push = proj_b.max(axis=-1) - proj_a.min(axis=-1)                          # move A along +axis by this
    pull = proj_a.max(axis=-1) - proj_b.min(axis=-1)                          # or along -axis by this
    overlap = np.where(valid, np.minimum(push, pull), np.inf)
    k = np.argmin(overlap, axis=-1)
    least = _at(overlap, k)
    sign = np.where(_at(push, k) <= _at(pull, k), 1.0, -1.0)
    return least, np.stack([_at(nx, k) * sign, _at(ny, k) * sign], -1), np.isfinite(least)


# ---------------------------------------------------------------------------------------
# Polygons
# ---------------------------------------------------------------------------------------
def signed_area(points: np.ndarray) -> float:
    """Signed area of a closed polygon (n, 2), mm^2: positive when counter-clockwise."""
    p = np.asarray(points, dtype=float)
    return 0.5 * float(np.sum(cross(p, np.roll(p, -1, axis=0))))


def self_intersection(points: np.ndarray) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges of a closed polygon that touch or cross, or None."""
    p = np.asarray(points, dtype=float)
    n = p.shape[0]
    a, b = p, np.roll(p, -1, axis=0)
    i, j = np.triu_indices(n, 1)
    adjacent = (j == i + 1) | ((i == 0) & (j == n - 1))
    i, j = i[~adjacent], j[~adjacent]
    if i.size == 0:
        return None
    scale = max(float(np.max(np.abs(p))), 1.0)
    d = segment_distance(a[i], b[i], a[j], b[j])
    bad = np.flatnonzero(d <= 1e-9 * scale)
    return (int(i[bad[0]]), int(j[bad[0]])) if bad.size else None


def is_convex(points: np.ndarray) -> bool:
    """True for a counter-clockwise polygon whose every corner turns left (or goes straight)."""
    p = np.asarray(points, dtype=float)
    e = np.roll(p, -1, axis=0) - p
    return bool(np.all(cross(e, np.roll(e, -1, axis=0)) >= -1e-12 * max(float(np.max(np.abs(p))), 1.0) ** 2))


def _triangulate(p: np.ndarray) -> list[list[int]]:
    """Ear clipping of a simple counter-clockwise polygon: triangles as index lists."""
    idx = list(range(p.shape[0]))
    tris: list[list[int]] = []
    guard = 0
    while len(idx) > 3 and guard < 10 * p.shape[0] ** 2:
        guard += 1
        m = len(idx)
        for k in range(m):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % m]
            a, b, c = p[i0], p[i1], p[i2]
            if cross(b - a, c - b) <= 0:                  # reflex or straight: not an ear
                continue
            others = np.array([j for j in idx if j not in (i0, i1, i2)], dtype=int)
            if others.size:
                q = p[others]
                inside = (cross(b - a, q - a) >= 0) & (cross(c - b, q - b) >= 0) & (cross(a - c, q - c) >= 0)
                if inside.any():
                    continue
            tris.append([i0, i1, i2])
            del idx[k]
            break
        else:       # pragma: no cover - a simple polygon always has an ear
            raise ValueError("polygon could not be triangulated")
    tris.append(idx)
    return tris


def convex_pieces(points: np.ndarray) -> list[np.ndarray]:
    """Convex pieces whose union is a simple counter-clockwise polygon (Hertel-Mehlhorn:
    an ear-clipping triangulation, then every diagonal removed that leaves both sides convex).

    Returns
    -------
    list of ndarray, shape (k, 2) each, counter-clockwise.
    """
    p = np.asarray(points, dtype=float)
    if is_convex(p):
        return [p.copy()]
    pieces = _triangulate(p)
    merged = True
    while merged:
        merged = False
        for x in range(len(pieces)):
            for y in range(x + 1, len(pieces)):
                joined = _join(pieces[x], pieces[y])
                if joined is not None and is_convex(p[joined]):
                    pieces[x] = joined
                    del pieces[y]
                    merged = True
                    break
            if merged:
                break
    return [p[q] for q in pieces]


def _join(a: list[int], b: list[int]) -> list[int] | None:
    """Two counter-clockwise pieces that share an edge (i, j) in a and (j, i) in b, as one."""
    for k in range(len(a)):
        i, j = a[k], a[(k + 1) % len(a)]
        for m in range(len(b)):
            if b[m] == j and b[(m + 1) % len(b)] == i:
                # a from j round to i, then b from i round to j (both ends once)
                ra = a[(k + 1):] + a[:(k + 1)]          # starts at j, ends at i
                rb = b[(m + 1):] + b[:(m + 1)]          # starts at i, ends at j
                return ra + rb[1:-1]
    return None


def points_in_polygon(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Points strictly inside a closed polygon (crossing number), shape (...) bool."""
    q = np.asarray(p, dtype=float)
    v = np.asarray(poly, dtype=float)
    x, y = q[..., 0], q[..., 1]
    inside = np.zeros(q.shape[:-1], dtype=bool)
    for k in range(v.shape[0]):
        (x1, y1), (x2, y2) = v[k], v[(k + 1) % v.shape[0]]
        if y1 == y2:
            continue
        up = (y1 <= y) != (y2 <= y)
        xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= up & (x < xc)
    return inside


def boundary_distance(p: np.ndarray, poly: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance of points from a closed polygon's boundary, the closest boundary points and
    their edge indices (shapes (...), (..., 2), (...))."""
    q = np.asarray(p, dtype=float)[..., None, :]
    v = np.asarray(poly, dtype=float)
    d, c = point_segment(q, v, np.roll(v, -1, axis=0))
    k = np.argmin(d, axis=-1)
    return (np.take_along_axis(d, k[..., None], -1)[..., 0],
            np.take_along_axis(c, k[..., None, None], -2)[..., 0, :], k)
