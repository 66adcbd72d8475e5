"""Difficulty ladders (issue 14 §1): levels, their Table 4 groups, margins, `@` lookup."""

import json
import math

import numpy as np
import pytest

from modrob_drake import scenario as sc
from modrob_drake.cli import main
from modrob_drake.terrain import preset
from modrob_drake.terrain.classes import TABLE4
from modrob_drake.terrain.ladders import LADDERS, ladder_course, ladder_levels, level_name


def _feature_group(course):
    """The course's group as the generators labelled its patches: the largest V wins."""
    groups = [tuple(p["group"]) for p in course.sidecar()["patches"]]
    assert all(g is not None for g in groups)
    return max(groups, key=lambda g: (g[1], g[0]))


@pytest.mark.parametrize("name", list(LADDERS))
def test_every_level_is_labelled_as_its_generated_course(name):
    levels = ladder_levels(name)
    assert [lv.level for lv in levels] == sorted(lv.level for lv in levels)
    assert len(levels) >= 3
    for lv in levels:
        course = preset(lv.preset, seed=2)
        patches = course.sidecar()["patches"]
        # The group the generator derived from the built course's parameters ...
        assert _feature_group(course) == lv.group, lv
        # ... is one report Table 4 allows for the patch's surface type.
        for p in patches:
            assert tuple(p["group"]) in TABLE4[p["surface_type"]]


def test_levels_have_the_geometry_their_size_names():
    for lv in ladder_levels("stairs_up"):
        top = preset(lv.preset).patches[-1].bounds[1, 2]
        assert top == pytest.approx(4 * lv.level, abs=1e-9)  # 4 steps onto the landing
    for lv in ladder_levels("arc_hump"):
        assert preset(lv.preset).patches[0].bounds[1, 2] == pytest.approx(lv.level, rel=1e-3)
    for lv in ladder_levels("incline"):
        ramp = preset(lv.preset).patches[0].bounds
        rise = ramp[1, 2] - ramp[0, 2]
        run = ramp[1, 0] - ramp[0, 0]
        assert math.degrees(math.atan2(rise, run)) == pytest.approx(lv.level, abs=0.05)
    for lv in ladder_levels("rough"):
        z = preset(lv.preset, seed=1).patches[0].bounds[1, 2]
        assert 0.5 * lv.level < z <= lv.level + 1e-9  # peaks reach about H, never above


def test_small_and_large_presets_are_ladder_levels():
    for level, name in (("stairs_up@0.06", "stairs_up_large"), ("stairs_up@0.02",
                        "stairs_up_small"), ("stairs_down@0.06", "stairs_down"),
                        ("arc_hump@0.06", "arc_hump_large"), ("incline@10", "incline_10"),
                        ("rough@0.02", "rough_small")):
        assert preset(level, seed=0).sidecar() == preset(name, seed=0).sidecar(), level


@pytest.mark.parametrize("name", list(LADDERS))
def test_instances_of_a_level_differ_but_keep_its_size_and_group(name):
    """Held-out instances (seed >= 1) are other courses of the same level: the feature
    starts elsewhere, μ and the stairs' treads or the arc's length change; the size and
    group do not."""
    from modrob_drake.terrain.ladders import NOMINAL, instance_variation

    assert instance_variation(0) == NOMINAL
    lv = ladder_levels(name)[-2]
    nominal = preset(lv.preset, seed=0)
    tops, starts, mus = set(), set(), set()
    for seed in (1, 2, 1000, 1001, 2000):
        v = instance_variation(seed)
        assert abs(v.shift) <= 0.15 and 0.17 <= v.tread <= 0.23 and 0.7 <= v.mu <= 0.9
        assert 0.85 <= v.landing <= 1.15 and 0.45 <= v.arc_b <= 0.55
        course = preset(lv.preset, seed=seed)
        assert course.sidecar() != nominal.sidecar()
        assert _feature_group(course) == lv.group
        assert course.mu == pytest.approx(v.mu)
        starts.add(round(float(course.patches[0].bounds[0, 0]), 6))
        mus.add(course.mu)
        tops.add(round(float(max(p.bounds[1, 2] for p in course.patches)), 9))
        assert preset(lv.preset, seed=seed).sidecar() == course.sidecar()  # seeded
    assert len(mus) == 5
    if name != "stairs_down":  # it starts on its top landing at x = 0
        assert len(starts) == 5
    if name in ("stairs_up", "stairs_down", "arc_hump", "incline"):
        assert tops == {round(float(max(p.bounds[1, 2] for p in nominal.patches)), 9)}


@pytest.mark.parametrize("name, why", [
    ("stairs_up@0.04", "margin"), ("stairs_up@0.005", "margin"), ("rough@0.035", "margin"),
    ("arc_hump@0.045", "margin"), ("incline@3", "margin"), ("incline@35", "margin"),
    ("stairs_up@-0.02", "positive"), ("stairs_up@high", "positive"), ("stairs@0.02", "ladder"),
])
def test_levels_in_the_margins_or_malformed_are_rejected(name, why):
    with pytest.raises(ValueError, match=why):
        preset(name)
    with pytest.raises(ValueError, match=why):
        ladder_course(name)
    with pytest.raises(ValueError, match="terrain.preset"):
        sc.load_scenario(data=f"s:\n  terrain: {{preset: '{name}'}}\n")


def test_a_level_has_one_cache_entry_whatever_its_spelling(tmp_path):
    from modrob_drake.terrain import generate_cached

    a = generate_cached("stairs_up@0.08", {"seed": 0}, tmp_path)
    assert generate_cached("stairs_up@0.080", {"seed": 0}, tmp_path) == a
    assert generate_cached("stairs_up@0.1", {"seed": 0}, tmp_path) != a


