"""Polygon helpers for algorithm 1 (report §4): clipping, simplicity, meshing.

Neither shapely nor a constrained triangulator (triangle, mapbox_earcut) is a
dependency, so the two things they would do are here: a segment-intersection
test for self-intersecting outlines, and a *conforming* Delaunay triangulation
(scipy's Delaunay, boundary segments split at their midpoints until every one
is a Delaunay edge; then triangles outside the polygon are dropped by a
matplotlib point-in-polygon test on their centroids, which is exact once no
triangle edge crosses the boundary).
"""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path as MplPath
from scipy.spatial import Delaunay


def signed_area(poly: np.ndarray) -> float:
    """Shoelace signed area of a 2-D polygon (K, 2); > 0 counter-clockwise."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _orient(a, b, c) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _on_segment(a, b, p, eps) -> bool:
    return (min(a[0], b[0]) - eps <= p[0] <= max(a[0], b[0]) + eps
            and min(a[1], b[1]) - eps <= p[1] <= max(a[1], b[1]) + eps)


def segments_intersect(a, b, c, d, eps: float = 1e-12) -> bool:
    """Whether closed segments ab and cd share a point (touching counts)."""
    o1, o2, o3, o4 = _orient(a, b, c), _orient(a, b, d), _orient(c, d, a), _orient(c, d, b)
    if ((o1 > eps and o2 < -eps) or (o1 < -eps and o2 > eps)) and \
       ((o3 > eps and o4 < -eps) or (o3 < -eps and o4 > eps)):
        return True
    return ((abs(o1) <= eps and _on_segment(a, b, c, eps))
            or (abs(o2) <= eps and _on_segment(a, b, d, eps))
            or (abs(o3) <= eps and _on_segment(c, d, a, eps))
            or (abs(o4) <= eps and _on_segment(c, d, b, eps)))


def self_intersection(poly: np.ndarray) -> tuple[int, int] | None:
    """First pair of edges (i, j) of a closed polygon that intersect, else None.

    Edge i joins vertex i to vertex i+1. Adjacent edges may only share their
    common vertex; a fold-back (adjacent edges overlapping) counts.
    """
    k = len(poly)
    scale = max(1.0, float(np.abs(poly).max()))
    eps = 1e-12 * scale * scale
    for i in range(k):
        a, b = poly[i], poly[(i + 1) % k]
        for j in range(i + 1, k):
            c, d = poly[j], poly[(j + 1) % k]
            if j == i + 1 or (i == 0 and j == k - 1):
                # Adjacent: shared vertex; reject collinear overlap (fold-back).
                shared = b if j == i + 1 else a
                other_i = a if j == i + 1 else b
                other_j = d if j == i + 1 else c
                u, v = other_i - shared, other_j - shared
                cross = u[0] * v[1] - u[1] * v[0]
                if abs(cross) <= eps and float(np.dot(u, v)) > 0:
                    return (i, j)
                continue
            if segments_intersect(a, b, c, d, eps):
                return (i, j)
    return None


def clip_to_upper_halfspace(poly3: np.ndarray) -> np.ndarray:
    """Clip a planar 3-D polygon (K, 3) to z >= 0 (report §4, alg. 1 steps 6-7).

    Vertices with z < 0 are dropped and the intersections of the edges with the
    plane z = 0 are added (Sutherland-Hodgman against one plane). Consecutive
    duplicates are removed; the result may have fewer than 3 vertices.
    """
    out = []
    k = len(poly3)
    for i in range(k):
        cur, nxt = poly3[i], poly3[(i + 1) % k]
        cur_in, nxt_in = cur[2] >= 0.0, nxt[2] >= 0.0
        if cur_in:
            out.append(cur.copy())
        if cur_in != nxt_in:
            t = cur[2] / (cur[2] - nxt[2])
            p = cur + t * (nxt - cur)
            p[2] = 0.0
            out.append(p)
    cleaned = []
    for p in out:
        if not cleaned or np.linalg.norm(p - cleaned[-1]) > 1e-12:
            cleaned.append(p)
    if len(cleaned) > 1 and np.linalg.norm(cleaned[0] - cleaned[-1]) <= 1e-12:
        cleaned.pop()
    return np.array(cleaned).reshape(-1, 3)


def densify(poly: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along the closed polygon at most ``spacing`` apart.

    Returns (points (P, 2), segments (P, 2) index pairs in order).
    """
    pts = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing - 1e-9)))
        for s in range(n):
            pts.append(a + (b - a) * (s / n))
    pts = np.array(pts)
    idx = np.arange(len(pts))
    return pts, np.column_stack([idx, np.roll(idx, -1)])


def contains(poly: np.ndarray, pts: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Boolean mask of ``pts`` (N, 2) inside the CCW polygon (with margin tol)."""
    return MplPath(poly).contains_points(pts, radius=tol)


def triangulate(poly: np.ndarray, interior: np.ndarray, spacing: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Conforming Delaunay triangulation of a simple CCW polygon (K, 2).

    The boundary is sampled every ``spacing`` metres (``spacing = inf`` keeps
    only the vertices), ``interior`` points (M, 2) are added, and boundary
    segments missing from the triangulation are split at their midpoints until
    none is missing (at most 60 rounds). Returns (points (P, 2), faces (F, 3)
    counter-clockwise, is_boundary (P,) bool).
    """
    if np.isfinite(spacing):
        bpts, segs = densify(poly, spacing)
    else:
        bpts = np.asarray(poly, dtype=float)
        idx = np.arange(len(bpts))
        segs = np.column_stack([idx, np.roll(idx, -1)])
    interior = np.asarray(interior, dtype=float).reshape(-1, 2)
    pts = np.vstack([bpts, interior])
    segs = [tuple(s) for s in segs]
    for _round in range(60):
        tri = Delaunay(pts)
        simplices = tri.simplices
        edges = {tuple(sorted(e)) for f in simplices for e in ((f[0], f[1]), (f[1], f[2]),
                                                               (f[2], f[0]))}
        missing = [s for s in segs if tuple(sorted(s)) not in edges]
        if not missing:
            break
        new_pts = []
        new_segs = []
        miss = set(missing)
        # Split every missing segment at its midpoint (inserted as boundary).
        for s in segs:
            if s in miss:
                mid_id = len(pts) + len(new_pts)
                new_pts.append(0.5 * (pts[s[0]] + pts[s[1]]))
                new_segs += [(s[0], mid_id), (mid_id, s[1])]
            else:
                new_segs.append(s)
        pts = np.vstack([pts, np.array(new_pts)])
        segs = new_segs
    else:
        raise RuntimeError("triangulate: boundary could not be made conforming")
    is_boundary = np.zeros(len(pts), dtype=bool)
    is_boundary[np.unique(np.array(segs).reshape(-1))] = True
    centroids = pts[simplices].mean(axis=1)
    keep = contains(poly, centroids)
    faces = simplices[keep]
    a, b, c = pts[faces[:, 0]], pts[faces[:, 1]], pts[faces[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    faces[cross < 0] = faces[cross < 0][:, ::-1]
    faces = faces[np.abs(cross) > 1e-14]
    used = np.unique(faces.reshape(-1))
    remap = -np.ones(len(pts), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return pts[used], remap[faces], is_boundary[used]
