"""The learned IK from scenarios and the command line (issue: learned IK, §2–§4)."""

import json

import pytest

from modrob_drake.cli import main, repo_root

MODEL = repo_root() / "models" / "ik" / "manipulator-3.pt"


def test_manipulator_reach_tracks_the_circle(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "manipulator_reach", "--duration", "6", "--no-recording",
                 "--out", str(out), "--quiet"]) == 0
    score = json.loads((out / "score.json").read_text())
    # After the first second's approach the tip stays within a few mm of the target.
    assert score["tracking_error_final_half_mean_m"] < 0.003
    assert score["tracking_error_max_m"] > score["tracking_error_final_half_mean_m"]
    assert "IK tracking error" in capsys.readouterr().out


def test_ik_eval_json_and_wrong_formation(tmp_path, capsys):
    js = tmp_path / "t3.json"
    assert main(["ik", "eval", "--formation", "manipulator-3", "--model", str(MODEL),
                 "--tuples", "50", "--json", str(js)]) == 0
    figures = json.loads(js.read_text())
    for key in ("angle_mae_deg", "position_mae_m", "position_max_m", "refined_position_mae_m",
                "refined_position_max_m", "refined_success_rate", "time_per_target_ms"):
        assert key in figures
    assert figures["refined_position_mae_m"] < figures["position_mae_m"]
    capsys.readouterr()
    assert main(["ik", "eval", "--formation", "manipulator-2", "--model", str(MODEL)]) == 2
    assert "manipulator-3" in capsys.readouterr().err


def test_ik_train_small(tmp_path):
    out = tmp_path / "m2.pt"
    assert main(["ik", "train", "--formation", "manipulator-2", "--samples", "400",
                 "--epochs-max", "3", "--out", str(out), "--quiet"]) == 0
    assert out.is_file() and out.with_suffix(".cv.png").is_file()


def test_missing_ik_model_is_a_clear_error(tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text("s:\n  formation: {preset: manipulator-3, base_xyz: [0, 0, 0.3]}\n"
                 "  controller: !LearnedIk {model: nowhere.pt}\n")
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "weights file not found" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_learned_ik_needs_a_fixed_chain():
    from modrob_drake.scenario import load_scenario

    with pytest.raises(ValueError, match="fixed-base chain"):
        load_scenario(data="s:\n  formation: {preset: snake-3}\n  controller: !LearnedIk {}\n")


def test_ik_train_keeps_the_reports_drawn_targets_as_an_option(tmp_path):
    import torch

    for targets in ("drawn", "canonical"):
        out = tmp_path / f"m3-{targets}.pt"
        assert main(["ik", "train", "--formation", "manipulator-3", "--samples", "300",
                     "--epochs-max", "2", "--out", str(out), "--quiet", "--targets", targets,
                     "--threads", "1"]) == 0
        meta = torch.load(out, weights_only=True)["meta"]
        assert meta["training"]["targets"] == targets
        assert meta["training"]["torch_threads"] == 1
