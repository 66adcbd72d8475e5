"""Edge points P1..P4 (report eq. 5–8), the centre P_c and the profiles d_jk
(eq. 9) of a surface patch (SPEC §2 stage 2)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull

__all__ = ["edge_points", "profiles"]

# --------------------------------------------------------------------------

_OCT = np.array([[math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)] for k in range(8)])


def _hull_vertices(xy: np.ndarray) -> np.ndarray:
    """Convex-hull vertices (counter-clockwise) of 2-D points; the points
    strictly inside the octagon of the extreme points in 8 directions are
    discarded first (Akl–Toussaint), then scipy's Qhull runs on the rest."""
    rows = np.array(xy.T, order="C")                 # x and y as contiguous rows
    x, y = rows
    # The extreme point in each direction: one (8, 2) @ (2, N) product (any
    # points of the set make a valid filter; near-ties may pick another one)
    ext = xy[np.argmax(_OCT @ rows, axis=1)]
    cand = np.ones(len(xy), dtype=bool)
    inside = np.ones(len(xy), dtype=bool)
    nxt = np.roll(ext, -1, axis=0)
    for a, b in zip(ext, nxt):
        d = b - a
        if d @ d == 0:
            continue
        inside &= (d[0] * (y - a[1]) - d[1] * (x - a[0])) > 0
    cand &= ~inside
    sub = xy[cand]
    hull = ConvexHull(sub)
    return sub[hull.vertices]


def _patch_axes(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Horizontal frame (rows a, b) aligned with the patch, and the hull area.

    The frame is that of the minimum-area rectangle enclosing the xy points
    (one of its sides is collinear with an edge of the convex hull, so it is
    found over the hull's edge directions); a = the side direction closest to
    world +x, b = z × a."""
    hv = _hull_vertices(xy)
    x, y = hv[:, 0], hv[:, 1]
    nxt = np.concatenate((hv[1:], hv[:1]))           # the next vertex of each
    area_hull = 0.5 * abs(float(np.dot(x, nxt[:, 1]) - np.dot(y, nxt[:, 0])))
    e = nxt - hv
    theta = np.mod(np.arctan2(e[:, 1], e[:, 0]), np.pi / 2)
    c, s = np.cos(theta), np.sin(theta)
    pa = hv @ np.stack((c, s))          # (V, E): coordinate along each direction
    pb = hv @ np.stack((-s, c))
    area = (pa.max(0) - pa.min(0)) * (pb.max(0) - pb.min(0))
    th = float(theta[int(np.argmin(area))])
    phi = th if th <= np.pi / 4 else th - np.pi / 2
    axes = np.array([[math.cos(phi), math.sin(phi)], [-math.sin(phi), math.cos(phi)]])
    return axes, area_hull


def edge_points(points_W: np.ndarray, axes_xy: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Extreme points P1..P4 of report eq. (5)–(8); returns (edge_points (4, 3), axes_xy).

    The report asks for P1 ≈ (max x, max y), P2 ≈ (max x, min y),
    P3 ≈ (min x, max y), P4 ≈ (min x, min y); no point satisfies both maxima
    in general, so we take the surface point nearest (in xy) to each corner of
    the xy bounding box. An axis-aligned box would make the result depend on
    the patch's heading, so the box is taken in the horizontal frame (a, b)
    of the patch's minimum-area enclosing rectangle (:func:`_patch_axes`),
    with a the side closest to world +x: for an axis-aligned rectangular
    patch (a, b) = (x, y) and this is exactly the report's rule; a patch
    rotated about the vertical gets the same four points rotated with it
    (their labels may permute when the heading passes 45°).
    """
    P = np.asarray(points_W, dtype=np.float64)
    axes = _patch_axes(P[:, :2])[0] if axes_xy is None else np.asarray(axes_xy, dtype=float)
    return _edge_points(P, axes)[0], axes


def _edge_points(P: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, float]:
    """:func:`edge_points` in the frame ``axes`` (rows a, b), and the longer
    side of the points' bounding box in it (max − min along a or b)."""
    xy = P[:, :2]
    a = xy @ axes[0]
    b = xy @ axes[1]
    amax, amin, bmax, bmin = a.max(), a.min(), b.max(), b.min()
    da_hi, da_lo = (a - amax) ** 2, (a - amin) ** 2
    db_hi, db_lo = (b - bmax) ** 2, (b - bmin) ** 2
    idx = [int(np.argmin(da + db)) for da, db in
           ((da_hi, db_hi), (da_hi, db_lo), (da_lo, db_hi), (da_lo, db_lo))]
    return P[idx], float(max(amax - amin, bmax - bmin))


def _center(edge: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """P_c: intersection of the diagonals P1P4 and P2P3 in xy (SPEC §2 reads
    the report's P1P3 × P2P4 — parallel edges — as the diagonals), lifted onto
    the plane. Parallel diagonals (degenerate patch): mean of P1..P4 in xy."""
    p1, p2, p3, p4 = edge[:, :2]
    M = np.column_stack((p4 - p1, p2 - p3))
    scale = max(float(np.abs(M).max()), 1e-12)
    if abs(M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]) <= 1e-9 * scale * scale:   # det M
        c_xy = edge[:, :2].mean(axis=0)
    else:
        s, _ = np.linalg.solve(M, p2 - p1)
        c_xy = p1 + s * (p4 - p1)
    A, B, C, D = plane
    return np.array([c_xy[0], c_xy[1], -(A * c_xy[0] + B * c_xy[1] + D) / C])


def profiles(points_W: np.ndarray, plane: np.ndarray, center: np.ndarray,
             edge: np.ndarray, K: int, strip_halfwidth: float = 0.5) -> np.ndarray:
    """Profiles d_jk of report eq. (9), shape (4, K), signed [m].

    Segment L_j = [P_c, P_j] (in xy) is cut into K equal parts; part k takes
    the points whose xy projection falls in it (parameter along L_j in
    [k/K, (k+1)/K]) and lies within ``strip_halfwidth`` × part length of the
    segment (a strip as wide as the part is long by default); their 3-D mean
    is P_jk and d_jk = A x + B y + C z + D of P_jk (signed distance, positive
    above the plane; the report's eq. (9) is |d_jk|) — computed as the mean
    of the points' signed distances, which is the same number. An empty part
    gives NaN. (Read literally the report averages the part's end points —
    points on a straight chord, whose distance to the plane carries nothing.)
    """
    P = np.asarray(points_W, dtype=np.float64)
    h = P @ plane[:3] + plane[3]
    out = np.full((4, K), np.nan)
    rx, ry = P[:, 0] - center[0], P[:, 1] - center[1]
    for j in range(4):
        sx, sy = edge[j, 0] - center[0], edge[j, 1] - center[1]
        L2 = sx * sx + sy * sy
        if L2 <= 1e-18:
            continue
        t = (rx * sx + ry * sy) / L2
        hw = strip_halfwidth / K           # half-width as a fraction of L
        sel = (t >= 0) & (t <= 1) & (np.abs(rx * sy - ry * sx) <= hw * L2)
        k = np.minimum((t[sel] * K).astype(np.int64), K - 1)
        cnt = np.bincount(k, minlength=K)
        ok = cnt > 0
        if ok.any():
            out[j, ok] = np.bincount(k, weights=h[sel], minlength=K)[ok] / cnt[ok]
    return out
