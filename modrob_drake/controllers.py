"""The controller kinds, each in one place (issue 17 §1).

A :class:`ControllerKind` holds everything the rest of the package knows
about one kind of gait controller:

* its scenario spec: the YAML dataclass (its class name is the YAML tag,
  ``!IjspeertCpg``, and the ``controller`` name in ``policy.yaml``) and the
  checks of its keys (:meth:`ControllerKind.check`);
* how a spec becomes the numpy core's parameters (``core``: SPEC §1, e.g.
  :class:`~modrob_drake.control.ijspeert.IjspeertParams`) and which Drake
  system plays them (``system``, with the ``periodic_update`` keyword of
  :mod:`modrob_drake.systems.playback`);
* its parameter vector: layout and size (Ijspeert ``[ν, R_1..R_n, X_1..X_n,
  ϕ]``, 2n + 2; Matsuoka ``[τ, τ', g_1..g_n, X_1..X_n, c]``, 2n + 3; the gait
  table ``[T, q_00 ..]``, 1 + K·n), and the inverse (a spec with a vector's
  values, ``with_vector``);
* its tunable parameters for :mod:`modrob_drake.optimize.space` (names,
  default bounds, the default set, which named spaces fit it);
* whether the gait supervisor may switch its vector (``supervisable``: the
  policy's controllers).

Everything else asks this module: scenario validation
(:func:`check_controller`), the builder (:func:`make_system`), the
optimiser's parameter spaces (:func:`kind_of`), the policy
(:func:`supervisable_names`, :func:`vector_size`) and the study
(:func:`parameter_vector`).

**Adding a controller type touches only this module**: write its spec
dataclass, its :class:`ControllerKind` and :func:`register` it (and add the
dataclass to :data:`ControllerSpec` so YAML files can name it; a kind
registered at run time works from Python without that, as
``tests/test_controllers.py`` shows).

The one exception is ``!LearnedIk``: its system needs a target trajectory
source in the diagram, so the builder wires it (``system`` is None here).
"""

# No `from __future__ import annotations`: Drake's YAML loader reads real field types.

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence, Union

import numpy as np

from ._checks import fail, key_finite_list, key_non_negative, key_positive

__all__ = ["ControllerKind", "ControllerSpec", "CpgLayout", "GaitTable", "IjspeertCpg",
           "LearnedIk", "MatsuokaCpg", "ParamInfo", "SHAPE_TERMS", "check_controller",
           "core_params", "kind_named", "kind_of", "kinds", "make_system", "parameter_vector",
           "per_joint", "register", "supervisable_names", "unregister", "vector_size"]


# ----------------------------------------------------------------- specs (YAML)
@dataclass
class IjspeertCpg:
    """Ijspeert phase-oscillator CPG (SPEC §1, Ijspeert 2007 / Sproewitz 2008)."""

    # Oscillation frequency ν [Hz].
    frequency: float = 1.0
    # Amplitude R per joint [rad]; a single value applies to every joint.
    amplitude: list[float] = field(default_factory=lambda: [0.5])
    # Offset X per joint [rad]; a single value applies to every joint.
    offset: list[float] = field(default_factory=lambda: [0.0])
    # Phase lag ϕ between neighbouring oscillators i, i+1 [rad] (chain coupling).
    phase_lag: float = 1.0
    # Explicit phase of each oscillator relative to oscillator 0 [rad]; when
    # given (one per joint) it replaces the uniform chain lag: ϕ_ij = ψ_i − ψ_j.
    phase_offsets: list[float] = field(default_factory=list)
    # Coupling weight w between neighbours.
    coupling: float = 4.0
    # Convergence gains a_r, a_x [1/s].
    a_r: float = 20.0
    a_x: float = 20.0
    # Control period of the discrete update [s].
    update_period: float = 0.02


