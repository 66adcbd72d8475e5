"""Geometry of a surface patch and its class (SPEC §2 stages 2–3, report eq. 3–9).

Pipeline for a patch Surf = {P_i} of world points (z up):

1. plane fit, eq. (3)–(4): A x + B y + C z + D = 0 minimising the *mean
   absolute* point–plane distance (:func:`fit_plane_l1`);
2. edge points, eq. (5)–(8), in a horizontal frame aligned with the patch
   (:func:`edge_points`), centre P_c = intersection of the diagonals P1P4 and
   P2P3 lifted onto the plane, and the profiles d_jk of eq. (9) along the four
   segments [P_c, P_j] (:func:`profiles`);
3. features (:func:`surface_features`) and decision rules (:func:`classify`)
   whose thresholds live in ``rules_default.json`` and can be re-fitted on a
   calibration set (:func:`calibrate_rules`).

:func:`estimate_surface` runs all of it and returns a :class:`SurfaceEstimate`.

The decision rules (ours; SPEC §2 stage 3 leaves them to us)
------------------------------------------------------------
The plane residuals are reduced to a grid of cells in the plane frame
(trimmed cell means: sensor noise averages out, gross outliers and flying
pixels are dropped). A quadratic trend h(s, t) = β·(s², st, t², s, t, 1) is
fitted to the cell means.

- **variable** slope if the tangent angle of the trend changes by at least
  ``variable_min_tangent_change_deg`` across the patch (along its principal
  curvature direction) *and* the trend explains at least
  ``variable_min_trend_r2`` of the cell-mean variance (stairs and bumps
  give a curvature by chance but the quadratic explains little of them)
  *and* the points do not lie on separated horizontal levels (below);
- otherwise **horizontal** if the plane's slope (angle of its normal to the
  vertical) is ≤ ``horizontal_max_deg``, else **inclined** (stairs included,
  as the ground truth has it);
- height feature ``height_m`` = max(rise of the quadratic trend, robust
  amplitude of the cell means after removing the trend, less the expected
  noise-only spread, the step between separated levels), in vertical metres
  (stair step height, arc rise, bump amplitude — the larger feature wins as
  in the ground truth); for a surface classed variable the rules read the
  vertical range of the smooth fit instead of the trend's sagitta (an arc
  whose far flank is hidden); **flat** if < ``small_min_m``, **small** if
  < ``significant_min_m``, else **significant**.

Stairs seen from above (SPEC §2 is silent; found on rendered stairs going
down, whose risers face away): only strips of the treads are visible, at
heights a step apart with nothing between them. :func:`_height_levels` finds
such levels in the world heights; when it does, the step is read from their
spacing, and the slope from the plane through the levels' centroids
(:func:`_staircase_plane`) — the L1 plane of eq. (3)–(4) would lie on the
tread holding most points (features ``level_step_m``, ``staircase_plane``).

Speed: at most ``feature_params.max_points`` (8192) points are used, taken
by a deterministic stride; the IRLS of the L1 fit stops at a relative
decrease of ``feature_params.l1_rel_tol`` (1e-4: ≤ 0.16° from the 1e-5
optimum on rendered frames, 1 ms faster). Measured (``python
bench/perception.py``, one BLAS thread, shared 2-core VM): see the report of
that command; the rendered evaluation frames take a few ms each.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from scipy.spatial import ConvexHull

from modrob_drake._io import atomic_write_json

__all__ = [
    "SLOPE_TYPES", "HEIGHT_TYPES", "MIN_POINTS", "RULES_VERSION",
    "SurfaceEstimate", "SurfaceGeometry",
    "load_rules", "save_rules", "fit_plane_l1", "fit_plane_lsq", "edge_points",
    "profiles", "surface_features", "classify", "estimate_surface", "calibrate_rules",
    "group_of",
]

SLOPE_TYPES = ("horizontal", "inclined", "variable")
HEIGHT_TYPES = ("flat", "small", "significant")
#: Fewer finite points than this is a ValueError, never a class.
MIN_POINTS = 50
RULES_VERSION = 1
#: A fitted plane steeper than this is a wall, not a surface to walk on.
MAX_PLANE_SLOPE_DEG = 85.0

_THRESHOLD_KEYS = ("horizontal_max_deg", "variable_min_tangent_change_deg",
                   "variable_min_trend_r2", "small_min_m", "significant_min_m")
_PARAM_DEFAULTS = {
    "max_points": 8192,
    "cell_target_points": 16,
    "cell_min_m": 0.01,
    "cell_max_m": 0.08,
    "cell_min_per_axis": 6,
    "cell_min_points": 3,
    "cell_trim_min_m": 0.05,
    "cell_aspect": 3.0,
    "cell_aspect_min_slope_deg": 1.0,
    "amplitude_percentile": 1.0,
    "profile_strip_halfwidth": 0.5,
    "level_halfwidth_m": 0.005,
    "level_min_gap_m": 0.015,
    "level_min_fraction": 0.03,
    "level_max_gap_fraction": 0.01,
    "level_min_cover": 0.8,
    "l1_rel_tol": 1e-4,
}


# --------------------------------------------------------------------------
# result types
# --------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SurfaceGeometry:
    """Stage-2 geometry of a patch (report eq. 3–9).

    plane: (A, B, C, D) with unit normal and C ≥ 0; edge_points: (4, 3)
    P1..P4; center: (3,) P_c on the plane; profiles: (4, K) signed d_jk [m]
    (NaN for an empty part); axes_xy: (2, 2) rows a, b = the horizontal frame
    the edge points were taken in; num_points: points used.
    """

    plane: np.ndarray
    edge_points: np.ndarray
    center: np.ndarray
    profiles: np.ndarray
    axes_xy: np.ndarray
    num_points: int


@dataclass(frozen=True, eq=False)
class SurfaceEstimate:
    """Result of :func:`estimate_surface` (SPEC §2 outputs).

    slope_type ∈ SLOPE_TYPES, height_type ∈ HEIGHT_TYPES; group = (U, V) with
    U = 1 horizontal/inclined, 2 variable and V = 1 flat, 2 small,
    3 significant; slope_deg: angle of the plane normal to the vertical;
    plane (A, B, C, D), unit normal, C ≥ 0; edge_points (4, 3) P1..P4 of
    eq. (5)–(8); center (3,) P_c; profiles (4, K) signed d_jk of eq. (9)
    (positive above the plane; the report's value is |d_jk|); features: the
    floats of :func:`surface_features`; num_points: points used (after
    dropping non-finite ones and subsampling).
    """

    slope_type: str
    height_type: str
    group: tuple[int, int]
    slope_deg: float
    plane: np.ndarray
    edge_points: np.ndarray
    center: np.ndarray
    profiles: np.ndarray
    features: dict[str, float] = field(default_factory=dict)
    num_points: int = 0

    def __post_init__(self) -> None:
        for name in ("plane", "edge_points", "center", "profiles"):
            arr = np.array(getattr(self, name), dtype=np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


def group_of(slope_type: str, height_type: str) -> tuple[int, int]:
    """(U, V) classification group of SPEC §2 / §4 for a pair of classes."""
    if slope_type not in SLOPE_TYPES:
        raise ValueError(f"slope_type: {slope_type!r} is not one of {SLOPE_TYPES}")
    if height_type not in HEIGHT_TYPES:
        raise ValueError(f"height_type: {height_type!r} is not one of {HEIGHT_TYPES}")
    return (2 if slope_type == "variable" else 1, HEIGHT_TYPES.index(height_type) + 1)


# --------------------------------------------------------------------------
# rules
# --------------------------------------------------------------------------

def _validate_rules(rules: Mapping[str, Any]) -> dict:
    if not isinstance(rules, Mapping):
        raise ValueError(f"rules: expected a dict or a path, got {type(rules).__name__}")
    if rules.get("version") != RULES_VERSION:
        raise ValueError(f"rules.version: {rules.get('version')!r}, this code reads version "
                         f"{RULES_VERSION}")
    out = copy.deepcopy(dict(rules))
    for key in _THRESHOLD_KEYS:
        if key not in out:
            raise ValueError(f"rules.{key}: missing")
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"rules.{key}: {v!r} is not a finite number")
        out[key] = float(v)
    ranges = {"horizontal_max_deg": (0.0, 90.0), "variable_min_tangent_change_deg": (0.0, 180.0),
              "variable_min_trend_r2": (0.0, 1.0), "small_min_m": (0.0, 10.0),
              "significant_min_m": (0.0, 10.0)}
    for key, (lo, hi) in ranges.items():
        if not lo <= out[key] <= hi:
            raise ValueError(f"rules.{key}: {out[key]!r} is outside [{lo}, {hi}]")
    if not out["small_min_m"] < out["significant_min_m"]:
        raise ValueError(f"rules.small_min_m, rules.significant_min_m: "
                         f"({out['small_min_m']}, {out['significant_min_m']}) must be increasing")
    params = dict(_PARAM_DEFAULTS)
    params.update(out.get("feature_params", {}) or {})
    for key, v in params.items():
        if key not in _PARAM_DEFAULTS:
            raise ValueError(f"rules.feature_params.{key}: unknown parameter "
                             f"(known: {sorted(_PARAM_DEFAULTS)})")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"rules.feature_params.{key}: {v!r} must be a positive number")
    if params["max_points"] < MIN_POINTS:
        raise ValueError(f"rules.feature_params.max_points: {params['max_points']} must be "
                         f"≥ {MIN_POINTS}")
    if params["cell_min_m"] > params["cell_max_m"]:
        raise ValueError("rules.feature_params.cell_min_m: must be ≤ cell_max_m")
    if params["amplitude_percentile"] >= 50:
        raise ValueError("rules.feature_params.amplitude_percentile: must be < 50")
    out["feature_params"] = params
    return out


@functools.lru_cache(maxsize=1)
def _default_rules_text() -> str:
    return resources.files("modrob_drake.perception").joinpath(
        "rules_default.json").read_text(encoding="utf-8")


def load_rules(rules: Mapping[str, Any] | str | os.PathLike | None = None) -> dict:
    """Return a validated rules dict.

    ``None`` loads the package's ``rules_default.json`` (via
    ``importlib.resources``); a dict is validated and copied; a path is read
    as JSON. Missing ``feature_params`` entries take their defaults.
    """
    if rules is None:
        return _validate_rules(json.loads(_default_rules_text()))
    if isinstance(rules, (str, os.PathLike)):
        path = Path(rules)
        if not path.is_file():
            raise ValueError(f"rules: file {str(path)!r} does not exist")
        return _validate_rules(json.loads(path.read_text(encoding="utf-8")))
    return _validate_rules(rules)


def save_rules(rules: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """Validate ``rules`` and write them as JSON, whole (temporary file + replace)."""
    return atomic_write_json(path, _validate_rules(rules))


# --------------------------------------------------------------------------
# input handling
# --------------------------------------------------------------------------

def _clean_points(points_W: Any, max_points: int) -> np.ndarray:
    P = np.asarray(points_W, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"points_W: expected an (N, 3) array, got shape {P.shape}")
    finite = np.isfinite(P @ np.ones(3))         # NaN/inf in any coordinate
    if not finite.all():
        P = P[finite]
    n = P.shape[0]
    if n < MIN_POINTS:
        raise ValueError(f"points_W: {n} finite points, at least {MIN_POINTS} are needed")
    if n > max_points:
        # Deterministic stride: indices floor(i·n/m), i = 0..m−1 (evenly spread
        # over the input order, e.g. the image's row-major pixel order).
        P = P[(np.arange(max_points, dtype=np.int64) * n) // max_points]
    Q = P - (np.ones(len(P)) @ P) / len(P)
    M = Q.T @ Q / len(P)
    ev = np.linalg.eigvalsh(M)                    # ascending variances
    if ev[2] <= 1e-24 or ev[1] <= 1e-8 * ev[2]:
        raise ValueError("points_W: the points are (nearly) all equal or collinear; "
                         "a surface needs a 2-D spread")
    exy = np.linalg.eigvalsh(M[:2, :2])
    if exy[1] <= 1e-24 or exy[0] <= 1e-8 * exy[1]:
        raise ValueError("points_W: the points are collinear in the horizontal plane "
                         "(a vertical surface?); a surface needs a horizontal extent")
    return P


# --------------------------------------------------------------------------
# stage 2: plane fit (eq. 3–4)
# --------------------------------------------------------------------------

def _orient(n: np.ndarray, d: float) -> np.ndarray:
    n = n / np.linalg.norm(n)
    if n[2] < 0 or (n[2] == 0 and (n[1] < 0 or (n[1] == 0 and n[0] < 0))):
        n, d = -n, -d
    return np.array([n[0], n[1], n[2], d])


def fit_plane_lsq(points: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Total-least-squares plane (A, B, C, D) (unit normal, C ≥ 0): the normal is
    the eigenvector of the (weighted) scatter matrix with the smallest
    eigenvalue. Minimises Σ w_i · dist_i² — the start for :func:`fit_plane_l1`
    and the comparison for its robustness."""
    P = np.asarray(points, dtype=np.float64)
    o = P[0]
    Q = P - o                           # shift for conditioning
    if weights is None:
        W = float(len(P))
        c = (np.ones(len(P)) @ Q) / W
        M = Q.T @ Q
    else:
        w = np.asarray(weights, dtype=np.float64)
        W = float(w.sum())
        c = (w @ Q) / W
        M = (Q * w[:, None]).T @ Q
    M = M - W * np.outer(c, c)
    _, vecs = np.linalg.eigh(M)
    n = vecs[:, 0]
    return _orient(n, -float(n @ (c + o)))


