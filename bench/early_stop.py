"""Does early termination keep the ranking of candidates? How many simulated seconds does it save?

    python bench/early_stop.py [--formation caterpillar-6] [--terrains stairs_up@0.06,flat]
        [--candidates 20] [--cma 8] [--duration 30] [--sigma 0.2] [--seed 0]
        [--variants 10:0.1:nodrift:0.5,10:0.1:nodrift:1.0,...] [--json OUT]

The first rule set of ``--variants`` is the default ``EarlyStop()`` (10 s
window, 0.1 module edge of progress, replay in place, 0.5 edge of wander).

Issue 14 §4: "Stop a rollout that is stuck, fallen or diverged. Score it
consistently: the ranking of candidates must not change against running to
the end (measure this). Also report the share of simulated seconds saved."

For each terrain (a study cell scenario, ``study.cells.cell_scenario``,
instance seed 0, objective ``val`` as the study) it takes the preset gait,
``--candidates`` gaits around it (the gait space's unit coordinates plus
N(0, sigma²), clipped to the bounds) and one CMA-ES population of ``--cma``
(pycma's ``ask`` around the preset, sigma0 = ``--sigma``), and evaluates each
in the same run, interleaved, on the same built diagrams: run to the end
(``EvalConfig(early_stop=None)``) and with the first rule set of
``--variants`` simulated (``RolloutWorker.rollout``, what the optimiser runs).
Every rule set of ``--variants`` (``W:P:drift|nodrift[:M]``: stuck window W s,
min progress P module edges, replay with/without drift, max wander M module
edges; the other rules at their defaults) is also *emulated* from the full run (:func:`emulate`: a
rollout is deterministic, so up to its stop an early-stopped run is the full
run); ``emulation_mismatches`` counts candidates where the emulation of the
first set differs from its simulation (0 expected). Printed per terrain, for
the simulated set (``simulated``) and each emulated one (``variants``):

* ``sim_s_full`` / ``sim_s_early`` and ``saved_share`` = 1 − early / full
  (simulated seconds; both stop at the route's end as the optimiser does);
* for the objectives ``val`` (the study's) and ``speed``: Kendall's tau-b
  (``scipy.stats.kendalltau``) of the candidates' ``f`` with and without early
  stop, whether the argmin is the same, the overlap of the top 5, and the
  largest |Δf| (over stopped runs and over all);
* ``status_changed`` / ``status_changes``; ``stopped_ok_full``: runs stopped
  whose full run ended ``ok``; ``stopped_crossed_full``: runs stopped whose
  full run reached the route's end; ``stopped_moved_on`` (per rule): runs
  stopped whose full run got at least one module edge further along the
  route than the stopped run's score assumes;
* ``longest_stall_then_moved`` [s]: over the full runs, the longest window
  (0.5 s grid) over which the route progress stayed below the first set's
  stuck threshold and after which the robot still gained at least one module
  edge along the route — a stuck window shorter than this would stop a robot
  that pauses and then goes on.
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
from modrob_drake._io import atomic_write_json  # noqa: E402
from modrob_drake.early_stop import EarlyStop  # noqa: E402
from modrob_drake.metrics import distance_to_route  # noqa: E402
from modrob_drake.outdir import check_file_arg  # noqa: E402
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


def emulate(built, r, cfg: EvalConfig, full: dict, chunk: float = 0.25) -> dict:
    """The row ``cfg``'s early stop would give, from the full run ``r`` alone (no second run).

    A rollout is deterministic, so up to its stop an early-stopped run is the
    full run: the monitor sees the full run's logged state at its check times
    (simulate's chunk grid), and the stopped run's logs are the full run's
    cut at the stop, then extended and scored as
    :func:`~modrob_drake.simulate.simulate` does (``early_stop.extend_run``;
    no set-point log, so ``torque_limit_share`` is left out). The bench checks
    it against the simulated early stop for the first rule set.
    """
    from modrob_drake.early_stop import extend_run
    from modrob_drake.simulate import RunResult, route_completion_index
    from modrob_drake.validity import measure

    plant, mi = built.plant, built.model_instance
    ctx = plant.CreateDefaultContext()
    mon = cfg.stop_rules.monitor(built, chunk)
    plant.SetPositionsAndVelocities(ctx, mi, r.state[0])
    mon.start(ctx)
    n_chunks = int(round(r.sim_time / chunk))
    for j in range(1, n_chunks + 1):
        t = j * chunk
        if j == n_chunks and r.route_completed:
            break  # the full run ended here at the route's end, before its check
        if mon.due(t):
            k = int(np.searchsorted(r.state_t, t + 1e-9)) - 1
            plant.SetPositionsAndVelocities(ctx, mi, r.state[k])
            if mon.check(t, ctx):
                break
    if mon.stopped is None:
        return dict(full)
    t_stop = mon.stopped["t"]
    k = int(np.searchsorted(r.com_t, t_stop + 1e-9))
    com_t, com_p, com_v, st_t, rows, horizon = extend_run(
        built, mon.stopped, cfg.duration, chunk, True,
        (r.com_t[:k], r.com_p[:k], r.com_v[:k]), r.state_t[:k], {"state": r.state[:k]},
        route_completion_index)
    built.sink.set_log(com_t, com_p, com_v)
    done = route_completion_index(com_p, built.sink.route)
    rr = RunResult(score=built.sink.score(until_index=done), sim_time=horizon, wall_time=0.0,
                   realtime_factor=0.0, cpu_time=0.0, com_t=com_t, com_p=com_p, com_v=com_v,
                   state_t=st_t, state=rows["state"], state_names=[], route_W=built.route_W,
                   completion_time=None if done is None else float(com_t[done]),
                   target_speed=built.sink.target_speed, stopped_early=mon.stopped,
                   validity=measure(built, st_t, rows["state"], com_t, com_v, None))
    row = classify(rr, cfg, built.formation.module.size)
    return row | {"sim_s": float(t_stop), "stopped_early": dict(mon.stopped)}


def variant_stats(rows_full: list[dict], rows_early: list[dict], edge: float) -> dict:
    """Saved share, ranking agreement and misjudged runs of one rule set (module docstring)."""
    stopped = ["stopped_early" in r for r in rows_early]
    sim_full = sum(r["sim_s"] for r in rows_full if r.get("sim_s") is not None)
    sim_early = sum(r["sim_s"] for r in rows_early if r.get("sim_s") is not None)
    rules: dict[str, int] = {}
    for r in rows_early:
        if "stopped_early" in r:
            rules[r["stopped_early"]["rule"]] = rules.get(r["stopped_early"]["rule"], 0) + 1
    pairs = list(zip(rows_full, rows_early))
    return {
        "sim_s_full": sim_full, "sim_s_early": sim_early,
        "saved_share": 1.0 - sim_early / sim_full if sim_full > 0 else 0.0,
        "stopped": int(sum(stopped)), "stopped_by_rule": rules,
        "status_changed": int(sum(a["status"] != b["status"] for a, b in pairs)),
        "status_changes": sorted({f"{a['status']}->{b['status']}" for a, b in pairs
                                  if a["status"] != b["status"]}),
        "stopped_ok_full": int(sum(st and a["status"] == "ok" for st, (a, _) in
                                   zip(stopped, pairs))),
        "stopped_crossed_full": int(sum(st and bool(a.get("completed")) for st, (a, _) in
                                        zip(stopped, pairs))),
        "stopped_moved_on": {rule: int(sum(
            "stopped_early" in b and b["stopped_early"]["rule"] == rule
            and (a.get("progress") or 0.0) - (b.get("progress") or 0.0) >= edge
            for a, b in pairs)) for rule in rules},
        "val": ranking(rows_full, rows_early, stopped, "val"),
        "speed": ranking(rows_full, rows_early, stopped, "speed"),
    }


def run_terrain(args, terrain: str, variants: list[EarlyStop]) -> dict:
    s = cell_scenario(args.formation, terrain, duration=args.duration, seed=0)
    text = sc.dump_scenario(s, name="bench")
    cfg_full = EvalConfig(objective="val", duration=args.duration, early_stop=None)
    cfgs = [EvalConfig(objective="val", duration=args.duration, early_stop=v) for v in variants]
    w_full = RolloutWorker(text, cfg_full)
    w_early = RolloutWorker(text, cfgs[0])
    space = ParameterSpace(s, space=args.space)
    built = w_full._instance(0).built
    edge = float(built.formation.module.size)
    rows_full, rows_sim, stalls = [], [], []
    rows_emu: list[list[dict]] = [[] for _ in variants]
    wall_full = wall_early = 0.0
    keys = ("status", "f", "val", "progress", "displacement", "sim_s", "stopped_early")
    mismatches = 0
    for k, u in enumerate(candidates(space, args.candidates, args.cma, args.sigma, args.seed)):
        vec = space.controller_vector(u)
        t0 = time.perf_counter()
        rf, r = full_row(w_full, vec, cfg_full)
        t1 = time.perf_counter()
        re = w_early.rollout(vec, 0)
        t2 = time.perf_counter()
        wall_full += t1 - t0
        wall_early += t2 - t1
        rows_full.append(rf)
        rows_sim.append(re)
        for j, cfg in enumerate(cfgs):
            em = rf if r is None else emulate(built, r, cfg, rf)
            rows_emu[j].append(em)
        if r is not None:
            stalls.append((stall_then_moved(r, edge, variants[0].min_progress * edge),
                           rf["status"]))
            # the emulation of the simulated rules must be the simulated early stop
            if any(rows_emu[0][-1].get(key) != re.get(key) for key in keys):
                mismatches += 1
        for row in [rf, re] + [e[-1] for e in rows_emu]:
            row["duration"] = args.duration
        print(f"# {terrain} {k}: full {rf['status']} f={rf['f']:.3f} sim {rf['sim_s']} | early "
              f"{re['status']} f={re['f']:.3f} sim {re.get('sim_s')} "
              f"{re.get('stopped_early', {}).get('reason', '')}", file=sys.stderr, flush=True)
    statuses: dict[str, int] = {}
    for r in rows_full:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    return {
        "terrain": terrain, "candidates": len(rows_full), "full_statuses": statuses,
        "wall_s_full": wall_full, "wall_s_early": wall_early,
        "simulated": variant_stats(rows_full, rows_sim, edge),
        "emulation_mismatches": mismatches,
        "variants": [{"rules": {k: v.to_dict()[k] for k in
                                ("window", "min_progress", "drift", "max_wander")}}
                     | variant_stats(rows_full, e, edge) for v, e in zip(variants, rows_emu)],
        "longest_stall_then_moved": max((w for w, _ in stalls), default=0.0),
        "longest_stall_then_moved_ok": max((w for w, st in stalls if st == "ok"), default=0.0),
        "_rows": [{"full": {k: a.get(k) for k in keys},
                   "early": {k: b.get(k) for k in keys}}
                  for a, b in zip(rows_full, rows_sim)],
    }


def parse_variants(text: str) -> list[EarlyStop]:
    """``W:P:drift|nodrift[:M],...`` → rule sets (window W s, min_progress P and
    max_wander M module edges; M defaults to EarlyStop's)."""
    out = []
    for item in text.split(","):
        f = item.split(":")
        if len(f) not in (3, 4) or f[2] not in ("drift", "nodrift"):
            raise ValueError(f"--variants: {item!r} is not W:P:drift|nodrift[:M]")
        extra = {"max_wander": float(f[3])} if len(f) == 4 else {}
        out.append(EarlyStop(window=float(f[0]), min_progress=float(f[1]),
                             drift=f[2] == "drift", **extra))
    return out


def main(argv=None) -> int:
    """Print the early-stop measurement (module docstring) as JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--formation", default="caterpillar-6")
    ap.add_argument("--terrains", default="stairs_up@0.06,flat")
    ap.add_argument("--candidates", type=int, default=20)
    ap.add_argument("--cma", type=int, default=8)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--sigma", type=float, default=0.2)
    ap.add_argument("--space", default="default")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variants", default="10:0.1:nodrift:0.5,10:0.1:nodrift:1.0,"
                    "15:0.1:nodrift:0.5,5:0.1:nodrift:0.5",
                    help="rule sets W:P:drift|nodrift (window s, min progress in module edges, "
                    "replay with or without the drift); the first is simulated, all are "
                    "emulated from the full runs")
    ap.add_argument("--json", help="also write the result (with every row) here")
    args = ap.parse_args(argv)
    check_file_arg(ap, args.json)
    variants = parse_variants(args.variants)
    started = time.perf_counter()
    per = [run_terrain(args, t.strip(), variants) for t in args.terrains.split(",") if t.strip()]
    result = {"settings": {k: getattr(args, k) for k in ("formation", "terrains", "candidates",
                                                         "cma", "duration", "sigma", "space",
                                                         "seed", "variants")},
              "simulated_rules": variants[0].to_dict(),
              "terrains": per, "bench_wall_s": time.perf_counter() - started}
    if args.json:
        atomic_write_json(args.json, result, indent=1)
    for p in per:
        p.pop("_rows")
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
