"""Declarative scenarios: which formation, ground, controller, score and duration.

Loaded with :func:`pydrake.common.yaml.yaml_load_typed` as in Drake's
``examples/hardware_sim``: every field has a default and a comment, a YAML file
may hold several named scenarios (``--name`` picks one), tagged unions choose
the controller (``!IjspeertCpg {...}``, ``!MatsuokaCpg {...}``,
``!GaitTable {...}``), and unknown keys are errors. :func:`load_scenario`
validates the result so every bad value is a ``ValueError`` naming its key:
one check per section, beside its dataclass; the controller's spec
dataclasses and checks live with their kinds in :mod:`modrob_drake.controllers`
(re-exported here; their class names are the YAML tags).

Data flows one way: YAML → :class:`Scenario` → :func:`modrob_drake.builder.build`.
"""

# No `from __future__ import annotations`: Drake's YAML loader reads real field types.

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from . import controllers as _controllers
from ._checks import fail as _fail
from ._checks import key_finite_list as _finite_list
from ._checks import key_int_at_least as _int_at_least
from ._checks import key_non_negative as _non_negative
from ._checks import key_positive as _positive
# The controller specs live with their kinds (modrob_drake/controllers.py); their
# class names are the YAML tags.
from .controllers import (ControllerSpec, GaitTable, IjspeertCpg, LearnedIk,  # noqa: F401
                          MatsuokaCpg)
from .policy import SWITCH_ON


# ----------------------------------------------------------------- formation
@dataclass
class ModuleParams:
    """Module parameters (see :class:`modrob_drake.formation.ModuleSpec`)."""

    # Edge length of the cubic module [m].
    size: float = 0.1
    # Mass of one module [kg].
    mass: float = 0.3
    # Joints per module: 1, or 2 orthogonal ones.
    joints: int = 1
    # Symmetric joint range [deg].
    joint_limit_deg: float = 90.0
    # Actuator torque limit [N·m].
    effort_limit: float = 3.0
    # Joint PD gains [N·m/rad], [N·m·s/rad] (applied by SAP).
    kp: float = 4.0
    kd: float = 0.04
    # Coulomb friction of the module surface.
    mu: float = 0.8


@dataclass
class FormationSpec:
    """Which formation, made of which module, and where it starts."""

    # Preset name: "<kind>-<n>" for snake, caterpillar, manipulator; or "quadruped".
    preset: str = "caterpillar-6"
    # The module every node is made of.
    module: ModuleParams = field(default_factory=ModuleParams)
    # Initial position of the root module's frame [m]. For floating formations
    # z is the clearance above the ground (0 = resting on it); for fixed-base
    # formations it is the weld position in the world.
    base_xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # Initial heading (rotation about the world z axis) [deg].
    base_yaw_deg: float = 0.0

def _check_formation(s: "Scenario"):
    """``formation``: the preset and its module. Returns the preset's Formation."""
    from .formation import from_name  # local: keep scenario import light

    f = s.formation
    try:
        formation = from_name(f.preset)
    except ValueError as e:
        raise ValueError(f"scenario key 'formation.preset': {e}") from None
    if formation.num_modules > MAX_MODULES:
        _fail("formation.preset", f.preset,
              f"must have at most {MAX_MODULES} modules (the simulation slows with the count: "
              "64 modules simulate 0.5 s in about 6 s on 2 cores)")
    m = f.module
    for key in ("size", "mass", "effort_limit", "joint_limit_deg"):
        _positive(f"formation.module.{key}", getattr(m, key))
    for key in ("kp", "kd", "mu"):
        _non_negative(f"formation.module.{key}", getattr(m, key))
    if m.joints not in (1, 2):
        _fail("formation.module.joints", m.joints, "must be 1 or 2")
    if m.joint_limit_deg > 180:
        _fail("formation.module.joint_limit_deg", m.joint_limit_deg, "must be in (0, 180]")
    _finite_list("formation.base_xyz", f.base_xyz, 3)
    if not math.isfinite(f.base_yaw_deg):
        _fail("formation.base_yaw_deg", f.base_yaw_deg, "must be finite")
    return formation


