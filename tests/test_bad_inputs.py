"""The bad-input table (issue 12 §6): one row per input a user can get wrong.

Each CLI row runs ``modrob_drake.cli.main(argv)`` in-process and checks the
exit code (2 bad input, 1 failed simulation), that stderr is exactly one line
``modrob: error: ...`` holding the expected words (no traceback; argparse's own
refusals end with its usage line and ``modrob ...: error:``), and which files
must or must not exist afterwards (nothing lost: a user's file in the way is
still there, unchanged). Library rows call a public function with a bad
argument and expect a ``ValueError`` naming the field or file.

``{fx}`` in a row is a folder of shared inputs made once (a tiny dataset, a
3-evaluation optimisation, bad weights, bad scenario files); ``{tmp}`` the
row's own empty folder.
"""

from __future__ import annotations

import json
import pickle
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from modrob_drake.cli import main

ROOT = Path(__file__).resolve().parents[1]
CATERPILLAR = str(ROOT / "systems" / "caterpillar_flat.yaml")
THESIS = "my thesis, not modrob's"


class _Evil:
    """Pickles to code: a weights loader must refuse it (and never run it)."""

    def __reduce__(self):
        return (print, ("PWNED",))


def _scenario(path: Path, body: str) -> str:
    path.write_text("s:\n" + "".join(f"  {line}\n" for line in body.splitlines()))
    return str(path)


