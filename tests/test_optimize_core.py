"""Gait optimisation without rollouts: optimisers, parameter space, journal, CLI errors."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from modrob_drake import scenario as sc
from modrob_drake.builder import make_controller, make_formation
from modrob_drake.optimize import (Journal, JournalError, ParameterSpace, available_parameters,
                                   check_objective, minimize, parse_bound, scenario_hash)
from modrob_drake.optimize.optimizers import OPTIMIZERS

ROOT = Path(__file__).resolve().parents[1]
CATERPILLAR = ROOT / "systems" / "caterpillar_flat.yaml"
SNAKE = ROOT / "systems" / "snake_flat.yaml"


def _quadratic(c):
    calls = []

    def f(U):
        calls.append(np.array(U, copy=True))
        return ((np.asarray(U) - c) ** 2).sum(axis=1)
    return f, calls


# ---------------------------------------------------------------- optimisers
@pytest.mark.parametrize("name", OPTIMIZERS)
def test_each_optimizer_improves_a_shifted_quadratic(name):
    c = np.array([0.7, 0.2, 0.55])
    f, calls = _quadratic(c)
    x0 = np.full(3, 0.05)
    f0 = float(((x0 - c) ** 2).sum())
    tr = minimize(name, f, x0, 120, seed=3)
    assert len(tr.f) == 120 and tr.x.shape == (120, 3)
    assert tr.f[0] == pytest.approx(f0)  # evaluation 0 is the start point
    assert tr.best_f < 0.02 * f0
    assert np.all((tr.x >= 0) & (tr.x <= 1))
    # Every evaluated point is new: cache hits cost nothing and are not re-asked.
    pts = np.concatenate(calls)
    assert len(pts) == 120 and len({p.tobytes() for p in pts}) == 120
    assert np.array_equal(tr.best_so_far(), np.minimum.accumulate(tr.f))


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_optimizers_are_seeded_and_budget_prefix_stable(name):
    c = np.array([0.3, 0.8])
    a = minimize(name, _quadratic(c)[0], [0.5, 0.5], 40, seed=7)
    b = minimize(name, _quadratic(c)[0], [0.5, 0.5], 40, seed=7)
    short = minimize(name, _quadratic(c)[0], [0.5, 0.5], 17, seed=7)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.f, b.f)
    assert np.array_equal(a.x[:17], short.x)  # a smaller budget is a prefix
    if name != "powell":  # Powell's first steps do not depend on the seed
        other = minimize(name, _quadratic(c)[0], [0.5, 0.5], 40, seed=8)
        assert not np.array_equal(a.x, other.x)


def test_cmaes_does_not_disturb_numpy_global_random():
    np.random.seed(123)
    expected = np.random.rand(3)
    np.random.seed(123)
    minimize("cmaes", _quadratic(np.array([0.2, 0.4]))[0], [0.5, 0.5], 20, seed=1)
    assert np.array_equal(np.random.rand(3), expected)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_optimizers_in_threads_each_follow_their_seed(name):
    """Runs in threads of one process (the study's parallel cells) ask exactly what each
    asks alone: pycma's draws on numpy's global generator must not interleave. Before
    the lock, every CMA-ES run here drew from the others' states."""
    import sys
    import threading
    import time

    c = np.array([0.3, 0.8, 0.1, 0.5])

    def run(seed):
        def f(U):
            time.sleep(0.001)  # a rollout: the thread waits, the others go on
            return ((np.asarray(U) - c) ** 2).sum(axis=1)
        return minimize(name, f, [0.5] * 4, 60, seed=seed)

    alone = {s: run(s) for s in (1, 2, 3)}
    together: dict = {}
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)  # switch threads as often as possible
    try:
        threads = [threading.Thread(target=lambda s=s: together.__setitem__(s, run(s)))
                   for s in alone]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(old)
    for s, tr in alone.items():
        assert np.array_equal(together[s].x, tr.x) and np.array_equal(together[s].f, tr.f)


