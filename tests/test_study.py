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
                       duration=0.6, cross_scope="all")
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
    # The cross-evaluation ran every gait of a formation on every terrain, and the
    # policy has one entry per (formation, group): one of that formation's gaits.
    cross = list(csv.DictReader((out / "cross.csv").open()))
    assert len(cross) == len(st.formations) * len(st.terrains) ** 2
    assert len(list((out / "cross").glob("*.json"))) == len(cross)
    assert sorted({(e.formation, e.group) for e in policy.entries}) == \
        sorted((f, terrain_group(t)) for f in st.formations for t in st.terrains)
    for f in st.formations:
        for t in st.terrains:
            assert policy.best(terrain_group(t), f) is not None
    for e in (policy.best(terrain_group(t), f) for f in st.formations for t in st.terrains):
        cell = json.loads((out / "cells" / f"{e.formation}__{e.terrain}" / "cell.json").read_text())
        assert list(e.parameters) == pytest.approx(cell["parameters"])
        chosen = [r for r in cross if r["formation"] == e.formation
                  and r["chosen_for_group"] == "True" and r["group"] == "(%d;%d)" % e.group]
        assert {r["gait_terrain"] for r in chosen} == {e.terrain}
    for t in st.terrains:
        assert summary["best"][t] in st.formations
        assert (out / "recordings" / f"{t}.html").is_file()
    assert "stairs_up_small (1;2)" in (out / "table.md").read_text()


def test_cell_json_round_trips_through_the_cell_dataclass(tiny_study):
    """cell.json is a Cell's to_dict, key for key and in order; from_dict refuses other data."""
    from modrob_drake.study import Cell
    from modrob_drake.study.cells import CELL_KEYS

    _, out, _ = tiny_study
    paths = sorted(out.glob("cells/*/cell.json"))
    assert len(paths) == 4
    for path in paths:
        text = path.read_text()
        data = json.loads(text)
        assert tuple(data) == CELL_KEYS
        cell = Cell.from_dict(data, str(path))
        assert cell.group == tuple(data["group"]) and cell.terrain in path.parent.name
        assert cell.to_dict() == data
        assert json.dumps(cell.to_dict(), indent=2) + "\n" == text
    with pytest.raises(ValueError, match="bad.json: not a study cell"):
        Cell.from_dict({**data, "extra": 1}, "bad.json")


def test_study_resume_skips_finished_cells(tiny_study, capsys):
    st, out, _ = tiny_study
    before = {p: p.stat().st_mtime_ns for p in out.glob("cells/*/cell.json")}
    study(st, out, executor="serial", progress=False, record=False, resume=True)
    after = {p: p.stat().st_mtime_ns for p in out.glob("cells/*/cell.json")}
    assert before == after


def test_existing_cell_is_reused_only_for_its_own_settings(tiny_study, tmp_path):
    """A finished cell is reused for the same settings and warm start; other settings or a
    broken cell.json are refused (a resumed optimised cell may be redone)."""
    import dataclasses
    import shutil

    from modrob_drake.study.cells import _existing_cell

    st, out, _ = tiny_study
    src = out / "cells" / "quadruped__flat"
    d = tmp_path / "quadruped__flat"
    shutil.copytree(src, d)
    cell = _existing_cell(d, st, None)
    assert cell is not None and cell.to_dict() == json.loads((d / "cell.json").read_text())
    other = dataclasses.replace(st, budget=st.budget + 1)
    with pytest.raises(ValueError, match="exists for other settings"):
        _existing_cell(d, other, None)
    assert _existing_cell(d, other, None, may_redo=True) is None
    with pytest.raises(ValueError, match="exists for other settings"):
        _existing_cell(d, st, "stairs_up_small")  # another warm start
    with pytest.raises(ValueError, match="exists for other settings"):
        _existing_cell(d, st, None, carried=True)  # an optimised cell is not a carried one
    (d / "cell.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a valid study cell .*; use another --out"):
        _existing_cell(d, st, None)
    assert _existing_cell(tmp_path / "none", st, None) is None