@pytest.fixture(scope="module")
def fx(tmp_path_factory) -> Path:
    import torch

    from modrob_drake.optimize.journal import record_line
    from modrob_drake.perception.dataset import make_dataset

    d = tmp_path_factory.mktemp("fx")
    s = {
        "freq": 'controller: !IjspeertCpg {frequency: "fast"}',
        "dup": "duration: 1.0\nduration: 2.0",
        "ts": "plant_config: {time_step: 0.5}",
        "ts_ctrl": "plant_config: {time_step: 0.008}\ncontroller: !IjspeertCpg {update_period: 0.005}",
        "contact": "plant_config: {contact_model: bogus}",
        "v0": "route: {target_speed: 0}",
        "big": "formation: {preset: caterpillar-1000}",
        "below": "formation: {preset: caterpillar-6, base_xyz: [0, 0, -1.0]}",
        "unknown": "wobble: 3",
        "preset": "formation: {preset: octopus-3}",
        "seed": "random_seed: 1.5",
        "terrain": "terrain: {preset: moon}",
        "amp": "controller: !IjspeertCpg {amplitude: [-0.5]}",
        "duration": "duration: -2",
        "points": "route: {points: [[0, 0]]}",
        "mu": "ground: {mu: -1}",
        "tspec": f"terrain: {{spec_file: {d / 'spec_seed.yaml'}}}",
        "far": (f"formation: {{preset: manipulator-3, base_xyz: [0, 0, 0.3]}}\n"
                f"controller: !LearnedIk {{model: {ROOT / 'models/ik/manipulator-3.pt'}, "
                "center: [5.0, 0, 0], radius: 0.03}\nroute: {target_speed: 0}"),
    }
    for name, body in s.items():
        _scenario(d / f"{name}.yaml", body)
    (d / "two.yaml").write_text("a: {duration: 1.0}\nb: {duration: 2.0}\n")
    (d / "syntax.yaml").write_text("s: [unclosed\n")
    (d / "bin.yaml").write_bytes(bytes(range(128, 256)) * 4)
    (d / "spec_seed.yaml").write_text(
        "seed: [1, 2]\npatches:\n  - {kind: arc, a: 0.1, b: 0.4, length: 1.0, cut: 0.08}\n")
    (d / "spec_kind.yaml").write_text("patches:\n  - {kind: volcano}\n")
    (d / "spec_a.yaml").write_text(
        "patches:\n  - {kind: arc, a: x, b: 0.4, length: 1.0, cut: 0.08}\n")
    (d / "FILE").write_text(THESIS)
    foreign = d / "foreign"
    foreign.mkdir()
    (foreign / "thesis.txt").write_text(THESIS)
    (d / "random.pt").write_bytes(np.random.default_rng(0).bytes(2000))
    with open(d / "pickled.pt", "wb") as fh:
        pickle.dump(_Evil(), fh)
    torch.save({"format": "modrob_drake.learned_ik/1", "state_dict": {}}, d / "nometa.pt")
    # a tiny dataset, and broken copies of it
    make_dataset(d / "ds", surfaces=3, seed=5, resolution=(64, 48), progress=False)
    for name in ("ds_npz", "ds_missing", "ds_manifest"):
        shutil.copytree(d / "ds", d / name)
    npz = d / "ds_npz" / "surface_00000.npz"
    npz.write_bytes(npz.read_bytes()[:100])
    (d / "ds_missing" / "surface_00001.npz").unlink()
    m = d / "ds_manifest" / "manifest.json"
    m.write_text(m.read_text()[:60])
    (d / "rules.json").write_text('{"horizontal_max_deg": 3')
    # a finished 3-evaluation optimisation, and journals spoiled in two ways
    assert main(["optimize", CATERPILLAR, "--budget", "3", "--executor", "serial",
                 "--duration", "0.2", "--holdout", "0", "--out", str(d / "opt"),
                 "--no-recording", "--quiet"]) == 0
    for name in ("opt_42", "opt_edit"):
        shutil.copytree(d / "opt", d / name)
    j = d / "opt_42" / "journal.jsonl"
    lines = j.read_text().splitlines()
    j.write_text("\n".join(lines[:2] + ["42"] + lines[3:]) + "\n")
    j = d / "opt_edit" / "journal.jsonl"
    lines = j.read_text().splitlines()
    rec = json.loads(lines[2])
    rec["objective"] = -99.0  # "best 99 m/s"
    lines[2] = json.dumps(rec, sort_keys=True, separators=(",", ":"))
    j.write_text("\n".join(lines) + "\n")
    assert record_line(json.loads(lines[1])) == lines[1]  # the untouched lines stay valid
    # a study folder of other settings
    (d / "study_other").mkdir()
    (d / "study_other" / "study.json").write_text(json.dumps(
        {"settings": {"budget": 99, "instances": 1, "train_instances": 1, "optimizer": "cmaes",
                      "duration": 1.0, "seed": 0}, "formations": ["caterpillar-6"],
         "terrains": ["flat"]}))
    return d


@dataclass
class Row:
    """One bad input: ``argv`` (with ``{fx}`` / ``{tmp}``), or ``setup(tmp)`` returning it."""

    id: str
    argv: list[str] | Callable[[Path, Path], list[str]]
    code: int
    words: str
    exists: tuple[str, ...] = ()
    absent: tuple[str, ...] = ()
    unchanged: tuple[str, ...] = field(default=())  # files whose bytes must not change
    new: bool = False  # not in the list: found while writing the table


def _run(s: str) -> list[str]:
    return ["run", s, "--duration", "0.2", "--no-recording", "--quiet", "--out", "{tmp}/o"]


def _foreign_dir(tmp: Path) -> Path:
    d = tmp / "d"
    d.mkdir()
    (d / "thesis.txt").write_text(THESIS)
    return d


def _with_foreign(argv: list[str]) -> Callable[[Path, Path], list[str]]:
    def setup(fx: Path, tmp: Path) -> list[str]:
        _foreign_dir(tmp)
        return argv
    return setup


def _score_json_folder(fx: Path, tmp: Path) -> list[str]:
    (tmp / "o" / "score.json").mkdir(parents=True)
    return _run(CATERPILLAR)


def _dot(fx: Path, tmp: Path) -> list[str]:
    import os

    d = _foreign_dir(tmp)
    os.chdir(d)
    return ["terrain", "flat", "--out", "."]


