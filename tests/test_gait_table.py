"""Tests of the gait-table baseline (SPEC §1) and its Drake system."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modrob_drake.control.gait_table import GaitTableCore


def _keyframes(k=5, n=3, seed=0):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (k, n))


@pytest.mark.parametrize("interpolation", ["linear", "cubic"])
@pytest.mark.parametrize("times", [None, [0.1, 0.4, 0.5, 1.2, 1.9]])
def test_keyframes_are_hit_exactly_and_repeat(interpolation, times):
    q = _keyframes()
    g = GaitTableCore(q, 2.0, times=times, interpolation=interpolation)
    tk = g.times
    if times is None:
        assert np.allclose(tk, np.arange(5) * 0.4)
    for m in (-2, 0, 1, 7):                            # any period, also negative times
        assert np.allclose(g.position(tk + m * 2.0), q, atol=1e-12)
    # Closes the loop: q_0 again one period after t_0.
    assert np.allclose(g.position(tk[0] + 2.0), q[0], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(t=st.floats(-50.0, 50.0), interpolation=st.sampled_from(["linear", "cubic"]))
def test_periodic(t, interpolation):
    g = GaitTableCore(_keyframes(seed=2), 1.5, interpolation=interpolation)
    assert np.allclose(g.position(t), g.position(t + 1.5), atol=1e-9)
    assert np.allclose(g.position(t), g.position(t - 3 * 1.5), atol=1e-9)


def test_linear_is_piecewise_linear_between_keyframes():
    q = _keyframes(4, 2)
    g = GaitTableCore(q, 4.0, interpolation="linear")       # keyframes at 0, 1, 2, 3
    assert np.allclose(g.position(1.25), 0.75 * q[1] + 0.25 * q[2])
    assert np.allclose(g.position(3.5), 0.5 * (q[3] + q[0]))   # wrap segment
    assert np.allclose(g.velocity(1.25), q[2] - q[1])
    assert np.allclose(g.velocity(3.5), q[0] - q[3])


def test_cubic_is_smooth_across_the_wrap_and_velocity_is_the_derivative():
    g = GaitTableCore(_keyframes(6, 3, seed=4), 3.0)
    eps = 1e-7
    assert np.allclose(g.velocity(3.0 - eps), g.velocity(eps), atol=1e-5)
    t = np.linspace(0.0, 6.0, 301)
    fd = (g.position(t + 1e-6) - g.position(t - 1e-6)) / 2e-6
    assert np.allclose(g.velocity(t), fd, atol=1e-5)
    assert g.position(t).shape == (301, 3) and g.velocity(0.3).shape == (3,)
    assert np.abs(g.velocity(t)).max() > 0.1


def test_desired_state_layout():
    g = GaitTableCore(_keyframes(), 2.0)
    assert np.array_equal(g.desired_state(0.7), np.r_[g.position(0.7), g.velocity(0.7)])


@pytest.mark.parametrize("kwargs, field", [
    (dict(keyframes=np.zeros((1, 3))), "keyframes"),
    (dict(keyframes=np.zeros(4)), "keyframes"),
    (dict(keyframes=[[0.0, np.nan], [0.0, 1.0]]), "keyframes"),
    (dict(period=0.0), "period"),
    (dict(period=-1.0), "period"),
    (dict(times=[0.0, 0.5]), "times"),                      # wrong size
    (dict(times=[0.0, 0.5, 0.5]), "times"),                 # not increasing
    (dict(times=[0.0, 0.5, 2.0]), "times"),                 # outside [0, T)
    (dict(times=[-0.1, 0.5, 1.0]), "times"),
    (dict(interpolation="quadratic"), "interpolation"),
])
def test_bad_inputs_raise_naming_the_field(kwargs, field):
    args = dict(keyframes=np.zeros((3, 2)), period=2.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        GaitTableCore(args.pop("keyframes"), args.pop("period"), **args)
    g = GaitTableCore(np.zeros((3, 2)), 2.0)
    with pytest.raises(ValueError, match="t must be finite"):
        g.position(np.inf)


# ============================================================== Drake system


from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402
from pydrake.systems.primitives import LogVectorOutput  # noqa: E402

from modrob_drake.systems.gait_table import GaitTableSystem  # noqa: E402


@pytest.mark.parametrize("interpolation", ["linear", "cubic"])
def test_system_samples_the_table_and_holds(interpolation):
    h = 0.05
    g = GaitTableCore(_keyframes(4, 2, seed=7), 0.8, interpolation=interpolation)
    b = DiagramBuilder()
    system = b.AddSystem(GaitTableSystem(g, update_period=h))
    assert system.num_joints == 2
    assert system.get_desired_state_output_port().size() == 4
    log = LogVectorOutput(system.get_desired_state_output_port(), b, publish_period=0.01)
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(2.0)
    data = log.FindLog(sim.get_context())
    t, y = np.array(data.sample_times()), np.array(data.data().T)
    # The update at t_k is seen on (t_k, t_{k+1}] (Drake event order); default = table(0).
    k = np.maximum(0, np.ceil(t / h - 1e-9).astype(int) - 1)
    expected = np.array([g.desired_state(kk * h) for kk in k])
    assert np.allclose(y, expected, atol=1e-12)
    assert len(np.unique(y[:, 0])) > 10                 # it really moves
    assert np.all(y[k == 3] == y[k == 3][0])            # held between updates


def test_system_validation():
    with pytest.raises(ValueError, match="table"):
        GaitTableSystem(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="update_period"):
        GaitTableSystem(GaitTableCore(np.zeros((3, 2)), 1.0), update_period=-0.01)
