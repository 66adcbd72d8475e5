"""A tiny study writes a consistent table and policy (issue: the report's aim, §5)."""

import csv
import json

import pytest

from modrob_drake.cli import main
from modrob_drake.gaits import preset_gait
from modrob_drake.policy import GaitPolicy
from modrob_drake.scenario import load_scenario
from modrob_drake.study import StudySettings, cell_scenario, study, terrain_group


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    st = StudySettings(formations=("caterpillar-6", "quadruped"),
                       terrains=("flat", "stairs_up_small"), budget=2, instances=1,
                       duration=0.6)
    summary = study(st, out, executor="serial", progress=False, record=True)
    return st, out, summary


def test_tiny_study_writes_a_consistent_table_and_policy(tiny_study):
    st, out, summary = tiny_study
    for name in ("table.csv", "table.md", "policy.yaml", "heatmap.png"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert {(r["terrain"], r["formation"]) for r in rows} == \
        {(t, f) for t in st.terrains for f in st.formations}
    policy = GaitPolicy.load(out / "policy.yaml")
    for r in rows:
        cell = json.loads((out / "cells" / f"{r['formation']}__{r['terrain']}" /
                           "cell.json").read_text())
        assert float(r["val_mean"]) == pytest.approx(cell["val_mean"], rel=1e-5)
        # Val = Tr + V_tr + A_tr + T for every re-scored instance.
        for inst in cell["instances"]:
            assert inst["val_scored"] == pytest.approx(inst["tr"] + inst["v_tr"] + inst["a_tr"]
                                                       + inst["total_time"])
            # Unfinished in 0.6 s: T is extrapolated to the route's end.
            assert not inst["success"] and inst["val"] > inst["val_scored"]
        # Held-out seeds are not the training seeds.
        assert min(cell["holdout_seeds"]) >= 1000
        e = policy.best(tuple(cell["group"]), r["formation"])
        assert e is not None
    for t in st.terrains:
        assert summary["best"][t] in st.formations
        assert (out / "recordings" / f"{t}.html").is_file()
    assert "stairs_up_small (1;2)" in (out / "table.md").read_text()


def test_study_resume_skips_finished_cells(tiny_study, capsys):
    st, out, _ = tiny_study
    before = {p: p.stat().st_mtime_ns for p in out.glob("cells/*/cell.json")}
    study(st, out, executor="serial", progress=False, record=False, resume=True)
    after = {p: p.stat().st_mtime_ns for p in out.glob("cells/*/cell.json")}
    assert before == after


def test_study_bad_input(tmp_path, capsys):
    assert main(["study", "--formations", "worm-3", "--terrains", "flat", "--budget", "1",
                 "--out", str(tmp_path / "s"), "--quiet"]) == 2
    assert "worm-3" in capsys.readouterr().err
    assert main(["study", "--formations", "snake-8", "--terrains", "lava", "--budget", "1",
                 "--out", str(tmp_path / "s"), "--quiet"]) == 2
    assert main(["study", "--formations", "manipulator-3", "--terrains", "flat",
                 "--out", str(tmp_path / "s"), "--quiet"]) == 2
    assert not (tmp_path / "s").exists()


def test_cell_scenario_heads_along_x_and_groups():
    s = cell_scenario("snake-8", "flat", duration=1.0)
    assert s.formation.base_yaw_deg == 90.0 and s.terrain.preset == "flat"
    assert terrain_group("stairs_up_large") == (1, 3)
    assert terrain_group("arc_hump_small") == (2, 2)


@pytest.mark.parametrize("name,formation", [("caterpillar_flat", "caterpillar-6"),
                                            ("snake_flat", "snake-8"),
                                            ("quadruped_flat", "quadruped")])
def test_systems_files_use_the_preset_gaits(name, formation):
    from modrob_drake.cli import repo_root

    s = load_scenario(repo_root() / "systems" / f"{name}.yaml")
    g = preset_gait(formation).controller
    assert s.controller.frequency == g.frequency
    assert s.controller.amplitude == g.amplitude
    assert s.controller.phase_offsets == g.phase_offsets
