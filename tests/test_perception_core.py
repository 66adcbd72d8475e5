"""Tests of the pure geometric core of the surface classifier (SPEC §2).

Synthetic point sets and depth images are built here with numpy; the camera
is a pydrake ``CameraInfo``.
"""

from __future__ import annotations

import functools
import json
import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraInfo
from scipy.optimize import minimize

from modrob_drake.perception import evaluation as ev
from modrob_drake.perception import geometry as geo
from modrob_drake.perception import surface as sf

# --------------------------------------------------------------------------
# synthetic surfaces (world frame, z up)
# --------------------------------------------------------------------------


def _rect(rng, n, lx=1.0, ly=0.8):
    return np.column_stack((rng.uniform(0, lx, n), rng.uniform(-ly / 2, ly / 2, n)))


def flat_patch(rng, n=8000, noise=0.0):
    xy = _rect(rng, n)
    return np.column_stack((xy, noise * rng.standard_normal(n)))


def tilted_patch(rng, tilt_deg, azimuth=0.0, n=8000, noise=0.0):
    """Plane rising by tilt_deg along the horizontal direction `azimuth`."""
    xy = _rect(rng, n) - [0.5, 0.0]
    d = np.array([math.cos(azimuth), math.sin(azimuth)])
    z = math.tan(math.radians(tilt_deg)) * (xy @ d) + 0.2
    normal = np.array([-math.sin(math.radians(tilt_deg)) * d[0],
                       -math.sin(math.radians(tilt_deg)) * d[1], math.cos(math.radians(tilt_deg))])
    return np.column_stack((xy, z + noise * rng.standard_normal(n))), normal


def stairs_patch(rng, step, tread=0.2, n=8000, noise=0.0, lx=1.0, ly=0.8):
    """Treads of depth `tread` rising by `step` along +x, with the risers."""
    k_max = int(math.ceil(lx / tread))
    tread_area, riser_area = lx * ly, (k_max - 1) * step * ly
    nt = int(n * tread_area / (tread_area + riser_area))
    xy = _rect(rng, nt, lx, ly)
    treads = np.column_stack((xy, step * np.floor(xy[:, 0] / tread)))
    k = rng.integers(1, k_max, n - nt)
    risers = np.column_stack((k * tread, rng.uniform(-ly / 2, ly / 2, n - nt),
                              (k - 1) * step + rng.uniform(0, step, n - nt)))
    P = np.vstack((treads, risers))
    P[:, 2] += noise * rng.standard_normal(len(P))
    return P


def arc_patch(rng, rise, chord=1.0, n=8000, noise=0.0, ly=0.8):
    """Cylindrical hump of the given rise over the chord; returns (points,
    tangent-angle change in degrees)."""
    R = (chord ** 2 / 4 + rise ** 2) / (2 * rise)
    x = rng.uniform(-chord / 2, chord / 2, n)
    y = rng.uniform(-ly / 2, ly / 2, n)
    z = np.sqrt(R ** 2 - x ** 2) - (R - rise)
    return (np.column_stack((x, y, z + noise * rng.standard_normal(n))),
            math.degrees(2 * math.asin(chord / (2 * R))))


def rotate_z(P, angle, shift=(0.4, -0.3, 0.05)):
    c, s = math.cos(angle), math.sin(angle)
    return P @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + np.asarray(shift)


def angle_deg(n1, n2):
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(n1, n2))))))


# --------------------------------------------------------------------------
# cameras and depth images
# --------------------------------------------------------------------------

W, H = 424, 240


def d435_camera():
    """D435-like scaled depth camera: 424×240, vertical FOV 58°."""
    return CameraInfo(W, H, math.radians(58.0))


def camera_pose(height=0.5, pitch_down_deg=20.0):
    """Camera looking along world +x, pitched down; Drake camera axes
    (+z forward, +x right, +y down)."""
    R_level = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)  # columns Cx, Cy, Cz
    p = math.radians(pitch_down_deg)
    R_pitch = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    return RigidTransform(RotationMatrix(R_pitch @ R_level), [0.0, 0.0, height])


