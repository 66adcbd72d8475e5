"""Terrain in scenarios and on the command line (issue: terrain, §2–§4)."""

import json

import numpy as np
import pytest

from modrob_drake import scenario as sc
from modrob_drake.builder import build
from modrob_drake.cli import main
from modrob_drake.simulate import simulate
from modrob_drake.terrain import PRESETS


def _scenario(preset, tmp_path, duration=20.0, **extra):
    text = (f"s:\n  formation: {{preset: caterpillar-6}}\n"
            f"  terrain: {{preset: {preset}, cache_dir: '{tmp_path}'}}\n"
            f"  duration: {duration}\n")
    return sc.load_scenario(data=text)


def test_caterpillar_climbs_the_small_stairs(tmp_path):
    built = build(_scenario("stairs_up_small", tmp_path))
    result = simulate(built, 20.0, progress=False)
    # Four 2 cm steps: the CoM ends at least two steps higher than it started.
    assert result.com_p[-1, 2] - result.com_p[0, 2] > 0.04
    assert result.progress() > 1.2


def test_course_contact_mode_follows_the_terrain(tmp_path):
    from pydrake.geometry import Role

    rough = build(_scenario("rough_small", tmp_path))
    stairs = build(_scenario("stairs_up_small", tmp_path))
    assert "compliant_hydroelastic" not in stairs.formation.to_sdf()  # points on boxes
    inspector = rough.scene_graph.model_inspector()
    ids = inspector.GetAllGeometryIds(Role.kProximity)
    names = {g: inspector.GetName(g) for g in ids}
    boxes = [g for g, n in names.items() if n.endswith("_box")]
    spheres = [g for g, n in names.items() if "sphere" in n]
    plant = rough.plant
    course = plant.GetModelInstanceByName("course")

    def geoms(link):
        frame = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName(link, course).index())
        return list(inspector.GetGeometries(frame, Role.kProximity))

    (mesh,) = geoms("patch_00")
    ground = geoms("ground")[0]
    assert boxes and spheres
    # Compliant boxes meet only the non-convex mesh; corner spheres everything else.
    assert all(not inspector.CollisionFiltered(b, mesh) for b in boxes)
    assert all(inspector.CollisionFiltered(b, ground) for b in boxes)
    assert all(inspector.CollisionFiltered(s_, mesh) for s_ in spheres)
    assert all(not inspector.CollisionFiltered(s_, ground) for s_ in spheres)
    # The course brings its own ground: no second flat ground is added.
    assert not any(n == "ground" for n in names.values())


def test_route_is_the_course_route_and_labels_are_distinct(tmp_path):
    built = build(_scenario("mixed", tmp_path))
    sidecar = built.course_sidecar
    np.testing.assert_allclose(built.route_W, np.asarray(sidecar["route"]))
    labels = [p["label"] for p in sidecar["patches"]] + [sidecar["ground"]["label"]]
    assert len(set(labels)) == len(labels) == len(sidecar["patches"]) + 1


def test_terrain_cache_is_reused(tmp_path):
    build(_scenario("rough_small", tmp_path))
    first = sorted(p.name for p in tmp_path.iterdir())
    build(_scenario("rough_small", tmp_path))
    assert sorted(p.name for p in tmp_path.iterdir()) == first and len(first) == 1
    s2 = sc.load_scenario(data=f"s:\n  terrain: {{preset: rough_small, seed: 7, "
                               f"cache_dir: '{tmp_path}'}}\n")
    build(s2)
    assert len(list(tmp_path.iterdir())) == 2  # another seed, another course


def test_unknown_terrain_preset_is_an_error():
    with pytest.raises(ValueError, match="terrain.preset"):
        sc.load_scenario(data="s:\n  terrain: {preset: lava}\n")


def test_cli_terrain_list_write_preview(tmp_path, capsys):
    assert main(["terrain", "--list"]) == 0
    # The presets, one a line, then the difficulty ladders (test_terrain_ladders.py).
    assert capsys.readouterr().out.splitlines()[:len(PRESETS)] == list(PRESETS)
    out = tmp_path / "mixed"
    assert main(["terrain", "mixed", "--out", str(out), "--preview"]) == 0
    assert (out / "model.sdf").is_file() and (out / "preview.png").is_file()
    side = json.loads((out / "course.json").read_text())
    assert len(side["patches"]) == 4


def test_cli_terrain_from_a_spec_file(tmp_path):
    spec = tmp_path / "c.yaml"
    spec.write_text("patches:\n"
                    "  - {kind: stairs, direction: 1, width: 1.0, steps: 3, step_height: 0.06,"
                    " step_depth: 0.2}\n"
                    "  - {kind: arc, a: 0.1, b: 0.4, length: 1.0, cut: 0.08}\n"
                    "gap: 0.3\n")
    assert main(["terrain", str(spec), "--out", str(tmp_path / "o")]) == 0
    side = json.loads((tmp_path / "o" / "course.json").read_text())
    assert [p["surface_type"] for p in side["patches"]] == ["stairs", "arc"]


@pytest.mark.parametrize("spec,message", [
    ("patches: []\n", "non-empty"),
    ("patches:\n  - {kind: stairs, direction: 1, width: -1.0, steps: 3, step_height: 0.06,"
     " step_depth: 0.2}\n", "width"),
    ("patches:\n  - {kind: blob}\n", "kind"),
    ("preset: lava\n", "preset"),
])
def test_cli_terrain_bad_spec_writes_nothing(tmp_path, capsys, spec, message):
    f = tmp_path / "c.yaml"
    f.write_text(spec)
    out = tmp_path / "o"
    assert main(["terrain", str(f), "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_scenario_terrain_from_a_spec_file(tmp_path):
    spec = tmp_path / "course.yaml"
    spec.write_text("patches:\n"
                    "  - {kind: stairs, direction: 1, width: 1.0, steps: 2, step_height: 0.02,"
                    " step_depth: 0.2}\n"
                    "  - {kind: planar, normal: [0, 0, 1], p1: [0, 0.5, 0], p2: [0, -0.5, 0],"
                    " outline: [[1.0, 1.0], [0.0, 1.0]], height_amplitude: 0.02}\n")
    s = sc.load_scenario(data=f"s:\n  terrain: {{spec_file: '{spec}', cache_dir: '{tmp_path}/c'}}\n")
    built = build(s)
    assert [p["surface_type"] for p in built.course_sidecar["patches"]] == ["stairs", "horizontal"]
    with pytest.raises(ValueError, match="terrain.spec_file"):
        build(sc.load_scenario(data="s:\n  terrain: {spec_file: nowhere.yaml}\n"))
    with pytest.raises(ValueError, match="either"):
        sc.load_scenario(data=f"s:\n  terrain: {{spec_file: '{spec}', preset: flat}}\n")
