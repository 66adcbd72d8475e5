"""A study cell's search on more workers (issue 14 §7: "its speed-up on Ray with more workers").

    python bench/study_workers.py [--formation caterpillar-9] [--terrain stairs_up@0.03]
        [--duration 20] [--budget 30] [--workers 1,2] [--executors ray,process]
        [--project 4,8,16,32] [--seed 0]

Runs one study cell's optimisation exactly as ``modrob study`` does (the
cell's scenario, objective Val, BIPOP-CMA-ES, successive halving, the
formation's gait space, early stop), with each executor at each worker count,
and prints one JSON object:

* ``runs``: per executor and worker count, ``wall_s`` (the whole search),
  ``startup_s`` (starting the pool or Ray and building the diagrams),
  ``eval_wall_s`` (waiting for rollouts), evaluations per wall hour;
* ``speedup``: per executor, ``eval_wall_s`` at 1 worker over that at N
  workers (and the same for ``wall_s``);
* ``identical``: whether every run produced the same journal objectives
  (a rollout is a deterministic function of the gait and the seed);
* ``batch_structure``: the search's waves of rollouts (each batch's low rung,
  then its promoted candidates at full fidelity) and, for each ``--project``
  worker count W, the speed-up the waves allow at most:
  ``sum(m · c) / sum(ceil(m / W) · c)`` over waves of m rollouts of rung
  length c (equal rollout times assumed; early stop makes them unequal). This
  is a bound computed from the journal, not a measurement: within one cell
  the workers beyond a batch's size idle.

With ``--chains 1x2,2x1`` it also runs a small study (``--chain-formations`` x
``--chain-terrains``, ``--budget``, ``--duration``, one held-out instance) once
per ``KxW`` (K cells at once, ``--parallel-cells``, W workers each) and prints
``chains``: each one's wall seconds, its speed-up over the first, and whether
every cell's numbers were the same (``cell.json`` without ``wall_s``).

On 2 cores only 1 and 2 workers can be measured; the figures are only as clean
as the machine (``load_average`` is printed before and after).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modrob_drake.optimize import optimize  # noqa: E402
from modrob_drake.study.cells import cell_scenario, cell_search_settings  # noqa: E402
from modrob_drake.study.settings import StudySettings  # noqa: E402


def _ints(text: str) -> list[int]:
    vals = [int(v) for v in text.split(",") if v]
    if not vals or min(vals) < 1:
        raise argparse.ArgumentTypeError(f"need positive integers; got {text!r}")
    return vals


def waves(history: list[dict], low_fraction: float) -> list[tuple[int, float]]:
    """The search's rollout waves: (rollouts, rung length as a share of the full run)."""
    batches: dict[int, list[dict]] = {}
    for e in history:
        batches.setdefault(int(e.get("batch", e["index"])), []).append(e)
    out = []
    for _, entries in sorted(batches.items()):
        if any("fidelity" in e for e in entries):
            out.append((len(entries), low_fraction))
            out.append((sum(e.get("fidelity") == "full" for e in entries), 1.0))
        else:
            out.append((len(entries), 1.0))
    return [(m, c) for m, c in out if m]


def bound(wv: list[tuple[int, float]], w: int) -> float:
    """The most speed-up ``w`` workers give over one on these waves (equal rollout times)."""
    return sum(m * c for m, c in wv) / sum(math.ceil(m / w) * c for m, c in wv)


