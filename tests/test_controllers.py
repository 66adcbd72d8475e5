"""The controller registry (issue 17 §1): one place per kind, everything else asks it."""

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pytest

from modrob_drake import controllers as ctl
from modrob_drake._checks import fail, key_positive, positive, vector
from modrob_drake.builder import build, make_controller
from modrob_drake.optimize.space import ParameterSpace, available_parameters
from modrob_drake.policy import PolicyEntry
from modrob_drake.scenario import default_scenario, load_scenario, replace_scenario
from modrob_drake.systems.cpg import IjspeertCpgSystem, MatsuokaCpgSystem
from modrob_drake.systems.gait_table import GaitTableSystem


# ----------------------------------------------------------------- a toy kind
@dataclass
class ToyWave:
    """A toy kind: a travelling wave with one amplitude and a fixed lag."""

    frequency: float = 0.8
    amplitude: list[float] = field(default_factory=lambda: [0.3])
    lag: float = 0.7
    update_period: float = 0.02


def _toy_check(c, formation, module, n):
    key_positive("controller.frequency", c.frequency)
    if len(c.amplitude) not in (1, n):
        fail("controller.amplitude", c.amplitude, f"must hold 1 or {n} (joints) numbers")


def _toy_core(c, n):
    from modrob_drake.control.ijspeert import IjspeertParams

    return IjspeertParams(frequency=c.frequency, amplitude=ctl.per_joint(c.amplitude, n),
                          offset=np.zeros(n), phase_lag=c.lag)


def _toy_system(core, c, periodic_update):
    return IjspeertCpgSystem(core, update_period=c.update_period,
                             periodic_update=periodic_update)


def _toy_with_vector(c, v, n):
    return dataclasses.replace(c, frequency=float(v[0]), amplitude=[float(x) for x in v[1:1 + n]],
                               lag=float(v[-1]))


def _toy_parameters(c, n, limit):
    P = ctl.ParamInfo
    return {p.name: p for p in (
        P("frequency", 0.3, 2.0, "Hz", "wave frequency", floor=0.0, strict_floor=True),
        P("amplitude_scale", 0.5, 1.5, "1", "factor on the amplitudes", floor=0.0),
        P("offset", -0.2, 0.2, "rad", "shift of every offset"),
        P("lag", 0.0, 3.0, "rad", "lag between neighbours"))}


@pytest.fixture
def toy_kind():
    kind = ctl.register(ctl.ControllerKind(
        name="toy", spec_type=ToyWave, check=_toy_check, core=_toy_core, system=_toy_system,
        with_vector=_toy_with_vector, parameters=_toy_parameters,
        layout=ctl.CpgLayout(head=("frequency",), amp="amplitude", tail=lambda c: "lag"),
        spaces=("default",), supervisable=True))
    yield kind
    ctl.unregister(ToyWave)
    assert ctl.kind_of(ToyWave()) is None


