"""Geometry of a surface patch and its class (SPEC §2 stages 2–3, report eq. 3–9).

Pipeline for a patch Surf = {P_i} of world points (z up):

1. plane fit (:mod:`.plane`). Method "robust" (default): the support plane
   the robot walks on, by an MSAC consensus on equal-area cells whose
   tolerance is the camera model's noise at their range, then the L1 fit of
   eq. (4) on its inliers (:func:`~.plane.fit_support_plane`) — relief
   (blocks on a floor) does not tilt it; where no plane holds half the cells
   (stairs, arcs) the L1 plane of all points (both L1 fits with at most
   ``feature_params.support_l1_steps`` (3) IRLS steps on the stride
   subsample and one on all points). Method "baseline": the
   report's eq. (3)–(4) as they stand, A x + B y + C z + D = 0 minimising the
   *mean absolute* point–plane distance of all points (:func:`fit_plane_l1`),
   with today's (range-blind) noise correction;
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
- height feature ``height_m``: on a support plane, SPEC §2's peak |offset|
  H from it (cells judged against the noise expected at their range: a far
  plane stays flat; raised plus lowered blocks of 2 cm are 2 cm, not their
  4 cm peak-to-peak), or the spread of its own inlier cells if larger (low
  stairs inside the noise band); otherwise max(rise of the quadratic trend, robust
  amplitude of the cell means after removing the trend, less the expected
  noise-only spread, the step between separated levels), in vertical metres
  (stair step height, arc rise, bump amplitude — the larger feature wins as
  in the ground truth); for a surface classed variable the rules read the
  vertical range of the smooth fit instead of the trend's sagitta (an arc
  whose far flank is hidden); **flat** if < ``small_min_m``, **small** if
  < ``significant_min_m``, else **significant**. The modules: :mod:`.plane`
  (fits), :mod:`.edges` (eq. 5–9), :mod:`.features`, :mod:`.rules` (the
  thresholds and their calibration).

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
optimum on rendered frames, 1 ms faster); the robust method caps it at
``support_l1_steps`` (3) steps (measured on 720 frames of both evaluation
families: no group changed; the support plane within 0.3° (ds2) / 0.8°
(ind12) of the converged one, the no-support fallback median 0.03 / 0.22°,
p95 1.4°, at most 2.2° on arcs and stairs, whose L1 minimum is shallow).
Measured (``python
bench/perception.py``, one BLAS thread, shared 2-core VM): see the report of
that command; the rendered evaluation frames take a few ms each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from modrob_drake.perception.edges import edge_points, profiles
from modrob_drake.perception.features import (MAX_PLANE_SLOPE_DEG, SurfaceGeometry,
                                              _surface_features, surface_features)
from modrob_drake.perception.plane import fit_plane_l1, fit_plane_lsq
from modrob_drake.perception.rules import (HEIGHT_TYPES, METHODS, MIN_POINTS, RULES_VERSION,
                                           SLOPE_TYPES, _classify, _rules_for_reading,
                                           calibrate_rules, classify,
                                           group_of, load_rules, save_rules)

__all__ = [
    "SLOPE_TYPES", "HEIGHT_TYPES", "MIN_POINTS", "RULES_VERSION", "METHODS",
    "SurfaceEstimate", "SurfaceGeometry", "MAX_PLANE_SLOPE_DEG",
    "load_rules", "save_rules", "fit_plane_l1", "fit_plane_lsq", "edge_points",
    "profiles", "surface_features", "classify", "estimate_surface", "calibrate_rules",
    "group_of",
]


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


def _check_magnitude(points_W: Any) -> None:
    """ValueError when a finite coordinate exceeds 1e6 m (a unit error, not a surface)."""
    P = np.asarray(points_W, dtype=np.float64)
    if not P.size:
        return
    lo, hi = float(P.min()), float(P.max())     # two reductions, no temporary array
    if math.isfinite(lo) and math.isfinite(hi):
        big = max(-lo, hi)
    else:                                       # non-finite entries: look at the finite ones
        big = float(np.max(np.abs(P), initial=0.0, where=np.isfinite(P)))
    if big > 1e6:
        raise ValueError("points_W: coordinates beyond 1e6 m (wrong units?)")


def estimate_surface(points_W: Any, *, K: int = 10, rules: Any = None, method: str = "robust",
                     camera_position_W: Any = None) -> SurfaceEstimate:
    """Classify a surface patch and estimate its parameters (SPEC §2, report eq. 3–9).

    ``points_W``: (N, 3) world points (z up) of the patch; non-finite rows are
    dropped and at most ``rules.feature_params.max_points`` (default 8192)
    are kept by a deterministic stride. ``K``: parts per profile segment.
    ``rules``: None (package defaults), a dict or a JSON path. ``method``:
    "robust" (support plane by consensus, range-aware residuals; default) or
    "baseline" (the report's eq. 4–9 L1 plane of all points) — module
    docstring. ``camera_position_W``: (3,) world position of the camera the
    points were seen from, for the noise expected at each point's range
    (σ(z) of the D435 model); default None = a camera
    ``feature_params.camera_height_m`` (0.25 m) above the points' centroid
    (:func:`~.features.point_sigma`).

    Raises ValueError, never returns a silent class, when fewer than
    ``MIN_POINTS`` (50) finite points remain, the points are (nearly)
    collinear in 3-D or in the horizontal plane (second principal standard
    deviation < 1e-4 × the first) or the fitted plane is steeper than 85°.
    The arrays of the result are read-only. Coordinates beyond ±1e6 m (where
    the fit's squares overflow) are a ValueError too.
    """
    _check_magnitude(points_W)
    r = _rules_for_reading(rules)
    feats, g = _surface_features(points_W, K, r, method=method,
                                 camera_position_W=camera_position_W)
    slope, height = _classify(feats, r)
    return SurfaceEstimate(
        slope_type=slope, height_type=height, group=group_of(slope, height),
        slope_deg=feats["slope_deg"], plane=g.plane, edge_points=g.edge_points,
        center=g.center, profiles=g.profiles, features=feats, num_points=g.num_points)
