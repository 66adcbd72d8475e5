"""ONE function builds the diagram of a :class:`~modrob_drake.scenario.Scenario`.

The order is fixed, as in Drake's ``examples/hardware_sim``:

1. plant + scene graph (``MultibodyPlantConfig``, SAP by default);
2. ground / terrain;
3. the formation's SDFormat model (welded if fixed-base, else posed on the ground);
4. ``Finalize``;
5. the gait controller → the plant's ``<formation>_desired_state`` input (in a
   plain rollout its set-points replayed by C++ systems,
   :mod:`modrob_drake.systems.playback`);
6. centre-of-mass probe → the report's metric sink (SPEC §5) (in a plain
   rollout the centre of mass is computed after the run from the state log);
7. state logger (trajectory.csv);
8. Meshcat visualiser (recording);
9. ``Build``.

The builder reads no YAML and holds no algorithm: it wires the systems of
``modrob_drake.systems`` around the plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.geometry import (Box, Meshcat, MeshcatVisualizer, MeshcatVisualizerParams,
                              ProximityProperties, Rgba, Role)
from pydrake.geometry import AddContactMaterial, AddRigidHydroelasticProperties
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (AddMultibodyPlant, CoulombFriction, MultibodyPlant)
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from . import scenario as sc
from .controllers import make_system
from .formation import Formation, ModuleSpec, from_name
from .route import highest_point_near, route_in_world
from .systems.motion_metrics import MotionMetricSink
from .systems.probes import CenterOfMassProbe

#: Clearance under a floating formation at t = 0 [m] (it settles onto the ground).
DROP_CLEARANCE = 1e-3


@dataclass
class BuiltDiagram:
    """The built diagram and handles to the parts a caller needs."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: Any
    formation: Formation
    model_instance: ModelInstanceIndex
    controller: LeafSystem
    com_probe: CenterOfMassProbe | None
    sink: MotionMetricSink
    state_logger: VectorLogSink
    route_W: np.ndarray
    scenario: sc.Scenario
    meshcat: Meshcat | None = None
    visualizer: MeshcatVisualizer | None = None
    course_sdf: Path | None = None
    course_sidecar: dict | None = None
    #: The learned IK's target trajectory p_target(t) (``!LearnedIk`` only).
    ik_target: Any = None
    #: Camera and classifier handles of ``add_camera_and_classifier`` (camera scenarios).
    camera: dict | None = None
    #: The gait supervisor (a camera scenario with ``supervisor.policy``).
    supervisor: Any = None
    #: The stuck-retry reflex (``reflex.retry``), None without it.
    reflex: Any = None
    #: C++ loggers of the perception timeline by name (``surface``, ``active_group``, …).
    timeline_loggers: dict[str, VectorLogSink] = field(default_factory=dict)
    #: Open-loop set-point replay (plain rollouts), None when the controller is in the loop.
    playback: Any = None
    #: The C++ state logger at the score's sample period that the open-loop
    #: run's centre of mass is computed from after the run (None in closed loop).
    metric_logger: VectorLogSink | None = None
    #: C++ log of the set-points the plant received (validity: PD torques at the limit).
    desired_logger: VectorLogSink | None = None

    @property
    def open_loop(self) -> bool:
        """Whether no Python runs on the simulation path (see :func:`build`)."""
        return self.playback is not None


def module_spec(params: sc.ModuleParams) -> ModuleSpec:
    """The :class:`ModuleSpec` of a scenario's module parameters."""
    return ModuleSpec(size=params.size, mass=params.mass, joints=params.joints,
                      joint_limit=math.radians(params.joint_limit_deg),
                      effort_limit=params.effort_limit, kp=params.kp, kd=params.kd,
                      mu_static=params.mu, mu_dynamic=params.mu)


def make_formation(spec: sc.FormationSpec) -> Formation:
    """The formation a scenario names, made of its module."""
    return from_name(spec.preset, module_spec(spec.module))


