"""Open-loop set-point playback: a gait's set-points with no Python on the simulation path.

A plain rollout (no camera, no supervisor: every optimisation and study
rollout) drives the plant with a gait whose set-points do not depend on the
plant's state: the CPGs of SPEC §1 (Ijspeert, Matsuoka) with fixed parameters
and the gait table. Their sequence ``desired_state(t_k)``, ``t_k = k h``, is a
function of the parameters and the initial oscillator state alone, so it can
be computed ahead of the plant, in chunks of simulated time, with the same
numpy core the closed-loop :class:`~modrob_drake.systems.cpg.IjspeertCpgSystem`
steps (bit-identical values), and replayed by C++ systems:

    TrajectorySource (the samples at t_k) → ZeroOrderHold → plant

The hold, Drake's ``ZeroOrderHold`` with period ``h`` and offset 0, samples
the source at exactly the times the closed-loop system's periodic update
runs and holds the value, so the plant sees the same value on the same steps
as with the closed-loop system (Drake semantics: the value written at ``t_k``
is seen on ``(t_k, t_{k+1}]``; before the first update the hold's state,
which :meth:`SetpointPlayback.start` sets to the gait system's held
``desired_state``). (A discrete ``LinearSystem`` ``x⁺ = u`` does the same but
measured 0.7 MiB more resident memory per rollout.) The
source's trajectory is a ``DiscreteTimeTrajectory`` (the samples at the
times ``t_k``, matched to a quarter control period, so the sample read at
``t_k`` never depends on rounding of the event time): measured about 8×
cheaper to build and 40× cheaper to hand to the source than the
``PiecewisePolynomial.ZeroOrderHold`` of the same samples, whose every entry
is a polynomial object. The hold is the only reader of the source, and only
at its update times ``t_k``.

The gait system itself stays in the diagram (built with
``periodic_update=False``: no event, so no Python per control period) as the
holder of the gait's numeric parameters and initial oscillator state, so one
built diagram is re-run with new gaits exactly as before
(``controller.set_parameters(context, p)``).

Python runs once per chunk (:meth:`SetpointPlayback.ensure`, called by
:func:`modrob_drake.simulate.simulate` before each ``AdvanceTo``), never per
plant step or per control period. Past the prepared horizon the source
throws (no sample at that time), so a simulation advanced beyond it
without ``ensure`` fails loudly instead of holding the last set-point.

The playback state (the generator of the next samples) lives on this object,
not in the Context, as the metric sink's log does: one simulation at a time per
built diagram.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Context, DiagramBuilder, OutputPort
from pydrake.systems.primitives import TrajectorySource, ZeroOrderHold
from pydrake.trajectories import DiscreteTimeTrajectory, PiecewisePolynomial

__all__ = ["SetpointPlayback"]


class SetpointPlayback:
    """C++ replay of a gait system's set-points (see the module docstring).

    Args:
        builder: the diagram builder; the source and the hold are added to it.
        gait: a gait system built with ``periodic_update=False`` that offers
            ``setpoint_generator(context)`` (the CPG systems and the gait
            table), already added to ``builder``.
    """

    def __init__(self, builder: DiagramBuilder, gait) -> None:
        self._gait = gait
        self._h = float(gait.update_period)
        size = 2 * gait.num_joints
        self._size = size
        self._source = builder.AddSystem(TrajectorySource(
            PiecewisePolynomial(np.full((size, 1), np.nan))))
        self._source.set_name("setpoint_source")
        self._hold = builder.AddSystem(ZeroOrderHold(self._h, size))
        self._hold.set_name("setpoint_hold")
        builder.Connect(self._source.get_output_port(), self._hold.get_input_port())
        self._generator = None
        self._next_k = 0                      # index of the next sample to generate
        self._buffer = np.zeros((0, size))    # the samples of the current window (up to next_k - 1)

    @property
    def gait(self):
        """The gait system whose set-points are replayed."""
        return self._gait

    @property
    def update_period(self) -> float:
        """Control period h [s] (the hold's period)."""
        return self._h

    def get_desired_state_output_port(self) -> OutputPort:
        """``[θ; θ̇]`` (2n) held between control updates, as the gait system's port."""
        return self._hold.get_output_port()

    def start(self, context: Context) -> None:
        """Begin a run from the gait's parameters and state in ``context`` (root context).

        Call after the context is reset and the gait parameters are set,
        before ``Simulator.Initialize()``: the hold starts at the gait
        system's held ``desired_state``, the generator at its oscillator state.
        """
        gait_context = self._gait.GetMyContextFromRoot(context)
        self._generator = self._gait.setpoint_generator(gait_context)
        self._next_k = 0
        self._buffer = np.zeros((0, self._size))
        self._hold.SetVectorState(self._hold.GetMyMutableContextFromRoot(context),
                                  self._gait.held_desired_state(gait_context))
        self._source.UpdateTrajectory(PiecewisePolynomial(np.full((self._size, 1), np.nan)))

    def ensure(self, t_end: float, now: float = 0.0, prepare_until: float | None = None) -> None:
        """Make the source cover every control update in ``[now, t_end]`` [s].

        ``now`` is the simulator's current time (updates before it are
        done). If ``t_end`` is already covered, nothing happens; else the
        samples after the last prepared one are generated up to
        ``max(t_end, prepare_until)`` (one spare) — ``prepare_until`` lets a
        caller prepare a longer window at once — and the source's trajectory
        is replaced by the samples from the update at ``now`` (not yet run
        when ``AdvanceTo(now)`` returned) to the new end.
        """
        if self._generator is None:
            raise RuntimeError("SetpointPlayback.ensure before start(context)")
        if int(math.floor(t_end / self._h + 1e-9)) + 1 < self._next_k:
            return
        if prepare_until is not None:
            t_end = max(t_end, prepare_until)
        k_end = int(math.floor(t_end / self._h + 1e-9)) + 1
        k_now = max(0, int(math.floor(now / self._h + 1e-9)) - 1)
        new = self._generator(k_end + 1 - self._next_k)       # samples next_k..k_end
        keep = min(len(self._buffer), max(0, self._next_k - k_now))  # old samples still needed
        window = np.vstack([self._buffer[len(self._buffer) - keep:], new])
        k_first = k_end + 1 - len(window)
        self._buffer = window
        self._next_k = k_end + 1
        # Sample k at t_k = k h (matched within h / 4); none after the window.
        times = np.arange(k_first, k_end + 1, dtype=float) * self._h
        self._source.UpdateTrajectory(DiscreteTimeTrajectory(
            times, list(window.reshape(len(window), self._size, 1)), 0.25 * self._h))
