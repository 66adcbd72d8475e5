"""CPG LeafSystems (SPEC §1): Ijspeert phase oscillators and Matsuoka neurons.

Thin Drake wrappers of :mod:`modrob_drake.control.ijspeert` and
:mod:`modrob_drake.control.matsuoka`: ports, state, one periodic event; all
dynamics live in the cores.

Contract shared with :class:`modrob_drake.systems.gait_table.GaitTableSystem`:

* output port ``desired_state`` (size 2n) = ``[θ (n); θ̇ (n)]``, to connect to
  a ``MultibodyPlant`` model instance's ``desired_state`` input port;
* it is a *state* output port of its own discrete-state group, so evaluating
  it (every plant step) never calls Python;
* a periodic discrete update every ``update_period`` seconds (offset 0) is
  the only Python on the simulation path. At update time ``t_k`` it reads the
  oscillator state ``x(t_k)`` and the parameters ``p``, writes
  ``desired_state = output(x(t_k), p)`` (held, zero-order, until ``t_{k+1}``)
  and advances the oscillator group to ``x(t_{k+1}) = step(x(t_k), p, h)``
  (fixed-step RK4). So the value written at ``t_k`` is the core's output at
  ``t_k``; between updates the oscillator group already holds the next
  sample's state. Drake semantics: the value written at ``t_k`` is seen on
  ``(t_k, t_{k+1}]`` — a publish or another system's discrete update (the
  plant's step) *at* ``t_k`` still reads the previous value; before the first
  update the default state (= the core's output of the initial state) is seen;
* parameters: a numeric Parameter of the Context holds the parameter vector
  (layout of ``Params.to_vector``) so one built diagram can be re-run with new
  gait parameters (:meth:`set_parameters`). The optional vector input port
  ``parameters`` overrides it when connected (read at every update; the CPG
  state converges, so θ stays continuous when the parameters jump).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import (BasicVector, Context, InputPort, LeafSystem,
                                       OutputPort)

from modrob_drake._checks import period
from modrob_drake.control.ijspeert import IjspeertCore, IjspeertParams
from modrob_drake.control.matsuoka import MatsuokaCore, MatsuokaParams

__all__ = ["IjspeertCpgSystem", "MatsuokaCpgSystem"]


def own_context(system: LeafSystem, context: Context) -> Context:
    """``context`` if it is ``system``'s own, else its subcontext of the root ``context``."""
    try:
        system.ValidateContext(context)
        return context
    except RuntimeError:
        return system.GetMyMutableContextFromRoot(context)