@dataclass
class MatsuokaCpg:
    """Matsuoka half-centre oscillator per joint (SPEC §1, Matsuoka 1985/1987)."""

    # Rise time constant τ [s] and adaptation time constant τ' [s].
    tau: float = 0.1
    tau_adapt: float = 0.2
    # Adaptation gain β and mutual inhibition w (1 + τ/τ' < w < 1 + β).
    beta: float = 2.5
    inhibition: float = 2.0
    # Tonic input s.
    tonic: float = 1.0
    # Inter-joint cross-inhibition weight c along the chain (joint i drives
    # joint i+1; its sign and size set the lag between neighbours).
    coupling: float = 0.5
    # Output gain per joint [rad] (θ = offset + gain·(y1 − y2)); one value = all joints.
    gain: list[float] = field(default_factory=lambda: [0.5])
    # Offset per joint [rad]; one value = all joints.
    offset: list[float] = field(default_factory=lambda: [0.0])
    # Control period of the discrete update [s].
    update_period: float = 0.02


@dataclass
class GaitTable:
    """Centralised gait table (report §1 baseline): periodic keyframes, open loop."""

    # Period of one gait cycle [s].
    period: float = 1.0
    # Keyframes: one row of joint angles [rad] per equally spaced phase.
    keyframes: list[list[float]] = field(default_factory=list)
    # Interpolation between keyframes: "linear" or "cubic" (periodic spline).
    interpolation: str = "cubic"
    # Control period of the discrete update [s].
    update_period: float = 0.02


@dataclass
class LearnedIk:
    """Learned inverse kinematics (SPEC §3) making the working point follow a circle.

    For fixed-base chains (the manipulator): the working point (far end of the
    last module) tracks a circle in the base module frame ``m0``.
    """

    # Weights file from `modrob ik train` (a relative path is tried against
    # the working folder, then the project folder).
    model: str = "models/ik/manipulator-3.pt"
    # Circle of the target in the base frame m0: centre [m], radius [m],
    # period [s]; the circle lies in the plane normal to `normal`.
    center: list[float] = field(default_factory=lambda: [0.22, 0.0, 0.0])
    radius: float = 0.03
    period: float = 8.0
    normal: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])
    # Refine the network's answer (Levenberg-Marquardt on the DH model).
    refine: bool = True
    # Shape the set-point so the PD equilibrium under gravity is the IK answer.
    gravity_compensation: bool = True
    # Desired joint rates: "finite_difference" of successive IK answers (for a
    # smoothly moving target) or "zero" (a set-point regulator).
    velocity: str = "finite_difference"
    # Control period [s].
    update_period: float = 0.02


#: The tagged union of the scenario's ``controller`` key (the YAML tags).
ControllerSpec = Union[IjspeertCpg, MatsuokaCpg, GaitTable, LearnedIk]


# ----------------------------------------------------------------- tunables
@dataclass(frozen=True)
class ParamInfo:
    """One optimisable parameter: its name, default bounds, unit and meaning."""

    name: str
    lower: float
    upper: float
    unit: str
    description: str
    #: Smallest admissible lower bound (e.g. 0 for amplitudes), or None.
    floor: float | None = None
    #: True if the bound must stay strictly above ``floor`` (frequency, τ).
    strict_floor: bool = False


#: Shape-space profile coefficients besides the constant terms (optimize/space.py).
SHAPE_TERMS = ("slope", "head", "tail")


@dataclass(frozen=True)
class CpgLayout:
    """The parameter vector ``[head.., amp_1..amp_n, X_1..X_n, tail]`` of a CPG kind.

    ``head``: the leading scalars (``frequency``; ``tau, tau_adapt``);
    ``amp``: the per-joint amplitude's name (``amplitude``, ``gain``);
    ``tail``: the last scalar's name for a spec (``phase_lag`` or
    ``phase_scale``; ``coupling``). The named spaces ``default``,
    ``per_joint`` and ``shape`` of :mod:`modrob_drake.optimize.space` are
    built from it.
    """

    head: tuple[str, ...]
    amp: str
    tail: Callable[[Any], str]


