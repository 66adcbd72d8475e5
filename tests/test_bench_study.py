"""bench/study.py's crossing rule and option checks (no rollouts)."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import pytest

from modrob_drake.optimize import OptimizeSettings

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("bench_study", ROOT / "bench" / "study.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _entry(status="ok", completed=(True,), fidelity=None):
    e = {"status": status, "figures": {"instances": [{"route_completed": c} for c in completed]}}
    if fidelity:
        e["fidelity"] = fidelity
    return e


def test_a_crossing_is_valid_full_fidelity_and_reaches_the_end_on_every_instance():
    crosses = _bench().crosses
    assert crosses(_entry())
    assert crosses(_entry(fidelity="full", completed=(True, True)))
    assert not crosses(_entry(completed=(True, False)))  # one instance short of the end
    assert not crosses(_entry(status="flipped"))  # reached the end, but not a usable gait
    assert not crosses(_entry(fidelity="low"))  # a low-rung horizon says nothing of the route
    assert not crosses(_entry(completed=()))


def test_bad_options_fail_before_anything_runs(tmp_path):
    bench = _bench()
    with pytest.raises(SystemExit):
        bench.main(["--sections", "baseline,other", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        bench.main(["--new-budget", "0", "--out", str(tmp_path)])
    (tmp_path / "new").mkdir()
    (tmp_path / "new" / "journal.jsonl").write_text("{}\n")
    with pytest.raises(SystemExit):
        bench.main(["--sections", "new", "--out", str(tmp_path)])
    if "early_stop" not in {f.name for f in dataclasses.fields(OptimizeSettings)}:
        with pytest.raises(SystemExit, match="early"):
            bench.main(["--early-stop", "--out", str(tmp_path / "x")])
    else:  # a build with early termination: baseline runs without it, as today
        assert bench._early_stop(False) == {"early_stop": None}