def make_controller(spec: sc.ControllerSpec, num_joints: int, *,
                    periodic_update: bool = True) -> LeafSystem:
    """The controller system of a scenario's controller spec (SPEC §1).

    The spec's kind (:mod:`modrob_drake.controllers`) builds it.
    ``periodic_update=False``: the system without its periodic update, for
    open-loop playback (:class:`~modrob_drake.systems.playback.SetpointPlayback`).
    """
    return make_system(spec, num_joints, periodic_update=periodic_update)


def resolve_data_path(path: str) -> Path:
    """A file named in a scenario: as given, else relative to the project folder."""
    p = Path(path).expanduser()
    if p.is_file() or p.is_absolute():
        return p
    candidate = Path(__file__).resolve().parents[1] / p
    return candidate if candidate.is_file() else p


def _make_learned_ik(builder: DiagramBuilder, spec: sc.LearnedIk, formation: Formation,
                     duration: float):
    from pydrake.systems.primitives import TrajectorySource

    from .kinematics import LearnedIkModel
    from .kinematics.targets import circle_trajectory
    from .systems.learned_ik import LearnedIkSystem

    path = resolve_data_path(spec.model)
    if not path.is_file():
        raise ValueError(f"scenario key 'controller.model': weights file not found: {spec.model} "
                         f"(make it with `modrob ik train --formation {formation.name} --out FILE`)")
    ik = LearnedIkModel.load(path, formation)  # numpy weights copy: no torch at run time
    controller = builder.AddSystem(LearnedIkSystem(
        ik, update_period=spec.update_period, refine=spec.refine,
        gravity_compensation=spec.gravity_compensation, velocity=spec.velocity))
    target = circle_trajectory(spec.center, spec.radius, spec.normal, spec.period, duration)
    source = builder.AddSystem(TrajectorySource(target))
    source.set_name("ik_target")
    builder.Connect(source.get_output_port(), controller.get_p_target_input_port())
    return controller, target


def camera_framing(route_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(camera, target)`` positions [m] of a view that frames the route and the robot on it.

    The target is the middle of the route's bounding box; the camera looks at
    it from behind-left and above (azimuth ≈ 230° from +x, elevation ≈ 30°),
    from a distance that fits the box in Meshcat's 75° field of view (at
    least 1 m, so a short route still shows the robot large).
    """
    pts = np.asarray(route_W, dtype=float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    target = 0.5 * (lo + hi)
    target[2] = max(target[2], 0.0) + 0.05
    extent = float(np.linalg.norm(hi[:2] - lo[:2]))
    direction = np.array([-0.55, -0.65, 0.52])
    camera = target + max(1.0, 0.9 * extent) * direction / np.linalg.norm(direction)
    return camera, target


def _add_flat_ground(plant: MultibodyPlant, mu: float) -> None:
    """A 200 m × 200 m slab whose top face is the plane z = 0 (rigid hydroelastic)."""
    X_WG = RigidTransform([0.0, 0.0, -0.5])
    shape = Box(200.0, 200.0, 1.0)
    props = ProximityProperties()
    AddContactMaterial(friction=CoulombFriction(mu, mu), properties=props)
    AddRigidHydroelasticProperties(resolution_hint=1.0, properties=props)
    plant.RegisterCollisionGeometry(plant.world_body(), X_WG, shape, "ground", props)
    plant.RegisterVisualGeometry(plant.world_body(), X_WG, shape, "ground_visual",
                                 np.array([0.55, 0.55, 0.52, 1.0]))


def terrain_course(scenario: sc.Scenario) -> tuple[Path, dict] | None:
    """Generate (or reuse from the cache) the scenario's course: (model.sdf, sidecar)."""
    from .terrain.cache import course_from_spec_data, generate_cached, terrain_cache_dir
    from .terrain.course import load_sidecar

    spec = scenario.terrain
    seed = scenario.random_seed if spec.seed < 0 else spec.seed
    if spec.spec_file:
        from ._io import read_yaml_file

        try:
            data = read_yaml_file(resolve_data_path(spec.spec_file), "course spec file")
            if isinstance(data, dict) and "patches" in data:
                data = {**data, "seed": data.get("seed", int(seed))}
            sdf = generate_cached(course_from_spec_data, {"spec": data}, terrain_cache_dir(spec))
        except ValueError as e:
            raise ValueError(f"scenario key 'terrain.spec_file': {e}") from None
        return sdf, load_sidecar(sdf)
    if not spec.preset:
        return None
    sdf = generate_cached(spec.preset, {"seed": int(seed)}, terrain_cache_dir(spec))
    return sdf, load_sidecar(sdf)