def fit_plane_l1(points: np.ndarray, *, max_iter: int = 50, rel_tol: float = 1e-5,
                 eps: float = 1e-7, warm_start_points: int = 2048,
                 final_iter: int = 2) -> np.ndarray:
    """Plane A x + B y + C z + D = 0 minimising the mean absolute point–plane
    distance, report eq. (3)–(4) (an L1 fit, robust to outliers).

    Start: total least squares (:func:`fit_plane_lsq`). Refinement:
    iteratively reweighted least squares with weights 1/max(|r_i|, eps) —
    each step is a weighted total-least-squares fit, which minimises the
    majoriser Σ r_i²/(2·max(|r_i|, eps)) of Σ |r_i| exactly, so the mean
    absolute distance never increases (a step that would increase it is
    rejected). The iterations run on a deterministic stride subsample of at
    most ``warm_start_points`` points until the relative decrease is below
    ``rel_tol`` (or ``max_iter`` steps), then ``final_iter`` more steps on all
    points. ``eps`` [m] regularises zero residuals. Returns (A, B, C, D) with
    a unit normal and C ≥ 0.
    """
    P_all = np.asarray(points, dtype=np.float64)
    n_all = len(P_all)
    if n_all > warm_start_points:
        P = P_all[(np.arange(warm_start_points, dtype=np.int64) * n_all) // warm_start_points]
    else:
        P = P_all

    def step(Pts: np.ndarray, plane: np.ndarray, f: float) -> tuple[np.ndarray, float, bool]:
        r = np.abs(Pts @ plane[:3] + plane[3])
        new = fit_plane_lsq(Pts, 1.0 / np.maximum(r, eps))
        f_new = float(np.mean(np.abs(Pts @ new[:3] + new[3])))
        if f_new > f:
            return plane, f, True
        return new, f_new, f - f_new <= rel_tol * max(f, eps)

    plane = fit_plane_lsq(P)
    f = float(np.mean(np.abs(P @ plane[:3] + plane[3])))
    for _ in range(max_iter):
        plane, f, done = step(P, plane, f)
        if done:
            break
    if P is not P_all:
        f = float(np.mean(np.abs(P_all @ plane[:3] + plane[3])))
        for _ in range(final_iter):
            plane, f, done = step(P_all, plane, f)
            if done:
                break
    return plane


# --------------------------------------------------------------------------
# stage 2: edge points (eq. 5–8), centre, profiles (eq. 9)
# --------------------------------------------------------------------------

_OCT = np.array([[math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)] for k in range(8)])