# ----------------------------------------------------------------- controllers
def _check_controller(s: "Scenario", formation) -> None:
    """``controller``: its kind's checks and core parameters (:mod:`modrob_drake.controllers`)."""
    m = s.formation.module
    _controllers.check_controller(s.controller, formation, m, formation.num_modules * m.joints)

# ----------------------------------------------------------------- environment
@dataclass
class FlatGround:
    """An infinite horizontal ground plane at z = 0."""

    # Coulomb friction of the ground.
    mu: float = 0.8


@dataclass
class TerrainSpec:
    """Generated terrain (report §4): a named course preset, written to a cache.

    When ``preset`` is set the course (its own ground included) replaces the
    flat ground, the formation's collision geometry becomes compliant
    hydroelastic wherever the course has meshes (non-convex terrain collides
    correctly only as rigid-vs-compliant hydroelastic), and the route defaults
    to the course's own (along +x through the patches, at surface height).
    """

    # Course preset or ladder level such as stairs_up@0.08 (`modrob terrain
    # --list`); "" = flat ground (see `ground`).
    preset: str = ""
    # Or a course spec file (YAML: a list of patches with the generators'
    # parameters, see modrob_drake/terrain/spec.py); replaces `preset`.
    spec_file: str = ""
    # Seed of the course's random height variation; -1 = the scenario's random_seed.
    seed: int = -1
    # "course": score along the course's route; "scenario": use `route.points`.
    route: str = "course"
    # Cache folder of generated courses; "" = $MODROB_CACHE or ~/.cache/modrob_drake.
    cache_dir: str = ""

def _check_ground(s: "Scenario") -> None:
    """``ground``."""
    _non_negative("ground.mu", s.ground.mu)


def _check_terrain(s: "Scenario") -> None:
    """``terrain``: preset or spec file, seed, route source."""
    t = s.terrain
    if t.preset and t.spec_file:
        _fail("terrain.spec_file", t.spec_file, "give either terrain.preset or terrain.spec_file")
    if t.preset:
        from .terrain.presets import check_name

        try:
            check_name(t.preset)
        except ValueError as e:
            _fail("terrain.preset", t.preset, str(e))
    _int_at_least("terrain.seed", t.seed, -1)
    if t.route not in ("course", "scenario"):
        _fail("terrain.route", t.route, "must be 'course' or 'scenario'")

@dataclass
class CameraSpec:
    """A D435-like depth camera on a module, and the surface classifier (SPEC §2)."""

    # Add the camera and the classifier.
    enabled: bool = False
    # Module carrying the camera (its far half); -1 = the last module.
    module: int = -1
    # Camera origin in that half's body frame (module frame) [m]; default: on
    # the module's front face, at its mid-height.
    xyz: list[float] = field(default_factory=lambda: [0.055, 0.0, 0.0])
    # Optical-axis heading in the module frame [deg] (0 = the module's +x); the
    # axis is horizontal when the module is level (the report's mounting).
    yaw_deg: float = 0.0
    # Resolution and fields of view of the depth stream.
    width: int = 424
    height: int = 240
    fov_x_deg: float = 87.0
    fov_y_deg: float = 58.0
    # Apply the D435 depth-noise model (seeded by the scenario's random_seed).
    noise: bool = True
    # Classifier update period [s] (5 Hz by default), back-projection model
    # ("pinhole" exact, "report" = eq. 1–2) and mask source ("label" image).
    period: float = 0.2
    model: str = "pinhole"
    mask: str = "label"
    # Estimates of the same patch voted over for the group the classifier
    # outputs (10 = the last 2 s at 5 Hz; 1 = no fusion, the latest frame's).
    fusion: int = 10
    # Look-ahead distance [m] (issue 15): the patch looked at is the one seen
    # at this depth ahead of the camera (kept until another has twice its
    # pixels there), and the group reported is fused over the estimates of
    # the place holding the point this far ahead of the camera's mean pose
    # over the last second; 0 = off (the patch covering most of the
    # lower-central image region, the latest estimate's place).
    lookahead: float = 0.0

