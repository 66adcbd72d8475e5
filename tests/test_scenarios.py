"""Every scenario in systems/ builds and simulates (Drake hardware_sim's pattern)."""

import math
from pathlib import Path

import numpy as np
import pytest

from modrob_drake import scenario as sc
from modrob_drake.builder import build
from modrob_drake.cli import repo_root
from modrob_drake.simulate import SimulationDiverged, simulate

SYSTEMS = sorted((repo_root() / "systems").glob("*.yaml"))
CASES = [(path, name) for path in SYSTEMS for name in sc.scenario_names(path)]


def test_systems_folder_has_the_required_scenarios():
    stems = {p.stem for p in SYSTEMS}
    assert {"caterpillar_flat", "snake_flat", "quadruped_flat", "manipulator_wave"} <= stems


@pytest.mark.parametrize("path,name", CASES, ids=[f"{p.stem}:{n}" for p, n in CASES])
def test_scenario_builds_and_simulates(path, name):
    scenario = sc.load_scenario(path, name=name)
    built = build(scenario)
    result = simulate(built, 0.1, progress=False)
    assert result.com_t[0] == 0.0 and result.com_t[-1] == pytest.approx(0.1, abs=0.021)
    assert np.all(np.isfinite(result.state))
    assert math.isfinite(result.score.val)


def test_dump_and_reload_round_trip():
    for path, name in CASES:
        s = sc.load_scenario(path, name=name)
        again = sc.load_scenario(data=sc.dump_scenario(s, name), name=name)
        assert sc.dump_scenario(again, name) == sc.dump_scenario(s, name)
        assert type(again.controller) is type(s.controller)


def test_default_caterpillar_really_moves_forward():
    """The embedded default must crawl >= 1.0 m along its route in 20 s (issue: spine)."""
    built = build(sc.default_scenario())
    result = simulate(built, 20.0, progress=False)
    assert result.progress() >= 1.0
    assert abs(result.com_p[-1, 1] - result.com_p[0, 1]) < 0.1  # and straight


def test_partial_plant_config_keeps_sap():
    s = sc.load_scenario(data="a:\n  plant_config: {time_step: 0.002}\n")
    assert s.plant_config.time_step == 0.002
    assert s.plant_config.discrete_contact_approximation == "sap"
    assert s.plant_config.use_sampled_output_ports is False


def test_live_output_ports_give_the_same_trajectory():
    """The default's live (unsampled) plant outputs change speed, not the motion."""
    runs = []
    for sampled in (True, False):
        s = sc.load_scenario(Path(__file__).parents[1] / "systems" / "snake_flat.yaml")
        s.plant_config.use_sampled_output_ports = sampled
        runs.append(simulate(build(s), 1.0, progress=False))
    np.testing.assert_array_equal(runs[0].state, runs[1].state)
    assert np.ptp(runs[0].state[:, 4]) > 1e-3  # it moved