def render_plane_depth(info, X_WC, normal, D):
    """Analytic z-depth of the plane n·p + D = 0 for every pixel (ray–plane
    intersection along the pinhole ray of pixel (u, v)); +inf where missed."""
    u, v = np.meshgrid(np.arange(info.width()), np.arange(info.height()))
    rays_C = np.stack(((u - info.center_x()) / info.focal_x(),
                       (v - info.center_y()) / info.focal_y(), np.ones(u.shape)), axis=-1)
    R = X_WC.rotation().matrix()
    denom = rays_C @ (R.T @ normal)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = -(normal @ X_WC.translation() + D) / denom
    return np.where(np.isfinite(z) & (z > 0), z, np.inf).astype(np.float32)


# --------------------------------------------------------------------------
# plane fit and slope
# --------------------------------------------------------------------------


@pytest.mark.parametrize("tilt, az", [(0.0, 0.0), (5.0, 0.3), (12.0, 2.0), (30.0, -1.0)])
def test_tilted_plane_angle_and_normal_noise_free(tilt, az):
    P, normal = tilted_patch(np.random.default_rng(1), tilt, az)
    est = sf.estimate_surface(P)
    assert abs(est.slope_deg - tilt) < 0.1
    n = est.plane[:3]
    assert abs(np.linalg.norm(n) - 1) < 1e-12 and n[2] >= 0
    assert angle_deg(n, normal) < 0.1
    assert np.abs(P @ n + est.plane[3]).max() < 1e-9
    assert est.slope_type == ("horizontal" if tilt == 0 else "inclined")
    assert est.height_type == "flat"


def test_tilted_plane_through_camera_with_d435_noise():
    info, X_WC = d435_camera(), camera_pose()
    tilt = math.radians(8.0)   # ramp rising away from the camera
    normal = np.array([-math.sin(tilt), 0.0, math.cos(tilt)])
    D = math.sin(tilt) * 0.8
    depth = render_plane_depth(info, X_WC, normal, D)
    noisy = geo.d435_depth_noise(depth, np.random.default_rng(7), max_range=3.0)
    P = geo.points_from_depth(noisy, info, X_WC, mask=noisy < 3.0)
    assert len(P) > 10000
    est = sf.estimate_surface(P)
    assert abs(est.slope_deg - 8.0) < 1.0
    assert angle_deg(est.plane[:3], normal) < 1.0
    assert est.slope_type == "inclined"