def formation_start_pose(formation: Formation, spec: sc.FormationSpec,
                         ground_z: float = 0.0) -> RigidTransform:
    """Pose X_WM0 of the root module frame at t = 0.

    Floating formations rest on the ground: z = ground_z + size/2 + base_xyz[2]
    + a 1 mm clearance, ``ground_z`` being the terrain height under the root
    module. Fixed-base formations are welded at ``base_xyz``.
    """
    x, y, z = spec.base_xyz
    if not formation.fixed_base:
        z += ground_z + formation.module.size / 2.0 + DROP_CLEARANCE
    return RigidTransform(RollPitchYaw(0.0, 0.0, math.radians(spec.base_yaw_deg)), [x, y, z])


def add_formation(plant: MultibodyPlant, formation: Formation, X_WM0: RigidTransform, *,
                  contact: str = "points") -> ModelInstanceIndex:
    """Parse ``formation`` into ``plant`` and place it (before ``Finalize``)."""
    (instance,) = Parser(plant).AddModelsFromString(formation.to_sdf(contact=contact), "sdf")
    if formation.fixed_base:
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("m0", instance), X_WM0)
    else:
        plant.SetDefaultFloatingBaseBodyPose(plant.GetBodyByName("m0_a", instance), X_WM0)
    return instance


def _add_perception(builder: DiagramBuilder, plant: MultibodyPlant, scene_graph,
                    scenario: sc.Scenario, formation: Formation, instance, controller,
                    meshcat, com, gait_input) -> dict:
    """Camera on the chosen module → SurfaceClassifier (→ GaitSupervisor → CPG parameters)."""
    from .perception.camera import D435Config, X_BC_horizontal
    from .systems.surface_classifier import add_camera_and_classifier

    cam = scenario.camera
    module = cam.module % formation.num_modules
    config = D435Config(width=cam.width, height=cam.height, fov_x_deg=cam.fov_x_deg,
                        fov_y_deg=cam.fov_y_deg, noise=cam.noise, seed=scenario.random_seed)
    handles = add_camera_and_classifier(
        builder, plant, scene_graph, parent_body=plant.GetBodyByName(f"m{module}_b", instance),
        X_BC=X_BC_horizontal(cam.xyz, math.radians(cam.yaw_deg)), config=config,
        classifier_kwargs={"period": cam.period, "model": cam.model, "mask_source": cam.mask,
                           "fusion": cam.fusion,
                           "lookahead_m": cam.lookahead or None,
                           **({"meshcat": meshcat} if meshcat is not None else {})})
    out = {"camera": handles}
    period = min(cam.period, 0.1)
    out["timeline_loggers"] = {
        "surface": LogVectorOutput(handles["vector_port"], builder, period),
        "extent": LogVectorOutput(handles["classifier"].get_extent_output_port(), builder,
                                  period)}
    if scenario.supervisor.policy:
        from .policy import GaitPolicy
        from .systems.supervisor import GaitSupervisor

        path = resolve_data_path(scenario.supervisor.policy)
        try:
            policy = GaitPolicy.load(path)
        except ValueError as e:
            raise ValueError(f"scenario key 'supervisor.policy': {e}") from None
        sup = builder.AddSystem(GaitSupervisor(
            policy, formation.name, controller.params.to_vector(),
            hold_time=scenario.supervisor.hold_time, period=scenario.supervisor.period,
            hold_first=scenario.supervisor.hold_first, switch_on=scenario.supervisor.switch_on,
            lead=scenario.supervisor.lead, margin=scenario.supervisor.margin))
        sup.set_name("gait_supervisor")
        builder.Connect(handles["vector_port"], sup.get_estimate_input_port())
        builder.Connect(sup.get_parameters_output_port(),
                        gait_input or controller.get_parameters_input_port())
        out["supervisor"] = sup
        out["timeline_loggers"]["active_group"] = LogVectorOutput(
            sup.GetOutputPort("active_group"), builder, period)
        if sup.switch_on == "reached":
            builder.Connect(handles["classifier"].get_extent_output_port(),
                            sup.get_extent_input_port())
            builder.Connect(com.get_com_state_output_port(), sup.get_com_state_input_port())
            out["timeline_loggers"]["reached_group"] = LogVectorOutput(
                sup.GetOutputPort("observed_group"), builder, period)
        out["timeline_loggers"]["parameters"] = LogVectorOutput(
            sup.get_parameters_output_port(), builder, period)
    return out


