"""Issue 15: a classifier that holds on surfaces its generator never made.

The clouds come from the independent ray caster (``perception.family``), the
D435 noise model and the camera position; the rules are the package's.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from modrob_drake.perception import family as fam
from modrob_drake.perception import surface as sf
from modrob_drake.perception.camera import D435Config
from modrob_drake.perception.geometry import d435_depth_noise, points_from_depth

CONFIG = D435Config()
CASES = dict(fam.issue_cases())
YAWS = ("-15", "+0", "+15")


def _cloud(name: str, seed: int = 0) -> tuple[np.ndarray, np.ndarray, dict]:
    surf = CASES[name]
    depth, label = fam.cast_depth(surf, CONFIG)
    noisy = d435_depth_noise(depth, np.random.default_rng([15, seed]), **CONFIG.noise_kwargs())
    P = points_from_depth(noisy, CONFIG.camera_info(), surf.X_WC, mask=label == fam.TARGET_LABEL)
    return P, surf.X_WC[:3, 3], surf.truth


@pytest.mark.parametrize("yaw", YAWS)
def test_far_plane_stays_flat(yaw):
    P, cam, truth = _cloud(f"ramp_25_far@{yaw}")
    r = np.linalg.norm(P - cam, axis=1)
    assert r.min() > 1.1 and r.max() > 2.2          # the issue's 1.2-2.4 m ramp
    est = sf.estimate_surface(P, camera_position_W=cam)
    assert (est.slope_type, est.height_type) == ("inclined", "flat")
    assert abs(est.slope_deg - 25.0) < 0.5


@pytest.mark.parametrize("yaw", YAWS)
def test_two_cm_raised_and_lowered_blocks_are_small(yaw):
    P, cam, _ = _cloud(f"blocks_2cm@{yaw}")
    est = sf.estimate_surface(P, camera_position_W=cam)
    assert (est.slope_type, est.height_type) == ("horizontal", "small")
    # SPEC's H is the peak |offset| (2 cm), not the 4 cm peak-to-peak.
    assert est.features["support_plane"] == 1.0
    assert 0.012 < est.features["offset_peak_m"] < 0.028


@pytest.mark.parametrize("yaw", YAWS)
def test_eight_cm_blocks_leave_the_floor_horizontal(yaw):
    P, cam, _ = _cloud(f"blocks_8cm@{yaw}")
    est = sf.estimate_surface(P, camera_position_W=cam)
    assert (est.slope_type, est.height_type) == ("horizontal", "significant")
    assert est.slope_deg < 0.5
    assert 0.065 < est.features["offset_peak_m"] < 0.095


def test_tilting_relief_does_not_tilt_the_support_plane_but_tilts_the_baseline():
    # A floor whose near half carries a large raised block: most pixels are on
    # it, so the eq. 4 L1 plane of all points follows it; the support plane
    # (equal-area cells) stays on the floor.
    base = fam._plane(0.0)
    f = fam._block_field(base, [(0.0, 0.3, -0.5, 0.5)], [0.08], 0.0)
    X = fam._camera(np.array([0.5, 0.0]), 0.0, 0.7, 0.0, 0.0, 0.25, 0.0, math.radians(8.0))
    surf = fam.FamilySurface(f=f, length=1.0, width=1.0, origin=np.zeros(2), heading=0.0,
                             z_range=(0.0, 0.08), post=None, X_WC=X, truth={})
    depth, label = fam.cast_depth(surf, CONFIG)
    P = points_from_depth(depth, CONFIG.camera_info(), X, mask=label == fam.TARGET_LABEL)
    robust = sf.estimate_surface(P, camera_position_W=X[:3, 3])
    baseline = sf.estimate_surface(P, camera_position_W=X[:3, 3], method="baseline")
    assert robust.slope_deg < 0.5 and robust.slope_type == "horizontal"
    assert baseline.slope_deg > robust.slope_deg + 1.0
    assert baseline.features["support_plane"] == 0.0


def test_baseline_plane_is_the_l1_plane_of_all_points():
    P, cam, _ = _cloud("ramp_14@+15")
    baseline = sf.estimate_surface(P, camera_position_W=cam, method="baseline")
    sub = P[(np.arange(8192) * len(P)) // 8192] if len(P) > 8192 else P
    assert np.allclose(baseline.plane, sf.fit_plane_l1(sub, rel_tol=1e-4), atol=1e-12)


def test_camera_position_decides_the_noise_allowance():
    # The same far ramp judged as if seen from nearby (the documented default:
    # a camera 0.25 m above the centroid) expects less noise than it carries.
    P, cam, _ = _cloud("ramp_25_far@+0")
    near = sf.estimate_surface(P)
    far = sf.estimate_surface(P, camera_position_W=cam)
    assert far.height_type == "flat"
    assert near.features["offset_peak_m"] > far.features["offset_peak_m"]
    with pytest.raises(ValueError, match="camera_position_W"):
        sf.estimate_surface(P, camera_position_W=(0.0, np.nan, 0.0))


def test_irls_step_from_moments_is_the_weighted_total_least_squares_plane():
    from modrob_drake.perception import plane as pl

    P, _, _ = _cloud("ramp_14@+15")
    w = np.random.default_rng(1).uniform(0.1, 10.0, len(P))
    o, Q, S = pl._moments(P)
    np.testing.assert_allclose(Q.T + o, P, atol=1e-12)
    np.testing.assert_allclose(pl._weighted_tls(S, o, w), pl.fit_plane_lsq(P, w), atol=1e-9)
    np.testing.assert_allclose(pl._weighted_tls(S, o, np.ones(len(P))), pl.fit_plane_lsq(P),
                               atol=1e-9)


@pytest.mark.parametrize("name", ["blocks_8cm@+0", "ramp_25_far@+15", "floor@+0"])
def test_msac_early_exit_finds_the_plane_of_all_hypotheses(name):
    # The adaptive bound stops the consensus early; the support plane it finds
    # is the one all 128 hypotheses give, within the L1 fit's tolerance.
    from modrob_drake.perception import features as ft
    from modrob_drake.perception import plane as pl
    from modrob_drake.perception.edges import _patch_axes

    P, cam, _ = _cloud(name)
    P = ft._clean_points(P, 8192)
    sigma, rays = ft.point_sigma(P, cam)
    cell = ft._cell_side(_patch_axes(P[:, :2])[1], 1.0, len(P), np.inf,
                         sf.load_rules()["feature_params"])
    early = pl.fit_support_plane(P, sigma, rays, cell_m=cell)
    full = pl.fit_support_plane(P, sigma, rays, cell_m=cell, confidence=1.0)
    assert early is not None and full is not None
    assert math.degrees(math.acos(min(1.0, abs(early[0][:3] @ full[0][:3])))) < 0.2
    assert abs(early[1] - full[1]) < 0.05


def test_rules_passed_again_are_revalidated_when_changed():
    P, cam, _ = _cloud("blocks_2cm@+0")
    rules = sf.load_rules()
    first = sf.estimate_surface(P, rules=rules, camera_position_W=cam)
    assert sf.estimate_surface(P, rules=rules, camera_position_W=cam).height_type \
        == first.height_type
    rules["small_min_m"] = first.features["height_m"] + 0.001    # now below the threshold
    assert sf.estimate_surface(P, rules=rules, camera_position_W=cam).height_type == "flat"
    rules["small_min_m"] = "x"
    with pytest.raises(ValueError, match="small_min_m"):
        sf.estimate_surface(P, rules=rules, camera_position_W=cam)
    with pytest.raises(ValueError, match="support_confidence"):
        sf.load_rules({**sf.load_rules(), "feature_params": {"support_confidence": 1.5}})


def test_method_is_validated_and_huge_coordinates_are_a_value_error():
    P, cam, _ = _cloud("floor@+0")
    with pytest.raises(ValueError, match="method"):
        sf.estimate_surface(P, method="ransac")
    with pytest.raises(ValueError, match="points_W"):
        sf.estimate_surface(P * 1e12)


@pytest.mark.parametrize("name", ["stairs_2cm@+15", "stairs_12cm@-15", "arc_12cm@+0"])
def test_stairs_and_arcs_keep_their_classes(name):
    P, cam, truth = _cloud(name)
    est = sf.estimate_surface(P, camera_position_W=cam)
    assert (est.slope_type, est.height_type) == (truth["slope_type"], truth["height_type"])


def test_family_is_seeded_and_covers_its_table(tmp_path):
    a = fam.draw_family_surface(3, 5)
    b = fam.draw_family_surface(3, 5)
    assert np.array_equal(a.X_WC, b.X_WC) and a.truth == b.truth
    truths = [fam.draw_family_surface(0, i).truth for i in range(12)]
    assert [t["category"] for t in truths] == [c for c, _ in fam.FAMILY_CATEGORIES]
    for t, (_, height) in zip(truths, fam.FAMILY_CATEGORIES):
        assert t["height_type"] == height
        amp = t["params"].get("step_height", t["params"].get("rise",
                                                             t["params"]["height_amplitude"]))
        # SPEC §2 table with margins: small 1.2-2.8 cm, significant >= 5.5 cm.
        assert (amp == 0.0) if height == "flat" else (
            0.012 <= amp <= 0.028 if height == "small" else amp >= 0.055)
        if t["slope_type"] == "inclined" and "tilt_deg" in t["params"]:
            assert t["params"]["tilt_deg"] >= 6.0
        if t["slope_type"] == "variable":
            assert t["params"]["turn_deg"] >= 12.0
    m = fam.make_family_dataset(tmp_path / "fam", surfaces=3, seed=4, resolution=(212, 120),
                                progress=False)
    assert m["family"] == "independent" and len(m["surfaces"]) == 3
    from modrob_drake.perception.dataset_eval import evaluate_dataset
    res = evaluate_dataset(tmp_path / "fam", json_out=tmp_path / "e.json")
    saved = json.loads((tmp_path / "e.json").read_text())
    assert set(saved["by_range"]) == {"0.3-1", "1-2", "2-3", ">3"}
    assert sum(b["n"] for b in res["by_range"].values()) == 3
    assert saved["config"]["family"] == "independent" and saved["config"]["method"] == "robust"


def test_fuse_group_votes_only_among_estimates_of_the_same_place():
    from modrob_drake.systems.surface_classifier import fuse_group

    a, b = (1.0, -0.5, 1.6, 0.5), (3.0, -0.5, 3.6, 0.5)        # two patches
    hist = [(a, (1, 3)), (a, (1, 1)), (a, (1, 3)), (a, (1, 2)), (a, (1, 3))]
    assert fuse_group(hist) == (1, 3)                            # flicker voted away
    assert fuse_group(hist[:2], previous=(1, 1)) == (1, 1)       # a tie keeps the previous
    assert fuse_group(hist[:2]) == (1, 1)                        # ... else the latest's
    # A new place is reported from its first estimate: the five estimates of
    # the other patch do not vote, however many they are ...
    new = hist + [(b, (2, 2))]
    assert fuse_group(new, previous=(1, 3)) == (2, 2)
    # ... and its own estimates vote among themselves (a shifted box of the
    # same patch is the same place).
    b2 = (3.1, -0.5, 3.7, 0.5)
    assert fuse_group(new + [(b2, (2, 3)), (b, (2, 2))]) == (2, 2)
    assert fuse_group(new + [(b2, (2, 3))], previous=(2, 2)) == (2, 2)   # tie: kept
    # Back on the first patch: its old estimates vote again, b's do not.
    assert fuse_group(new + [(b, (2, 2)), (a, (1, 1))]) == (1, 3)
    with pytest.raises(ValueError, match="history"):
        fuse_group([])


def test_fusion_keyed_by_the_look_ahead_point():
    from modrob_drake.systems.surface_classifier import fuse_place, lookahead_point

    a, b = (1.0, -0.5, 1.6, 0.5), (1.6, -0.5, 2.2, 0.5)        # adjacent patches
    # The camera sways: frames alternate between the two patches ...
    hist = [(a, (1, 3)), (b, (1, 2)), (a, (1, 3)), (b, (2, 2)), (a, (1, 1)), (b, (1, 2))]
    # ... the look-ahead point decides the place: only its estimates vote.
    assert fuse_place(hist, point_xy=(1.3, 0.0)) == ((1, 3), 4)
    assert fuse_place(hist, point_xy=(1.9, 0.0)) == ((1, 2), 5)
    # Without a look-ahead point (or none of the boxes holds it): the latest's place.
    assert fuse_place(hist) == ((1, 2), 5)
    assert fuse_place(hist, point_xy=(5.0, 0.0)) == ((1, 2), 5)
    # The look-ahead point: mean pose + distance along the mean heading (the
    # sway of the camera averages out).
    poses = [(0.5, 0.1, 1.0, 0.2), (0.7, -0.1, 1.0, -0.2)]
    np.testing.assert_allclose(lookahead_point(poses, 0.5), (1.1, 0.0))


def test_flicker_report_counts_changes_against_the_surface_ahead(tmp_path):
    from modrob_drake.perception.loop import flicker_report

    course = {"patches": [{"bounds": [[0.0, -0.5, 0], [1.0, 0.5, 0]], "group": [1, 3]},
                          {"bounds": [[1.2, -0.5, 0], [2.2, 0.5, 0]], "group": [1, 2]}]}
    (tmp_path / "course.json").write_text(json.dumps(course))
    t = np.arange(0, 20.01, 0.2)
    x = 0.1 * t                                                   # 2 m in 20 s
    (tmp_path / "trajectory.csv").write_text(
        "t,com_x,com_y\n" + "".join(f"{a},{b},0\n" for a, b in zip(t, x)))
    rows = ["t,slope_deg,U_seen,V_seen,speed,x_min_seen,y_min_seen,x_max_seen,y_max_seen"]
    for tk, xk in zip(t, x):
        ahead = xk + 0.8
        g = (1, 3) if ahead <= 1.0 else (1, 2)
        if ahead > 1.0 and tk < 4.0:                  # seen 1 s late
            g = (1, 3)
        if abs(tk - 10.0) < 1e-9:                     # one flicker
            g = (2, 2)
        rows.append(f"{tk},0,{g[0]},{g[1]},0.1,{xk + 0.5},-0.5,{xk + 1.0},0.5")
    (tmp_path / "timeline.csv").write_text("\n".join(rows) + "\n")
    r = flicker_report(tmp_path, tmp_path / "course.json")
    assert r["true_changes"] == 1 and r["route_changes"] == 1
    assert r["seen_changes"] == 3 and r["ratio"] == 3.0
    assert r["delays_s"] == [pytest.approx(1.8)]
    assert r["distance_m"] == pytest.approx(2.0)


def test_calls_without_progress_print_nothing_and_leave_tqdm_auto_unimported(tmp_path):
    """tqdm.auto warns (with the site-packages path) when imported in a notebook without
    ipywidgets; a call with ``progress=False`` must not import it, so prints nothing."""
    import subprocess
    import sys
    code = (
        "import sys\n"
        "from modrob_drake.perception.family import make_family_dataset\n"
        "from modrob_drake.perception.dataset_eval import evaluate_dataset\n"
        f"make_family_dataset({str(tmp_path / 'fam')!r}, surfaces=2, seed=0, "
        "resolution=(106, 60), progress=False)\n"
        f"r = evaluate_dataset({str(tmp_path / 'fam')!r}, progress=False)\n"
        "assert r['n_surfaces'] == 2\n"
        "print('tqdm.auto' in sys.modules)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "False"
    assert res.stderr == ""
