"""Study-search benchmark (issue 14 §4): today's cell search against the stronger one, in one run.

    python bench/study.py [--formation caterpillar-9] [--terrain stairs_up@0.06]
        [--duration 60] [--instances 1] [--seed 0] [--workers 2]
        [--baseline-budget 40] [--baseline-optimizer cmaes] [--baseline-space default]
        [--new-budget 200] [--new-optimizer bipop] [--new-space shape]
        [--fidelity halving] [--low-fraction 0.333] [--promote 0.333]
        [--early-stop] [--holdout 0] [--out out/bench_study]

Both searches optimise one study cell exactly as ``modrob study`` does
(:func:`modrob_drake.study.cells.cell_scenario`: the formation's preset gait on
the terrain, objective Val with T to the route's end, ``--instances`` training
instances, the process executor with ``--workers``); the caterpillar-9 on
``stairs_up@0.06`` (the (1;3) ladder level the issue calls stairs_up_large,
6 cm steps) by default. "baseline" is today's study cell: CMA-ES, budget 40,
the 4-number ``default`` space, every evaluation at full horizon. "new" is
IPOP/BIPOP-CMA-ES, successive halving (:mod:`modrob_drake.optimize.fidelity`)
and a richer space with a bigger budget. ``--early-stop`` turns on early
termination of stuck rollouts in "new" where this build's
``OptimizeSettings`` has an ``early_stop`` field (the baseline runs without
it, as today); elsewhere it is an error.

Prints one JSON object: ``settings`` and, for ``baseline`` and ``new``:

* ``evaluations`` (the budget counts evaluations: candidates proposed) and
  ``rollouts`` (instance rollouts at any fidelity);
* ``simulated_s`` and ``simulated_s_per_evaluation`` (seconds actually
  simulated, both rungs: a rollout stops at the route's end);
* ``cpu_s``: CPU seconds of this process and its worker processes during the
  search (``time.process_time`` + ``RUSAGE_CHILDREN``; a search's pool is
  shut down, its workers reaped, before it is read), ``wall_s``;
  ``evaluations_per_cpu_hour``;
* ``first_crossing``: the first full-fidelity evaluation that crosses — every
  training instance reached the route's end (``route_completed``) and the
  gait is valid (status ``ok``) — with its evaluation index, the evaluations
  (index + 1) and the simulated seconds up to it, the wall seconds to it
  (measured when its journal line was written) and the CPU seconds to it,
  estimated as the simulated seconds up to it times the search's CPU seconds
  per simulated second; null if none crossed;
* ``best_val``: the best Val found (training instances, full fidelity), its
  evaluation and status; with ``--holdout H``, the best gait re-scored on H
  held-out instances (:func:`modrob_drake.study.cells.rescore`: success =
  reached the route's end).

``ratios`` gives new / baseline for evaluations per CPU-hour and for CPU
seconds to the first crossing. Wall-clock figures are only as clean as the
machine: ``load_average`` is printed before and after.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from modrob_drake.optimize import OptimizeSettings, optimize  # noqa: E402
from modrob_drake.optimize.fidelity import FIDELITIES, simulated_seconds  # noqa: E402
from modrob_drake.optimize.optimizers import OPTIMIZERS  # noqa: E402
from modrob_drake.optimize.space import SPACES  # noqa: E402


def _cpu() -> float:
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def _early_stop(on: bool) -> dict:
    """The ``early_stop`` setting, if this build's OptimizeSettings has one."""
    if "early_stop" not in {f.name for f in dataclasses.fields(OptimizeSettings)}:
        if on:
            raise SystemExit("--early-stop: this build has no early termination "
                             "(OptimizeSettings.early_stop)")
        return {}
    if not on:
        return {"early_stop": None}
    from modrob_drake.early_stop import EarlyStop  # noqa: PLC0415 - only in builds that have it

    return {"early_stop": EarlyStop()}


def crosses(entry: dict) -> bool:
    """A full-fidelity, valid evaluation whose every instance reached the route's end."""
    rows = entry["figures"].get("instances") or []
    return (entry.get("fidelity", "full") == "full" and entry["status"] == "ok" and bool(rows)
            and all(r.get("route_completed") for r in rows))