def test_l1_fit_resists_outliers_unlike_least_squares():
    rng = np.random.default_rng(3)
    P, normal = tilted_patch(rng, 12.0, 0.7, noise=0.003)
    idx = rng.choice(len(P), len(P) // 10, replace=False)
    P[idx, 2] += rng.uniform(0.2, 1.0, len(idx))            # 10 % gross outliers above
    l1 = sf.fit_plane_l1(P)
    ls = sf.fit_plane_lsq(P)
    assert angle_deg(l1[:3], normal) < 0.3
    assert angle_deg(ls[:3], normal) > 3.0


def test_l1_fit_is_a_minimum_of_the_mean_absolute_distance():
    rng = np.random.default_rng(4)
    P, _ = tilted_patch(rng, 10.0, 1.0, n=8000, noise=0.01)
    P[:800, 2] += 0.5
    plane = sf.fit_plane_l1(P)

    def objective(pl):
        return np.mean(np.abs(P @ pl[:3] + pl[3])) / np.linalg.norm(pl[:3])   # eq. (4)

    f0 = objective(plane)
    assert f0 < 0.9 * objective(sf.fit_plane_lsq(P))
    for _ in range(50):
        trial = plane + rng.normal(0, 1e-3, 4)
        assert objective(trial) >= f0 * (1 - 1e-4)
    # polishing with a generic optimiser gains next to nothing
    best = minimize(objective, plane, method="Nelder-Mead",
                    options={"xatol": 1e-10, "fatol": 1e-13, "maxiter": 8000})
    assert best.fun >= f0 * (1 - 1e-3)
    assert angle_deg(best.x[:3] / np.linalg.norm(best.x[:3]), plane[:3]) < 0.1


# --------------------------------------------------------------------------
# classes
# --------------------------------------------------------------------------


@pytest.mark.parametrize("noise", [0.0, 0.005])
def test_flat_horizontal_patch(noise):
    est = sf.estimate_surface(flat_patch(np.random.default_rng(5), noise=noise))
    assert (est.slope_type, est.height_type) == ("horizontal", "flat")
    assert est.group == (1, 1)
    assert est.slope_deg < 0.2


@pytest.mark.parametrize("noise", [0.0, 0.005])
@pytest.mark.parametrize("tread", [0.15, 0.25])
def test_stairs_6cm_significant_2cm_small(noise, tread):
    rng = np.random.default_rng(6)
    big = sf.estimate_surface(stairs_patch(rng, 0.06, tread=tread, noise=noise))
    small = sf.estimate_surface(stairs_patch(rng, 0.02, tread=tread, noise=noise))
    assert (big.slope_type, big.height_type) == ("inclined", "significant")
    assert (small.slope_type, small.height_type) == ("inclined", "small")
    assert big.group == (1, 3) and small.group == (1, 2)
    assert abs(big.slope_deg - math.degrees(math.atan(0.06 / tread))) < 1.5


@pytest.mark.parametrize("noise", [0.0, 0.005])
def test_arc_is_variable(noise):
    P, tangent_change = arc_patch(np.random.default_rng(8), rise=0.06, chord=1.0, noise=noise)
    assert tangent_change >= 10.0
    est = sf.estimate_surface(P)
    assert est.slope_type == "variable"
    assert est.height_type == "significant"
    assert est.group == (2, 3)
    assert abs(est.features["tangent_change_deg"] - tangent_change) < 2.0
    assert abs(est.features["trend_rise_m"] - 0.06) < 0.01


def test_small_arc_is_variable_and_small():
    P, tangent_change = arc_patch(np.random.default_rng(9), rise=0.02, chord=0.6)
    assert tangent_change >= 10.0
    est = sf.estimate_surface(P)
    assert (est.slope_type, est.height_type) == ("variable", "small")


@functools.lru_cache(maxsize=None)
def _invariance_case(name):
    rng = np.random.default_rng(11)
    if name == "stairs6":
        return stairs_patch(rng, 0.06, noise=0.003)
    if name == "stairs2":
        return stairs_patch(rng, 0.02, noise=0.003)
    if name == "arc":
        return arc_patch(rng, 0.06, noise=0.003)[0]
    if name == "flat":
        return flat_patch(rng, noise=0.003)
    return tilted_patch(rng, 12.0, 0.4, noise=0.003)[0]


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(["stairs6", "stairs2", "arc", "flat", "tilted"]),
       angle=st.floats(0.0, 2 * math.pi))
def test_classification_invariant_to_rotation_about_vertical(name, angle):
    P = _invariance_case(name)
    base = sf.estimate_surface(P)
    rot = sf.estimate_surface(rotate_z(P, angle))
    assert (rot.slope_type, rot.height_type) == (base.slope_type, base.height_type)
    assert abs(rot.slope_deg - base.slope_deg) < 0.05
    assert abs(rot.features["height_m"] - base.features["height_m"]) < 2e-3
    # the edge points rotate with the patch (as a set; labels may permute)
    moved = rotate_z(base.edge_points, angle)
    d = np.linalg.norm(moved[:, None, :] - rot.edge_points[None, :, :], axis=2)
    assert d.min(axis=1).max() < 1e-6
    assert np.linalg.norm(rotate_z(base.center[None], angle)[0] - rot.center) < 1e-3


