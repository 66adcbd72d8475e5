"""`modrob run` and `modrob models` as a user calls them."""

import json
import subprocess
import sys

import pytest

from modrob_drake.cli import main


def test_run_default_writes_its_three_files(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "--duration", "0.3", "--out", str(out), "--quiet"]) == 0
    assert {p.name for p in out.iterdir()} == {"recording.html", "score.json", "trajectory.csv",
                                               "summary.png", ".modrob-output.json"}  # + the marker
    score = json.loads((out / "score.json").read_text())
    for key in ("tr", "v_tr", "a_tr", "total_time", "val", "distance", "mean_speed",
                "wall_time", "realtime_factor"):
        assert key in score
    assert score["val"] == pytest.approx(score["tr"] + score["v_tr"] + score["a_tr"]
                                         + score["total_time"])
    assert score["total_time"] == pytest.approx(0.3, abs=0.021)
    html = (out / "recording.html").read_text()
    assert "<html" in html.lower() and "animation" in html.lower()
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert rows[0].startswith("t,com_x,com_y,com_z") and "m5_joint_q" in rows[0]
    assert len(rows) == 1 + 16  # samples at 0, 0.02, ..., 0.3
    assert "Val" in capsys.readouterr().out


def test_run_named_file_without_recording(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "snake_flat", "--duration", "0.1", "--no-recording", "--out", str(out),
                 "--quiet"]) == 0
    assert {p.name for p in out.iterdir()} == {"score.json", "trajectory.csv", "summary.png",
                                               ".modrob-output.json"}


def test_run_list(capsys):
    assert main(["run", "--list"]) == 0
    out = capsys.readouterr().out
    assert "caterpillar_flat" in out and "manipulator_wave" in out


@pytest.mark.parametrize("args,message", [
    (["run", "no_such_file.yaml"], "not found"),
    (["run", "--duration", "-1"], "--duration"),
    (["run", "--name", "x"], "--name needs"),
])
def test_bad_input_is_one_clear_error_and_no_output(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    code = main(args + ["--out", str(out), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("modrob: error:") and message in err[0]
    assert not out.exists()


def test_yaml_typo_is_an_error_naming_the_key(tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text("s:\n  formation: {preset: caterpillar-6}\n  duraton: 3\n")
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "duraton" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_console_script_entry_point(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "modrob_drake.cli", "run", "--list"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "snake_flat" in proc.stdout


def test_run_says_what_it_builds_for_a_large_formation(tmp_path, capsys):
    spec = tmp_path / "big.yaml"
    spec.write_text("big:\n  formation:\n    preset: caterpillar-20\n  duration: 0.05\n")
    assert main(["run", str(spec), "--no-recording", "--out", str(tmp_path / "o")]) == 0
    assert "building caterpillar-20: 20 modules" in capsys.readouterr().err
    assert main(["run", "--duration", "0.05", "--no-recording", "--out", str(tmp_path / "d")]) == 0
    assert "building" not in capsys.readouterr().err  # the 6-module default: no notice