def search(label: str, args, scenario, *, optimizer: str, budget: int, space: str,
           fidelity: str, early_stop: bool) -> dict:
    """Run one cell search and measure it (module docstring)."""
    stamps: dict[int, float] = {}
    out = Path(args.out) / label
    settings = OptimizeSettings(
        optimizer=optimizer, objective="val", budget=budget, workers=args.workers,
        executor="process", seed=args.seed, out=out, instances=args.instances,
        holdout_instances=0, record=False, progress=False, gait_space=space,
        fidelity=fidelity, low_fraction=args.low_fraction, promote=args.promote,
        label=label, **_early_stop(early_stop))
    t0, c0 = time.perf_counter(), _cpu()
    r = optimize(scenario, settings,
                 on_evaluation=lambda e: stamps.__setitem__(e["index"],
                                                             time.perf_counter() - t0))
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    hist = r.history
    sim = simulated_seconds(hist)
    rollouts = sum(len(e["figures"].get("instances") or [])
                   + len(((e.get("low") or {}).get("figures") or {}).get("instances") or [])
                   for e in hist)
    first = next((e for e in hist if crosses(e)), None)
    crossing = None
    if first is not None:
        k = first["index"]
        sim_to = simulated_seconds(hist[:k + 1])
        crossing = {"index": k, "evaluations": k + 1, "simulated_s": sim_to,
                    "wall_s": stamps.get(k), "cpu_s_estimated": cpu * sim_to / sim,
                    "val": first["figures"]["val"], "objective": first["objective"]}
    best = hist[r.best_index]
    res = {"optimizer": optimizer, "space": space, "parameters": len(r.names),
           "fidelity": fidelity, "early_stop": early_stop, "budget": budget,
           "evaluations": r.evaluations, "rollouts": rollouts,
           "full_fidelity_evaluations": sum(e.get("fidelity", "full") == "full" for e in hist),
           "restarts": r.restarts, "simulated_s": sim,
           "simulated_s_per_evaluation": sim / r.evaluations,
           "cpu_s": cpu, "wall_s": wall, "startup_s": r.startup_s,
           "evaluations_per_cpu_hour": 3600.0 * r.evaluations / cpu,
           "first_crossing": crossing,
           "crossing_evaluations": sum(crosses(e) for e in hist),
           "best_val": {"objective": r.best_objective, "index": r.best_index,
                        "status": r.best_status, "val": best["figures"].get("val"),
                        "crosses": crosses(best), "parameters": r.best_parameters},
           "start_objective": r.start_objective}
    if args.holdout:
        from modrob_drake.study.cells import HOLDOUT_SEED_BASE, rescore

        seeds = [HOLDOUT_SEED_BASE + args.seed * 100 + j for j in range(args.holdout)]
        rows = rescore(r.best_scenario, seeds)
        res["best_val"]["holdout"] = {
            "seeds": seeds, "success": float(np.mean([x["success"] for x in rows])),
            "val_mean": float(np.mean([x["val"] for x in rows if x.get("val") is not None]))
            if any(x.get("val") is not None for x in rows) else None}
    return res


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--formation", default="caterpillar-9")
    p.add_argument("--terrain", default="stairs_up@0.06")
    p.add_argument("--duration", type=float, default=60.0, help="rollout horizon [s]")
    p.add_argument("--instances", type=int, default=1, help="training instances per evaluation")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--baseline-budget", type=int, default=40)
    p.add_argument("--baseline-optimizer", choices=OPTIMIZERS, default="cmaes")
    p.add_argument("--baseline-space", choices=SPACES, default="default")
    p.add_argument("--new-budget", type=int, default=200)
    p.add_argument("--new-optimizer", choices=OPTIMIZERS, default="bipop")
    p.add_argument("--new-space", choices=SPACES, default="shape")
    p.add_argument("--fidelity", choices=FIDELITIES, default="halving", help="of the new search")
    p.add_argument("--low-fraction", type=float, default=1.0 / 3.0)
    p.add_argument("--promote", type=float, default=1.0 / 3.0)
    p.add_argument("--early-stop", action="store_true",
                   help="early termination in the new search (where this build has it)")
    p.add_argument("--holdout", type=int, default=0,
                   help="re-score each best gait on this many held-out instances")
    p.add_argument("--sections", default="baseline,new")
    p.add_argument("--out", default="out/bench_study")
    args = p.parse_args(argv)
    sections = [s.strip() for s in args.sections.split(",") if s.strip()]
    if not sections or set(sections) - {"baseline", "new"}:
        p.error(f"--sections must name baseline and/or new; got {args.sections!r}")
    for name in ("baseline_budget", "new_budget", "workers", "instances"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.holdout < 0:
        p.error("--holdout must be >= 0")
    if args.early_stop:
        _early_stop(True)  # fail before anything runs
    for label in sections:
        if (Path(args.out) / label / "journal.jsonl").exists():
            p.error(f"{Path(args.out) / label} holds a journal of an earlier run: "
                    "choose another --out")

    from modrob_drake.study.cells import cell_scenario

    scenario = cell_scenario(args.formation, args.terrain, duration=args.duration,
                             seed=args.seed)
    res: dict = {"settings": {k: v for k, v in vars(args).items()},
                 "load_average": {"before": list(os.getloadavg())}}
    if "baseline" in sections:
        res["baseline"] = search("baseline", args, scenario, optimizer=args.baseline_optimizer,
                                 budget=args.baseline_budget, space=args.baseline_space,
                                 fidelity="full", early_stop=False)
    if "new" in sections:
        res["new"] = search("new", args, scenario, optimizer=args.new_optimizer,
                            budget=args.new_budget, space=args.new_space,
                            fidelity=args.fidelity, early_stop=args.early_stop)
    if "baseline" in res and "new" in res:
        b, n = res["baseline"], res["new"]
        res["ratios"] = {
            "evaluations_per_cpu_hour": _ratio(n["evaluations_per_cpu_hour"],
                                               b["evaluations_per_cpu_hour"]),
            "simulated_s_per_evaluation": _ratio(n["simulated_s_per_evaluation"],
                                                 b["simulated_s_per_evaluation"]),
            "cpu_s_to_first_crossing": _ratio(
                (n["first_crossing"] or {}).get("cpu_s_estimated"),
                (b["first_crossing"] or {}).get("cpu_s_estimated")),
            "best_val": _ratio(n["best_val"]["objective"], b["best_val"]["objective"])}
    res["load_average"]["after"] = list(os.getloadavg())
    print(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
