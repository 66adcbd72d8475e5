"""Named gait spaces (issue 14 §3): per-joint, shape profiles, gait-table keyframes."""

import json
from pathlib import Path

import numpy as np
import pytest

from modrob_drake import scenario as sc
from modrob_drake.builder import build
from modrob_drake.cli import main
from modrob_drake.optimize.evaluation import EvalConfig, RolloutWorker
from modrob_drake.optimize.space import ParameterSpace, shape_basis, space_parameter_names
from modrob_drake.simulate import simulate

ROOT = Path(__file__).parents[1]
CATERPILLAR = ROOT / "systems" / "caterpillar_flat.yaml"


def _load(path, name=None):
    return sc.load_scenario(path, name=name) if name else sc.load_scenario(path)


CASES = [
    ("caterpillar_flat", None, "per_joint", 14),
    ("caterpillar_flat", None, "shape", 10),
    ("snake_flat", None, "per_joint", 18),
    ("snake_flat", None, "shape", 10),
    ("caterpillar_baselines", "caterpillar_matsuoka", "per_joint", 15),
    ("caterpillar_baselines", "caterpillar_matsuoka", "shape", 10),
    ("caterpillar_baselines", "caterpillar_gait_table", "gait_table", 49),
]


@pytest.mark.parametrize("stem, name, space, dim", CASES)
def test_each_space_round_trips_to_a_controller_that_runs(stem, name, space, dim):
    scenario = _load(ROOT / "systems" / f"{stem}.yaml", name)
    ps = ParameterSpace(scenario, space=space)
    assert ps.dim == dim and ps.describe()["space"] == space
    # The start point is the preset gait exactly (nothing clipped).
    assert not ps.clipped
    np.testing.assert_allclose(ps.controller_vector(ps.start_unit()), ps.base_vector,
                               atol=1e-12)
    u = np.random.default_rng(7).uniform(0.2, 0.8, ps.dim)
    vec = ps.controller_vector(u)
    assert not np.allclose(vec, ps.base_vector)
    # scenario_for → YAML → a scenario again → built: the same controller vector.
    again = sc.load_scenario(data=sc.dump_scenario(ps.scenario_for(u), name="x"))
    built = build(again)
    rebuilt = built.controller.params.to_vector()
    c = scenario.controller
    if getattr(c, "phase_offsets", None):
        # The phase scale ϕ is multiplied into the explicit phase offsets (scale 1 again).
        np.testing.assert_allclose(again.controller.phase_offsets,
                                   vec[-1] * np.asarray(c.phase_offsets), atol=1e-9)
        rebuilt, vec = rebuilt[:-1], vec[:-1]
    np.testing.assert_allclose(rebuilt, vec, rtol=1e-9, atol=1e-9)
    r = simulate(built, 0.3, progress=False)
    assert r.sim_time == pytest.approx(0.3) and np.all(np.isfinite(r.com_p))


def test_shape_basis_is_the_documented_one():
    b = shape_basis(6)
    np.testing.assert_allclose(b["slope"], [-1, -0.6, -0.2, 0.2, 0.6, 1])
    np.testing.assert_allclose(b["head"], [0, 0, 0, 0, 0.5, 1], atol=1e-12)
    np.testing.assert_allclose(b["tail"], b["head"][::-1], atol=1e-12)


def test_shape_coefficients_bend_the_documented_joints():
    ps = ParameterSpace(_load(CATERPILLAR), space="shape")
    n = ps.num_joints
    named = dict(zip(ps.names, ps.preset_values()))

    def vector(**kw):
        values = named | kw
        return ps.controller_vector(ps.unit([values[k] for k in ps.names]))

    base = vector()
    lift = vector(offset_head=0.4)
    # Head lift: only the last two joints' offsets change, by 0.4 and 0.2 rad.
    np.testing.assert_allclose((lift - base)[1 + n:1 + 2 * n], [0, 0, 0, 0, 0.2, 0.4],
                               atol=1e-12)
    assert np.array_equal(lift[:1 + n], base[:1 + n])
    # A tail amplitude bump scales the first joints' amplitudes, the rest stays.
    tail = vector(amp_tail=0.5)
    np.testing.assert_allclose(tail[1:1 + n] / base[1:1 + n], [1.5, 1.25, 1, 1, 1, 1])
    # Arching: the constant offset term bends every joint alike.
    arch = vector(offset=-0.3)
    np.testing.assert_allclose((arch - base)[1 + n:1 + 2 * n], -0.3)


def test_spaces_that_do_not_fit_are_errors():
    quadruped = _load(ROOT / "systems" / "quadruped_flat.yaml")
    with pytest.raises(ValueError, match="chain"):
        ParameterSpace(quadruped, space="shape")
    assert len(space_parameter_names(quadruped, "per_joint")) == 2 * 9 + 2
    with pytest.raises(ValueError, match="gait_table"):
        ParameterSpace(_load(CATERPILLAR), space="gait_table")
    table = _load(ROOT / "systems" / "caterpillar_baselines.yaml", "caterpillar_gait_table")
    with pytest.raises(ValueError, match="does not fit"):
        ParameterSpace(table, space="per_joint")
    with pytest.raises(ValueError, match="must be one of"):
        ParameterSpace(table, space="wobble")
    # Without a space name a gait table gets its only space.
    assert ParameterSpace(table).space == "gait_table" and ParameterSpace(table).dim == 49


def test_a_gait_table_rollout_plays_the_table_written_into_the_context():
    table = _load(ROOT / "systems" / "caterpillar_baselines.yaml", "caterpillar_gait_table")
    ps = ParameterSpace(table, space="gait_table")
    u = np.random.default_rng(3).uniform(0.3, 0.7, ps.dim)
    cfg = EvalConfig(objective="speed", duration=1.0)
    worker = RolloutWorker(sc.dump_scenario(table, name="t"), cfg)
    via_parameter = worker.rollout(ps.controller_vector(u), 0)
    rebuilt = RolloutWorker(sc.dump_scenario(ps.scenario_for(u), name="t"), cfg)
    via_yaml = rebuilt.rollout(rebuilt._instance(0).built.controller.params.to_vector(), 0)
    preset = worker.rollout(ps.base_vector, 0)
    assert via_parameter["speed"] == pytest.approx(via_yaml["speed"], rel=1e-9, abs=1e-12)
    assert via_parameter["speed"] != pytest.approx(preset["speed"], rel=1e-3)


def test_optimize_records_the_space(tmp_path):
    out = tmp_path / "o"
    assert main(["optimize", str(CATERPILLAR), "--space", "shape", "--optimizer", "cmaes",
                 "--budget", "2", "--duration", "0.3", "--executor", "serial", "--holdout",
                 "0", "--no-recording", "--quiet", "--out", str(out)]) == 0
    header = json.loads((out / "journal.jsonl").read_text().splitlines()[0])
    assert header["config"]["space"]["space"] == "shape"
    assert len(header["config"]["space"]["names"]) == 10
    first = (out / "best.yaml").read_text().splitlines()[0]
    assert first.startswith("# gait space: shape (10 parameters: frequency, amplitude_scale, "
                            "amp_slope")
    assert sc.load_scenario(out / "best.yaml").controller.frequency > 0
    assert json.loads((out / "result.json").read_text())["space"] == "shape"
    assert main(["optimize", str(CATERPILLAR), "--space", "shape", "--params", "frequency",
                 "--budget", "2", "--out", str(tmp_path / "p")]) == 2