def _copy(src: str, argv: list[str]) -> Callable[[Path, Path], list[str]]:
    def setup(fx: Path, tmp: Path) -> list[str]:
        shutil.copytree(fx / src, tmp / src)
        return argv
    return setup


OPT = ["optimize", CATERPILLAR, "--executor", "serial", "--duration", "0.2", "--holdout", "0",
       "--no-recording", "--quiet"]
STUDY = ["study", "--formations", "caterpillar-6", "--terrains", "flat", "--budget", "1",
         "--instances", "1", "--duration", "1.0", "--executor", "serial", "--no-recording",
         "--quiet"]
EVAL = ["perception", "eval", "--quiet", "--json", "{tmp}/e.json"]
IK_EVAL = ["ik", "eval", "--formation", "manipulator-3", "--tuples", "10"]
DIR_THESIS = ("d/thesis.txt",)

ROWS = [
    # ------------------------------------------------------------ run: scenario files
    Row("run-missing-file", _run("{fx}/nope.yaml"), 2, "scenario file not found"),
    Row("run-name-without-file", ["run", "--name", "x"], 2, "--name needs a scenario FILE"),
    Row("run-duration-zero", ["run", "--duration", "0"], 2, "--duration must be positive"),
    Row("run-frequency-string", _run("{fx}/freq.yaml"), 2, "'controller.frequency'",
        absent=("o",)),
    Row("run-binary-file", _run("{fx}/bin.yaml"), 2, "bin.yaml: not a text"),
    Row("run-duplicate-key", _run("{fx}/dup.yaml"), 2, "duplicate key 's.duration'"),
    Row("run-syntax", _run("{fx}/syntax.yaml"), 2, "not valid YAML"),
    Row("run-two-scenarios", _run("{fx}/two.yaml"), 2, "choose one with --name"),
    Row("run-no-such-name", _run("{fx}/two.yaml") + ["--name", "c"], 2, "no scenario named 'c'",
        new=True),
    Row("run-unknown-key", _run("{fx}/unknown.yaml"), 2, "wobble"),
    Row("run-time-step", _run("{fx}/ts.yaml"), 2, "'plant_config.time_step'", absent=("o",)),
    Row("run-time-step-vs-control", _run("{fx}/ts_ctrl.yaml"), 2, "controller.update_period"),
    Row("run-contact-model", _run("{fx}/contact.yaml"), 2, "'plant_config.contact_model'"),
    Row("run-target-speed-zero", _run("{fx}/v0.yaml"), 2, "'route.target_speed'"),
    Row("run-1000-modules", _run("{fx}/big.yaml"), 2, "at most 64 modules"),
    Row("run-ik-unreachable", _run("{fx}/far.yaml"), 2, "unreachable"),
    Row("run-unknown-preset", _run("{fx}/preset.yaml"), 2, "'formation.preset'", new=True),
    Row("run-seed-float", _run("{fx}/seed.yaml"), 2, "'random_seed': must be an integer",
        new=True),
    Row("run-unknown-terrain", _run("{fx}/terrain.yaml"), 2, "'terrain.preset'", new=True),
    Row("run-negative-amplitude", _run("{fx}/amp.yaml"), 2, "'controller.amplitude'", new=True),
    Row("run-negative-duration-key", _run("{fx}/duration.yaml"), 2, "'duration'", new=True),
    Row("run-one-route-point", _run("{fx}/points.yaml"), 2, "'route.points'", new=True),
    Row("run-negative-mu", _run("{fx}/mu.yaml"), 2, "'ground.mu'", new=True),
    Row("run-spec-seed-list", _run("{fx}/tspec.yaml"), 2, "'seed': must be an integer"),
    # ------------------------------------------------------------ run: failed simulation
    Row("run-below-ground", _run("{fx}/below.yaml"), 1, "fell below the terrain",
        absent=("o",)),
    # ------------------------------------------------------------ run: output folder
    Row("run-out-is-file", ["run", "--duration", "0.1", "--quiet", "--no-recording", "--out",
                            "{fx}/FILE"], 2, "is an existing file", unchanged=("FILE",)),
    Row("run-out-foreign", _with_foreign(["run", "--duration", "0.1", "--quiet",
                                          "--no-recording", "--out", "{tmp}/d"]),
        2, "thesis.txt", exists=DIR_THESIS, absent=("d/score.json",)),
    Row("run-out-under-file", ["run", "--duration", "0.1", "--quiet", "--out",
                               "{fx}/FILE/sub"], 2, "is a file, not a folder", new=True),
    Row("run-score-json-folder", _score_json_folder, 2, "score.json",
        exists=("o/score.json",), absent=("o/trajectory.csv",)),
    # ------------------------------------------------------------ terrain
    Row("terrain-out-foreign", _with_foreign(["terrain", "flat", "--out", "{tmp}/d"]), 2,
        "--force", exists=DIR_THESIS, absent=("d/model.sdf",)),
    Row("terrain-out-file", ["terrain", "flat", "--out", "{fx}/FILE"], 2, "existing file",
        unchanged=("FILE",)),
    Row("terrain-out-dot-foreign", _dot, 2, "thesis.txt", exists=DIR_THESIS,
        absent=("d/model.sdf",)),
    Row("terrain-no-args", ["terrain"], 2, "needs PRESET|LADDER@LEVEL|FILE"),
    Row("terrain-unknown", ["terrain", "moon", "--out", "{tmp}/t"], 2,
        "moon: neither a terrain preset", absent=("t",)),
    Row("terrain-spec-seed-list", ["terrain", "{fx}/spec_seed.yaml", "--out", "{tmp}/t"], 2,
        "'seed': must be an integer", absent=("t",)),
    Row("terrain-spec-kind", ["terrain", "{fx}/spec_kind.yaml", "--out", "{tmp}/t"], 2,
        "patches[0].kind", new=True),
    Row("terrain-spec-bad-number", ["terrain", "{fx}/spec_a.yaml", "--out", "{tmp}/t"], 2,
        "patches[0]", new=True),
    # ------------------------------------------------------------ models
    Row("models-out-file", ["models", "--out", "{fx}/FILE"], 2, "existing file",
        unchanged=("FILE",)),
    Row("models-out-foreign", _with_foreign(["models", "--out", "{tmp}/d"]), 2, "thesis.txt",
        exists=DIR_THESIS, absent=("d/snake-8",)),
    # ------------------------------------------------------------ perception
    Row("dataset-out-foreign", _with_foreign(["perception", "dataset", "--surfaces", "3",
                                              "--seed", "5", "--out", "{tmp}/d", "--quiet"]),
        2, "--force", exists=DIR_THESIS, absent=("d/manifest.json",)),
    Row("dataset-out-file", ["perception", "dataset", "--surfaces", "1", "--seed", "5", "--out",
                             "{fx}/FILE", "--quiet"], 2, "existing file", unchanged=("FILE",)),
    Row("dataset-surfaces-zero", ["perception", "dataset", "--surfaces", "0", "--seed", "5",
                                  "--out", "{tmp}/d"], 2, "must be ≥ 1", absent=("d",)),
    Row("eval-not-a-dataset", EVAL + ["--data", "{tmp}"], 2, "not a dataset folder"),
    Row("eval-json-is-folder", ["perception", "eval", "--quiet", "--data", "{fx}/ds", "--json",
                                "{fx}/ds"], 2, "--json", new=True),
    Row("eval-json-under-file", ["perception", "eval", "--quiet", "--data", "{fx}/ds",
                                 "--json", "{fx}/FILE/e.json"], 2, "is a file"),
    Row("eval-corrupt-npz", EVAL + ["--data", "{fx}/ds_npz"], 2, "surface_00000.npz",
        absent=("e.json",)),
    Row("eval-missing-npz", EVAL + ["--data", "{fx}/ds_missing"], 2, "surface_00001.npz"),
    Row("calibrate-corrupt-npz", ["perception", "calibrate", "--quiet", "--data", "{fx}/ds_npz",
                                  "--out", "{tmp}/r.json"], 2, "surface_00000.npz",
        absent=("r.json",)),
    Row("calibrate-missing-npz", ["perception", "calibrate", "--quiet", "--data",
                                  "{fx}/ds_missing", "--out", "{tmp}/r.json"], 2,
        "surface_00001.npz", absent=("r.json",)),
    Row("eval-truncated-manifest", EVAL + ["--data", "{fx}/ds_manifest"], 2, "manifest.json"),
    Row("eval-truncated-rules", EVAL + ["--data", "{fx}/ds", "--rules", "{fx}/rules.json"], 2,
        "rules.json"),
    Row("eval-segnet-random", EVAL + ["--data", "{fx}/ds", "--mask", "net", "--segnet",
                                      "{fx}/random.pt"], 2, "is not a modrob weights file"),
    Row("eval-segnet-pickled", EVAL + ["--data", "{fx}/ds", "--mask", "net", "--segnet",
                                       "{fx}/pickled.pt"], 2, "is not a modrob weights file"),
    Row("eval-segnet-missing", EVAL + ["--data", "{fx}/ds", "--mask", "net", "--segnet",
                                       "{fx}/nope.pt"], 2, "nope.pt", new=True),
    Row("train-seg-out-folder", ["perception", "train-seg", "--quiet", "--data", "{fx}/ds",
                                 "--out", "{fx}/ds"], 2, "existing folder", new=True),
    Row("calibrate-out-under-file", ["perception", "calibrate", "--quiet", "--data", "{fx}/ds",
                                     "--out", "{fx}/FILE/r.json"], 2, "is a file", new=True),
    # ------------------------------------------------------------ ik
    Row("ik-train-out-folder", ["ik", "train", "--formation", "manipulator-2", "--samples",
                                "100", "--out", "{fx}/ds", "--quiet"], 2, "existing folder"),
    Row("ik-train-unknown-formation", ["ik", "train", "--formation", "octopus-2", "--samples",
                                       "100", "--out", "{tmp}/m.pt", "--quiet"], 2, "octopus",
        absent=("m.pt",), new=True),
    Row("ik-eval-missing", IK_EVAL + ["--model", "{fx}/nope.pt"], 2, "not found"),
    Row("ik-eval-random", IK_EVAL + ["--model", "{fx}/random.pt"], 2,
        "is not a modrob weights file"),
    Row("ik-eval-pickled", IK_EVAL + ["--model", "{fx}/pickled.pt"], 2,
        "is not a modrob weights file"),
    Row("ik-eval-no-meta", IK_EVAL + ["--model", "{fx}/nometa.pt"], 2, "'meta'"),
    Row("ik-eval-json-folder", IK_EVAL + ["--model", str(ROOT / "models/ik/manipulator-3.pt"),
                                          "--json", "{fx}/ds"], 2, "--json", new=True),
    # ------------------------------------------------------------ optimize
    Row("optimize-budget-zero", OPT + ["--budget", "0", "--out", "{tmp}/o"], 2,
        "--budget must be >= 1", absent=("o",)),
    Row("optimize-no-out", OPT + ["--budget", "2"], 2, "--out is required"),
    Row("optimize-out-file", OPT + ["--budget", "2", "--out", "{fx}/FILE"], 2, "existing file",
        unchanged=("FILE",)),
    Row("optimize-out-foreign", _with_foreign(OPT + ["--budget", "2", "--out", "{tmp}/d"]), 2,
        "thesis.txt", exists=DIR_THESIS, absent=("d/journal.jsonl",)),
    Row("optimize-journal-42", _copy("opt_42", OPT + ["--budget", "3", "--resume", "--out",
                                                      "{tmp}/opt_42"]),
        2, "line 3 is not a journal record", unchanged=("opt_42/journal.jsonl",)),
    Row("optimize-journal-edited", _copy("opt_edit", OPT + ["--budget", "3", "--resume", "--out",
                                                            "{tmp}/opt_edit"]),
        2, "line 3 fails its checksum", unchanged=("opt_edit/best.yaml",)),
    Row("optimize-resume-shorter-budget", _copy("opt", OPT + ["--budget", "2", "--resume",
                                                              "--out", "{tmp}/opt"]),
        2, "--budget 2 is below the journal's 3", unchanged=("opt/best.yaml",)),
    Row("optimize-existing-journal", _copy("opt", OPT + ["--budget", "3", "--out", "{tmp}/opt"]),
        2, "--resume", unchanged=("opt/journal.jsonl",)),
    Row("optimize-bad-bound", OPT + ["--budget", "2", "--out", "{tmp}/o", "--bound",
                                     "frequency=2:1"], 2, "lower bound", absent=("o",)),
    Row("optimize-unknown-param", OPT + ["--budget", "2", "--out", "{tmp}/o", "--params",
                                         "wobble"], 2, "wobble", absent=("o",)),
    Row("optimize-halving-powell", OPT + ["--budget", "2", "--out", "{tmp}/o", "--optimizer",
                                          "powell", "--fidelity", "halving"], 2,
        "needs a population optimiser", absent=("o",)),
    Row("optimize-promote-one", OPT + ["--budget", "2", "--out", "{tmp}/o", "--fidelity",
                                       "halving", "--promote", "1"], 2,
        "promote must be a number in (0, 1)", absent=("o",)),
    # ------------------------------------------------------------ study
    Row("study-train-instances-zero", STUDY + ["--train-instances", "0", "--out", "{tmp}/s"], 2,
        "--train-instances", absent=("s",)),
    Row("study-unknown-formation", STUDY[:2] + ["octopus-3"] + STUDY[3:] + ["--out", "{tmp}/s"],
        2, "--formations: no preset gait for formation 'octopus-3'", absent=("s",), new=True),
    Row("study-unknown-terrain", STUDY[:4] + ["moon"] + STUDY[5:] + ["--out", "{tmp}/s"], 2,
        "--terrains", absent=("s",), new=True),
    Row("study-budget-zero", STUDY[:6] + ["0"] + STUDY[7:] + ["--out", "{tmp}/s"], 2,
        "--budget", absent=("s",)),
    Row("study-workers-zero", STUDY + ["--workers", "0", "--out", "{tmp}/s"], 2, "--workers",
        absent=("s",), new=True),
    Row("study-out-foreign", _with_foreign(STUDY + ["--out", "{tmp}/d"]), 2, "thesis.txt",
        exists=DIR_THESIS, absent=("d/study.json",)),
    Row("study-resume-other-settings", _copy("study_other", STUDY + ["--resume", "--out",
                                                                      "{tmp}/study_other"]),
        2, "other settings (budget", unchanged=("study_other/study.json",)),
    Row("study-out-file", STUDY + ["--out", "{fx}/FILE"], 2, "existing file",
        unchanged=("FILE",)),
]


