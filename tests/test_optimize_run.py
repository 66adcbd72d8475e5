"""Gait optimisation over real (very short) closed-loop rollouts: executors, resume, outputs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from modrob_drake import scenario as sc
from modrob_drake.optimize import (EvalConfig, JournalError, ParameterSpace, RolloutWorker,
                                   optimize)

ROOT = Path(__file__).resolve().parents[1]
CATERPILLAR = ROOT / "systems" / "caterpillar_flat.yaml"

#: Rollouts this short only see the start of the gait, which is all these tests need.
SHORT = 0.6


def _scenario():
    return sc.load_scenario(CATERPILLAR)


def _run(**kwargs):
    args = dict(optimizer="cmaes", budget=6, duration=SHORT, executor="serial", seed=0,
                progress=False, record=False, holdout_instances=0)
    args.update(kwargs)
    return optimize(_scenario(), **args)


def _lines(path):
    return Path(path).read_text().splitlines()


class _Stop(Exception):
    pass


def test_tiny_real_optimisation_improves_on_the_preset_and_writes_its_outputs(tmp_path):
    out = tmp_path / "run"
    r = _run(budget=6, duration=1.0, out=out, record=True, holdout_instances=1)
    assert r.evaluations == 6 and r.simulated == 6 and r.replayed == 0
    assert r.history[0]["parameters"] == {"frequency": 1.0, "amplitude_scale": 1.0,
                                          "offset": 0.0, "phase_lag": 1.0}
    assert r.best_value() > r.start_value()  # faster than the preset gait
    assert r.best_objective == min(e["objective"] for e in r.history)
    assert r.best_figures["speed"] == pytest.approx(r.best_value())
    for name in ("best.yaml", "journal.jsonl", "history.csv", "convergence.png",
                 "best_recording.html", "result.json"):
        assert (out / name).is_file(), name
    # best.yaml is a scenario `modrob run` accepts, and it reproduces the journaled gait.
    best = sc.load_scenario(out / "best.yaml")
    assert best.controller.frequency == pytest.approx(r.best_parameters["frequency"])
    assert r.reproduced_objective == pytest.approx(r.best_objective, rel=1e-9, abs=1e-12)
    rows = list(csv.DictReader(open(out / "history.csv")))
    assert len(rows) == 6 and float(rows[-1]["best_value"]) == pytest.approx(r.best_value())
    assert _lines(out / "journal.jsonl")[0].startswith('{"check"')
    summary = json.loads((out / "result.json").read_text())
    assert summary["holdout"]["seeds"] == [1]  # never one of the training seeds [0]
    assert summary["holdout"]["best"]["value"] == pytest.approx(r.best_value())  # flat ground
    assert "<html" in (out / "best_recording.html").read_text()[:2000].lower()


def test_serial_and_process_executors_write_identical_journals(tmp_path):
    a = _run(optimizer="ga", budget=6, out=tmp_path / "serial")
    b = _run(optimizer="ga", budget=6, out=tmp_path / "process", executor="process", workers=2)
    ja, jb = _lines(tmp_path / "serial" / "journal.jsonl"), _lines(
        tmp_path / "process" / "journal.jsonl")
    assert len(ja) == 7 and ja == jb
    assert a.best_objective == b.best_objective
    assert len({tuple(e["u"]) for e in a.history}) == 6


def test_resume_after_an_interruption_reproduces_the_uninterrupted_run(tmp_path):
    full = _run(budget=8, out=tmp_path / "full")
    reference = _lines(tmp_path / "full" / "journal.jsonl")

    def stop_after_three(entry):
        if entry["index"] == 2:
            raise _Stop

    with pytest.raises(_Stop):
        _run(budget=8, out=tmp_path / "cut", on_evaluation=stop_after_three)
    assert _lines(tmp_path / "cut" / "journal.jsonl") == reference[:4]
    with pytest.raises(JournalError, match="--resume"):
        _run(budget=8, out=tmp_path / "cut")
    resumed = _run(budget=8, out=tmp_path / "cut", resume=True)
    assert resumed.replayed == 3 and resumed.simulated == 5
    assert _lines(tmp_path / "cut" / "journal.jsonl") == reference
    assert resumed.best_objective == full.best_objective
    assert resumed.best_parameters == full.best_parameters

    # A journal cut mid-line by a kill: the partial line is dropped and redone.
    cut = tmp_path / "killed"
    cut.mkdir()
    (cut / "journal.jsonl").write_text("\n".join(reference[:5]) + "\n" + reference[5][:40])
    again = _run(budget=8, out=cut, resume=True)
    assert again.replayed == 4 and again.simulated == 4
    assert _lines(cut / "journal.jsonl") == reference
    # A resumed run may extend the budget; a shorter one is refused (the journal's best
    # may lie beyond it: best.yaml must never become worse than the journal holds).
    with pytest.raises(JournalError, match="--budget 5 is below the journal's 8"):
        _run(budget=5, out=cut, resume=True)
    assert _lines(cut / "journal.jsonl") == reference
    # Another duration is another scenario: its hash does not match.
    with pytest.raises(JournalError, match="another scenario"):
        _run(budget=8, out=cut, resume=True, duration=0.5)


def test_ray_executor_runs_a_tiny_job_like_the_serial_one(tmp_path):
    serial = _run(optimizer="cmaes", budget=4, duration=0.4, out=tmp_path / "serial")
    ray_run = _run(optimizer="cmaes", budget=4, duration=0.4, out=tmp_path / "ray",
                   executor="ray", workers=2)
    assert ray_run.evaluations == 4
    assert _lines(tmp_path / "ray" / "journal.jsonl") == _lines(
        tmp_path / "serial" / "journal.jsonl")
    assert ray_run.best_objective == serial.best_objective


def test_val_objective_averages_instances_and_rescores_on_unseen_seeds():
    r = _run(optimizer="powell", objective="val", budget=3, instances=2, holdout_instances=1)
    for e in r.history:
        inst = e["figures"]["instances"]
        assert [i["seed"] for i in inst] == [0, 1]
        if e["status"] == "ok":
            # f = Val with T to the route's end (extrapolated when unfinished).
            assert e["objective"] == pytest.approx(
                np.mean([i["val_to_route_end"] for i in inst]))
            assert all(i["val_to_route_end"] >= i["val"] for i in inst)
    assert r.holdout["seeds"] == [2]
    assert r.best_value() <= r.start_value()


def test_failed_rollouts_are_penalised_not_raised(monkeypatch):
    s = _scenario()
    cfg = EvalConfig(objective="speed", duration=SHORT, seeds=(0,))
    worker = RolloutWorker(sc.dump_scenario(s), cfg)
    space = ParameterSpace(s)
    good = space.controller_vector(space.start_unit())
    bad = good.copy()
    bad[0] = -1.0  # negative frequency: the controller rejects it
    res = worker.evaluate(bad)
    assert res["status"] == "invalid" and res["objective"] == cfg.penalty_f == 1.0
    still = good.copy()
    still[1:7] = 0.0  # zero amplitude: the formation does not move
    res = worker.evaluate(still)
    assert res["status"] == "stuck" and res["objective"] == 1.0
    assert res["figures"]["displacement"] < 0.001 * SHORT

    import modrob_drake.simulate as sim_mod

    def diverge(*args, **kwargs):
        raise sim_mod.SimulationDiverged("simulation diverged (test)")

    monkeypatch.setattr(sim_mod, "simulate", diverge)
    res = worker.evaluate(good)
    assert res["status"] == "diverged" and res["objective"] == 1.0
    monkeypatch.undo()
    assert worker.evaluate(good)["status"] in ("ok", "stuck")


def test_classification_rules_fallen_stuck_ok():
    from types import SimpleNamespace

    from modrob_drake.optimize.evaluation import classify

    t = np.linspace(0.0, 1.0, 51)

    def run(z_end, dx):
        p = np.zeros((51, 3))
        p[:, 0] = dx * t
        p[:, 2] = np.linspace(0.05, z_end, 51)
        # val_to_route_end: Val with T extrapolated to the route's end (here 4.0).
        return SimpleNamespace(com_p=p, displacement=lambda: dx, val_to_route_end=lambda: 4.0,
                               route_W=np.array([[-1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]),
                               score=SimpleNamespace(val=3.0, distance=dx, mean_speed=dx))

    cfg = EvalConfig(objective="speed", duration=1.0, seeds=(0,))
    assert classify(run(0.049, 0.1), cfg, 0.1)["status"] == "ok"
    assert classify(run(0.049, 0.1), cfg, 0.1)["f"] == pytest.approx(-0.1)
    assert classify(run(0.049, 0.0005), cfg, 0.1)["status"] == "stuck"
    fallen = classify(run(-0.01, 0.1), cfg, 0.1)
    assert fallen["status"] == "fallen" and fallen["f"] == 1.0
    assert fallen["speed"] == pytest.approx(0.1)
    val = EvalConfig(objective="val", duration=1.0, seeds=(0,))
    assert classify(run(0.049, 0.1), val, 0.1)["f"] == 4.0  # the route-end Val, not Val
    assert classify(run(-0.01, 0.1), val, 0.1)["f"] == val.penalty_f == 1010.0


def test_incomplete_penalty_ranks_courses_crossed_first():
    from types import SimpleNamespace

    from modrob_drake.optimize.evaluation import classify

    t = np.linspace(0.0, 1.0, 51)

    def run(completed, val_end, dx=0.1):
        p = np.zeros((51, 3))
        p[:, 0] = dx * t
        p[:, 2] = 0.05
        return SimpleNamespace(com_p=p, displacement=lambda: dx,
                               val_to_route_end=lambda: val_end, route_completed=completed,
                               route_W=np.array([[-1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]),
                               score=SimpleNamespace(val=val_end, distance=dx, mean_speed=dx))

    plain = EvalConfig(objective="val", duration=1.0)
    shaped = EvalConfig(objective="val", duration=1.0, incomplete_penalty=50.0)
    crossed, stuck_fast = run(True, 58.0), run(False, 52.0)
    # Plain Val prefers the gait that reaches the riser sooner but never climbs it ...
    assert classify(stuck_fast, plain, 0.1)["f"] < classify(crossed, plain, 0.1)["f"]
    # ... the penalty ranks the crossing first; a crossing run's f is its Val.
    assert classify(crossed, shaped, 0.1)["f"] == 58.0
    assert classify(stuck_fast, shaped, 0.1)["f"] == 102.0
    assert classify(run(False, 52.0, dx=0.0), shaped, 0.1)["f"] == shaped.penalty_f  # stuck
    assert shaped.to_dict()["incomplete_penalty"] == 50.0
    assert "incomplete_penalty" not in plain.to_dict()  # old journals resume unchanged
    for bad in (-1.0, float("nan"), True):
        with pytest.raises(ValueError, match="incomplete_penalty"):
            EvalConfig(objective="val", duration=1.0, incomplete_penalty=bad)
    with pytest.raises(ValueError, match="objective 'val'"):
        EvalConfig(objective="speed", duration=1.0, incomplete_penalty=10.0)


def test_going_down_stairs_is_not_a_fall():
    from types import SimpleNamespace

    from modrob_drake.optimize.evaluation import classify

    t = np.linspace(0.0, 1.0, 51)
    p = np.zeros((51, 3))
    p[:, 0] = 0.5 * t
    # The terrain steps down 0.18 m along the route; the CoM follows it down.
    route = np.array([[0.0, 0.0, 0.18], [0.2, 0.0, 0.18], [0.4, 0.0, 0.0], [2.0, 0.0, 0.0]])
    terrain = np.interp(p[:, 0], route[:, 0], route[:, 2])
    p[:, 2] = terrain + 0.05

    def run(com_p):
        return SimpleNamespace(com_p=com_p, displacement=lambda: 0.5, val_to_route_end=lambda: 4.0,
                               route_W=route,
                               score=SimpleNamespace(val=3.0, distance=0.5, mean_speed=0.5))

    cfg = EvalConfig(objective="speed", duration=1.0, seeds=(0,))
    assert classify(run(p), cfg, 0.1)["status"] == "ok"
    fell = p.copy()
    fell[-10:, 2] = terrain[-10:] - 0.02  # ends below the terrain's surface level + CoM height
    assert classify(run(fell), cfg, 0.1)["status"] == "fallen"


def test_settings_dataclass_and_keyword_overrides_give_the_same_journal(tmp_path):
    """OptimizeSettings is the run's settings; keywords override its fields, nothing else."""
    from modrob_drake.optimize import OptimizeSettings

    st = OptimizeSettings(optimizer="cmaes", budget=3, duration=SHORT, executor="serial",
                          progress=False, record=False, holdout_instances=0, seed=2,
                          out=tmp_path / "a")
    a = optimize(_scenario(), st)
    b = optimize(_scenario(), st, out=tmp_path / "b")
    c = _run(budget=3, seed=2, out=tmp_path / "c")
    assert st.out == tmp_path / "a"  # the caller's settings are not changed
    assert a.evaluations == 3 and [e["u"] for e in a.history] == [e["u"] for e in b.history]
    assert _lines(tmp_path / "a" / "journal.jsonl") == _lines(tmp_path / "b" / "journal.jsonl") \
        == _lines(tmp_path / "c" / "journal.jsonl")
    with pytest.raises(TypeError, match="budgett"):
        optimize(_scenario(), st, budgett=4)


