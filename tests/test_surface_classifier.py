"""The SurfaceClassifier system (SPEC §2) in Drake diagrams: a D435 rendering a
course, the classifier's outputs, degenerate frames, Meshcat drawing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I

from modrob_drake.perception import camera as cam
from modrob_drake.perception.surface import SurfaceEstimate
from modrob_drake.systems.surface_classifier import (SurfaceClassifier, add_camera_and_classifier,
                                                     draw_estimate, select_target_label)
from modrob_drake.terrain import Course, assign_render_labels, load_sidecar, stairs


def _build(tmp_path, X_WC, *, noise=True, classifier_kwargs=None, after_finalize=True):
    course = Course([stairs(1, 0.8, 3, 0.06, 0.22)], margin=3.0)
    course.write(tmp_path / "c")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    Parser(plant).AddModels(str(tmp_path / "c" / "model.sdf"))
    assign_render_labels(plant, scene_graph, load_sidecar(tmp_path / "c"))
    if after_finalize:
        plant.Finalize()
    handles = add_camera_and_classifier(
        builder, plant, scene_graph, parent_body=plant.world_body(), X_BC=X_WC,
        config=cam.D435Config(noise=noise, seed=3), classifier_kwargs=classifier_kwargs)
    if not after_finalize:
        plant.Finalize()
    diagram = builder.Build()
    return diagram, handles


def _level_camera(p, yaw=0.0, pitch_up=0.0):
    R = cam.R_WC_horizontal(yaw)
    if pitch_up:
        from pydrake.math import RotationMatrix
        R = R @ RotationMatrix.MakeXRotation(pitch_up)     # about the camera's x (right) axis
    return RigidTransform(R, p)


def test_classifier_in_a_diagram_outputs_estimate_and_vector(tmp_path):
    diagram, h = _build(tmp_path, _level_camera([-0.9, 0.0, 0.25]), after_finalize=False)
    clf = h["classifier"]
    sim = Simulator(diagram)
    ctx = clf.GetMyContextFromRoot(sim.get_context())
    # before the first update: None / NaN
    assert clf.get_estimate_output_port().Eval(ctx) is None
    assert np.isnan(clf.get_vector_output_port().Eval(ctx)).all()
    assert np.isnan(clf.get_extent_output_port().Eval(ctx)).all()
    sim.AdvanceTo(0.3)                                   # updates at t = 0 and 0.2
    ctx = clf.GetMyContextFromRoot(sim.get_context())
    est = clf.get_estimate_output_port().Eval(ctx)
    assert isinstance(est, SurfaceEstimate)
    assert (est.slope_type, est.height_type) == ("inclined", "significant")
    vec = clf.get_vector_output_port().Eval(ctx)
    assert vec.shape == (7,)
    np.testing.assert_allclose(vec, [est.slope_deg, 1, 3, *est.plane])
    assert 10.0 < vec[0] < 25.0                          # atan(6/22) = 15.3°
    # The area is the world xy box of P1..P4, ahead of the camera at x = -0.9.
    box = clf.get_extent_output_port().Eval(ctx)
    xy = est.edge_points[:, :2]
    np.testing.assert_allclose(box, [*xy.min(axis=0), *xy.max(axis=0)])
    assert box[0] > -0.5 and box[2] > box[0] and box[3] > box[1]
    assert box[0] <= est.center[0] <= box[2]
    updates, failures, num_points = clf.get_status_output_port().Eval(ctx)
    assert (updates, failures) == (2, 0) and num_points > 1000
    assert h["noise"] is not None and clf.period == pytest.approx(0.2)


def test_sky_frame_does_not_crash_and_keeps_nan(tmp_path):
    diagram, h = _build(tmp_path, _level_camera([-0.9, 0.0, 0.25], pitch_up=math.radians(80)))
    clf = h["classifier"]
    sim = Simulator(diagram)
    sim.AdvanceTo(0.45)
    ctx = clf.GetMyContextFromRoot(sim.get_context())
    assert clf.get_estimate_output_port().Eval(ctx) is None
    assert np.isnan(clf.get_vector_output_port().Eval(ctx)).all()
    updates, failures, _ = clf.get_status_output_port().Eval(ctx)
    assert updates == 3 and failures == 3
    assert "label" in clf.get_state(ctx).last_error


def _plane_depth(info, X_WC, normal, D):
    u, v = np.meshgrid(np.arange(info.width()), np.arange(info.height()))
    rays = np.stack(((u - info.center_x()) / info.focal_x(),
                     (v - info.center_y()) / info.focal_y(), np.ones(u.shape)), axis=-1)
    R = X_WC.rotation().matrix()
    with np.errstate(divide="ignore", invalid="ignore"):
        z = -(normal @ X_WC.translation() + D) / (rays @ (R.T @ normal))
    return np.where(np.isfinite(z) & (z > 0) & (z < 10), z, np.inf).astype(np.float32)


def test_degenerate_frame_keeps_the_previous_estimate():
    config = cam.D435Config(noise=False)
    info = config.camera_info()
    clf = SurfaceClassifier(info, period=0.1, mask_source="label", target_label=1001)
    ctx = clf.CreateDefaultContext()
    X = _level_camera([0.0, 0.0, 0.3])
    depth = ImageDepth32F(info.width(), info.height())
    depth.mutable_data[:, :, 0] = _plane_depth(info, X, np.array([0.0, 0.0, 1.0]), 0.0)
    label = ImageLabel16I(info.width(), info.height())
    label.mutable_data[:, :, 0] = np.where(np.isfinite(depth.data[:, :, 0]), 1001, 32766)
    clf.get_depth_input_port().FixValue(ctx, depth)
    clf.get_label_input_port().FixValue(ctx, label)
    clf.get_pose_input_port().FixValue(ctx, X)
    sim = Simulator(clf, ctx)
    sim.AdvanceTo(0.05)                                  # update at t = 0
    first = clf.get_estimate_output_port().Eval(sim.get_context())
    assert (first.slope_type, first.height_type) == ("horizontal", "flat")
    empty = ImageDepth32F(info.width(), info.height())   # all invalid (0)
    clf.get_depth_input_port().FixValue(sim.get_mutable_context(), empty)
    sim.AdvanceTo(0.25)                                  # updates at 0.1, 0.2 fail
    ctx = sim.get_context()
    assert clf.get_estimate_output_port().Eval(ctx) is first
    np.testing.assert_allclose(clf.get_vector_output_port().Eval(ctx)[3:], first.plane)
    assert tuple(clf.get_status_output_port().Eval(ctx)[:2]) == (3, 2)


def test_select_target_label_and_validation():
    lab = np.full((240, 424), 32766, dtype=np.int16)
    lab[120:, :] = 1000                                   # ground
    lab[150:, 150:300] = 1002                             # the patch ahead
    lab[200:, 100:130] = 1001                             # another patch, off-centre
    lab[220:, 200:220] = 5                                # the robot
    assert select_target_label(lab) == 1002
    assert select_target_label(np.full((240, 424), 1000, dtype=np.int16)) is None
    # A consistent look-ahead patch: the one seen at the look-ahead depth,
    # not the one that happens to cover most pixels.
    lab[120:150, 106:318] = 1003                          # a farther patch, fewer pixels
    depth = np.full((240, 424), 3.0)
    depth[120:150], depth[150:] = 1.2, 0.5
    assert select_target_label(lab, depth=depth) == 1002  # no look-ahead: most pixels
    assert select_target_label(lab, depth=depth, lookahead_m=0.5) == 1002
    assert select_target_label(lab, depth=depth, lookahead_m=1.1) == 1003
    assert select_target_label(lab, depth=depth, lookahead_m=2.5) == 1003   # nearest to it
    with pytest.raises(ValueError, match="depth"):
        select_target_label(lab, depth=depth[:100], lookahead_m=0.5)
    info = cam.D435Config().camera_info()
    for bad in ({"period": 0.0}, {"K": 0}, {"model": "fisheye"}, {"mask_source": "depth"},
                {"target_label": 40000}, {"noise": "yes"}, {"mask_source": "net"},
                {"lookahead_m": 0.0}, {"lookahead_m": float("nan")}):
        with pytest.raises(ValueError):
            SurfaceClassifier(info, **bad)


def test_draw_estimate_in_meshcat():
    rng = np.random.default_rng(0)
    P = np.column_stack((rng.uniform(0, 1, 3000), rng.uniform(-0.4, 0.4, 3000),
                         np.zeros(3000)))
    from modrob_drake.perception.surface import estimate_surface
    est = estimate_surface(P)
    meshcat = Meshcat()
    draw_estimate(meshcat, est, "se", time=0.0)
    assert meshcat.HasPath("se/plane/horizontal-flat") and meshcat.HasPath("se/P4")
    draw_estimate(meshcat, None, "se")
    with pytest.raises(ValueError):
        draw_estimate(meshcat, "flat", "se")


def test_depth_noise_system_is_seeded_by_time():
    config = cam.D435Config(width=64, height=48, seed=4, invalid_fraction=0.05)
    sys_ = cam.DepthNoise(config)
    ctx = sys_.CreateDefaultContext()
    img = ImageDepth32F(64, 48)
    img.mutable_data[:, :, 0] = 2.0
    img.mutable_data[0, :, 0] = np.inf                  # too far: the D435 reads 0
    sys_.get_input_port_depth().FixValue(ctx, img)
    a = np.array(sys_.get_output_port_depth().Eval(ctx).data)[:, :, 0]
    b = np.array(sys_.get_output_port_depth().Eval(ctx).data)[:, :, 0]
    assert np.array_equal(a, b) and np.all(a[0] == 0)
    body = a[1:]
    assert 0 < np.mean(body == 0) < 0.15 and 0.002 < body[body > 0].std() < 0.03
    ctx.SetTime(0.2)
    c = np.array(sys_.get_output_port_depth().Eval(ctx).data)[:, :, 0]
    assert not np.array_equal(a, c)
    exact = cam.DepthNoise(cam.D435Config(width=64, height=48, noise=False))
    ctx2 = exact.CreateDefaultContext()
    exact.get_input_port_depth().FixValue(ctx2, img)
    e = np.array(exact.get_output_port_depth().Eval(ctx2).data)[:, :, 0]
    assert np.all(e[1:] == 2.0) and np.all(e[0] == 0)
