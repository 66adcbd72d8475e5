"""Gait-optimisation benchmark (SPEC §1): CMA-ES vs the preset gait, three optimisers, executors, resume.

    python bench/optimize.py [--scenario systems/caterpillar_flat.yaml] [--duration 10]
        [--budget 200] [--workers 2] [--sections headline,compare,throughput,resume]
        [--throughput-evals 16] [--throughput-duration 5] [--resume-budget 24]
        [--resume-duration 2] [--out out/bench_optimize]

Prints one JSON object:

* ``headline``: the 6-module caterpillar on flat ground, rollouts of
  ``--duration`` s (10 s by default, not the scenario's 20 s, to fit the
  budget in minutes), objective ``speed``: the preset gait's speed
  (evaluation 0) and the CMA-ES best within ``--budget`` evaluations, their
  ratio (issue target >= 1.5) and the best re-scored on a held-out seed.
* ``compare``: Powell, CMA-ES and the GA (scipy differential evolution) at
  the same budget and seed: best speed after 10, 25, 50, 100, … evaluations.
  Powell is sequential (batches of one), so it runs in a background process
  (serial executor) while CMA-ES uses one worker, and the GA then uses all
  ``--workers``; the convergence figures do not depend on the executor.
* ``throughput``: evaluations per second of one fixed set of
  ``--throughput-evals`` rollouts (``--throughput-duration`` s each) on the
  serial executor, a ``--workers`` process pool and ``--workers`` local Ray
  actors, after a warm-up batch (startup timed separately); issue targets:
  process >= 1.8x serial, Ray within 15 % of the process pool; and whether
  the three gave identical results.
* ``resume``: a CLI run (process executor) killed (SIGKILL of its process
  group) once its journal holds half the budget, resumed with ``--resume``;
  its best and journal compared with an uninterrupted run's.

Wall-clock figures are only as clean as the machine: ``load_average`` is
printed before and after; other jobs on the machine contaminate them.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from modrob_drake.optimize import (EvalConfig, ParameterSpace, make_executor,  # noqa: E402
                                   optimize)
from modrob_drake.scenario import dump_scenario, load_scenario  # noqa: E402

CHECKPOINTS = (1, 10, 25, 50, 100, 150, 200, 300, 400, 500)


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "modrob_drake.optimize.cli", "optimize", *args]


def _curve(history, objective="speed") -> dict:
    f = np.minimum.accumulate([e["objective"] for e in history])
    v = -f if objective == "speed" else f
    return {str(k): float(v[k - 1]) for k in CHECKPOINTS if k <= len(v)}


def _powell_background(args, out: Path) -> subprocess.Popen:
    cmd = _cli(str(args.scenario), "--optimizer", "powell", "--budget", str(args.budget),
               "--duration", str(args.duration), "--executor", "serial", "--seed",
               str(args.seed), "--out", str(out), "--quiet", "--no-recording", "--holdout", "0")
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def headline_and_compare(args, sections) -> dict:
    scenario = load_scenario(args.scenario)
    out = Path(args.out)
    res: dict = {}
    powell = None
    if "compare" in sections:
        powell = _powell_background(args, out / "powell")
    t = time.perf_counter()
    cma = optimize(scenario, optimizer="cmaes", objective="speed", budget=args.budget,
                   duration=args.duration, seed=args.seed, executor="process",
                   workers=1 if powell else args.workers, out=out / "cmaes", progress=False,
                   record=True, holdout_instances=1)
    cma_wall = time.perf_counter() - t
    res["headline"] = {
        "scenario": Path(args.scenario).stem, "duration_s": args.duration,
        "budget": args.budget, "preset_speed": cma.start_value(), "best_speed": cma.best_value(),
        "ratio": cma.best_value() / cma.start_value() if cma.start_value() > 0 else None,
        "best_index": cma.best_index, "best_parameters": cma.best_parameters,
        "holdout": cma.holdout, "reproduced_objective": cma.reproduced_objective,
        "wall_s": cma_wall, "workers": 1 if powell else args.workers,
        "best_yaml": str(out / "cmaes" / "best.yaml")}
    if "compare" in sections:
        t = time.perf_counter()
        ga = optimize(scenario, optimizer="ga", objective="speed", budget=args.budget,
                      duration=args.duration, seed=args.seed, executor="process",
                      workers=args.workers, out=out / "ga", progress=False, record=False,
                      holdout_instances=0)
        ga_wall = time.perf_counter() - t
        stdout, stderr = powell.communicate()
        if powell.returncode != 0:
            raise RuntimeError(f"powell run failed: {stderr[-2000:]}")
        powell_hist = [json.loads(x) for x in
                       (out / "powell" / "journal.jsonl").read_text().splitlines()[1:]]
        res["compare"] = {
            "budget": args.budget, "duration_s": args.duration, "seed": args.seed,
            "cmaes": {"best_speed": cma.best_value(), "curve": _curve(cma.history),
                      "wall_s": cma_wall},
            "ga": {"best_speed": ga.best_value(), "curve": _curve(ga.history), "wall_s": ga_wall},
            "powell": {"best_speed": _curve(powell_hist)[str(max(
                k for k in CHECKPOINTS if k <= len(powell_hist)))],
                "curve": _curve(powell_hist), "evaluations": len(powell_hist)},
        }
        from modrob_drake.optimize.report import plot_convergence

        plot_convergence({"powell": powell_hist, "cmaes": cma.history, "ga": ga.history},
                         "speed", out / "compare.png",
                         title=f"caterpillar-6, {args.duration:g} s rollouts, budget {args.budget}")
        res["compare"]["figure"] = str(out / "compare.png")
    return res


def throughput(args) -> dict:
    scenario = load_scenario(args.scenario)
    scenario.duration = args.throughput_duration
    space = ParameterSpace(scenario)
    rng = np.random.default_rng(args.seed)
    units = [space.start_unit()] + [rng.uniform(size=space.dim)
                                    for _ in range(args.throughput_evals - 1)]
    tasks = [(i, space.controller_vector(u), None) for i, u in enumerate(units)]
    warm = [(i, space.controller_vector(rng.uniform(size=space.dim)), None)
            for i in range(2 * args.workers)]
    cfg = EvalConfig(objective="speed", duration=args.throughput_duration, seeds=(0,))
    text = dump_scenario(scenario)
    out, results = {}, {}
    for kind in ("serial", "process", "ray"):
        t = time.perf_counter()
        ex = make_executor(kind, text, cfg, workers=args.workers)
        try:
            list(ex.run(warm))
            startup = time.perf_counter() - t
            t = time.perf_counter()
            got = dict(ex.run(tasks))
            wall = time.perf_counter() - t
        finally:
            ex.close()
        results[kind] = [got[i]["objective"] for i in range(len(tasks))]
        out[kind] = {"evals_per_s": len(tasks) / wall, "wall_s": wall,
                     "startup_and_warmup_s": startup,
                     "workers": 1 if kind == "serial" else args.workers}
    out["process_speedup_vs_serial"] = out["process"]["evals_per_s"] / out["serial"]["evals_per_s"]
    out["ray_vs_process"] = out["ray"]["evals_per_s"] / out["process"]["evals_per_s"]
    out["identical_results"] = results["serial"] == results["process"] == results["ray"]
    out["evaluations"] = len(tasks)
    out["rollout_duration_s"] = args.throughput_duration
    return out


def resume(args) -> dict:
    out = Path(args.out) / "resume"
    budget, dur = args.resume_budget, args.resume_duration
    common = [str(args.scenario), "--optimizer", "cmaes", "--budget", str(budget),
              "--duration", str(dur), "--seed", str(args.seed), "--workers", str(args.workers),
              "--quiet", "--no-recording", "--holdout", "0"]
    journal = out / "killed" / "journal.jsonl"
    proc = subprocess.Popen(_cli(*common, "--out", str(out / "killed")), cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    half = budget // 2
    killed_at = None
    while proc.poll() is None:
        if journal.exists() and len(journal.read_text().splitlines()) - 1 >= half:
            killed_at = len(journal.read_text().splitlines()) - 1
            os.killpg(proc.pid, signal.SIGKILL)  # the group this script started
            proc.wait()
            break
        time.sleep(0.05)
    t = time.perf_counter()
    done = subprocess.run(_cli(*common, "--out", str(out / "killed"), "--resume"), cwd=ROOT,
                          capture_output=True, text=True)
    resume_wall = time.perf_counter() - t
    if done.returncode != 0:
        raise RuntimeError(f"resume failed: {done.stderr[-2000:]}")
    ref = optimize(load_scenario(args.scenario), optimizer="cmaes", budget=budget, duration=dur,
                   seed=args.seed, workers=args.workers, out=out / "uninterrupted",
                   progress=False, record=False, holdout_instances=0)
    resumed = json.loads((out / "killed" / "result.json").read_text())
    return {"budget": budget, "duration_s": dur, "killed_after_evaluations": killed_at,
            "replayed": resumed["replayed"], "simulated_after_resume": resumed["simulated"],
            "resumed_best_objective": resumed["best_objective"],
            "uninterrupted_best_objective": ref.best_objective,
            "best_equal": resumed["best_objective"] == ref.best_objective
            and resumed["best_parameters"] == ref.best_parameters,
            "journals_identical": journal.read_text()
            == (out / "uninterrupted" / "journal.jsonl").read_text(),
            "resume_wall_s": resume_wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "systems" / "caterpillar_flat.yaml"))
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--budget", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sections", default="headline,compare,throughput,resume")
    ap.add_argument("--throughput-evals", type=int, default=16)
    ap.add_argument("--throughput-duration", type=float, default=5.0)
    ap.add_argument("--resume-budget", type=int, default=24)
    ap.add_argument("--resume-duration", type=float, default=2.0)
    ap.add_argument("--out", default=str(ROOT / "out" / "bench_optimize"))
    args = ap.parse_args()
    sections = set(args.sections.split(","))
    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        sys.exit(f"{out} is not empty; choose another --out (journals are never overwritten)")
    report: dict = {"command": " ".join([Path(sys.executable).name] + sys.argv),
                    "cpu_count": os.cpu_count(), "load_average_before": os.getloadavg()}
    t0 = time.perf_counter()
    if sections & {"headline", "compare"}:
        report.update(headline_and_compare(args, sections))
    if "throughput" in sections:
        report["throughput"] = throughput(args)
    if "resume" in sections:
        report["resume"] = resume(args)
    report["load_average_after"] = os.getloadavg()
    report["total_wall_s"] = time.perf_counter() - t0
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