@pytest.mark.parametrize("name", ["cmaes", "ipop", "bipop"])
def test_sigma0_sets_how_far_cma_es_searches_from_the_start(name):
    """A smaller sigma0 keeps the first generation near x0; the default is 0.25."""
    from modrob_drake.optimize.optimizers import DEFAULT_SIGMA0

    f = _quadratic(np.array([0.3, 0.8, 0.1, 0.5]))[0]
    x0 = [0.5] * 4
    spread = {}
    for s0 in (0.05, DEFAULT_SIGMA0):
        tr = minimize(name, f, x0, 9, seed=4, sigma0=s0)
        spread[s0] = float(np.abs(tr.x[1:] - 0.5).max())
    assert spread[0.05] < 0.25 < spread[DEFAULT_SIGMA0]
    assert np.array_equal(minimize(name, f, x0, 9, seed=4).x,
                          minimize(name, f, x0, 9, seed=4, sigma0=DEFAULT_SIGMA0).x)
    for bad in (0.0, -0.1, 1.5, True, "0.1"):
        with pytest.raises(ValueError, match="sigma0"):
            minimize(name, f, x0, 5, sigma0=bad)


def test_minimize_rejects_bad_arguments():
    f = _quadratic(np.zeros(2))[0]
    with pytest.raises(ValueError, match="optimizer"):
        minimize("anneal", f, [0.5, 0.5], 10)
    with pytest.raises(ValueError, match="budget"):
        minimize("cmaes", f, [0.5, 0.5], 0)
    with pytest.raises(ValueError, match="seed"):
        minimize("cmaes", f, [0.5, 0.5], 5, seed=-1)
    with pytest.raises(ValueError, match="x0"):
        minimize("ga", f, [np.nan, 0.5], 5)


def test_budget_one_evaluates_only_the_start():
    f, calls = _quadratic(np.zeros(2))
    tr = minimize("ga", f, [0.25, 0.75], 1)
    assert len(tr.f) == 1 and np.array_equal(tr.x[0], [0.25, 0.75])


# ---------------------------------------------------------------- parameter space
def _caterpillar():
    return sc.load_scenario(CATERPILLAR)


def _built_vector(scenario):
    n = make_formation(scenario.formation).num_joints
    return make_controller(scenario.controller, n).params.to_vector()


def test_space_round_trips_through_a_scenario():
    s = _caterpillar()
    space = ParameterSpace(s, names=["frequency", "amplitude_scale", "offset", "phase_lag",
                                     "amplitude_2", "offset_5"])
    assert np.allclose(space.values(space.start_unit()), space.preset_values())
    # The preset vector is reproduced exactly at the start point.
    assert np.array_equal(space.controller_vector(space.start_unit()), _built_vector(s))
    u = np.array([0.9, 0.1, 0.8, 0.3, 0.6, 0.2])
    vals = space.named(u)
    vec = space.controller_vector(u)
    n = 6
    assert vec[0] == pytest.approx(vals["frequency"])
    assert vec[1] == pytest.approx(0.5 * vals["amplitude_scale"])
    assert vec[3] == pytest.approx(vals["amplitude_2"])  # per-joint override
    assert vec[1 + n] == pytest.approx(vals["offset"])
    assert vec[2 * n] == pytest.approx(vals["offset_5"])
    assert vec[-1] == pytest.approx(vals["phase_lag"])
    best = space.scenario_for(u)
    reloaded = sc.load_scenario(data=sc.dump_scenario(best))  # best.yaml loads back
    assert np.array_equal(_built_vector(reloaded), vec)
    assert np.allclose(space.unit(space.values(u)), u)


def test_phase_offsets_scenario_uses_a_phase_scale():
    s = sc.load_scenario(SNAKE)
    space = ParameterSpace(s)
    assert "phase_scale" in space.names and "phase_lag" not in space.names
    u = space.start_unit()
    u[space.names.index("phase_scale")] = 0.25  # scale 0.5 of [0, 2]
    vec = space.controller_vector(u)
    assert vec[-1] == pytest.approx(0.5)
    rebuilt = make_controller(space.scenario_for(u).controller, 8).params
    original = make_controller(s.controller, 8).params
    assert np.allclose(rebuilt.phase_bias, 0.5 * original.phase_bias)
    with pytest.raises(ValueError, match="phase_lag"):
        ParameterSpace(s, names=["phase_lag"])


def test_matsuoka_space():
    s = _caterpillar()
    s.controller = sc.MatsuokaCpg()
    s.validate()
    space = ParameterSpace(s)
    assert space.names == ("tau", "gain_scale", "offset", "coupling")
    u = np.array([0.5, 0.5, 0.5, 0.75])
    vec = space.controller_vector(u)
    got = make_controller(space.scenario_for(u).controller, 6).params.to_vector()
    assert np.allclose(got, vec)
    assert vec[-1] == pytest.approx(1.0)  # coupling at 3/4 of [-2, 2]