class _CpgSystemBase(LeafSystem):
    """Shared LeafSystem wrapper of a stateless CPG core (see the module docstring)."""

    _params_type: type = object
    _core_type: type = object

    def __init__(self, params, *, update_period: float = 0.02, initial_state=None,
                 periodic_update: bool = True) -> None:
        super().__init__()
        self._cached_key: bytes | None = None
        self._cached_params = None
        if not isinstance(params, self._params_type):
            raise ValueError(
                f"params must be {self._params_type.__name__}, got {type(params).__name__}")
        self._h = period("update_period", update_period)
        self._core = self._core_type()
        self._params = params
        n = params.num_joints
        size = self._core.state_size(n)
        if initial_state is None:
            x0 = self._core.default_state(params)
        else:
            x0 = np.array(initial_state, dtype=float)
            if x0.shape != (size,):
                raise ValueError(
                    f"initial_state must have shape ({size},) (layout of "
                    f"{self._core_type.__name__}), got {x0.shape}")
            if not np.all(np.isfinite(x0)):
                raise ValueError(f"initial_state must be finite, got {x0!r}")
        self._x0 = x0
        theta, dtheta = self._core.output(x0, params)

        self._param_index = self.DeclareNumericParameter(BasicVector(params.to_vector()))
        self._osc_group = self.DeclareDiscreteState(x0)
        self._desired_group = self.DeclareDiscreteState(np.concatenate([theta, dtheta]))
        self._params_port = self.DeclareVectorInputPort(
            name="parameters", size=params.vector_size)
        self._desired_port = self.DeclareStateOutputPort("desired_state", self._desired_group)
        self._periodic_update = bool(periodic_update)
        if self._periodic_update:
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._h, offset_sec=0.0, update=self._DoUpdate)
        self._cache_key: bytes | None = None
        self._cache_params = params

    # ------------------------------------------------------------ accessors
    @property
    def num_joints(self) -> int:
        """n, the number of joints (desired_state has size 2n)."""
        return self._params.num_joints

    @property
    def params(self):
        """The constructor parameters (the numeric Parameter's default)."""
        return self._params

    @property
    def update_period(self) -> float:
        """Control period h [s] of the discrete update."""
        return self._h

    @property
    def oscillator_state_group(self) -> int:
        """Index of the discrete-state group holding the oscillator state."""
        return int(self._osc_group)

    @property
    def desired_state_group(self) -> int:
        """Index of the discrete-state group holding the held ``[θ; θ̇]``."""
        return int(self._desired_group)

    def get_desired_state_output_port(self) -> OutputPort:
        """Output ``desired_state`` (2n) = ``[θ; θ̇]``, held between updates."""
        return self._desired_port

    def get_parameters_input_port(self) -> InputPort:
        """Optional input ``parameters`` (layout of ``Params.to_vector``)."""
        return self._params_port

    # ------------------------------------------------------------ parameters
    def _own_context(self, context: Context) -> Context:
        return own_context(self, context)

    def _params_from_vector(self, vector):
        v = np.asarray(vector, dtype=float)
        if v.shape != (self._params.vector_size,):
            raise ValueError(
                f"parameters must have size {self._params.vector_size}, got shape {v.shape}")
        key = v.tobytes()
        if key != self._cache_key:
            self._cache_params = self._params.with_vector(v)  # validates
            self._cache_key = key
        return self._cache_params

    def _check_structure(self, params) -> None:
        """Only the vector part may differ from the constructor parameters."""
        ref = self._params.with_vector(params.to_vector())
        for f in dataclasses.fields(ref):
            a, b = getattr(ref, f.name), getattr(params, f.name)
            if not np.array_equal(np.asarray(a), np.asarray(b)):
                raise ValueError(
                    f"params.{f.name} differs from the system's ({b!r} vs {a!r}); only "
                    "the parameter-vector fields can change after construction")

    def get_parameters(self, context: Context):
        """The parameters held by the Context's numeric Parameter (root or own context)."""
        ctx = self._own_context(context)
        return self._params_from_vector(ctx.get_numeric_parameter(self._param_index).get_value())

    def set_parameters(self, context: Context, params) -> None:
        """Write gait parameters into ``context`` (the root context or this system's).

        ``params`` is a ``Params`` object with the constructor's structure or
        a parameter vector. The numeric Parameter is overwritten and the held
        ``desired_state`` is recomputed from the oscillator state in the
        context, so that it stays consistent with the new parameters (call
        it before ``Simulator.Initialize()``). The ``parameters`` input port,
        when connected, still overrides these values at every update.

        Re-running one diagram: ``ctx.SetTime(0)``,
        ``diagram.SetDefaultContext(ctx)`` (resets state *and* parameters),
        ``system.set_parameters(ctx, p)``, ``simulator.Initialize()``.
        """
        if isinstance(params, self._params_type):
            self._check_structure(params)
            vec = params.to_vector()
        else:
            vec = np.asarray(params, dtype=float)
        p = self._params_from_vector(vec)
        ctx = self._own_context(context)
        ctx.get_mutable_numeric_parameter(self._param_index).SetFromVector(p.to_vector())
        x = ctx.get_discrete_state(self._osc_group).get_value()
        theta, dtheta = self._core.output(x, p)
        ctx.SetDiscreteState(int(self._desired_group), np.concatenate([theta, dtheta]))

    # ------------------------------------------------------------ open loop
    def held_desired_state(self, context: Context) -> np.ndarray:
        """The held ``[θ; θ̇]`` in ``context`` (what the output port shows before the first update)."""
        ctx = self._own_context(context)
        return np.array(ctx.get_discrete_state(self._desired_group).get_value())

    def setpoint_key(self, context: Context) -> tuple:
        """What :meth:`setpoint_generator`'s sequence depends on, as a hashable key.

        The system's type, the control period, every field of the parameters
        in ``context`` (the numeric Parameter and the fixed structure: shape
        and bytes of each) and the oscillator state: equal keys, equal
        sequences (the cache of :mod:`modrob_drake.systems.playback`).
        """
        ctx = self._own_context(context)
        p = self.get_parameters(ctx)
        x = np.asarray(ctx.get_discrete_state(self._osc_group).get_value(), dtype=float)
        fields = []
        for f in dataclasses.fields(p):
            v = np.asarray(getattr(p, f.name), dtype=float)
            fields.append((f.name, v.shape, v.tobytes()))
        return (type(self).__module__, type(self).__qualname__, self._h, x.tobytes(),
                tuple(fields))

    def setpoint_generator(self, context: Context):
        """The open-loop set-point sequence from the state and parameters in ``context``.

        Returns ``next(count) -> (count, 2n)``: the values ``[θ; θ̇]`` this
        system's periodic update writes at ``t_k, t_{k+1}, …`` (first call:
        ``t_0 = 0``), i.e. ``output(x_k, p)`` with ``x_{k+1} = step(x_k, p,
        h)`` (SPEC §1, the same core calls as the update, so the same values
        bit for bit), for a fixed parameter vector (the numeric Parameter;
        the ``parameters`` input port is not read: open loop).
        Used by :class:`~modrob_drake.systems.playback.SetpointPlayback`.
        """
        ctx = self._own_context(context)
        p = self.get_parameters(ctx)
        x = np.array(ctx.get_discrete_state(self._osc_group).get_value())
        core, h = self._core, self._h

        def next_samples(count: int) -> np.ndarray:
            nonlocal x
            out, x = core.output_sequence(x, p, h, count)
            return out

        return next_samples

    # ------------------------------------------------------------ update
    def _DoUpdate(self, context: Context, discrete_state) -> None:
        if self._params_port.HasValue(context):
            vec = self._params_port.Eval(context)
        else:
            vec = context.get_numeric_parameter(self._param_index).get_value()
        # Building (and validating) the parameter object costs more than one
        # oscillator step: reuse it while the vector is unchanged.
        key = np.asarray(vec, dtype=float).tobytes()
        if key != self._cached_key:
            self._cached_params = self._params_from_vector(vec)
            self._cached_key = key
        p = self._cached_params
        x = context.get_discrete_state(self._osc_group).get_value()
        theta, dtheta = self._core.output(x, p)
        discrete_state.get_mutable_vector(self._desired_group).SetFromVector(
            np.concatenate([theta, dtheta]))
        discrete_state.get_mutable_vector(self._osc_group).SetFromVector(
            self._core.step(x, p, self._h))