def _hull_vertices(xy: np.ndarray) -> np.ndarray:
    """Convex-hull vertices (counter-clockwise) of 2-D points; the points
    strictly inside the octagon of the extreme points in 8 directions are
    discarded first (Akl–Toussaint), then scipy's Qhull runs on the rest."""
    x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
    ext = xy[[int(np.argmax(c * x + s * y)) for c, s in _OCT]]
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
    area_hull = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    e = np.roll(hv, -1, axis=0) - hv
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
    xy = P[:, :2]
    axes = _patch_axes(xy)[0] if axes_xy is None else np.asarray(axes_xy, dtype=float)
    a = xy @ axes[0]
    b = xy @ axes[1]
    amax, amin, bmax, bmin = a.max(), a.min(), b.max(), b.min()
    da_hi, da_lo = (a - amax) ** 2, (a - amin) ** 2
    db_hi, db_lo = (b - bmax) ** 2, (b - bmin) ** 2
    idx = [int(np.argmin(da + db)) for da, db in
           ((da_hi, db_hi), (da_hi, db_lo), (da_lo, db_hi), (da_lo, db_lo))]
    return P[idx], axes


def _center(edge: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """P_c: intersection of the diagonals P1P4 and P2P3 in xy (SPEC §2 reads
    the report's P1P3 × P2P4 — parallel edges — as the diagonals), lifted onto
    the plane. Parallel diagonals (degenerate patch): mean of P1..P4 in xy."""
    p1, p2, p3, p4 = edge[:, :2]
    M = np.column_stack((p4 - p1, p2 - p3))
    scale = max(float(np.abs(M).max()), 1e-12)
    if abs(np.linalg.det(M)) <= 1e-9 * scale * scale:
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


# --------------------------------------------------------------------------
# stage 3: features
# --------------------------------------------------------------------------

def _cell_means(cell: np.ndarray, vals: np.ndarray, n_cells: int, clip_sigmas: float,
                clip_min: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Trimmed per-cell means of ``vals``: a first pass of plain means, a
    robust noise scale σ̂ = 1.4826·MAD of the deviations from them, then means
    again over the points within max(``clip_sigmas``·σ̂, ``clip_min``) of
    their cell mean (drops gross outliers and flying pixels; the floor keeps
    noise-free data, whose σ̂ is ~0, from losing every cell with relief).
    Returns (means, counts, σ̂)."""
    cnt = np.bincount(cell, minlength=n_cells).astype(np.float64)
    mean = np.bincount(cell, weights=vals, minlength=n_cells) / np.maximum(cnt, 1)
    dev = vals - mean[cell]
    sigma = 1.4826 * float(np.median(np.abs(dev)))
    keep = np.abs(dev) <= max(clip_sigmas * sigma, clip_min)
    if not keep.all():
        cnt = np.bincount(cell[keep], minlength=n_cells).astype(np.float64)
        mean = np.bincount(cell[keep], weights=vals[keep], minlength=n_cells) / np.maximum(cnt, 1)
    dk = vals[keep] - mean[cell[keep]]
    var = np.bincount(cell[keep], weights=dk * dk, minlength=n_cells) / np.maximum(cnt - 1, 1)
    return mean, cnt, sigma, var


def _height_levels(z: np.ndarray, sigma_v: float, fp: Mapping[str, float]
                   ) -> tuple[float, int, tuple[np.ndarray, float] | None]:
    """Step height between horizontal levels: (level_step_m, number of levels
    in the run, (the run's level heights, window half-width w) or None).

    Stairs seen from above (going down) show only strips of their treads —
    horizontal, at heights a step apart, with nothing in between (the risers
    face away) — so the residual about the inclined plane is a sawtooth much
    smaller than the step. The step is then read directly from the world
    heights z: levels are found greedily, on a histogram of z with bins of
    w/5, as the densest windows [z_l − w, z_l + w] (w = max(
    ``level_halfwidth_m``, 3·σ̂_vertical); windows of found levels are
    removed before the next one) holding
    at least ``level_min_fraction`` of the points (at most 8); two
    height-adjacent levels are *separated* when the gap between their windows
    is at least ``level_min_gap_m`` long and holds at most
    ``level_max_gap_fraction`` of the points. The run of separated adjacent
    levels with the largest cover, if it covers at least ``level_min_cover``
    of the points, gives level_step_m = the median spacing of its levels;
    otherwise 0 (a
    continuous surface: planes, arcs, bumps, stairs whose risers are
    visible — those show their steps in the residuals instead).
    """
    z = np.asarray(z, dtype=np.float64)
    n = z.size
    w = max(float(fp["level_halfwidth_m"]), 3.0 * float(sigma_v))
    min_count = max(1, int(math.ceil(fp["level_min_fraction"] * n)))
    # Histogram with bins of w/5: a window [z_l − w, z_l + w] is 11 bins.
    b = w / 5.0
    z0 = float(z.min())
    nb = int((float(z.max()) - z0) / b) + 1
    if nb > 200_000:             # a tall point set: levels make no sense at this scale
        return 0.0, 0, None
    counts = np.bincount(((z - z0) / b).astype(np.int64), minlength=nb).astype(np.int64)
    cum = np.concatenate(([0], np.cumsum(counts)))

    def in_bins(lo_bin: np.ndarray, hi_bin: np.ndarray) -> np.ndarray:   # [lo, hi] inclusive
        lo_bin = np.clip(lo_bin, 0, nb)
        hi_bin = np.clip(hi_bin + 1, 0, nb)
        return np.maximum(cum[hi_bin] - cum[lo_bin], 0)

    free = counts.copy()
    levels: list[float] = []
    for _ in range(8):
        fc = np.concatenate(([0], np.cumsum(free)))
        idx = np.arange(nb)
        win = fc[np.minimum(idx + 6, nb)] - fc[np.maximum(idx - 5, 0)]
        k = int(np.argmax(win))
        if win[k] < min_count:
            break
        levels.append(z0 + (k + 0.5) * b)
        free[max(k - 5, 0):k + 6] = 0
    if len(levels) < 2:
        return 0.0, len(levels), None
    levels.sort()
    lv = np.array(levels)
    kb = ((lv - z0) / b).astype(np.int64)
    cnt = in_bins(kb - 5, kb + 5)
    gap_lo, gap_hi = lv[:-1] + w, lv[1:] - w
    gap_cnt = in_bins(kb[:-1] + 6, kb[1:] - 6)
    sep = (gap_hi - gap_lo >= fp["level_min_gap_m"]) & (gap_cnt <= fp["level_max_gap_fraction"] * n)
    best, best_cover = None, 0.0
    i = 0
    while i < len(sep):
        if not sep[i]:
            i += 1
            continue
        j = i
        while j < len(sep) and sep[j]:
            j += 1
        cover = float(cnt[i:j + 1].sum()) / n         # levels i..j
        if cover > best_cover:
            best, best_cover = (i, j), cover
        i = j
    if best is None or best_cover < fp["level_min_cover"]:
        return 0.0, len(levels), None
    i, j = best
    return float(np.median(np.diff(lv[i:j + 1]))), j - i + 1, (lv[i:j + 1], w)


_Z_CACHE: dict[float, float] = {}


def _normal_quantile_span(p: float) -> float:
    """z_{1−p/100} − z_{p/100} of a standard normal (p in percent)."""
    if p not in _Z_CACHE:
        from scipy.special import ndtri
        _Z_CACHE[p] = float(2.0 * ndtri(1.0 - p / 100.0))
    return _Z_CACHE[p]


def surface_features(points_W: Any, K: int = 10, *, rules: Any = None
                     ) -> tuple[dict[str, float], SurfaceGeometry]:
    """Stage 2 geometry and the stage-3 features of a patch (report eq. 3–9).

    Returns ``(features, geometry)``; ``rules`` supplies ``feature_params``
    (see ``rules_default.json``). ``features`` (plain floats; heights are
    vertical, in metres):

    - ``slope_deg``: angle between the L1 plane's normal and the vertical;
    - ``mean_abs_distance_m``: the eq. (4) objective at the fit;
    - ``noise_sigma_m``: 1.4826·MAD of the residuals about their cell mean
      (sensor noise + sub-cell roughness);
    - ``tangent_change_deg``: change of the tangent angle of the quadratic
      trend across the patch along its principal-curvature direction;
    - ``curvature_max_inv_m``: the trend's largest |principal curvature|;
    - ``trend_r2``: share of the cell-mean variance the trend explains
      (0 when the cell means have no variance, < (0.1 mm)²);
    - ``trend_rise_m``: max − min over the cells of the quadratic part of
      the trend after removing its best linear fit (an arc's rise);
    - ``step_amplitude_raw_m``: (100 − p)th − p-th percentile of the cell
      means after removing the trend, p = ``amplitude_percentile``;
    - ``step_amplitude_m``: the same with the expected noise-only spread
      removed in quadrature, sqrt(max(raw² − span_p² · mean_c(σ̂_c²/n_c), 0))
      with σ̂_c² the trimmed variance within cell c (depth noise grows with
      distance: far cells are noisier as well as sparser) (stair steps,
      bumps);
    - ``trend_range_m``: vertical range of the smooth fit (plane + trend) over
      the cells (an arc's rise even when one flank is hidden);
    - ``level_step_m``, ``num_levels``: step between separated horizontal
      levels (:func:`_height_levels`; 0 when there are none) and their number;
      ``staircase_plane``: 1 when the plane is the levels' one
      (:func:`_staircase_plane`), else 0 (the L1 plane);
    - ``height_m`` = max(trend_rise_m, step_amplitude_m, level_step_m);
    - ``profile_range_m``, ``profile_max_jump_m``: max − min of the signed
      d_jk and the largest |d_j,k+1 − d_jk| (vertical; NaN if no part is
      filled);
    - ``extent_m`` (longest side of the enclosing rectangle), ``area_m2``
      (horizontal hull area), ``cell_size_m``, ``num_cells``, ``num_points``.

    Cells: a grid in the plane frame spanning the points exactly, with side
    ≈ sqrt(area · cell_target_points / N) clipped to [cell_min_m,
    cell_max_m] and to at most extent / cell_min_per_axis (on a plane
    inclined by ≥ cell_aspect_min_slope_deg the cells are sqrt(cell_aspect)
    times shorter along the uphill direction and as much longer across it,
    so steps are less smeared); cells with fewer
    than cell_min_points points are ignored (all non-empty cells are used if
    fewer than 12 qualify). Raises ValueError for degenerate input (see
    :func:`estimate_surface`).
    """
    return _surface_features(points_W, K, load_rules(rules))


def _surface_features(points_W: Any, K: int, r: dict) -> tuple[dict[str, float], SurfaceGeometry]:
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 1:
        raise ValueError(f"K: {K!r} must be an integer ≥ 1")
    K = int(K)
    fp = r["feature_params"]
    P = _clean_points(points_W, int(fp["max_points"]))
    feats, geom, chain = _features_with_plane(P, K, fp,
                                              fit_plane_l1(P, rel_tol=fp["l1_rel_tol"]))
    if chain is not None:
        # Separated horizontal levels: a staircase seen from above. Its slope is
        # that of the plane through the levels' centroids (the L1 plane of eq.
        # 3-4 lies on the tread that holds most points); recompute on it.
        stair = _staircase_plane(P, *chain)
        if stair is not None:
            f2, g2, chain2 = _features_with_plane(P, K, fp, stair)
            if chain2 is not None:
                f2["staircase_plane"] = 1.0
                return f2, g2
    return feats, geom


def _staircase_plane(P: np.ndarray, levels: np.ndarray, w: float) -> np.ndarray | None:
    """Plane (A, B, C, D) through the centroids of the height levels: uphill
    horizontal direction u from the centroids' xy (first principal axis,
    oriented to rising z), slope = least-squares dz/dρ of the centroids along
    u; None if the centroids do not spread horizontally."""
    cents = []
    for lv in levels:
        sel = np.abs(P[:, 2] - lv) <= w
        if sel.any():
            cents.append(P[sel].mean(axis=0))
    if len(cents) < 2:
        return None
    c = np.array(cents)
    xy = c[:, :2] - c[:, :2].mean(axis=0)
    if len(c) == 2:
        u = xy[1] - xy[0]
    else:
        u = np.linalg.svd(xy, full_matrices=False)[2][0]
    if np.linalg.norm(u) < 1e-6:
        return None
    u = u / np.linalg.norm(u)
    rho = xy @ u
    if float(np.ptp(rho)) < 1e-3:
        return None
    g = float(np.polyfit(rho, c[:, 2], 1)[0])
    n = np.array([-g * u[0], -g * u[1], 1.0])
    n /= np.linalg.norm(n)
    return _orient(n, -float(n @ c.mean(axis=0)))


def _features_with_plane(P: np.ndarray, K: int, fp: Mapping[str, float], plane: np.ndarray
                         ) -> tuple[dict[str, float], SurfaceGeometry, tuple | None]:
    N = len(P)
    n, D = plane[:3], plane[3]
    slope_deg = math.degrees(math.acos(min(1.0, float(n[2]))))
    if slope_deg > MAX_PLANE_SLOPE_DEG:
        raise ValueError(f"points_W: fitted plane slope {slope_deg:.1f}° exceeds "
                         f"{MAX_PLANE_SLOPE_DEG}° (a wall, not a surface)")
    C = float(n[2])
    axes, hull_area = _patch_axes(P[:, :2])
    edge, _ = edge_points(P, axes)
    center = _center(edge, plane)
    prof = profiles(P, plane, center, edge, K, fp["profile_strip_halfwidth"])

    # Plane frame (s, t, n): on an inclined plane s is the in-plane uphill
    # direction (stairs and ramps vary along it); on a horizontal one s is the
    # patch axis a; t = n × s. Both are rotation-equivariant.
    inclined = slope_deg >= fp["cell_aspect_min_slope_deg"]
    up = np.array([0.0, 0.0, 1.0]) if inclined else np.array([axes[0, 0], axes[0, 1], 0.0])
    e_s = up - (up @ n) * n
    e_s /= np.linalg.norm(e_s)
    e_t = np.cross(n, e_s)
    rel = P - (np.ones(N) @ P) / N
    s, t = rel @ e_s, rel @ e_t
    h = P @ n + D                                    # perpendicular residual

    # Cell grid spanning [min, max] exactly in s and t; on an inclined plane
    # the cells are cell_aspect times shorter along s than along t (same area)
    # so that steps are less smeared.
    s_min, t_min = float(s.min()), float(t.min())
    ext_s, ext_t = float(s.max()) - s_min, float(t.max()) - t_min
    size = math.sqrt(hull_area / C * fp["cell_target_points"] / N)
    size = min(max(size, fp["cell_min_m"]), fp["cell_max_m"],
               max(ext_s, ext_t) / fp["cell_min_per_axis"])
    root = math.sqrt(fp["cell_aspect"]) if inclined else 1.0
    ns = max(1, math.ceil(ext_s / (size / root)))
    nt = max(1, math.ceil(ext_t / (size * root)))
    i_s = np.minimum(((s - s_min) * (ns / max(ext_s, 1e-12))).astype(np.int64), ns - 1)
    i_t = np.minimum(((t - t_min) * (nt / max(ext_t, 1e-12))).astype(np.int64), nt - 1)
    cell = i_s * nt + i_t
    mean, counts, noise_sigma, cell_var = _cell_means(cell, h, ns * nt, 3.0,
                                                      fp["cell_trim_min_m"])
    use = counts >= fp["cell_min_points"]
    if use.sum() < 12:
        use = counts > 0
    cnt_all = np.bincount(cell, minlength=ns * nt)[use]
    cs = np.bincount(cell, weights=s, minlength=ns * nt)[use] / cnt_all
    ct = np.bincount(cell, weights=t, minlength=ns * nt)[use] / cnt_all
    m, nc = mean[use], counts[use]

    # Quadratic trend on the cell means.
    u, v = cs - cs.mean(), ct - ct.mean()
    X = np.column_stack((u * u, u * v, v * v, u, v, np.ones_like(u)))
    if len(m) >= 6:
        beta, *_ = np.linalg.lstsq(X, m, rcond=None)
    else:
        beta = np.zeros(6)
        beta[5] = float(np.mean(m))
    q = X @ beta
    ss_tot = float(np.sum((m - m.mean()) ** 2))
    ss_res = float(np.sum((m - q) ** 2))
    trend_r2 = 0.0 if ss_tot < len(m) * 1e-8 else max(0.0, 1.0 - ss_res / ss_tot)
    kap, vec = np.linalg.eigh(np.array([[2 * beta[0], beta[1]], [beta[1], 2 * beta[2]]]))
    i_max = int(np.argmax(np.abs(kap)))
    k1, u1 = float(kap[i_max]), vec[:, i_max]
    w = u * u1[0] + v * u1[1]
    g0 = float(beta[3] * u1[0] + beta[4] * u1[1])
    tangent_change = abs(math.degrees(math.atan(g0 + k1 * w.max()) - math.atan(g0 + k1 * w.min())))
    q_quad = X[:, :3] @ beta[:3]
    lin, *_ = np.linalg.lstsq(X[:, 3:], q_quad, rcond=None)
    trend_rise = float(np.ptp(q_quad - X[:, 3:] @ lin)) / C
    # World height of the smooth fit (plane + trend) at the cell centres: its
    # vertical range is the rise of a variable-slope surface even when only
    # one flank of a hump is visible (the sagitta of a half arc is ~1/4 of it).
    trend_range = float(np.ptp(cs * e_s[2] + ct * e_t[2] + q * C))
    e = m - q
    p = fp["amplitude_percentile"]
    lo, hi = np.percentile(e, [p, 100 - p])
    step_raw = float(hi - lo) / C
    # Noise of the cell means: per-cell variance / count (the depth noise grows
    # with distance, so far cells are noisier as well as sparser); cells with
    # a single point take the global σ̂².
    var_c = np.where(nc > 1, cell_var[use], noise_sigma * noise_sigma)
    noise_amp = _normal_quantile_span(p) * math.sqrt(float(np.mean(var_c / nc))) / C
    step_amp = math.sqrt(max(step_raw * step_raw - noise_amp * noise_amp, 0.0))

    level_step, n_levels, chain = _height_levels(P[:, 2], noise_sigma / C, fp)

    pv = prof / C
    if np.isfinite(pv).any():
        profile_range = float(np.nanmax(pv) - np.nanmin(pv))
        jumps = np.abs(np.diff(pv, axis=1))
        profile_jump = float(np.nanmax(jumps)) if np.isfinite(jumps).any() else float("nan")
    else:
        profile_range = profile_jump = float("nan")
    pa, pb = P[:, :2] @ axes[0], P[:, :2] @ axes[1]
    features = {
        "slope_deg": slope_deg,
        "mean_abs_distance_m": float(np.mean(np.abs(h))),
        "noise_sigma_m": noise_sigma / C,
        "tangent_change_deg": tangent_change,
        "curvature_max_inv_m": abs(k1),
        "trend_r2": trend_r2,
        "trend_rise_m": trend_rise,
        "step_amplitude_raw_m": step_raw,
        "step_amplitude_m": step_amp,
        "trend_range_m": trend_range,
        "level_step_m": level_step,
        "num_levels": float(n_levels),
        "staircase_plane": 0.0,
        "height_m": max(trend_rise, step_amp, level_step),
        "profile_range_m": profile_range,
        "profile_max_jump_m": profile_jump,
        "extent_m": float(max(np.ptp(pa), np.ptp(pb))),
        "area_m2": hull_area,
        "cell_size_m": float(size),
        "num_cells": float(len(m)),
        "num_points": float(N),
    }
    geom = SurfaceGeometry(plane=plane, edge_points=edge, center=center, profiles=prof,
                           axes_xy=axes, num_points=N)
    return features, geom, chain


# --------------------------------------------------------------------------
# stage 3: decision rules
# --------------------------------------------------------------------------

_REQUIRED = ("slope_deg", "tangent_change_deg", "trend_r2", "height_m")


def _effective_height(features: Mapping[str, float], variable: bool) -> float:
    """The height the height rules read: ``height_m``; for a surface classed
    variable-slope, max(``trend_range_m``, ``step_amplitude_m``,
    ``level_step_m``) when ``trend_range_m`` is given — the vertical range of
    the smooth fit is an arc's rise a − Cut (SPEC §2) even when only its
    near flank is visible, where the quadratic's sagitta is a fraction of it."""
    if variable and "trend_range_m" in features:
        return max(float(features["trend_range_m"]), float(features.get("step_amplitude_m", 0.0)),
                   float(features.get("level_step_m", 0.0)))
    return float(features["height_m"])


def classify(features: Mapping[str, float], rules: Any = None) -> tuple[str, str]:
    """(slope_type, height_type) from :func:`surface_features` and a rules dict
    (SPEC §2 stage 3; the rules are stated in this module's docstring)."""
    return _classify(features, load_rules(rules))


def _classify_slope(features: Mapping[str, float], r: Mapping[str, Any]) -> str:
    if (features["tangent_change_deg"] >= r["variable_min_tangent_change_deg"]
            and features["trend_r2"] >= r["variable_min_trend_r2"]
            and not float(features.get("level_step_m", 0.0)) > 0.0):
        return "variable"
    if features["slope_deg"] <= r["horizontal_max_deg"]:
        return "horizontal"
    return "inclined"


def _classify(features: Mapping[str, float], r: dict) -> tuple[str, str]:
    for key in _REQUIRED:
        v = features.get(key) if isinstance(features, Mapping) else None
        if v is None or not math.isfinite(float(v)):
            raise ValueError(f"features.{key}: {v!r} must be a finite number")
    slope = _classify_slope(features, r)
    hgt = _effective_height(features, slope == "variable")
    if hgt < r["small_min_m"]:
        height = "flat"
    elif hgt < r["significant_min_m"]:
        height = "small"
    else:
        height = "significant"
    return slope, height


def estimate_surface(points_W: Any, *, K: int = 10, rules: Any = None) -> SurfaceEstimate:
    """Classify a surface patch and estimate its parameters (SPEC §2, report eq. 3–9).

    ``points_W``: (N, 3) world points (z up) of the patch; non-finite rows are
    dropped and at most ``rules.feature_params.max_points`` (default 8192)
    are kept by a deterministic stride. ``K``: parts per profile segment.
    ``rules``: None (package defaults), a dict or a JSON path.

    Raises ValueError, never returns a silent class, when fewer than
    ``MIN_POINTS`` (50) finite points remain, the points are (nearly)
    collinear in 3-D or in the horizontal plane (second principal standard
    deviation < 1e-4 × the first) or the fitted plane is steeper than 85°.
    The arrays of the result are read-only. Coordinates beyond ±1e6 m (where
    the fit's squares overflow) are a ValueError too.
    """
    P = np.asarray(points_W, dtype=float)
    finite = P[np.all(np.isfinite(P), axis=-1)] if P.ndim == 2 else P
    if finite.size and np.max(np.abs(finite)) > 1e6:
        raise ValueError(f"points_W: coordinates up to {np.max(np.abs(finite)):.3g} m; world "
                         "points of a view must lie within ±1e6 m")
    r = load_rules(rules)
    feats, g = _surface_features(points_W, K, r)
    slope, height = _classify(feats, r)
    return SurfaceEstimate(
        slope_type=slope, height_type=height, group=group_of(slope, height),
        slope_deg=feats["slope_deg"], plane=g.plane, edge_points=g.edge_points,
        center=g.center, profiles=g.profiles, features=feats, num_points=g.num_points)


# --------------------------------------------------------------------------
# calibration
# --------------------------------------------------------------------------

def _best_threshold(values: np.ndarray, positive: np.ndarray) -> float | None:
    """Threshold t maximising the accuracy of "value ≥ t ⇒ positive"; among
    equally accurate cuts the one in the widest gap between consecutive
    distinct values (max margin), placed at the gap's midpoint. None when
    one class is missing."""
    if positive.all() or not positive.any():
        return None
    order = np.argsort(values, kind="stable")
    v, y = values[order], positive[order]
    n = len(v)
    # cut i: predicted positive = sorted indices ≥ i, allowed where v[i-1] < v[i]
    neg_before = np.concatenate(([0], np.cumsum(~y)))       # negatives in [0, i)
    pos_after = np.concatenate((np.cumsum(y[::-1])[::-1], [0]))  # positives in [i, n)
    correct = neg_before + pos_after
    cuts = np.concatenate(([0], np.nonzero(np.diff(v) > 0)[0] + 1, [n]))
    acc = correct[cuts]
    best = cuts[acc == acc.max()]
    span = float(v[-1] - v[0]) or 1.0
    gaps = np.array([(v[i] - v[i - 1]) if 0 < i < n else span for i in best])
    i = int(best[int(np.argmax(gaps))])
    if i == 0:
        return float(v[0] - 0.5 * span)
    if i == n:
        return float(v[-1] + 0.5 * span)
    return float(0.5 * (v[i - 1] + v[i]))


def _best_threshold_pair(a: np.ndarray, b: np.ndarray, positive: np.ndarray
                         ) -> tuple[float, float] | None:
    """Thresholds (t_a, t_b) maximising the accuracy of "a ≥ t_a and b ≥ t_b
    ⇒ positive" by an exhaustive search over t_a (every cut between distinct
    values of a, and below them all), with t_b the best cut of b among the
    samples above t_a (:func:`_best_threshold`). Among equally accurate t_a
    the middle one of the best (a plateau's centre: a margin on both sides).
    None when one class is missing."""
    if positive.all() or not positive.any():
        return None
    va = np.unique(a)
    span = float(va[-1] - va[0]) or 1.0
    cuts = np.concatenate(([va[0] - 0.5 * span], 0.5 * (va[1:] + va[:-1])))
    best_acc, found = -1, []
    n_neg = int(np.sum(~positive))
    for ta in cuts:
        sel = a >= ta
        tb = _best_threshold(b[sel], positive[sel]) if sel.any() else None
        if tb is None:           # one class only above t_a: b cannot help, take all
            tb = float(b.min()) - 1.0 if positive[sel].all() else float(b.max()) + 1.0
        pred = sel & (b >= tb)
        acc = int(np.sum(pred & positive)) + n_neg - int(np.sum(pred & ~positive))
        if acc > best_acc:
            best_acc, found = acc, [(float(ta), float(tb))]
        elif acc == best_acc:
            found.append((float(ta), float(tb)))
    return found[len(found) // 2]


def calibrate_rules(features_list: Sequence[Mapping[str, float]],
                    labels: Iterable[tuple[str, str]], *, base_rules: Any = None,
                    rounds: int = 2) -> dict:
    """Fit the thresholds of :func:`classify` on a calibration set (SPEC §2:
    never on the evaluation set).

    ``features_list``: feature dicts from :func:`surface_features` (computed
    with the same ``feature_params`` as ``base_rules``); ``labels``: the
    ground-truth (slope_type, height_type) pairs. Each threshold is the
    accuracy-maximising cut of one feature, max-margin among ties
    (:func:`_best_threshold`):

    - variable vs constant slope: ``variable_min_tangent_change_deg`` on
      tangent_change_deg over all samples; then, ``rounds`` times
      (coordinate ascent), ``variable_min_trend_r2`` on trend_r2 among the
      samples above the tangent threshold and the tangent threshold again
      among those above the trend_r2 threshold;
    - ``horizontal_max_deg`` on slope_deg among the true constant-slope samples;
    - ``small_min_m`` on height_m (flat vs small ∪ significant), then
      ``significant_min_m`` among the true non-flat samples (small vs
      significant), kept above small_min_m.

    A threshold whose two classes are not both present keeps its value from
    ``base_rules``. Returns a new validated rules dict (version 1) with a
    ``calibration`` entry: number of samples and the accuracies on them.
    """
    rules = load_rules(base_rules)
    rules.pop("calibration", None)
    labels = list(labels)
    if len(labels) != len(features_list) or not labels:
        raise ValueError(f"features_list, labels: lengths {len(features_list)} and "
                         f"{len(labels)} must be equal and > 0")
    for i, (sl, he) in enumerate(labels):
        group_of(sl, he)  # validates
    F = {k: np.array([float(f[k]) for f in features_list]) for k in _REQUIRED}
    for k, arr in F.items():
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"features_list[*].{k}: contains non-finite values")
    true_sl = np.array([sl for sl, _ in labels])
    true_he = np.array([he for _, he in labels])
    is_var = true_sl == "variable"
    # Surfaces with separated height levels are never "variable" (see _classify):
    # the variable-slope thresholds are fitted on the others.
    cand = np.array([not float(f.get("level_step_m", 0.0)) > 0.0 for f in features_list])
    pair = _best_threshold_pair(F["tangent_change_deg"][cand], F["trend_r2"][cand],
                                is_var[cand]) if cand.any() else None
    if pair is not None:
        rules["variable_min_tangent_change_deg"] = float(np.clip(pair[0], 0.0, 180.0))
        rules["variable_min_trend_r2"] = float(np.clip(pair[1], 0.0, 1.0))
    const = ~is_var
    th = _best_threshold(F["slope_deg"][const], true_sl[const] == "inclined") if const.any() else None
    if th is not None:
        rules["horizontal_max_deg"] = float(np.clip(th, 0.0, 90.0))
    # Heights as the rules read them, given the fitted slope rules.
    hgt = np.array([_effective_height(f, _classify_slope(f, rules) == "variable")
                    for f in features_list])
    th = _best_threshold(hgt, true_he != "flat")
    if th is not None:
        rules["small_min_m"] = float(max(th, 0.0))
    nf = true_he != "flat"
    th = _best_threshold(hgt[nf], true_he[nf] == "significant") if nf.any() else None
    if th is not None:
        rules["significant_min_m"] = float(th)
    if rules["significant_min_m"] <= rules["small_min_m"]:
        rules["significant_min_m"] = rules["small_min_m"] + 1e-4
    rules = _validate_rules(rules)
    pred = [_classify(f, rules) for f in features_list]
    rules["calibration"] = {
        "n_samples": len(labels),
        "slope_accuracy": float(np.mean([p[0] == t for p, t in zip(pred, true_sl)])),
        "height_accuracy": float(np.mean([p[1] == t for p, t in zip(pred, true_he)])),
    }
    return rules