def _add_retry(builder: DiagramBuilder, scenario: sc.Scenario, controller, com, route_W):
    """The stuck-retry reflex (:class:`~modrob_drake.systems.reflex.StuckRetry`) → the CPG."""
    from .systems.reflex import StuckRetry, reverse_parameters

    r = scenario.reflex
    spec = scenario.controller
    retry = builder.AddSystem(StuckRetry(
        route_W, controller.params.to_vector(), lambda v: reverse_parameters(spec, v),
        window=r.window, min_progress=r.min_progress * scenario.formation.module.size,
        back_time=r.back_time, period=r.period, max_tries=r.max_tries))
    retry.set_name("stuck_retry")
    builder.Connect(com.get_com_state_output_port(), retry.get_com_state_input_port())
    builder.Connect(retry.get_parameters_output_port(), controller.get_parameters_input_port())
    return retry


def _nonconvex_patch(patch: dict) -> bool:
    """Whether a course patch is a non-convex mesh (point contact would use its hull).

    Planar patches without height variation are convex slabs (a polygon on the
    ground, or a ramp wedge); arcs and rough patches are not.
    """
    if not patch.get("mesh_kind"):
        return False  # boxes only (stairs)
    params = patch.get("params", {})
    planar = patch.get("surface_type") in ("horizontal", "inclined")
    return not (planar and not params.get("height_amplitude", 0.0))


def _pair_contact_geometry(plant: MultibodyPlant, scene_graph, robot, course_instance,
                           sidecar: dict) -> None:
    """Pair the formation's two contact geometries with the terrain they are right for.

    The compliant-hydroelastic boxes touch only the non-convex mesh patches
    (the only correct contact with them); the corner spheres (cheap point
    contact) touch everything else: the ground box, stair boxes and convex
    slabs. On a course that is mostly flat ground the solver then handles a
    few point contacts instead of a hydroelastic contact surface per half.
    """
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

    inspector = scene_graph.model_inspector()

    def ids(bodies):
        out = []
        for body in bodies:
            frame = plant.GetBodyFrameIdOrThrow(body.index())
            out += list(inspector.GetGeometries(frame, Role.kProximity))
        return out

    robot_ids = ids(plant.get_body(b) for b in plant.GetBodyIndices(robot))
    boxes = [g for g in robot_ids if inspector.GetName(g).endswith("_box")]
    spheres = [g for g in robot_ids if not inspector.GetName(g).endswith("_box")]
    nonconvex_links = {p["link"] for p in sidecar["patches"] if _nonconvex_patch(p)}
    course_bodies = [plant.get_body(b) for b in plant.GetBodyIndices(course_instance)]
    meshes = ids(b for b in course_bodies if b.name() in nonconvex_links)
    others = ids(b for b in course_bodies if b.name() not in nonconvex_links)
    manager = scene_graph.collision_filter_manager()
    manager.Apply(CollisionFilterDeclaration()
                  .ExcludeBetween(GeometrySet(boxes), GeometrySet(others))
                  .ExcludeBetween(GeometrySet(spheres), GeometrySet(meshes)))