def _check_camera(s: "Scenario", formation) -> None:
    """``camera`` (when enabled): its module, pose, image and classifier settings."""
    cam = s.camera
    if not cam.enabled:
        return
    if not -formation.num_modules <= cam.module < formation.num_modules:
        _fail("camera.module", cam.module,
              f"must index a module (-{formation.num_modules}..{formation.num_modules - 1})")
    _finite_list("camera.xyz", cam.xyz, 3)
    for key in ("width", "height"):
        v = getattr(cam, key)
        if isinstance(v, bool) or not isinstance(v, int) or not 8 <= v <= 4096:
            _fail(f"camera.{key}", v, "must be an integer in [8, 4096]")
    for key in ("fov_x_deg", "fov_y_deg", "period"):
        _positive(f"camera.{key}", getattr(cam, key))
    if cam.model not in ("pinhole", "report"):
        _fail("camera.model", cam.model, "must be 'pinhole' or 'report'")
    if cam.mask not in ("label", "none"):
        _fail("camera.mask", cam.mask, "must be 'label' or 'none'")
    _int_at_least("camera.fusion", cam.fusion, 1)
    _non_negative("camera.lookahead", cam.lookahead)

@dataclass
class SupervisorSpec:
    """The gait supervisor (SPEC §6): surface class seen ahead → CPG parameters."""

    # Policy file written by `modrob study` (policy.yaml); "" = no supervisor.
    policy: str = ""
    # A new class must persist this long before the gait switches [s].
    hold_time: float = 1.0
    # Make the first choice wait hold_time too (default: the first estimate's
    # gait replaces the scenario's own gait at once).
    hold_first: bool = False
    # Supervisor update period [s].
    period: float = 0.1
    # Act on a class when it is "seen" ahead by the camera, or once the robot has
    # "reached" the surface where it was seen (a memory of the estimates'
    # areas; see GaitSupervisor).
    switch_on: str = "seen"
    # With "reached": the point looked up is this far ahead of the centre of
    # mass [m] (e.g. the distance to the robot's front) ...
    lead: float = 0.0
    # ... and the estimates whose areas, grown by this much [m], cover it vote.
    margin: float = 0.05

def _check_supervisor(s: "Scenario") -> None:
    """``supervisor`` (when a policy is given): needs the camera and a supervisable CPG."""
    sup = s.supervisor
    if not sup.policy:
        return
    if not s.camera.enabled:
        _fail("supervisor.policy", sup.policy, "needs camera.enabled: true")
    kind = _controllers.kind_of(s.controller)
    if kind is None or not kind.supervisable:
        tags = [f"!{t}" for t in _controllers.supervisable_names()]
        _fail("supervisor.policy", sup.policy,
              f"needs an {' or '.join(tags)} controller")
    _non_negative("supervisor.hold_time", sup.hold_time)
    _positive("supervisor.period", sup.period)
    if sup.switch_on not in SWITCH_ON:
        _fail("supervisor.switch_on", sup.switch_on,
              f"must be one of {', '.join(repr(v) for v in SWITCH_ON)}")
    if not (isinstance(sup.lead, (int, float)) and math.isfinite(sup.lead)):
        _fail("supervisor.lead", sup.lead, "must be a finite distance [m]")
    _non_negative("supervisor.margin", sup.margin)

@dataclass
class ReflexSpec:
    """Reflexes above the gait (:mod:`modrob_drake.systems.reflex`)."""

    # Back off and try again where the route progress stalls: the gait runs
    # reversed (Ijspeert: phi -> -phi) for back_time seconds when the centre of
    # mass gained less than min_progress module edges over window seconds.
    retry: bool = False
    window: float = 4.0
    min_progress: float = 0.2
    back_time: float = 2.0
    period: float = 0.1
    # Backs-off allowed in one run (0 = no limit).
    max_tries: int = 0

