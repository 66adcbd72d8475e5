"""StuckRetry: back off and try again where the robot is stuck (a reflex above the gait).

An open-loop gait meets an obstacle at whatever phase of its cycle it gets
there. At a riser close to the robot's reach only some phases take the body
over (``bench/instance_sweep.py``: the caterpillar-9's preset gait crosses
8 cm stairs from 2 of 9 starting points); at the others it stays at the riser
and rocks there for the rest of the run, each cycle repeating the last. This
system watches the route progress of the centre of mass and, when it has
gained less than ``min_progress`` over ``window`` seconds, runs the gait
backwards for ``back_time`` seconds (the Ijspeert wave reversed: ϕ → −ϕ,
SPEC §1's phase bias ϕ_ij in ``dφ_i/dt`` with the opposite sign) and then
forwards again, so the robot meets the riser anew, at another phase.
Measured on 10 held-out courses (README, "A reflex above the gait"): the
preset gait then crosses 5 cm stairs on 10 of 10 (open loop 2), 6 cm on 7
(open loop 3), 8 cm on 1 (open loop 2).

It sits between a gait source and the CPG's ``parameters`` input: input
``parameters`` (optional: the gait supervisor's output; unconnected = the
scenario's own gait) and ``com_state`` (the formation's ``[p_WScm; v_WScm]``);
output ``parameters``. The progress ``s`` is SPEC §5's ``s_t`` (the arc-length
position of the route point nearest the centre of mass,
:func:`~modrob_drake.metrics.ground_under`), sampled every ``period`` seconds.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from .._checks import period as checked_period
from .._checks import real_number
from ..metrics import ground_under

__all__ = ["StuckRetry", "reverse_parameters"]

#: Book entries: [backing off (0/1), mode start time, backs-off so far].
_MODE, _SINCE, _TRIES = range(3)


def reverse_parameters(spec, vector) -> np.ndarray:
    """The parameter vector of ``spec``'s gait run backwards.

    For an Ijspeert CPG (SPEC §1) the travelling wave's direction is the sign
    of the phase lag ϕ (``ϕ_ij = ϕ · P_ij``, the last entry of
    ``[ν, R_1..R_n, X_1..X_n, ϕ]``): the reversed gait has −ϕ and the same
    frequency, amplitudes and offsets (so the posture is kept). Other
    controllers and Ijspeert gaits with per-joint ``phase_offsets`` (whose
    reversal is not in the vector) raise ValueError.
    """
    from ..controllers import IjspeertCpg

    if not isinstance(spec, IjspeertCpg):
        raise ValueError(f"reflex.retry reverses an Ijspeert CPG's wave (phi -> -phi); the "
                         f"controller is !{type(spec).__name__}")
    if len(spec.phase_offsets):
        raise ValueError("reflex.retry: an Ijspeert gait with phase_offsets cannot be "
                         "reversed through its parameter vector")
    v = np.array(vector, dtype=float)
    v[-1] = -v[-1]
    return v


class StuckRetry(LeafSystem):
    """Reverses the gait for ``back_time`` s where progress stalls for ``window`` s.

    Args:
        route_W: the route, (N, 3) world points (SPEC §5).
        default_parameters: the gait used while input ``parameters`` is unconnected
            (a numeric Parameter: :meth:`set_forward_parameters`).
        reverse: vector → the reversed gait's vector (:func:`reverse_parameters`).
        window: seconds of forward gait over which progress is judged [s].
        min_progress: route progress below which the robot counts as stuck [m].
        back_time: how long the reversed gait runs [s].
        period: update period [s]; ``window`` is rounded to a multiple of it.
        max_tries: backs-off allowed in one run (0 = no limit).

    After a back-off the window starts again, so the next judgement comes
    ``window`` seconds of forward gait later. Output ``retry_state`` is
    ``[backing off (1 while the reversed gait runs, else 0), backs-off so far]``.
    """

    def __init__(self, route_W, default_parameters, reverse, *, window: float = 4.0,
                 min_progress: float = 0.02, back_time: float = 2.0, period: float = 0.1,
                 max_tries: int = 0):
        super().__init__()
        window, back_time = checked_period("window", window), checked_period("back_time", back_time)
        period = checked_period("period", period)
        min_progress = real_number("min_progress", min_progress, positive=True)
        if isinstance(max_tries, bool) or not isinstance(max_tries, int) or max_tries < 0:
            raise ValueError(f"max_tries must be an integer >= 0; got {max_tries!r}")
        if window < period:
            raise ValueError(f"window ({window} s) must be at least one period ({period} s)")
        self._route = np.asarray(route_W, dtype=float)
        if self._route.ndim != 2 or self._route.shape[0] < 2 or self._route.shape[1] < 2:
            raise ValueError(f"route_W must be (N >= 2, 3) points; got {self._route.shape}")
        self._default = np.asarray(default_parameters, dtype=float)
        self._reverse = reverse
        self._reverse(self._default)  # refuses a controller it cannot reverse, now
        self._window, self._back, self._period = float(window), float(back_time), float(period)
        self._min = float(min_progress)
        self._max_tries = int(max_tries)
        self._m = int(round(window / period)) + 1  # samples spanning the window
        self._params_in = self.DeclareVectorInputPort("parameters", self._default.size)
        self._com_port = self.DeclareVectorInputPort("com_state", 6)
        self._forward_index = self.DeclareNumericParameter(BasicVector(self._default))
        self._out_group = self.DeclareDiscreteState(self._default)
        self._book_group = self.DeclareDiscreteState(np.array([0.0, 0.0, 0.0]))
        self._hist_group = self.DeclareDiscreteState(np.full(self._m, np.nan))
        self.DeclareStateOutputPort("parameters", self._out_group)
        self.DeclareVectorOutputPort("retry_state", 2, self._CalcRetryState,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._DoUpdate)

    def _progress(self, context) -> float:
        p = np.asarray(self._com_port.Eval(context), dtype=float)[:3]
        if not np.all(np.isfinite(p)):
            return math.nan
        _, s = ground_under(p[None, :], self._route)
        return float(s[0])

    def _DoUpdate(self, context, discrete_state):
        forward = np.asarray(
            self._params_in.Eval(context) if self._params_in.HasValue(context)
            else context.get_numeric_parameter(self._forward_index).get_value(), dtype=float)
        book = np.array(context.get_discrete_state(self._book_group).get_value())
        hist = np.array(context.get_discrete_state(self._hist_group).get_value())
        t = context.get_time()
        if book[_MODE] and t - book[_SINCE] >= self._back - 1e-9:
            book[_MODE], book[_SINCE] = 0.0, t  # forward again; the window starts anew
            hist[:] = np.nan
        if not book[_MODE]:
            hist = np.roll(hist, -1)
            hist[-1] = self._progress(context)
            may = self._max_tries == 0 or book[_TRIES] < self._max_tries
            if may and np.all(np.isfinite(hist[[0, -1]])) and hist[-1] - hist[0] < self._min:
                book[_MODE], book[_SINCE] = 1.0, t
                book[_TRIES] += 1
        out = self._reverse(forward) if book[_MODE] else forward
        discrete_state.get_mutable_vector(self._out_group).SetFromVector(out)
        discrete_state.get_mutable_vector(self._book_group).SetFromVector(book)
        discrete_state.get_mutable_vector(self._hist_group).SetFromVector(hist)

    def _CalcRetryState(self, context, output: BasicVector):
        book = context.get_discrete_state(self._book_group).get_value()
        output.SetFromVector([book[_MODE], book[_TRIES]])

    def set_forward_parameters(self, context, vector) -> None:
        """The gait run while input ``parameters`` is unconnected, in ``context`` (root or own).

        What an optimisation rollout writes beside the CPG's own parameters
        (:func:`~modrob_drake.optimize.evaluation.simulate_gait`), so that one
        built diagram runs every candidate gait with the reflex.
        """
        from .cpg import own_context

        v = np.asarray(vector, dtype=float)
        if v.shape != self._default.shape:
            raise ValueError(f"the gait vector must have size {self._default.size}; got {v.shape}")
        ctx = own_context(self, context)
        ctx.get_mutable_numeric_parameter(self._forward_index).SetFromVector(v)
        ctx.SetDiscreteState(int(self._out_group), v)

    def get_parameters_input_port(self):
        """Optional input: the forward gait's vector (e.g. the gait supervisor's output)."""
        return self._params_in

    def get_com_state_input_port(self):
        """The formation's ``[p_WScm; v_WScm]``."""
        return self._com_port

    def get_parameters_output_port(self):
        """The gait to run (connect to the CPG's ``parameters`` input)."""
        return self.GetOutputPort("parameters")
