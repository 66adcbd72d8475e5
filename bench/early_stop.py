"""Does early termination keep the ranking of candidates? How many simulated seconds does it save?

    python bench/early_stop.py [--formation caterpillar-6] [--terrains stairs_up@0.06,flat]
        [--candidates 30] [--cma 10] [--duration 20] [--sigma 0.2] [--seed 0]
        [--window 10] [--min-progress 0.1] [--json OUT]

Issue 14 §4: "Stop a rollout that is stuck, fallen or diverged. Score it
consistently: the ranking of candidates must not change against running to
the end (measure this). Also report the share of simulated seconds saved."

For each terrain (a study cell scenario, ``study.cells.cell_scenario``,
instance seed 0) it draws ``--candidates`` gaits around the formation's
preset (the ``default`` gait space's unit coordinates plus N(0, sigma²),
clipped to the bounds) and one CMA-ES population of ``--cma`` (pycma's
``ask`` around the preset, sigma0 = ``--sigma``), and evaluates each gait
twice in the same run, interleaved, on the same built diagram: once run to
the end (``EvalConfig(early_stop=None)``) and once with the early-stop rules
(``EarlyStop(window, min_progress)``). Both use ``stop_at_route_end`` as the
optimiser does. Prints JSON per terrain and over all terrains:

* ``sim_s_full`` / ``sim_s_early`` and ``saved_share`` = 1 − early / full
  (simulated seconds);
* for the objectives ``val`` (the study's) and ``speed``: Kendall's tau-b
  (``scipy.stats.kendalltau``) of the candidates' ``f`` with and without early
  stop, whether the argmin is the same, the overlap of the top 5, and the
  largest |Δf| among runs that were stopped;
* ``status_changed``: runs whose status differs; ``stopped_ok_full``: runs
  stopped early whose full run ended ``ok``; ``stopped_crossed_full``: runs
  stopped early whose full run reached the route's end;
* ``longest_stall_then_moved`` [s]: over the full runs, the longest window
  W (0.5 s grid) over which the route progress was below the stuck threshold
  and after which the robot still gained at least one module edge along the
  route — the stuck rule's window must be longer than this not to stop a
  robot that pauses and then goes on.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modrob_drake import scenario as sc  # noqa: E402
from modrob_drake.early_stop import EarlyStop  # noqa: E402
from modrob_drake.metrics import distance_to_route  # noqa: E402
from modrob_drake.optimize.evaluation import EvalConfig, RolloutWorker, classify  # noqa: E402
from modrob_drake.optimize.evaluation import penalty_value, simulate_gait  # noqa: E402
from modrob_drake.optimize.space import ParameterSpace  # noqa: E402
from modrob_drake.simulate import SimulationDiverged  # noqa: E402
from modrob_drake.study.cells import cell_scenario  # noqa: E402


def candidates(space: ParameterSpace, n_random: int, n_cma: int, sigma: float, seed: int
               ) -> list[np.ndarray]:
    """Unit-coordinate gaits: the preset, ``n_random`` around it, one CMA-ES population."""
    import cma

    u0 = space.start_unit()
    rng = np.random.default_rng(seed)
    out = [u0.copy()]
    out += [np.clip(u0 + rng.normal(0.0, sigma, u0.shape), 0.0, 1.0) for _ in range(n_random)]
    if n_cma:
        es = cma.CMAEvolutionStrategy(u0, sigma, {"bounds": [0.0, 1.0], "popsize": n_cma,
                                                  "seed": seed + 1, "verbose": -9})
        out += [np.asarray(x) for x in es.ask()]
    return out


def stall_then_moved(r, edge: float, threshold: float, step: float = 0.5) -> float:
    """Longest window [s] of progress < ``threshold`` followed by >= ``edge`` more progress."""
    t = np.asarray(r.com_t)
    grid = np.arange(0.0, t[-1] + 1e-9, step)
    idx = np.clip(np.searchsorted(t, grid - 1e-9), 0, len(t) - 1)
    _, s = distance_to_route(np.asarray(r.com_p)[idx, :2], r.route_W)
    best = 0.0
    for b in range(1, len(s)):
        if s[-1] - s[b] < edge:
            continue
        gains = s[b] - s[:b]
        low = np.flatnonzero(gains < threshold)
        if low.size:
            best = max(best, grid[b] - grid[low[0]])
    return float(best)


def full_row(worker: RolloutWorker, vec, cfg: EvalConfig) -> tuple[dict, object]:
    """A rollout run to the end, as ``RolloutWorker.rollout`` scores it, and its RunResult."""
    inst = worker._instance(cfg.seeds[0])
    try:
        r = simulate_gait(inst.built, vec, inst.simulator, duration=cfg.duration,
                          stop_at_route_end=True)
    except SimulationDiverged as e:
        return {"status": "diverged", "reason": str(e), "f": cfg.penalty_f,
                "sim_s": None}, None
    row = classify(r, cfg, inst.built.formation.module.size)
    return row | {"sim_s": float(r.sim_time), "completed": r.route_completed}, r


def f_of(row: dict, objective: str) -> float:
    """The optimiser's ``f`` of a row under ``objective`` (status and speed/val of the row)."""
    if row["status"] != "ok":
        return penalty_value(objective, row["duration"])
    return -row["speed"] if objective == "speed" else row["val_to_route_end"]


