"""Tests of the motion-optimality score (SPEC §5, eqs. 16–21)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from modrob_drake.metrics import (
    MotionScore,
    distance_to_route,
    motion_score,
    weighted_val,
)

ROUTE_X10 = np.array([[0.0, 0.0], [10.0, 0.0]])

PARAMS = dict(d_max=0.2, piece_duration=1.0, v_max=0.05, num_windows=5, a_max=0.1)


def _line(t, speed, y=0.0, z=0.3):
    return np.column_stack([speed * t, np.full_like(t, y), np.full_like(t, z)])


# --------------------------------------------------------------------------- geometry


def test_route_length_is_the_scores_L_base_and_the_run_results():
    """One route length (modrob_drake.route): the score's L_base, RunResult's, the study's."""
    from modrob_drake.route import route_length, route_segment_lengths
    from modrob_drake.simulate import route_completion_index

    route = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 1.0], [3.0, 4.0, 5.0], [6.5, 0.5, 0.0]])
    np.testing.assert_array_equal(route_segment_lengths(route),
                                  np.hypot([3.0, 0.0, 3.5], [4.0, 0.0, -3.5]))
    assert route_length(route) == pytest.approx(5.0 + math.hypot(3.5, 3.5), abs=1e-15)
    t = np.linspace(0.0, 1.0, 11)
    p = np.column_stack([3.0 * t, 4.0 * t, np.zeros_like(t)])
    assert motion_score(t, p, route, 1.0, **PARAMS).route_length == route_length(route)
    # the route counts as completed only within 2 cm of its length along it
    assert route_completion_index(p, route) is None
    end = np.vstack([p, [[6.5, 0.5, 0.0]]])
    assert route_completion_index(end, route) == len(end) - 1
    with pytest.raises(ValueError, match="L_base > 0"):
        motion_score(t, p, np.zeros((2, 2)), 1.0, **PARAMS)


def test_distance_uses_segments_not_vertices():
    route = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    d, s = distance_to_route(np.array([[5.0, 1.0, 7.0], [11.0, 4.0, 0.0], [-3.0, 4.0, 0.0]]), route)
    np.testing.assert_allclose(d, [1.0, 1.0, 5.0])
    np.testing.assert_allclose(s, [5.0, 14.0, 0.0])


def test_distance_blocks_agree_with_direct_loop(monkeypatch):
    import modrob_drake.metrics as metrics
    rng = np.random.default_rng(3)
    route = np.cumsum(rng.normal(size=(7, 2)), axis=0)
    q = rng.normal(scale=3.0, size=(50, 2))
    monkeypatch.setattr(metrics, "_BLOCK_ELEMENTS", 13)   # many tiny blocks
    d_blk, s_blk = distance_to_route(q, route)
    monkeypatch.undo()
    d_ref = []
    for x in q:
        best = math.inf
        for a, b in zip(route[:-1], route[1:]):
            u = np.clip(np.dot(x - a, b - a) / np.dot(b - a, b - a), 0, 1)
            best = min(best, float(np.linalg.norm(x - (a + u * (b - a)))))
        d_ref.append(best)
    np.testing.assert_allclose(d_blk, d_ref, atol=1e-12)
    d_one, s_one = distance_to_route(q, route)
    np.testing.assert_allclose(s_blk, s_one)


# --------------------------------------------------------------------------- whole score


def test_straight_run_at_target_speed_scores_only_time():
    t = np.linspace(0.0, 10.0, 501)
    score = motion_score(t, _line(t, 1.0), ROUTE_X10, 1.0, **PARAMS)
    assert score.tr == 0.0
    assert score.v_tr == 0.0
    assert score.a_tr == 0.0
    assert score.num_excursions == 0
    assert score.val == score.total_time == pytest.approx(10.0)
    assert score.piece_speeds.shape == (10,)
    np.testing.assert_allclose(score.piece_speeds, 1.0, atol=1e-12)
    assert score.distance == pytest.approx(10.0)
    assert score.mean_speed == pytest.approx(1.0)
    assert score.route_length == pytest.approx(10.0)


def test_one_known_excursion():
    t = np.arange(11.0)
    y = np.array([0, 0, 0, 0.5, 0.5, 0.5, 0, 0, 0, 0, 0])
    p = np.column_stack([t, y, np.zeros_like(t)])
    score = motion_score(t, p, ROUTE_X10, 1.0, **PARAMS)
    assert score.num_excursions == 1
    (e,) = score.excursions
    assert (e.exit_index, e.return_index, e.closed_at_end) == (3, 6, False)
    L, R, D = 3.0, 2.0 + math.sqrt(1.0 + 0.25), 0.5
    assert e.L_t == pytest.approx(L)
    assert e.R_t == pytest.approx(R)
    assert e.D_t == pytest.approx(D)
    assert score.tr == pytest.approx((L + abs(R - L)) / 10.0 * D)


