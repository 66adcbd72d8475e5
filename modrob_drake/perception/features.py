"""Stage-3 features of a surface patch (SPEC §2, report eq. 3–9).

:func:`surface_features` fits the plane (:mod:`.plane`), takes the edge
points, centre and profiles (:mod:`.edges`) and reduces the plane residuals
to the features the rules of :mod:`.rules` read. See
:func:`surface_features` for the list.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from modrob_drake.perception.edges import _center, _edge_points, _patch_axes, profiles
from modrob_drake.perception.geometry import d435_depth_sigma
from modrob_drake.perception.plane import _orient, fit_plane_l1, fit_support_plane
from modrob_drake.perception.rules import METHODS, MIN_POINTS, _rules_for_reading

__all__ = ["SurfaceGeometry", "surface_features", "point_sigma", "MAX_PLANE_SLOPE_DEG"]

#: A fitted plane steeper than this is a wall, not a surface to walk on.
MAX_PLANE_SLOPE_DEG = 85.0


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
    Q = np.subtract(P.T, (np.ones(len(P)) @ P)[:, None] / len(P), order="C")   # rows
    M = Q @ Q.T / len(P)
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
    sigma = 1.4826 * _median(np.abs(dev))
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
    idx = np.arange(nb)
    win_hi, win_lo = np.minimum(idx + 6, nb), np.maximum(idx - 5, 0)    # window [k−5, k+5]
    fc = np.zeros(nb + 1, dtype=np.int64)
    for _ in range(8):
        np.cumsum(free, out=fc[1:])
        win = fc[win_hi] - fc[win_lo]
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


def _percentiles(a: np.ndarray, ps: tuple[float, ...]) -> list[float]:
    """``np.percentile(a, ps)`` (method "linear") of a 1-D float array, by one
    ``np.partition`` and numpy's own interpolation steps (virtual index
    (n − 1)·p/100, lerp a + (b − a)·γ, or b − (b − a)·(1 − γ) for γ ≥ 0.5):
    the same floats without percentile's per-call overhead (~15x slower on
    a few hundred cells). Arrays holding NaN go to ``np.percentile``."""
    n = a.size
    if n == 0:
        return [float(x) for x in np.percentile(a, ps)]
    spots = []
    for p in ps:
        v = (n - 1) * (p / 100)
        if v >= n - 1:
            spots.append((n - 1, n - 1, 0.0))
        elif v < 0:
            spots.append((0, 0, 0.0))
        else:
            lo = math.floor(v)
            spots.append((lo, lo + 1, v - lo))
    kth = sorted({0, n - 1, *(i for sp in spots for i in sp[:2])})
    part = np.partition(a, kth)
    if math.isnan(part[n - 1]):
        return [float(x) for x in np.percentile(a, ps)]
    out = []
    for lo, hi, g in spots:
        x0, x1 = float(part[lo]), float(part[hi])
        d = x1 - x0
        out.append(x1 - d * (1 - g) if g >= 0.5 else x0 + d * g)
    return out


def _median(a: np.ndarray) -> float:
    """``np.median`` of a non-empty 1-D float array (the middle element, or the
    mean (x + y)/2 of the two middle ones) by one ``np.partition``; NaN
    → ``np.median``."""
    n = a.size
    k = n // 2
    part = np.partition(a, [k - 1, k, n - 1] if n % 2 == 0 else [k, n - 1])
    if math.isnan(part[n - 1]):
        return float(np.median(a))
    return float(part[k]) if n % 2 else (float(part[k - 1]) + float(part[k])) / 2


_Z_CACHE: dict[float, float] = {}


def _normal_quantile_span(p: float) -> float:
    """z_{1−p/100} − z_{p/100} of a standard normal (p in percent)."""
    if p not in _Z_CACHE:
        from scipy.special import ndtri
        _Z_CACHE[p] = float(2.0 * ndtri(1.0 - p / 100.0))
    return _Z_CACHE[p]


def surface_features(points_W: Any, K: int = 10, *, rules: Any = None, method: str = "robust",
                     camera_position_W: Any = None
                     ) -> tuple[dict[str, float], SurfaceGeometry]:
    """Stage 2 geometry and the stage-3 features of a patch (report eq. 3–9).

    Returns ``(features, geometry)``; ``rules`` supplies ``feature_params``
    (see ``rules_default.json``); ``method`` and ``camera_position_W`` as in
    :func:`~.surface.estimate_surface`. ``features`` (plain floats; heights
    are vertical, in metres):

    - ``slope_deg``: angle between the fitted plane's normal and the vertical
      (the support plane where one was found, else the L1 plane of eq. 4);
    - ``support_plane``: 1 when the plane is a dominant support plane
      (:func:`~.plane.fit_support_plane`, method "robust"), else 0;
      ``support_fraction``: the share of cells on it (0 without one);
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
      with σ̂_c² the trimmed variance within cell c, for method "robust" at
      least the camera model's mean σ(z)² across the plane over its points
      (range-aware: far cells are noisier as well as sparser) (stair steps,
      bumps);
    - ``trend_range_m``: vertical range of the smooth fit (plane + trend) over
      the cells (an arc's rise even when one flank is hidden);
    - ``level_step_m``, ``num_levels``: step between separated horizontal
      levels (:func:`_height_levels`; 0 when there are none) and their number;
      ``staircase_plane``: 1 when the plane is the levels' one
      (:func:`_staircase_plane`), else 0 (the L1 plane);
    - ``offset_peak_m``: peak |offset| from the support plane, SPEC §2's H:
      the (100 − p)th percentile over the cells of max(|m_c| − z·σ_c, 0), m_c
      the cell mean offset, σ_c its expected noise (the larger of the camera
      model's σ(z) at the cell's points across the plane and the spread
      within the cell, / √n_c) and
      z = the one-sided normal quantile of p (0 without a support plane);
      ``inlier_span_m``: the step h of a sawtooth with the excess variance
      of the cells lying on the support plane, sqrt(12·max(mean m_c² −
      mean σ_c², 0)) (a staircase whose steps are within the noise band);
      ``relief_m`` = max of the two;
    - ``height_m`` = max(relief_m, level_step_m) on a support plane, else
      max(trend_rise_m, step_amplitude_m, level_step_m);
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
    return _surface_features(points_W, K, _rules_for_reading(rules), method=method,
                             camera_position_W=camera_position_W)


def point_sigma(points_W: np.ndarray, camera_position_W: Any = None, *,
                camera_height_m: float = 0.25, sigma_scale: float = 1.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """Expected depth noise of each point: (σ_i [m], unit ray û_i (N, 3)).

    σ_i is the D435 model σ(z) (:func:`~.geometry.d435_depth_sigma`) at the
    point's range from the camera (an upper bound of its z-depth, so σ is not
    underestimated); the noise displaces the point along its ray û_i, so its
    component across a plane of normal n is σ_i·|û_i·n| (small on a floor
    seen at a grazing angle, large on a ramp facing the camera).

    ``camera_position_W``: (3,) camera position in the world; default None =
    a camera ``camera_height_m`` (0.25 m, the robot camera's height) above
    the points' centroid — the nearest a camera could plausibly be, so a
    points-only call assumes the least noise (it never hides relief; pass
    the camera position to judge far points fairly)."""
    P = np.asarray(points_W, dtype=np.float64)
    if camera_position_W is None:
        c = np.ones(len(P)) @ P / len(P) + np.array([0.0, 0.0, camera_height_m])
    else:
        c = np.asarray(camera_position_W, dtype=np.float64).reshape(-1)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"camera_position_W: {camera_position_W!r} must be 3 finite numbers")
    ray = np.subtract(P.T, c[:, None], order="C")         # rows x, y, z: contiguous
    x, y, z = ray
    r = np.sqrt(x * x + y * y + z * z)
    ray /= np.maximum(r, 1e-9)
    return d435_depth_sigma(r, sigma_scale=sigma_scale), ray.T


def _surface_features(points_W: Any, K: int, r: dict, *, method: str = "robust",
                      camera_position_W: Any = None
                      ) -> tuple[dict[str, float], SurfaceGeometry]:
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 1:
        raise ValueError(f"K: {K!r} must be an integer ≥ 1")
    if method not in METHODS:
        raise ValueError(f"method: {method!r} is not one of {METHODS}")
    K = int(K)
    fp = r["feature_params"]
    P = _clean_points(points_W, int(fp["max_points"]))
    axes, hull_area = _patch_axes(P[:, :2])
    sigma = rays = support = None
    if method == "robust":
        sigma, rays = point_sigma(P, camera_position_W, camera_height_m=fp["camera_height_m"],
                                  sigma_scale=fp["noise_sigma_scale"])
        support = fit_support_plane(
            P, sigma, rays, cell_m=_cell_side(hull_area, 1.0, len(P), np.inf, fp),
            tau_min_m=fp["support_tau_min_m"], tau_sigmas=fp["support_tau_sigmas"],
            min_fraction=fp["support_min_fraction"], max_trend_r2=fp["support_max_trend_r2"],
            max_profile_r2=fp["support_max_profile_r2"],
            hypotheses=int(fp["support_hypotheses"]), rel_tol=fp["l1_rel_tol"],
            confidence=fp["support_confidence"], l1_steps=int(fp["support_l1_steps"]))
    if support is not None:
        plane = support[0]
    elif method == "robust":        # no support plane: the L1 plane of all points, as capped
        plane = fit_plane_l1(P, rel_tol=fp["l1_rel_tol"], max_iter=int(fp["support_l1_steps"]),
                             final_iter=1)
    else:                           # the report's eq. (4) plane of all points, converged
        plane = fit_plane_l1(P, rel_tol=fp["l1_rel_tol"])
    geo = _Geo(P, axes, hull_area, sigma, rays, support is not None)
    feats, geom, chain = _features_with_plane(geo, K, fp, plane)
    feats["support_fraction"] = 0.0 if support is None else support[1]
    if chain is not None and support is None:
        # Separated horizontal levels: a staircase seen from above. Its slope is
        # that of the plane through the levels' centroids (the L1 plane of eq.
        # 3-4 lies on the tread that holds most points); recompute on it.
        stair = _staircase_plane(P, *chain)
        if stair is not None:
            f2, g2, chain2 = _features_with_plane(geo, K, fp, stair)
            if chain2 is not None:
                f2["staircase_plane"] = 1.0
                f2["support_fraction"] = 0.0
                return f2, g2
    return feats, geom


@dataclass(frozen=True)
class _Geo:
    """What the features of one patch share across plane candidates: the
    points, their horizontal frame and hull area, the per-point depth noise
    σ_i and unit rays (None for the baseline method; :func:`point_sigma`)
    and whether the plane is a support plane."""

    P: np.ndarray
    axes: np.ndarray
    hull_area: float
    sigma: np.ndarray | None
    rays: np.ndarray | None
    support: bool


def _cell_side(hull_area: float, C: float, N: int, max_extent: float,
               fp: Mapping[str, float]) -> float:
    """Cell side ≈ sqrt(area/C · cell_target_points / N) clipped to
    [cell_min_m, cell_max_m] and to max_extent / cell_min_per_axis."""
    size = math.sqrt(hull_area / C * fp["cell_target_points"] / N)
    return min(max(size, fp["cell_min_m"]), fp["cell_max_m"], max_extent / fp["cell_min_per_axis"])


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


def _plane_frame(P: np.ndarray, plane: np.ndarray, axes: np.ndarray, inclined: bool
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """In-plane axes (e_s, e_t) and coordinates (s, t) of the points: on an
    inclined plane s is the uphill direction (stairs and ramps vary along it),
    on a horizontal one the patch axis a; t = n × s (rotation-equivariant)."""
    n = plane[:3]
    up = np.array([0.0, 0.0, 1.0]) if inclined else np.array([axes[0, 0], axes[0, 1], 0.0])
    e_s = up - (up @ n) * n
    e_s /= np.linalg.norm(e_s)
    (n0, n1, n2), (s0, s1, s2) = n.tolist(), e_s.tolist()
    e_t = np.array([n1 * s2 - n2 * s1, n2 * s0 - n0 * s2, n0 * s1 - n1 * s0])   # n × e_s
    rel = P - (np.ones(len(P)) @ P) / len(P)
    return e_s, e_t, rel @ e_s, rel @ e_t


def _quadratic_trend(cs: np.ndarray, ct: np.ndarray, m: np.ndarray, C: float
                     ) -> tuple[np.ndarray, dict[str, float]]:
    """Quadratic trend h(s, t) = β·(s², st, t², s, t, 1) of the cell means:
    its values at the cells and the features read from it (trend_r2,
    tangent_change_deg, curvature_max_inv_m, trend_rise_m)."""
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
    return q, {"tangent_change_deg": tangent_change, "curvature_max_inv_m": abs(k1),
               "trend_r2": trend_r2,
               "trend_rise_m": float(np.ptp(q_quad - X[:, 3:] @ lin)) / C}


def _relief(m: np.ndarray, sig_c: np.ndarray, C: float, fp: Mapping[str, float]
            ) -> dict[str, float]:
    """Offsets of the cells from a support plane (SPEC §2's H, peak |offset|)
    judged against their expected noise ``sig_c`` (see :func:`surface_features`:
    offset_peak_m, inlier_span_m, relief_m)."""
    p = fp["amplitude_percentile"]
    z = 0.5 * _normal_quantile_span(p)
    peak = _percentiles(np.maximum(np.abs(m) - z * sig_c, 0.0), (100 - p,))[0] / C
    inl = np.abs(m) <= np.maximum(fp["support_tau_min_m"], fp["support_tau_sigmas"] * sig_c)
    span = 0.0
    if int(inl.sum()) >= 2:
        excess = float(np.mean(m[inl] ** 2) - np.mean(sig_c[inl] ** 2))
        span = math.sqrt(12.0 * max(excess, 0.0)) / C
    return {"offset_peak_m": peak, "inlier_span_m": span, "relief_m": max(peak, span)}


def _profile_stats(prof: np.ndarray, C: float) -> tuple[float, float]:
    """max − min of the vertical profiles d_jk / C and their largest jump (NaN if empty)."""
    pv = prof / C
    filled = pv[np.isfinite(pv)]
    if not filled.size:
        return float("nan"), float("nan")
    jumps = np.abs(np.diff(pv, axis=1))
    jumps = jumps[np.isfinite(jumps)]
    return (float(filled.max() - filled.min()),
            float(jumps.max()) if jumps.size else float("nan"))


def _features_with_plane(geo: _Geo, K: int, fp: Mapping[str, float], plane: np.ndarray
                         ) -> tuple[dict[str, float], SurfaceGeometry, tuple | None]:
    """Features of :func:`surface_features` for the points of ``geo`` about
    ``plane``, the geometry, and the height-level chain (or None)."""
    P, axes = geo.P, geo.axes
    N = len(P)
    n, D = plane[:3], plane[3]
    slope_deg = math.degrees(math.acos(min(1.0, float(n[2]))))
    if slope_deg > MAX_PLANE_SLOPE_DEG:
        raise ValueError(f"points_W: fitted plane slope {slope_deg:.1f}° exceeds "
                         f"{MAX_PLANE_SLOPE_DEG}° (a wall, not a surface)")
    C = float(n[2])
    edge, extent = _edge_points(P, axes)
    center = _center(edge, plane)
    prof = profiles(P, plane, center, edge, K, fp["profile_strip_halfwidth"])
    inclined = slope_deg >= fp["cell_aspect_min_slope_deg"]
    e_s, e_t, s, t = _plane_frame(P, plane, axes, inclined)
    h = P @ n + D                                    # perpendicular residual

    # Cell grid spanning [min, max] exactly in s and t; on an inclined plane
    # the cells are cell_aspect times shorter along s than along t (same area)
    # so that steps are less smeared.
    s_min, t_min = float(s.min()), float(t.min())
    ext_s, ext_t = float(s.max()) - s_min, float(t.max()) - t_min
    size = _cell_side(geo.hull_area, C, N, max(ext_s, ext_t), fp)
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

    q, trend = _quadratic_trend(cs, ct, m, C)
    # World height of the smooth fit (plane + trend) at the cell centres: its
    # vertical range is the rise of a variable-slope surface even when only
    # one flank of a hump is visible (the sagitta of a half arc is ~1/4 of it).
    trend_range = float(np.ptp(cs * e_s[2] + ct * e_t[2] + q * C))
    e = m - q
    p = fp["amplitude_percentile"]
    lo, hi = _percentiles(e, (p, 100 - p))
    step_raw = float(hi - lo) / C
    # Noise variance of the cell means: per-cell variance / count (cells with
    # a single point take the global σ̂²); robust method: never less than the
    # camera model's σ(z)² across the plane at the cell's points (range-aware)...
    var_c = np.where(nc > 1, cell_var[use], noise_sigma * noise_sigma)
    if geo.sigma is not None:
        # ... never below the model's (the empirical variance of a few points
        # scatters; the model covers a cell of one point too).
        s_perp = geo.sigma * np.abs(geo.rays @ n)          # noise across the plane
        var_c = np.maximum(var_c, np.bincount(cell, weights=s_perp ** 2,
                                              minlength=ns * nt)[use] / cnt_all)
    noise_amp = _normal_quantile_span(p) * math.sqrt(float(np.mean(var_c / nc))) / C
    step_amp = math.sqrt(max(step_raw * step_raw - noise_amp * noise_amp, 0.0))

    level_step, n_levels, chain = _height_levels(P[:, 2], noise_sigma / C, fp)
    relief = (_relief(m, np.sqrt(var_c / nc), C, fp) if geo.support
              else {"offset_peak_m": 0.0, "inlier_span_m": 0.0, "relief_m": 0.0})
    height = (max(relief["relief_m"], level_step) if geo.support
              else max(trend["trend_rise_m"], step_amp, level_step))
    profile_range, profile_jump = _profile_stats(prof, C)
    features = {
        "slope_deg": slope_deg,
        "mean_abs_distance_m": float(np.mean(np.abs(h))),
        "noise_sigma_m": noise_sigma / C,
        **trend,
        "step_amplitude_raw_m": step_raw,
        "step_amplitude_m": step_amp,
        "trend_range_m": trend_range,
        "level_step_m": level_step,
        "num_levels": float(n_levels),
        "staircase_plane": 0.0,
        "support_plane": float(geo.support),
        **relief,
        "height_m": height,
        "profile_range_m": profile_range,
        "profile_max_jump_m": profile_jump,
        "extent_m": extent,
        "area_m2": geo.hull_area,
        "cell_size_m": float(size),
        "num_cells": float(len(m)),
        "num_points": float(N),
    }
    geom = SurfaceGeometry(plane=plane, edge_points=edge, center=center, profiles=prof,
                           axes_xy=axes, num_points=N)
    return features, geom, chain
