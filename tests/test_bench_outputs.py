"""The benches check their output paths before any simulation (no rollouts here).

A bench's ``--json`` file (or ``--out`` folder) that cannot be written is
refused with exit code 2 and a line naming the option, before the first run:
a long measurement never ends by failing to save what it measured.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _bench(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", ROOT / "bench" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


#: Each bench with options that would start a (short) run if the check were missing.
ARGS = {
    "adaptive": ["--duration", "0.5", "--seeds", "0"],
    "validity": ["--duration", "0.5", "--no-scenarios"],
    "early_stop": ["--candidates", "1", "--cma", "0", "--duration", "1"],
    "contact_cost": [str(ROOT / "no-such-study"), "cell"],
    "start_choice": ["--formation", "caterpillar-6", "--terrain", "flat", "--start",
                     str(ROOT / "no-such-cell"), "--duration", "0.5"],
    "instance_sweep": ["--formation", "caterpillar-6", "--terrain", "stairs_up@0.01",
                       "--duration", "0.5"],
}


@pytest.mark.parametrize("name", sorted(ARGS))
@pytest.mark.parametrize("where", ["folder", "under-a-file"])
def test_a_json_path_that_cannot_be_written_is_refused_before_any_run(
        name, where, tmp_path, capsys):
    bench = _bench(name)
    if where == "folder":
        target = tmp_path / "out.json"
        target.mkdir()
        expected = "is an existing folder"
    else:
        (tmp_path / "FILE").write_text("x")
        target = tmp_path / "FILE" / "out.json"
        expected = "is a file"
    with pytest.raises(SystemExit) as e:
        bench.main([*ARGS[name], "--json", str(target)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--json" in err and expected in err
    if where == "folder":
        assert target.is_dir() and not any(target.iterdir())
    else:
        assert (tmp_path / "FILE").read_text() == "x"


def test_perception_loop_refuses_a_run_folder_holding_foreign_files_before_the_first_run(
        tmp_path, capsys):
    bench = _bench("perception_loop")
    seed_dir = tmp_path / "default" / "seed7"
    seed_dir.mkdir(parents=True)
    (seed_dir / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit) as e:
        bench.main(["--settings", "default", "--seeds", "7", "--duration", "0.5",
                    "--out", str(tmp_path)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--out" in err and "notes.txt" in err
    assert sorted(p.name for p in seed_dir.iterdir()) == ["notes.txt"]
    assert not (tmp_path / "report.json").exists()


@pytest.mark.parametrize("args, expected", [
    (["--terrain", "rough@0.03"], "a level of stairs_up or stairs_down"),
    (["--terrain", "stairs_up@0.01", "--vary", "landing=1.0"], "stairs_up's instances vary"),
    (["--terrain", "stairs_up@0.01", "--vary", "mu=0.7:0.9"], "values must be numbers"),
    (["--terrain", "stairs_up@0.01", "--gait", str(ROOT / "no-such-cell")], "--gait"),
    (["--terrain", "stairs_up@0.01", "--reflex", "retry=true,window=-1"], "reflex.window"),
    (["--terrain", "stairs_up@0.01", "--reflex", "retyr=true"], "--reflex"),
])
def test_instance_sweep_refuses_bad_input_before_any_run(args, expected, capsys):
    with pytest.raises(SystemExit) as e:
        _bench("instance_sweep").main(["--formation", "caterpillar-6", *args])
    assert e.value.code == 2 and expected in capsys.readouterr().err
