"""The study over difficulty ladders (issue 14 §1, 2, 6): --terrains, curriculum, envelope,
reasons."""

import csv
import json
import math
import zlib
from pathlib import Path

import pytest
import yaml

from modrob_drake.cli import main
from modrob_drake.gaits import preset_gait
from modrob_drake.policy import GaitPolicy
from modrob_drake.study import Cell, StudySettings, study
from modrob_drake.study.cross import choose_gaits, choose_group_gaits, make_policy
from modrob_drake.study.envelope import envelope, envelope_csv, envelope_md, uncrossed_levels
from modrob_drake.study.reasons import features
from modrob_drake.study.run import cell_order
from modrob_drake.study.settings import (DEFAULT_FORMATIONS, DEFAULT_TERRAINS, expand_terrains,
                                         validate_settings)
from modrob_drake.scenario import load_scenario
from modrob_drake.terrain import preset
from modrob_drake.terrain.ladders import LADDERS, NOMINAL, instance_variation, ladder_levels


def test_default_study_is_the_9_module_formations_on_every_ladder_level():
    from modrob_drake.formation import from_name

    assert DEFAULT_FORMATIONS == ("quadruped", "snake-9", "caterpillar-9")
    assert {from_name(f).num_modules for f in DEFAULT_FORMATIONS} == {9}
    assert DEFAULT_TERRAINS == tuple(lv.preset for lad in LADDERS for lv in ladder_levels(lad))
    assert "stairs_up@0.08" in DEFAULT_TERRAINS and "incline@25" in DEFAULT_TERRAINS
    # Other formations stay accepted.
    validate_settings(StudySettings(formations=("caterpillar-6", "snake-8"), terrains=("flat",)))


def test_terrains_take_ladder_levels_and_whole_ladders():
    ups = tuple(lv.preset for lv in ladder_levels("stairs_up"))
    assert expand_terrains(["stairs_up@0.080"]) == ("stairs_up@0.08",)
    assert expand_terrains(["stairs_up"]) == ups
    assert expand_terrains(["stairs_up@all", "flat", "stairs_up@0.08"]) == ups + ("flat",)
    # No clash with presets: stairs_up_small is the preset; the bare name stairs_down is
    # the preset too, its ladder is stairs_down@all.
    assert expand_terrains(["stairs_up_small", "stairs_down"]) == ("stairs_up_small",
                                                                  "stairs_down")
    assert expand_terrains(["stairs_down@all"]) == ("stairs_down@0.02", "stairs_down@0.06",
                                                     "stairs_down@0.1")
    st = validate_settings(StudySettings(formations=("caterpillar-9",),
                                         terrains=("incline", "flat"), warm_start="flat"))
    assert st.terrains == tuple(lv.preset for lv in ladder_levels("incline")) + ("flat",)
    with pytest.raises(ValueError, match="--warm-start"):
        validate_settings(StudySettings(terrains=("incline",), warm_start="flat"))


@pytest.mark.parametrize("bad,match", [
    ("lava", r"--terrains: name = 'lava'"),
    ("stairs_up@0.04", r"--terrains: course 'stairs_up@0.04' is not a level"),
    ("stairs_up@abc", r"--terrains: course 'stairs_up@abc': level 'abc'"),
    ("ladder@all", r"--terrains: 'ladder@all': no ladder 'ladder'"),
    ("moon@0.1", r"--terrains: ladder 'moon'"),
])
def test_bad_terrain_names_are_rejected_naming_the_option(bad, match):
    with pytest.raises(ValueError, match=match):
        validate_settings(StudySettings(terrains=("flat", bad)))