class IjspeertCpgSystem(_CpgSystemBase):
    """Ijspeert CPG of SPEC §1 as a discrete-time LeafSystem.

    Args:
        params: :class:`~modrob_drake.control.ijspeert.IjspeertParams`.
        update_period: control period h [s] > 0 (default 0.02 = 50 Hz); the
            oscillator is integrated over each h by RK4 with substeps <= 20 ms
            (``MAX_SUBSTEP``).
        initial_state: oscillator state (5n, layout ``[φ, r, ṙ, x, ẋ]``);
            default all zeros, so the set-point starts at 0 and converges
            smoothly to the gait.
        periodic_update: False builds the system without its periodic
            update (no Python per control period): it then only holds the
            parameters and initial state for
            :class:`~modrob_drake.systems.playback.SetpointPlayback`, which
            replays :meth:`setpoint_generator` in C++ (plain rollouts).

    Ports: input ``parameters`` (2n+2: ``[ν, R_1..R_n, X_1..X_n, ϕ]``,
    optional), output ``desired_state`` (2n). See the module docstring.
    """

    _params_type = IjspeertParams
    _core_type = IjspeertCore


class MatsuokaCpgSystem(_CpgSystemBase):
    """Matsuoka CPG of SPEC §1 as a discrete-time LeafSystem.

    Args:
        params: :class:`~modrob_drake.control.matsuoka.MatsuokaParams`.
        update_period: control period h [s] > 0 (default 0.02); RK4 substeps
            <= min(20 ms, min(τ, τ')/10).
        initial_state: neuron state (4n, layout ``[u_1, u_2, v_1, v_2]``);
            default ``u = 0, v_1 = 0.1 s, v_2 = 0`` (θ starts at the offset).
        periodic_update: as for :class:`IjspeertCpgSystem`.

    Ports: input ``parameters`` (2n+3: ``[τ, τ', g_1..g_n, X_1..X_n, c]``,
    optional), output ``desired_state`` (2n). See the module docstring.
    """

    _params_type = MatsuokaParams
    _core_type = MatsuokaCore
