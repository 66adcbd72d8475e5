"""Training, weights files, LM refinement, Table 3 evaluation and the IK system (SPEC §3)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from modrob_drake.formation import ModuleSpec, manipulator
from modrob_drake.kinematics import (DrakeChainFk, LearnedIkModel, chain_fk, evaluate_ik,
                                     evaluation_tuples, fit_ik, generate_samples, refine_ik,
                                     train_ik)


@pytest.fixture(scope="module")
def m2_model(tmp_path_factory):
    """A small manipulator-2 network (few epochs, ~1000 tuples): a few seconds."""
    d = tmp_path_factory.mktemp("ik")
    report = train_ik("manipulator-2", samples=1000, seed=0, out=d / "m2.pt", epochs_max=25,
                      hidden=(32, 32, 32), progress=False,
                      learning_curve_png=d / "m2.png", num_threads=1)
    return report


@pytest.fixture(scope="module")
def m3_model(tmp_path_factory):
    """A rough manipulator-3 network: a start for the refinement, not an answer."""
    d = tmp_path_factory.mktemp("ik3")
    return train_ik("manipulator-3", samples=1000, seed=1, out=d / "m3.pt", epochs_max=8,
                    hidden=(32, 32, 32), dropout=0.0, progress=False, num_threads=1)


def test_small_training_beats_a_constant_predictor(m2_model):
    ik = LearnedIkModel.load(m2_model.path)
    f = manipulator(2)
    q_true = evaluation_tuples(f, 500, seed=0)
    p = chain_fk(f).end_point(q_true)
    net_mae = np.abs(ik.predict(p) - q_true).mean()
    # Best constant predictor under MAE: the training angles' median (≈ 0 for uniform angles).
    train = generate_samples(f, tuples=1000, seed=0, children=False)[f.name]
    const_mae = np.abs(np.median(train.q, axis=0) - q_true).mean()
    assert net_mae < 0.15 * const_mae
    assert 1 <= m2_model.chosen_epochs <= 25
    assert m2_model.num_samples < 1000  # de-duplicated
    assert m2_model.learning_curve_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_weights_file_loads_safely_and_holds_the_metadata(m2_model):
    blob = torch.load(m2_model.path, weights_only=True)
    meta = blob["meta"]
    assert meta["formation"] == "manipulator-2"
    assert meta["joint_names"] == ["m0_joint", "m1_joint"]
    assert meta["hidden"] == [32, 32, 32]
    tr = meta["training"]
    assert len(tr["cv_mean_val_mae_deg"]) == 25
    assert tr["chosen_epochs"] == int(np.argmin(tr["cv_mean_val_mae_deg"])) + 1
    assert tr["training_mae_deg"] > 0 and tr["training_time_s"] > 0


def test_weights_of_another_formation_are_rejected(m2_model, tmp_path):
    with pytest.raises(ValueError, match="manipulator-2.*manipulator-3"):
        LearnedIkModel.load(m2_model.path, "manipulator-3")
    with pytest.raises(ValueError, match="snake-2"):
        LearnedIkModel.load(m2_model.path, "snake-2")  # same joints, another formation
    with pytest.raises(ValueError, match="module_size"):
        LearnedIkModel.load(m2_model.path, manipulator(2, ModuleSpec(size=0.12)))
    junk = tmp_path / "junk.pt"
    torch.save({"hello": torch.zeros(2)}, junk)
    with pytest.raises(ValueError, match="not a learned-IK weights file"):
        LearnedIkModel.load(junk)


def test_fit_is_seeded():
    s = generate_samples("manipulator-2", tuples=200, seed=3, children=False)["manipulator-2"]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        a = fit_ik(s, hidden=(8, 8), epochs_max=3, folds=2, seed=3)
        b = fit_ik(s, hidden=(8, 8), epochs_max=3, folds=2, seed=3)
        c = fit_ik(s, hidden=(8, 8), epochs_max=3, folds=2, seed=4)
    finally:
        torch.set_num_threads(threads)
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, b.model.state_dict()[k])
    assert not all(torch.equal(v, c.model.state_dict()[k])
                   for k, v in a.model.state_dict().items())


def test_refinement_reaches_reachable_targets(m3_model):
    ik = LearnedIkModel.load(m3_model.path, "manipulator-3")
    f = ik.formation
    q_true = evaluation_tuples(f, 300, seed=2)
    p = ik.chain.end_point(q_true)
    raw = ik.solve(p)
    res = ik.solve(p, refine=True)
    assert raw.converged.mean() < 0.05  # the rough net alone is not there
    assert res.converged.all()
    assert res.position_error.max() <= 1e-6
    assert np.all(np.abs(res.q) <= f.module.joint_limit)
    # Independent check of the reported error with Drake's FK.
    p_drake = DrakeChainFk(f).end_point(res.q)
    np.testing.assert_allclose(np.linalg.norm(p_drake - p, axis=1), res.position_error,
                               atol=1e-12)


def test_unreachable_target_returns_closest_and_is_flagged(m3_model):
    ik = LearnedIkModel.load(m3_model.path)
    f = ik.formation
    reach = 2.5 * f.module.size
    far = np.array([[1.0, 0.0, 0.0], [0.0, -0.6, 0.3]])
    behind = np.array([[-0.15, 0.0, 0.0]])  # behind the base: needs yaw beyond ±90°
    ok = ik.chain.end_point(np.array([0.3, -0.4, 0.8]))
    res = ik.solve(np.vstack([far, behind, ok]), refine=True)
    assert res.converged.tolist() == [False, False, False, True]
    # The far targets: the arm beyond the yaw joint stretched towards them — the
    # closest point is 1.5 modules from the pitch joint (one module from the yaw axis,
    # yaw clamped to -90° for the second target).
    s = f.module.size
    shoulder = np.array([[s, 0.0, 0.0], [0.0, -s, 0.0]])
    np.testing.assert_allclose(res.position_error[:2],
                               np.linalg.norm(far - shoulder, axis=1) - (reach - s), atol=1e-6)
    assert np.all(np.abs(res.q) <= f.module.joint_limit)


def test_refine_ik_clamps_a_start_outside_the_limits():
    chain = chain_fk("manipulator-2")
    p = chain.end_point(np.array([0.4, 1.2]))
    res = refine_ik(chain, p, np.array([[3.0, -3.0]]))
    assert np.all(np.abs(res.q) <= chain.formation.module.joint_limit)
    assert res.converged[0]


def test_evaluate_ik_reports_table3(m3_model):
    out = evaluate_ik("manipulator-3", m3_model.path, tuples=200, seed=0)
    for key in ("angle_mae_deg", "position_mae_m", "position_max_m", "refined_position_mae_m",
                "refined_position_max_m", "refined_success_rate", "time_per_target_ms"):
        assert key in out
    assert out["position_max_m"] >= out["position_mae_m"] > 0
    assert out["refined_position_max_m"] <= 1e-6 < out["position_mae_m"]
    assert out["refined_success_rate"] == 1.0
    assert set(out["time_per_target_ms"]) == {"raw", "refined", "refined_single"}
    assert out["targets"] == "canonical" == out["training"]["targets"]
    # The net answers the canonical branch: closer to it than to the drawn tuples.
    assert out["canonical_angle_mae_deg"] < out["angle_mae_deg"]


@pytest.mark.parametrize("name", ["manipulator-1", "manipulator-2", "manipulator-3", "snake-3"])
def test_single_target_refinement_is_the_batched_iteration(name):
    from modrob_drake.kinematics import refine_single

    chain = chain_fk(name)
    f = chain.formation
    q_true = evaluation_tuples(f, 60, seed=5)
    p = chain.end_point(q_true)
    rng = np.random.default_rng(0)
    q0 = q_true + rng.normal(0.0, 0.3, q_true.shape)  # some starts outside the limits
    p[0] = [1.0, 0.0, 0.0]  # unreachable
    batch = refine_ik(chain, p, q0)  # 60 rows: the numpy batch
    for b in range(p.shape[0]):
        q, err, iters = refine_single(chain, p[b], np.clip(q0[b], chain.lower, chain.upper))
        np.testing.assert_allclose(q, batch.q[b], rtol=0, atol=1e-9)
        assert abs(err - batch.position_error[b]) <= 1e-12
        assert iters == batch.iterations[b]
    # Up to SMALL_BATCH rows refine_ik itself takes the per-row path: same answers.
    few = refine_ik(chain, p[:3], q0[:3])
    np.testing.assert_allclose(few.q, batch.q[:3], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(few.converged, batch.converged[:3])
    assert not batch.converged[0] and batch.converged[1:].mean() > 0.9


def test_numpy_forward_pass_matches_torchs(m3_model):
    """LearnedIkModel runs the network from the .npz copy; torch's own forward pass agrees."""
    from modrob_drake.kinematics.model import load_model_file
    from modrob_drake.kinematics.weights import numpy_weights_path

    assert numpy_weights_path(m3_model.path).is_file()  # written by train_ik beside the .pt
    ik = LearnedIkModel.load(m3_model.path)
    p = ik.chain.end_point(evaluation_tuples(ik.formation, 40, seed=6))
    model, _ = load_model_file(m3_model.path)
    with torch.no_grad():
        y = model(torch.as_tensor(ik.normalization.p_in(p), dtype=torch.float32)).numpy()
    q_torch = np.clip(ik.normalization.q_out(y.astype(float)), ik.lower, ik.upper)
    q_batch = ik.predict(p)
    q_single = np.vstack([ik.predict(pt) for pt in p])
    np.testing.assert_allclose(q_batch, q_torch, rtol=0, atol=1e-5)
    np.testing.assert_allclose(q_single, q_batch, rtol=0, atol=1e-6)
    assert np.abs(q_torch).max() > 0.1