def chains(args) -> dict:
    """The small study once per KxW of ``--chains``: wall time and identical cells."""
    import tempfile

    from modrob_drake.study import study

    st = StudySettings(formations=tuple(args.chain_formations.split(",")),
                       terrains=tuple(args.chain_terrains.split(",")), budget=args.budget,
                       instances=1, duration=args.duration, seed=args.seed, cross_instances=0)
    out, cells = {}, {}
    with tempfile.TemporaryDirectory(prefix="study_workers_") as tmp:
        for spec in args.chains.split(","):
            k, w = (int(v) for v in spec.split("x"))
            t = time.perf_counter()
            study(st, Path(tmp) / spec, workers=w, parallel_cells=k, progress=False,
                  record=False)
            out[spec] = {"parallel_cells": k, "workers": w, "wall_s": time.perf_counter() - t}
            cells[spec] = {p.parent.name: {key: v for key, v in json.loads(p.read_text()).items()
                                           if key != "wall_s"}
                           for p in (Path(tmp) / spec).glob("cells/*/cell.json")}
            print(f"study {spec}: {out[spec]['wall_s']:.1f} s", file=sys.stderr, flush=True)
    first = next(iter(out.values()))["wall_s"]
    for v in out.values():
        v["speedup_vs_first"] = first / v["wall_s"]
    return {"runs": out, "cells": len(next(iter(cells.values()))),
            "identical_cells": len({json.dumps(c, sort_keys=True) for c in cells.values()}) == 1}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--formation", default="caterpillar-9")
    ap.add_argument("--terrain", default="stairs_up@0.03")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--budget", type=int, default=30)
    ap.add_argument("--workers", type=_ints, default=[1, 2])
    ap.add_argument("--executors", default="ray,process")
    ap.add_argument("--project", type=_ints, default=[4, 8, 16, 32])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chains", default="", help="KxW,... : also time a small study per "
                    "K cells at once with W workers each (e.g. 1x2,2x1)")
    ap.add_argument("--chain-formations", default="caterpillar-9,quadruped")
    ap.add_argument("--chain-terrains", default="stairs_up@0.01,stairs_up@0.02")
    ap.add_argument("--no-cell", action="store_true", help="skip the one-cell runs")
    args = ap.parse_args(argv)
    for spec in filter(None, args.chains.split(",")):
        k, sep, w = spec.partition("x")
        if not (sep and k.isdigit() and w.isdigit() and int(k) >= 1 and int(w) >= 1):
            ap.error(f"--chains: {spec!r} is not KxW (e.g. 2x1)")
    executors = [e for e in args.executors.split(",") if e]
    for e in executors:
        if e not in ("serial", "process", "ray"):
            ap.error(f"--executors: unknown executor {e!r}")
    scenario = cell_scenario(args.formation, args.terrain, duration=args.duration,
                             seed=args.seed)
    # The default study's cell search (one training instance), on this budget.
    base = cell_search_settings(args.formation, StudySettings(budget=args.budget,
                                                              seed=args.seed), out=None)
    report = {"settings": {**vars(args), "executors": executors},
              "cpu_count": os.cpu_count(), "load_average_before": os.getloadavg(), "runs": {}}
    objectives, history = {}, None
    if args.no_cell:
        executors = []
    for ex in executors:
        for n in args.workers:
            t = time.perf_counter()
            r = optimize(scenario, base, executor=ex, workers=n)
            wall = time.perf_counter() - t
            key = f"{ex}-{n}"
            report["runs"][key] = {"executor": ex, "workers": n, "wall_s": wall,
                                   "startup_s": r.startup_s, "eval_wall_s": r.eval_wall_s,
                                   "evaluations": r.evaluations,
                                   "evaluations_per_wall_hour": r.evaluations / wall * 3600,
                                   "best_objective": r.best_objective}
            objectives[key] = [e["objective"] for e in r.history]
            history = r.history
            print(f"{key}: {wall:.1f} s", file=sys.stderr, flush=True)
    report["speedup"] = {}
    for ex in executors:
        one = report["runs"].get(f"{ex}-1")
        if one is None:
            continue
        report["speedup"][ex] = {
            str(n): {"eval_wall": one["eval_wall_s"] / report["runs"][f"{ex}-{n}"]["eval_wall_s"],
                     "wall": one["wall_s"] / report["runs"][f"{ex}-{n}"]["wall_s"]}
            for n in args.workers}
    if history is not None:
        report["identical"] = len({json.dumps(v) for v in objectives.values()}) == 1
        wv = waves(history, base.low_fraction)
        report["batch_structure"] = {
            "waves": len(wv), "mean_rollouts_per_wave": sum(m for m, _ in wv) / len(wv),
            "largest_wave": max(m for m, _ in wv),
            "bound_speedup": {str(w): bound(wv, w)
                              for w in sorted(set(args.workers + args.project))}}
    if args.chains:
        report["chains"] = chains(args)
    report["load_average_after"] = os.getloadavg()
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