def open_loop_possible(scenario: sc.Scenario) -> bool:
    """Whether the scenario's set-points are independent of the plant's state.

    True for a CPG or gait-table controller without a camera (so without a
    supervisor) and without a reflex: every optimisation and study rollout.
    The learned IK and anything perception or a reflex drives stay closed loop.
    """
    return (not scenario.camera.enabled and not scenario.reflex.retry
            and not isinstance(scenario.controller, sc.LearnedIk))


def build(scenario: sc.Scenario, *, meshcat: Meshcat | None = None,
          log_period: float | None = None, open_loop: bool | None = None) -> BuiltDiagram:
    """Build the diagram of ``scenario`` (see the module docstring for the order).

    Args:
        scenario: a validated scenario.
        meshcat: a Meshcat instance to visualise (and record) in; None = no
            visualiser (fastest).
        log_period: period of the state logger; default = the score's sample period.
        open_loop: replay the gait's set-points with no Python on the
            simulation path (:class:`~modrob_drake.systems.playback.SetpointPlayback`:
            the same set-points, computed by the same core in chunks; the
            centre of mass is computed after the run from a C++ state log
            instead of by a probe and sink in the loop). None (default) =
            whenever :func:`open_loop_possible`; False = the controller's
            own periodic update in the loop (as a supervisor needs).
    """
    scenario.validate()
    if open_loop is None:
        open_loop = open_loop_possible(scenario)
    elif open_loop and not open_loop_possible(scenario):
        raise ValueError("open_loop=True needs a CPG or gait-table controller and no camera")
    builder = DiagramBuilder()
    # 1. Plant and scene graph.
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    # 2. Ground, or a generated terrain course (its own ground included).
    course = terrain_course(scenario)
    formation = make_formation(scenario.formation)
    ground_z = 0.0
    if course is None:
        _add_flat_ground(plant, scenario.ground.mu)
        contact = "points"
    else:
        sdf, sidecar = course
        (course_instance,) = Parser(plant).AddModels(str(sdf))
        # Non-convex meshes collide correctly only against compliant hydroelastic
        # geometry; boxes (stairs, ground) and convex slabs work with point contact.
        # With non-convex patches the formation carries both (corner spheres and
        # compliant boxes) and collision filters pair each with its terrain.
        contact = "both" if any(map(_nonconvex_patch, sidecar["patches"])) else "points"
        ground_z = highest_point_near(sidecar["route"], scenario.formation.base_xyz[0],
                                      formation.module.size * formation.num_modules)
    # 3. Formation.
    X_WM0 = formation_start_pose(formation, scenario.formation, ground_z)
    instance = add_formation(plant, formation, X_WM0, contact=contact)
    # 4. Finalize.
    plant.Finalize()
    if course is not None:
        from .terrain import assign_render_labels

        assign_render_labels(plant, scene_graph, course[1], course_instance)
        if contact == "both":
            _pair_contact_geometry(plant, scene_graph, instance, course_instance, course[1])
    # 5. Controller (open loop: its set-points replayed by C++ systems).
    perception: dict = {}
    playback = None
    ik_target = None
    if isinstance(scenario.controller, sc.LearnedIk):
        controller, ik_target = _make_learned_ik(
            builder, scenario.controller, formation, scenario.duration)
    else:
        controller = builder.AddSystem(make_controller(
            scenario.controller, formation.num_joints, periodic_update=not open_loop))
    controller.set_name("controller")
    if open_loop:
        from .systems.playback import SetpointPlayback

        playback = SetpointPlayback(builder, controller)
        builder.Connect(playback.get_desired_state_output_port(),
                        plant.get_desired_state_input_port(instance))
    else:
        builder.Connect(controller.get_output_port(0),
                        plant.get_desired_state_input_port(instance))
    # 6. Centre of mass → metric sink (open loop: computed after the run).
    p_WScm0 = plant.CalcCenterOfMassPositionInWorld(plant.CreateDefaultContext(), [instance])
    if course is not None and scenario.terrain.route == "course":
        route_W = np.asarray(course[1]["route"], dtype=float)
    else:
        route_W = route_in_world(scenario.route, p_WScm0,
                                 math.radians(scenario.formation.base_yaw_deg))
    s = scenario.score
    sink = MotionMetricSink.from_score_spec(route_W, scenario.route.target_speed, s)
    sink.set_name("motion_metrics")
    com = None
    if not open_loop:
        com = builder.AddSystem(CenterOfMassProbe(plant, [instance]))
        com.set_name("com_probe")
        builder.Connect(plant.get_state_output_port(), com.get_plant_state_input_port())
        builder.AddSystem(sink)
        builder.Connect(com.get_com_state_output_port(), sink.get_com_state_input_port())
    # 7. Joint-state logger (C++, no Python per sample).
    logger = LogVectorOutput(plant.get_state_output_port(instance), builder,
                             log_period or s.sample_period)
    logger.set_name("state_logger")
    metric_logger = None
    if open_loop:
        metric_logger = logger
        if log_period is not None and log_period != s.sample_period:
            metric_logger = LogVectorOutput(plant.get_state_output_port(instance), builder,
                                            s.sample_period)
            metric_logger.set_name("metric_state_logger")
    # 7a. Set-point logger (C++): the PD torques of the run, for validity.py.
    desired_logger = LogVectorOutput(
        (playback if open_loop else controller).get_desired_state_output_port(), builder,
        log_period or s.sample_period)
    desired_logger.set_name("desired_logger")
    # 7b. The stuck-retry reflex between the gait source and the CPG.
    reflex = None
    gait_input = None  # the supervisor's target: the CPG's parameters, or the reflex
    if scenario.reflex.retry:
        reflex = _add_retry(builder, scenario, controller, com, route_W)
        gait_input = reflex.get_parameters_input_port()
    # 7c. Camera, surface classifier and gait supervisor (SPEC §2, §6).
    if scenario.camera.enabled:
        perception = _add_perception(builder, plant, scene_graph, scenario, formation,
                                     instance, controller, meshcat, com, gait_input)
    if reflex is not None:
        perception.setdefault("timeline_loggers", {})["retry"] = LogVectorOutput(
            reflex.GetOutputPort("retry_state"), builder, scenario.reflex.period)
    # 8. Visualisation.
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat,
            MeshcatVisualizerParams(publish_period=1.0 / scenario.visualization.fps,
                                    role=Role.kIllustration, prefix="visual"))
        pts = route_W.T.copy()
        pts[2, :] = np.maximum(pts[2, :], 0.0) + 0.002
        meshcat.SetLine("route", pts, 3.0, Rgba(0.1, 0.7, 0.2, 1.0))
        meshcat.SetCameraPose(*camera_framing(route_W))
    # 9. Build.
    diagram = builder.Build()
    diagram.set_name(f"modrob:{formation.name}")
    return BuiltDiagram(diagram=diagram, plant=plant, scene_graph=scene_graph,
                        formation=formation, model_instance=instance, controller=controller,
                        com_probe=com, sink=sink, state_logger=logger, route_W=route_W,
                        scenario=scenario, meshcat=meshcat, visualizer=visualizer,
                        course_sdf=None if course is None else course[0],
                        course_sidecar=None if course is None else course[1],
                        ik_target=ik_target, camera=perception.get("camera"),
                        supervisor=perception.get("supervisor"), reflex=reflex,
                        timeline_loggers=perception.get("timeline_loggers", {}),
                        playback=playback, metric_logger=metric_logger,
                        desired_logger=desired_logger)