def ranking(full: list[dict], early: list[dict], stopped: list[bool], objective: str) -> dict:
    """Kendall tau, argmin and top-5 agreement of the two evaluations' ``f``."""
    from scipy.stats import kendalltau

    a = np.array([f_of(r, objective) for r in full])
    b = np.array([f_of(r, objective) for r in early])
    tau = kendalltau(a, b).statistic
    top = lambda x: set(np.argsort(x, kind="stable")[:5].tolist())  # noqa: E731
    diff = np.abs(a - b)[np.array(stopped, dtype=bool)]
    return {"kendall_tau": float(tau), "argmin_same": bool(np.argmin(a) == np.argmin(b)),
            "top5_overlap": len(top(a) & top(b)),
            "max_abs_df_stopped": float(diff.max()) if diff.size else 0.0,
            "max_abs_df_all": float(np.abs(a - b).max())}


def run_terrain(args, terrain: str, es: EarlyStop) -> dict:
    s = cell_scenario(args.formation, terrain, duration=args.duration, seed=0)
    text = sc.dump_scenario(s, name="bench")
    cfg_full = EvalConfig(objective="val", duration=args.duration, early_stop=None)
    cfg_early = EvalConfig(objective="val", duration=args.duration, early_stop=es)
    w_full = RolloutWorker(text, cfg_full)
    w_early = RolloutWorker(text, cfg_early)
    space = ParameterSpace(s, space=args.space)
    built = w_full._instance(0).built
    edge = float(built.formation.module.size)
    rows_full, rows_early, stopped, stalls = [], [], [], []
    wall_full = wall_early = 0.0
    for k, u in enumerate(candidates(space, args.candidates, args.cma, args.sigma, args.seed)):
        vec = space.controller_vector(u)
        t0 = time.perf_counter()
        rf, r = full_row(w_full, vec, cfg_full)
        t1 = time.perf_counter()
        re = w_early.rollout(vec, 0)
        t2 = time.perf_counter()
        wall_full += t1 - t0
        wall_early += t2 - t1
        for row in (rf, re):
            row["duration"] = args.duration
        if re.get("sim_s") is None:  # diverged: nothing simulated to count
            re["sim_s"] = rf["sim_s"] = None
        rows_full.append(rf)
        rows_early.append(re)
        stopped.append("stopped_early" in re)
        if r is not None:
            stalls.append((stall_then_moved(r, edge, es.min_progress * edge), rf["status"]))
        print(f"# {terrain} {k}: full {rf['status']} f={rf['f']:.3f} sim {rf['sim_s']} | early "
              f"{re['status']} f={re['f']:.3f} sim {re.get('sim_s')} "
              f"{re.get('stopped_early', {}).get('reason', '')}", file=sys.stderr, flush=True)
    sim_full = sum(r["sim_s"] for r in rows_full if r["sim_s"] is not None)
    sim_early = sum(r["sim_s"] for r in rows_early if r["sim_s"] is not None)
    rules = {}
    for r in rows_early:
        if "stopped_early" in r:
            rules[r["stopped_early"]["rule"]] = rules.get(r["stopped_early"]["rule"], 0) + 1
    statuses = {}
    for r in rows_full:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    return {
        "terrain": terrain, "candidates": len(rows_full), "full_statuses": statuses,
        "sim_s_full": sim_full, "sim_s_early": sim_early,
        "saved_share": 1.0 - sim_early / sim_full if sim_full > 0 else 0.0,
        "wall_s_full": wall_full, "wall_s_early": wall_early,
        "stopped": int(sum(stopped)), "stopped_by_rule": rules,
        "status_changed": int(sum(a["status"] != b["status"]
                                  for a, b in zip(rows_full, rows_early))),
        "status_changes": sorted({f"{a['status']}->{b['status']}" for a, b in
                                  zip(rows_full, rows_early) if a["status"] != b["status"]}),
        "stopped_ok_full": int(sum(st and a["status"] == "ok"
                                   for st, a in zip(stopped, rows_full))),
        "stopped_crossed_full": int(sum(st and bool(a.get("completed"))
                                        for st, a in zip(stopped, rows_full))),
        "longest_stall_then_moved": max((w for w, _ in stalls), default=0.0),
        "longest_stall_then_moved_ok": max((w for w, st in stalls if st == "ok"), default=0.0),
        "val": ranking(rows_full, rows_early, stopped, "val"),
        "speed": ranking(rows_full, rows_early, stopped, "speed"),
        "_rows": [{"full": {k: a.get(k) for k in ("status", "f", "sim_s", "progress")},
                   "early": {k: b.get(k) for k in ("status", "f", "sim_s", "progress",
                                                   "stopped_early")}}
                  for a, b in zip(rows_full, rows_early)],
    }


