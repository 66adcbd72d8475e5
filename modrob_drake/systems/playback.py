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

Re-runs of one gait reuse its set-points: a gait system that offers
``setpoint_key(context)`` (the CPG systems: everything the sequence depends
on — the system's type, control period, every parameter field and the
initial oscillator state) has its generated samples kept in a small
process-wide cache (:data:`SEQUENCE_CACHE_SIZE` most recent sequences,
:func:`clear_setpoint_cache`), so the same gait on several built diagrams
(rescores on several terrain instances, the study's cross-evaluation) or
re-run on one computes them once. A cached sequence is extended by its own
generator when a later run needs more of it; its values are the generator's,
so a cached run is the fresh run bit for bit (``tests/test_playback.py``).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from typing import Any

import numpy as np
from pydrake.systems.framework import Context, DiagramBuilder, OutputPort
from pydrake.systems.primitives import TrajectorySource, ZeroOrderHold
from pydrake.trajectories import DiscreteTimeTrajectory, PiecewisePolynomial

__all__ = ["SetpointPlayback", "clear_setpoint_cache", "prepared_simulator",
           "SEQUENCE_CACHE_SIZE"]

#: How many set-point sequences the process keeps (most recently started first).
SEQUENCE_CACHE_SIZE = 4

_SEQUENCES: OrderedDict = OrderedDict()
#: Guards :data:`_SEQUENCES` (a study's parallel cells build diagrams in several threads).
_SEQUENCES_LOCK = threading.Lock()


def clear_setpoint_cache() -> None:
    """Forget every cached set-point sequence (the next runs generate theirs afresh)."""
    with _SEQUENCES_LOCK:
        _SEQUENCES.clear()


def prepared_simulator(built: Any, duration: float):
    """A ``Simulator`` of an open-loop built diagram (``build(..., open_loop=True)``) with
    every set-point up to ``duration`` [s] prepared beforehand, initialised: advancing it
    to ``duration`` runs no Python at all (the plant, the scene graph, the C++ set-point
    source, hold and loggers), the floor a benchmark times a rollout against. The
    set-point cache is cleared first, so the gait's set-points are generated as a
    first rollout's are."""
    from pydrake.systems.analysis import Simulator

    if getattr(built, "playback", None) is None:
        raise ValueError("prepared_simulator needs a diagram built with open_loop=True "
                         "(a plain rollout: no camera, no supervisor)")
    sim = Simulator(built.diagram)
    clear_setpoint_cache()
    built.playback.start(sim.get_mutable_context())
    built.playback.ensure(duration)
    sim.Initialize()
    return sim


class _Sequence:
    """Samples ``0 … len − 1`` of one gait's set-point sequence and the generator of the next."""

    def __init__(self, generator, size: int) -> None:
        self._generator = generator
        self._data = np.empty((0, size))
        self._len = 0
        # The generator is stateful: two threads replaying the same cached gait
        # must not step it at once. A returned view stays valid: samples below
        # ``_len`` are never written again (a grown buffer is a new array).
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return self._len

    def upto(self, k_end: int) -> np.ndarray:
        """Samples ``0 … k_end`` (generating the missing ones; the storage doubles as it grows)."""
        need = k_end + 1
        with self._lock:
            if need > self._len:
                new = self._generator(need - self._len)
                if need > len(self._data):
                    data = np.empty((max(need, 2 * len(self._data)), self._data.shape[1]))
                    data[:self._len] = self._data[:self._len]
                    self._data = data
                self._data[self._len:need] = new
                self._len = need
            return self._data[:need]


def _sequence_for(gait, gait_context, size: int) -> _Sequence:
    """The cached sequence of the gait in ``gait_context``, or a new one (cached if it has a key)."""
    key_fn = getattr(gait, "setpoint_key", None)
    key = None if key_fn is None else key_fn(gait_context)
    if key is None:
        return _Sequence(gait.setpoint_generator(gait_context), size)
    with _SEQUENCES_LOCK:
        seq = _SEQUENCES.get(key)
        if seq is None:
            seq = _SEQUENCES[key] = _Sequence(gait.setpoint_generator(gait_context), size)
        _SEQUENCES.move_to_end(key, last=False)
        while len(_SEQUENCES) > SEQUENCE_CACHE_SIZE:
            _SEQUENCES.popitem()
    return seq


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
        self._sequence: _Sequence | None = None
        self._next_k = 0                      # index of the first sample not yet in the source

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
        self._sequence = _sequence_for(self._gait, gait_context, self._size)
        self._next_k = 0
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
        if self._sequence is None:
            raise RuntimeError("SetpointPlayback.ensure before start(context)")
        if int(math.floor(t_end / self._h + 1e-9)) + 1 < self._next_k:
            return
        if prepare_until is not None:
            t_end = max(t_end, prepare_until)
        k_end = int(math.floor(t_end / self._h + 1e-9)) + 1
        k_now = max(0, int(math.floor(now / self._h + 1e-9)) - 1)
        k_first = min(k_now, self._next_k)    # the samples still needed, from the update at now
        window = self._sequence.upto(k_end)[k_first:]
        self._next_k = k_end + 1
        # Sample k at t_k = k h (matched within h / 4); none after the window.
        times = np.arange(k_first, k_end + 1, dtype=float) * self._h
        self._source.UpdateTrajectory(DiscreteTimeTrajectory(
            times, list(window.reshape(len(window), self._size, 1)), 0.25 * self._h))