def _check_reflex(s: "Scenario") -> None:
    """``reflex``: numbers in range; ``retry`` needs a reversible (Ijspeert) gait."""
    r = s.reflex
    if not isinstance(r.retry, bool):
        _fail("reflex.retry", r.retry, "must be true or false")
    for key in ("window", "min_progress", "back_time", "period"):
        _positive(f"reflex.{key}", getattr(r, key))
    if r.window < r.period:
        _fail("reflex.window", r.window, f"must be at least reflex.period ({r.period})")
    _int_at_least("reflex.max_tries", r.max_tries, 0)
    if r.retry:
        from .systems.reflex import reverse_parameters

        try:
            reverse_parameters(s.controller, [0.0])
        except ValueError as e:
            _fail("reflex.retry", r.retry, str(e).removeprefix("reflex.retry: "))

@dataclass
class RouteSpec:
    """The reference route of the report's score (SPEC §5)."""

    # Polyline vertices [m], (x, y) or (x, y, z).
    points: list[list[float]] = field(default_factory=lambda: [[0.0, 0.0], [2.0, 0.0]])
    # "start": the points are relative to the formation's initial centre of
    # mass and heading; "world": world coordinates.
    frame: str = "start"
    # Target speed V along the route [m/s].
    target_speed: float = 0.08

def _check_route(s: "Scenario", formation) -> None:
    """``route``: points, frame, target speed (positive for a travelling formation)."""
    r = s.route
    if len(r.points) < 2:
        _fail("route.points", r.points, "must hold at least 2 points")
    for k, p in enumerate(r.points):
        _finite_list(f"route.points[{k}]", p)
        if len(p) not in (2, 3):
            _fail(f"route.points[{k}]", p, "must be (x, y) or (x, y, z)")
    if r.frame not in ("start", "world"):
        _fail("route.frame", r.frame, "must be 'start' or 'world'")
    _non_negative("route.target_speed", r.target_speed)
    if r.target_speed == 0 and not formation.fixed_base:
        _fail("route.target_speed", r.target_speed, "must be positive for a formation that "
              "travels (Val's time to the route's end is extrapolated at it)")

@dataclass
class ScoreSpec:
    """Parameters of the report's score Val (SPEC §5, eq. 16–21)."""

    # Excursion threshold D_max [m].
    d_max: float = 0.05
    # Duration t of one speed piece [s].
    piece_duration: float = 1.0
    # Speed tolerance v_max [m/s].
    v_max: float = 0.03
    # Number m of acceleration windows.
    num_windows: int = 10
    # Acceleration threshold A_max [m/s²].
    # Default: the preset caterpillar gait's steady windows (≈1.8 m/s², CoM
    # bobbing plus foot impacts, sampled at 50 Hz) sit just under it.
    a_max: float = 2.0
    # Sampling period of the metric sink [s].
    sample_period: float = 0.02

def _check_score(s: "Scenario") -> None:
    """``score``: the parameters of Val (SPEC §5)."""
    sc = s.score
    for key in ("d_max", "piece_duration", "sample_period"):
        _positive(f"score.{key}", getattr(sc, key))
    for key in ("v_max", "a_max"):
        _non_negative(f"score.{key}", getattr(sc, key))
    _int_at_least("score.num_windows", sc.num_windows, 1)

@dataclass
class VisualizationSpec:
    """Meshcat visualisation and recording."""

    # Record the run to a static HTML file (Meshcat recording).
    recording: bool = True
    # Frames per second of the recording.
    fps: float = 30.0


#: Largest plant time step [s]. Measured on the default scenario (4 s, SAP): progress
#: 0.269 m at 0.004 s (the default), 0.268 m at 0.01 s, 0.231 m at 0.02 s, 0.171 m at
#: 0.05 s; at 0.5 s the robot fell through the ground (z = -26 m) and still "progressed".

def _check_visualization(s: "Scenario") -> None:
    """``visualization``."""
    _positive("visualization.fps", s.visualization.fps)