def test_a_registered_kind_is_usable_everywhere_without_other_edits(toy_kind):
    s = replace_scenario(default_scenario(), controller=ToyWave(), duration=0.3)
    s.validate()  # validation asks the registry
    bad = replace_scenario(s, controller=ToyWave(frequency=-1.0))
    with pytest.raises(ValueError, match=r"scenario key 'controller.frequency': must be a positive"):
        bad.validate()
    # Its core's own errors come back with the YAML key.
    with pytest.raises(ValueError, match=r"scenario key 'controller.amplitude': amplitude must "
                                         r"be >= 0"):
        replace_scenario(s, controller=ToyWave(amplitude=[-0.1])).validate()

    n = 6
    system = make_controller(s.controller, n)  # the builder asks the registry
    assert isinstance(system, IjspeertCpgSystem)
    vec = ctl.parameter_vector(s.controller, n)
    assert np.array_equal(system.params.to_vector(), vec)
    assert vec.size == ctl.vector_size("ToyWave", n) == 2 * n + 2
    assert vec[-1] == 0.7
    built = build(s)
    assert built.open_loop  # a plain rollout replays its set-points in C++

    space = ParameterSpace(s)  # the optimiser asks the registry
    assert space.kind == "toy" and space.names == ("frequency", "amplitude_scale", "offset", "lag")
    assert set(available_parameters(s)) == set(space.names)
    np.testing.assert_array_equal(space.controller_vector(space.start_unit()), vec)
    u = np.array([1.0, 1.0, 0.5, 0.0])
    again = space.scenario_for(u)
    assert again.controller.frequency == 2.0 and again.controller.lag == 0.0
    np.testing.assert_allclose(again.controller.amplitude, [0.45] * n)
    np.testing.assert_allclose(ctl.parameter_vector(again.controller, n),
                               space.controller_vector(u))

    entry = PolicyEntry((1, 1), "caterpillar-6", "ToyWave", vec, val=1.0)  # and the policy
    assert entry.controller == "ToyWave"
    with pytest.raises(ValueError, match="need 14 finite numbers"):
        PolicyEntry((1, 1), "caterpillar-6", "ToyWave", vec[:-1], val=1.0)
    sup = replace_scenario(s, camera=dataclasses.replace(s.camera, enabled=True),
                           supervisor=dataclasses.replace(s.supervisor, policy="p.yaml"))
    sup.validate()  # a supervisable kind may be switched by the supervisor


def test_unregistered_spec_is_rejected_by_name():
    s = replace_scenario(default_scenario(), controller=ToyWave())
    with pytest.raises(ValueError, match=r"scenario key 'controller': must be !IjspeertCpg, "
                                         r"!MatsuokaCpg, !GaitTable or !LearnedIk"):
        s.validate()
    with pytest.raises(ValueError, match="must be one of"):
        PolicyEntry((1, 1), "caterpillar-6", "ToyWave", np.zeros(14), val=1.0)


def test_built_in_kinds_sizes_and_systems():
    n = 6
    cases = [(ctl.IjspeertCpg(), IjspeertCpgSystem, 2 * n + 2),
             (ctl.MatsuokaCpg(), MatsuokaCpgSystem, 2 * n + 3),
             (ctl.GaitTable(keyframes=[[0.1] * n, [-0.1] * n, [0.0] * n]), GaitTableSystem,
              1 + 3 * n)]
    for spec, system_type, size in cases:
        system = ctl.make_system(spec, n, periodic_update=False)
        assert type(system) is system_type
        assert ctl.vector_size(spec, n) == size == ctl.parameter_vector(spec, n).size
        assert np.array_equal(system.params.to_vector(), ctl.parameter_vector(spec, n))
    assert ctl.supervisable_names() == ("IjspeertCpg", "MatsuokaCpg")
    with pytest.raises(ValueError, match="needs its spec"):
        ctl.vector_size("GaitTable", n)
    with pytest.raises(ValueError, match="unknown controller spec"):
        ctl.make_system(ctl.LearnedIk(), 3)  # the builder wires the learned IK itself


def test_core_error_comes_back_with_the_yaml_key():
    # tonic 0 passes the key check (non-negative) but not the Matsuoka core (> 0).
    yaml = ("s:\n  controller: !MatsuokaCpg\n    tonic: 0.0\n"
            "  route:\n    points: [[0, 0], [1, 0]]\n")
    with pytest.raises(ValueError, match=r"^scenario key 'controller.tonic': tonic must be a "
                                         r"finite number > 0, got 0.0$"):
        load_scenario(data=yaml)


def test_shared_checks_keep_their_words():
    with pytest.raises(ValueError, match=r"^tau must be a finite number > 0, got -1$"):
        positive("tau", -1)
    with pytest.raises(ValueError, match=r"^gain must have size 3, got size 2$"):
        vector("gain", [1.0, 2.0], 3)
    with pytest.raises(ValueError, match=r"^scenario key 'duration': must be a positive number; "
                                         r"got 0$"):
        key_positive("duration", 0)