def _fill(argv: list[str], fx: Path, tmp: Path) -> list[str]:
    return [a.replace("{fx}", str(fx)).replace("{tmp}", str(tmp)) for a in argv]


def _digest(path: Path) -> bytes | None:
    return path.read_bytes() if path.is_file() else None


@pytest.mark.parametrize("row", ROWS, ids=[r.id for r in ROWS])
def test_bad_cli_input(row: Row, fx: Path, tmp_path: Path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = row.argv(fx, tmp_path) if callable(row.argv) else row.argv
    argv = _fill(argv, fx, tmp_path)
    base = {name: (fx if (fx / name).exists() and not (tmp_path / name).exists() else tmp_path)
            for name in row.unchanged}
    before = {name: _digest(base[name] / name) for name in row.unchanged}
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's own refusals
        code = e.code
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("modrob: warning:")]
    assert code == row.code, err
    assert "Traceback" not in err and "PWNED" not in err
    if lines and lines[-1].startswith("modrob: error:"):
        assert len(lines) == 1, err
    else:  # argparse: its usage, then one error line
        assert lines and lines[0].startswith("usage:") and ": error:" in lines[-1], err
    assert row.words in lines[-1], err
    for name in row.exists:
        assert (tmp_path / name).exists(), name
    for name in DIR_THESIS:
        if (tmp_path / name).exists():
            assert (tmp_path / name).read_text() == THESIS
    for name in row.absent:
        assert not (tmp_path / name).exists(), name
    for name in row.unchanged:
        assert _digest(base[name] / name) == before[name], name


