"""Rollout benchmark: realtime factor of snake-8 (Ijspeert CPG, flat ground), and a time-step study.

    python bench/rollout.py [--duration 30] [--scenario systems/snake_flat.yaml] [--repeats 3]
                            [--steps 0.0005,0.001,0.002,0.004]

Prints one JSON object: ``realtime_factor`` (best of ``--repeats`` runs at the
scenario's default time step, no recording, single process), ``time_step``,
``cpu_realtime_factor`` (simulated time over this process's CPU time — the
figure to trust when other jobs share the cores), ``distance`` (CoM path length), ``progress`` (along the route), and ``study``:
distance / progress / Val / realtime factor at dt = 0.5, 1, 2, 4 ms (or
``--steps``, seconds, comma-separated) and the default, with each distance's relative difference to the smallest step's run (0.5 ms by default),
``distance_rel_diff_to_smallest_step``;
``plant_only_realtime_factor``: the same plant, ground and formation driven by
the CPG's set-points replayed from a C++ ``TrajectorySource`` (no Python
system in the diagram), i.e. the Drake/SAP floor of this rollout, and
``python_share`` = 1 − full / plant-only CPU time ratio.
Issue target: >= 21x realtime at the default step, with that step's distance
within 10 % of the 0.5 ms run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import time  # noqa: E402

from pydrake.multibody.plant import AddMultibodyPlant  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource  # noqa: E402
from pydrake.trajectories import PiecewisePolynomial  # noqa: E402

from modrob_drake.builder import (_add_flat_ground, add_formation, build,  # noqa: E402
                                  formation_start_pose, make_controller, make_formation)
from modrob_drake.scenario import load_scenario  # noqa: E402
from modrob_drake.simulate import simulate  # noqa: E402


def rollout(path: Path, duration: float, time_step: float | None = None) -> dict:
    scenario = load_scenario(path)
    if time_step is not None:
        scenario.plant_config.time_step = time_step
    result = simulate(build(scenario), duration, progress=False)
    return {"time_step": scenario.plant_config.time_step,
            "distance": result.score.distance, "progress": result.progress(),
            "displacement": result.displacement(), "val": result.score.val,
            "realtime_factor": result.realtime_factor, "wall_time": result.wall_time,
            "cpu_realtime_factor": duration / result.cpu_time}


def plant_only(path: Path, duration: float) -> dict:
    """CPU realtime factor of the plant alone, its set-points replayed by a C++ source.

    The scenario's controller is simulated on its own first and its
    ``desired_state`` output logged at its update period; a diagram of plant +
    flat ground + formation + ``TrajectorySource`` (zero-order hold) then runs
    with no Python in the loop. The motion is the same gait, not bit-identical
    (the replay's sample alignment differs), so only the timing is reported.
    """
    scenario = load_scenario(path)
    if scenario.terrain.preset or scenario.terrain.spec_file:
        raise ValueError("plant_only compares flat-ground scenarios only")
    formation = make_formation(scenario.formation)
    b = DiagramBuilder()
    ctrl = b.AddSystem(make_controller(scenario.controller, formation.num_joints))
    logger = LogVectorOutput(ctrl.get_output_port(0), b, ctrl.update_period)
    sim = Simulator(b.Build())
    sim.AdvanceTo(duration + 2 * ctrl.update_period)
    log = logger.FindLog(sim.get_context())
    source = PiecewisePolynomial.ZeroOrderHold(log.sample_times(), log.data())
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlant(scenario.plant_config, b)
    _add_flat_ground(plant, scenario.ground.mu)
    instance = add_formation(plant, formation, formation_start_pose(formation, scenario.formation))
    plant.Finalize()
    src = b.AddSystem(TrajectorySource(source))
    b.Connect(src.get_output_port(), plant.get_desired_state_input_port(instance))
    sim = Simulator(b.Build())
    sim.Initialize()
    start = time.process_time()
    sim.AdvanceTo(duration)
    return {"cpu_realtime_factor": duration / (time.process_time() - start)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "systems" / "snake_flat.yaml"))
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-study", action="store_true")
    ap.add_argument("--steps", default="0.0005,0.001,0.002,0.004",
                    help="time steps [s] of the study, comma-separated (the smallest is the "
                    "reference; the scenario's default is always added)")
    args = ap.parse_args()
    path = Path(args.scenario)
    runs = [rollout(path, args.duration) for _ in range(max(1, args.repeats))]
    best = max(runs, key=lambda r: r["realtime_factor"])
    out = {"scenario": path.stem, "duration": args.duration,
           "realtime_factor": best["realtime_factor"],
           "realtime_factor_runs": [r["realtime_factor"] for r in runs],
           "cpu_realtime_factor": max(r["cpu_realtime_factor"] for r in runs),
           "time_step": best["time_step"], "distance": best["distance"],
           "progress": best["progress"], "val": best["val"]}
    floor = max(plant_only(path, args.duration)["cpu_realtime_factor"]
                for _ in range(max(1, args.repeats)))
    out["plant_only_realtime_factor"] = floor
    out["python_share"] = 1.0 - out["cpu_realtime_factor"] / floor
    if not args.no_study:
        steps = sorted({float(v) for v in args.steps.split(",") if v} | {best["time_step"]})
        study = [rollout(path, args.duration, dt) for dt in steps]
        ref = study[0]["distance"]
        for row in study:
            row["distance_rel_diff_to_smallest_step"] = abs(row["distance"] - ref) / ref
        out["study"] = study
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
