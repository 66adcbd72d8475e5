"""Early termination of rollouts (issue 14 §4, modrob_drake.early_stop): never one that crosses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from modrob_drake import scenario as sc
from modrob_drake.early_stop import EarlyStop, extend_logs
from modrob_drake.optimize import EvalConfig, ParameterSpace, RolloutWorker

ROOT = Path(__file__).resolve().parents[1]
CATERPILLAR = ROOT / "systems" / "caterpillar_flat.yaml"


def _crossing_scenario():
    """The preset caterpillar on flat ground with a 0.6 m route: it crosses in about 6 s."""
    s = sc.load_scenario(CATERPILLAR)
    s.route.points = [list(p) for p in s.route.points]
    start = np.array(s.route.points[0], dtype=float)
    end = np.array(s.route.points[-1], dtype=float)
    short = start + 0.6 * (end - start) / np.linalg.norm(end - start)
    s.route.points = [start.tolist(), short.tolist()]
    return s


def _workers(s, duration, rules):
    text = sc.dump_scenario(s)
    full = RolloutWorker(text, EvalConfig(objective="val", duration=duration, early_stop=None))
    early = RolloutWorker(text, EvalConfig(objective="val", duration=duration, early_stop=rules))
    return full, early, ParameterSpace(s)


def test_a_crossing_gait_is_never_stopped_and_scores_bit_identically():
    s = _crossing_scenario()
    # Tight rules: a 2 s window, the fall and flip holds and the checks at 0.5 s.
    rules = EarlyStop(window=2.0, min_progress=0.1, fall_hold=0.5, flip_hold=0.5,
                      check_period=0.5)
    full, early, space = _workers(s, 12.0, rules)
    vec = space.controller_vector(space.start_unit())
    a = full.rollout(vec, 0)
    b = early.rollout(vec, 0)
    assert a["status"] == "ok" and a["sim_s"] < 12.0  # it reached the route's end
    assert "stopped_early" not in b
    assert a == b  # every figure, bit for bit


def test_the_preset_climbing_3_cm_stairs_is_never_stopped_and_scores_bit_identically():
    """A crossing on a level with risers (it pauses at each): the default rules leave it alone."""
    from modrob_drake.study.cells import cell_scenario

    s = cell_scenario("caterpillar-6", "stairs_up@0.03", duration=40.0, seed=0)
    full, early, space = _workers(s, 40.0, EarlyStop())
    vec = space.controller_vector(space.start_unit())
    a = full.rollout(vec, 0)
    b = early.rollout(vec, 0)
    assert a["status"] == "ok" and a["sim_s"] < 40.0  # it reached the route's end
    assert "stopped_early" not in b
    assert a == b


def test_a_clamped_robot_is_stopped_early_and_classified_as_the_full_run():
    s = sc.load_scenario(CATERPILLAR)
    rules = EarlyStop(window=2.0)
    full, early, space = _workers(s, 5.0, rules)
    still = space.controller_vector(space.start_unit())
    still[1:7] = 0.0  # zero amplitude: the formation does not move
    a = full.rollout(still, 0)
    b = early.rollout(still, 0)
    assert b["stopped_early"]["rule"] == "stuck" and b["sim_s"] == pytest.approx(2.0)
    assert a["sim_s"] == pytest.approx(5.0)
    assert b["status"] == a["status"] == "stuck"
    assert b["f"] == a["f"]
    # Scored as run to the horizon: T of Val is the full duration.
    assert b["val"] == pytest.approx(a["val"], abs=1e-3)
    assert b["displacement"] == pytest.approx(a["displacement"], abs=1e-3)


def test_the_extension_replays_the_last_window_shifted_by_its_displacement():
    period = 0.5
    t = np.arange(0, 7) * period                   # 0 .. 3 s
    p = np.column_stack([0.01 * t, np.zeros_like(t), 0.05 + 0.0 * t])
    v = np.column_stack([np.full_like(t, 0.01), np.zeros_like(t), np.zeros_like(t)])
    state = np.arange(7)[:, None] * np.ones((1, 2))
    stop = {"replay": 1.0, "drift": True}
    t2, p2, v2, rows = extend_logs(stop, 5.0, period, t, p, v, {"state": state})
    assert np.allclose(t2, np.arange(0, 11) * period)
    # Steady creep replayed: the positions continue on the same line.
    assert np.allclose(p2[:, 0], 0.01 * t2)
    assert np.allclose(v2[:, 0], 0.01)
    assert rows["state"][7:, 0].tolist() == [5, 6, 5, 6]  # the last 2 samples, over and over
    # Nothing to add at the horizon.
    same = extend_logs(stop, 3.0, period, t, p, v, {"state": state})
    assert same[0] is t


@pytest.mark.parametrize("kwargs, word", [
    ({"window": 0.0}, "window"), ({"window": 0.2}, "window"),
    ({"min_progress": -0.1}, "min_progress"), ({"fall_hold": float("nan")}, "fall_hold"),
    ({"flip_hold": -1.0}, "flip_hold"), ({"fall_drop": 0.0}, "fall_drop"),
    ({"check_period": 2.0}, "check_period"), ({"check_period": 0.1}, "check_period"),
    ({"invalid": "yes"}, "invalid"), ({"min_progress": True}, "min_progress"),
    ({"max_wander": 0.0}, "max_wander"), ({"drift": 1}, "drift"),
])
def test_bad_settings_raise_naming_the_option(kwargs, word):
    with pytest.raises(ValueError, match=word):
        EarlyStop(**kwargs)


def test_eval_config_records_the_rules_and_can_turn_them_off():
    with pytest.raises(ValueError, match="early_stop"):
        EvalConfig(objective="val", duration=1.0, early_stop={"window": 5})
    on = EvalConfig(objective="val", duration=1.0, fall_drop=0.03, validity=False)
    assert on.to_dict()["early_stop"]["fall_drop"] == 0.03  # the classifier's fall
    assert on.to_dict()["early_stop"]["invalid"] is False   # no flip rule without validity
    # off: no key, as in a journal written before early termination existed
    assert "early_stop" not in EvalConfig(objective="val", duration=1.0,
                                          early_stop=None).to_dict()


def test_cli_no_early_stop_flags():
    import argparse

    from modrob_drake.optimize.cli import register as reg_opt
    from modrob_drake.study.cli import register as reg_study

    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers()
    reg_opt(sub)
    reg_study(sub)
    assert ap.parse_args(["optimize", "x", "--no-early-stop"]).no_early_stop is True
    assert ap.parse_args(["optimize", "x"]).no_early_stop is False
    assert ap.parse_args(["study", "--out", "o", "--no-early-stop"]).no_early_stop is True


def test_the_replay_without_drift_stays_in_place():
    period = 0.5
    t = np.arange(0, 7) * period
    p = np.column_stack([0.01 * t, np.zeros_like(t), np.zeros_like(t)])
    t2, p2, _, _ = extend_logs({"replay": 1.0, "drift": False}, 5.0, period, t, p, p, {})
    assert p2[7:, 0].tolist() == [p[5, 0], p[6, 0]] * 2


def _posed(built, ctx, z_shift=0.0, flip=False, shift=(0.0, 0.0, 0.0)):
    """Move the formation's base (m0_a) by ``shift`` + ``z_shift`` up, ``flip``: upside down."""
    from pydrake.math import RigidTransform, RotationMatrix

    plant = built.plant
    base = plant.GetBodyByName("m0_a", built.model_instance)
    X = plant.EvalBodyPoseInWorld(ctx, base)
    R = X.rotation().multiply(RotationMatrix.MakeXRotation(np.pi)) if flip else X.rotation()
    plant.SetFreeBodyPose(ctx, base, RigidTransform(
        R, X.translation() + np.asarray(shift) + [0, 0, z_shift]))


