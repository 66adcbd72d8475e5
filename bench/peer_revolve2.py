"""The MuJoCo peer in the same run: revolve2's snake_v2 with a CPG brain on flat ground.

    /path/to/revolve2-venv/bin/python bench/peer_revolve2.py [--duration 30] [--repeats 3] [--seed 0]

Runs in a separate virtual environment with revolve2 1.2.4 (MuJoCo 2.3.7):
``pip install revolve2-modular-robot-simulation==1.2.4
revolve2-mujoco-simulator==1.2.4 revolve2-standards==1.2.4``. The scene is
``modular_robots_v2.snake_v2()`` driven by ``BrainCpgNetworkNeighborRandom``
on ``terrains.flat()``, with ``make_standard_batch_parameters`` (1 ms MuJoCo
step, 20 Hz control, 5 Hz sampling), headless, one simulator process.
Prints JSON: ``realtime_factor`` (simulated / wall time, median and runs) and
``cpu_realtime_factor`` (simulated / CPU time of this process and its
children, the figure to trust when other jobs share the cores). Compare with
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


def one_run(duration: float, seed: int) -> tuple[float, float]:
    body = modular_robots_v2.snake_v2()
    brain = BrainCpgNetworkNeighborRandom(body=body, rng=np.random.default_rng(seed))
    scene = ModularRobotScene(terrain=terrains.flat())
    scene.add_robot(ModularRobot(body, brain))
    simulator = LocalSimulator(headless=True, num_simulators=1)
    params = make_standard_batch_parameters(simulation_time=int(duration))
    cpu0, wall0 = _cpu(), time.perf_counter()
    simulate_scenes(simulator=simulator, batch_parameters=params, scenes=scene)
    return duration / (time.perf_counter() - wall0), duration / (_cpu() - cpu0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    runs = [one_run(args.duration, args.seed) for _ in range(max(1, args.repeats))]
    print(json.dumps({"peer": "revolve2 1.2.4 snake_v2 (MuJoCo 2.3.7)",
                      "duration": args.duration,
                      "realtime_factor": statistics.median(r[0] for r in runs),
                      "realtime_factor_runs": [r[0] for r in runs],
                      "cpu_realtime_factor": statistics.median(r[1] for r in runs),
                      "cpu_realtime_factor_runs": [r[1] for r in runs]}, indent=2))


if __name__ == "__main__":
    main()
