"""Benchmark of the learned IK (SPEC §3): network vs LM refinement vs Drake's InverseKinematics.

For every formation with a weights file ``<models>/<name>.pt`` (``train_ik``)
it draws ``--targets`` random reachable targets (FK of random joint tuples,
the evaluation stream of ``evaluate_ik``) and prints, as JSON, per method the
success rate (end-point error ≤ 1e-6 m) and the wall time per target:

* ``network``: the raw network, one batch (torch);
* ``network_single``: the raw network, one ``predict`` call per target
  (numpy forward pass);
* ``refined_batch``: network + LM refinement, one batch;
* ``refined_single``: the same, one ``solve(p, refine=True)`` call per
  target (numpy forward pass + LM in Python floats, ``refine_single``);
* ``system_update``: ``LearnedIkSystem.solve`` — what the system does at
  every control update: one target, two starts refined (the warm start and
  the network's answer); warm start = the target's drawn tuple + N(0, 0.01
  rad) per joint, as when tracking a target that moves a few mm per update;
* ``lm_random_start``: LM from a random joint tuple, one batch;
* ``drake_<solver>_random_start`` / ``drake_<solver>_network_start``:
  ``pydrake.multibody.inverse_kinematics.InverseKinematics`` with a position
  constraint (the target ± 1e-7 m per axis: an equality is over-determined
  for the 1- and 2-module chains, which IPOPT refuses) and the joint
  limits, solver options at their defaults, solved by every
  available solver of SNOPT and IPOPT from a random start and from the
  network's answer (time of ``Solve`` only; the program is built once and
  its bounds are updated per target);

plus ``refined_time_per_target_ms`` = ``{"batched", "single"}`` (the two
refined rows side by side), the training figures stored in the weights file
(targets, chosen epochs, training MAE, training time) and the Table 3
figures of ``evaluate_ik``. Times are the best of three passes.

Run: ``python bench/ik.py --models out/ik --targets 200`` (``--threads``:
torch threads, default 1).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def _drake_ik_rows(fk, targets, starts: dict[str, np.ndarray]) -> dict:
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import IpoptSolver, SnoptSolver

    plant = fk.plant
    ik = InverseKinematics(plant, with_joint_limits=True)
    frame_end = plant.GetFrameByName(f"m{fk.num_modules - 1}_end", fk.instance)
    frame_m0 = plant.GetFrameByName("m0", fk.instance)
    binding = ik.AddPositionConstraint(frame_end, np.zeros(3), frame_m0, targets[0], targets[0])
    prog = ik.prog()
    q_index = np.array([plant.GetJointByName(n, fk.instance).position_start()
                        for n in fk.formation.joint_names])
    rows = {}
    for solver in (SnoptSolver(), IpoptSolver()):
        if not (solver.available() and solver.enabled()):
            continue
        name = solver.solver_id().name().lower()
        for start_name, q0 in starts.items():
            ok = 0
            reported = 0
            total = 0.0
            errors = []
            for p, q_start in zip(targets, q0):
                binding.evaluator().set_bounds(p - 1e-7, p + 1e-7)
                guess = np.zeros(plant.num_positions())
                guess[q_index] = q_start
                t0 = time.perf_counter()
                result = solver.Solve(prog, guess, None)
                total += time.perf_counter() - t0
                q = result.GetSolution(ik.q())[q_index]
                err = float(np.linalg.norm(fk.end_point(q)[0] - p)) \
                    if np.all(np.isfinite(q)) else np.inf
                ok += bool(result.is_success() and err <= 1e-6)
                reported += bool(result.is_success())
                errors.append(err)
            rows[f"drake_{name}_{start_name}"] = {
                "success_rate": ok / len(targets),
                "solver_reported_success_rate": reported / len(targets),
                "median_position_error_m": float(np.median(errors)),
                "time_per_target_ms": 1e3 * total / len(targets)}
    return rows


def bench_formation(name: str, model: Path, targets: int, seed: int) -> dict:
    from modrob_drake.kinematics import (DrakeChainFk, LearnedIkModel, evaluate_ik, evaluation_tuples,
                                         refine_ik, sample_joint_tuples)

    ik = LearnedIkModel.load(model, name)
    f = ik.formation
    q_true = evaluation_tuples(f, targets, seed)
    p = ik.chain.end_point(q_true)
    ik.solve(p[:2], refine=True)  # warm-up
    rows: dict[str, dict] = {}

    def best_of_three(fn):
        best, out = np.inf, None
        for _ in range(3):
            t0 = time.perf_counter()
            out = fn()
            best = min(best, time.perf_counter() - t0)
        return best, out

    t_net, q_net = best_of_three(lambda: ik.predict(p))
    err_net = np.linalg.norm(ik.chain.end_point(q_net) - p, axis=1)
    rows["network"] = {"success_rate": float((err_net <= 1e-6).mean()),
                       "time_per_target_ms": 1e3 * t_net / targets,
                       "position_mae_m": float(err_net.mean())}
    t_net1, q_net1 = best_of_three(lambda: np.vstack([ik.predict(pt) for pt in p]))
    rows["network_single"] = {"time_per_target_ms": 1e3 * t_net1 / targets,
                              "max_difference_to_batch_rad": float(np.abs(q_net1 - q_net).max())}
    t_ref, res = best_of_three(lambda: ik.solve(p, refine=True))
    rows["refined_batch"] = {"success_rate": float(res.converged.mean()),
                             "time_per_target_ms": 1e3 * t_ref / targets,
                             "mean_iterations": float(res.iterations.mean())}
    t_single, singles = best_of_three(lambda: [ik.solve(pt, refine=True) for pt in p])
    rows["refined_single"] = {
        "success_rate": float(np.mean([r.converged[0] for r in singles])),
        "time_per_target_ms": 1e3 * t_single / targets,
        "mean_iterations": float(np.mean([r.iterations[0] for r in singles]))}
    from modrob_drake.systems.learned_ik import LearnedIkSystem

    system = LearnedIkSystem(ik)
    q_warm = q_true + np.random.default_rng([seed, 98]).normal(0.0, 0.01, q_true.shape)
    q_warm = np.clip(q_warm, ik.lower, ik.upper)
    t_sys, q_sys = best_of_three(lambda: [system.solve(pt, qw) for pt, qw in zip(p, q_warm)])
    err_sys = np.linalg.norm(ik.chain.end_point(np.array(q_sys)) - p, axis=1)
    rows["system_update"] = {"success_rate": float((err_sys <= 1e-6).mean()),
                             "time_per_target_ms": 1e3 * t_sys / targets}
    q_rand = sample_joint_tuples(f, targets, np.random.default_rng([seed, 99]))
    t0 = time.perf_counter()
    res_rand = refine_ik(ik.chain, p, q_rand)
    t_rand = time.perf_counter() - t0
    rows["lm_random_start"] = {"success_rate": float(res_rand.converged.mean()),
                               "time_per_target_ms": 1e3 * t_rand / targets}
    rows.update(_drake_ik_rows(DrakeChainFk(f), p, {"random_start": q_rand,
                                                    "network_start": q_net}))
    train = ik.training
    import torch

    return {
        "formation": name,
        "targets": targets,
        "torch_threads": torch.get_num_threads(),
        "refined_time_per_target_ms": {"batched": rows["refined_batch"]["time_per_target_ms"],
                                       "single": rows["refined_single"]["time_per_target_ms"]},
        "methods": rows,
        "training": {k: train.get(k, "drawn" if k == "targets" else None)
                     for k in ("targets", "num_samples", "tuples_drawn", "chosen_epochs",
                               "training_mae_deg", "cv_time_s", "training_time_s",
                               "torch_threads")},
        "table3": evaluate_ik(f, model, tuples=1000, seed=seed),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", type=Path, default=Path("out/ik"),
                    help="folder of <formation>.pt weights files")
    ap.add_argument("--formations", nargs="+",
                    default=["manipulator-1", "manipulator-2", "manipulator-3"])
    ap.add_argument("--targets", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1,
                    help="torch.set_num_threads for the run (1: single-target inference "
                         "is ~40x slower with 2 threads on a busy 2-core machine)")
    args = ap.parse_args(argv)
    if args.targets < 1:
        ap.error(f"--targets must be >= 1; got {args.targets}")
    import torch

    if args.threads < 1:
        ap.error(f"--threads must be >= 1; got {args.threads}")
    torch.set_num_threads(args.threads)
    out = []
    for name in args.formations:
        model = args.models / f"{name}.pt"
        if not model.exists():
            print(f"skipping {name}: no {model}", file=sys.stderr)
            continue
        out.append(bench_formation(name, model, args.targets, args.seed))
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