@pytest.mark.parametrize("st", [
    StudySettings(),
    StudySettings(formations=("caterpillar-6", "quadruped"), terrains=("flat", "stairs_up"),
                  budget=7, instances=2, duration=0.6, cross_scope="all", seed=3,
                  cross_instances=0, optimizer="powell", space="default", fidelity="full",
                  ladder_stop=0, curriculum=False, early_stop=False, train_instances=2,
                  warm_start="flat"),
    StudySettings(terrains=("incline@20", "stairs_down@all"), duration=12.5, cross_instances=4),
    StudySettings(train_instances=2, warm_sigma0=0.08),
    StudySettings(preset_start=False, ladder_stop=0),
])
def test_study_command_args_give_the_settings_back(st):
    """The command a policy header names makes the same study (settings and cell key)."""
    import dataclasses

    from modrob_drake.cli import make_parser
    from modrob_drake.study.cli import settings_from_args
    from modrob_drake.study.settings import validate_settings

    args = make_parser().parse_args(["study", *st.command_args(), "--out", "x"])
    back = settings_from_args(args)
    assert validate_settings(back) == validate_settings(st)
    assert back.key() == st.key()
    assert dataclasses.asdict(validate_settings(back)) == dataclasses.asdict(validate_settings(st))
    # A study folder's study.json gives the settings back too (but the cross-evaluation's).
    v = validate_settings(st)
    meta = json.loads(json.dumps(v.meta()))  # as read back from the file
    got = validate_settings(StudySettings.from_meta(meta))
    assert got.key() == v.key()
    assert dataclasses.replace(got, cross_instances=v.cross_instances,
                               cross_scope=v.cross_scope) == v


@pytest.mark.parametrize("st", [
    StudySettings(),
    StudySettings(budget=7, optimizer="cmaes", train_instances=2, seed=3, early_stop=False,
                  space="default", fidelity="full", warm_sigma0=0.1),
])
def test_cell_search_settings_follow_the_study_settings(st, tmp_path):
    """One place says how a study cell searches; the benches use it too."""
    from modrob_drake.study.cells import cell_search_settings
    from modrob_drake.study.settings import space_for

    for formation in ("quadruped", "snake-9"):
        o = cell_search_settings(formation, st, out=tmp_path, workers=2, label="x")
        assert (o.optimizer, o.budget, o.seed, o.instances, o.fidelity) == (
            st.optimizer, st.budget, st.seed, st.train_instances, st.fidelity)
        assert o.gait_space == space_for(formation, st.space)
        assert (o.early_stop is not None) == st.early_stop
        assert (o.objective, o.holdout_instances, o.record, o.out, o.workers) == (
            "val", 0, False, tmp_path, 2)
        assert o.sigma0 is None  # from the preset: the optimiser's own step
        warm = cell_search_settings(formation, st, out=None, warm=True)
        assert warm.sigma0 == st.warm_sigma0


def test_warm_sigma0_is_part_of_the_cell_key_only_when_set():
    from modrob_drake.study.settings import validate_settings

    assert "warm_sigma0" not in StudySettings().key()  # the running studies' cells stay valid
    assert StudySettings(warm_sigma0=0.08).key()["warm_sigma0"] == 0.08
    for bad in (0.0, 1.5, -1.0):
        with pytest.raises(ValueError, match="--warm-sigma0"):
            validate_settings(StudySettings(warm_sigma0=bad))


def test_preset_start_is_part_of_the_cell_key_and_old_studies_read_it_as_off():
    """A study made before preset_start (no key in its study.json) reads back with it
    off, and its command says so; the default study now records it."""
    assert StudySettings().key()["preset_start"] is True
    old = StudySettings(preset_start=False)
    assert "preset_start" not in old.key()
    back = StudySettings.from_meta(old.meta())
    assert back.preset_start is False and back.key() == old.key()
    assert "--no-preset-start" in back.command_args()
    assert "--no-preset-start" not in StudySettings().command_args()