@dataclass(frozen=True)
class ControllerKind:
    """Everything about one controller kind (module docstring).

    Attributes:
        name: the kind's short name (``ijspeert``; the optimiser journal's
            ``controller``).
        spec_type: the scenario dataclass; ``spec_type.__name__`` is its YAML tag.
        check: ``check(spec, formation, module, n)`` raises ``ValueError``
            naming the scenario key (``scenario key 'controller.X': ...``).
        core: ``core(spec, n)`` → the numpy core's parameters (validated), or None.
        system: ``system(core, spec, periodic_update)`` → the Drake system, or None.
        with_vector: ``with_vector(spec, vector, n)`` → a spec holding a
            parameter vector's values (``best.yaml``), or None.
        parameters: ``parameters(spec, n, joint_limit)`` → ``{name: ParamInfo}``
            (the optimiser's names; for a kind without ``layout`` in the
            vector's order), or None: nothing to tune.
        layout: the CPG vector layout, or None (then every parameter is in
            the default set and the kind's own space, ``spaces[-1]``).
        spaces: the named optimiser spaces that fit the kind.
        supervisable: the gait supervisor may switch its vector (the policy's
            controllers).
        joint_peaks: ``joint_peaks(spec)`` → ``[(key, peak angle [rad])]``
            for :func:`modrob_drake.scenario.joint_limit_warnings`.
    """

    name: str
    spec_type: type
    check: Callable[..., None]
    core: Callable[[Any, int], Any] | None = None
    system: Callable[..., Any] | None = None
    with_vector: Callable[[Any, np.ndarray, int], Any] | None = None
    parameters: Callable[[Any, int, float], dict] | None = None
    layout: CpgLayout | None = None
    spaces: tuple[str, ...] = ()
    supervisable: bool = False
    joint_peaks: Callable[[Any], list] | None = None

    @property
    def tag(self) -> str:
        """The YAML tag without ``!`` (and the policy's ``controller`` name)."""
        return self.spec_type.__name__

    def vector_size(self, n: int, spec: Any = None) -> int:
        """Size of the parameter vector for n joints (a gait table needs its ``spec``)."""
        if self.layout is not None:
            return len(self.layout.head) + 2 * n + 1
        if spec is None or self.core is None:
            raise ValueError(f"controller {self.tag}: its vector size needs its spec")
        return int(self.core(spec, n).vector_size)

    def default_names(self, spec: Any, n: int) -> list[str]:
        """The optimiser's documented default set for ``spec`` (no layout: every parameter)."""
        if self.layout is None:
            return list(self.parameters(spec, n, math.pi / 2))  # names: whatever the limit
        lo = self.layout
        return [lo.head[0], f"{lo.amp}_scale", "offset", lo.tail(spec)]


_KINDS: list[ControllerKind] = []


def register(kind: ControllerKind) -> ControllerKind:
    """Add ``kind`` to the registry (replacing one of the same spec type); returns it."""
    _KINDS[:] = [k for k in _KINDS if k.spec_type is not kind.spec_type]
    _KINDS.append(kind)
    return kind


def unregister(spec_type: type) -> None:
    """Remove the kind of ``spec_type`` (tests register toy kinds)."""
    _KINDS[:] = [k for k in _KINDS if k.spec_type is not spec_type]


def kinds() -> tuple[ControllerKind, ...]:
    """The registered kinds, in registration order."""
    return tuple(_KINDS)


def kind_of(spec: Any) -> ControllerKind | None:
    """The kind of a controller spec, or None."""
    for k in _KINDS:
        if isinstance(spec, k.spec_type):
            return k
    return None


def kind_named(tag: str) -> ControllerKind | None:
    """The kind whose YAML tag (spec class name) is ``tag``, or None."""
    for k in _KINDS:
        if k.tag == tag:
            return k
    return None


def supervisable_names() -> tuple[str, ...]:
    """Tags of the kinds the gait supervisor may drive (``policy.yaml``'s controllers)."""
    return tuple(k.tag for k in _KINDS if k.supervisable)