MAX_TIME_STEP = 0.01
#: Most modules a formation may have. Measured (caterpillar-N, 0.5 s simulated, this
#: 2-core machine): 6 modules 0.18 s, 32 modules 4.7 s, 64 modules 5.9 s of wall time.
MAX_MODULES = 64
#: MultibodyPlantConfig.contact_model values Drake accepts.
CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")


def _default_plant_config() -> MultibodyPlantConfig:
    """SAP at 4 ms, hydroelastic with point-contact fallback, live output ports.

    ``use_sampled_output_ports = False``: the plant's outputs are computed from
    its state when read rather than stored at every step (the stored copy —
    contact results included — costs time at each 4 ms step and nothing here
    reads them between steps). Trajectories are identical either way
    (``tests/test_scenarios.py`` checks it).
    """
    return MultibodyPlantConfig(time_step=0.004, discrete_contact_approximation="sap",
                                contact_model="hydroelastic_with_fallback",
                                use_sampled_output_ports=False)

def _check_plant_config(s: "Scenario") -> None:
    """``plant_config``: time step (bounded, within the control period), contact model, solver."""
    pc = s.plant_config
    _positive("plant_config.time_step", pc.time_step)
    if pc.time_step > MAX_TIME_STEP:
        _fail("plant_config.time_step", pc.time_step,
              f"must be <= {MAX_TIME_STEP} s (contact: larger steps change the motion, and at "
              "0.5 s the formation falls through the ground)")
    control_period = getattr(s.controller, "update_period", None)
    if control_period is not None and pc.time_step > control_period:
        _fail("plant_config.time_step", pc.time_step,
              f"must be <= the control period controller.update_period = {control_period:g} s")
    if pc.contact_model not in CONTACT_MODELS:
        _fail("plant_config.contact_model", pc.contact_model,
              "must be one of " + ", ".join(repr(m) for m in CONTACT_MODELS))
    if pc.discrete_contact_approximation not in ("sap", "similar", "lagged"):
        _fail("plant_config.discrete_contact_approximation", pc.discrete_contact_approximation,
              "must be 'sap', 'similar' or 'lagged' (joint PD gains need a SAP-family solver; "
              "'tamsi' ignores them)")


@dataclass
class Scenario:
    """One simulation: formation + ground + controller + score + duration."""

    # Formation and module.
    formation: FormationSpec = field(default_factory=FormationSpec)
    # Gait controller: !IjspeertCpg, !MatsuokaCpg, !GaitTable or !LearnedIk
    # (the kinds of modrob_drake/controllers.py).
    controller: ControllerSpec = field(default_factory=IjspeertCpg)
    # Ground the formation moves on (when no terrain preset is given).
    ground: FlatGround = field(default_factory=FlatGround)
    # Generated terrain course (replaces the flat ground when set).
    terrain: TerrainSpec = field(default_factory=TerrainSpec)
    # Drake plant configuration (time step, SAP, contact model).
    plant_config: MultibodyPlantConfig = field(default_factory=_default_plant_config)
    # Simulated duration [s].
    duration: float = 20.0
    # Reference route and target speed.
    route: RouteSpec = field(default_factory=RouteSpec)
    # Score parameters.
    score: ScoreSpec = field(default_factory=ScoreSpec)
    # Visualisation.
    visualization: VisualizationSpec = field(default_factory=VisualizationSpec)
    # Depth camera + surface classifier on the formation.
    camera: CameraSpec = field(default_factory=CameraSpec)
    # Gait supervisor (needs the camera and a CPG controller).
    supervisor: SupervisorSpec = field(default_factory=SupervisorSpec)
    # Reflexes above the gait (closed loop: the CPG's update in the loop).
    reflex: ReflexSpec = field(default_factory=ReflexSpec)
    # Seed for everything random in the scenario.
    random_seed: int = 0

    def validate(self) -> "Scenario":
        """Check every value; raise ``ValueError`` naming the key. Returns self."""
        _validate(self)
        return self