def test_validation_instances_is_part_of_the_cell_key_and_old_studies_read_it_as_off():
    """A study made before the validation step (no key in its study.json) reads back with
    it off, and its command says so (``--validation-instances 0``); the option parses
    back and bad values are refused."""
    from modrob_drake.cli import make_parser
    from modrob_drake.study.cli import settings_from_args
    from modrob_drake.study.settings import validate_settings

    assert StudySettings().key()["validation_instances"] == 3
    old = StudySettings(validation_instances=0)
    assert "validation_instances" not in old.key()
    meta = old.meta()
    back = StudySettings.from_meta(meta)
    assert back.validation_instances == 0 and back.key() == old.key()
    args = back.command_args()
    assert args[args.index("--validation-instances") + 1] == "0"
    assert "--validation-instances" not in StudySettings().command_args()
    parsed = settings_from_args(make_parser().parse_args(["study", *args, "--out", "x"]))
    assert parsed.key() == old.key()
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="--validation-instances"):
            validate_settings(StudySettings(validation_instances=bad))


def test_a_study_of_other_settings_is_refused_naming_its_own_command(tmp_path):
    """Resuming a study made before preset_start with today's defaults is refused before
    any work, the message giving the command that resumes it."""
    old = StudySettings(formations=("caterpillar-6",), terrains=("flat",), budget=2,
                        instances=1, duration=0.6, preset_start=False)
    (tmp_path / "study.json").write_text(json.dumps(old.meta()))
    before = (tmp_path / "study.json").read_text()
    new = StudySettings(formations=("caterpillar-6",), terrains=("flat",), budget=2,
                        instances=1, duration=0.6)
    with pytest.raises(ValueError, match=r"preset_start differ.*modrob study .*--budget 2 .*"
                                         r"--no-preset-start"):
        study(new, tmp_path, resume=True, executor="serial", progress=False)
    assert (tmp_path / "study.json").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.json"]


def test_policy_header_names_the_command_and_reads_back(tiny_study):
    st, out, _ = tiny_study
    text = (out / "policy.yaml").read_text()
    head = [ln for ln in text.splitlines() if ln.startswith("#")]
    assert head and text.startswith("# Gait policy of a modrob study")
    cmd = next(ln for ln in head if ln.startswith("#   modrob study "))
    assert "--budget 2" in cmd and "--terrains flat,stairs_up_small" in cmd \
        and "--cross-scope all" in cmd and "--duration 0.6" in cmd
    assert "# Gait spaces searched (issue 14 §3): caterpillar-6 shape, quadruped per_joint." \
        in head
    assert GaitPolicy.load(out / "policy.yaml").to_yaml() == \
        "\n".join(ln for ln in text.splitlines() if not ln.startswith("#")) + "\n"


