"""The MuJoCo peer in the same run: revolve2's snake_v2 with a CPG brain on flat or rugged ground.

    /path/to/revolve2-venv/bin/python bench/peer_revolve2.py [--duration 30] [--repeats 3]
        [--seed 0] [--terrain flat|rugged] [--ruggedness 0.03]

Runs in a separate virtual environment with revolve2 1.2.4 (MuJoCo 2.3.7):
``pip install revolve2-modular-robot-simulation==1.2.4
revolve2-mujoco-simulator==1.2.4 revolve2-standards==1.2.4``. The scene is
``modular_robots_v2.snake_v2()`` driven by ``BrainCpgNetworkNeighborRandom``
on ``terrains.flat()`` or, with ``--terrain rugged``, on revolve2's rugged
height field (``terrains.crater(size=(10, 10), ruggedness=R, curviness=0)``:
Perlin relief up to R metres on a 1 cm grid, a MuJoCo hfield), with
``make_standard_batch_parameters`` (1 ms MuJoCo step, 20 Hz control, 5 Hz
sampling), headless, one simulator process. The rugged ground is the peer's
counterpart of the study's ``rough`` ladder: compare how much each simulator
slows down from flat to rugged ground, not the robots' absolute speeds.
Prints JSON: ``realtime_factor`` (simulated / wall time, median and runs) and
``cpu_realtime_factor`` (simulated / CPU time of this process and its
children, the figure to trust when other jobs share the cores), both over
the whole ``simulate_scenes`` call, and ``marginal_cpu_realtime_factor``:
each run beside a 1 s run of the same scene, (duration − 1 s) / (its CPU −
the 1 s run's), the simulation without the model's compilation. Compare with
``bench/rollout.py``'s snake case only within one run on one machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np
from revolve2.modular_robot import ModularRobot
from revolve2.modular_robot.brain.cpg import BrainCpgNetworkNeighborRandom
from revolve2.modular_robot_simulation import ModularRobotScene, simulate_scenes
from revolve2.simulators.mujoco_simulator import LocalSimulator
from revolve2.standards import modular_robots_v2, terrains
from revolve2.standards.simulation_parameters import make_standard_batch_parameters


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def one_run(duration: float, seed: int, terrain: str = "flat",
            ruggedness: float = 0.03) -> tuple[float, float]:
    """Wall and CPU seconds of one ``simulate_scenes`` call (model compilation included)."""
    body = modular_robots_v2.snake_v2()
    brain = BrainCpgNetworkNeighborRandom(body=body, rng=np.random.default_rng(seed))
    ground = (terrains.flat() if terrain == "flat"
              else terrains.crater(size=(10.0, 10.0), ruggedness=ruggedness, curviness=0.0))
    scene = ModularRobotScene(terrain=ground)
    scene.add_robot(ModularRobot(body, brain))
    simulator = LocalSimulator(headless=True, num_simulators=1)
    params = make_standard_batch_parameters(simulation_time=int(duration))
    cpu0, wall0 = _cpu(), time.perf_counter()
    simulate_scenes(simulator=simulator, batch_parameters=params, scenes=scene)
    return time.perf_counter() - wall0, _cpu() - cpu0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--terrain", choices=("flat", "rugged"), default="flat")
    ap.add_argument("--ruggedness", type=float, default=0.03,
                    help="largest relief of --terrain rugged [m]")
    args = ap.parse_args()
    if not args.ruggedness > 0:
        ap.error(f"--ruggedness must be > 0; got {args.ruggedness}")
    if not args.duration >= 2:
        ap.error(f"--duration must be >= 2 s; got {args.duration}")
    runs, setup = [], []
    for _ in range(max(1, args.repeats)):  # interleaved: each full run beside a 1 s run
        runs.append(one_run(args.duration, args.seed, args.terrain, args.ruggedness))
        setup.append(one_run(1.0, args.seed, args.terrain, args.ruggedness)[1])
    # The 1 s run holds the model compilation (a large hfield takes seconds): the marginal
    # factor is the simulation's own speed, (duration - 1) / (CPU - CPU of the 1 s run).
    marginal = [(args.duration - 1.0) / max(c - s1, 1e-9) for (_, c), s1 in zip(runs, setup)]
    print(json.dumps({"peer": "revolve2 1.2.4 snake_v2 (MuJoCo 2.3.7)",
                      "duration": args.duration, "terrain": args.terrain,
                      "ruggedness": args.ruggedness if args.terrain == "rugged" else None,
                      "realtime_factor": statistics.median(args.duration / r[0] for r in runs),
                      "realtime_factor_runs": [args.duration / r[0] for r in runs],
                      "cpu_realtime_factor": statistics.median(args.duration / r[1]
                                                               for r in runs),
                      "cpu_realtime_factor_runs": [args.duration / r[1] for r in runs],
                      "one_second_run_cpu_s": setup,
                      "marginal_cpu_realtime_factor": statistics.median(marginal),
                      "marginal_cpu_realtime_factor_runs": marginal}, indent=2))


if __name__ == "__main__":
    main()
