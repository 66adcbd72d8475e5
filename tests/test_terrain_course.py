"""Courses: SDFormat + meshes + sidecar that Drake loads; presets; cache; preview."""

import json
import math
import os
import threading

import numpy as np
import pytest

from modrob_drake.terrain import (PRESETS, Course, assign_render_labels, generate_cached,
                                  load_sidecar, planar_patch, preset, preview_png, stairs)

from pydrake.geometry import Role  # noqa: E402
from pydrake.multibody.parsing import Parser  # noqa: E402
from pydrake.multibody.plant import (AddMultibodyPlant,  # noqa: E402
                                     MultibodyPlantConfig)
from pydrake.systems.framework import DiagramBuilder  # noqa: E402


def load(sdf):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=0.002, discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback"), builder)
    Parser(plant).AddModels(str(sdf))
    return builder, plant, scene_graph


@pytest.mark.parametrize("name", PRESETS)
def test_preset_writes_a_model_drake_loads(name, tmp_path):
    course = preset(name)
    sdf = course.write(tmp_path / name)
    assert sdf.name == "model.sdf" and sdf.is_file()
    side = load_sidecar(sdf)
    builder, plant, scene_graph = load(sdf)
    plant.Finalize()
    labels = assign_render_labels(plant, scene_graph, side)
    inspector = scene_graph.model_inspector()
    instance = plant.GetModelInstanceByName("course")
    seen = {}
    for entry in [dict(side["ground"], visual_names=["ground_visual"],
                       collision_names=["ground_collision"])] + side["patches"]:
        body = plant.GetBodyByName(entry["link"], instance)
        frame = plant.GetBodyFrameIdOrThrow(body.index())
        vis = inspector.GetGeometries(frame, Role.kPerception)
        col = inspector.GetGeometries(frame, Role.kProximity)
        assert sorted(inspector.GetName(g).split("::")[-1] for g in vis) == \
            sorted(entry["visual_names"])
        assert sorted(inspector.GetName(g).split("::")[-1] for g in col) == \
            sorted(entry["collision_names"])
        for g in vis:
            label = inspector.GetPerceptionProperties(g).GetProperty("label", "id")
            seen.setdefault(entry["link"], set()).add(int(label))
        for g in col:   # every terrain collision is rigid hydroelastic with mu
            props = inspector.GetProximityProperties(g)
            assert props.HasProperty("hydroelastic", "compliance_type")
            friction = props.GetProperty("material", "coulomb_friction")
            assert friction.dynamic_friction() == pytest.approx(0.8)
    # One distinct label per patch (and the ground), as the sidecar says.
    assert all(len(v) == 1 for v in seen.values())
    flat = {link: next(iter(v)) for link, v in seen.items()}
    assert len(set(flat.values())) == len(flat) == len(side["patches"]) + 1
    assert labels == {v: k for k, v in flat.items()}
    for p in side["patches"]:
        assert flat[p["link"]] == p["label"]
    # The diagram builds and a context can be made after the relabelling.
    builder.Build().CreateDefaultContext()


def test_sidecar_matches_course(tmp_path):
    course = preset("mixed", seed=2)
    sdf = course.write(tmp_path / "c")
    side = json.loads((tmp_path / "c" / "course.json").read_text())
    assert side["model_name"] == "course" and side["sdf"] == "model.sdf"
    assert [tuple(p["group"]) for p in side["patches"]] == [p.group for p in course.patches]
    assert [p["surface_type"] for p in side["patches"]] == \
        ["horizontal", "arc", "stairs", "stairs"]
    assert np.allclose(side["route"], course.route)
    for p, entry in zip(course.patches, side["patches"]):
        assert np.allclose(entry["bounds"], p.bounds)
        assert entry["params"]["algorithm"] in (1, 2, 3)
        if p.mesh is not None:
            assert (sdf.parent / entry["mesh"]).is_file()
    # Colours differ per surface type in the visuals.
    text = sdf.read_text()
    assert text.count("<static>true</static>") == 1
    assert "<drake:rigid_hydroelastic/>" in text


def test_route_and_heights():
    up = preset("stairs_up_small")
    assert up.route[:, 2].max() == pytest.approx(4 * 0.02)
    assert up.height_at(1.0 + 2.5 * 0.2, 0.0)[0] == pytest.approx(2 * 0.02)
    assert up.height_at(0.5, 0.0)[0] == 0.0
    ramp = preset("incline_10")
    plateau = math.tan(math.radians(10.0))
    assert ramp.height_at(2.75, 0.3)[0] == pytest.approx(plateau, abs=1e-9)
    assert ramp.height_at(1.5, 0.0)[0] == pytest.approx(0.5 * plateau, abs=1e-9)
    assert np.all(np.diff(ramp.route[:, 0]) > 0)
    down = preset("stairs_down")
    assert down.route[0, 2] == pytest.approx(0.18) and down.route[-1, 2] == 0.0