def test_axis_aligned_bounding_box_frame_is_not_invariant():
    """Why the patch-aligned frame matters: world-axis corners of a rotated
    rectangle are not the rectangle's corners, ours are."""
    rng = np.random.default_rng(12)
    P = rotate_z(flat_patch(rng, n=20000), math.radians(30), shift=(0, 0, 0))
    est = sf.estimate_surface(P)
    corners = rotate_z(np.array([[1, 0.4, 0], [1, -0.4, 0], [0, 0.4, 0], [0, -0.4, 0]]),
                       math.radians(30), shift=(0, 0, 0))
    d = np.linalg.norm(est.edge_points[:, None, :2] - corners[None, :, :2], axis=2)
    assert d.min(axis=1).max() < 0.02
    xy = P[:, :2]
    aabb_corner = np.array([xy[:, 0].max(), xy[:, 1].max()])
    nearest = xy[np.argmin(((xy - aabb_corner) ** 2).sum(1))]
    assert np.linalg.norm(corners[:, :2] - nearest, axis=1).min() > 0.1


def test_edge_points_reduce_to_report_rule_for_axis_aligned_patch():
    rng = np.random.default_rng(13)
    P = np.column_stack((rng.uniform(0, 1.2, 20000), rng.uniform(-0.4, 0.4, 20000),
                         np.zeros(20000)))
    est = sf.estimate_surface(P)
    expect = np.array([[1.2, 0.4], [1.2, -0.4], [0, 0.4], [0, -0.4]])   # eq. (5)–(8)
    assert np.abs(est.edge_points[:, :2] - expect).max() < 0.03
    # P_c: intersection of the diagonals P1P4 and P2P3, on the plane
    assert np.abs(est.center - [0.6, 0.0, 0.0]).max() < 0.02


def test_profiles_shape_sign_and_empty_strips():
    rng = np.random.default_rng(14)
    est = sf.estimate_surface(flat_patch(rng), K=7)
    assert est.profiles.shape == (4, 7)
    assert np.nanmax(np.abs(est.profiles)) < 1e-9
    stairs = sf.estimate_surface(stairs_patch(rng, 0.06), K=10)
    assert stairs.features["profile_range_m"] > 0.02
    # a square with a hole in the middle: the parts near P_c are empty → NaN, no error
    xy = _rect(rng, 20000, 1.0, 1.0)
    keep = np.abs(xy - [0.5, 0.0]).max(axis=1) > 0.25
    P = np.column_stack((xy[keep], np.zeros(keep.sum())))
    est = sf.estimate_surface(P, K=10)
    assert np.isnan(est.profiles).any()
    assert np.isfinite(est.profiles).any()
    assert est.height_type == "flat"


@pytest.mark.parametrize("bad", [
    np.zeros((49, 3)),                                                      # too few
    np.full((500, 3), np.nan),                                              # all NaN
    np.column_stack((np.linspace(0, 1, 500), np.linspace(0, 2, 500), np.linspace(0, 1, 500))),
    np.column_stack((np.linspace(0, 1, 500), np.zeros(500),                 # vertical wall
                     np.random.default_rng(0).uniform(0, 1, 500))),
    np.ones((500, 2)),                                                      # wrong shape
])
def test_degenerate_input_raises(bad):
    with pytest.raises(ValueError):
        sf.estimate_surface(bad)


def test_nan_rows_dropped_and_K_validated():
    P = flat_patch(np.random.default_rng(15), n=2000)
    P[::7] = np.nan
    est = sf.estimate_surface(P)
    assert est.num_points == 2000 - len(P[::7])
    with pytest.raises(ValueError):
        sf.estimate_surface(P, K=0)


def test_subsampling_is_deterministic_and_bounded():
    P = stairs_patch(np.random.default_rng(16), 0.06, n=30000)
    a, b = sf.estimate_surface(P), sf.estimate_surface(P)
    assert a.num_points == sf.load_rules()["feature_params"]["max_points"]
    assert a.features == b.features