def test_stale_numpy_copy_is_not_used(m2_model, tmp_path):
    """A .npz made from another .pt is ignored: the .pt itself is read (with torch)."""
    import shutil

    from modrob_drake.kinematics.load import load_ik_weights
    from modrob_drake.kinematics.weights import load_numpy_weights

    pt = tmp_path / "m2.pt"
    shutil.copy(m2_model.path, pt)
    shutil.copy(m2_model.path.with_suffix(".npz"), pt.with_suffix(".npz"))
    layers, _ = load_ik_weights(pt)
    blob = torch.load(pt, weights_only=True)
    blob["state_dict"]["net.0.bias"] += 1.0
    torch.save(blob, pt)
    layers2, _ = load_ik_weights(pt)  # the copy is stale now
    np.testing.assert_allclose(layers2[0][1], layers[0][1] + 1.0, rtol=0, atol=1e-6)
    _, _, source = load_numpy_weights(pt.with_suffix(".npz"))
    import hashlib
    assert source != hashlib.sha256(pt.read_bytes()).hexdigest()


def _simulate_manipulator3(ik, p_goal, **kwargs):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from modrob_drake.systems.learned_ik import LearnedIkSystem

    f = ik.formation
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=0.002, discrete_contact_approximation="sap"), builder)
    (inst,) = Parser(plant).AddModelsFromString(f.to_sdf(), "sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("m0", inst))
    plant.Finalize()
    assert np.linalg.norm(plant.gravity_field().gravity_vector()) > 9.0
    ik_sys = builder.AddSystem(LearnedIkSystem(ik, **kwargs))
    src = builder.AddSystem(ConstantVectorSource(p_goal))
    builder.Connect(src.get_output_port(), ik_sys.get_p_target_input_port())
    builder.Connect(ik_sys.get_desired_state_output_port(),
                    plant.get_desired_state_input_port(inst))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(2.0)
    pc = plant.GetMyContextFromRoot(sim.get_context())
    X = plant.CalcRelativeTransform(pc, plant.GetFrameByName("m0", inst),
                                    plant.GetFrameByName("m2_end", inst))
    desired = ik_sys.get_desired_state_output_port().Eval(
        ik_sys.GetMyContextFromRoot(sim.get_context()))
    return np.linalg.norm(X.translation() - p_goal), desired


def test_ik_system_drives_the_manipulator_tip_to_the_target(m3_model):
    ik = LearnedIkModel.load(m3_model.path, "manipulator-3")
    p_goal = ik.chain.end_point(np.array([0.5, -0.6, 0.9]))[0]
    err, desired = _simulate_manipulator3(ik, p_goal, gravity_compensation=True)
    assert desired.shape == (6,)
    np.testing.assert_array_equal(desired[3:], 0.0)
    assert err < 5e-3


def test_gravity_compensation_removes_the_pd_sag(m3_model):
    # The joint PD alone (4 N·m/rad) sags under gravity; the shaped set-point does not.
    ik = LearnedIkModel.load(m3_model.path, "manipulator-3")
    p_goal = ik.chain.end_point(np.array([0.5, -0.6, 0.9]))[0]
    err_plain, desired = _simulate_manipulator3(ik, p_goal)
    err_comp, _ = _simulate_manipulator3(ik, p_goal, gravity_compensation=True)
    # Without compensation the desired state is the exact IK answer itself.
    assert np.linalg.norm(ik.chain.end_point(desired[:3])[0] - p_goal) <= 1e-6
    assert err_plain > 3 * err_comp


def test_ik_system_rejects_bad_arguments(m3_model):
    from modrob_drake.systems.learned_ik import LearnedIkSystem

    ik = LearnedIkModel.load(m3_model.path)
    with pytest.raises(ValueError, match="update_period"):
        LearnedIkSystem(ik, update_period=0.0)
    with pytest.raises(ValueError, match="velocity"):
        LearnedIkSystem(ik, velocity="numeric")


@pytest.mark.parametrize("prefer_warm_start", [True, False])
def test_ik_system_update_picks_as_refining_both_starts(m3_model, prefer_warm_start):
    """The system refines the other start only when the preferred one fails: same answer."""
    from modrob_drake.systems.learned_ik import LearnedIkSystem

    ik = LearnedIkModel.load(m3_model.path)
    system = LearnedIkSystem(ik)
    f = ik.formation
    q_true = evaluation_tuples(f, 40, seed=8)
    p = ik.chain.end_point(q_true)
    p[:3] = [[1.0, 0.0, 0.0], [0.0, -0.6, 0.3], [-0.15, 0.0, 0.0]]  # unreachable
    rng = np.random.default_rng(1)
    # Good warm starts (tracking) and random ones (a jump of the target).
    q_prev = np.where(rng.random((40, 1)) < 0.5, q_true + rng.normal(0, 0.01, q_true.shape),
                      rng.uniform(-1.5, 1.5, q_true.shape))
    for b in range(40):
        starts = np.stack([np.clip(q_prev[b], ik.lower, ik.upper), ik.predict(p[b])[0]])
        both = refine_ik(ik.chain, np.repeat(p[b:b + 1], 2, axis=0), starts, max_iters=50)
        pref = 0 if prefer_warm_start else 1
        want = both.q[pref] if both.converged[pref] else both.q[int(np.argmin(both.position_error))]
        got = system.solve(p[b], q_prev[b], prefer_warm_start=prefer_warm_start)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