def test_the_table_is_large_and_names_its_new_rows():
    assert len(ROWS) + len(LIBRARY) >= 60
    assert len({r.id for r in ROWS}) == len(ROWS)


# ---------------------------------------------------------------- library calls
def _points(scale):
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, (400, 3))
    p[:, 2] *= 0.01
    return p * scale


def _lib(fx):
    from modrob_drake import scenario as sc
    from modrob_drake.kinematics.model import load_model_file
    from modrob_drake.optimize.journal import Journal
    from modrob_drake.outdir import check_dir
    from modrob_drake.perception.dataset import load_manifest, load_sample, make_dataset
    from modrob_drake.perception.segnet import load_segnet
    from modrob_drake.perception.surface import estimate_surface
    from modrob_drake.terrain import generate_cached, load_sidecar

    header = {"kind": "header", "format": 2, "scenario_hash": "x", "config": {}}
    return {
        "estimate-surface-1e12": (lambda: estimate_surface(_points(1e12)), "points_W"),
        "load-sidecar-missing": (lambda: load_sidecar(fx / "nope"), "course sidecar not found"),
        "generate-cached-unknown": (lambda: generate_cached("moon", {}, fx / "c"), "moon"),
        "journal-line-42": (lambda: Journal.open(fx / "opt_42" / "journal.jsonl", header,
                                                 resume=True), "line 3"),
        "ik-weights-random": (lambda: load_model_file(fx / "random.pt"), "random.pt"),
        "segnet-weights-pickled": (lambda: load_segnet(fx / "pickled.pt"), "pickled.pt"),
        "check-dir-file": (lambda: check_dir(fx / "FILE"), "existing file"),
        "make-dataset-zero": (lambda: make_dataset(fx / "x", surfaces=0, seed=0), "surfaces"),
        "load-scenario-dup": (lambda: sc.load_scenario(fx / "dup.yaml"), "duplicate key"),
        "load-manifest-truncated": (lambda: load_manifest(fx / "ds_manifest"), "manifest.json"),
        "load-sample-corrupt": (lambda: load_sample(fx / "ds_npz" / "surface_00000.npz"),
                                "surface_00000.npz"),
    }


LIBRARY = ["estimate-surface-1e12", "load-sidecar-missing", "generate-cached-unknown",
           "journal-line-42", "ik-weights-random", "segnet-weights-pickled", "check-dir-file",
           "make-dataset-zero", "load-scenario-dup", "load-manifest-truncated",
           "load-sample-corrupt"]


@pytest.mark.parametrize("name", LIBRARY)
def test_bad_library_call(name, fx, capsys):
    call, words = _lib(fx)[name]
    with pytest.raises(ValueError) as e:
        call()
    msg = str(e.value)
    assert words in msg and "\n" not in msg
    assert "PWNED" not in capsys.readouterr().out
