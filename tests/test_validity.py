"""Only gaits a robot could use (issue 14 §5): tilt, flight, torque saturation, the rule."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from modrob_drake import scenario as sc
from modrob_drake import validity as vl
from modrob_drake.builder import build
from modrob_drake.cli import main
from modrob_drake.optimize.evaluation import EvalConfig, classify
from modrob_drake.simulate import simulate


def test_tilt_of_rotations():
    R = Rotation.from_euler("y", [[0.0], [30.0], [90.0], [150.0]], degrees=True).as_matrix()
    assert vl.tilt_deg(R) == pytest.approx([0.0, 30.0, 90.0, 150.0])
    # A yaw does not tilt; roll and pitch do alike.
    R = Rotation.from_euler("zx", [[70.0, 40.0]], degrees=True).as_matrix()
    assert vl.tilt_deg(R) == pytest.approx([40.0])


def test_airborne_is_free_fall_of_the_centre_of_mass():
    t = np.arange(0.0, 1.0001, 0.02)
    resting = np.zeros((len(t), 3))
    ballistic = np.column_stack([0.3 + 0 * t, 0 * t, 1.0 - 9.81 * t])  # v of a thrown body
    air, dt = vl.airborne_intervals(t, ballistic)
    assert air.all() and dt.sum() == pytest.approx(1.0)
    assert not vl.airborne_intervals(t, resting)[0].any()
    # Half the weight carried (a = -g/2) is support; 5 % of it is not.
    half = np.column_stack([0 * t, 0 * t, -0.5 * 9.81 * t])
    assert not vl.airborne_intervals(t, half)[0].any()
    light = np.column_stack([0 * t, 0 * t, -0.95 * 9.81 * t])
    assert vl.airborne_intervals(t, light)[0].all()


def test_longest_run_and_torque_share():
    assert vl.longest_run([1, 1, 0, 1, 1, 1, 0], [0.1] * 7) == pytest.approx(0.3)
    assert vl.longest_run([], []) == 0.0
    u = np.array([[3.0, 0.1], [-3.0, 2.9], [1.0, -2.9999]])
    assert vl.torque_limit_share(u, 3.0) == pytest.approx(3 / 6)


def _fig(**kw):
    base = dict(run_time=60.0, max_tilt_deg=20.0, flipped_time=0.0, longest_flip=0.0,
                airborne_time=0.0, longest_flight=0.0)
    return base | kw


def test_the_rule():
    assert vl.check(_fig()) == (True, "")
    assert not vl.check(_fig(flipped_time=0.6, longest_flip=0.6))[0]          # one long flip
    assert not vl.check(_fig(flipped_time=0.7, longest_flip=0.1))[0]          # > 1 % of 60 s
    assert vl.check(_fig(flipped_time=0.5, longest_flip=0.1))[0]
    assert vl.check(_fig(run_time=1.0, flipped_time=0.02, longest_flip=0.02))[0]
    ok, why = vl.check(_fig(airborne_time=0.3, longest_flight=0.3))
    assert not ok and why.startswith("airborne")
    assert not vl.check(_fig(airborne_time=1.3, longest_flight=0.02))[0]      # > 2 % of 60 s
    assert vl.check(_fig(airborne_time=1.1, longest_flight=0.02))[0]


def _caterpillar(frequency, amplitude, phase_lag, duration=6.0):
    return sc.load_scenario(data=(
        "s:\n  formation: {preset: caterpillar-6}\n"
        f"  controller: !IjspeertCpg {{frequency: {frequency}, amplitude: [{amplitude}], "
        f"phase_lag: {phase_lag}}}\n  duration: {duration}\n"))


def _classified(result):
    return classify(result, EvalConfig(objective="speed", duration=result.sim_time), 0.1)


def test_the_preset_gait_is_valid_and_tumbling_or_hopping_gaits_are_not():
    preset = simulate(build(_caterpillar(1.0, 0.5, 1.0)), progress=False)
    v = preset.validity
    assert v["valid"] and v["flipped_time"] == 0.0 and v["airborne_time"] == 0.0
    assert v["max_tilt_deg"] < vl.FLIP_TILT_DEG and v["torque_limit_share"] == 0.0
    assert _classified(preset)["status"] == "ok"

    # 2.5 Hz, 1.5 rad, little lag: the chain throws itself over (CoM 0.4 m high).
    tumble = simulate(build(_caterpillar(2.5, 1.5, 0.3)), progress=False)
    assert tumble.validity["max_tilt_deg"] > 150 and tumble.validity["flipped_time"] > 1.0
    assert tumble.validity["torque_limit_share"] > 0.05  # joints at 3 N·m much of the time
    row = _classified(tumble)
    assert row["status"] == "flipped" and row["f"] == 1.0 and row["flipped_time"] > 1.0
    assert _classified(tumble)["speed"] is not None
    assert classify(tumble, EvalConfig(objective="speed", duration=6.0, validity=False),
                    0.1)["status"] == "ok"

    # Antiphase (lag 3 rad) at the same size bounces: hops without turning over.
    hop = simulate(build(_caterpillar(2.5, 1.5, 3.0)), progress=False)
    assert hop.validity["airborne_time"] > 0.2
    assert _classified(hop)["status"] == "airborne"


def test_score_json_reports_the_validity_figures(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "caterpillar_flat", "--duration", "1.0", "--no-recording", "--quiet",
                 "--out", str(out)]) == 0
    score = json.loads((out / "score.json").read_text())
    for key in ("max_tilt_deg", "flipped_time", "airborne_time", "torque_limit_share", "valid"):
        assert key in score
    assert score["valid"] is True and 0.0 <= score["max_tilt_deg"] < 90.0


def test_a_fixed_base_has_no_validity_figures():
    r = simulate(build(sc.load_scenario("systems/manipulator_wave.yaml")), 0.2, progress=False)
    assert r.validity is None and "max_tilt_deg" not in r.summary()


def test_classify_without_validity_figures_is_unchanged():
    t = np.linspace(0.0, 1.0, 51)
    p = np.column_stack([0.1 * t, 0 * t, 0.05 + 0 * t])
    r = SimpleNamespace(com_p=p, displacement=lambda: 0.1, val_to_route_end=lambda: 4.0,
                        route_W=np.array([[-1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]),
                        score=SimpleNamespace(val=3.0, distance=0.1, mean_speed=0.1))
    assert classify(r, EvalConfig(objective="speed", duration=1.0), 0.1)["status"] == "ok"


@pytest.mark.parametrize("file", ["caterpillar_flat.yaml", "snake_flat.yaml",
                                  "quadruped_flat.yaml", "manipulator_wave.yaml"])
def test_vectorised_tilts_equal_the_plants_pose_sample_by_sample(file):
    """``up_vectors`` (one numpy pass over a log) against ``EvalBodyPoseInWorld``.

    A random log: joint angles over the whole circle and non-unit quaternions
    (Drake normalises them); every body of the formation, a chain, a branching
    tree and a welded base. The rows of R_WB agree to rounding (1e-12), the
    tilts to 1e-12 rad away from 0 and 180 deg (where acos turns a 1-ulp
    difference of R_WB[2, 2] into ~1e-10 deg).
    """
    built = build(sc.load_scenario(f"systems/{file}"))
    plant, mi = built.plant, built.model_instance
    rng = np.random.default_rng(7)
    q = rng.uniform(-np.pi, np.pi, (400, plant.num_positions(mi)))
    if not built.formation.fixed_base:
        q[:, :4] = rng.normal(size=(400, 4)) * rng.uniform(0.5, 2.0, (400, 1))
    q[5] = np.nan                                   # a non-finite sample gives NaN
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(mi)]
    fast = vl.up_vectors(built, q, bodies)
    ctx = plant.CreateDefaultContext()
    for i in range(len(q)):
        if i == 5:
            assert all(np.isnan(u[i]).all() for u in fast)
            continue
        plant.SetPositions(ctx, mi, q[i])
        for u, body in zip(fast, bodies):
            R = plant.EvalBodyPoseInWorld(ctx, body).rotation().matrix()
            np.testing.assert_allclose(u[i], R[2], rtol=0, atol=1e-12)
            tilt = np.arccos(np.clip(R[2, 2], -1, 1))
            if np.radians(1) < tilt < np.radians(179):
                assert abs(np.radians(vl.tilt_deg(R)) - np.arccos(u[i, 2])) < 1e-12
    # The check can fail: the last body's tilt varies from sample to sample.
    assert np.nanstd(fast[-1][:, 2]) > 0.1


def test_vectorised_tilts_fall_back_to_the_plant_for_other_joints(monkeypatch):
    built = build(_caterpillar(1.0, 0.5, 1.0))
    plant, mi = built.plant, built.model_instance
    q = np.random.default_rng(1).uniform(-1, 1, (20, plant.num_positions(mi)))
    bodies = list(vl.tilt_bodies(built).values())
    fast = vl.up_vectors(built, q, bodies)
    monkeypatch.setattr(vl, "_ROTATION_JOINTS", ("quaternion_floating",))   # revolute "unknown"
    slow = vl.up_vectors(built, q, bodies)
    for a, b in zip(fast, slow):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