def test_space_rejects_bad_names_and_bounds():
    s = _caterpillar()
    with pytest.raises(ValueError, match=r"no parameter 'wobble'.*frequency"):
        ParameterSpace(s, names=["frequency", "wobble"])
    with pytest.raises(ValueError, match="no parameter 'amplitude_6'"):
        ParameterSpace(s, bounds={"amplitude_6": (0.0, 1.0)})
    with pytest.raises(ValueError, match="lower bound must be below"):
        ParameterSpace(s, bounds={"frequency": (2.0, 1.0)})
    with pytest.raises(ValueError, match="lower bound must be below"):
        ParameterSpace(s, bounds={"frequency": (1.0, 1.0)})
    with pytest.raises(ValueError, match="needs lo >= 0"):
        ParameterSpace(s, bounds={"amplitude_scale": (-1.0, 1.0)})
    with pytest.raises(ValueError, match="needs lo > 0"):
        ParameterSpace(s, bounds={"frequency": (0.0, 1.0)})
    with pytest.raises(ValueError, match="not among the optimised"):
        ParameterSpace(s, names=["frequency"], bounds={"offset": (0.0, 0.1)})
    with pytest.raises(ValueError, match="named twice"):
        ParameterSpace(s, names=["frequency", "frequency"])
    # The gait table's keyframes are a space (issue 14 §3); the learned IK has none.
    s.controller = sc.LearnedIk()
    with pytest.raises(ValueError, match="LearnedIk has no optimisable"):
        available_parameters(s)


def test_bounds_extend_the_default_set_and_clip_the_preset():
    s = _caterpillar()
    space = ParameterSpace(s, bounds={"frequency": (1.5, 2.0), "offset_0": (-0.1, 0.1)})
    assert space.names[-1] == "offset_0" and len(space.names) == 5
    assert space.clipped == ("frequency",)
    assert space.values(space.start_unit())[0] == pytest.approx(1.5)


@pytest.mark.parametrize("text", ["frequency", "frequency=1", "frequency=a:b", "=1:2"])
def test_parse_bound_rejects_bad_syntax(text):
    with pytest.raises(ValueError, match="bound"):
        parse_bound(text)


def test_parse_bound():
    assert parse_bound("phase_lag=-3.1:3.1") == ("phase_lag", -3.1, 3.1)


# ---------------------------------------------------------------- objective checks
def test_objective_needs_a_travelling_formation_and_a_route():
    s = sc.load_scenario(ROOT / "systems" / "manipulator_wave.yaml")
    with pytest.raises(ValueError, match="fixed-base"):
        check_objective(s, "speed")
    s = _caterpillar()
    s.route.points = [[1.0, 0.0], [1.0, 0.0]]
    with pytest.raises(ValueError, match="positive horizontal length"):
        check_objective(s, "val")
    s = _caterpillar()
    check_objective(s, "val")
    with pytest.raises(ValueError, match="objective"):
        check_objective(s, "distance")


def test_route_progress_extends_past_the_ends_of_the_route():
    from modrob_drake.optimize.evaluation import route_progress

    route = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert route_progress(route, np.array([0.2, 0.0]), np.array([0.7, 0.1])) == pytest.approx(0.5)
    # Around the corner and 0.5 m past the end of the route: 0.8 + 1 + 0.5.
    assert route_progress(route, np.array([0.2, 0.0]), np.array([1.0, 1.5])) == pytest.approx(2.3)
    # Backwards from the start is negative, not clamped to 0.
    assert route_progress(route, np.array([0.0, 0.0]), np.array([-0.3, 0.0])) == pytest.approx(-0.3)


# ---------------------------------------------------------------- journal
def _header(h="abc"):
    from modrob_drake.optimize.journal import FORMAT

    return {"kind": "header", "format": FORMAT, "scenario_hash": h, "config": {"seed": 0}}


def _entry(i):
    return {"kind": "evaluation", "index": i, "u": [0.1 * i], "objective": -0.01 * i,
            "status": "ok", "figures": {}, "parameters": {}, "scenario_hash": "abc"}


def test_journal_refuses_overwrite_and_checks_hash_and_config(tmp_path):
    path = tmp_path / "journal.jsonl"
    j = Journal.open(path, _header(), resume=False)
    for i in range(3):
        j.append(_entry(i))
    j.close()
    text = path.read_text()
    with pytest.raises(JournalError, match="--resume"):
        Journal.open(path, _header(), resume=False)
    with pytest.raises(JournalError, match="another scenario"):
        Journal.open(path, _header("xyz"), resume=True)
    other = _header()
    other["config"] = {"seed": 1}
    with pytest.raises(JournalError, match="seed"):
        Journal.open(path, other, resume=True)
    assert path.read_text() == text  # nothing overwritten
    again = Journal.open(path, _header(), resume=True)
    assert [e["index"] for e in again.entries] == [0, 1, 2]


