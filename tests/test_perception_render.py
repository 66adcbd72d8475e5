"""Rendering half of the surface classifier (SPEC §2): Drake's RenderEngineVtk
images against the geometric core, the dataset writer, the perception CLI.

Renders are small scenes of one patch and a ground box (``SceneRenderer``);
each test builds what it needs (a diagram costs ~0.1 s, a frame ~0.01 s).
"""

from __future__ import annotations

import argparse
import json
import math
import os

import numpy as np
import pytest
from pydrake.systems.sensors import CameraInfo

from modrob_drake.perception import camera as cam
from modrob_drake.perception import dataset as ds
from modrob_drake.perception.geometry import d435_depth_noise, points_from_depth
from modrob_drake.perception.surface import estimate_surface
from modrob_drake.terrain import Course, planar_patch, stairs

TILT_DEG = 20.0
W, H = 424, 240


def _ramp(tilt_deg=TILT_DEG, width=1.2, run=1.0):
    t = math.radians(tilt_deg)
    n = np.array([-math.sin(t), 0.0, math.cos(t)])
    patch = planar_patch(n, (0.0, width / 2, 0.0), (0.0, -width / 2, 0.0),
                         [(width, run / math.cos(t)), (0.0, run / math.cos(t))])
    return patch, n        # plane n·p = 0 through P1 = (0, w/2, 0)


def _X_WC(p, yaw=0.0):
    X = np.eye(4)
    X[:3, :3] = cam.R_WC_horizontal(yaw).matrix()
    X[:3, 3] = p
    return X


@pytest.fixture(scope="module")
def ramp_render(tmp_path_factory):
    patch, n = _ramp()
    d = tmp_path_factory.mktemp("ramp") / "course"
    Course([patch], margin=3.0).write(d)
    config = cam.D435Config()
    renderer = ds.SceneRenderer(d, config)
    X = _X_WC([-0.6, 0.05, 0.25], yaw=0.1)
    depth, rgb, label = renderer.render(X)
    return {"dir": d, "n": n, "X": X, "depth": depth, "rgb": rgb, "label": label,
            "config": config}


# --------------------------------------------------------------------------
# camera
# --------------------------------------------------------------------------


def test_d435_config_both_fields_of_view_hold_and_validates():
    c = cam.D435Config()
    info = c.camera_info()
    assert math.degrees(info.fov_x()) == pytest.approx(87.0, abs=1e-9)
    assert math.degrees(info.fov_y()) == pytest.approx(58.0, abs=1e-9)
    assert (info.center_x(), info.center_y()) == (W / 2 - 0.5, H / 2 - 0.5)
    r = c.render_camera_info()
    assert r.center_x() - info.center_x() == pytest.approx(cam.RENDER_PIXEL_OFFSET)
    for bad in ({"width": 0}, {"fov_x_deg": 190.0}, {"z_near": 11.0}, {"invalid_fraction": 2.0},
                {"seed": -1}, {"clipping_near": 0.5}):
        with pytest.raises(ValueError):
            cam.D435Config(**bad)


def test_horizontal_mount_axes():
    X = cam.X_BC_horizontal([0.1, 0.0, 0.2], yaw=0.0)
    R = X.rotation().matrix()
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)   # optical axis forward
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-12)  # image x right
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-12)  # image y down
    with pytest.raises(ValueError):
        cam.X_BC_horizontal([0.0, 0.0])


# --------------------------------------------------------------------------
# rendered geometry vs the pinhole model
# --------------------------------------------------------------------------


def test_rendered_plane_back_projects_onto_the_plane(ramp_render):
    """Pixel-centre convention against Drake's renderer. With the images
    rendered through ``render_camera_info()`` the pinhole back-projection with
    ``camera_info()`` (centre of pixel (0, 0) at (0, 0), c = W/2 − 0.5) puts
    the ramp's pixels on its plane to < 0.3 mm; the same depth read with the
    principal point half a pixel off (what the uncorrected renderer does) is
    millimetres off."""
    r = ramp_render
    mask = r["label"] == 1001
    assert mask.sum() > 20000
    info = r["config"].camera_info()
    P = points_from_depth(r["depth"], info, r["X"], mask=mask)
    dist = np.abs(P @ r["n"])
    assert np.median(dist) < 3e-4 and np.percentile(dist, 99) < 1e-3
    shifted = CameraInfo(W, H, info.focal_x(), info.focal_y(), info.center_x() - 0.5,
                         info.center_y() - 0.5)
    dist_off = np.abs(points_from_depth(r["depth"], shifted, r["X"], mask=mask) @ r["n"])
    assert np.median(dist_off) > 5 * max(np.median(dist), 1e-5)
    assert np.median(dist_off) > 1e-3