# --------------------------------------------------------------------------
# rules and calibration
# --------------------------------------------------------------------------


def test_rules_default_load_validate_and_save(tmp_path):
    r = sf.load_rules()
    assert r["version"] == 1 and r["small_min_m"] < r["significant_min_m"]
    path = sf.save_rules(r, tmp_path / "rules.json")
    assert sf.load_rules(path) == r
    bad = dict(r, version=2)
    with pytest.raises(ValueError):
        sf.load_rules(bad)
    with pytest.raises(ValueError):
        sf.load_rules(dict(r, small_min_m=0.05, significant_min_m=0.01))
    with pytest.raises(ValueError):
        sf.load_rules(tmp_path / "missing.json")
    # thresholds change the result: a huge significant threshold → small
    P = stairs_patch(np.random.default_rng(17), 0.06)
    strict = dict(r, significant_min_m=1.0)
    assert sf.estimate_surface(P, rules=strict).height_type == "small"
    (tmp_path / "strict.json").write_text(json.dumps(strict))
    assert sf.estimate_surface(P, rules=tmp_path / "strict.json").height_type == "small"


def test_calibrate_rules_separates_a_calibration_set():
    rng = np.random.default_rng(18)
    feats, labels = [], []
    for _ in range(4):
        for step, lab in ((0.015, "small"), (0.06, "significant")):
            feats.append(sf.surface_features(stairs_patch(rng, step, n=4000, noise=0.003))[0])
            labels.append(("inclined", lab))
        feats.append(sf.surface_features(flat_patch(rng, n=4000, noise=0.003))[0])
        labels.append(("horizontal", "flat"))
        feats.append(sf.surface_features(arc_patch(rng, 0.05, n=4000, noise=0.003)[0])[0])
        labels.append(("variable", "significant"))
    # start from deliberately wrong thresholds
    base = dict(sf.load_rules(), small_min_m=0.1, significant_min_m=0.2,
                horizontal_max_deg=20.0, variable_min_tangent_change_deg=60.0)
    assert np.mean([sf.classify(f, base) == lab for f, lab in zip(feats, labels)]) < 0.5
    cal = sf.calibrate_rules(feats, labels, base_rules=base)
    assert all(sf.classify(f, cal) == lab for f, lab in zip(feats, labels))
    assert cal["calibration"]["n_samples"] == len(labels)
    assert cal["calibration"]["height_accuracy"] == 1.0
    # thresholds lie between the class feature ranges
    flat_h = max(f["height_m"] for f, lab in zip(feats, labels) if lab[1] == "flat")
    small_h = min(f["height_m"] for f, lab in zip(feats, labels) if lab[1] == "small")
    assert flat_h < cal["small_min_m"] < small_h


def test_classify_rejects_missing_features():
    with pytest.raises(ValueError):
        sf.classify({"slope_deg": 1.0})
    with pytest.raises(ValueError):
        sf.classify({"slope_deg": float("nan"), "tangent_change_deg": 0.0, "trend_r2": 0.0,
                     "height_m": 0.0})


# --------------------------------------------------------------------------
# back-projection
# --------------------------------------------------------------------------


def test_pinhole_back_projection_lies_on_the_plane():
    info, X_WC = d435_camera(), camera_pose(height=0.4, pitch_down_deg=25.0)
    normal = np.array([0.1, -0.05, 1.0])
    normal /= np.linalg.norm(normal)
    D = -0.02
    depth = render_plane_depth(info, X_WC, normal, D)
    P = geo.points_from_depth(depth, info, X_WC)
    assert len(P) == int(np.isfinite(depth).sum()) > 20000
    assert np.abs(P @ normal + D).max() <= 1e-6