@pytest.mark.parametrize("text,key", [
    ("a:\n  formaton: {}\n", "formaton"),
    ("a:\n  formation: {preset: snake-0}\n", "formation.preset"),
    ("a:\n  formation: {preset: worm-3}\n", "formation.preset"),
    ("a:\n  formation: {module: {mass: -1}}\n", "formation.module.mass"),
    ("a:\n  formation: {module: {size: 0}}\n", "formation.module.size"),
    ("a:\n  controller: !IjspeertCpg {frequency: 0}\n", "controller.frequency"),
    ("a:\n  controller: !IjspeertCpg {amplitude: [1, 2]}\n", "controller.amplitude"),
    ("a:\n  controller: !Foo {}\n", "Foo"),
    ("a:\n  controller: !GaitTable {keyframes: [[0, 0]]}\n", "controller.keyframes"),
    ("a:\n  controller: !MatsuokaCpg {inhibition: 9}\n", "controller.inhibition"),
    ("a:\n  duration: -1\n", "duration"),
    ("a:\n  route: {points: [[0, 0]]}\n", "route.points"),
    ("a:\n  score: {num_windows: 0}\n", "score.num_windows"),
    ("a:\n  plant_config: {discrete_contact_approximation: tamsi}\n",
     "plant_config.discrete_contact_approximation"),
    ("a:\n  camera: {enabled: true}\n  controller: !IjspeertCpg {}\n"
     "  supervisor: {policy: p.yaml, switch_on: heard}\n", "supervisor.switch_on"),
    ("a:\n  camera: {enabled: true}\n  controller: !IjspeertCpg {}\n"
     "  supervisor: {policy: p.yaml, margin: -1}\n", "supervisor.margin"),
    ("a:\n  camera: {enabled: true, lookahead: -0.5}\n  controller: !IjspeertCpg {}\n",
     "camera.lookahead"),
])
def test_bad_scenarios_name_the_key(text, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        sc.load_scenario(data=text)


def test_file_errors(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        sc.load_scenario(tmp_path / "missing.yaml")
    two = tmp_path / "two.yaml"
    two.write_text("a: {duration: 1}\nb: {duration: 2}\n")
    with pytest.raises(ValueError, match="--name"):
        sc.load_scenario(two)
    assert sc.load_scenario(two, name="b").duration == 2
    with pytest.raises(ValueError, match="no scenario named"):
        sc.load_scenario(two, name="c")
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [unclosed\n")
    with pytest.raises(ValueError, match="YAML"):
        sc.load_scenario(bad)


def test_divergence_is_reported_with_time_and_what():
    built = build(sc.default_scenario())

    def poison(plant, ctx):
        # Bypass the plant's finiteness checks: write the state vector directly.
        x = ctx.get_mutable_discrete_state_vector()
        x.SetAtIndex(plant.num_positions() + 6, np.nan)  # the first joint's rate

    with pytest.raises(SimulationDiverged, match=r"t = 0\.000 s.*non-finite .*m0_joint_w"):
        simulate(built, 0.5, progress=False, initial_state=poison)


def test_score_stops_where_the_route_ends():
    """SPEC §5: T is the time of motion along the route — the score ends at the route's end."""
    s = sc.load_scenario(data="s:\n  route: {points: [[0, 0], [0.4, 0]], target_speed: 0.08}\n")
    result = simulate(build(s), 12.0, progress=False)
    assert result.route_completed
    assert 2.0 < result.completion_time < 12.0
    assert result.score.total_time == pytest.approx(result.completion_time)
    assert result.val_to_route_end() == result.score.val
    # A longer route is not completed in the same time: T is then extrapolated.
    s2 = sc.load_scenario(data="s:\n  route: {points: [[0, 0], [5, 0]], target_speed: 0.08}\n")
    r2 = simulate(build(s2), 12.0, progress=False)
    assert not r2.route_completed and r2.score.total_time == pytest.approx(12.0)
    remaining = 5.0 - r2.progress()
    assert r2.val_to_route_end() == pytest.approx(r2.score.val + remaining / 0.08, rel=1e-3)


def test_stop_at_route_end_ends_the_run_early():
    s = sc.load_scenario(data="s:\n  route: {points: [[0, 0], [0.4, 0]], target_speed: 0.08}\n")
    full = simulate(build(s), 12.0, progress=False)
    early = simulate(build(s), 12.0, progress=False, stop_at_route_end=True)
    assert early.route_completed and early.sim_time < 12.0
    assert early.sim_time >= early.completion_time
    assert early.completion_time == pytest.approx(full.completion_time)
    assert early.score.val == pytest.approx(full.score.val)


def test_reused_simulator_starts_afresh():
    from pydrake.systems.analysis import Simulator

    built = build(sc.default_scenario())
    sim = Simulator(built.diagram)
    a = simulate(built, 0.6, progress=False, simulator=sim)
    b = simulate(built, 0.6, progress=False, simulator=sim)
    assert len(a.state_t) == len(b.state_t) and b.state_t[0] == 0.0
    np.testing.assert_allclose(a.com_p, b.com_p)
    assert a.score.val == b.score.val


def test_supervisor_hold_first_is_read_from_yaml():
    s = sc.load_scenario(data="a:\n  camera: {enabled: true}\n  supervisor: {policy: p.yaml, hold_first: true}\n")
    assert s.supervisor.hold_first is True
    assert sc.load_scenario(data="a:\n  camera: {enabled: true}\n  supervisor: {policy: p.yaml}\n").supervisor.hold_first is False


POLICIES = sorted((repo_root() / "systems" / "policies").glob("*.yaml"))


@pytest.mark.parametrize("path", POLICIES, ids=[p.stem for p in POLICIES])
def test_shipped_policy_loads_and_names_the_command_that_made_it(path):
    from modrob_drake.policy import GaitPolicy

    policy = GaitPolicy.load(path)
    assert policy.entries and policy.groups()
    head = [ln for ln in path.read_text().splitlines() if ln.startswith("#")]
    assert any(ln.startswith("#   modrob study ") for ln in head), "no command in the header"


def test_supervised_scenarios_use_a_policy_with_their_formation():
    """A scenario's supervisor reads a shipped policy with gaits for the scenario's formation."""
    from modrob_drake.builder import resolve_data_path
    from modrob_drake.policy import GaitPolicy

    supervised = [(p, n) for p, n in CASES
                  if sc.load_scenario(p, name=n).supervisor.policy]
    assert supervised
    for path, name in supervised:
        s = sc.load_scenario(path, name=name)
        policy = GaitPolicy.load(resolve_data_path(s.supervisor.policy))
        formation = s.formation.preset
        assert any(e.formation == formation for e in policy.entries), (path, formation)
