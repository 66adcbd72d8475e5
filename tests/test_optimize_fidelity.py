"""CMA-ES with IPOP/BIPOP restarts and multi-fidelity (successive halving), issue 14 §4."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from modrob_drake import scenario as sc
from modrob_drake.optimize import EvalConfig, Journal, ParameterSpace, minimize, optimize
from modrob_drake.optimize.fidelity import (check_fidelity, low_config, promoted, rung_values,
                                            simulated_seconds)
from modrob_drake.optimize.run import _Engine

ROOT = Path(__file__).resolve().parents[1]
CATERPILLAR = ROOT / "systems" / "caterpillar_flat.yaml"


def _rastrigin(d, c=0.37):
    """Rastrigin on [0, 1]^d: the cube maps to [-5.12, 5.12]^d around c; optimum 0 at c."""
    def f(U):
        X = 10.24 * (np.asarray(U) - c)
        return 10 * d + (X ** 2 - 10 * np.cos(2 * np.pi * X)).sum(axis=1)
    return f


# ---------------------------------------------------------------- IPOP / BIPOP
@pytest.mark.parametrize("name", ["ipop", "bipop"])
def test_restart_strategies_are_seeded_capped_and_restart(name):
    f = _rastrigin(2)
    a = minimize(name, f, [0.9, 0.9], 700, seed=4)
    b = minimize(name, f, [0.9, 0.9], 700, seed=4)
    short = minimize(name, f, [0.9, 0.9], 333, seed=4)
    assert len(a.f) == 700 and a.stopped == "budget"
    assert np.array_equal(a.x, b.x) and np.array_equal(a.f, b.f)
    assert np.array_equal(a.x[:333], short.x)  # the budget cuts a batch: still a prefix
    assert np.array_equal(a.x[0], [0.9, 0.9])  # evaluation 0 is the start point
    assert a.restarts >= 1  # pycma's termination criteria ended a run within the budget
    assert not np.array_equal(a.x, minimize(name, f, [0.9, 0.9], 700, seed=5).x)


def test_bipop_interleaves_small_runs_where_ipop_only_grows():
    f = _rastrigin(2)
    ipop = minimize("ipop", f, [0.9, 0.9], 4000, seed=1)
    bipop = minimize("bipop", f, [0.9, 0.9], 4000, seed=1)
    # Runs 0 and 1 are the same schedule (BIPOP's first small run is its third);
    # then the two differ.
    assert ipop.restarts >= 2 and bipop.restarts >= 2
    same = np.all(ipop.x == bipop.x, axis=1)
    first = int(np.argmin(same))
    assert 0 < first < 4000 and same[:first].all()


@pytest.mark.parametrize("name", ["ipop", "bipop"])
def test_restart_strategies_keep_the_callers_global_random_stream(name):
    draws = []

    def f(U):  # an objective that draws from numpy's global generator itself
        draws.append(np.random.rand())
        return ((np.asarray(U) - 0.3) ** 2).sum(axis=1)

    np.random.seed(11)
    minimize(name, f, [0.5, 0.5], 60, seed=2)
    after = np.random.rand()
    np.random.seed(11)
    expected = np.random.rand(len(draws) + 1)
    assert np.array_equal(draws + [after], expected)  # pycma's draws never touched it


def test_popsize_is_the_first_runs_lambda():
    calls = []

    def f(U):
        calls.append(len(U))
        return ((np.asarray(U) - 0.5) ** 2).sum(axis=1)

    minimize("ipop", f, [0.1, 0.9], 40, seed=0, popsize=7, evaluate_start=False)
    assert calls[0] == 7
    with pytest.raises(ValueError, match="popsize"):
        minimize("bipop", f, [0.1, 0.9], 10, popsize=1)


# ---------------------------------------------------------------- halving: rungs
def test_promoted_are_the_best_of_the_low_rung():
    f_low = np.array([5.0, 1.0, 3.0, 1.0, 9.0, 2.0])
    assert promoted(f_low, 1 / 3).tolist() == [1, 3]  # ceil(6/3) = 2; ties: earlier first
    assert promoted(f_low, 0.5).tolist() == [1, 3, 5]
    assert promoted(f_low[:1], 1 / 3).tolist() == [0]  # at least one
    assert promoted(np.arange(7.0)[::-1], 1 / 3).tolist() == [4, 5, 6]  # ceil(7/3) = 3


def test_rung_values_rank_promoted_first_and_keep_the_low_order():
    rng = np.random.default_rng(0)
    for _ in range(200):
        m = int(rng.integers(1, 12))
        f_low = rng.normal(size=m).round(1)  # ties on purpose
        idx = promoted(f_low, 1 / 3)
        f_full = rng.normal(size=idx.size) * 3
        v = rung_values(f_low, idx, f_full)
        rest = np.setdiff1d(np.arange(m), idx)
        assert np.array_equal(v[idx], f_full)
        if rest.size:
            assert v[rest].min() > f_full.max()  # every promoted ranks above the rest
            order = np.argsort(f_low[rest], kind="stable")
            assert np.all(np.diff(v[rest][order]) >= 0)  # the rest keep their low-rung order
            assert np.allclose(np.diff(v[rest][order]), np.diff(f_low[rest][order]))


def test_low_config_and_bad_fidelity_settings():
    cfg = EvalConfig(objective="val", duration=30.0, seeds=(4, 5, 6))
    low = low_config(cfg, 1 / 3)
    assert low.duration == pytest.approx(10.0) and low.seeds == (4,)
    assert low.penalty_f == pytest.approx(1000 + 10 * 10.0)
    with pytest.raises(ValueError, match="fidelity"):
        check_fidelity("hyperband", 0.3, 0.3, "cmaes")
    with pytest.raises(ValueError, match="promote"):
        check_fidelity("halving", 0.3, 1.0, "cmaes")
    with pytest.raises(ValueError, match="low_fraction"):
        check_fidelity("halving", 0.0, 0.3, "cmaes")
    with pytest.raises(ValueError, match="population"):
        check_fidelity("halving", 0.3, 0.3, "powell")


# ---------------------------------------------------------------- halving: engine + journal
class _FakeExecutor:
    """An analytic stand-in for the rollout executors: a quadratic in the controller
    vector, its low rung (shorter duration) a perturbed version of it."""

    def __init__(self, config: EvalConfig) -> None:
        self.config = config
        self.calls: list[tuple[int, float]] = []

    def run(self, tasks):
        for task in tasks:
            i, v, seeds, *rest = task
            cfg = rest[0] if rest and rest[0] is not None else self.config
            v = np.asarray(v, dtype=float)
            f = float(((v[:3] - 0.8) ** 2).sum())
            if cfg.duration < self.config.duration:
                f += 0.05 * np.sin(9 * v[0])
            self.calls.append((i, cfg.duration))
            yield i, {"objective": f, "status": "ok", "wall_s": 0.0,
                      "figures": {"speed": -f, "instances": [
                          {"seed": int(s), "sim_s": cfg.duration} for s in cfg.seeds]}}


def _halving_search(path, budget, *, resume=False, on_evaluation=None):
    s = sc.load_scenario(CATERPILLAR)
    space = ParameterSpace(s)
    config = EvalConfig(objective="speed", duration=3.0, seeds=(0, 1))
    ex = _FakeExecutor(config)
    header = {"kind": "header", "format": 2, "scenario_hash": "x",
              "config": {"optimizer": "bipop", "fidelity": "halving"}}
    journal = Journal.open(path, header, resume=resume)
    engine = _Engine(space, ex, journal, "x", budget, "speed", False, "", on_evaluation,
                     halving=(low_config(config, 1 / 3), 1 / 3))
    try:
        journal.ensure_header()
        trace = minimize("bipop", engine, space.start_unit(), budget, seed=3, popsize=6)
    finally:
        engine.close()
        journal.close()
    return trace, list(journal.entries), engine, ex


def test_halving_journal_best_and_budget(tmp_path):
    trace, entries, engine, ex = _halving_search(tmp_path / "j.jsonl", 40)
    assert len(trace.f) == 40 and len(entries) == 40  # the budget counts candidates
    assert engine.simulated == 40
    assert entries[trace.best_index]["fidelity"] == "full"
    assert trace.best_f == min(e["measured"] for e in entries if e["fidelity"] == "full")
    batches: dict[int, list] = {}
    for e in entries:
        batches.setdefault(e["batch"], []).append(e)
    assert sum(len(b) for b in batches.values()) == 40 and len(batches) > 3
    for b in batches.values():
        low = {e["index"]: (e["low"]["objective"] if e["fidelity"] == "full" else e["measured"])
               for e in b}
        prom = [e["index"] for e in b if e["fidelity"] == "full"]
        assert len(prom) == max(1, int(np.ceil(len(b) / 3)))
        cut = max(low[i] for i in prom)
        assert all(low[i] >= cut for i in low if i not in prom)  # promoted = best of the rung
        full_top = max(e["objective"] for e in b if e["fidelity"] == "full")
        assert all(e["objective"] > full_top for e in b if e["fidelity"] == "low")
        for e in b:
            if e["fidelity"] == "full":
                assert e["objective"] == e["measured"]
    # Every candidate ran the low rung; only the promoted ran the full one.
    n_full = sum(e["fidelity"] == "full" for e in entries)
    assert sum(1 for _, d in ex.calls if d == 1.0) == 40
    assert sum(1 for _, d in ex.calls if d == 3.0) == n_full
    assert simulated_seconds(entries) == pytest.approx(40 * 1.0 + n_full * 2 * 3.0)


def test_halving_resume_from_a_journal_cut_inside_a_batch(tmp_path):
    full_path = tmp_path / "full.jsonl"
    trace, entries, _, _ = _halving_search(full_path, 40)
    lines = full_path.read_text().splitlines(keepends=True)
    batch_of = [e["batch"] for e in entries]
    cut = next(k for k in range(15, 40) if batch_of[k] == batch_of[k - 1])  # inside a batch
    part = tmp_path / "part.jsonl"
    part.write_text("".join(lines[:1 + cut]) + lines[1 + cut][:20])  # and a torn last line
    seen = []
    trace2, entries2, engine2, ex2 = _halving_search(part, 40, resume=True,
                                                    on_evaluation=seen.append)
    assert np.array_equal(trace2.x, trace.x) and np.array_equal(trace2.f, trace.f)
    assert part.read_text() == full_path.read_text()  # the same journal, byte for byte
    assert [e["index"] for e in seen] == list(range(cut, 40))  # only the rest was appended
    # The cut batch was simulated again whole; the batches before it were replayed.
    assert min(i for i, _ in ex2.calls) == batch_of[cut]
    assert engine2.replayed == batch_of[cut]
    # A complete journal replays without simulating anything.
    trace3, _, engine3, ex3 = _halving_search(full_path, 40, resume=True)
    assert ex3.calls == [] and engine3.replayed == 40
    assert np.array_equal(trace3.f, trace.f)


def test_halving_resume_detects_a_changed_record(tmp_path):
    from modrob_drake.optimize import JournalError
    from modrob_drake.optimize.journal import record_line

    path = tmp_path / "j.jsonl"
    _, entries, _, _ = _halving_search(path, 19)
    last = entries[-1]["batch"]
    assert 19 - last >= 2
    lines = path.read_text().splitlines(keepends=True)
    rec = json.loads(lines[1 + last])
    rec["measured"] = rec["measured"] + 1.0  # a record that re-simulation contradicts
    lines[1 + last] = record_line(rec) + "\n"
    path.write_text("".join(lines[:-1]))  # the last batch is now partial: re-simulated
    with pytest.raises(JournalError, match="diverges") as e:
        _halving_search(path, 19, resume=True)
    assert str(path) in str(e.value) and "aside" in str(e.value)


def test_resume_names_the_journal_whose_points_diverge(tmp_path):
    """A journal whose points the optimiser no longer asks for is named, with what to do
    (a study with parallel cells runs many journals at once)."""
    from modrob_drake.optimize import JournalError
    from modrob_drake.optimize.journal import record_line

    path = tmp_path / "j.jsonl"
    _halving_search(path, 19)
    lines = path.read_text().splitlines(keepends=True)
    rec = json.loads(lines[3])
    rec["u"] = [min(1.0, v + 0.01) for v in rec["u"]]  # a point this run does not ask for
    lines[3] = record_line(rec) + "\n"
    path.write_text("".join(lines))
    with pytest.raises(JournalError, match=f"diverges from this run at evaluation "
                                           f"{rec['index']}") as e:
        _halving_search(path, 19, resume=True)
    assert str(path) in str(e.value) and f"move {tmp_path} aside" in str(e.value)


# ---------------------------------------------------------------- halving: real rollouts
def test_real_halving_run_writes_fidelity_and_resumes(tmp_path):
    s = sc.load_scenario(CATERPILLAR)
    args = dict(optimizer="ipop", budget=9, duration=0.9, executor="serial", seed=0,
                progress=False, record=False, holdout_instances=0, popsize=4,
                fidelity="halving", out=tmp_path / "run")
    r = optimize(s, **args)
    assert r.fidelity == "halving" and r.evaluations == 9
    header = json.loads((tmp_path / "run" / "journal.jsonl").read_text().splitlines()[0])
    assert header["config"]["fidelity"]["low_evaluation"]["duration"] == pytest.approx(0.3)
    fids = [e["fidelity"] for e in r.history]
    assert fids[0] == "full" and "low" in fids
    assert r.history[r.best_index]["fidelity"] == "full"
    lows = [e for e in r.history if e["fidelity"] == "low"]
    assert all(row["sim_s"] <= 0.3 + 1e-9 for e in lows for row in e["figures"]["instances"])
    assert r.simulated_s == pytest.approx(simulated_seconds(r.history)) and r.simulated_s > 0
    assert json.loads((tmp_path / "run" / "result.json").read_text())["fidelity"] == "halving"
    again = optimize(s, **args, resume=True)
    assert again.replayed == 9 and again.simulated == 0
    assert again.best_index == r.best_index
    with pytest.raises(ValueError, match="population"):
        optimize(s, **{**args, "optimizer": "powell", "out": tmp_path / "p"})