# ----------------------------------------------------------------- warnings
def joint_limit_warnings(s: "Scenario") -> list[str]:
    """Commanded joint angles beyond ``formation.module.joint_limit_deg`` (the joint
    limit stops the joint there: the gait is clipped). One line per controller key.

    Ijspeert: ``|offset| + amplitude`` per joint (eq. of the CPG's output
    ``offset + r cos θ`` with r → amplitude); gait table: the keyframes.
    """
    limit = math.radians(s.formation.module.joint_limit_deg)
    kind = _controllers.kind_of(s.controller)
    out = []
    if kind is None or kind.joint_peaks is None:
        return out
    for key, peak in kind.joint_peaks(s.controller):
        if peak > limit + 1e-9:
            out.append(f"{key} reaches {math.degrees(peak):.1f}° beyond the joint limit "
                       f"±{s.formation.module.joint_limit_deg:g}° (formation.module.joint_limit_deg):"
                       " the limit clips the motion")
    return out


# ----------------------------------------------------------------- validation
def _validate(s: Scenario) -> None:
    """Every section's check, in the scenario's order (each beside its dataclass)."""
    formation = _check_formation(s)
    _check_controller(s, formation)
    _check_ground(s)
    _check_terrain(s)
    _check_plant_config(s)
    _positive("duration", s.duration)
    _check_route(s, formation)
    _check_score(s)
    _check_visualization(s)
    _check_camera(s, formation)
    _check_supervisor(s)
    _check_reflex(s)
    if isinstance(s.random_seed, bool) or not isinstance(s.random_seed, int) or s.random_seed < 0:
        _fail("random_seed", s.random_seed, "must be a non-negative integer")


# ----------------------------------------------------------------- loading
def _load(filename: str | Path | None, data: str | None, name: str | None) -> Scenario:
    try:
        return yaml_load_typed(schema=Scenario, filename=None if filename is None else str(filename),
                               data=data, child_name=name, defaults=Scenario())
    except RuntimeError as e:  # Drake's YAML errors (unknown keys, bad types)
        raise ValueError(f"invalid scenario: {e}") from None


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise ValueError(f"scenario file not found: {path}")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text (UTF-8) scenario file") from None


def scenario_names(filename: str | Path) -> list[str]:
    """Names of the scenarios in a YAML file (its top-level keys)."""
    path = Path(filename)
    return _top_level_keys(_read_text(path), str(path))


def _check_tree(text: str, where: str, name: str) -> None:
    """Errors Drake's loader reports without the key: duplicate keys anywhere in the
    document, and non-numbers where scenario ``name``'s schema wants a number."""
    import yaml

    root = yaml.compose(text)

    def walk(node, path):
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for k, v in node.value:
                key = f"{path}.{k.value}" if path else str(k.value)
                if k.value in seen:
                    raise ValueError(f"{where}: duplicate key '{key}' (line {k.start_mark.line + 1})")
                seen.add(k.value)
                walk(v, key)
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                walk(v, f"{path}[{i}]")

    walk(root, "")
    for k, v in root.value:
        if k.value == name:
            _check_numbers(v, Scenario, "")


def _check_numbers(node, tp, key: str) -> None:
    import typing

    import yaml

    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if isinstance(node, yaml.MappingNode):
            types = {f.name: f.type for f in dataclasses.fields(tp)}
            for k, v in node.value:
                if k.value in types:
                    _check_numbers(v, types[k.value], f"{key}.{k.value}" if key else k.value)
    elif origin is Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        tagged = [a for a in args if f"!{getattr(a, '__name__', '')}" == node.tag]
        if tagged or len(args) == 1:
            _check_numbers(node, (tagged or args)[0], key)
    elif origin is list and isinstance(node, yaml.SequenceNode):
        (arg,) = typing.get_args(tp) or (Any,)
        for i, v in enumerate(node.value):
            _check_numbers(v, arg, f"{key}[{i}]")
    elif tp in (float, int) and isinstance(node, yaml.ScalarNode):
        value = yaml.safe_load(node.value) if node.style is None else node.value
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not ok or (tp is int and isinstance(value, float)):
            kind = "an integer" if tp is int else "a number"
            raise ValueError(f"scenario key '{key}': must be {kind}; got {node.value!r}")