def _tags(kinds_: Sequence[ControllerKind]) -> str:
    names = [f"!{k.tag}" for k in kinds_]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def per_joint(values: Sequence[float], n: int) -> np.ndarray:
    """A per-joint (n,) float array of ``values``: one value applies to every joint."""
    v = np.asarray(values, dtype=float)
    return np.full(n, float(v[0])) if v.size == 1 else v.copy()


def _known(spec: Any) -> ControllerKind:
    kind = kind_of(spec)
    if kind is None:
        raise ValueError(f"unknown controller spec {type(spec).__name__}")
    return kind


def core_params(spec: Any, num_joints: int) -> Any:
    """The numpy core's parameters of a controller spec (SPEC §1); ``ValueError`` if invalid."""
    kind = _known(spec)
    if kind.core is None:
        raise ValueError(f"controller {kind.tag} has no core parameters")
    return kind.core(spec, num_joints)


def make_system(spec: Any, num_joints: int, *, periodic_update: bool = True) -> Any:
    """The Drake controller system of a spec (``periodic_update=False``: for playback)."""
    kind = _known(spec)
    if kind.system is None:
        raise ValueError(f"unknown controller spec {type(spec).__name__}")
    return kind.system(kind.core(spec, num_joints), spec, periodic_update)


def parameter_vector(spec: Any, num_joints: int) -> np.ndarray:
    """The spec's parameter vector (the system's ``parameters`` port layout)."""
    return core_params(spec, num_joints).to_vector()


def vector_size(tag_or_spec: Any, num_joints: int) -> int:
    """Size of the parameter vector of a kind (by tag, or by spec) for n joints."""
    if isinstance(tag_or_spec, str):
        kind = kind_named(tag_or_spec)
        if kind is None:
            raise ValueError(f"unknown controller {tag_or_spec!r}")
        return kind.vector_size(num_joints)
    return _known(tag_or_spec).vector_size(num_joints, tag_or_spec)


def check_controller(spec: Any, formation: Any, module: Any, n: int) -> None:
    """Validate a scenario's controller: its keys, then its core parameters.

    ``formation`` is the preset's :class:`~modrob_drake.formation.Formation`,
    ``module`` the scenario's module parameters, ``n`` the number of joints.
    A core's error (``"amplitude must be ..."``) is re-raised with the YAML
    key (``scenario key 'controller.amplitude': ...``).
    """
    kind = kind_of(spec)
    if kind is None:
        fail("controller", spec, f"must be {_tags(_KINDS)}")
    kind.check(spec, formation, module, n)
    if kind.core is None:
        return
    try:
        kind.core(spec, n)
    except ValueError as e:
        word = str(e).split(" ", 1)[0]
        key = f"controller.{word}" if word in {f.name for f in dataclasses.fields(spec)} \
            else "controller"
        raise ValueError(f"scenario key '{key}': {e}") from None


# ----------------------------------------------------------------- shared pieces
def _check_per_joint(key: str, values: Any, n: int) -> None:
    key_finite_list(key, values)
    if len(values) not in (1, n):
        fail(key, values, f"must hold 1 or {n} (joints) numbers")