def test_uncorrected_renderer_is_half_a_pixel_off(tmp_path):
    """The reason for ``render_camera_info``: a camera handed the nominal
    intrinsics renders a ground row v as the ray through v + 0.5."""
    from pydrake.geometry import (ClippingRange, ColorRenderCamera, DepthRange,
                                  DepthRenderCamera, RenderCameraCore)
    from pydrake.math import RigidTransform

    patch, _ = _ramp()
    Course([patch.translated([9.0, 0.0, 0.0])], margin=9.0).write(tmp_path / "c")
    config = cam.D435Config()
    renderer = ds.SceneRenderer(tmp_path / "c", config)
    info = config.camera_info()
    core = RenderCameraCore(cam.RENDERER_NAME, info, ClippingRange(0.05, 20.0), RigidTransform())
    renderer._depth = DepthRenderCamera(core, DepthRange(0.2, 10.0))
    renderer._color = ColorRenderCamera(core, False)
    h = 0.25
    depth, _, label = renderer.render(_X_WC([0.0, 0.0, h]))
    v, u = np.nonzero((label == 1000) & np.isfinite(depth))
    z = depth[v, u].astype(float)
    below = v > info.center_y() + 5
    top = h + 0.002                                     # the ground's visual top is at −2 mm
    dv = top * info.focal_y() / z[below] - (v[below] - info.center_y())
    assert np.median(dv) == pytest.approx(cam.RENDER_PIXEL_OFFSET, abs=0.02)


def test_report_model_deviates_off_centre_as_predicted(ramp_render):
    """Report eq. (1)–(2) (model="report") on a rendered image: its lateral
    offset from the pinhole point is tan(k(u + 0.5 − W/2))·z − (u − c_x)/f_x·z
    (k = fov_x/W) exactly, ~0 at the image centre and growing towards the
    edges, so the plane no longer holds off-centre."""
    r = ramp_render
    mask = r["label"] == 1001
    info = r["config"].camera_info()
    pin = points_from_depth(r["depth"], info, r["X"], mask=mask, model="pinhole")
    rep = points_from_depth(r["depth"], info, r["X"], mask=mask, model="report")
    v, u = np.nonzero(mask)
    z = r["depth"][v, u].astype(float)
    R = r["X"][:3, :3]
    d_C = (rep - pin) @ R                                  # difference in the camera frame
    k_x, k_y = info.fov_x() / W, info.fov_y() / H
    pred_x = np.tan(k_x * (u + 0.5 - W / 2)) * z - (u - info.center_x()) / info.focal_x() * z
    pred_y = np.tan(k_y * (v + 0.5 - H / 2)) * z - (v - info.center_y()) / info.focal_y() * z
    np.testing.assert_allclose(d_C[:, 0], pred_x, atol=1e-6)
    np.testing.assert_allclose(d_C[:, 1], pred_y, atol=1e-6)
    lateral = np.abs(d_C[:, 0]) / z
    off = np.abs(u - info.center_x())
    assert lateral[off < 2].max() < 2e-3                  # half a pixel from the axis
    assert np.median(lateral[(off > 60) & (off < 120)]) > 0.03     # > 3 cm at 1 m
    # so the ramp's plane no longer holds where the columns are off-centre
    err = np.abs(rep @ r["n"])
    assert np.median(err[off > 60]) > 10 * np.median(np.abs(pin @ r["n"])) + 1e-3


@pytest.mark.parametrize("patch_fn, expected", [
    (lambda: _ramp(15.0, 0.9, 0.9)[0], ("inclined", "flat")),
    (lambda: stairs(1, 0.8, 3, 0.06, 0.22), ("inclined", "significant")),
])
def test_end_to_end_render_classify(tmp_path, patch_fn, expected):
    """Render (Drake diagram) → D435 noise → label mask → points → classes."""
    patch = patch_fn()
    Course([patch], margin=3.0).write(tmp_path / "c")
    config = cam.D435Config()
    depth, _, label = ds.SceneRenderer(tmp_path / "c", config).render(_X_WC([-0.9, 0.0, 0.25]))
    noisy = d435_depth_noise(depth, np.random.default_rng(0), **config.noise_kwargs())
    P = points_from_depth(noisy, config.camera_info(), _X_WC([-0.9, 0.0, 0.25]),
                          mask=label == 1001)
    est = estimate_surface(P)
    assert (est.slope_type, est.height_type) == expected


# --------------------------------------------------------------------------
# dataset
# --------------------------------------------------------------------------


def test_sample_surface_is_seeded_and_covers_the_table():
    a, b, c = ds.sample_surface(3, 7), ds.sample_surface(3, 7), ds.sample_surface(4, 7)
    assert a.truth == b.truth and np.array_equal(a.X_WC, b.X_WC)
    assert a.truth != c.truth
    groups, kinds = set(), set()
    for i in range(len(ds.CATEGORIES)):
        t = ds.sample_surface(0, i).truth
        groups.add(tuple(t["group"]))
        kinds.add((t["category"], t["height_type"]))
        R = ds.sample_surface(0, i).X_WC[:3, :3]
        assert abs(R[2, 2]) < 1e-12                   # optical axis horizontal
    assert groups == {(1, 1), (1, 2), (1, 3), (2, 2), (2, 3)}
    assert kinds == set(ds.CATEGORIES)
    with pytest.raises(ValueError):
        ds.sample_surface(-1, 0)


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "set"
    ds.make_dataset(out, surfaces=3, seed=11, resolution=(96, 64), progress=False)
    return out