def test_sigma0_is_recorded_in_the_journal_and_checked_on_resume(tmp_path):
    """--sigma0 changes the points asked, so the journal header records it (only when set:
    journals made before it resume unchanged) and a resume with another one is refused."""
    from modrob_drake.optimize import JournalError

    a = _run(budget=3, out=tmp_path / "a", sigma0=0.05)
    header = json.loads(_lines(tmp_path / "a" / "journal.jsonl")[0])
    assert header["config"]["sigma0"] == 0.05
    b = _run(budget=3, out=tmp_path / "b")
    assert "sigma0" not in json.loads(_lines(tmp_path / "b" / "journal.jsonl")[0])["config"]
    assert [e["u"] for e in a.history][1:] != [e["u"] for e in b.history][1:]
    with pytest.raises(JournalError):
        _run(budget=4, out=tmp_path / "a", resume=True)
    with pytest.raises(ValueError, match="sigma0"):
        _run(budget=3, sigma0=2.0)


def test_incomplete_penalty_shifts_unfinished_runs_and_is_checked_on_resume(tmp_path):
    """OptimizeSettings.incomplete_penalty reaches the evaluation (a short run ends
    nowhere near the route's end, so each ok evaluation's objective is its Val plus P),
    is recorded in the journal header only when set, and a resume with another is refused."""
    from modrob_drake.optimize import JournalError

    plain = _run(budget=1, objective="val", out=tmp_path / "a")
    shaped = _run(budget=1, objective="val", out=tmp_path / "b", incomplete_penalty=40.0)
    e0, e1 = plain.history[0], shaped.history[0]
    assert e0["status"] == e1["status"] == "ok"
    assert not any(i["route_completed"] for i in e1["figures"]["instances"])
    assert e1["objective"] == pytest.approx(e0["objective"] + 40.0)
    header = json.loads(_lines(tmp_path / "b" / "journal.jsonl")[0])
    assert header["config"]["evaluation"]["incomplete_penalty"] == 40.0
    assert "incomplete_penalty" not in json.loads(
        _lines(tmp_path / "a" / "journal.jsonl")[0])["config"]["evaluation"]
    with pytest.raises(JournalError):
        _run(budget=2, objective="val", out=tmp_path / "b", resume=True)
    with pytest.raises(ValueError, match="incomplete_penalty"):
        _run(budget=1, objective="speed", incomplete_penalty=40.0)