def _cpg_parameters(out: dict, n: int, limit: float, amp: str) -> None:
    """Per-joint amplitudes (``amp``), offsets and the shape terms (optimize/space.py)."""
    def add(*args, **kwargs):
        p = ParamInfo(*args, **kwargs)
        out[p.name] = p

    what = {"amplitude": ("factor s on the preset amplitudes: R_i = s·R_i", "amplitude R"),
            "gain": ("factor s on the preset output gains: g_i = s·g_i", "output gain g")}[amp]
    add(f"{amp}_scale", 0.2, 2.0, "1", what[0], floor=0.0)
    for i in range(n):
        add(f"{amp}_{i}", 0.0, limit, "rad", f"{what[1]}_{i} of joint {i}", floor=0.0)
    add("offset", -0.5, 0.5, "rad", "shift δ of every offset: X_i = X_i(preset) + δ")
    for i in range(n):
        add(f"offset_{i}", -limit / 2, limit / 2, "rad", f"offset X_{i} of joint {i}")
    where = {"slope": "linear along the body", "head": "bump at the head (last module)",
             "tail": "bump at the tail (module 0)"}
    for t in SHAPE_TERMS:
        add(f"amp_{t}", -1.0, 1.0, "1", f"amplitude scale profile: {where[t]}")
    for t in SHAPE_TERMS:
        add(f"offset_{t}", -limit / 2, limit / 2, "rad", f"offset profile: {where[t]}")


def _cpg_system(system_type_name: str):
    def build(core, spec, periodic_update):
        from .systems import cpg

        return getattr(cpg, system_type_name)(core, update_period=spec.update_period,
                                              periodic_update=periodic_update)
    return build


def _floats(v) -> list[float]:
    return [float(x) for x in v]


# ----------------------------------------------------------------- Ijspeert
def _ijspeert_check(c: IjspeertCpg, formation, module, n: int) -> None:
    key_positive("controller.frequency", c.frequency)
    for key in ("amplitude", "offset"):
        _check_per_joint(f"controller.{key}", getattr(c, key), n)
    if any(v < 0 for v in c.amplitude):
        fail("controller.amplitude", c.amplitude, "must be non-negative")
    key_finite_list("controller.phase_offsets", c.phase_offsets)
    if c.phase_offsets and len(c.phase_offsets) != n:
        fail("controller.phase_offsets", c.phase_offsets,
             f"must be empty or hold {n} (joints) numbers")
    if not math.isfinite(c.phase_lag):
        fail("controller.phase_lag", c.phase_lag, "must be finite")
    key_non_negative("controller.coupling", c.coupling)
    key_positive("controller.a_r", c.a_r)
    key_positive("controller.a_x", c.a_x)
    key_positive("controller.update_period", c.update_period)


def _ijspeert_core(spec: IjspeertCpg, n: int):
    from .control.ijspeert import IjspeertParams

    amplitude = per_joint(spec.amplitude, n)
    offset = per_joint(spec.offset, n)
    if spec.phase_offsets:
        psi = np.asarray(spec.phase_offsets, dtype=float)
        # Locked state of dφ_i/dt = ... sin(φ_j − φ_i − ϕ_ij): φ_j − φ_i = ϕ_ij.
        bias = psi[None, :] - psi[:, None]
        return IjspeertParams.from_phase_bias(
            spec.frequency, amplitude, bias, offset, coupling=spec.coupling,
            a_r=spec.a_r, a_x=spec.a_x)
    return IjspeertParams(frequency=spec.frequency, amplitude=amplitude, offset=offset,
                          phase_lag=spec.phase_lag, coupling=spec.coupling,
                          a_r=spec.a_r, a_x=spec.a_x)


def _ijspeert_with_vector(c: IjspeertCpg, v: np.ndarray, n: int) -> IjspeertCpg:
    changes = dict(frequency=float(v[0]), amplitude=_floats(v[1:1 + n]),
                   offset=_floats(v[1 + n:1 + 2 * n]))
    if c.phase_offsets:
        changes["phase_offsets"] = [float(v[-1] * p) for p in c.phase_offsets]
    else:
        changes["phase_lag"] = float(v[-1])
    return dataclasses.replace(c, **changes)


def _ijspeert_lag(c: IjspeertCpg) -> str:
    return "phase_scale" if c.phase_offsets else "phase_lag"