def _top_level_keys(text: str, where: str) -> list[str]:
    """Top-level keys of a YAML document, without constructing its tagged values."""
    import yaml

    try:
        node = yaml.compose(text)
    except yaml.YAMLError as e:
        from ._io import yaml_error_line

        raise ValueError(f"{where}: not valid YAML: {yaml_error_line(e)}") from None
    if not isinstance(node, yaml.MappingNode) or not node.value:
        raise ValueError(f"{where}: expected a mapping of scenario names to scenarios")
    return [str(k.value) for k, _ in node.value]


def load_scenario(filename: str | Path | None = None, *, data: str | None = None,
                  name: str | None = None, overrides: str | None = None) -> Scenario:
    """Load and validate a scenario.

    Args:
        filename: a YAML file whose top-level keys name scenarios.
        data: YAML text instead of a file (same layout).
        name: which scenario of the file; required when it holds several.
        overrides: YAML text (a scenario mapping, no name) applied on top.

    Raises:
        ValueError: missing file, unknown scenario name, unknown key, bad value.
    """
    if (filename is None) == (data is None):
        raise ValueError("load_scenario needs exactly one of filename or data")
    if filename is not None:
        text, where = _read_text(Path(filename)), str(filename)
    else:
        text, where = data, "scenario data"
    names = _top_level_keys(text, where)
    if name is None:
        if len(names) != 1:
            raise ValueError(f"the scenario file holds {len(names)} scenarios {names}; "
                             "choose one with --name")
        name = names[0]
    elif name not in names:
        raise ValueError(f"no scenario named {name!r}; available: {names}")
    _check_tree(text, where, name)
    scenario = _load(filename, data, name)
    if overrides:
        try:
            scenario = yaml_load_typed(schema=Scenario, data=overrides, defaults=scenario)
        except RuntimeError as e:
            raise ValueError(f"invalid scenario override: {e}") from None
    return scenario.validate()


def dump_scenario(scenario: Scenario, name: str = "scenario") -> str:
    """The YAML text of ``scenario`` under ``name`` (loads back with :func:`load_scenario`)."""
    text = yaml_dump_typed(scenario, schema=Scenario)
    indented = "\n".join("  " + line if line else line for line in text.splitlines())
    return f"{name}:\n{indented}\n"


def reflex_from_text(text: str) -> ReflexSpec:
    """The ``reflex:`` settings as a command line gives them: ``key=value,...``.

    For example ``retry=true,back_time=3`` (keys: :class:`ReflexSpec`'s fields,
    values typed as in YAML). Raises ValueError naming a bad item, key or value.
    """
    body = []
    for item in (x.strip() for x in text.split(",")):
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise ValueError(f"reflex {item!r}: give key=value (e.g. retry=true)")
        body.append(f"{key.strip()}: {value.strip()}")
    try:
        spec = yaml_load_typed(schema=ReflexSpec, data="{" + ", ".join(body) + "}")
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"reflex {text!r}: {e}") from None
    s = Scenario()
    s.reflex = spec
    _check_reflex(s)
    return spec


def replace_scenario(scenario: Scenario, **changes: Any) -> Scenario:
    """A deep copy of ``scenario`` with top-level fields replaced."""
    return dataclasses.replace(copy.deepcopy(scenario), **changes)


#: The embedded default of ``modrob run``: a 6-module caterpillar crawling along
#: a straight 2 m route on flat ground with a travelling pitch wave.
DEFAULT_SCENARIO_YAML = """\
default:
  formation:
    preset: caterpillar-6
  controller: !IjspeertCpg
    frequency: 1.0
    amplitude: [0.5]
    offset: [0.0]
    phase_lag: 1.0
  duration: 20.0
  route:
    points: [[0.0, 0.0], [2.0, 0.0]]
    target_speed: 0.08
"""


def default_scenario() -> Scenario:
    """The embedded default scenario (see :data:`DEFAULT_SCENARIO_YAML`)."""
    return load_scenario(data=DEFAULT_SCENARIO_YAML)