@pytest.mark.parametrize("what, rule, at", [("flip", "flipped", 1.0), ("fall", "fallen", 1.5),
                                            ("still", "stuck", 2.0), ("sideways", None, None)])
def test_the_rules_fire_after_their_hold_times(what, rule, at):
    """The monitor on hand-set states (no simulation): each rule, once its time is up."""
    from modrob_drake.builder import build

    built = build(sc.load_scenario(CATERPILLAR))
    plant = built.plant
    ctx = plant.CreateDefaultContext()
    rules = EarlyStop(window=2.0, fall_hold=1.5, flip_hold=1.0)
    mon = rules.monitor(built, 0.25)
    mon.start(ctx)
    if what != "still":
        _posed(built, ctx, z_shift=-0.06 if what == "fall" else 0.0, flip=what == "flip")
    t = 0.0
    while t < 5.0:
        t += 0.25
        if what == "still":  # creeping 4 mm per second along the route: 8 mm per window
            d = built.route_W[-1, :2] - built.route_W[0, :2]
            _posed(built, ctx, shift=np.r_[0.001 * d / np.linalg.norm(d), 0.0])
        if what == "sideways":  # 8 cm/s across the route: no progress, but it is moving
            d = built.route_W[-1, :2] - built.route_W[0, :2]
            _posed(built, ctx, shift=np.r_[0.02 * np.array([-d[1], d[0]]) / np.linalg.norm(d), 0])
        if mon.due(t) and mon.check(t, ctx):
            break
    if rule is None:
        assert mon.stopped is None
        return
    assert mon.stopped is not None and mon.stopped["rule"] == rule
    assert mon.stopped["t"] == pytest.approx(at)
    # the flip rule is off without validity: a robot on its back is then not stopped as flipped
    if what == "flip":
        off = EarlyStop(window=2.0, flip_hold=1.0, invalid=False).monitor(built, 0.25)
        ctx2 = plant.CreateDefaultContext()
        off.start(ctx2)
        _posed(built, ctx2, flip=True)
        assert not any(off.check(tt, ctx2) for tt in (0.5, 1.0, 1.5))