def test_pinhole_pixel_convention_round_trip():
    """A world point projected with Drake's K (u = f_x x/z + c_x, centre of
    pixel (0, 0) at (0, 0)) lands on integer pixels and back-projects to itself."""
    info = CameraInfo(W, H, 300.0, 310.0, 200.5, 118.0)
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(0.3), [0.1, 0.2, 0.3])
    depth = np.full((H, W), np.inf, dtype=np.float32)
    u, v, z = np.array([0, 37, 200, 423]), np.array([0, 100, 118, 239]), np.array([0.5, 1.0, 2.0, 4.0])
    depth[v, u] = z
    p_C = np.column_stack(((u - 200.5) / 300.0 * z, (v - 118.0) / 310.0 * z, z))
    expect = p_C @ X_WC.rotation().matrix().T + X_WC.translation()
    got = geo.points_from_depth(depth, info, X_WC)
    np.testing.assert_allclose(got, expect, atol=1e-6)
    K = info.intrinsic_matrix()
    proj = (K @ p_C.T).T
    np.testing.assert_allclose(proj[:, :2] / proj[:, 2:], np.column_stack((u, v)), atol=1e-9)


def test_invalid_pixels_dropped_and_mask_applied():
    info, X_WC = d435_camera(), RigidTransform()
    depth = np.full((H, W), 2.0, dtype=np.float32)
    depth[0, :] = 0.0
    depth[1, :] = np.inf
    depth[2, :] = np.nan
    assert len(geo.points_from_depth(depth, info, X_WC)) == (H - 3) * W
    mask = np.zeros((H, W), dtype=bool)
    mask[:10, :5] = True
    assert len(geo.points_from_depth(depth, info, X_WC, mask=mask)) == 7 * 5
    assert len(geo.points_from_depth(depth[..., None], info, X_WC)) == (H - 3) * W
    with pytest.raises(ValueError):
        geo.points_from_depth(depth[:-1], info, X_WC)
    with pytest.raises(ValueError):
        geo.points_from_depth(depth, info, X_WC, mask=mask.astype(int))
    with pytest.raises(ValueError):
        geo.points_from_depth(depth, info, X_WC, model="fisheye")


def test_report_model_deviates_as_predicted():
    """Fronto-parallel wall at z: the report's angle-linear model puts column
    u at x = tan(k·(u + 0.5 − W/2))·z with k = fov_x / W, the pinhole at
    (u − c_x)/f_x · z; their difference is as computed analytically, ~0 at
    the image centre and centimetres in between."""
    info = d435_camera()
    z = 1.5
    depth = np.full((H, W), z, dtype=np.float32)
    pin = geo.points_from_depth(depth, info, RigidTransform())
    rep = geo.points_from_depth(depth, info, RigidTransform(), model="report")
    u = np.tile(np.arange(W), H)
    k = info.fov_x() / W
    analytic = np.tan(k * (u + 0.5 - W / 2)) * z - (u - info.center_x()) / info.focal_x() * z
    np.testing.assert_allclose(rep[:, 0] - pin[:, 0], analytic, atol=1e-9)
    np.testing.assert_allclose(rep[:, 2], pin[:, 2])
    err = np.abs(rep[:, 0] - pin[:, 0]).reshape(H, W)[0]
    centre = int(W / 2)
    assert err[centre - 1: centre + 1].max() < 1e-3 * z           # half a pixel off-axis
    assert err.max() > 0.02 * z                                   # ≥ 3 cm at 1.5 m
    assert err[centre: centre + 60].max() < err.max()             # grows off-centre
    assert np.all(np.diff(err[centre: centre + 60]) >= -1e-12)


def test_report_range_matches_report_with_range_image():
    """model='report_range' (R = r/|r|·D) on a range image equals
    model='report' (R = r·z) on the z-depth image of the same scene."""
    info = d435_camera()
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rx = np.tan((u + 0.5 - W / 2) * info.fov_x() / W)
    ry = np.tan((v + 0.5 - H / 2) * info.fov_y() / H)
    z = np.random.default_rng(19).uniform(0.5, 3.0, (H, W))
    rng_img = (z * np.sqrt(rx ** 2 + ry ** 2 + 1)).astype(np.float64)
    a = geo.points_from_depth(z, info, RigidTransform(), model="report")
    b = geo.points_from_depth(rng_img, info, RigidTransform(), model="report_range")
    np.testing.assert_allclose(a, b, atol=1e-9)