def test_cli_terrains_help_and_bad_ladder(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["study", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "LADDER@LEVEL" in text and "stairs_down@all" in text and "--no-curriculum" in text
    assert main(["study", "--formations", "caterpillar-9", "--terrains", "stairs_up@0.04",
                 "--budget", "1", "--out", str(tmp_path / "s"), "--quiet"]) == 2
    assert "margin" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_curriculum_order_runs_each_ladder_easiest_first_from_the_easier_level():
    st = validate_settings(StudySettings(
        formations=("caterpillar-9",),
        terrains=("stairs_up@0.08", "flat", "incline@20", "stairs_up@0.02", "incline@10",
                  "stairs_up@0.05")))
    assert cell_order(st) == [("flat", None), ("stairs_up@0.02", None),
                              ("stairs_up@0.05", "stairs_up@0.02"),
                              ("stairs_up@0.08", "stairs_up@0.05"), ("incline@10", None),
                              ("incline@20", "incline@10")]
    warm = validate_settings(StudySettings(terrains=st.terrains, warm_start="stairs_up@0.05"))
    assert cell_order(warm) == [("stairs_up@0.05", None), ("flat", "stairs_up@0.05"),
                                ("stairs_up@0.02", "stairs_up@0.05"),
                                ("stairs_up@0.08", "stairs_up@0.05"),
                                ("incline@10", "stairs_up@0.05"),
                                ("incline@20", "incline@10")]
    off = validate_settings(StudySettings(terrains=st.terrains, curriculum=False))
    assert [s for _, s in cell_order(off)] == [None] * 6
    # Every start runs before the cell it starts.
    for order in (cell_order(st), cell_order(warm)):
        seen = set()
        for t, s in order:
            assert s is None or s in seen
            seen.add(t)


def _cell(formation, terrain, success, val=10.0, instances=(), gait=None, evaluations=10):
    from modrob_drake.controllers import vector_size
    from modrob_drake.formation import from_name
    from modrob_drake.study.cells import terrain_group

    n = vector_size("IjspeertCpg", from_name(formation).num_joints)
    gait = zlib.crc32(terrain.encode()) if gait is None else gait  # one gait per terrain
    return Cell(formation=formation, terrain=terrain, group=terrain_group(terrain),
                controller="IjspeertCpg", parameters=[1.0 + 1e-6 * gait] * n, val_mean=val,
                val_std=0.5, success=success, can_cross=success >= 0.8,
                instances=list(instances), evaluations=evaluations)


def _measured(**kw):
    m = {"front_x": 2.15, "stuck_since": None, "progress": 1.37, "route_length": 2.47,
         "feature": "step down 3 of 3", "feature_x": 1.47, "feature_kind": "riser",
         "to_feature": -0.68, "feature_height": 0.06, "module_size": 0.1, "max_lift": 0.147,
         "torque_limit_share": 0.0, "low_module_speed": 0.047, "com_speed": 0.039,
         "slip_ratio": 1.2, "valid": True, "invalid_reason": ""}
    m.update(kw)
    return m


def test_a_run_still_moving_when_it_ends_is_not_called_stuck():
    """"Stuck" needs < 5 cm over >= 5 s before the end; a slow run that ran out of time
    says so, also for figures measured before end_time was recorded (total_time)."""
    from modrob_drake.study.reasons import STUCK_MIN_S, instance_reason, is_stuck, reason_text

    slow_old = _measured(stuck_since=58.74)  # the old 1 s rule, no end_time
    assert not is_stuck(slow_old, 60.0) and is_stuck(slow_old)  # unknown end: as measured
    text = instance_reason({"seed": 1, "valid": True, "total_time": 60.0,
                            "measured": slow_old})
    assert text.startswith("front at 0.68 m past step down 3 of 3 (x = 1.47 m) when the run "
                           "ended, still moving (1.37 of 2.47 m)")
    assert "over the run's last 1.3 s" in text and "stuck" not in text
    stuck = _measured(stuck_since=8.4, end_time=60.0)
    assert is_stuck(stuck) and is_stuck(_measured(stuck_since=60.0 - STUCK_MIN_S,
                                                  end_time=60.0))
    t2 = reason_text(stuck)
    assert "front stopped 0.68 m past" in t2 and "stuck from 8.4 s" in t2
    assert t2.count("while stuck") == 2
    moving = reason_text(_measured(end_time=60.0))
    assert "still moving" in moving and moving.count("over the run") == 2
    bad = instance_reason({"seed": 2, "valid": False, "invalid_reason": "flipped",
                           "measured": {**stuck, "valid": False, "invalid_reason": "flipped"}})
    assert bad.startswith("invalid gait (flipped); front stopped") and bad.count("flipped") == 1
    assert instance_reason({"seed": 3, "reason": "diverged: x"}) == "diverged: x"
    # table.csv's note of a cell written with the old wording reads as a new one's
    from modrob_drake.study.cells import cell_note

    inst = [{"seed": 1, "success": False, "valid": True, "total_time": 60.0,
             "measured": slow_old, "reason": "front stopped ..., stuck from 58.7 s"}]
    old = _cell("caterpillar-9", "stairs_down@0.06", 0.0, 70, inst)
    old.note = "not optimised (x); cannot cross: 0% of unseen instances succeeded (front stopped"
    assert cell_note(old) == f"not optimised (x); cannot cross: 0% of unseen instances " \
                             f"succeeded ({text})"


def test_envelope_takes_the_hardest_level_crossed_by_80_percent():
    failed = [{"seed": 1000, "success": False, "valid": False,
               "reason": "front stopped 0.05 m before riser 1"}]
    cells = [_cell("caterpillar-9", "stairs_up@0.01", 1.0, 30),
             _cell("caterpillar-9", "stairs_up@0.02", 1.0, 32),
             _cell("caterpillar-9", "stairs_up@0.03", 0.5, 40),
             _cell("caterpillar-9", "stairs_up@0.05", 0.8, 45),  # exactly 80 %: crossed
             _cell("caterpillar-9", "stairs_up@0.06", 0.79, 50, failed),
             _cell("caterpillar-9", "incline@10", 0.0, 60),
             _cell("caterpillar-9", "flat", 1.0),  # a preset: not in the envelope
             _cell("snake-9", "stairs_up@0.01", 1.0, 20),
             _cell("snake-9", "stairs_up@0.06", 0.0, 70, failed),
             _cell("snake-9", "incline@10", 0.5, 55)]
    env = envelope(cells)
    by = {(r["formation"], r["ladder"]): r for r in env}
    assert set(by) == {("caterpillar-9", "stairs_up"), ("caterpillar-9", "incline"),
                       ("snake-9", "stairs_up"), ("snake-9", "incline")}
    assert by[("caterpillar-9", "stairs_up")]["hardest"] == 0.05
    assert [lv["crossed"] for lv in by[("caterpillar-9", "stairs_up")]["levels"]] == \
        [True, True, False, True, False]
    assert by[("snake-9", "stairs_up")]["hardest"] == 0.01
    assert by[("caterpillar-9", "incline")]["hardest"] is None
    assert uncrossed_levels(env) == ["stairs_up@0.03", "stairs_up@0.06", "incline@10"]
    rows = list(csv.DictReader(envelope_csv(env).splitlines()))
    assert len(rows) == 9
    r = next(r for r in rows if r["terrain"] == "stairs_up@0.06" and r["formation"] == "snake-9")
    assert (r["crossed"], r["hardest_crossed"], r["group"]) == ("False", "0.01", "(1;3)")
    # k of n held-out runs and the 95 % Wilson interval of the share (0 of 1: 0-79 %)
    assert (r["n"], r["k"], float(r["success_ci95_low"])) == ("1", "0", 0.0)
    assert float(r["success_ci95_high"]) == pytest.approx(0.7935, abs=1e-4)
    assert next(r for r in rows if r["terrain"] == "incline@10")["success_ci95_low"] == ""
    md = envelope_md(env, cells)
    assert "0 of 1 crossed → 0%–79%" in md and "1 of 1 crossed → 21%–100%" in md
    assert "| stairs_up | 5 cm | 1 cm |" in md and "| incline | – | – |" in md
    assert "### stairs_up@0.06" in md and "front stopped 0.05 m before riser 1" in md
    assert "50.00 ± 0.50 (79%) ✗ ⚠ 1/1 invalid" in md
    # With the cross-evaluation: the caterpillar's 5 cm gait crosses 6 cm on its
    # instances, so 6 cm is crossed by some formation's gait; the own-gait figures stay.
    cross = [{"formation": "caterpillar-9", "gait_terrain": "stairs_up@0.05",
              "terrain": "stairs_up@0.06", "success": 1.0},
             {"formation": "caterpillar-9", "gait_terrain": "stairs_up@0.06",
              "terrain": "stairs_up@0.06", "success": 0.5},
             {"formation": "caterpillar-9", "gait_terrain": "stairs_up@0.05",
              "terrain": "stairs_up@0.03", "success": 0.5}]
    env2 = envelope(cells, cross)
    cat = next(r for r in env2 if r["formation"] == "caterpillar-9" and r["ladder"] == "stairs_up")
    assert cat["hardest"] == 0.05 and cat["hardest_any"] == 0.06
    assert cat["levels"][4]["any_gait"] == "stairs_up@0.05"
    assert uncrossed_levels(env2) == ["stairs_up@0.03", "incline@10"]
    md2 = envelope_md(env2, cells)
    assert "| stairs_up | 5 cm (any gait: 6 cm) | 1 cm |" in md2
    assert "### stairs_up@0.06" not in md2 and "crossed by the stairs_up@0.05 gait, 100%" in md2


def _cross(formation, gait, terrain, successes, vals):
    from modrob_drake.study.cells import terrain_group

    return {"formation": formation, "gait_terrain": gait, "terrain": terrain,
            "group": list(terrain_group(terrain)), "val_mean": sum(vals) / len(vals),
            "instances": [{"val": v, "success": s} for v, s in zip(vals, successes)]}


def test_group_gait_must_cross_the_groups_levels_hardest_first():
    levels = ("stairs_up@0.05", "stairs_up@0.08", "stairs_up@0.12")  # all (1;3)
    cells = [_cell(f, t, 1.0) for f in ("caterpillar-9", "quadruped") for t in levels]
    ok, bad = [True, True], [False, False]
    cross = [
        # caterpillar: the 5 cm gait is fastest but crosses only 5 cm; the 8 cm gait
        # crosses 5 and 8 cm; the 12 cm gait crosses 5 and 12 cm: as many levels, the
        # harder one: it wins although its Val is the worst.
        _cross("caterpillar-9", "stairs_up@0.05", "stairs_up@0.05", ok, [20, 20]),
        _cross("caterpillar-9", "stairs_up@0.05", "stairs_up@0.08", bad, [30, 30]),
        _cross("caterpillar-9", "stairs_up@0.05", "stairs_up@0.12", bad, [30, 30]),
        _cross("caterpillar-9", "stairs_up@0.08", "stairs_up@0.05", ok, [40, 40]),
        _cross("caterpillar-9", "stairs_up@0.08", "stairs_up@0.08", ok, [40, 40]),
        _cross("caterpillar-9", "stairs_up@0.08", "stairs_up@0.12", bad, [40, 40]),
        _cross("caterpillar-9", "stairs_up@0.12", "stairs_up@0.05", ok, [50, 50]),
        _cross("caterpillar-9", "stairs_up@0.12", "stairs_up@0.08", bad, [50, 50]),
        _cross("caterpillar-9", "stairs_up@0.12", "stairs_up@0.12", ok, [50, 50]),
    ] + [
        # quadruped: its 8 cm gait crosses all three levels.
        _cross("quadruped", g, t, ok if g == "stairs_up@0.08" else bad, [60, 60])
        for g in levels for t in levels]
    chosen = choose_gaits(cells, cross)
    cat = chosen[("caterpillar-9", (1, 3))]
    assert cat["gait_terrain"] == "stairs_up@0.12"
    assert cat["crossed"] == ["stairs_up@0.05", "stairs_up@0.12"]
    assert cat["hardest"] == "stairs_up@0.12"
    quad = chosen[("quadruped", (1, 3))]
    assert quad["gait_terrain"] == "stairs_up@0.08" and len(quad["crossed"]) == 3
    # Over formations: the quadruped crosses every level (Val 60 against 50).
    group = choose_group_gaits(chosen)
    assert group[(1, 3)]["formation"] == "quadruped"
    # The supervisor's lookup returns the choice for each formation.
    policy = make_policy(cells, chosen)
    assert policy.best((1, 3), "caterpillar-9").terrain == "stairs_up@0.12"
    assert policy.best((1, 3), "quadruped").terrain == "stairs_up@0.08"
    # ... and over formations the study's choice, written in the file and read back.
    assert policy.recommend_formation((1, 3)) == "quadruped"
    assert GaitPolicy.from_dict(yaml.safe_load(policy.to_yaml())) == policy


def test_the_policy_recommends_the_formation_the_study_chose_not_the_lowest_val():
    """A formation that crosses 4 of 5 levels (80 % of all instances, Val 40) against one
    that crosses all 5 (Val 60): Val alone would pick the first; the study, and the
    policy's lookup over formations, the second."""
    levels = [f"stairs_up@{h}" for h in ("0.05", "0.06", "0.08", "0.1", "0.12")]
    cells = [_cell(f, t, 1.0, v) for t in levels for f, v in (("caterpillar-9", 40),
                                                               ("quadruped", 60))]
    cross = [_cross("caterpillar-9", "stairs_up@0.05", t, [t != levels[-1]], [40])
             for t in levels]
    cross += [_cross("quadruped", "stairs_up@0.05", t, [True], [60]) for t in levels]
    chosen = choose_gaits(cells, cross)
    cat = chosen[("caterpillar-9", (1, 3))]
    assert cat["success"] == pytest.approx(0.8) and len(cat["crossed"]) == 4
    policy = make_policy(cells, chosen)
    val_only = min((e for e in policy.entries if e.success >= 0.8), key=lambda e: e.val)
    assert val_only.formation == "caterpillar-9"  # what the lookup gave before
    assert choose_group_gaits(chosen)[(1, 3)]["formation"] == "quadruped"
    assert policy.recommend_formation((1, 3)) == "quadruped"
    assert policy.best((1, 3)).formation == "quadruped"
    assert policy.best((1, 3), "caterpillar-9").formation == "caterpillar-9"
    text = policy.to_yaml()
    assert "recommended:\n- group:\n  - 1\n  - 3\n  formation: quadruped\n" in text
    with pytest.raises(ValueError, match="has no entry"):
        GaitPolicy(policy.entries, (((2, 3), "quadruped"),))
    with pytest.raises(ValueError, match="recommended must be"):
        GaitPolicy.from_dict({"version": 1, "entries": [], "recommended": [{"group": [1, 3]}]})


def test_features_are_the_stairs_risers_where_the_route_climbs():
    import numpy as np

    for name, sign in (("stairs_up@0.08", 1), ("stairs_down@0.06", -1)):
        sc = preset(name).sidecar()
        feats = features(sc)
        route = np.array(sc["route"])
        jumps = np.nonzero(np.abs(np.diff(route[:, 2])) > 1e-3)[0]
        assert len(feats) == len(jumps)
        for f, k in zip(feats, jumps):  # each riser lies within the route's jump interval
            assert route[k, 0] - 1e-9 <= f["x"] <= route[k + 1, 0] + 1e-9
            assert sign * (route[k + 1, 2] - route[k, 2]) == pytest.approx(f["height"])
    # A ramp with its tilt and rise (the plateau after it is no feature), a hump its rise.
    ramp, = features(preset("incline@20").sidecar())
    assert ramp["what"] == "the 20° ramp" and (ramp["x"], ramp["x_end"]) == (1.0, 2.0)
    assert ramp["height"] == pytest.approx(math.tan(math.radians(20.0)))
    hump, = features(preset("arc_hump@0.08").sidecar())
    assert hump["what"] == "the arc hump" and hump["height"] == pytest.approx(0.08)
    assert features(preset("flat").sidecar()) == []


@pytest.fixture(scope="module")
def ladder_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("ladder_study")
    # preset_start off: the harder level starts from the easier level's gait as given
    # (test_preset_start_...: the choice between the two)
    st = StudySettings(formations=("caterpillar-9",), terrains=("stairs_up@0.02", "stairs_up@0.01"),
                       budget=2, instances=1, duration=2.0, cross_instances=1, preset_start=False)
    summary = study(st, out, executor="serial", progress=False, record=False)
    return st, out, summary


def test_tiny_ladder_study_writes_the_envelope_and_reasons(ladder_study):
    st, out, summary = ladder_study
    for name in ("envelope.csv", "envelope.md", "envelope.png", "table.md", "policy.yaml"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader((out / "envelope.csv").open()))
    assert [r["terrain"] for r in rows] == ["stairs_up@0.01", "stairs_up@0.02"]
    cells = {t: json.loads((out / "cells" / f"caterpillar-9__{t}" / "cell.json").read_text())
             for t in ("stairs_up@0.01", "stairs_up@0.02")}
    for r in rows:  # the envelope is the cells' own figures and the 80 % rule
        c = cells[r["terrain"]]
        assert float(r["success"]) == pytest.approx(c["success"])
        assert float(r["val_mean"]) == pytest.approx(c["val_mean"], rel=1e-5)
        assert (r["crossed"] == "True") == (c["success"] >= 0.8)
    crossed = [float(r["level"]) for r in rows if r["crossed"] == "True"]
    assert summary["envelope"]["caterpillar-9 stairs_up"] == (max(crossed) if crossed else None)
    # 2 s do not reach the route's end: neither level is crossed, and each carries
    # measured reasons in cell.json and envelope.md.
    md = (out / "envelope.md").read_text()
    for t, c in cells.items():
        assert not c["can_cross"]
        m = c["instances"][0]["measured"]
        # the held-out instance's first riser: its feature start + one tread
        v = instance_variation(c["holdout_seeds"][0])
        riser = 1.0 + v.shift + v.tread
        assert v != NOMINAL
        assert m["feature"] == "riser 1 of 4" and m["feature_x"] == pytest.approx(riser)
        assert m["to_feature"] == pytest.approx(riser - m["front_x"])
        assert 0.0 <= m["torque_limit_share"] <= 1.0
        assert m["feature_height"] == pytest.approx(float(t.split("@")[1]))
        assert math.isfinite(m["max_lift"])
        assert "before riser 1 of 4" in c["note"] and "budget" not in c["note"].lower()
        assert f"### {t}" in md and c["instances"][0]["reason"] in md


def test_cross_evaluation_on_a_pool_stores_the_serial_pairs(ladder_study, tmp_path):
    """The cross-evaluation's pool (workers > 1; pairs stored in the order they finish)
    gives the serial run's pair files."""
    import shutil

    from modrob_drake.study import cross as cross_mod
    from modrob_drake.study.cells import Cell
    from modrob_drake.study.settings import validate_settings

    st, out, _ = ladder_study
    copy = tmp_path / "study"
    shutil.copytree(out, copy)
    shutil.rmtree(copy / "cross")
    cells = [Cell.from_dict(json.loads((copy / "cells" / f"caterpillar-9__{t}" / "cell.json")
                                       .read_text())) for t in st.terrains]
    recs = cross_mod.cross_evaluate(cells, validate_settings(st), copy, workers=2)
    names = sorted(p.name for p in (out / "cross").glob("*.json"))
    assert len(recs) == len(names) >= 2  # more than one pair: the pool runs
    assert sorted(p.name for p in (copy / "cross").glob("*.json")) == names
    for n in names:
        assert json.loads((copy / "cross" / n).read_text()) == \
            json.loads((out / "cross" / n).read_text())


def test_tiny_ladder_study_warm_starts_the_harder_level_from_the_easier(ladder_study):
    _, out, _ = ladder_study
    easy = json.loads((out / "cells" / "caterpillar-9__stairs_up@0.01" / "cell.json").read_text())
    hard_dir = out / "cells" / "caterpillar-9__stairs_up@0.02"
    hard = json.loads((hard_dir / "cell.json").read_text())
    assert easy["warm_start"] is None and hard["warm_start"] == "stairs_up@0.01"
    lines = (hard_dir / "journal.jsonl").read_text().splitlines()
    first = json.loads(lines[1])
    space = json.loads(lines[0])["config"]["space"]
    # The harder level's first evaluation is the easier level's best gait.
    from modrob_drake.controllers import parameter_vector
    from modrob_drake.formation import from_name
    from modrob_drake.scenario import load_scenario

    best_easy = load_scenario(out / "cells" / "caterpillar-9__stairs_up@0.01" / "best.yaml")
    start = dict(zip(space["names"], space["preset"]))
    assert start["frequency"] == pytest.approx(best_easy.controller.frequency)
    assert first["parameters"]["frequency"] == pytest.approx(best_easy.controller.frequency)
    n = from_name("caterpillar-9").num_joints
    assert list(parameter_vector(best_easy.controller, n)) == pytest.approx(easy["parameters"])


def test_tiny_ladder_study_resumes_without_rerunning_cells(ladder_study):
    st, out, _ = ladder_study
    before = {p: p.stat().st_mtime_ns for p in out.glob("cells/*/cell.json")}
    study(st, out, executor="serial", progress=False, record=False, resume=True)
    assert {p: p.stat().st_mtime_ns for p in out.glob("cells/*/cell.json")} == before


def test_cross_scope_group_runs_each_gait_on_its_own_groups_terrains(tmp_path, monkeypatch):
    from modrob_drake.study import cross as cross_mod

    asked = []

    def fake_job(job):
        cell, terrain, *_ = job
        asked.append((cell.terrain, terrain))
        return [{"seed": 2000, "val": 1.0, "success": True}]

    monkeypatch.setattr(cross_mod, "_cross_job", fake_job)
    terrains = ("stairs_up@0.01", "stairs_up@0.02", "incline@10")
    cells = [_cell("caterpillar-9", t, 1.0) for t in terrains]
    st = validate_settings(StudySettings(formations=("caterpillar-9",), terrains=terrains,
                                         instances=1, cross_scope="group"))
    recs = cross_mod.cross_evaluate(cells, st, tmp_path / "g")
    assert sorted(asked) == sorted([("stairs_up@0.01", "stairs_up@0.01"),
                                    ("stairs_up@0.01", "stairs_up@0.02"),
                                    ("stairs_up@0.02", "stairs_up@0.01"),
                                    ("stairs_up@0.02", "stairs_up@0.02"),
                                    ("incline@10", "incline@10")])
    assert len(recs) == 5
    asked.clear()
    st_all = validate_settings(StudySettings(formations=("caterpillar-9",), terrains=terrains,
                                             instances=1, cross_scope="all"))
    assert len(cross_mod.cross_evaluate(cells, st_all, tmp_path / "a")) == 9 == len(asked)
    with pytest.raises(ValueError, match="--cross-scope"):
        validate_settings(StudySettings(terrains=terrains, cross_scope="none"))


def test_cross_scope_chosen_also_runs_each_groups_choice_on_the_other_groups(
        tmp_path, monkeypatch):
    """The default scope: the group round, then each group's chosen gait on every other
    terrain, so a gait of another group that does better there is chosen (as the default
    study's caterpillar-9 (1;3) gait would have been for (1;2))."""
    from modrob_drake.study import cross as cross_mod

    asked = []
    # The incline gait is the faster one everywhere; each gait crosses every terrain.
    val = {"incline@10": 5.0, "stairs_up@0.01": 20.0, "stairs_up@0.02": 30.0}

    def fake_job(job):
        cell, terrain, *_ = job
        asked.append((cell.terrain, terrain))
        return [{"seed": 2000, "val": val[cell.terrain], "success": True}]

    monkeypatch.setattr(cross_mod, "_cross_job", fake_job)
    terrains = ("stairs_up@0.01", "stairs_up@0.02", "incline@10")
    cells = [_cell("caterpillar-9", t, 1.0) for t in terrains]
    st = validate_settings(StudySettings(formations=("caterpillar-9",), terrains=terrains,
                                         instances=1))
    assert st.cross_scope == "chosen"
    recs = cross_mod.cross_evaluate(cells, st, tmp_path)
    group_round = [("stairs_up@0.01", "stairs_up@0.01"), ("stairs_up@0.01", "stairs_up@0.02"),
                   ("stairs_up@0.02", "stairs_up@0.01"), ("stairs_up@0.02", "stairs_up@0.02"),
                   ("incline@10", "incline@10")]
    # (1;2) chose the stairs_up@0.01 gait (Val 20), (1;1) the incline gait: each on the
    # other group's terrains; the stairs_up@0.02 gait (not chosen) stays in its group.
    assert asked[:5] == group_round or sorted(asked[:5]) == sorted(group_round)
    assert sorted(asked[5:]) == [("incline@10", "stairs_up@0.01"),
                                 ("incline@10", "stairs_up@0.02"),
                                 ("stairs_up@0.01", "incline@10")]
    assert len(recs) == 8
    chosen = cross_mod.choose_gaits(cells, recs)
    assert chosen[("caterpillar-9", (1, 2))]["gait_terrain"] == "incline@10"
    assert chosen[("caterpillar-9", (1, 1))]["gait_terrain"] == "incline@10"
    asked.clear()  # resumable: every pair read back from its file
    assert cross_mod.cross_evaluate(cells, st, tmp_path) == recs and asked == []


def test_study_chooses_the_gait_space_per_formation_and_checks_the_search_settings():
    from modrob_drake.study.settings import space_for

    assert space_for("caterpillar-9") == "shape" and space_for("snake-9") == "shape"
    assert space_for("quadruped") == "per_joint"
    assert space_for("quadruped", "default") == "default"
    st = StudySettings(formations=("caterpillar-9",), terrains=("flat",))
    assert st.key()["space"] == "auto" and st.key()["fidelity"] == "halving"
    old = StudySettings(formations=("caterpillar-9",), terrains=("flat",), space="default",
                        fidelity="full", early_stop=False)
    assert not {"space", "fidelity", "early_stop"} & set(old.key())  # earlier cells resume
    for bad, match in ((dict(optimizer="nelder"), "--optimizer"),
                       (dict(fidelity="thirds"), "--fidelity"),
                       (dict(optimizer="powell"), "--fidelity halving"),
                       (dict(space="spline"), "--space"),
                       (dict(formations=("quadruped",), space="shape"), "--space shape")):
        with pytest.raises(ValueError, match=match):
            validate_settings(StudySettings(**{"terrains": ("flat",), **bad}))


def test_cross_candidates_are_the_gaits_that_cross_their_own_level():
    from modrob_drake.study.cross import cross_candidates

    cells = [_cell("caterpillar-9", "stairs_up@0.05", 1.0),
             _cell("caterpillar-9", "stairs_up@0.06", 0.0),       # fails its own level
             _cell("caterpillar-9", "stairs_up@0.08", 1.0),
             _cell("caterpillar-9", "stairs_up@0.10", 1.0, gait=1),
             _cell("caterpillar-9", "stairs_up@0.12", 1.0, gait=1),  # the same gait again
             _cell("caterpillar-9", "stairs_up@0.01", 0.0),       # (1;2): none crosses ...
             _cell("caterpillar-9", "stairs_up@0.02", 0.0, evaluations=0),  # ... carried
             _cell("snake-9", "stairs_up@0.05", 0.0, evaluations=0)]
    got = [(c.formation, c.terrain) for c in cross_candidates(cells)]
    assert got == [("caterpillar-9", "stairs_up@0.05"), ("caterpillar-9", "stairs_up@0.08"),
                   ("caterpillar-9", "stairs_up@0.10"), ("caterpillar-9", "stairs_up@0.01"),
                   ("snake-9", "stairs_up@0.05")]


def test_ladder_stop_measures_the_harder_levels_with_the_last_optimised_gait(tmp_path):
    st = StudySettings(formations=("caterpillar-9",),
                       terrains=("stairs_up@0.01", "stairs_up@0.02", "stairs_up@0.03"),
                       budget=2, instances=1, duration=2.0, cross_instances=0, ladder_stop=1)
    study(st, tmp_path, executor="serial", progress=False, record=False)
    cells = {t: json.loads((tmp_path / "cells" / f"caterpillar-9__{t}" / "cell.json")
                           .read_text()) for t in st.terrains}
    easy = cells["stairs_up@0.01"]
    assert easy["evaluations"] == 2 and not easy["can_cross"]  # 2 s: not across
    for t in ("stairs_up@0.02", "stairs_up@0.03"):
        c = cells[t]
        assert c["evaluations"] == 0 and c["warm_start"] == "stairs_up@0.01"
        assert c["parameters"] == easy["parameters"]
        assert c["note"].startswith("not optimised (the ladder stop: caterpillar-9 did not "
                                    "cross stairs_up@0.01")
        # measured on its own held-out instance, with the reason of a real run
        assert c["holdout_seeds"] == easy["holdout_seeds"]
        m = c["instances"][0]["measured"]
        assert m["feature_height"] == pytest.approx(float(t.split("@")[1]))
        assert not (tmp_path / "cells" / f"caterpillar-9__{t}" / "journal.jsonl").exists()
    assert json.loads((tmp_path / "study.json").read_text())["settings"]["ladder_stop"] == 1
    before = {p: p.stat().st_mtime_ns for p in tmp_path.glob("cells/*/cell.json")}
    study(st, tmp_path, executor="serial", progress=False, record=False, resume=True)
    assert {p: p.stat().st_mtime_ns for p in tmp_path.glob("cells/*/cell.json")} == before
    with pytest.raises(ValueError, match="--ladder-stop"):
        validate_settings(StudySettings(terrains=("flat",), ladder_stop=-1))


def test_rescore_in_a_pool_gives_the_serial_rows():
    from modrob_drake.study.cells import cell_scenario, rescore

    s = cell_scenario("caterpillar-9", "stairs_up@0.02", duration=1.0)
    seeds = [1000, 1001]
    assert rescore(s, seeds, workers=2) == rescore(s, seeds)


def test_cell_chains_split_ladders_and_formations_and_keep_each_ladder_in_order():
    from modrob_drake.study.run import cell_chains

    st = validate_settings(StudySettings(
        terrains=("stairs_up@0.02", "flat", "incline@10", "stairs_up@0.05", "incline@5")))
    first, chains = cell_chains(st)
    assert first == []
    assert chains == [[("flat", None)],
                      [("stairs_up@0.02", None), ("stairs_up@0.05", "stairs_up@0.02")],
                      [("incline@5", None), ("incline@10", "incline@5")]]
    warm = validate_settings(StudySettings(terrains=st.terrains, warm_start="stairs_up@0.02"))
    first, chains = cell_chains(warm)
    assert first == [("stairs_up@0.02", None)]
    assert [("stairs_up@0.05", "stairs_up@0.02")] in chains
    # every pair of cell_order is in exactly one chain, in cell_order's relative order
    flat = first + [p for c in chains for p in c]
    assert sorted(flat) == sorted(cell_order(warm))
    off = validate_settings(StudySettings(terrains=st.terrains, curriculum=False))
    assert all(len(c) == 1 for c in cell_chains(off)[1])


def _cells_without_wall(out):
    rows = {}
    for p in sorted(out.glob("cells/*/cell.json")):
        d = json.loads(p.read_text())
        d.pop("wall_s")
        rows[p.parent.name] = d
    return rows


def test_parallel_cells_give_the_numbers_of_one_at_a_time(tmp_path):
    """Two formations x two ladders (with the ladder stop) run as chains in 3 threads:
    every cell, the table and the policy are those of the one-at-a-time run."""
    st = StudySettings(formations=("caterpillar-9", "quadruped"),
                       terrains=("stairs_up@0.01", "stairs_up@0.02", "stairs_up@0.03",
                                 "incline@5", "incline@10"),
                       budget=2, instances=1, duration=1.0, cross_instances=1, ladder_stop=1)
    study(st, tmp_path / "one", executor="serial", progress=False, record=False)
    study(st, tmp_path / "par", executor="serial", progress=False, record=False,
          parallel_cells=3)
    one, par = _cells_without_wall(tmp_path / "one"), _cells_without_wall(tmp_path / "par")
    assert len(one) == 10 and one == par
    assert sum(c["evaluations"] == 0 for c in one.values()) >= 2  # the ladder stop acted
    for name in ("table.csv", "policy.yaml", "envelope.csv", "cross.csv"):
        assert (tmp_path / "one" / name).read_text() == (tmp_path / "par" / name).read_text()
    with pytest.raises(ValueError, match="--parallel-cells"):
        study(st, tmp_path / "bad", executor="serial", parallel_cells=0)


def test_a_failing_chain_stops_the_others_and_raises_its_error():
    import threading
    import time as _time

    from modrob_drake.cli_common import Cancelled, raise_if_signalled
    from modrob_drake.study.run import run_in_threads

    ended = []

    def chain(name, fail_after):
        try:
            t0 = _time.monotonic()
            while _time.monotonic() - t0 < 30:
                raise_if_signalled()  # what executors and re-scores call between rollouts
                if fail_after is not None and _time.monotonic() - t0 > fail_after:
                    raise ValueError(f"{name} failed")
                _time.sleep(0.01)
            ended.append((name, "ran to the end"))
        except Cancelled:
            ended.append((name, "cancelled"))
            raise

    with pytest.raises(ValueError, match="b failed"):
        run_in_threads(chain, [("a", None), ("b", 0.2), ("c", None), ("d", None)], 3)
    # a and c were running and stopped at their next check; d was dropped, or stopped
    # at once if b's thread had already taken it; none ran on to the end
    assert {("a", "cancelled"), ("c", "cancelled")} <= set(ended) \
        <= {("a", "cancelled"), ("c", "cancelled"), ("d", "cancelled")}
    assert not any(t.name.startswith("modrob-study") for t in threading.enumerate())
    raise_if_signalled()  # the stop request is cleared afterwards


def test_parallel_cells_on_ray_share_one_ray_instance_and_give_the_serial_cells(tmp_path):
    """Two chains on local Ray (started once by the study for K x W actors, shut down
    at the end): the cells of the serial one-at-a-time run."""
    import ray

    st = StudySettings(formations=("caterpillar-6", "quadruped"), terrains=("flat",),
                       budget=2, instances=1, duration=0.5, cross_instances=0)
    study(st, tmp_path / "one", executor="serial", progress=False, record=False)
    study(st, tmp_path / "ray", executor="ray", workers=1, parallel_cells=2, progress=False,
          record=False)
    assert not ray.is_initialized()
    assert _cells_without_wall(tmp_path / "one") == _cells_without_wall(tmp_path / "ray")
    for f in st.formations:
        j = f"cells/{f}__flat/journal.jsonl"
        assert (tmp_path / "one" / j).read_text() == (tmp_path / "ray" / j).read_text()


def test_choose_start_prefers_crossing_then_valid_then_lower_val():
    from modrob_drake.study.cells import choose_start

    def rows(*items):
        return [{"success": s, "valid": v, "val": val} for s, v, val in items]

    crossing, stuck = rows((True, True, 60.0)), rows((False, True, 40.0))
    assert choose_start(stuck, crossing) == "preset"  # crosses: wins over a lower Val
    assert choose_start(crossing, stuck) == "warm"
    assert choose_start(rows((False, False, 30.0)), rows((False, True, 50.0))) == "preset"
    assert choose_start(rows((False, True, 50.0)), rows((False, True, 49.0))) == "preset"
    assert choose_start(rows((False, True, 49.0)), rows((False, True, 49.0))) == "warm"  # tie
    two = rows((True, True, 50.0), (False, True, 90.0))
    assert choose_start(two, rows((True, True, 55.0), (True, True, 56.0))) == "preset"


def _violent_start(out):
    """A finished flat cell of the caterpillar-6 whose best gait thrashes (amplitude 1.2
    rad, frequency 2.0 Hz against the preset's 1.0: on the stairs' training course in 2 s
    it flips, invalid, Val 149 against the preset's 50): a warm start the preset beats."""
    flat_dir = out / "cells" / "caterpillar-6__flat"
    s = load_scenario(flat_dir / "best.yaml")
    s.controller.amplitude = [1.2]
    s.controller.frequency = 2.0
    from modrob_drake.controllers import parameter_vector
    from modrob_drake.formation import from_name
    from modrob_drake.scenario import dump_scenario

    (flat_dir / "best.yaml").write_text(dump_scenario(s, name="caterpillar-6__flat"))
    cell = json.loads((flat_dir / "cell.json").read_text())
    cell["parameters"] = list(parameter_vector(s.controller, from_name("caterpillar-6").num_joints))
    (flat_dir / "cell.json").write_text(json.dumps(cell))


@pytest.mark.parametrize("preset_start", [True, False])
def test_preset_start_starts_a_warm_cell_from_the_better_gait(tmp_path, preset_start):
    """A warm-started cell whose other cell's gait thrashes starts from the preset gait
    (the default study's caterpillar-9 at 8 cm stairs lost a crossing gait that way);
    with --no-preset-start it starts from the given gait."""
    kw = dict(formations=("caterpillar-6",), budget=2, instances=1, duration=2.0,
              cross_instances=0, preset_start=preset_start)
    study(StudySettings(terrains=("flat",), **kw), tmp_path, executor="serial",
          progress=False, record=False)
    _violent_start(tmp_path)
    study(StudySettings(terrains=("stairs_up_small", "flat"), warm_start="flat", **kw), tmp_path,
          executor="serial", progress=False, record=False, resume=True)
    stairs_dir = tmp_path / "cells" / "caterpillar-6__stairs_up_small"
    stairs = json.loads((stairs_dir / "cell.json").read_text())
    assert stairs["warm_start"] == "flat"
    lines = (stairs_dir / "journal.jsonl").read_text().splitlines()
    space = json.loads(lines[0])["config"]["space"]
    centre = dict(zip(space["names"], space["preset"]))
    first = json.loads(lines[1])["parameters"]
    preset = preset_gait("caterpillar-6").controller
    if preset_start:
        assert stairs["note"].startswith("started from the preset gait, not the gait of flat "
                                         "(on the training course: Val ")
        assert centre["frequency"] == pytest.approx(preset.frequency) != 2.0
        assert first["frequency"] == pytest.approx(preset.frequency)
        assert math.isfinite(stairs["start_train_val"])
        assert "preset_start" in json.loads((tmp_path / "study.json").read_text())["settings"]
    else:
        assert not stairs["note"].startswith("started from")
        assert centre["frequency"] == pytest.approx(2.0) == first["frequency"]
        assert "preset_start" not in json.loads((tmp_path / "study.json").read_text())["settings"]


def test_success_interval_is_the_wilson_interval():
    from modrob_drake.study.envelope import success_interval

    z2 = 1.959963984540054 ** 2
    lo, hi = success_interval(3, 3)
    assert lo == pytest.approx(3 / (3 + z2)) and hi == pytest.approx(1.0)  # k = n: n/(n+z²)
    lo, hi = success_interval(8, 10)
    assert 0.49 < lo < 0.8 < hi < 0.95
    assert success_interval(0, 0) is None


@pytest.mark.parametrize("validation", [2, 0])
def test_validation_keeps_the_start_gait_where_the_searchs_best_does_worse(
        tmp_path, monkeypatch, validation):
    """A search whose best gait loses to its start gait on the validation courses (here:
    the real search, its best replaced by a thrashing gait, as a search can overfit its
    one training course) leaves the cell with the start gait: best.yaml, cell.json and
    the note say so, and the table re-scores that gait. With --validation-instances 0
    the search's best is kept, as studies made before the option did."""
    import dataclasses

    import modrob_drake.optimize as opt
    from modrob_drake.controllers import parameter_vector
    from modrob_drake.formation import from_name
    from modrob_drake.scenario import dump_scenario
    from modrob_drake.study.cells import validation_seeds

    real = opt.optimize

    def overfit(scenario, settings=None, **kw):
        r = real(scenario, settings, **kw)
        bad = load_scenario(Path(settings.out) / "best.yaml")
        bad.controller.amplitude, bad.controller.frequency = [1.2], 2.0
        (Path(settings.out) / "best.yaml").write_text(dump_scenario(bad, name="x"))
        return dataclasses.replace(r, best_scenario=bad, best_index=1, best_objective=1.0)

    monkeypatch.setattr(opt, "optimize", overfit)
    st = StudySettings(formations=("caterpillar-6",), terrains=("stairs_up_small",), budget=2,
                       instances=1, duration=2.0, cross_instances=0,
                       validation_instances=validation)
    assert validation_seeds(st) == [3000 + j for j in range(validation)]
    study(st, tmp_path, executor="serial", progress=False, record=False)
    cell_dir = tmp_path / "cells" / "caterpillar-6__stairs_up_small"
    cell = json.loads((cell_dir / "cell.json").read_text())
    kept = load_scenario(cell_dir / "best.yaml").controller
    n = from_name("caterpillar-6").num_joints
    assert cell["parameters"] == pytest.approx(list(parameter_vector(kept, n)))
    settings = json.loads((tmp_path / "study.json").read_text())["settings"]
    if validation:
        assert kept.frequency == pytest.approx(preset_gait("caterpillar-6").controller.frequency)
        assert cell["note"].startswith("kept the preset gait, the search's start: on 2 "
                                       "validation courses Val ")
        assert cell["train_val"] == pytest.approx(cell["start_train_val"])
        assert settings["validation_instances"] == 2
    else:
        assert kept.frequency == pytest.approx(2.0)
        assert not cell["note"].startswith("kept")
        assert "validation_instances" not in settings
