"""The stuck-retry reflex (modrob_drake.systems.reflex) and its scenario key ``reflex``."""

import copy

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from modrob_drake import scenario as sc
from modrob_drake.builder import build, open_loop_possible
from modrob_drake.controllers import IjspeertCpg, MatsuokaCpg
from modrob_drake.simulate import simulate
from modrob_drake.systems.reflex import StuckRetry, reverse_parameters

ROUTE = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
FORWARD = np.array([1.0, 0.5, 0.5, 0.0, 0.0, 1.0])  # [nu, R1, R2, X1, X2, phi]


def _negate_last(v):
    v = np.array(v, dtype=float)
    v[-1] = -v[-1]
    return v


def _run(*, max_tries=0, params_in=None, duration=9.0):
    """com moves at 0.05 m/s until t = 3 s, then stands: window 2 s, 2 cm, back 1 s."""
    b = DiagramBuilder()
    t = np.array([0.0, 3.0, 20.0])
    x = np.array([0.0, 0.15, 0.15])
    com = np.zeros((6, 3))
    com[0] = x
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, com)))
    r = b.AddSystem(StuckRetry(ROUTE, FORWARD, _negate_last, window=2.0, min_progress=0.02,
                               back_time=1.0, period=0.1, max_tries=max_tries))
    b.Connect(src.get_output_port(), r.get_com_state_input_port())
    if params_in is not None:
        c = b.AddSystem(ConstantVectorSource(params_in))
        b.Connect(c.get_output_port(), r.get_parameters_input_port())
    out = LogVectorOutput(r.get_parameters_output_port(), b, 0.1)
    state = LogVectorOutput(r.GetOutputPort("retry_state"), b, 0.1)
    d = b.Build()
    sim = Simulator(d)
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    return (out.FindLog(ctx).sample_times(), out.FindLog(ctx).data(),
            state.FindLog(ctx).data())


def test_stuck_retry_backs_off_when_progress_stalls_then_goes_forward_again():
    t, params, state = _run()
    phi = params[-1]
    # Moving (2 cm gained over any 2 s before t = 4.6): forward gait.
    assert np.all(phi[t < 4.55] == 1.0)
    # s(t) - s(t - 2) = 0.05 (5 - t) < 0.02 from t > 4.6: the gait reverses for 1 s ...
    back = t[phi == -1.0]
    assert back.size and 4.6 < back[0] < 4.85
    first = back[back < back[0] + 1.05]
    assert first[-1] - first[0] == pytest.approx(0.9, abs=0.15)
    # ... then runs forward again for a whole new window before the next judgement.
    assert np.all(phi[(t > first[-1] + 0.15) & (t < first[-1] + 2.0)] == 1.0)
    assert np.any(phi[t > first[-1] + 2.0] == -1.0)
    # Everything else in the vector is the forward gait's.
    assert np.all(params[:-1] == FORWARD[:-1, None])
    assert state[1, -1] >= 2 and set(np.unique(state[0])) == {0.0, 1.0}


def test_stuck_retry_stops_after_max_tries_and_follows_its_input():
    given = FORWARD * 2.0
    t, params, state = _run(max_tries=1, params_in=given)
    phi = params[-1]
    assert np.all(params[:-1, t > 0.05] == given[:-1, None])  # the input, not the default
    assert np.sum(np.diff((phi < 0).astype(int)) == 1) == 1  # one back-off only
    assert np.all(phi[t > 7.0] == given[-1])
    assert state[1, -1] == 1


def test_reverse_parameters_negates_the_ijspeert_phase_lag_only():
    v = np.arange(1.0, 7.0)
    assert np.array_equal(reverse_parameters(IjspeertCpg(), v), [1, 2, 3, 4, 5, -6])
    with pytest.raises(ValueError, match="Ijspeert"):
        reverse_parameters(MatsuokaCpg(), v)
    with pytest.raises(ValueError, match="phase_offsets"):
        reverse_parameters(IjspeertCpg(phase_offsets=[0.0] * 5), v)


@pytest.mark.parametrize("change,key", [
    ({"window": 0.05}, "reflex.window"),
    ({"back_time": 0.0}, "reflex.back_time"),
    ({"min_progress": -1.0}, "reflex.min_progress"),
    ({"max_tries": -1}, "reflex.max_tries"),
    ({"retry": "yes"}, "reflex.retry"),
])
def test_bad_reflex_settings_are_refused_naming_the_key(change, key):
    s = sc.Scenario()
    for k, v in change.items():
        setattr(s.reflex, k, v)
    with pytest.raises(ValueError, match=key):
        s.validate()


def test_retry_needs_a_reversible_gait():
    s = sc.Scenario()
    s.controller = MatsuokaCpg()
    s.reflex.retry = True
    with pytest.raises(ValueError, match="reflex.retry"):
        s.validate()


