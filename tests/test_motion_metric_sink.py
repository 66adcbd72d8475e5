"""Tests of MotionMetricSink (SPEC §5): logging in a Drake diagram and scoring."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from modrob_drake.metrics import motion_score
from modrob_drake.systems.motion_metrics import MotionMetricSink

ROUTE = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
PARAMS = dict(d_max=0.1, piece_duration=0.5, v_max=0.05, num_windows=4, a_max=0.2)
P0 = np.array([0.2, 0.03, 0.15])


def _sim(position_traj, period=0.02, target_speed=1.0, **overrides):
    """Diagram: TrajectorySource([p; dp/dt]) -> MotionMetricSink."""
    builder = DiagramBuilder()
    src = builder.AddSystem(TrajectorySource(position_traj, output_derivative_order=1))
    sink = builder.AddSystem(MotionMetricSink(
        ROUTE, target_speed, **{**PARAMS, **overrides}, period=period))
    builder.Connect(src.get_output_port(), sink.get_com_state_input_port())
    diagram = builder.Build()
    return Simulator(diagram), sink


def _straight(v):
    ends = np.column_stack([P0, P0 + 2.0 * np.asarray(v)])
    return PiecewisePolynomial.FirstOrderHold([0.0, 2.0], ends)


def test_straight_line_log_and_score_match_analytic():
    v = np.array([0.8, 0.0, 0.0])
    sim, sink = _sim(_straight(v))
    sim.AdvanceTo(2.0)
    t, p, vel = sink.log()
    expected_t = 0.02 * np.arange(101)
    assert t.shape == (101,)                       # t = 0 (at Initialize) .. 2.0, once each
    np.testing.assert_allclose(t, expected_t, atol=1e-12)
    assert np.all(np.diff(t) > 0)
    p_true = P0 + np.outer(expected_t, v)
    np.testing.assert_allclose(p, p_true, atol=1e-12)
    np.testing.assert_allclose(vel, np.tile(v, (101, 1)), atol=1e-12)

    got = sink.score()
    ref = motion_score(expected_t, p_true, ROUTE, 1.0, **PARAMS, accel=np.zeros(101))
    for name in ("tr", "v_tr", "a_tr", "total_time", "val", "distance"):
        assert getattr(got, name) == pytest.approx(getattr(ref, name), abs=1e-9), name
    np.testing.assert_allclose(got.piece_speeds, 0.8, atol=1e-9)
    assert got.v_tr == pytest.approx(4 * 0.2)      # 4 pieces, each 0.2 m/s slow
    assert got.tr == 0.0 and got.a_tr == 0.0
    np.testing.assert_allclose(got.window_means, 0.0, atol=1e-9)


def test_acceleration_comes_from_sampled_velocity():
    a = 0.9                                          # p = p0 + a t^2 / 2 along x
    breaks = [0.0, 2.0]
    samples = np.column_stack([P0, P0 + [0.5 * a * 4.0, 0, 0]])
    dots = np.column_stack([[0.0, 0, 0], [a * 2.0, 0, 0]])
    sim, sink = _sim(PiecewisePolynomial.CubicHermite(breaks, samples, dots), period=0.05)
    sim.AdvanceTo(2.0)
    t, p, vel = sink.log()
    assert t.shape == (41,)
    np.testing.assert_allclose(vel[:, 0], a * t, atol=1e-9)
    got = sink.score()
    np.testing.assert_allclose(got.window_means, a, rtol=1e-9)
    assert got.a_tr == pytest.approx(4 * a)
    ref = motion_score(t, P0 + np.outer(0.5 * a * t**2, [1, 0, 0]), ROUTE, 1.0, **PARAMS,
                       accel=np.full(t.shape, a))
    assert got.val == pytest.approx(ref.val, rel=1e-9)


def test_advance_in_legs_records_each_time_once_and_initialize_restarts():
    sim, sink = _sim(_straight([0.5, 0.5, 0.0]), period=0.1)
    sim.AdvanceTo(0.5)
    sim.AdvanceTo(1.0)
    t, _, _ = sink.log()
    np.testing.assert_allclose(t, 0.1 * np.arange(11), atol=1e-12)
    sim.get_mutable_context().SetTime(0.0)
    sim.Initialize()
    t0, p0, _ = sink.log()
    np.testing.assert_allclose(t0, [0.0])
    np.testing.assert_allclose(p0[0], P0)
    sim.AdvanceTo(0.35)                              # 3 * 0.1 > 0.3 in floating point
    assert sink.log()[0].shape == (4,)


def test_score_needs_two_samples():
    sim, sink = _sim(_straight([1.0, 0, 0]))
    with pytest.raises(ValueError, match="at least 2"):
        sink.score()
    sim.Initialize()
    with pytest.raises(ValueError, match="at least 2"):
        sink.score()
    sim.AdvanceTo(0.02)
    assert sink.score().total_time == pytest.approx(0.02)


def test_constant_source_off_route_is_one_open_excursion():
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource([1.0, 0.5, 0.2, 0.0, 0.0, 0.0]))
    sink = builder.AddSystem(MotionMetricSink(ROUTE, 0.0, **PARAMS))
    builder.Connect(src.get_output_port(), sink.get_com_state_input_port())
    sim = Simulator(builder.Build())
    sim.AdvanceTo(1.0)
    score = sink.score()
    (e,) = score.excursions
    assert (e.exit_index, e.return_index, e.closed_at_end) == (0, 50, True)
    assert e.D_t == pytest.approx(0.5)
    assert score.tr == pytest.approx(0.0)            # L = R = 0: no route covered off it
    assert score.v_tr == 0.0


@pytest.mark.parametrize("kw", [
    dict(period=0.0), dict(period=-1.0), dict(period=float("inf")),
    dict(d_max=0.0), dict(num_windows=0), dict(route=np.zeros((1, 2))),
])
def test_bad_parameters_raise(kw):
    args = dict(route=ROUTE, target_speed=1.0, **PARAMS)
    args.update(kw)
    name = next(iter(kw))
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        MotionMetricSink(args.pop("route"), args.pop("target_speed"), **args)


def test_port_is_named_and_sized():
    sink = MotionMetricSink(ROUTE, 1.0, **PARAMS)
    port = sink.get_com_state_input_port()
    assert port.get_name() == "com_state"
    assert port.size() == 6
    assert sink.GetInputPort("com_state").get_index() == port.get_index()


def test_time_going_back_without_initialize_fails_loudly():
    sim, sink = _sim(_straight([1.0, 0, 0]), period=0.1)
    sim.AdvanceTo(0.5)
    sim.get_mutable_context().SetTime(0.05)
    with pytest.raises(RuntimeError, match="Initialize"):
        sim.AdvanceTo(0.25)