def test_journal_drops_a_line_cut_by_a_kill(tmp_path):
    path = tmp_path / "journal.jsonl"
    j = Journal.open(path, _header(), resume=False)
    for i in range(2):
        j.append(_entry(i))
    j.close()
    with open(path, "a") as fh:
        fh.write('{"kind": "evaluation", "index": 2, "u": [0.')
    j = Journal.open(path, _header(), resume=True)
    assert len(j.entries) == 2
    j.append(_entry(2))
    j.close()
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert [r.get("index") for r in lines] == [None, 0, 1, 2]
    # A corrupt line in the middle is an error, not silently dropped.
    path.write_text(path.read_text().replace('"index":1', '"index":1,,'))
    with pytest.raises(JournalError, match="not JSON"):
        Journal.open(path, _header(), resume=True)


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace('"objective":-0.01', '"objective":-99.0'), "line 3 fails its checksum"),
    (lambda t: t.replace(t.splitlines()[2], "42"), "line 3 is not a journal record"),
    (lambda t: t.replace('"format":2', '"format":1'), "journal format 1"),
])
def test_journal_refuses_edited_or_foreign_lines(tmp_path, edit, words):
    path = tmp_path / "journal.jsonl"
    j = Journal.open(path, _header(), resume=False)
    for i in range(3):
        j.append(_entry(i))
    j.close()
    path.write_text(edit(path.read_text()))
    with pytest.raises(JournalError, match=words):
        Journal.open(path, _header(), resume=True)


def test_scenario_hash_changes_with_the_scenario():
    s = _caterpillar()
    a = scenario_hash(sc.dump_scenario(s))
    s.duration = 3.0
    assert scenario_hash(sc.dump_scenario(s)) != a


# ---------------------------------------------------------------- CLI errors
def _run_cli(argv):
    from modrob_drake.cli import CliError
    from modrob_drake.optimize.cli import register

    parser = argparse.ArgumentParser(prog="modrob")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["optimize"] + argv)
    try:
        return args.func(args), None
    except CliError as e:
        return e.code, str(e)


@pytest.mark.parametrize("extra, message", [
    (["--bound", "frequency=2:1"], "lower bound must be below"),
    (["--bound", "frequency"], "NAME=LO:HI"),
    (["--params", "frequency,wobble"], "no parameter 'wobble'"),
    (["--budget", "0"], "--budget must be >= 1"),
    (["--instances", "0"], "instances"),
    (["--duration", "-1"], "duration"),
    (["--executor", "serial", "--address", "auto"], "address"),
])
def test_cli_bad_input_is_one_error_and_writes_nothing(tmp_path, extra, message):
    out = tmp_path / "out"
    argv = [str(CATERPILLAR), "--budget", "3", "--out", str(out), "--quiet"] + extra
    code, err = _run_cli(argv)
    assert code == 2 and message in err and "\n" not in err
    assert not out.exists()


def test_cli_val_on_a_fixed_base_formation_is_an_error(tmp_path):
    out = tmp_path / "out"
    code, err = _run_cli([str(ROOT / "systems" / "manipulator_wave.yaml"), "--budget", "2",
                          "--objective", "val", "--out", str(out)])
    assert code == 2 and "fixed-base" in err and not out.exists()


def test_cli_refuses_an_existing_journal_and_a_foreign_one(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    journal = out / "journal.jsonl"
    from modrob_drake.optimize.journal import record_line

    journal.write_text(record_line(_header("0" * 64)) + "\n")
    before = journal.read_text()
    code, err = _run_cli([str(CATERPILLAR), "--budget", "2", "--out", str(out)])
    assert code == 2 and "--resume" in err
    code, err = _run_cli([str(CATERPILLAR), "--budget", "2", "--out", str(out), "--resume"])
    assert code == 2 and "another scenario" in err
    assert journal.read_text() == before and sorted(p.name for p in out.iterdir()) == [
        "journal.jsonl"]


def test_cli_list_params(capsys):
    code, err = _run_cli([str(CATERPILLAR), "--list-params"])
    assert code == 0 and err is None
    out = capsys.readouterr().out
    assert "* frequency" in out and "amplitude_5" in out and "phase_scale" not in out
    assert math.isfinite(float(out.split("[")[1].split(",")[0]))