def test_write_replaces_whole_folder(tmp_path):
    target = tmp_path / "course"
    preset("rough_small").write(target)
    assert (target / "meshes" / "patch_00.obj").is_file()
    preset("stairs_up_small").write(target)
    assert not (target / "meshes" / "patch_00.obj").exists()   # old files gone
    assert load_sidecar(target)["patches"][0]["surface_type"] == "stairs"
    assert sorted(os.listdir(tmp_path)) == ["course"]           # no temporaries left


def test_generate_cached_hits_misses_and_races(tmp_path):
    cache = tmp_path / "cache"
    a = generate_cached("rough_small", {"seed": 1}, cache)
    mtime = a.stat().st_mtime_ns
    assert generate_cached("rough_small", {"seed": 1}, cache) == a
    assert a.stat().st_mtime_ns == mtime
    b = generate_cached("rough_small", {"seed": 2}, cache)
    assert b != a and len(a.parent.name) == 16
    results, errors = [], []

    def worker():
        try:
            results.append(generate_cached("arc_hump_small", {"seed": 0}, cache))
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=worker) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(set(results)) == 1
    assert sorted(p.name for p in cache.iterdir() if p.name.startswith(".")) == []
    assert len(list(cache.iterdir())) == 3
    with pytest.raises(ValueError, match="spec_or_preset_name"):
        generate_cached("no_such_preset", {}, tmp_path / "other")
    with pytest.raises(ValueError, match="bogus"):
        generate_cached("flat", {"bogus": 1}, tmp_path / "other")
    assert not (tmp_path / "other").exists() or not any((tmp_path / "other").iterdir())


def test_generate_cached_with_a_callable(tmp_path):
    def make(step_height):
        return Course.along_x([stairs(1, 1.0, 3, step_height, 0.2)])

    path = generate_cached(make, {"step_height": 0.02}, tmp_path)
    assert load_sidecar(path)["patches"][0]["params"]["step_height"] == 0.02


def test_preview_png(tmp_path):
    out = preview_png(preset("mixed"), tmp_path / "mixed.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(os.listdir(tmp_path)) == ["mixed.png"]


def test_course_validation():
    p = planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(1, 1), (0, 1)])
    with pytest.raises(ValueError, match="mu"):
        Course([p], mu=-0.1)
    with pytest.raises(ValueError, match="gap"):
        Course.along_x([p, p], gap=[0.1, 0.2])
    with pytest.raises(ValueError, match="patches"):
        Course(["not a patch"])
    with pytest.raises(ValueError, match="name"):
        Course([p], name="bad name")
    with pytest.raises(ValueError, match="name"):
        preset("nope")
    placed = Course.along_x([p, p], start=0.5, gap=0.25)
    assert placed.patches[0].bounds[0, 0] == pytest.approx(0.5)
    assert placed.patches[1].bounds[0, 0] == pytest.approx(1.75)
    assert placed.patches[1].bounds[:, 1].sum() == pytest.approx(0.0)


def test_bad_course_writes_nothing(tmp_path):
    p = planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(1, 1), (0, 1)])
    course = Course([p])
    course.mu = float("nan")      # corrupt after validation: the writer must not leave files
    with pytest.raises(ValueError):
        course.write(tmp_path / "x")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["flat", "mixed"])
def test_label_image_shows_each_patch(name, tmp_path):
    """Rendered label image: the ground and every patch under its own label."""
    from pydrake.geometry import (ClippingRange, ColorRenderCamera, DepthRange,
                                  DepthRenderCamera, MakeRenderEngineVtk,
                                  RenderCameraCore, RenderEngineVtkParams, SceneGraph)
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.systems.sensors import CameraInfo, RgbdSensor

    sdf = preset(name).write(tmp_path / name)
    builder, plant, scene_graph = load(sdf)
    plant.Finalize()
    labels = assign_render_labels(plant, scene_graph, sdf)
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    core = RenderCameraCore("vtk", CameraInfo(320, 240, np.pi / 2), ClippingRange(0.05, 20),
                            RigidTransform())
    R = RotationMatrix.MakeZRotation(-np.pi / 2) @ RotationMatrix.MakeXRotation(-np.pi / 2 - 0.5)
    camera = builder.AddSystem(RgbdSensor(
        SceneGraph.world_frame_id(), RigidTransform(R, [0.5, 0.0, 0.6]),
        ColorRenderCamera(core), DepthRenderCamera(core, DepthRange(0.05, 19))))
    builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    image = camera.label_image_output_port().Eval(camera.GetMyContextFromRoot(context))
    seen = set(np.unique(image.data).tolist())
    assert set(labels) <= seen