# --------------------------------------------------------------------------
# noise model
# --------------------------------------------------------------------------


def test_d435_noise_statistics_invalid_pixels_and_seed():
    z = np.full((200, 300), 2.0, dtype=np.float32)
    z[:5] = 0.1            # too close
    z[5:10] = 12.0         # too far
    z[10:15] = np.inf
    z[15:20] = np.nan
    a = geo.d435_depth_noise(z, np.random.default_rng(20), invalid_fraction=0.05)
    b = geo.d435_depth_noise(z, np.random.default_rng(20), invalid_fraction=0.05)
    c = geo.d435_depth_noise(z, np.random.default_rng(21), invalid_fraction=0.05)
    assert a.dtype == np.float32 and np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.all(a[:20] == 0)
    body = a[20:]
    valid = body > 0
    assert abs(1 - valid.mean() - 0.05) < 0.01
    sigma = 0.000611 + 0.003587 * (2.0 - 0.3515) ** 2       # ≈ 10.4 mm = 0.52 % of 2 m
    assert abs(body[valid].std() / sigma - 1) < 0.03
    assert abs(body[valid].mean() - 2.0) < 3 * sigma / math.sqrt(valid.sum())
    assert geo.d435_depth_sigma(2.0) == pytest.approx(sigma)
    with pytest.raises(ValueError):
        geo.d435_depth_noise(z, np.random.default_rng(0), invalid_fraction=1.5)


# --------------------------------------------------------------------------
# undistortion
# --------------------------------------------------------------------------


def test_undistort_identity_for_zero_coefficients():
    info = d435_camera()
    depth = np.random.default_rng(22).uniform(0.3, 4.0, (H, W)).astype(np.float32)
    depth[0, 0] = np.inf
    img = np.random.default_rng(23).integers(0, 255, (H, W, 3), dtype=np.uint8)
    out = geo.undistort_depth(depth, info.intrinsic_matrix(), np.zeros(5))
    assert np.array_equal(out, depth) and out is not depth
    assert np.array_equal(geo.undistort_image(img, info, [0, 0, 0, 0]), img)


def test_undistort_recovers_the_ideal_depth_without_fake_values():
    info, X_WC = d435_camera(), camera_pose(height=0.5, pitch_down_deg=30.0)
    K = info.intrinsic_matrix()
    dist = np.array([-0.12, 0.03, 0.001, -0.001, 0.0])
    normal, D = np.array([0.0, 0.0, 1.0]), 0.0

    # distorted image: pixel (u, v) sees the ideal ray through undistortPoints(u, v)
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    pts = np.stack((u.ravel(), v.ravel()), axis=1).reshape(-1, 1, 2)
    ideal_uv = cv2.undistortPoints(pts, K, dist, P=K).reshape(H, W, 2)
    rays_C = np.stack(((ideal_uv[..., 0] - K[0, 2]) / K[0, 0],
                       (ideal_uv[..., 1] - K[1, 2]) / K[1, 1], np.ones((H, W))), axis=-1)
    denom = rays_C @ (X_WC.rotation().matrix().T @ normal)
    z = -(normal @ X_WC.translation() + D) / denom
    distorted = np.where(z > 0, z, np.inf).astype(np.float32)
    ideal = render_plane_depth(info, X_WC, normal, D)

    out = geo.undistort_depth(distorted, K, dist)
    assert set(np.unique(out[np.isfinite(out)])) <= set(np.unique(distorted)) | {0.0}
    inner = (slice(40, H - 40), slice(60, W - 60))
    o, i = out[inner], ideal[inner]
    ok = np.isfinite(o) & np.isfinite(i) & (o > 0)
    assert ok.mean() > 0.95
    rel_err = np.abs(o[ok] - i[ok]) / i[ok]
    assert np.median(rel_err) < 0.01
    before = np.abs(distorted[inner] - ideal[inner]) / ideal[inner]
    assert np.nanmedian(rel_err) < 0.5 * np.nanmedian(before[np.isfinite(before)])
    bilinear = geo.undistort_image(distorted, K, dist)
    assert bilinear.shape == distorted.shape


