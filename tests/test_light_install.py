"""The install without the ``learn`` extra: runs never import torch (issue 16 §3).

Each case runs ``modrob`` in a subprocess where ``import torch`` fails
(``sys.modules['torch'] = None``, as if torch were not installed).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

_NO_TORCH = ("import sys, json; sys.modules['torch'] = None\n"
             "from modrob_drake.cli import main\n"
             "sys.exit(main(json.loads(sys.argv[1])))\n")


def modrob_without_torch(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """``modrob ARGS`` in a fresh interpreter that cannot import torch."""
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-c", _NO_TORCH, json.dumps(args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_the_shim_hides_torch(tmp_path):
    r = subprocess.run([sys.executable, "-c", "import sys; sys.modules['torch'] = None\n"
                        "import torch"], capture_output=True, text=True)
    assert r.returncode != 0 and "import of torch halted" in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [[], ["manipulator_reach"]], ids=["default", "reach"])
def test_run_without_torch(tmp_path, scenario):
    out = tmp_path / "o"
    r = modrob_without_torch(["run", *scenario, "--duration", "0.5", "--out", str(out),
                              "--quiet"], cwd=REPO)
    assert r.returncode == 0, r.stderr
    score = json.loads((out / "score.json").read_text())
    assert score["sim_time"] == pytest.approx(0.5)
    if scenario:
        assert "IK tracking error" in r.stdout
        assert score["tracking_error_mean_m"] < 0.05


def test_training_without_torch_is_one_line(tmp_path):
    r = modrob_without_torch(["ik", "train", "--formation", "manipulator-3", "--out",
                              str(tmp_path / "m.pt")], cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "modrob: error: modrob ik train needs the learn extra: pip install modrob-drake[learn]"]
    assert not (tmp_path / "m.pt").exists()


def test_committed_numpy_copy_is_the_committed_network():
    """models/ik/manipulator-3.npz: made from the committed .pt (hash), same layers as torch's."""
    torch = pytest.importorskip("torch")
    from modrob_drake.kinematics.weights import load_numpy_weights

    pt = REPO / "models" / "ik" / "manipulator-3.pt"
    layers, meta, source = load_numpy_weights(pt.with_suffix(".npz"))
    assert source == hashlib.sha256(pt.read_bytes()).hexdigest()
    blob = torch.load(pt, weights_only=True)
    assert meta == json.loads(json.dumps(blob["meta"]))
    weights = [v.numpy() for k, v in blob["state_dict"].items() if k.endswith(".weight")]
    assert len(layers) == len(weights) == 4
    for (W, _), Wt in zip(layers, weights):
        np.testing.assert_array_equal(W, Wt)