@pytest.mark.parametrize("name", ["incline_10", "incline_20", "stairs_up_small", "stairs_up_large"])
def test_climbing_routes_end_on_top(name):
    """A climbing preset's route never goes down: it ends on the top, before its far edge."""
    from modrob_drake.terrain.presets import TOP_MARGIN

    course = preset(name)
    z = course.route[:, 2]
    assert np.diff(z).min() > -1e-9 and z[-1] > 0.07
    end = course.route[-1, 0]
    top = course.height_at(end, 0.0)[0]
    assert course.height_at(end + TOP_MARGIN - 0.05, 0.0)[0] == pytest.approx(top, abs=1e-9)
    assert course.height_at(end + TOP_MARGIN + 0.05, 0.0)[0] < top - 0.05


def test_small_stairs_down_are_group_1_2():
    from modrob_drake.study.run import terrain_group

    down = preset("stairs_down_small")
    assert down.route[0, 2] == pytest.approx(0.06) and down.route[-1, 2] == 0.0
    assert terrain_group("stairs_down_small") == (1, 2)


def test_mixed_large_descends_the_large_stairs_then_crosses_mixed():
    """mixed_large: (1,3) stairs from an 18 cm top landing, then mixed's small features."""
    course = preset("mixed_large", seed=3)
    groups = [tuple(p["group"]) for p in course.sidecar()["patches"]]
    assert groups == [(1, 3), (1, 2), (2, 2), (1, 2), (1, 2)]
    z = course.route[:, 2]
    assert z[0] == pytest.approx(0.18) and z[-1] == 0.0
    # Down 18 cm first, then up 6 cm and down again.
    assert course.height_at(0.5, 0.0)[0] == pytest.approx(0.18)
    assert course.height_at(1.7, 0.0)[0] == 0.0
    assert z.max() == pytest.approx(0.18) and np.ptp(z[course.route[:, 0] > 2.0]) > 0.05


def test_cache_verifies_its_files_and_regenerates_corrupted_ones(tmp_path):
    from modrob_drake.terrain.cache import verify_cached

    cache = tmp_path / "cache"
    sdf = generate_cached("rough_small", {"seed": 0}, cache)
    folder = sdf.parent
    mesh = folder / "meshes" / "patch_00.obj"
    good = mesh.read_bytes()
    assert verify_cached(folder)
    mesh.write_bytes(good[: len(good) // 2])        # truncated mesh
    assert not verify_cached(folder)
    assert generate_cached("rough_small", {"seed": 0}, cache) == sdf
    assert mesh.read_bytes() == good and verify_cached(folder)
    (folder / "course.json").write_text("{not json")  # unparsable sidecar
    assert generate_cached("rough_small", {"seed": 0}, cache) == sdf
    assert load_sidecar(folder)["patches"]
    (folder / "cache_key.json").write_text("garbage")
    generate_cached("rough_small", {"seed": 0}, cache)
    assert verify_cached(folder) and mesh.read_bytes() == good
    assert sorted(p.name for p in cache.iterdir()) == [folder.name]   # nothing left aside
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "course.json").write_text("")
    with pytest.raises(ValueError, match="course.json.*not a course sidecar"):
        load_sidecar(bad)


def test_a_changed_generator_does_not_reuse_the_old_cache_folder(tmp_path, monkeypatch):
    """The cache key holds the terrain package's code hash: a course cached by another
    version of the generators is not served for the same name and seed."""
    from modrob_drake.terrain import cache as cache_mod

    old = generate_cached("stairs_up@0.05", {"seed": 1001}, tmp_path)
    assert generate_cached("stairs_up@0.05", {"seed": 1001}, tmp_path) == old
    assert len(cache_mod.generator_code_hash()) == 16
    monkeypatch.setattr(cache_mod, "_CODE_HASH", "0123456789abcdef")  # another version
    new = generate_cached("stairs_up@0.05", {"seed": 1001}, tmp_path)
    assert new != old and old.is_file() and new.is_file()


def test_write_stops_on_a_signal_that_trimesh_swallows(tmp_path, monkeypatch):
    """A SIGTERM landing inside trimesh's OBJ writer (it catches ``BaseException`` around
    the normals) stops the write with ``Terminated``, and no OBJ without normals is kept:
    before, the command went on and Drake's parser failed on that file."""
    import os
    import signal

    import trimesh.util

    from modrob_drake.cli_common import Terminated, sigterm_raises

    real = trimesh.util.array_to_string
    calls = []

    def signalled(*args, **kwargs):  # the SIGTERM arrives while the normals are converted
        if kwargs.get("row_delim") == "\nvn " and not calls:
            calls.append(1)
            os.kill(os.getpid(), signal.SIGTERM)  # the handler raises inside trimesh's try
        return real(*args, **kwargs)

    monkeypatch.setattr(trimesh.util, "array_to_string", signalled)
    with sigterm_raises(), pytest.raises(Terminated):
        preset("rough_small").write(tmp_path / "c")
    assert calls
    for obj in (tmp_path / "c").rglob("*.obj"):  # whatever was kept is whole
        assert "\nvn " in obj.read_text()
