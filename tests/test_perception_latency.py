"""Issue 15, latency: the cheaper pieces of the per-frame pipeline compute what
they replaced (the robust method's capped L1 fits stay near the converged
ones; the rewritten helpers give numpy's floats exactly; the baseline method
is still the converged eq. 4 L1 plane of all points)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from modrob_drake.perception import family as fam
from modrob_drake.perception import features as ft
from modrob_drake.perception import geometry as geo
from modrob_drake.perception import plane as pl
from modrob_drake.perception import surface as sf
from modrob_drake.perception.camera import D435Config
from modrob_drake.perception.edges import _patch_axes

CONFIG = D435Config()
CASES = dict(fam.issue_cases())
FP = sf.load_rules()["feature_params"]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(a[:3] @ b[:3])))))


def _cloud(name: str, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    surf = CASES[name]
    depth, label = fam.cast_depth(surf, CONFIG)
    noisy = geo.d435_depth_noise(depth, np.random.default_rng([16, seed]),
                                 **CONFIG.noise_kwargs())
    P = geo.points_from_depth(noisy, CONFIG.camera_info(), surf.X_WC,
                              mask=label == fam.TARGET_LABEL)
    return ft._clean_points(P, 8192), surf.X_WC[:3, 3]


def _synthetic(kind: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A 1 × 1 m patch seen from 0.4 m above its near edge: points on a grid
    denser near the camera, z = a tilted floor + relief + D435 noise."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 1, 120) ** 1.6, np.linspace(-0.5, 0.5, 90), indexing="ij")
    x, y = u.ravel() + 0.3, v.ravel()
    tilt = math.radians(4.0 + 6.0 * rng.random())
    z = math.tan(tilt) * x
    if kind == "blocks":        # raised and lowered blocks of 3 cm on a third of the floor
        for x0, y0, h in ((0.5, -0.3, 0.03), (0.9, 0.1, -0.03), (0.7, 0.25, 0.03)):
            z = z + h * ((np.abs(x - x0) < 0.12) & (np.abs(y - y0) < 0.1))
    elif kind == "outliers":    # 5 % flying pixels up to ±5 cm
        z = z + np.where(rng.random(len(z)) < 0.05, rng.uniform(-0.05, 0.05, len(z)), 0.0)
    cam = np.array([0.0, 0.0, 0.4])
    P = np.column_stack((x, y, z))
    r = np.linalg.norm(P - cam, axis=1)
    P = P + (P - cam) / r[:, None] * (geo.d435_depth_sigma(r) * rng.standard_normal(len(P)))[:, None]
    return ft._clean_points(P, 8192), cam


def _support(P: np.ndarray, cam: np.ndarray, **kw):
    sigma, rays = ft.point_sigma(P, cam)
    cell = ft._cell_side(_patch_axes(P[:, :2])[1], 1.0, len(P), np.inf, FP)
    return pl.fit_support_plane(P, sigma, rays, cell_m=cell, **kw)


@pytest.mark.parametrize("kind", ["blocks", "outliers", "plain"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_capped_support_plane_is_the_converged_one_on_clouds_with_relief(kind, seed):
    P, cam = _synthetic(kind, seed)
    capped = _support(P, cam)                       # default: 3 steps + 1 on all inliers
    full = _support(P, cam, l1_steps=1000)          # IRLS run to its tolerance
    assert capped is not None and full is not None
    assert _angle_deg(capped[0], full[0]) < 0.1
    assert abs(capped[1] - full[1]) < 0.02
    # and both are the floor, not the relief: the tilt is the generator's
    assert abs(math.degrees(math.acos(capped[0][2])) - math.degrees(math.acos(full[0][2]))) < 0.1


@pytest.mark.parametrize("name", ["blocks_8cm@+0", "blocks_2cm@+15", "ramp_25_far@-15",
                                  "floor@+0"])
def test_capped_support_plane_on_the_issue_clouds(name):
    P, cam = _cloud(name)
    capped, full = _support(P, cam), _support(P, cam, l1_steps=1000)
    assert capped is not None and full is not None
    assert _angle_deg(capped[0], full[0]) < 0.1


@pytest.mark.parametrize("name", ["arc_12cm@+0", "stairs_12cm@+15"])
def test_msac_stops_without_a_plane_where_all_hypotheses_find_none(name):
    # The bound with max(w, min_fraction) ends the search early on surfaces
    # without a dominant plane; all 128 hypotheses (confidence 1) agree.
    P, cam = _cloud(name)
    assert _support(P, cam) is None
    assert _support(P, cam, confidence=1.0) is None


def test_robust_fallback_is_the_capped_l1_and_baseline_the_converged_one():
    P, cam = _cloud("arc_12cm@+0")
    robust = sf.estimate_surface(P, camera_position_W=cam)
    baseline = sf.estimate_surface(P, camera_position_W=cam, method="baseline")
    assert robust.features["support_plane"] == 0.0
    steps = int(FP["support_l1_steps"])
    np.testing.assert_array_equal(robust.plane, sf.fit_plane_l1(P, rel_tol=FP["l1_rel_tol"],
                                                                 max_iter=steps, final_iter=1))
    np.testing.assert_array_equal(baseline.plane, sf.fit_plane_l1(P, rel_tol=FP["l1_rel_tol"]))
    # On an arc the L1 minimum is shallow and 3 steps do not reach it: the
    # capped plane turns by 1.6° here and its eq. (4) objective, the mean
    # absolute distance, is 5 % above the optimum's; the class is the same
    # (measured on the 720 frames of ds2 + ind12: no group changed, slope
    # differences where no support plane was found median 0.03 / 0.22°, p95 1.4°).
    def objective(plane):
        return float(np.mean(np.abs(P @ plane[:3] + plane[3])))
    assert objective(baseline.plane) <= objective(robust.plane) < 1.1 * objective(baseline.plane)
    assert robust.group == baseline.group


def test_support_l1_steps_is_a_validated_rule_parameter():
    rules = sf.load_rules()
    rules["feature_params"]["support_l1_steps"] = 0
    with pytest.raises(ValueError, match="support_l1_steps"):
        sf.load_rules(rules)


def test_percentiles_and_median_are_numpys():
    rng = np.random.default_rng(3)
    for n in list(range(1, 30)) + [399, 400, 8191, 8192]:
        for trial in range(6):
            a = rng.normal(size=n)
            if trial % 2:
                a = np.round(a, 1)                   # ties
            for ps in ((1.0, 99.0), (0.0, 100.0), (50.0,), (2.5, 97.5), (33.3,)):
                assert ft._percentiles(a, ps) == [float(x) for x in np.percentile(a, list(ps))]
            assert ft._median(a) == float(np.median(a))
    a = np.array([1.0, np.nan, 3.0])
    assert all(math.isnan(x) for x in ft._percentiles(a, (1.0, 99.0)))
    assert math.isnan(ft._median(a))


def _reference_points(depth, info, X_WC, mask):
    """The back-projection as it was written before (2-D np.nonzero)."""
    intr = geo.camera_intrinsics(info)
    valid = np.isfinite(depth) & (depth > 0)
    v, u = np.nonzero(valid if mask is None else valid & mask)
    z = depth[v, u].astype(np.float64)
    x = (u - intr["center_x"]) * (z / intr["focal_x"])
    y = (v - intr["center_y"]) * (z / intr["focal_y"])
    R, p = X_WC[:3, :3], X_WC[:3, 3]
    return np.column_stack((x, y, z)) @ R.T + p


def test_back_projection_by_flat_indices_is_the_two_index_one():
    info = CONFIG.camera_info()
    rng = np.random.default_rng(5)
    depth = rng.uniform(0.3, 3.0, (info.height(), info.width())).astype(np.float32)
    depth[rng.random(depth.shape) < 0.05] = 0.0
    depth[rng.random(depth.shape) < 0.02] = np.inf
    depth[rng.random(depth.shape) < 0.02] = np.nan
    mask = rng.random(depth.shape) < 0.3
    X = CASES["ramp_14@+15"].X_WC
    for m in (None, mask):
        np.testing.assert_array_equal(geo.points_from_depth(depth, info, X, mask=m),
                                      _reference_points(depth, info, X, m))


def test_pose_check_written_out_still_rejects_what_allclose_and_det_rejected():
    info = CONFIG.camera_info()
    depth = np.ones((info.height(), info.width()), dtype=np.float32)
    X = np.eye(4)
    geo.points_from_depth(depth, info, X)
    for bad in (np.diag([1.0, 1.0, -1.0]), np.diag([1.0, 1.001, 1.0]),
                np.array([[1.0, 1e-6, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
                np.full((3, 3), np.nan)):
        X = np.eye(4)
        X[:3, :3] = bad
        with pytest.raises(ValueError, match="rotation"):
            geo.points_from_depth(depth, info, X)
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0 + 5e-6, 1.0, 1.0])     # within allclose's rtol on the diagonal
    geo.points_from_depth(depth, info, X)