# --------------------------------------------------------------------------
# evaluation (eq. 10–12, Table 2)
# --------------------------------------------------------------------------


def test_evaluate_small_hand_computed_example(tmp_path):
    ts = ["horizontal", "horizontal", "inclined", "variable", "inclined"]
    ps = ["horizontal", "inclined", "inclined", "variable", "horizontal"]
    th = ["flat", "small", "significant", "small", "flat"]
    ph = ["flat", "small", "small", "flat", "flat"]
    r = ev.evaluate(ts, ps, th, ph, slope_err_deg=[0.5, -1.0, 2.0, np.nan, 4.0])
    # slope correct: 1, 0, 1, 1, 0 ; height correct: 1, 1, 0, 0, 1
    assert r["counts"] == {"both_correct": 1, "slope_only": 2, "height_only": 2, "neither": 0}
    assert r["both_correct"] == pytest.approx(0.2) and r["slope_only"] == pytest.approx(0.4)
    assert r["n_surfaces"] == 5
    h = r["slope"]["per_class"]["horizontal"]
    # horizontal: TP = 1 (#1), FP = 1 (#5), FN = 1 (#2), TN = 2
    assert (h["TP"], h["FP"], h["FN"], h["TN"]) == (1, 1, 1, 2)
    assert h["accuracy"] == pytest.approx(3 / 5)
    assert h["recall"] == pytest.approx(1 / 2) and h["precision"] == pytest.approx(1 / 2)
    var = r["slope"]["per_class"]["variable"]
    assert (var["TP"], var["FP"], var["FN"], var["TN"]) == (1, 0, 0, 4)
    # inclined: TP 1, FP 1 (#2), FN 1 (#5), TN 2 → A 0.6, R 0.5, Pr 0.5
    assert r["slope"]["accuracy"] == pytest.approx((0.6 + 0.6 + 1.0) / 3)
    assert r["slope"]["recall"] == pytest.approx((0.5 + 0.5 + 1.0) / 3)
    assert r["slope"]["overall_accuracy"] == pytest.approx(0.6)
    # height 'significant' is never predicted: precision 0/0 → None, left out of the mean
    sig = r["height"]["per_class"]["significant"]
    assert sig["precision"] is None and sig["recall"] == 0.0
    flat = r["height"]["per_class"]["flat"]        # TP 2, FP 1, FN 0
    small = r["height"]["per_class"]["small"]      # TP 1, FP 1, FN 1
    assert flat["precision"] == pytest.approx(2 / 3) and small["precision"] == pytest.approx(0.5)
    assert r["height"]["precision"] == pytest.approx((2 / 3 + 0.5) / 2)
    assert r["height"]["confusion"] == [[2, 0, 0], [1, 1, 0], [0, 1, 0]]
    assert r["slope_error_deg"]["median"] == pytest.approx(1.5)
    json.dumps(r)                                    # JSON-ready
    with pytest.raises(ValueError):
        ev.evaluate(ts, ps, th, ph[:-1])
    with pytest.raises(ValueError):
        ev.evaluate(ts, ["steep"] * 5, th, ph)
    p1 = ev.plot_table2_bars(r, tmp_path / "t2.png")
    p2 = ev.plot_confusion(r, tmp_path / "conf.png", grouping="height")
    assert p1.stat().st_size > 1000 and p2.stat().st_size > 1000
    assert not list(tmp_path.glob(".*"))             # no temporary files left