def test_study_outputs_appear_together(tmp_path, monkeypatch):
    """A study that fails while writing its outputs leaves none of them (its cells stay
    and a resume writes them all)."""
    from modrob_drake.study import run as run_mod
    from modrob_drake.study.run import STUDY_OUTPUTS

    st = StudySettings(formations=("caterpillar-6",), terrains=("flat",), budget=1,
                       instances=1, duration=0.4, cross_instances=0)
    out = tmp_path / "s"

    def broken(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(run_mod, "plot_envelope", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        study(st, out, executor="serial", progress=False, record=False)
    finals = [n for n in STUDY_OUTPUTS if "/" not in n and n != "study.json"]
    assert not [n for n in finals if (out / n).exists()]
    assert (out / "cells" / "caterpillar-6__flat" / "cell.json").is_file()
    assert not [p for p in out.iterdir() if p.name.startswith(".modrob-staging-")]
    monkeypatch.undo()
    study(st, out, executor="serial", progress=False, record=False, resume=True)
    assert all((out / n).is_file() for n in finals if not n.startswith("cross."))


def test_study_status_reads_a_study_folder(tiny_study, tmp_path, capsys):
    """--status counts done, started and missing cells from the folder, and writes nothing."""
    import shutil

    st, out, _ = tiny_study
    copy = tmp_path / "s"
    shutil.copytree(out, copy)
    (copy / "cells" / "quadruped__flat" / "cell.json").unlink()  # as if stopped mid-cell
    shutil.rmtree(copy / "cells" / "quadruped__stairs_up_small")  # not started
    (copy / "policy.yaml").unlink()
    before = sorted((p, p.stat().st_mtime_ns) for p in copy.rglob("*"))
    assert main(["study", "--status", "--out", str(copy)]) == 0
    text = capsys.readouterr().out
    assert sorted((p, p.stat().st_mtime_ns) for p in copy.rglob("*")) == before
    assert "2 of 4 cells done (2 optimised, 0 carried" in text and "1 started, 1 not started" in text
    journal = copy / "cells" / "quadruped__flat" / "journal.jsonl"
    n = sum('"kind":"evaluation"' in ln for ln in journal.read_text().splitlines())
    assert n >= 1 and f"| quadruped | flat | started | {n} of {st.budget} |" in text
    assert "| quadruped | stairs_up_small | pending | 0 |" in text
    cell = json.loads((copy / "cells" / "caterpillar-6__flat" / "cell.json").read_text())
    assert f"| caterpillar-6 | flat | optimised | {cell['evaluations']} | " \
        f"{cell['success']:.0%} | {cell['val_mean']:.1f} |" in text
    assert "outputs: table.csv, envelope.csv" in text  # policy.yaml gone
    from modrob_drake.study.status import finished_cells

    assert [(c.terrain, c.formation) for c in finished_cells(copy)] == \
        [("flat", "caterpillar-6"), ("stairs_up_small", "caterpillar-6")]
    assert finished_cells(copy)[0].to_dict() == cell
    assert main(["study", "--status", "--out", str(tmp_path / "none")]) == 2
    assert "no study here" in capsys.readouterr().err


def test_export_holds_the_results_and_resumes_to_the_same_study(tiny_study, tmp_path, capsys):
    """--export copies the results (no journals, no recordings) all together; the export is a
    study folder: --resume there reuses every exported cell and pair, and a cell missing
    from it is optimised afresh to the same cell."""
    import shutil

    from modrob_drake.study.export import export_study

    st, out, _ = tiny_study
    before = sorted((p, p.stat().st_mtime_ns) for p in out.rglob("*"))
    dest = tmp_path / "export"
    assert main(["study", "--export", str(dest), "--out", str(out)]) == 0
    assert "exported 4 finished cells, 0 started" in capsys.readouterr().out
    assert sorted((p, p.stat().st_mtime_ns) for p in out.rglob("*")) == before  # reads only
    names = {p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file()}
    assert not any(n.endswith("journal.jsonl") or n.startswith("recordings/") for n in names)
    assert (dest / "cells").is_dir() and (dest / "study.json").is_file()
    for d in out.glob("cells/*"):
        for name in ("cell.json", "best.yaml"):
            assert (dest / "cells" / d.name / name).read_bytes() == (d / name).read_bytes()
    pairs = sorted(p.name for p in (out / "cross").glob("*.json"))
    assert pairs and sorted(p.name for p in (dest / "cross").glob("*.json")) == pairs
    for name in ("study.json", "table.csv", "policy.yaml", "envelope.md"):
        assert (dest / name).read_bytes() == (out / name).read_bytes()
    note = (dest / "export.md").read_text()
    assert "4 of 4 cells done" in note and "--resume --out THIS_FOLDER" in note
    assert str(out.resolve().parent) not in note and f"`{out.resolve().name}`" in note
    cmd = note.split("\n\n    modrob study ", 1)[1].split(" --resume", 1)[0]
    from modrob_drake.cli import make_parser
    from modrob_drake.study.cli import settings_from_args

    back = settings_from_args(make_parser().parse_args(["study", *cmd.split(), "--out", "x"]))
    assert back.key() == st.key() and back.terrains == st.terrains

    # The export resumes (its note and no marker: as committed to git, which keeps no
    # .modrob-output.json): nothing is redone, the tables come out the same.
    (dest / ".modrob-output.json").unlink()
    stamps = {p: p.stat().st_mtime_ns for p in dest.glob("cells/*/cell.json")}
    study(st, dest, executor="serial", progress=False, record=False, resume=True)
    assert {p: p.stat().st_mtime_ns for p in dest.glob("cells/*/cell.json")} == stamps
    assert (dest / "table.csv").read_text() == (out / "table.csv").read_text()
    # A cell being optimised is exported as its journal, and the resume finishes it to the
    # same cell; a cell not exported at all runs afresh to the same cell too.
    stopped = tmp_path / "stopped"
    shutil.copytree(out, stopped)
    (stopped / "cells" / "quadruped__flat" / "cell.json").unlink()  # as if stopped mid-cell
    again = tmp_path / "again"
    got = export_study(stopped, again)
    assert (got["cells"], got["started"]) == (3, 1)
    assert (again / "cells" / "quadruped__flat" / "journal.jsonl").read_bytes() == \
        (out / "cells" / "quadruped__flat" / "journal.jsonl").read_bytes()
    shutil.rmtree(again / "cells" / "caterpillar-6__stairs_up_small")
    study(st, again, executor="serial", progress=False, record=False, resume=True)
    for name in ("quadruped__flat", "caterpillar-6__stairs_up_small"):
        redone = json.loads((again / "cells" / name / "cell.json").read_text())
        orig = json.loads((out / "cells" / name / "cell.json").read_text())
        assert {**redone, "wall_s": 0} == {**orig, "wall_s": 0}, name
    assert (again / "table.csv").read_text() == (out / "table.csv").read_text()

    # Refused: a folder that is not new, one inside the study, a folder with no study.
    for bad, msg in ((dest, "not an empty folder"), (out / "x", "outside the study"),
                     (tmp_path / "y", "no study here")):
        src = tmp_path if msg == "no study here" else out
        assert main(["study", "--export", str(bad), "--out", str(src)]) == 2
        assert msg in capsys.readouterr().err
    assert not (out / "x").exists() and not (tmp_path / "y").exists()
    # Refreshing an export as analyses/data/README.md says: `git rm -r` leaves the marker
    # (git ignores it), and a folder holding only the marker takes the new export.
    fresh = tmp_path / "fresh"
    export_study(out, fresh)
    for p in sorted(fresh.rglob("*"), reverse=True):
        if p.name != ".modrob-output.json":
            p.rmdir() if p.is_dir() else p.unlink()
    assert [p.name for p in fresh.iterdir()] == [".modrob-output.json"]
    assert export_study(out, fresh)["cells"] == 4
    assert (fresh / "table.csv").read_bytes() == (out / "table.csv").read_bytes()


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


def _cell(terrain, group, freq):
    from modrob_drake.study import Cell

    return Cell(formation="caterpillar-6", terrain=terrain, group=tuple(group),
                controller="IjspeertCpg", parameters=[freq] + [0.5] * 6 + [0.0] * 6 + [1.0],
                val_mean=10.0, success=1.0)


def _cross(gait, terrain, group, vals, successes):
    return {"formation": "caterpillar-6", "gait_terrain": gait, "terrain": terrain,
            "group": list(group), "val_mean": sum(vals) / len(vals),
            "instances": [{"val": v, "success": s} for v, s in zip(vals, successes)]}


def test_choose_gaits_picks_the_cross_best_gait_per_group():
    from modrob_drake.study import choose_gaits, make_policy

    cells = [_cell("flat", (1, 1), 1.2), _cell("rough_small", (1, 2), 1.0),
             _cell("stairs_up_small", (1, 2), 0.8), _cell("arc_hump_small", (2, 2), 0.7)]
    ok, bad = [True, True], [True, False]
    cross = [
        # (1,1): flat's own gait is best on flat.
        _cross("flat", "flat", (1, 1), [30, 30], ok),
        _cross("rough_small", "flat", (1, 1), [40, 40], ok),
        _cross("stairs_up_small", "flat", (1, 1), [35, 35], ok),
        _cross("arc_hump_small", "flat", (1, 1), [31, 31], ok),
        # (1,2) = rough_small and stairs_up_small: the flat gait is best over both
        # terrains (mean 40) although each terrain's own gait wins on its own.
        _cross("flat", "rough_small", (1, 2), [41, 41], ok),
        _cross("flat", "stairs_up_small", (1, 2), [39, 39], ok),
        _cross("rough_small", "rough_small", (1, 2), [40, 40], ok),
        _cross("rough_small", "stairs_up_small", (1, 2), [60, 60], ok),
        _cross("stairs_up_small", "rough_small", (1, 2), [50, 50], ok),
        _cross("stairs_up_small", "stairs_up_small", (1, 2), [38, 38], ok),
        # ... and the arc gait is lower still but crosses only half the instances.
        _cross("arc_hump_small", "rough_small", (1, 2), [20, 20], bad),
        _cross("arc_hump_small", "stairs_up_small", (1, 2), [20, 20], bad),
        # (2,2): nobody reaches 80 %: the lowest Val among all is taken.
        _cross("flat", "arc_hump_small", (2, 2), [25, 25], bad),
        _cross("rough_small", "arc_hump_small", (2, 2), [22, 22], bad),
        _cross("stairs_up_small", "arc_hump_small", (2, 2), [float("nan"), 23], bad),
        _cross("arc_hump_small", "arc_hump_small", (2, 2), [24, 24], bad),
    ]
    chosen = choose_gaits(cells, cross)
    assert chosen[("caterpillar-6", (1, 1))]["gait_terrain"] == "flat"
    c12 = chosen[("caterpillar-6", (1, 2))]
    assert c12["gait_terrain"] == "flat"
    assert c12["val"] == pytest.approx(40.0) and c12["success"] == 1.0
    assert c12["terrains"] == ["rough_small", "stairs_up_small"]
    assert c12["candidates"]["arc_hump_small"] == [pytest.approx(20.0), 0.5]
    assert chosen[("caterpillar-6", (2, 2))]["gait_terrain"] == "rough_small"
    policy = make_policy(cells, chosen)
    # Every gait with a finite Val as capable as the chosen one is listed per group
    # (4 + 3 + 3: the arc gait crosses neither (1,2) terrain), each with its
    # cross-evaluated score; the supervisor's lookup gives the cross-best gait.
    assert len(policy.entries) == 10
    assert not any(e.terrain == "arc_hump_small" and e.group == (1, 2) for e in policy.entries)
    e = policy.best((1, 2), "caterpillar-6")
    assert e.terrain == "flat" and e.parameters[0] == 1.2 and e.val == pytest.approx(40.0)
    assert policy.best((2, 2), "caterpillar-6").terrain == "rough_small"
    # Without the cross-evaluation the policy keeps each cell's own gait and score.
    own = make_policy(cells)
    assert [e.terrain for e in own.entries] == [c.terrain for c in cells]
    assert all(e.val == 10.0 and e.group == tuple(c.group) for e, c in zip(own.entries, cells))


def test_warm_start_cells_start_from_the_named_terrains_gait(tmp_path):
    """With warm_start, every other terrain's optimisation starts at that terrain's best gait."""
    kw = dict(formations=("caterpillar-6",), budget=2, instances=1, duration=0.6,
              cross_instances=0, preset_start=False)  # the warm start as given
    study(StudySettings(terrains=("flat",), **kw), tmp_path, executor="serial",
          progress=False, record=False)
    # Make the flat cell's best gait one the stairs cell could not start from by chance.
    flat_dir = tmp_path / "cells" / "caterpillar-6__flat"
    best = (flat_dir / "best.yaml").read_text()
    assert "    frequency: 1.0\n" in best and "    phase_lag: 1.0\n" in best
    (flat_dir / "best.yaml").write_text(best.replace("    frequency: 1.0\n", "    frequency: 1.3\n")
                                        .replace("    phase_lag: 1.0\n", "    phase_lag: 1.4\n"))
    cell = json.loads((flat_dir / "cell.json").read_text())
    cell["parameters"][0], cell["parameters"][-1] = 1.3, 1.4
    (flat_dir / "cell.json").write_text(json.dumps(cell))
    study(StudySettings(terrains=("stairs_up_small", "flat"), warm_start="flat", **kw), tmp_path,
          executor="serial", progress=False, record=False, resume=True)
    stairs_dir = tmp_path / "cells" / "caterpillar-6__stairs_up_small"
    stairs = json.loads((stairs_dir / "cell.json").read_text())
    assert json.loads((flat_dir / "cell.json").read_text())["warm_start"] is None
    assert stairs["warm_start"] == "flat"
    lines = (stairs_dir / "journal.jsonl").read_text().splitlines()
    header, first = json.loads(lines[0]), json.loads(lines[1])
    # The search space is centred on the flat cell's best gait, which is evaluated first.
    space = header["config"]["space"]
    centre = dict(zip(space["names"], space["preset"]))
    assert centre["frequency"] == pytest.approx(1.3) and centre["phase_lag"] == pytest.approx(1.4)
    assert first["parameters"]["frequency"] == pytest.approx(1.3)
    with pytest.raises(ValueError, match="--warm-start"):
        study(StudySettings(terrains=("flat",), warm_start="rough_small"), tmp_path / "bad")


def test_fixed_runs_on_one_diagram_are_the_fresh_builds_runs():
    """compare_adaptive's fixed gaits: one build re-run with each gait gives each fresh run."""
    import numpy as np

    from modrob_drake.study.adaptive import FixedRuns, run_fixed

    s = load_scenario("systems/caterpillar_flat.yaml")
    s.duration = 2.0
    other = np.r_[1.3, np.full(6, 0.4), np.zeros(6), 0.8]
    runs = FixedRuns(s)
    got = [runs.run(), runs.run(other), runs.run()]
    want = [run_fixed(s), run_fixed(s, other), run_fixed(s)]
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g.state, w.state)
        np.testing.assert_array_equal(g.com_p, w.com_p)
        assert g.score.val == w.score.val
    # The check can fail: the two gaits move differently.
    assert got[1].score.val != got[0].score.val
    with pytest.raises(ValueError, match="frequency"):
        runs.run(np.r_[-1.0, other[1:]])


def test_contact_cost_bench_times_the_cells_plant_by_kind_of_contact(tiny_study, tmp_path):
    """bench/contact_cost.py on a boxes-only course: every chunk is a point chunk, no mesh."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "bench" / "contact_cost.py"
    spec = importlib.util.spec_from_file_location("bench_contact_cost", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    _st, out, _summary = tiny_study
    out_json = tmp_path / "cost.json"
    assert bench.main([str(out), "caterpillar-6__stairs_up_small", "--duration", "0.4",
                       "--chunk", "0.1", "--json", str(out_json)]) == 0
    (row,) = json.loads(out_json.read_text())
    assert row["collision_mesh_triangles"] == 0
    assert row["point_chunks"]["chunks"] == 4 and row["mesh_chunks"]["chunks"] == 0
    assert row["point_chunks"]["cpu_s_per_sim_s_median"] > 0
    assert row["mesh_over_point"] is None
    with pytest.raises(SystemExit):
        bench.main([str(out), "no_such_cell"])
