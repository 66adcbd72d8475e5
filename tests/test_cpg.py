"""Tests of the CPG cores and systems (SPEC §1: Ijspeert and Matsuoka oscillators)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from modrob_drake.control.ijspeert import IjspeertCore, IjspeertParams, rk4_integrate
from modrob_drake.control.matsuoka import MatsuokaCore, MatsuokaParams

TWO_PI = 2.0 * math.pi


def _wrap(a):
    """Angle(s) wrapped to (−π, π]."""
    return np.angle(np.exp(1j * np.asarray(a)))


def _run_core(core, params, x0, duration, dt, jump=None):
    """Sample θ, θ̇ at 0, dt, 2dt, ...; ``jump = (t, params2)`` switches params at t."""
    x = np.array(x0, dtype=float)
    ts, th, dth = [], [], []
    p = params
    for k in range(int(round(duration / dt)) + 1):
        t = k * dt
        if jump is not None and t >= jump[0] - 1e-12:
            p = jump[1]
        a, b = core.output(x, p)
        ts.append(t), th.append(a), dth.append(b)
        x = core.step(x, p, dt)
    return np.array(ts), np.array(th), np.array(dth), x


def _upward_crossings(t, y):
    """Times where y crosses 0 upwards (linear interpolation)."""
    i = np.nonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))[0]
    return t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


# ============================================================== Ijspeert core

@pytest.mark.parametrize("lag", [2 * math.pi / 6, -0.8, 1.5])
def test_ijspeert_chain_locks_to_the_set_lag(lag):
    n = 6
    p = IjspeertParams.travelling_wave(n, frequency=1.0, amplitude=0.5, phase_lag=lag)
    core = IjspeertCore()
    x = core.default_state(p)
    x[:n] = np.random.default_rng(3).uniform(0.0, TWO_PI, n)  # arbitrary start phases
    for _ in range(500):                                      # 10 s
        x = core.step(x, p, 0.02)
    phi = x[:n]
    err = _wrap(phi[:-1] - phi[1:] - lag)                     # joint i+1 lags i by ϕ
    assert np.max(np.abs(err)) < 0.01


def test_ijspeert_explicit_phase_bias_all_to_all_locks():
    # Trot-like pattern of 4 oscillators with all-to-all coupling.
    target = np.array([0.0, math.pi, math.pi, 0.0])
    bias = target[:, None] - target[None, :]        # ϕ_ij = φ*_i − φ*_j
    p = IjspeertParams.from_phase_bias(1.0, np.full(4, 0.4), bias,
                                       adjacency=1.0 - np.eye(4))
    assert np.allclose(p.phase_bias, bias)
    core = IjspeertCore()
    x = core.default_state(p)
    x[:4] = np.random.default_rng(0).uniform(0.0, TWO_PI, 4)
    for _ in range(500):
        x = core.step(x, p, 0.02)
    phi = x[:4]
    got = _wrap((phi - phi[0]) - (target - target[0]))
    assert np.max(np.abs(got)) < 0.01


def test_ijspeert_amplitude_and_offset_converge():
    R = np.array([0.1, 0.3, 0.5, 0.7])
    X = np.array([-0.2, 0.0, 0.1, 0.3])
    p = IjspeertParams(frequency=1.5, amplitude=R, offset=X, phase_lag=0.4)
    core = IjspeertCore()
    t, th, _, x = _run_core(core, p, core.default_state(p), 4.0, 0.001)
    n = 4
    assert np.allclose(x[n:2 * n], R, atol=1e-4)          # r -> R
    assert np.allclose(x[3 * n:4 * n], X, atol=1e-4)      # x -> X
    last = th[t >= 3.0]                                    # > one period after convergence
    assert np.allclose((last.max(0) - last.min(0)) / 2, R, atol=2e-3)
    assert np.allclose((last.max(0) + last.min(0)) / 2, X, atol=2e-3)
    # Starts at rest at zero and moves smoothly.
    assert np.allclose(th[0], 0.0) and np.max(np.abs(np.diff(th, axis=0))) < 0.01


@pytest.mark.parametrize("nu", [0.5, 1.3])
def test_ijspeert_theta_frequency_equals_nu(nu):
    p = IjspeertParams.travelling_wave(3, frequency=nu, amplitude=0.4, phase_lag=0.6,
                                       offset=0.2)
    core = IjspeertCore()
    t, th, _, _ = _run_core(core, p, core.default_state(p), 12.0, 0.002)
    m = t >= 4.0
    for i in range(3):
        c = _upward_crossings(t[m], th[m, i] - 0.2)
        assert len(c) >= 3
        assert np.mean(np.diff(c)) == pytest.approx(1.0 / nu, rel=2e-3)


def test_ijspeert_parameter_jump_keeps_theta_continuous():
    n = 5
    p1 = IjspeertParams.travelling_wave(n, 1.0, 0.2, 0.5)
    p2 = IjspeertParams.travelling_wave(n, 1.6, 0.8, -0.5, offset=0.3)
    core = IjspeertCore()
    dt = 0.001
    t, th, _, _ = _run_core(core, p1, core.default_state(p1), 6.0, dt, jump=(3.0, p2))
    step = np.abs(np.diff(th, axis=0))
    after = step[(t[1:] > 3.0) & (t[1:] <= 3.5)]
    # A table switch would jump by up to |ΔR| + |ΔX| = 0.9 rad; the CPG moves < 1 % of it per ms.
    assert np.max(after) < 0.009
    # ... and the new gait is really reached.
    last = th[t >= 5.0]
    assert np.allclose((last.max(0) - last.min(0)) / 2, 0.8, atol=5e-3)
    assert np.allclose((last.max(0) + last.min(0)) / 2, 0.3, atol=5e-3)


def test_ijspeert_output_rate_is_the_derivative_of_theta():
    p = IjspeertParams.travelling_wave(4, 1.2, [0.2, 0.4, 0.6, 0.3], 0.7, offset=0.1)
    core = IjspeertCore()
    x0 = core.default_state(p)
    x0[:4] = [0.3, 2.0, -1.0, 4.0]
    dt = 1e-4
    t, th, dth, _ = _run_core(core, p, x0, 0.5, dt)
    fd = (th[2:] - th[:-2]) / (2 * dt)
    assert np.allclose(dth[1:-1], fd, atol=1e-4 * (1 + np.abs(fd).max()))
    assert np.abs(dth).max() > 0.5        # non-trivial motion


def test_ijspeert_step_is_rk4_accurate():
    p = IjspeertParams.travelling_wave(3, 1.0, 0.5, 0.9, offset=-0.1, coupling=3.0)
    core = IjspeertCore()
    x0 = core.default_state(p)
    x0[:3] = [0.0, 1.0, 2.5]
    got = core.step(x0, p, 0.5)
    ref = solve_ivp(lambda _t, y: core.derivatives(y, p), (0.0, 0.5), x0,
                    rtol=1e-11, atol=1e-12, method="DOP853").y[:, -1]
    assert np.allclose(got, ref, atol=1e-7)
    # One call of 2·MAX_SUBSTEP equals two calls of MAX_SUBSTEP (substeps <= MAX_SUBSTEP).
    from modrob_drake.control.ijspeert import MAX_SUBSTEP
    y = x0
    for _ in range(2):
        y = core.step(y, p, MAX_SUBSTEP)
    assert np.allclose(core.step(x0, p, 2 * MAX_SUBSTEP), y, rtol=0, atol=1e-12)
    # ... and differs from a single RK4 step over the whole interval.
    from modrob_drake.control.ijspeert import rk4_integrate
    one = rk4_integrate(lambda s: core.derivatives(s, p), x0, 2 * MAX_SUBSTEP,
                        max_substep=2 * MAX_SUBSTEP)
    assert not np.allclose(one, y, rtol=0, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 6), data=st.data())
def test_ijspeert_vector_roundtrip(n, data):
    fl = st.floats(-3, 3, allow_nan=False)
    nu = data.draw(st.floats(0.01, 5.0))
    R = data.draw(st.lists(st.floats(0.0, 2.0), min_size=n, max_size=n))
    X = data.draw(st.lists(fl, min_size=n, max_size=n))
    lag = data.draw(fl)
    p = IjspeertParams(nu, R, X, lag, coupling=2.0)
    v = p.to_vector()
    assert v.shape == (2 * n + 2,)
    assert np.array_equal(v, np.concatenate([[nu], R, X, [lag]]))
    q = IjspeertParams.from_vector(v, template=p)
    assert np.array_equal(q.to_vector(), v) and q.coupling == 2.0


@pytest.mark.parametrize("kwargs, field", [
    (dict(frequency=0.0), "frequency"),
    (dict(frequency=float("nan")), "frequency"),
    (dict(amplitude=[0.1, -0.1, 0.2]), "amplitude"),
    (dict(offset=[0.0, 0.1]), "offset"),
    (dict(coupling=-1.0), "coupling"),
    (dict(a_r=0.0), "a_r"),
    (dict(a_x=-2.0), "a_x"),
    (dict(adjacency=np.ones((2, 2))), "adjacency"),
    (dict(adjacency=np.ones((3, 3))), "adjacency"),            # non-zero diagonal
    (dict(bias_pattern=np.ones((3, 3)) - np.eye(3)), "bias_pattern"),  # not antisymmetric
])
def test_ijspeert_bad_params_raise_naming_the_field(kwargs, field):
    base = dict(frequency=1.0, amplitude=[0.1, 0.2, 0.3], offset=0.0, phase_lag=0.3)
    base.update(kwargs)
    with pytest.raises(ValueError, match=field):
        IjspeertParams(**base)


def test_ijspeert_wrong_sizes_raise():
    p = IjspeertParams.travelling_wave(3, 1.0, 0.3, 0.5)
    core = IjspeertCore()
    with pytest.raises(ValueError, match="state"):
        core.step(np.zeros(14), p, 0.01)
    with pytest.raises(ValueError, match="state"):
        core.output(np.zeros(16), p)
    with pytest.raises(ValueError, match="parameter vector"):
        IjspeertParams.from_vector(np.ones(10), template=p)
    with pytest.raises(ValueError, match="dt"):
        core.step(core.default_state(p), p, -0.1)
    with pytest.raises(ValueError, match="frequency"):
        p.with_vector(np.r_[0.0, p.to_vector()[1:]])


# ============================================================== Matsuoka core

def test_matsuoka_period_in_theoretical_range():
    p = MatsuokaParams(gain=[1.0])
    core = MatsuokaCore()
    t, th, _, _ = _run_core(core, p, core.default_state(p), 15.0, 0.001)
    m = t >= 5.0
    assert np.ptp(th[m, 0]) > 0.5                      # it oscillates
    period = np.mean(np.diff(_upward_crossings(t[m], th[m, 0])))
    # First-harmonic estimate of Matsuoka (2011); accurate to a few % at τ'/τ = 2.
    assert 0.95 * p.period_estimate() < period < 1.05 * p.period_estimate()
    # The period scales exactly with τ at fixed τ'/τ.
    q = p.with_period(2.0 * p.period_estimate())
    t2, th2, _, _ = _run_core(core, q, core.default_state(q), 30.0, 0.002)
    m2 = t2 >= 10.0
    period2 = np.mean(np.diff(_upward_crossings(t2[m2], th2[m2, 0])))
    assert period2 == pytest.approx(2.0 * period, rel=5e-3)


@pytest.mark.parametrize("c, lo, hi", [(0.5, 0.2, 1.2), (-0.5, math.pi + 0.2, math.pi + 1.2)])
def test_matsuoka_chain_phase_locks_with_a_lag(c, lo, hi):
    n = 5
    p = MatsuokaParams(gain=np.ones(n), coupling=c)
    core = MatsuokaCore()
    x0 = core.default_state(p)
    x0[2 * n:3 * n] = np.random.default_rng(1).uniform(0.0, 0.3, n)
    t, th, _, _ = _run_core(core, p, x0, 20.0, 0.002)
    m = t >= 10.0
    cr = [_upward_crossings(t[m], th[m, i]) for i in range(n)]
    period = np.mean(np.diff(cr[0]))
    assert period == pytest.approx(p.period_estimate(), rel=0.05)
    lags = []
    for i in range(n - 1):
        a, b = cr[i][:-2], cr[i + 1]
        d = np.array([b[b > s][0] - s for s in a])       # delay of joint i+1 after joint i
        assert np.ptp(d) < 0.01 * period                 # locked: constant delay
        lags.append(TWO_PI * d.mean() / period)
    lags = np.array(lags)
    assert np.all((lags > lo) & (lags < hi))
    assert np.ptp(lags) < 0.15                           # same lag down the chain


def test_matsuoka_output_rate_and_offset():
    p = MatsuokaParams(gain=[0.5, -0.8], offset=[0.1, -0.2])
    core = MatsuokaCore()
    x0 = core.default_state(p)
    th0, dth0 = core.output(x0, p)
    assert np.allclose(th0, p.offset) and np.allclose(dth0, 0.0)
    dt = 1e-4
    t, th, dth, _ = _run_core(core, p, x0, 2.0, dt)
    fd = (th[2:] - th[:-2]) / (2 * dt)
    # max(0, u) has kinks: compare away from them (95 % of samples).
    close = np.abs(dth[1:-1] - fd) < 1e-3 * (1 + np.abs(fd).max())
    assert close.mean() > 0.95
    assert np.abs(dth).max() > 0.5


@pytest.mark.parametrize("kwargs, field", [
    (dict(tau=0.0), "tau"),
    (dict(tau_adapt=-1.0), "tau_adapt"),
    (dict(beta=-0.1), "beta"),
    (dict(inhibition=4.0), "inhibition"),    # > 1 + β: one neuron wins forever
    (dict(inhibition=1.2), "inhibition"),    # < 1 + τ/τ': no oscillation
    (dict(tonic=0.0), "tonic"),
    (dict(gain=[]), "gain"),
    (dict(offset=[1.0, 2.0, 3.0]), "offset"),
    (dict(adjacency=np.eye(2)), "adjacency"),
])
def test_matsuoka_bad_params_raise_naming_the_field(kwargs, field):
    base = dict(gain=[1.0, 1.0])
    base.update(kwargs)
    with pytest.raises(ValueError, match=field):
        MatsuokaParams(**base)


def test_matsuoka_vector_roundtrip_and_sizes():
    p = MatsuokaParams(gain=[1.0, 2.0, 3.0], offset=[0.1, 0.2, 0.3], coupling=0.7)
    v = p.to_vector()
    assert np.array_equal(v, [0.1, 0.2, 1, 2, 3, 0.1, 0.2, 0.3, 0.7])
    assert np.array_equal(p.with_vector(v).to_vector(), v)
    with pytest.raises(ValueError, match="parameter vector"):
        p.with_vector(np.ones(8))
    with pytest.raises(ValueError, match="state"):
        MatsuokaCore().step(np.zeros(11), p, 0.01)


def test_rk4_integrate_order():
    # dy/dt = −y: RK4 error per unit time ~ h^4.
    f = lambda y: -y  # noqa: E731
    e1 = abs(rk4_integrate(f, np.array([1.0]), 1.0, max_substep=0.1)[0] - math.exp(-1))
    e2 = abs(rk4_integrate(f, np.array([1.0]), 1.0, max_substep=0.05)[0] - math.exp(-1))
    assert 12 < e1 / e2 < 20


# ============================================================== Drake systems


from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput  # noqa: E402

from modrob_drake.systems.cpg import IjspeertCpgSystem, MatsuokaCpgSystem  # noqa: E402

H = 0.02


def _ij_params(n=3):
    return IjspeertParams.travelling_wave(n, 1.0, [0.2, 0.4, 0.3][:n], 0.6, offset=0.05)


def _build(system, source_vector=None, log_period=0.005):
    b = DiagramBuilder()
    b.AddSystem(system)
    if source_vector is not None:
        src = b.AddSystem(ConstantVectorSource(np.asarray(source_vector, dtype=float)))
        b.Connect(src.get_output_port(), system.get_parameters_input_port())
    log = LogVectorOutput(system.get_desired_state_output_port(), b, publish_period=log_period)
    diagram = b.Build()
    return diagram, log


def _reference(core, params, x0, n_updates, h=H):
    """Core output at the update times 0, h, 2h, ..."""
    out, x = [], np.array(x0, dtype=float)
    for _ in range(n_updates):
        a, b = core.output(x, params)
        out.append(np.concatenate([a, b]))
        x = core.step(x, params, h)
    return np.array(out)


def _update_index(t, h=H):
    """Index k of the update whose value is held at time t.

    Drake applies the discrete update of t_k *after* the instant t_k (a publish
    or another system's update at t_k still reads the old value), so the value
    written at t_k is seen on (t_k, t_k+1]; at t = 0 the default state is seen.
    """
    return np.maximum(0, np.ceil(np.asarray(t) / h - 1e-9).astype(int) - 1)


def _logged(diagram, log, duration, setup=None):
    sim = Simulator(diagram)
    if setup is not None:
        setup(sim.get_mutable_context())
    sim.AdvanceTo(duration)
    data = log.FindLog(sim.get_context())
    return np.array(data.sample_times()), np.array(data.data().T)


@pytest.mark.parametrize("kind", ["ijspeert", "matsuoka"])
def test_system_output_is_core_output_held_between_updates(kind):
    if kind == "ijspeert":
        params, core = _ij_params(), IjspeertCore()
        x0 = core.default_state(params)
        x0[:3] = [0.0, 1.0, 2.0]
        system = IjspeertCpgSystem(params, update_period=H, initial_state=x0)
    else:
        params, core = MatsuokaParams(gain=[0.4, 0.3, 0.2]), MatsuokaCore()
        x0 = core.default_state(params)
        system = MatsuokaCpgSystem(params, update_period=H)
    assert system.num_joints == 3
    assert system.get_desired_state_output_port().size() == 6
    diagram, log = _build(system)
    t, y = _logged(diagram, log, 1.0)
    ref = _reference(core, params, x0, 60)
    k = _update_index(t)
    assert np.allclose(y, ref[k], rtol=0, atol=1e-12)
    # Held: within one update interval the samples are identical, across they differ.
    assert np.all(y[k == 10] == y[k == 10][0])
    assert not np.allclose(ref[10], ref[11])
    # The default (initial) output is consistent with the initial oscillator state.
    ctx = diagram.CreateDefaultContext()
    assert np.allclose(system.get_desired_state_output_port().Eval(
        system.GetMyContextFromRoot(ctx)), ref[0])


def test_parameters_port_changes_the_gait():
    p = _ij_params()
    fast = p.with_vector(np.r_[2.5, 0.5, 0.5, 0.5, 0.0, 0.0, 0.0, -0.4])
    core = IjspeertCore()
    d1, l1 = _build(IjspeertCpgSystem(p, update_period=H), source_vector=fast.to_vector())
    d0, l0 = _build(IjspeertCpgSystem(p, update_period=H))
    t1, y1 = _logged(d1, l1, 1.0)
    t0, y0 = _logged(d0, l0, 1.0)
    k = _update_index(t1)
    x0 = core.default_state(p)
    assert np.allclose(y1, _reference(core, fast, x0, 60)[k], atol=1e-12)
    assert np.allclose(y0, _reference(core, p, x0, 60)[k], atol=1e-12)
    assert np.max(np.abs(y1[:, :3] - y0[:, :3])) > 0.1


def test_numeric_parameter_reruns_one_diagram_with_new_gait():
    p = _ij_params()
    system = IjspeertCpgSystem(p, update_period=H)
    diagram, log = _build(system)
    sim = Simulator(diagram)
    core = IjspeertCore()
    x0 = core.default_state(p)
    results = []
    for vec in (p.to_vector(), np.r_[2.0, 0.1, 0.2, 0.3, 0.0, 0.1, 0.0, 1.0], p.to_vector()):
        ctx = sim.get_mutable_context()
        ctx.SetTime(0.0)
        diagram.SetDefaultContext(ctx)             # state and parameters to defaults
        log.FindMutableLog(ctx).Clear()
        system.set_parameters(ctx, vec)          # root context accepted
        assert np.array_equal(system.get_parameters(ctx).to_vector(), vec)
        sim.Initialize()
        sim.AdvanceTo(0.5)
        data = log.FindLog(ctx)
        t, y = np.array(data.sample_times()), np.array(data.data().T)
        k = _update_index(t)
        ref = _reference(core, p.with_vector(vec), x0, 30)
        assert np.allclose(y, ref[k], atol=1e-12)
        results.append(y)
    assert np.array_equal(results[0], results[2])      # deterministic re-run
    assert np.max(np.abs(results[0] - results[1])) > 0.05


def test_python_runs_only_at_the_control_rate(monkeypatch):
    """With the plant stepping at 1 ms, the CPG core is called once per 20 ms update."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.multibody.tree import (PdControllerGains, RevoluteJoint, SpatialInertia,
                                        default_model_instance)

    n = 2
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(b, time_step=0.001)
    parent = plant.world_body()
    for i in range(n):
        body = plant.AddRigidBody(f"link{i}", SpatialInertia.SolidBoxWithMass(
            1.0, 0.1, 0.1, 0.3))
        joint = plant.AddJoint(RevoluteJoint(
            f"j{i}", parent.body_frame(), body.body_frame(), [0.0, 1.0, 0.0]))
        plant.AddJointActuator(f"a{i}", joint).set_controller_gains(
            PdControllerGains(p=50.0, d=2.0))
        parent = body
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    params = IjspeertParams.travelling_wave(n, 1.0, 0.3, 0.5)
    cpg = b.AddSystem(IjspeertCpgSystem(params, update_period=H))
    b.Connect(cpg.get_desired_state_output_port(),
              plant.get_desired_state_input_port(default_model_instance()))
    diagram = b.Build()

    calls = {"step": 0}
    orig = IjspeertCore.step

    def counting_step(self, *a, **k):
        calls["step"] += 1
        return orig(self, *a, **k)

    monkeypatch.setattr(IjspeertCore, "step", counting_step)
    sim = Simulator(diagram)
    sim.AdvanceTo(1.0)
    assert 50 <= calls["step"] <= 51                        # 1 s / 20 ms (+ the one at t = 1)
    # The plant tracks the set-point (PD on the desired_state port).
    ctx = plant.GetMyContextFromRoot(sim.get_context())
    q = plant.GetPositions(ctx)
    desired = cpg.get_desired_state_output_port().Eval(cpg.GetMyContextFromRoot(sim.get_context()))
    assert np.max(np.abs(desired[:n])) > 0.05
    assert np.allclose(q, desired[:n], atol=0.1)