def test_two_excursions_average_their_depths():
    t = np.arange(11.0)
    y = np.array([0, 0.5, 0.1, 0, 0, -1.0, -1.5, 0, 0, 0, 0])
    p = np.column_stack([t, y, np.zeros_like(t)])
    score = motion_score(t, p, ROUTE_X10, 1.0, **PARAMS)
    assert [(e.exit_index, e.return_index) for e in score.excursions] == [(1, 2), (5, 7)]
    L1, R1, D1 = 1.0, math.hypot(1.0, 0.4), 0.5
    L2, R2, D2 = 2.0, math.hypot(1.0, 0.5) + math.hypot(1.0, 1.5), 1.25
    expected = (L1 + abs(R1 - L1) + L2 + abs(R2 - L2)) / 10.0 * (D1 + D2) / 2
    assert score.tr == pytest.approx(expected)


def test_samples_at_threshold_neither_open_nor_close():
    t = np.arange(8.0)
    d_max = 0.25   # exactly representable so d == d_max holds exactly
    y = np.array([0, d_max, 0.5, d_max, 0.5, 0.1, d_max, 0])
    p = np.column_stack([t, y, np.zeros_like(t)])
    score = motion_score(t, p, ROUTE_X10, 1.0, **{**PARAMS, "d_max": d_max})
    (e,) = score.excursions
    assert (e.exit_index, e.return_index) == (2, 5)
    assert e.D_t == pytest.approx(0.5)          # only the samples with d > d_max


def test_open_excursion_closes_at_last_sample():
    t = np.arange(11.0)
    y = np.array([0, 0, 0, 0, 0, 0, 0, 0, 0.4, 0.6, 0.8])
    p = np.column_stack([t, y, np.zeros_like(t)])
    score = motion_score(t, p, ROUTE_X10, 1.0, **PARAMS)
    (e,) = score.excursions
    assert (e.exit_index, e.return_index, e.closed_at_end) == (8, 10, True)
    L, R, D = 2.0, 2 * math.hypot(1.0, 0.2), 0.6
    assert e.L_t == pytest.approx(L)
    assert e.R_t == pytest.approx(R)
    assert e.D_t == pytest.approx(D)
    assert score.tr == pytest.approx((L + abs(R - L)) / 10.0 * D)


def test_excursion_on_last_sample_only():
    t = np.arange(5.0)
    p = np.column_stack([t, [0, 0, 0, 0, 0.7], np.zeros(5)])
    (e,) = motion_score(t, p, ROUTE_X10, 1.0, **PARAMS).excursions
    assert (e.exit_index, e.return_index, e.L_t, e.R_t) == (4, 4, 0.0, 0.0)
    assert e.D_t == pytest.approx(0.7)


def test_one_known_speed_deviation_with_interpolated_piece_ends():
    # x(t) = t on [0, 2], speed 2 on [2, 3], speed 1 after; samples every 0.2 s.
    t = np.round(np.arange(0.0, 4.0 + 1e-9, 0.2), 12)
    x = np.where(t <= 2, t, np.where(t <= 3, 2 + 2 * (t - 2), 4 + (t - 3)))
    p = np.column_stack([x, np.zeros_like(t), np.zeros_like(t)])
    prm = {**PARAMS, "v_max": 0.5}
    # Pieces of 1 s: speeds 1, 1, 2, 1 -> one deviation of 1.
    s1 = motion_score(t, p, ROUTE_X10, 1.0, **prm)
    np.testing.assert_allclose(s1.piece_speeds, [1, 1, 2, 1], atol=1e-12)
    assert s1.v_tr == pytest.approx(1.0)
    # Pieces of 1.5 s (edges 0, 1.5, 3.0 not all samples): 1.5/1.5, (4-1.5)/1.5.
    s2 = motion_score(t, p, ROUTE_X10, 1.0, **{**prm, "piece_duration": 1.5})
    np.testing.assert_allclose(s2.piece_speeds, [1.0, 2.5 / 1.5], atol=1e-12)
    assert s2.v_tr == pytest.approx(2.5 / 1.5 - 1.0)
    # A tolerance above the deviation removes it.
    assert motion_score(t, p, ROUTE_X10, 1.0, **{**prm, "v_max": 1.5}).v_tr == 0.0