def _ijspeert_parameters(c: IjspeertCpg, n: int, limit: float) -> dict:
    out = {"frequency": ParamInfo("frequency", 0.25, 2.5, "Hz",
                                  "oscillation frequency ν of every oscillator",
                                  floor=0.0, strict_floor=True)}
    _cpg_parameters(out, n, limit, "amplitude")
    if c.phase_offsets:
        out["phase_scale"] = ParamInfo("phase_scale", 0.0, 2.0, "1",
                                       "factor ϕ on the explicit phase_offsets (1 = preset)")
    else:
        out["phase_lag"] = ParamInfo("phase_lag", 0.0, math.pi, "rad",
                                     "phase lag ϕ of joint i+1 behind joint i (chain)")
    return out


def _ijspeert_peaks(c: IjspeertCpg) -> list:
    amp, off = list(c.amplitude), list(c.offset)
    m = max(len(amp), len(off))
    peak = max(abs(off[i % len(off)]) + amp[i % len(amp)] for i in range(m))
    return [("controller.amplitude + |controller.offset|", peak)]


# ----------------------------------------------------------------- Matsuoka
def _matsuoka_check(c: MatsuokaCpg, formation, module, n: int) -> None:
    for key in ("tau", "tau_adapt", "update_period"):
        key_positive(f"controller.{key}", getattr(c, key))
    for key in ("beta", "inhibition", "tonic"):
        key_non_negative(f"controller.{key}", getattr(c, key))
    if not math.isfinite(c.coupling):
        fail("controller.coupling", c.coupling, "must be finite")
    if not 1 + c.tau / c.tau_adapt < c.inhibition < 1 + c.beta:
        fail("controller.inhibition", c.inhibition,
             f"must satisfy 1 + tau/tau_adapt < inhibition < 1 + beta "
             f"({1 + c.tau / c.tau_adapt:g} < w < {1 + c.beta:g}) to oscillate")
    for key in ("gain", "offset"):
        _check_per_joint(f"controller.{key}", getattr(c, key), n)


def _matsuoka_core(spec: MatsuokaCpg, n: int):
    from .control.matsuoka import MatsuokaParams

    return MatsuokaParams(gain=per_joint(spec.gain, n), offset=per_joint(spec.offset, n),
                          tau=spec.tau, tau_adapt=spec.tau_adapt, beta=spec.beta,
                          inhibition=spec.inhibition, tonic=spec.tonic, coupling=spec.coupling)


def _matsuoka_with_vector(c: MatsuokaCpg, v: np.ndarray, n: int) -> MatsuokaCpg:
    return dataclasses.replace(c, tau=float(v[0]), tau_adapt=float(v[1]),
                               gain=_floats(v[2:2 + n]), offset=_floats(v[2 + n:2 + 2 * n]),
                               coupling=float(v[-1]))


def _matsuoka_parameters(c: MatsuokaCpg, n: int, limit: float) -> dict:
    out = {"tau": ParamInfo("tau", 0.03, 0.18, "s", "rise time constant τ", floor=0.0,
                            strict_floor=True),
           "tau_adapt": ParamInfo("tau_adapt", 0.1, 0.6, "s", "adaptation time constant τ'",
                                  floor=0.0, strict_floor=True)}
    _cpg_parameters(out, n, limit, "gain")
    out["coupling"] = ParamInfo("coupling", -2.0, 2.0, "1",
                                "inter-joint cross-inhibition weight c")
    return out


# ----------------------------------------------------------------- gait table
def _gait_table_check(c: GaitTable, formation, module, n: int) -> None:
    key_positive("controller.period", c.period)
    key_positive("controller.update_period", c.update_period)
    if c.interpolation not in ("linear", "cubic"):
        fail("controller.interpolation", c.interpolation, "must be 'linear' or 'cubic'")
    if len(c.keyframes) < 2:
        fail("controller.keyframes", c.keyframes, "must hold at least 2 keyframes")
    for k, row in enumerate(c.keyframes):
        key_finite_list(f"controller.keyframes[{k}]", row, n)


def _gait_table_core(spec: GaitTable, n: int):
    from .control.gait_table import GaitTableCore

    return GaitTableCore(np.asarray(spec.keyframes, dtype=float), spec.period,
                         interpolation=spec.interpolation)


