"""The gait supervisor and its policy file (issue: the report's aim, §2, §5)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from modrob_drake.policy import GaitPolicy, HysteresisSwitch, PolicyEntry, group_from_vector
from modrob_drake.systems.supervisor import GaitSupervisor

N = 6  # caterpillar-6: Ijspeert vector size 2n + 2 = 14


def _params(freq):
    return [freq] + [0.5] * N + [0.0] * N + [1.0]


def _policy():
    return GaitPolicy((
        PolicyEntry((1, 1), "caterpillar-6", "IjspeertCpg", _params(1.0), val=25.0),
        PolicyEntry((1, 3), "caterpillar-6", "IjspeertCpg", _params(0.5), val=40.0),
        PolicyEntry((1, 3), "quadruped", "IjspeertCpg", [0.8] + [0.3] * 18 + [1.0], val=30.0),
    ))


def test_policy_round_trip_and_best(tmp_path):
    p = _policy()
    path = p.write(tmp_path / "policy.yaml")
    again = GaitPolicy.load(path)
    assert again == p
    assert again.best((1, 3)).formation == "quadruped"
    assert again.best((1, 3), "caterpillar-6").parameters[0] == 0.5
    assert again.recommend_formation((2, 2)) is None


@pytest.mark.parametrize("patch,message", [
    ({"formation": "worm-3"}, "formation"),
    ({"group": [3, 1]}, "group"),
    ({"group": [1, 4]}, "group"),
    ({"parameters": [1.0, 2.0]}, "parameters"),
    ({"controller": "Spline"}, "controller"),
    ({"colour": "red"}, "unknown keys"),
])
def test_bad_policy_is_rejected(tmp_path, patch, message):
    entry = {"group": [1, 1], "formation": "caterpillar-6", "controller": "IjspeertCpg",
             "parameters": _params(1.0), "val": 1.0}
    entry.update(patch)
    import yaml
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump({"version": 1, "entries": [entry]}))
    with pytest.raises(ValueError, match=message):
        GaitPolicy.load(f)


def test_hysteresis_switches_after_hold_and_not_before():
    h = HysteresisSwitch("a", hold_time=1.0)
    seq = [(0.0, "a"), (0.1, "b"), (0.5, "b"), (1.0, "b"), (1.1, "b"), (1.2, None), (1.3, "a")]
    got = [h.update(t, o) for t, o in seq]
    assert got == ["a", "a", "a", "a", "b", "b", "b"]
    # An interruption restarts the clock.
    h = HysteresisSwitch("a", hold_time=1.0)
    got = [h.update(t, o) for t, o in [(0, "b"), (0.6, "a"), (0.9, "b"), (1.5, "b"), (1.95, "b")]]
    assert got == ["a", "a", "a", "a", "b"]


def test_hysteresis_adopts_the_first_choice_at_once_then_holds_changes():
    # None = nothing chosen yet: an invalid observation keeps it unset, the first
    # valid one is adopted at once; later changes wait the hold time as before.
    h = HysteresisSwitch(None, hold_time=1.0, hold_first=False)
    seq = [(0.0, None), (0.1, "b"), (0.2, "a"), (0.7, "a"), (1.1, "a"), (1.25, "a")]
    got = [h.update(t, o) for t, o in seq]
    assert got == [None, "b", "b", "b", "b", "a"]


def test_group_from_vector():
    assert group_from_vector([3.0, 1, 2, 0, 0, 1, 0]) == (1, 2)
    assert group_from_vector([np.nan] * 7) is None
    assert group_from_vector([0.0, 3, 1, 0, 0, 1, 0]) is None


def _run_supervisor(hold, **kwargs):
    # The estimate says (1,1) until t = 1, then (1,3).
    est_a = [0.0, 1, 1, 0, 0, 1, 0]
    est_b = [0.0, 1, 3, 0, 0, 1, 0]
    times = [0.0, 0.999, 1.0, 3.0]
    values = np.array([est_a, est_a, est_b, est_b]).T
    traj = PiecewisePolynomial.ZeroOrderHold(times, values)
    builder = DiagramBuilder()
    src = builder.AddSystem(TrajectorySource(traj))
    sup = builder.AddSystem(GaitSupervisor(_policy(), "caterpillar-6", _params(2.0),
                                           hold_time=hold, period=0.1, **kwargs))
    builder.Connect(src.get_output_port(), sup.get_estimate_input_port())
    log = LogVectorOutput(sup.GetOutputPort("parameters"), builder, 0.05)
    glog = LogVectorOutput(sup.GetOutputPort("active_group"), builder, 0.05)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(2.5)
    data = log.FindLog(sim.get_context())
    return data.sample_times(), data.data()[0], glog.FindLog(sim.get_context()).data()


def test_supervisor_in_a_diagram_switches_after_hold_time():
    hold = 0.5
    t, freq, groups = _run_supervisor(hold, hold_first=True)
    # Before the first update the default gait (2 Hz) runs; with hold_first the
    # (1,1) 1 Hz gait is confirmed only after the hold time (the first
    # observation starts the clock).
    assert freq[0] == 2.0
    assert np.all(freq[(t > 0.05) & (t < 0.5 - 1e-9)] == 2.0)
    assert np.all(freq[(t > 0.65) & (t < 1.45)] == 1.0)
    # (1,3) appears at t = 1; the switch comes at 1.5 (+ one period), not before.
    assert np.all(freq[(t > 0.65) & (t < 1.5 - 1e-9)] == 1.0)
    assert np.all(freq[t > 1.65] == 0.5)
    assert np.all(groups[:, t > 1.65] == np.array([[1], [3]]))


def test_supervisor_adopts_the_first_estimate_at_once():
    hold = 0.5
    t, freq, groups = _run_supervisor(hold)
    # The first estimate (1,1) replaces the default 2 Hz gait within one period ...
    assert np.all(freq[t >= 0.1 - 1e-9] != 2.0)
    assert np.all(freq[(t >= 0.1 - 1e-9) & (t < 1.5 - 1e-9)] == 1.0)
    assert np.all(groups[:, (t >= 0.1 - 1e-9) & (t < 1.5 - 1e-9)] == np.array([[1], [1]]))
    # ... while the change to (1,3) at t = 1 still waits the hold time.
    assert np.all(freq[t > 1.65] == 0.5)


def test_supervisor_rejects_a_policy_without_its_formation():
    with pytest.raises(ValueError, match="no entry for formation"):
        GaitSupervisor(_policy(), "snake-8", [1.0] * 18)


# --------------------------------------------------------------- surface memory
def test_surface_memory_recalls_the_group_seen_most_often_over_a_point():
    from modrob_drake.policy import SurfaceMemory

    m = SurfaceMemory(capacity=8)
    assert m.recall([0.0, 0.0]) is None and m.last() is None
    assert m.add([0.8, -0.5, 1.2, 0.5], (1, 1))
    assert not m.add([0.8, -0.5, 1.2, 0.5], (1, 1))  # the classifier kept its estimate
    m.add([1.0, -0.5, 1.4, 0.5], (1, 2))
    m.add([1.1, -0.5, 1.5, 0.5], (1, 2))
    m.add([2.0, -0.5, 2.5, 0.5], (1, 3))
    assert m.recall([1.15, 0.0]) == (1, 2)         # three boxes cover it: plurality
    assert m.recall([1.05, 0.0]) == (1, 2)         # (1,1) and (1,2) once each: seen last
    assert m.recall([0.9, 0.0]) == (1, 1)
    assert m.recall([1.7, 0.0]) is None            # bare ground between the patches
    assert m.recall([1.9, 0.0], margin=0.15) == (1, 3)
    assert m.recall([2.2, 0.6]) is None and m.recall([2.2, 0.6], margin=0.15) == (1, 3)
    again = SurfaceMemory.from_vector(m.to_vector())
    assert again.count == 4 and np.array_equal(again.rows, m.rows)
    # A full ring buffer forgets the oldest rows first.
    for k in range(8):
        m.add([5.0, -0.5, 5.5 + 0.01 * k, 0.5], (2, 2))
    assert m.recall([1.1, 0.0]) is None and m.recall([2.2, 0.0]) is None
    assert m.recall([5.2, 0.0]) == (2, 2) and m.last()[1] == (2, 2)
    with pytest.raises(ValueError, match="group"):
        m.add([0.0, 0.0, 1.0, 1.0], (3, 1))
    with pytest.raises(ValueError, match="box"):
        m.add([1.0, 0.0, 0.0, 1.0], (1, 1))
    with pytest.raises(ValueError, match="capacity"):
        SurfaceMemory(0)


def _run_reached(hold, lead=0.0, switch_on="reached", t_end=3.0):
    # The camera reports (1,1) over x in [0.9, 1.1] until t = 1, then (1,3) over
    # x in [1.9, 2.5]; the centre of mass moves along x at 1 m/s from x = 0.
    est_a = [0.0, 1, 1, 0, 0, 1, 0]
    est_b = [0.0, 1, 3, 0, 0, 1, 0]
    times = [0.0, 0.999, 1.0, t_end]
    est = PiecewisePolynomial.ZeroOrderHold(times, np.array([est_a, est_a, est_b, est_b]).T)
    box_a, box_b = [0.9, -0.5, 1.1, 0.5], [1.9, -0.5, 2.5, 0.5]
    ext = PiecewisePolynomial.ZeroOrderHold(times, np.array([box_a, box_a, box_b, box_b]).T)
    com = PiecewisePolynomial.FirstOrderHold(
        [0.0, t_end], np.array([[0.0, 0, 0.05, 1, 0, 0], [t_end, 0, 0.05, 1, 0, 0]]).T)
    builder = DiagramBuilder()
    sup = builder.AddSystem(GaitSupervisor(_policy(), "caterpillar-6", _params(2.0),
                                           hold_time=hold, period=0.1, switch_on=switch_on,
                                           lead=lead, margin=0.05))
    builder.Connect(builder.AddSystem(TrajectorySource(est)).get_output_port(),
                    sup.get_estimate_input_port())
    if switch_on == "reached":
        builder.Connect(builder.AddSystem(TrajectorySource(ext)).get_output_port(),
                        sup.get_extent_input_port())
        builder.Connect(builder.AddSystem(TrajectorySource(com)).get_output_port(),
                        sup.get_com_state_input_port())
    log = LogVectorOutput(sup.GetOutputPort("parameters"), builder, 0.05)
    olog = LogVectorOutput(sup.GetOutputPort("observed_group"), builder, 0.05)
    sim = Simulator(builder.Build())
    sim.AdvanceTo(t_end - 0.2)
    data = log.FindLog(sim.get_context())
    return data.sample_times(), data.data()[0], olog.FindLog(sim.get_context()).data()


def test_supervisor_switches_where_the_seen_surface_is_reached():
    hold = 0.3
    t, freq, obs = _run_reached(hold)
    # The first estimate's gait is adopted at once (nothing is reached yet) ...
    assert np.all(freq[(t >= 0.1 - 1e-9) & (t < 2.15 - 1e-9)] == 1.0)
    # ... (1,3) is seen from t = 1 over x >= 1.9: the robot is within the 0.05 m
    # margin at t = 1.85, and the switch follows the hold time later, not before.
    assert np.all(freq[t > 2.25] == 0.5)

    # What the memory recalls at the centre of mass (each update lands within a period).
    def at(t0, t1):
        return set(map(tuple, obs[:, (t > t0 + 0.11) & (t < t1)].T.tolist()))
    assert at(0.0, 0.85) == {(0, 0)}
    assert at(0.85, 1.15) == {(1, 1)}
    assert at(1.15, 1.85) == {(0, 0)}               # the ground between: keep the gait
    assert at(1.85, 2.55) == {(1, 3)}
    assert at(2.55, 2.8) == {(0, 0)}                # past it
    # Acting on what is seen switches at 1 + hold instead.
    t2, freq2, _ = _run_reached(hold, switch_on="seen")
    assert np.all(freq2[(t2 > 1.45) & (t2 < 2.0)] == 0.5)
    # With a lead of 0.5 m the point looked up reaches x = 1.85 at t = 1.35.
    t3, freq3, _ = _run_reached(hold, lead=0.5)
    assert np.all(freq3[(t3 >= 0.1 - 1e-9) & (t3 < 1.65 - 1e-9)] == 1.0)
    assert np.all(freq3[t3 > 1.75] == 0.5)


@pytest.mark.parametrize("kwargs,message", [
    ({"switch_on": "heard"}, "switch_on"),
    ({"margin": -0.1}, "margin"),
    ({"lead": float("nan")}, "lead"),
])
def test_supervisor_rejects_bad_switch_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        GaitSupervisor(_policy(), "caterpillar-6", _params(2.0), **kwargs)
