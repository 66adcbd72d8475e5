"""Rollout benchmark: realtime factors of plain rollouts against the plant alone, and a time-step study.

    python bench/rollout.py [--duration 30] [--repeats 3] [--cases snake_flat,caterpillar_flat,caterpillar_rough]
                            [--steps 0.0005,0.001,0.002,0.004] [--no-study] [--no-memory]
                            [--time-step DT]

A plain rollout (no camera, no supervisor) replays its gait's set-points from
C++ systems (``modrob_drake.systems.playback``) and computes the centre of
mass after the run from a C++ state log: no Python per plant step or control
period. Per case (snake-8 Ijspeert sidewinding on flat ground; caterpillar-6
Ijspeert on flat ground and on ``rough_small``, hydroelastic patches), the
runs of each repeat are interleaved so that the machine's drift hits them
alike, and the best of ``--repeats`` is kept:

* ``realtime_factor`` / ``cpu_realtime_factor``: the full rollout,
  ``simulate(build(scenario))``, simulated time over wall / this process's
  CPU time of the whole ``simulate`` call (set-point generation, chunked
  checks, centre of mass from the log and the score included);
* ``plant_only_realtime_factor``: the same diagram with every set-point
  prepared beforehand, timed over one ``AdvanceTo`` (CPU): plant, scene graph,
  the C++ set-point source and hold, the C++ logger — the Drake/SAP floor;
* ``fraction_of_plant_only`` = cpu_realtime_factor / plant_only, and
  ``python_share`` = 1 − that fraction;
* ``python_outside_advance_share`` (median over the repeats): within each
  run, the share of its CPU time spent outside ``AdvanceTo`` — the Python
  around the C++ loop; immune to the drift between runs, which makes single
  ``python_share`` figures noisy on this machine (its speed swings by ±20 %
  from run to run) (not for the closed loop, whose Python runs inside it);
* ``closed_loop_cpu_realtime_factor``: the same rollout with the controller's
  Python update, probe and sink in the loop (``build(..., open_loop=False)``,
  what every rollout ran before), and ``bit_identical_to_closed_loop``;
* with the study (snake case): distance / progress / Val / realtime factor at
  dt = 0.5, 1, 2, 4 ms and the default, each distance's relative difference
  to the smallest step's run;
* with memory: peak resident set size [MiB] of one rollout in a fresh process,
  open and closed loop.

Every run starts with an empty set-point cache
(:func:`modrob_drake.systems.playback.clear_setpoint_cache`), so each
rollout generates its gait's set-points itself, as a first rollout of a gait
does (repeats of one scenario in one process would otherwise reuse them).

Prints one JSON object. Issue targets: full ≥ 0.95 × plant-only
(python_share ≤ 0.05) in every case.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402

from modrob_drake.builder import build  # noqa: E402
from modrob_drake.scenario import load_scenario  # noqa: E402
from modrob_drake.simulate import simulate  # noqa: E402
from modrob_drake.systems.playback import (clear_setpoint_cache,  # noqa: E402
                                           prepared_simulator)

CASES = {
    "snake_flat": ROOT / "systems" / "snake_flat.yaml",
    "caterpillar_flat": ROOT / "systems" / "caterpillar_flat.yaml",
    "caterpillar_rough": ROOT / "systems" / "caterpillar_rough_small.yaml",
}


class _AdvanceClock:
    """CPU time spent inside ``Simulator.AdvanceTo`` (the C++ loop) while installed."""

    def __init__(self) -> None:
        self.cpu = 0.0
        self._orig = Simulator.AdvanceTo

    def __enter__(self):
        orig, clock = self._orig, self

        def timed(sim, t):
            c = time.process_time()
            try:
                return orig(sim, t)
            finally:
                clock.cpu += time.process_time() - c

        Simulator.AdvanceTo = timed
        return self

    def __exit__(self, *exc) -> None:
        Simulator.AdvanceTo = self._orig


def full_rollout(path: Path, duration: float, *, open_loop: bool = True,
                 time_step: float | None = None) -> dict:
    """One ``simulate(build(...))``; CPU and wall time of the whole simulate call.

    ``python_outside_advance_share``: the share of that CPU time spent outside
    ``AdvanceTo`` (set-point generation, checks, centre of mass, validity,
    score) — measured within the one run, so the machine's drift between runs
    does not enter it.
    """
    scenario = load_scenario(path)
    if time_step is not None:
        scenario.plant_config.time_step = time_step
    built = build(scenario, open_loop=open_loop)
    clear_setpoint_cache()
    with _AdvanceClock() as clock:
        cpu0, wall0 = time.process_time(), time.perf_counter()
        result = simulate(built, duration, progress=False)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    return {"time_step": scenario.plant_config.time_step,
            "distance": result.score.distance, "progress": result.progress(),
            "val": result.score.val, "realtime_factor": duration / wall,
            "cpu_realtime_factor": duration / cpu, "state": result.state,
            "python_outside_advance_share": 1.0 - clock.cpu / cpu}


def plant_only(path: Path, duration: float, time_step: float | None = None) -> float:
    """CPU realtime factor of the same diagram with its set-points prepared beforehand."""
    scenario = load_scenario(path)
    if time_step is not None:
        scenario.plant_config.time_step = time_step
    sim = prepared_simulator(build(scenario, open_loop=True), duration)
    cpu0 = time.process_time()
    sim.AdvanceTo(duration)
    return duration / (time.process_time() - cpu0)


def peak_rss_mib(path: Path, duration: float, open_loop: bool) -> float:
    """Peak resident memory [MiB] of one rollout in a fresh Python process."""
    code = ("import resource,sys; sys.path.insert(0, %r)\n"
            "from modrob_drake.builder import build\n"
            "from modrob_drake.scenario import load_scenario\n"
            "from modrob_drake.simulate import simulate\n"
            "simulate(build(load_scenario(%r), open_loop=%r), %r, progress=False)\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)"
            % (str(ROOT), str(path), open_loop, duration))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def bench_case(path: Path, duration: float, repeats: int, time_step: float | None = None) -> dict:
    """Interleaved repeats of the open-loop rollout, the closed-loop one and the floor."""
    runs, closed, floors = [], [], []
    for _ in range(max(1, repeats)):
        runs.append(full_rollout(path, duration, time_step=time_step))
        closed.append(full_rollout(path, duration, open_loop=False, time_step=time_step))
        floors.append(plant_only(path, duration, time_step))
    best = max(runs, key=lambda r: r["cpu_realtime_factor"])
    floor = max(floors)
    cpu_rtf = best["cpu_realtime_factor"]
    return {
        "scenario": path.stem, "duration": duration, "time_step": best["time_step"],
        "realtime_factor": max(r["realtime_factor"] for r in runs),
        "realtime_factor_runs": [r["realtime_factor"] for r in runs],
        "cpu_realtime_factor": cpu_rtf,
        "cpu_realtime_factor_runs": [r["cpu_realtime_factor"] for r in runs],
        "plant_only_realtime_factor": floor,
        "plant_only_runs": floors,
        "fraction_of_plant_only": cpu_rtf / floor,
        "python_share": 1.0 - cpu_rtf / floor,
        "python_outside_advance_share": float(np.median(
            [r["python_outside_advance_share"] for r in runs])),
        "closed_loop_cpu_realtime_factor": max(r["cpu_realtime_factor"] for r in closed),
        "closed_loop_python_share": 1.0 - max(r["cpu_realtime_factor"] for r in closed) / floor,
        "bit_identical_to_closed_loop": bool(np.array_equal(best["state"], closed[0]["state"])),
        "distance": best["distance"], "progress": best["progress"], "val": best["val"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", default=",".join(CASES),
                    help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--no-study", action="store_true")
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--time-step", type=float,
                    help="plant time step [s] of the cases' runs (default: each scenario's)")
    ap.add_argument("--steps", default="0.0005,0.001,0.002,0.004",
                    help="time steps [s] of the snake's study, comma-separated (the smallest "
                    "is the reference; the scenario's default is always added)")
    args = ap.parse_args()
    names = [c for c in args.cases.split(",") if c]
    unknown = sorted(set(names) - set(CASES))
    if unknown:
        ap.error(f"unknown case(s) {unknown}; choose from {sorted(CASES)}")
    out = {"cases": {name: bench_case(CASES[name], args.duration, args.repeats,
                                     args.time_step)
                     for name in names}}
    if not args.no_memory:
        path = CASES[names[0]]
        out["peak_rss_mib"] = {"scenario": path.stem,
                               "open_loop": peak_rss_mib(path, args.duration, True),
                               "closed_loop": peak_rss_mib(path, args.duration, False)}
    if not args.no_study:
        path = CASES["snake_flat"]
        default = load_scenario(path).plant_config.time_step
        steps = sorted({float(v) for v in args.steps.split(",") if v} | {default})
        study = [full_rollout(path, args.duration, time_step=dt) for dt in steps]
        ref = study[0]["distance"]
        for row in study:
            row.pop("state")
            row["distance_rel_diff_to_smallest_step"] = abs(row["distance"] - ref) / ref
        out["study"] = study
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