def test_piece_count_tolerates_rounding_and_long_pieces():
    t = np.linspace(0.0, 0.3, 31)
    p = _line(t, 1.0)
    assert motion_score(t, p, ROUTE_X10, 1.0, **{**PARAMS, "piece_duration": 0.1}).piece_speeds.shape == (3,)
    s = motion_score(t, p, ROUTE_X10, 5.0, **{**PARAMS, "piece_duration": 1.0})
    assert s.piece_speeds.shape == (0,) and s.v_tr == 0.0


def test_known_acceleration_window_and_closed_last_window():
    t = np.linspace(0.0, 10.0, 101)
    accel = np.zeros_like(t)
    accel[(t >= 2) & (t < 3)] = 3.0
    accel[(t >= 3) & (t < 4)] = 1.0
    accel[-1] = 42.0                      # t = 10 belongs to the last, closed window
    score = motion_score(t, _line(t, 1.0), ROUTE_X10, 1.0, **{**PARAMS, "a_max": 1.5}, accel=accel)
    np.testing.assert_allclose(score.window_starts, [0, 2, 4, 6, 8])
    np.testing.assert_array_equal(score.window_counts, [20, 20, 20, 20, 21])
    np.testing.assert_allclose(score.window_means, [0, 2.0, 0, 0, 2.0])
    assert score.a_tr == pytest.approx(4.0)
    raised = motion_score(t, _line(t, 1.0), ROUTE_X10, 1.0, **{**PARAMS, "a_max": 2.5}, accel=accel)
    assert raised.a_tr == 0.0


def test_empty_windows_are_skipped():
    t = np.array([0.0, 0.1, 9.9, 10.0])
    accel = np.array([5.0, 5.0, 5.0, 5.0])
    score = motion_score(t, _line(t, 1.0), ROUTE_X10, 1.0, **PARAMS, accel=accel)
    np.testing.assert_array_equal(score.window_counts, [2, 0, 0, 0, 2])
    assert np.isnan(score.window_means[1:4]).all()
    assert score.a_tr == pytest.approx(10.0)
    d = score.to_dict()
    assert d["window_means"][1] is None
    json.dumps(d)


def test_acceleration_from_positions_when_not_given():
    t = np.linspace(0.0, 4.0, 401)
    a = 0.8
    p = np.column_stack([0.5 * a * t**2, np.zeros_like(t), np.zeros_like(t)])
    score = motion_score(t, p, ROUTE_X10, 1.0, **{**PARAMS, "num_windows": 4, "a_max": 0.5})
    np.testing.assert_allclose(score.window_means, a, rtol=2e-2)
    assert score.a_tr == pytest.approx(4 * a, rel=2e-2)


def test_val_is_sum_and_weighted_val():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.01, 0.05, size=400))
    p = np.column_stack([t, 0.4 * np.sin(t), 0.01 * rng.normal(size=t.size)])
    score = motion_score(t, p, ROUTE_X10, 1.3, **PARAMS)
    assert score.tr > 0 and score.v_tr > 0 and score.a_tr > 0
    assert score.val == score.tr + score.v_tr + score.a_tr + score.total_time
    assert score.total_time == t[-1] - t[0]
    assert weighted_val(score, {}) == score.val
    w = {"tr": 2.0, "v_tr": 0.5, "a_tr": 0.0, "total_time": 0.1}
    assert weighted_val(score, w) == pytest.approx(
        2 * score.tr + 0.5 * score.v_tr + 0.1 * score.total_time)
    with pytest.raises(ValueError, match="unknown"):
        weighted_val(score, {"speed": 1.0})
    with pytest.raises(ValueError, match="weights"):
        weighted_val(score, {"tr": -1.0})
    d = score.to_dict()
    assert json.loads(json.dumps(d))["val"] == score.val
    assert len(d["excursions"]) == score.num_excursions


def test_score_is_frozen():
    t = np.linspace(0.0, 2.0, 21)
    score = motion_score(t, _line(t, 1.0), ROUTE_X10, 1.0, **PARAMS)
    assert isinstance(score, MotionScore)
    with pytest.raises(AttributeError):
        score.val = 0.0
    with pytest.raises(ValueError):
        score.piece_speeds[0] = 3.0


def test_large_input_runs():
    n = 100_000
    t = np.linspace(0.0, 100.0, n)
    route = np.column_stack([np.linspace(0, 100, 200), 3 * np.sin(np.linspace(0, 6, 200))])
    p = np.column_stack([t, 3 * np.sin(0.06 * t) + 0.3 * np.sin(t), np.zeros(n)])
    score = motion_score(t, p, route, 1.0, **{**PARAMS, "num_windows": 50})
    assert score.window_counts.sum() == n
    assert math.isfinite(score.val)


# --------------------------------------------------------------------------- validation


def _good():
    t = np.linspace(0.0, 2.0, 21)
    return dict(t=t, p=_line(t, 1.0), route=ROUTE_X10, target_speed=1.0, **PARAMS)


