"""Formations: every preset loads and steps (mujoco_menagerie's model_test pattern)."""

import math

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from modrob_drake.builder import add_formation, _add_flat_ground
from modrob_drake.formation import (DEFAULT_PRESETS, Formation, ModuleNode, ModuleSpec,
                                    caterpillar, from_name, manipulator, quadruped, snake)
from pydrake.math import RigidTransform

PRESETS = list(DEFAULT_PRESETS) + ["caterpillar-1", "snake-5"]


def _plant_with(formation, X=None, *, contact="points", time_step=0.004):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=time_step, discrete_contact_approximation="sap"), builder)
    _add_flat_ground(plant, 0.8)
    z = 0.3 if formation.fixed_base else formation.module.size / 2 + 1e-3
    instance = add_formation(plant, formation, X or RigidTransform([0, 0, z]), contact=contact)
    plant.Finalize()
    return builder, plant, instance


@pytest.mark.parametrize("name", PRESETS)
def test_preset_loads_and_steps(name):
    f = from_name(name)
    builder, plant, instance = _plant_with(f)
    n = f.num_joints
    assert plant.num_actuators(instance) == n
    assert plant.num_velocities(instance) == n + (0 if f.fixed_base else 6)
    # Bodies: merged halves, one more than the modules (the root's connector half).
    assert plant.num_bodies() - 1 == f.num_modules + 1
    assert plant.get_desired_state_input_port(instance).size() == 2 * n
    hold = builder.AddSystem(ConstantVectorSource(np.zeros(2 * n)))
    builder.Connect(hold.get_output_port(), plant.get_desired_state_input_port(instance))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(0.5)
    ctx = plant.GetMyContextFromRoot(sim.get_context())
    q = plant.GetPositions(ctx, instance)
    assert np.all(np.isfinite(q))
    p = plant.CalcCenterOfMassPositionInWorld(ctx, [instance])
    if not f.fixed_base:
        # Resting on the ground, not through it, not flying off.
        assert abs(p[2] - f.module.size / 2) < 0.01
    # PD gains hold the joints at the set-point (0) against gravity.
    joints = q if f.fixed_base else q[7:]
    assert np.max(np.abs(joints)) < 0.25


def test_mass_and_joint_limits_in_plant():
    m = ModuleSpec(mass=0.4, joint_limit=math.radians(60))
    f = caterpillar(3, m)
    _, plant, instance = _plant_with(f)
    ctx = plant.CreateDefaultContext()
    total = sum(plant.get_body(b).get_mass(ctx) for b in plant.GetBodyIndices(instance))
    assert total == pytest.approx(3 * 0.4)
    for name in f.joint_names:
        j = plant.GetJointByName(name, instance)
        assert j.position_lower_limits()[0] == pytest.approx(-math.radians(60))
        assert j.position_upper_limits()[0] == pytest.approx(math.radians(60))
        act = plant.GetJointActuatorByName(name, instance)
        assert act.effort_limit() == pytest.approx(m.effort_limit)
        assert act.get_controller_gains().p == pytest.approx(m.kp)


def test_module_end_frames_follow_the_chain():
    f = manipulator(3)
    _, plant, instance = _plant_with(f, RigidTransform())
    ctx = plant.CreateDefaultContext()
    base = plant.GetFrameByName("m0", instance)
    for i in range(3):
        X = plant.GetFrameByName(f"m{i}_end", instance).CalcPose(ctx, base)
        np.testing.assert_allclose(X.translation(), [0.1 * i + 0.05, 0, 0], atol=1e-12)
    # First joint yaw: turning it moves the tip in the horizontal plane only.
    plant.SetPositions(ctx, instance, [0.5, 0, 0])
    p = plant.GetFrameByName("m2_end", instance).CalcPose(ctx, base).translation()
    assert p[2] == pytest.approx(0.0, abs=1e-12)
    assert p[1] > 0.05
    plant.SetPositions(ctx, instance, [0, 0.5, 0])
    p = plant.GetFrameByName("m2_end", instance).CalcPose(ctx, base).translation()
    assert abs(p[2]) > 0.05 and p[1] == pytest.approx(0.0, abs=1e-12)


def test_hydroelastic_model_has_compliant_boxes():
    f = snake(2)
    _, plant, instance = _plant_with(f, contact="hydroelastic")
    assert "compliant_hydroelastic" in f.to_sdf(contact="hydroelastic")
    assert "<sphere>" not in f.to_sdf(contact="hydroelastic")
    assert "<sphere>" in f.to_sdf(contact="points")
    assert plant.num_collision_geometries() == 1 + 2 * f.num_modules  # ground + a box per half


def test_axes_of_presets():
    assert snake(4).joint_axes == ["yaw", "pitch", "yaw", "pitch"]
    assert caterpillar(3).joint_axes == ["pitch"] * 3
    assert manipulator(3).joint_axes == ["yaw", "pitch", "pitch"]
    q = quadruped()
    assert q.num_joints == 9 and q.joint_axes == ["yaw"] + ["yaw", "pitch"] * 4
    assert not q.is_chain() and snake(3).is_chain()
    two = caterpillar(2, ModuleSpec(joints=2))
    assert two.num_joints == 4 and two.joint_names[:2] == ["m0_joint", "m0_joint2"]


def test_children():
    kids = manipulator(3).children()
    assert [k.name for k in kids] == ["manipulator-2", "manipulator-1"]
    assert all(k.fixed_base for k in kids)
    assert kids[0].nodes == manipulator(2).nodes
    q = quadruped()
    (core, *rest) = q.children()
    assert core.num_modules == 5  # core + four hips (the knees are the leaves)
    assert rest[0].num_modules == 1  # then only the core
    assert snake(1).children() == []


@pytest.mark.parametrize("bad", ["snake-0", "snake--2", "worm-3", "caterpillar", "", "quadruped-2"])
def test_unknown_or_bad_preset(bad):
    with pytest.raises(ValueError, match="formation|n must be"):
        from_name(bad)


@pytest.mark.parametrize("field,value", [("size", 0.0), ("mass", -1.0), ("joints", 3),
                                         ("joint_limit", 4.0), ("kp", -1.0),
                                         ("contact_sphere_radius", 0.05),
                                         ("rgba_a", (1, 1, 1))])
def test_bad_module(field, value):
    with pytest.raises(ValueError, match=field):
        ModuleSpec(**{field: value})


def test_bad_tree():
    with pytest.raises(ValueError, match="already taken"):
        Formation("t", (ModuleNode(None), ModuleNode(0, "front"), ModuleNode(0, "front")))
    with pytest.raises(ValueError, match="parent"):
        Formation("t", (ModuleNode(None), ModuleNode(5, "front")))
    with pytest.raises(ValueError, match="face"):
        Formation("t", (ModuleNode(None), ModuleNode(0, "top")))


def test_committed_models_equal_generator(tmp_path):
    from modrob_drake.cli import main, repo_root

    for name in DEFAULT_PRESETS:
        path = repo_root() / "models" / "sdf" / name / "model.sdf"
        assert path.is_file(), f"missing {path}: run `modrob models`"
        assert path.read_text() == from_name(name).to_sdf(), f"{path} is stale: run `modrob models`"
    assert main(["models", "--check"]) == 0
    # --check notices a stale file.
    main(["models", "--out", str(tmp_path)])
    (tmp_path / "snake-8" / "model.sdf").write_text("stale")
    assert main(["models", "--out", str(tmp_path), "--check"]) == 1
