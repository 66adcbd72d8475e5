"""A sink that logs the robot's centre of mass and scores the motion (report §5).

``MotionMetricSink`` is the thin Drake side of ``modrob_drake.metrics``: it
samples the centre-of-mass state periodically during a simulation and, on
request, hands the log to ``motion_score`` (SPEC §5, eqs. 16–21).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydrake.systems.framework import Context, EventStatus, InputPort, LeafSystem

from modrob_drake._checks import period as check_period
from modrob_drake.metrics import (SCORE_PARAMETERS, MotionScore, check_score_parameters,
                                  motion_score, score_parameters_of)

__all__ = ["MotionMetricSink"]


class MotionMetricSink(LeafSystem):
    """Samples ``[p_WScm; v_WScm]`` and computes the report's score ``Val`` (SPEC §5, eqs. 16–21).

    Input port ``com_state`` (size 6): the centre-of-mass position ``p_WScm``
    (3) and translational velocity ``v_WScm`` (3) of the whole robot in the
    world frame — e.g. from ``MultibodyPlant.CalcCenterOfMassPositionInWorld``
    and ``CalcCenterOfMassTranslationalVelocityInWorld``.

    Sampling: a periodic publish event at ``period`` (offset 0) appends
    ``(t, p, v)`` to a log. Drake's ``Simulator.Initialize()`` first runs the
    initialization publish event, which clears the log, and then the periodic
    event due at the start time, so the first sample is at the start time and
    every ``Initialize()`` restarts the log. A sample at a time already logged
    is not recorded again (e.g. when ``AdvanceTo`` is called in several legs).

    The log lives on this system object, not in the Context: use one
    simulation at a time per instance (not a Monte-Carlo pool of contexts).

    Acceleration: the report's ``|a_k|`` (eq. 19) is taken as
    ``|dv/dt|`` at each sample, from the *sampled velocities* by
    ``np.gradient`` over the sample times (central differences inside, one-sided
    at the ends) — not from differentiating positions twice.

    Parameters: ``route`` and ``target_speed`` and, as keywords, the score
    parameters of ``modrob_drake.metrics.motion_score``
    (:data:`~modrob_drake.metrics.SCORE_PARAMETERS`, validated here, at
    construction), plus ``period`` [s] > 0, the sampling period.
    :meth:`from_score_spec` takes them from a scenario's ``ScoreSpec``.
    """

    def __init__(self, route: Any, target_speed: float, *, period: float = 0.02,
                 **score: Any) -> None:
        super().__init__()
        self._route, self._params = check_score_parameters(route, target_speed, **score)
        self._route.setflags(write=False)
        self._period = check_period("period", period)

        self._com_port = self.DeclareVectorInputPort(name="com_state", size=6)
        self.DeclareInitializationPublishEvent(publish=self._ResetLog)
        self.DeclarePeriodicPublishEvent(
            period_sec=self._period, offset_sec=0.0, publish=self._RecordSample)

        self._t: list[float] = []
        self._p: list[np.ndarray] = []
        self._v: list[np.ndarray] = []

    @classmethod
    def from_score_spec(cls, route: Any, target_speed: float, spec: Any) -> "MotionMetricSink":
        """A sink with the score parameters and sampling period of ``spec``.

        ``spec`` is a :class:`modrob_drake.scenario.ScoreSpec` (or anything
        with its attributes: the :data:`~modrob_drake.metrics.SCORE_PARAMETERS`
        and ``sample_period``).
        """
        return cls(route, target_speed, period=spec.sample_period, **score_parameters_of(spec))

    # ------------------------------------------------------------------ ports

    def get_com_state_input_port(self) -> InputPort:
        """The ``com_state`` input port: ``[p_WScm (3), v_WScm (3)]`` in world."""
        return self._com_port

    # ------------------------------------------------------------------ events

    def _ResetLog(self, context: Context) -> EventStatus:
        self._t.clear()
        self._p.clear()
        self._v.clear()
        return EventStatus.Succeeded()

    def _RecordSample(self, context: Context) -> EventStatus:
        t = float(context.get_time())
        if self._t and t <= self._t[-1]:
            if t == self._t[-1]:
                return EventStatus.DidNothing()
            return EventStatus.Failed(
                self, f"time went back from {self._t[-1]} to {t} without Simulator.Initialize(); "
                      "initialize the simulator to restart the motion log")
        x = np.array(self._com_port.Eval(context), dtype=float)
        self._t.append(t)
        self._p.append(x[:3])
        self._v.append(x[3:])
        return EventStatus.Succeeded()

    def set_log(self, t, p, v) -> None:
        """Replace the log with samples computed elsewhere (SPEC §5 positions and velocities).

        For a sink that is not in the diagram: an open-loop rollout
        (:func:`modrob_drake.builder.build`) computes ``[p_WScm; v_WScm]``
        after the run from the C++ state log at this sink's period and hands
        them here, so :meth:`log` and :meth:`score` work as for a sampled run.
        ``t`` (N,) strictly increasing, ``p`` and ``v`` (N, 3).
        """
        t = np.asarray(t, dtype=float).reshape(-1)
        p = np.asarray(p, dtype=float).reshape(len(t), 3)
        v = np.asarray(v, dtype=float).reshape(len(t), 3)
        if len(t) > 1 and not np.all(np.diff(t) > 0):
            raise ValueError("MotionMetricSink.set_log: sample times must increase strictly")
        self._t = [float(x) for x in t]
        self._p = list(p.copy())
        self._v = list(v.copy())

    # ------------------------------------------------------------------ results

    def log(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples so far: ``(t (N,), p_WScm (N, 3), v_WScm (N, 3))`` as new arrays."""
        n = len(self._t)
        t = np.array(self._t, dtype=float)
        p = np.array(self._p, dtype=float).reshape(n, 3)
        v = np.array(self._v, dtype=float).reshape(n, 3)
        return t, p, v

    def score(self, until_index: int | None = None) -> MotionScore:
        """``motion_score`` of the logged motion (SPEC §5, eqs. 16–21).

        The acceleration magnitudes passed as ``accel`` are
        ``|np.gradient(v, t)|`` of the sampled velocities (see the class
        docstring). ``until_index``: score only samples ``0..until_index``
        (e.g. up to the moment the robot reached the route's end, so that T is
        the time of motion along the route). Raises ``ValueError`` if fewer
        than 2 samples were logged.
        """
        t, p, v = self.log()
        if until_index is not None:
            t, p, v = t[:until_index + 1], p[:until_index + 1], v[:until_index + 1]
        if t.shape[0] < 2:
            raise ValueError(
                f"MotionMetricSink.score needs at least 2 logged samples, got {t.shape[0]}; "
                f"simulate for longer than one period ({self._period} s) first")
        accel = np.linalg.norm(np.gradient(v, t, axis=0), axis=1)
        prm = self._params
        return motion_score(t, p, self._route, prm["target_speed"], accel=accel,
                            **{k: prm[k] for k in SCORE_PARAMETERS})

    @property
    def route(self) -> np.ndarray:
        """The route polyline (M, 2) the score measures against."""
        return self._route

    @property
    def target_speed(self) -> float:
        """The target speed V [m/s]."""
        return float(self._params["target_speed"])