def _gait_table_system(core, spec: GaitTable, periodic_update: bool):
    from .systems.gait_table import GaitTableSystem

    return GaitTableSystem(core, update_period=spec.update_period,
                           periodic_update=periodic_update)


def _gait_table_with_vector(c: GaitTable, v: np.ndarray, n: int) -> GaitTable:
    return dataclasses.replace(c, period=float(v[0]),
                               keyframes=[_floats(row) for row in v[1:].reshape(-1, n)])


def _gait_table_parameters(c: GaitTable, n: int, limit: float) -> dict:
    out = {"period": ParamInfo("period", 0.4, 4.0, "s", "period T of one gait cycle",
                               floor=0.0, strict_floor=True)}
    for j in range(len(c.keyframes)):
        for i in range(n):
            out[f"keyframe_{j}_{i}"] = ParamInfo(f"keyframe_{j}_{i}", -limit, limit, "rad",
                                                 f"angle of joint {i} in keyframe {j}")
    return out


def _gait_table_peaks(c: GaitTable) -> list:
    return [("controller.keyframes", max((abs(v) for row in c.keyframes for v in row),
                                         default=0.0))]


# ----------------------------------------------------------------- learned IK
def _learned_ik_check(c: LearnedIk, formation, module, n: int) -> None:
    if not formation.fixed_base or not formation.is_chain():
        fail("controller", "!LearnedIk", "needs a fixed-base chain formation (manipulator-<n>)")
    if not c.model:
        fail("controller.model", c.model, "must name a weights file")
    key_finite_list("controller.center", c.center, 3)
    key_finite_list("controller.normal", c.normal, 3)
    if not any(c.normal):
        fail("controller.normal", c.normal, "must be a non-zero vector")
    key_non_negative("controller.radius", c.radius)
    reach = formation.num_modules * module.size  # > the straight chain's (n - 1/2) × size
    far = float(np.linalg.norm(c.center)) + c.radius
    if far > reach:
        fail("controller.center", c.center,
             f"with controller.radius {c.radius:g} the target circle reaches {far:.3f} m "
             f"from the base, beyond the chain's reach ({formation.num_modules} modules × "
             f"{module.size:g} m = {reach:.3f} m): unreachable")
    if c.velocity not in ("zero", "finite_difference"):
        fail("controller.velocity", c.velocity, "must be 'zero' or 'finite_difference'")
    key_positive("controller.period", c.period)
    key_positive("controller.update_period", c.update_period)


_CPG_SPACES = ("default", "per_joint", "shape")

register(ControllerKind(
    name="ijspeert", spec_type=IjspeertCpg, check=_ijspeert_check, core=_ijspeert_core,
    system=_cpg_system("IjspeertCpgSystem"), with_vector=_ijspeert_with_vector,
    parameters=_ijspeert_parameters,
    layout=CpgLayout(head=("frequency",), amp="amplitude", tail=_ijspeert_lag),
    spaces=_CPG_SPACES, supervisable=True, joint_peaks=_ijspeert_peaks))
register(ControllerKind(
    name="matsuoka", spec_type=MatsuokaCpg, check=_matsuoka_check, core=_matsuoka_core,
    system=_cpg_system("MatsuokaCpgSystem"), with_vector=_matsuoka_with_vector,
    parameters=_matsuoka_parameters,
    layout=CpgLayout(head=("tau", "tau_adapt"), amp="gain", tail=lambda c: "coupling"),
    spaces=_CPG_SPACES, supervisable=True))
register(ControllerKind(
    name="gait_table", spec_type=GaitTable, check=_gait_table_check, core=_gait_table_core,
    system=_gait_table_system, with_vector=_gait_table_with_vector,
    parameters=_gait_table_parameters, spaces=("default", "gait_table"),
    joint_peaks=_gait_table_peaks))
register(ControllerKind(name="learned_ik", spec_type=LearnedIk, check=_learned_ik_check))