def _flat(amplitude, retry=True):
    s = sc.Scenario()
    s.formation.preset = "caterpillar-6"
    s.controller = IjspeertCpg(frequency=1.0, amplitude=[amplitude], offset=[0.0],
                               phase_lag=1.0)
    s.reflex.retry = retry
    s.reflex.window = 2.0
    s.visualization.recording = False
    return s.validate()


def test_a_robot_that_stands_still_backs_off_and_a_walking_one_does_not():
    s = _flat(0.0)
    assert not open_loop_possible(s)
    built = build(s)
    assert built.reflex is not None and not built.open_loop
    r = simulate(built, 5.0, progress=False)
    t, state = r.timeline["retry"]
    assert state[-1, 1] >= 1  # it never moved: stuck after the 2 s window
    assert t[np.argmax(state[:, 0] > 0)] == pytest.approx(2.0, abs=0.25)
    summary = r.summary()  # score.json's figures
    assert summary["retry_backs_off"] == state[-1, 1]
    assert summary["retry_back_time"] == pytest.approx(2.0 * state[-1, 1], abs=0.3)
    walk = simulate(build(_flat(0.5)), 5.0, progress=False)
    assert walk.timeline["retry"][1][-1, 1] == 0
    assert walk.summary()["retry_backs_off"] == 0
    assert walk.progress() > 0.1
    # Without the reflex the same walk is open loop and goes the same way.
    plain = simulate(build(_flat(0.5, retry=False)), 5.0, progress=False)
    assert "retry_backs_off" not in plain.summary()
    assert plain.progress() == pytest.approx(walk.progress(), abs=0.02)


def test_a_reversed_gait_walks_backwards():
    s = _flat(0.5, retry=False)
    back = copy.deepcopy(s)
    back.controller.phase_lag = -1.0
    r = simulate(build(back.validate()), 5.0, progress=False)
    assert r.com_p[-1][0] < r.com_p[0][0] - 0.1


def test_reflex_from_text_reads_typed_settings_and_names_bad_ones():
    r = sc.reflex_from_text("retry=true, window=3, max_tries=2")
    assert (r.retry, r.window, r.max_tries, r.back_time) == (True, 3.0, 2, 2.0)
    for text, where in [("retry", "key=value"), ("retyr=true", "retyr"),
                        ("window=abc", "window"), ("back_time=0", "reflex.back_time")]:
        with pytest.raises(ValueError, match=where):
            sc.reflex_from_text(text)


def test_reflex_settings_travel_with_the_scenario_text():
    s = _flat(0.5)
    s.reflex.back_time = 3.5
    again = sc.load_scenario(data=sc.dump_scenario(s))
    assert again.reflex == s.reflex


def test_with_a_supervisor_the_reflex_sits_between_it_and_the_cpg():
    from modrob_drake.cli_common import repo_root

    s = sc.load_scenario(repo_root() / "systems" / "mixed_course_adaptive.yaml")
    s.reflex.retry = True
    s.visualization.recording = False
    built = build(s.validate())
    sources = {(id(dst_sys), dst_port): src_sys.get_name()
               for (dst_sys, dst_port), (src_sys, _) in built.diagram.connection_map().items()}
    assert sources[(id(built.reflex), built.reflex.get_parameters_input_port().get_index())] \
        == "gait_supervisor"
    assert sources[(id(built.controller),
                    built.controller.get_parameters_input_port().get_index())] == "stuck_retry"


def test_a_rollout_on_a_reused_diagram_runs_the_gait_it_is_given_through_the_reflex():
    """simulate_gait (optimiser, FixedRuns) writes the gait into the reflex too."""
    from pydrake.systems.analysis import Simulator

    from modrob_drake.optimize.evaluation import simulate_gait

    still = build(_flat(0.0))
    walk = _flat(0.5)
    vec = build(walk).controller.params.to_vector()
    sim = Simulator(still.diagram)
    r = simulate_gait(still, vec, sim, duration=3.0)
    fresh = simulate(build(walk), 3.0, progress=False)
    assert r.progress() == pytest.approx(fresh.progress(), abs=1e-9)
    assert r.progress() > 0.05


def test_modrob_run_reports_the_backs_off(tmp_path, capsys):
    import json

    from modrob_drake.cli import main

    f = tmp_path / "still.yaml"
    f.write_text("still:\n  formation: {preset: caterpillar-6}\n"
                 "  controller: !IjspeertCpg {frequency: 1.0, amplitude: [0.0], phase_lag: 1.0}\n"
                 "  duration: 2.5\n  reflex: {retry: true, window: 1.0, back_time: 1.0}\n")
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--no-recording", "--quiet"]) == 0
    score = json.loads((tmp_path / "o" / "score.json").read_text())
    assert score["retry_backs_off"] >= 1
    assert f"backed off {score['retry_backs_off']} times" in capsys.readouterr().out