@pytest.mark.parametrize("rules", [EarlyStop(), None])
def test_the_journal_header_records_the_rules(tmp_path, rules):
    import json

    from modrob_drake.optimize import optimize

    out = tmp_path / "run"
    optimize(sc.load_scenario(CATERPILLAR), optimizer="cmaes", budget=1, duration=0.6,
             executor="serial", progress=False, record=False, holdout_instances=0, out=out,
             early_stop=rules)
    lines = [json.loads(x) for x in (out / "journal.jsonl").read_text().splitlines()]
    header = next(x for x in lines if x.get("kind") == "header")
    got = header["config"]["evaluation"].get("early_stop")
    assert got == (None if rules is None else rules.to_dict())
    entry = next(x for x in lines if x.get("kind") == "evaluation" or "objective" in x)
    assert entry["figures"]["sim_s"] == pytest.approx(0.6)


def test_the_open_loop_hands_the_monitor_the_centre_of_mass_it_computed(monkeypatch):
    """One CoM per check (the route-end check's), not a second one; the same stop and figures."""
    from modrob_drake.builder import build
    from modrob_drake.early_stop import StopMonitor
    from modrob_drake.optimize.evaluation import simulate_gait

    s = sc.load_scenario(CATERPILLAR)
    rules = EarlyStop(window=2.0)

    def run():  # zero amplitude: the formation does not move
        return simulate_gait(build(s), np.r_[1.0, np.zeros(12), 1.0], duration=5.0,
                             stop_at_route_end=True, early_stop=rules)

    calls = []
    com = StopMonitor._com
    monkeypatch.setattr(StopMonitor, "_com", lambda self, c: calls.append(1) or com(self, c))
    handed = run()
    assert handed.stopped_early["rule"] == "stuck" and len(calls) == 1   # the start only
    # The same run with the monitor computing every CoM itself (as before).
    check = StopMonitor.check
    monkeypatch.setattr(StopMonitor, "check", lambda self, t, c, com=None: check(self, t, c))
    own = run()
    assert len(calls) > 3
    assert own.stopped_early == handed.stopped_early
    np.testing.assert_array_equal(own.com_p, handed.com_p)
    assert own.score.val == handed.score.val
