"""Silent wrong results become errors (issue 12 §2): time step, leaving the world, score JSON."""

import json

import numpy as np
import pytest

import modrob_drake.scenario as sc
from modrob_drake.builder import build
from modrob_drake.cli import main
from modrob_drake.simulate import LeftWorld, check_in_world, simulate, world_bounds


@pytest.mark.parametrize("text, words", [
    ("plant_config: {time_step: 0.5}", "plant_config.time_step"),
    ("plant_config: {time_step: 0.008}\n  controller: !IjspeertCpg {update_period: 0.005}",
     "controller.update_period"),
    ("plant_config: {contact_model: bogus}", "plant_config.contact_model"),
    ("route: {target_speed: 0}", "route.target_speed"),  # a travelling formation
])
def test_scenario_rejects(text, words):
    with pytest.raises(ValueError, match=words.replace(".", r"\.")):
        sc.load_scenario(data=f"s:\n  {text}\n")


def test_time_step_within_bounds_accepted():
    s = sc.load_scenario(data="s:\n  plant_config: {time_step: 0.01}\n")
    assert s.plant_config.time_step == 0.01


def test_formation_below_ground_is_a_failed_run(tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text("s:\n  formation: {preset: caterpillar-6, base_xyz: [0, 0, -1.0]}\n")
    out = tmp_path / "o"
    assert main(["run", str(f), "--duration", "0.5", "--no-recording", "--quiet",
                 "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "fell below the terrain" in err and "t = " in err
    assert "m0" in err and not out.exists()


def test_check_in_world_names_the_body_beyond_the_edge():
    s = sc.default_scenario()
    built = build(s)
    context = built.diagram.CreateDefaultContext()
    pc = built.plant.GetMyContextFromRoot(context)
    bodies = [built.plant.get_body(i) for i in built.plant.GetBodyIndices(built.model_instance)]
    check_in_world(built.plant, pc, bodies, world_bounds(built), 0.0)   # inside: no error
    z_min, lo, hi = world_bounds(built)
    assert z_min < 0 and np.all(lo < 0) and np.all(hi > 0)
    with pytest.raises(LeftWorld, match=r"t = 1\.500 s: body m0_a left the terrain"):
        check_in_world(built.plant, pc, bodies, (z_min, lo, np.array([-1.0, hi[1]])), 1.5)


def test_score_json_is_strict_json_with_target_speed_zero(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("m:\n  formation: {preset: manipulator-2}\n  route: {target_speed: 0}\n")
    assert main(["run", str(f), "--duration", "0.1", "--no-recording", "--quiet",
                 "--out", str(tmp_path / "o")]) == 0
    data = json.loads((tmp_path / "o" / "score.json").read_text(),
                      parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert data["val_to_route_end"] is None and "target_speed" in data["val_to_route_end_note"]


def test_score_json_is_strict_json(tmp_path):
    s = sc.default_scenario()
    s.duration = 0.1
    from modrob_drake.simulate import write_outputs

    r = simulate(build(s), progress=False)
    r.wall_time = 0.0
    r.realtime_factor = float("inf")
    write_outputs(r, tmp_path / "o")
    data = json.loads((tmp_path / "o" / "score.json").read_text(),
                      parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert data["realtime_factor"] is None