def test_make_dataset_is_seeded(tiny_dataset, tmp_path):
    again = tmp_path / "again"
    ds.make_dataset(again, surfaces=3, seed=11, resolution=(96, 64), progress=False)
    other = tmp_path / "other"
    ds.make_dataset(other, surfaces=3, seed=12, resolution=(96, 64), progress=False)
    m1, m2 = ds.load_manifest(tiny_dataset), ds.load_manifest(again)
    assert m1["surfaces"] == m2["surfaces"] and m1["n_surfaces"] == 3
    for f1, f2, f3 in zip(ds.list_samples(tiny_dataset), ds.list_samples(again),
                          ds.list_samples(other)):
        a, b, c = ds.load_sample(f1), ds.load_sample(f2), ds.load_sample(f3)
        assert a["truth"] == b["truth"] and np.array_equal(a["X_WC"], b["X_WC"])
        assert np.array_equal(a["depth_noisy"], b["depth_noisy"])
        assert a["truth"] != c["truth"]
        assert a["rgb"].dtype == np.uint8 and a["rgb"].shape == (64, 96, 3)
        assert a["label"].shape == (64, 96) and a["depth"].dtype == np.float32
        assert set(a["truth"]) >= {"slope_type", "height_type", "group", "slope_deg", "label"}


def test_make_dataset_leaves_nothing_half_written(tmp_path, monkeypatch):
    calls = {"n": 0}
    real = ds._render_sample

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("renderer died")
        return real(*args, **kwargs)

    monkeypatch.setattr(ds, "_render_sample", flaky)
    out = tmp_path / "set"
    with pytest.raises(RuntimeError):
        ds.make_dataset(out, surfaces=3, seed=1, resolution=(64, 48), progress=False)
    assert not out.exists() and os.listdir(tmp_path) == []
    # an existing dataset stays as it was
    out.mkdir()
    (out / "keep.txt").write_text("old")
    calls["n"] = 0
    with pytest.raises(ValueError, match="keep.txt.*--force"):  # refused before rendering
        ds.make_dataset(out, surfaces=3, seed=1, resolution=(64, 48), progress=False)
    assert calls["n"] == 0
    with pytest.raises(RuntimeError):
        ds.make_dataset(out, surfaces=3, seed=1, resolution=(64, 48), progress=False, force=True)
    assert sorted(os.listdir(tmp_path)) == ["set"] and os.listdir(out) == ["keep.txt"]


def test_evaluate_and_calibrate_dataset(tiny_dataset, tmp_path):
    res = ds.evaluate_dataset(tiny_dataset, json_out=tmp_path / "r.json", plots_dir=tmp_path / "p")
    on_disk = json.loads((tmp_path / "r.json").read_text())
    for key in ("both_correct", "slope_only", "height_only", "neither", "slope", "height",
                "slope_error_deg", "n_surfaces"):
        assert key in on_disk
    assert res["n_surfaces"] == 3
    assert sum(res[k] for k in ("both_correct", "slope_only", "height_only", "neither")) == \
        pytest.approx(1.0)
    assert len(list((tmp_path / "p").glob("*.png"))) == 3
    rules = ds.calibrate(tiny_dataset, tmp_path / "rules.json")
    assert rules["calibration"]["seed"] == 11 and rules["calibration"]["set_size"] == 3
    assert json.loads((tmp_path / "rules.json").read_text())["calibration"]["seed"] == 11
    with pytest.raises(ValueError):
        ds.evaluate_dataset(tiny_dataset, model="fisheye")
    with pytest.raises(ValueError):
        ds.evaluate_dataset(tmp_path)                   # no manifest


# --------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------


def _parse(argv):
    from modrob_drake.perception.cli import register

    parser = argparse.ArgumentParser(prog="modrob")
    register(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def test_cli_commands_and_errors(tiny_dataset, tmp_path, capsys):
    from modrob_drake.cli import CliError

    args = _parse(["perception", "eval", "--data", str(tiny_dataset), "--json",
                   str(tmp_path / "e.json"), "--model", "report", "--quiet"])
    assert args.func(args) == 0
    assert json.loads((tmp_path / "e.json").read_text())["config"]["model"] == "report"
    assert "both correct" in capsys.readouterr().out
    args = _parse(["perception", "calibrate", "--data", str(tiny_dataset), "--out",
                   str(tmp_path / "rules.json"), "--quiet"])
    assert args.func(args) == 0 and (tmp_path / "rules.json").is_file()
    args = _parse(["perception", "eval", "--data", str(tmp_path / "nothing"), "--json",
                   str(tmp_path / "x.json")])
    with pytest.raises(CliError) as err:
        args.func(args)
    assert err.value.code == 2 and "\n" not in str(err.value)
    args = _parse(["perception", "eval", "--data", str(tiny_dataset), "--json",
                   str(tmp_path / "x.json"), "--rules", str(tmp_path / "missing.json")])
    with pytest.raises(CliError):
        args.func(args)
    with pytest.raises(SystemExit):
        _parse(["perception", "dataset", "--surfaces", "0", "--seed", "1", "--out", "x"])