def test_no_listed_level_lies_in_a_margin():
    for name, ladder in LADDERS.items():
        for v in ladder.levels:
            assert level_name(name, v).startswith(name + "@")
            ladder.group(v)  # raises in a margin


def test_terrain_list_shows_the_ladders(capsys):
    assert main(["terrain", "--list"]) == 0
    out = capsys.readouterr().out
    for name in LADDERS:
        line = next(x for x in out.splitlines() if x.startswith(name + " ["))
        for lv in ladder_levels(name):
            assert f"{LADDERS[name].format_level(lv.level)} ({lv.group[0]};{lv.group[1]})" in line


def test_terrain_command_rejects_a_margin_level(tmp_path, capsys):
    assert main(["terrain", "stairs_up@0.04", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("modrob: error: ") and "margin" in err and len(err.splitlines()) == 1
    assert main(["terrain", "stairs_up@0.08", "--out", str(tmp_path / "t")]) == 0
    data = json.loads((tmp_path / "t" / "course.json").read_text())
    assert [p["group"] for p in data["patches"]] == [[1, 3]]


def test_a_ladder_level_runs_in_a_scenario(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(f"s:\n  formation: {{preset: caterpillar-6}}\n"
                    f"  terrain: {{preset: 'stairs_up@0.08', cache_dir: '{tmp_path / 'c'}'}}\n"
                    f"  duration: 5.0\n")
    out = tmp_path / "out"
    assert main(["run", str(path), "--duration", "0.3", "--no-recording", "--quiet",
                 "--out", str(out)]) == 0
    score = json.loads((out / "score.json").read_text())
    assert score["sim_time"] == pytest.approx(0.3)
    (cached,) = [p for p in (tmp_path / "c").iterdir() if (p / "course.json").is_file()]
    sidecar = json.loads((cached / "course.json").read_text())
    assert sidecar["patches"][0]["params"]["step_height"] == 0.08
    # The route is the course's: it ends on the landing, 4 steps of 8 cm up.
    route = np.array(sidecar["route"])
    assert route[-1, 2] == pytest.approx(0.32)


def test_an_instances_friction_reaches_the_plant(tmp_path):
    """The instance's μ is what Drake's terrain geometries carry (not the text of a
    numpy scalar, which SDFormat rejects, leaving the default friction)."""
    from pydrake.geometry import SceneGraph
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from modrob_drake.terrain.ladders import instance_variation

    v = instance_variation(1001)
    course = preset("stairs_up@0.05", seed=1001)
    assert type(course.mu) is float and course.mu == v.mu
    course.write(tmp_path / "c")
    (sdf,) = (tmp_path / "c").rglob("*.sdf")
    plant = MultibodyPlant(0.004)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    Parser(plant).AddModels(str(sdf))
    inspector = scene_graph.model_inspector()
    frictions = set()
    plant.Finalize()
    for gid in inspector.GetAllGeometryIds():
        props = inspector.GetProximityProperties(gid)
        if props is None:
            continue
        f = props.GetProperty("material", "coulomb_friction")
        frictions |= {f.static_friction(), f.dynamic_friction()}
    assert frictions == {v.mu}


@pytest.mark.parametrize("seed", [0, 1001, 1003])
def test_a_course_spec_with_end_on_top_writes_out_a_stairs_level_instance(seed):
    """``end_on_top`` lets a spec file hold exactly a climbing level's course (the route
    ending TOP_MARGIN before the top's end), so one instance parameter can be varied
    (bench/instance_sweep.py); a preset brings its own route, so the key is refused there."""
    import importlib.util
    from pathlib import Path

    from modrob_drake.terrain import ladders
    from modrob_drake.terrain.layout import TOP_MARGIN
    from modrob_drake.terrain.spec import course_from_spec

    spec = importlib.util.spec_from_file_location(
        "bench_instance_sweep", Path(__file__).resolve().parents[1] / "bench" /
        "instance_sweep.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    v = ladders.instance_variation(seed)
    for name, h in (("stairs_up", 0.08), ("stairs_down", 0.06)):
        built = course_from_spec(bench.level_spec(name, h, v))
        assert built.sidecar() == preset(f"{name}@{h}", seed=seed).sidecar()
    up = bench.level_spec("stairs_up", 0.08, v)
    whole = course_from_spec({**up, "end_on_top": False})
    assert whole.route_x is None  # the course's whole length
    top_end = float(whole.patches[-1].bounds[1, 0])
    assert course_from_spec(up).route_x == pytest.approx((0.0, top_end - TOP_MARGIN))
    with pytest.raises(ValueError, match="end_on_top"):
        course_from_spec({"preset": "flat", "end_on_top": True})
    with pytest.raises(ValueError, match="end_on_top"):
        course_from_spec({**up, "end_on_top": "yes"})


def test_instance_sweep_runs_the_nominal_course_and_each_varied_copy(tmp_path, capsys):
    """bench/instance_sweep.py: one row per case, the nominal first, every case its own
    course (the varied friction reaches the result: a different Val), the JSON written."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "bench_instance_sweep", Path(__file__).resolve().parents[1] / "bench" /
        "instance_sweep.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "sweep.json"
    assert bench.main(["--formation", "caterpillar-6", "--terrain", "stairs_up@0.01",
                       "--vary", "mu=0.3,0.9", "--duration", "2", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert [(r["param"], r["value"]) for r in report["cases"]] == [
        ("nominal", None), ("mu", 0.3), ("mu", 0.9)]
    vals = [r["val"] for r in report["cases"]]
    assert all(v is not None and math.isfinite(v) for v in vals)
    assert len(set(vals)) == 3  # three different courses
    assert report["crossed"]["mu"].endswith("of 2")
    assert json.loads(capsys.readouterr().out) == report