def main(argv=None) -> int:
    """Print the early-stop measurement (module docstring) as JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--formation", default="caterpillar-6")
    ap.add_argument("--terrains", default="stairs_up@0.06,flat")
    ap.add_argument("--candidates", type=int, default=30)
    ap.add_argument("--cma", type=int, default=10)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--sigma", type=float, default=0.2)
    ap.add_argument("--space", default="default")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window", type=float, default=EarlyStop.window)
    ap.add_argument("--min-progress", type=float, default=EarlyStop.min_progress)
    ap.add_argument("--json", help="also write the result (with every row) here")
    args = ap.parse_args(argv)
    es = EarlyStop(window=args.window, min_progress=args.min_progress)
    started = time.perf_counter()
    per = [run_terrain(args, t.strip(), es) for t in args.terrains.split(",") if t.strip()]
    full = sum(p["sim_s_full"] for p in per)
    early = sum(p["sim_s_early"] for p in per)
    result = {"settings": {k: getattr(args, k) for k in ("formation", "terrains", "candidates",
                                                         "cma", "duration", "sigma", "space",
                                                         "seed")},
              "early_stop": es.to_dict(),
              "sim_s_full": full, "sim_s_early": early,
              "saved_share": 1.0 - early / full if full > 0 else 0.0,
              "stopped_ok_full": sum(p["stopped_ok_full"] for p in per),
              "stopped_crossed_full": sum(p["stopped_crossed_full"] for p in per),
              "terrains": per, "bench_wall_s": time.perf_counter() - started}
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    for p in per:
        p.pop("_rows")
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
