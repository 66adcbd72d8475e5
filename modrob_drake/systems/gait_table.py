"""Gait-table LeafSystem: the open-loop baseline of SPEC §1.

Thin Drake wrapper of :class:`modrob_drake.control.gait_table.GaitTableCore` with
the same output contract as the CPG systems (:mod:`modrob_drake.systems.cpg`):
output port ``desired_state`` (2n) = ``[θ; θ̇]``, a state output port of a
discrete-state group (no Python when it is evaluated), refreshed by a periodic
discrete update every ``update_period`` (offset 0) that samples the table at
the update time ``t_k`` and holds it (seen on ``(t_k, t_{k+1}]`` in Drake's
event semantics, see :mod:`modrob_drake.systems.cpg`). The default state is
the table sampled at t = 0, so a simulation started at t = 0 is consistent
from its first step.

The table's period and keyframes are also a numeric parameter of the
context (:meth:`GaitTableCore.to_vector` layout), so one built diagram plays
any table of the same shape (:meth:`GaitTableSystem.set_parameters`, as the
CPG systems): the gait optimiser's ``gait_table`` space uses it.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem, OutputPort

from modrob_drake.control.gait_table import GaitTableCore
from modrob_drake._checks import period
from modrob_drake.systems.cpg import own_context

__all__ = ["GaitTableSystem"]


class GaitTableSystem(LeafSystem):
    """Plays a :class:`~modrob_drake.control.gait_table.GaitTableCore` open loop (SPEC §1).

    Args:
        table: the gait table (n joints).
        update_period: control period h [s] > 0 (default 0.02).
        periodic_update: False builds it without the update event, for
            :class:`~modrob_drake.systems.playback.SetpointPlayback` (plain
            rollouts replay :meth:`setpoint_generator` in C++).

    Output ``desired_state`` (2n): ``[table.position(t_k); table.velocity(t_k)]``
    held over ``[t_k, t_k + h)``.
    """

    def __init__(self, table: GaitTableCore, *, update_period: float = 0.02,
                 periodic_update: bool = True) -> None:
        super().__init__()
        if not isinstance(table, GaitTableCore):
            raise ValueError(f"table must be a GaitTableCore, got {type(table).__name__}")
        self._table = table
        self._h = period("update_period", update_period)
        self._cache_key, self._cache_table = table.to_vector().tobytes(), table
        self._param_index = self.DeclareNumericParameter(BasicVector(table.to_vector()))
        self._desired_group = self.DeclareDiscreteState(table.desired_state(0.0))
        self._desired_port = self.DeclareStateOutputPort("desired_state", self._desired_group)
        if periodic_update:
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._h, offset_sec=0.0, update=self._DoUpdate)

    @property
    def num_joints(self) -> int:
        """n (desired_state has size 2n)."""
        return self._table.num_joints

    @property
    def table(self) -> GaitTableCore:
        """The gait table played by default (the numeric parameter's default)."""
        return self._table

    @property
    def params(self) -> GaitTableCore:
        """The default table: ``params.with_vector(v)`` validates a parameter vector."""
        return self._table

    def _table_from_vector(self, vector) -> GaitTableCore:
        v = np.asarray(vector, dtype=float)
        key = v.tobytes()
        if key != self._cache_key:
            self._cache_table = self._table.with_vector(v)  # validates
            self._cache_key = key
        return self._cache_table

    def get_parameters(self, context: Context) -> GaitTableCore:
        """The table held by the context's numeric parameter (root or own context)."""
        ctx = own_context(self, context)
        return self._table_from_vector(ctx.get_numeric_parameter(self._param_index).get_value())

    def set_parameters(self, context: Context, table) -> None:
        """Write a table (a :class:`GaitTableCore` of the same shape, or its vector) into ``context``.

        The held ``desired_state`` becomes the new table at the context's
        time (call it before ``Simulator.Initialize()``).
        """
        vec = table.to_vector() if isinstance(table, GaitTableCore) else np.asarray(table, float)
        t = self._table_from_vector(vec)
        ctx = own_context(self, context)
        ctx.get_mutable_numeric_parameter(self._param_index).SetFromVector(t.to_vector())
        ctx.SetDiscreteState(int(self._desired_group), t.desired_state(ctx.get_time()))

    @property
    def update_period(self) -> float:
        """Control period h [s]."""
        return self._h

    def get_desired_state_output_port(self) -> OutputPort:
        """Output ``desired_state`` (2n) = ``[θ; θ̇]``, held between updates."""
        return self._desired_port

    def held_desired_state(self, context: Context) -> np.ndarray:
        """The held ``[θ; θ̇]`` in ``context`` (the table at t = 0 by default)."""
        ctx = own_context(self, context)
        return np.array(ctx.get_discrete_state(self._desired_group).get_value())

    def setpoint_generator(self, context: Context):
        """``next(count) -> (count, 2n)``: the table sampled at ``t_k = k h``, k = 0, 1, …

        The values the periodic update writes (SPEC §1 gait table) with the
        table of the context's numeric parameter, for
        :class:`~modrob_drake.systems.playback.SetpointPlayback`.
        """
        k = 0
        table, h = self.get_parameters(context), self._h

        def next_samples(count: int) -> np.ndarray:
            nonlocal k
            out = np.array([table.desired_state((k + i) * h) for i in range(count)])
            k += count
            return out.reshape(count, 2 * table.num_joints)

        return next_samples

    def _DoUpdate(self, context: Context, discrete_state) -> None:
        table = self._table_from_vector(
            context.get_numeric_parameter(self._param_index).get_value())
        discrete_state.get_mutable_vector(self._desired_group).SetFromVector(
            table.desired_state(context.get_time()))