def test_system_input_validation():
    p = _ij_params()
    with pytest.raises(ValueError, match="update_period"):
        IjspeertCpgSystem(p, update_period=0.0)
    with pytest.raises(ValueError, match="initial_state"):
        IjspeertCpgSystem(p, initial_state=np.zeros(14))
    with pytest.raises(ValueError, match="params"):
        IjspeertCpgSystem(MatsuokaParams(gain=[1.0]))
    system = IjspeertCpgSystem(p)
    ctx = system.CreateDefaultContext()
    with pytest.raises(ValueError, match="parameters"):
        system.set_parameters(ctx, np.ones(7))
    with pytest.raises(ValueError, match="frequency"):
        system.set_parameters(ctx, np.r_[-1.0, p.to_vector()[1:]])
    with pytest.raises(ValueError, match="coupling"):
        system.set_parameters(ctx, IjspeertParams.travelling_wave(3, 1.0, 0.2, 0.6, coupling=1.0))
    # A bad value on the parameters port is reported when the update reads it.
    bad = np.r_[0.0, p.to_vector()[1:]]
    diagram, _ = _build(IjspeertCpgSystem(p), source_vector=bad)
    with pytest.raises(ValueError, match="frequency"):
        Simulator(diagram).AdvanceTo(0.1)
    m = MatsuokaParams(gain=[1.0, 1.0])
    msys = MatsuokaCpgSystem(m)
    assert msys.get_parameters_input_port().size() == 7
    with pytest.raises(ValueError, match="inhibition"):
        msys.set_parameters(msys.CreateDefaultContext(), np.r_[0.1, 0.02, 1, 1, 0, 0, 0.5])