@pytest.mark.parametrize("field, value", [
    ("t", np.array([0.0])),
    ("t", np.array([0.0, 1.0, 1.0] + [2.0] * 18)),
    ("t", np.linspace(2.0, 0.0, 21)),
    ("t", np.full((21, 1), 1.0)),
    ("p", np.zeros((21, 2))),
    ("p", np.zeros((20, 3))),
    ("p", np.full((21, 3), np.nan)),
    ("route", np.zeros((1, 2))),
    ("route", np.zeros((3, 4))),
    ("route", np.zeros((3, 2))),
    ("route", [[0.0, 0.0], [np.inf, 0.0]]),
    ("target_speed", -1.0),
    ("d_max", 0.0),
    ("d_max", float("nan")),
    ("piece_duration", -0.5),
    ("v_max", -0.1),
    ("a_max", -0.1),
    ("num_windows", 0),
    ("num_windows", 2.5),
    ("num_windows", True),
    ("accel", np.zeros(20)),
    ("accel", -np.ones(21)),
])
def test_bad_inputs_raise_naming_the_argument(field, value):
    kwargs = _good()
    kwargs[field] = value
    with pytest.raises(ValueError, match=rf"^{field}\b"):
        motion_score(kwargs.pop("t"), kwargs.pop("p"), kwargs.pop("route"),
                     kwargs.pop("target_speed"), **kwargs)


def test_t_with_two_samples_is_enough():
    s = motion_score(np.array([0.0, 1.0]), _line(np.array([0.0, 1.0]), 1.0), ROUTE_X10, 1.0, **PARAMS)
    assert s.total_time == 1.0 and s.piece_speeds.shape == (1,)


# --------------------------------------------------------------------------- invariance


def _random_case(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 8))
    route = np.cumsum(rng.uniform(-3, 3, size=(m, 2)), axis=0)
    n = int(rng.integers(20, 300))
    t = np.cumsum(rng.uniform(0.01, 0.1, size=n))
    p = np.column_stack([np.cumsum(rng.normal(scale=0.2, size=(n, 2)), axis=0) + route[0],
                         rng.normal(scale=0.05, size=n)])
    kw = dict(d_max=float(rng.uniform(0.1, 1.0)), piece_duration=float(rng.uniform(0.1, 2.0)),
              v_max=float(rng.uniform(0.0, 1.0)), num_windows=int(rng.integers(1, 8)),
              a_max=float(rng.uniform(0.0, 20.0)))
    return t, p, route, float(rng.uniform(0.0, 3.0)), kw


def _far_from_thresholds(t, p, route, speed, kw, score, margin=1e-6):
    d, _ = distance_to_route(p, route)
    ok = np.all(np.abs(d - kw["d_max"]) > margin)
    ok &= np.all(np.abs(np.abs(speed - score.piece_speeds) - kw["v_max"]) > margin)
    means = score.window_means[~np.isnan(score.window_means)]
    ok &= np.all(np.abs(means - kw["a_max"]) > margin * max(1.0, kw["a_max"]))
    return bool(ok)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       angle=st.floats(-math.pi, math.pi),
       shift=st.tuples(*[st.floats(-50.0, 50.0)] * 3))
def test_score_invariant_to_rigid_motion_about_vertical(seed, angle, shift):
    t, p, route, speed, kw = _random_case(seed)
    base = motion_score(t, p, route, speed, **kw)
    assume(_far_from_thresholds(t, p, route, speed, kw, base))
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    p2 = p @ rot.T + np.asarray(shift)
    route2 = route @ rot[:2, :2].T + np.asarray(shift[:2])
    moved = motion_score(t, p2, route2, speed, **kw)
    assert moved.num_excursions == base.num_excursions
    assert [(e.exit_index, e.return_index) for e in moved.excursions] == \
        [(e.exit_index, e.return_index) for e in base.excursions]
    for name in ("tr", "v_tr", "a_tr", "total_time", "val", "distance", "route_length"):
        assert getattr(moved, name) == pytest.approx(getattr(base, name), rel=1e-6, abs=1e-6), name
    np.testing.assert_allclose(moved.piece_speeds, base.piece_speeds, rtol=1e-6, atol=1e-9)


def test_every_sample_off_route_is_one_open_excursion():
    t = np.arange(4.0)
    p = np.column_stack([t, np.full(4, 0.5), np.zeros(4)])
    (e,) = motion_score(t, p, ROUTE_X10, 1.0, **PARAMS).excursions
    assert (e.exit_index, e.return_index, e.closed_at_end) == (0, 3, True)
    assert (e.L_t, e.R_t, e.D_t) == pytest.approx((3.0, 3.0, 0.5))
