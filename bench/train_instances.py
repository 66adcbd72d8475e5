"""Does a study cell's gait generalise better when trained on more instances? (issue 14)

    python bench/train_instances.py --formation snake-9 --terrain stairs_down@0.02
        [--train 1,2] [--budget 200] [--duration 60] [--holdout 6] [--workers 2]
        [--from-cell K=DIR ...] [--out out/bench_train_instances]

For each K of ``--train``, optimises the cell exactly as ``modrob study`` does
(the cell's scenario from the preset gait, objective Val, BIPOP-CMA-ES,
successive halving, the formation's gait space, early stop, ``--budget``) with
``--train-instances K`` — the low rung on the first training instance, the
promoted candidates on all K — then re-scores every best gait on the same
``--holdout`` held-out instances (seeds 1000, 1001, …, the study's table uses
the first 3; :func:`modrob_drake.study.cells.rescore`: success = reached the
route's end with a valid gait). ``--from-cell 1=DIR`` takes K = 1's gait from
a finished study cell's ``best.yaml`` instead of optimising it again (a cell
of the default study trains on one instance and starts from the preset gait
at a ladder's easiest level: only then is it the same search).

Prints one JSON object: per K, ``success`` and ``val`` per held-out instance,
the share crossed, the best training Val and the optimisation's wall seconds
(null when taken from a cell). One cell is an anecdote: run several.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modrob_drake import scenario as sc  # noqa: E402
from modrob_drake.optimize import optimize  # noqa: E402
from modrob_drake.study.cells import cell_scenario, cell_search_settings, rescore  # noqa: E402
from modrob_drake.study.settings import HOLDOUT_SEED_BASE, StudySettings  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--formation", default="snake-9")
    ap.add_argument("--terrain", default="stairs_down@0.02")
    ap.add_argument("--train", default="1,2", help="comma-separated training instance counts")
    ap.add_argument("--budget", type=int, default=200)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--holdout", type=int, default=6)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--from-cell", action="append", default=[], metavar="K=DIR",
                    help="take K's gait from a finished study cell's best.yaml")
    ap.add_argument("--out", default="out/bench_train_instances")
    args = ap.parse_args(argv)
    counts = [int(v) for v in args.train.split(",") if v]
    if not counts or min(counts) < 1:
        ap.error("--train: positive integers")
    cells = {}
    for item in args.from_cell:
        k, sep, d = item.partition("=")
        if not (sep and k.isdigit() and (Path(d) / "best.yaml").is_file()):
            ap.error(f"--from-cell {item!r}: need K=DIR with DIR/best.yaml")
        cells[int(k)] = Path(d)
    out = Path(args.out) / f"{args.formation}__{args.terrain}"
    scenario = cell_scenario(args.formation, args.terrain, duration=args.duration,
                             seed=args.seed)
    seeds = [HOLDOUT_SEED_BASE + j for j in range(args.holdout)]
    report = {"settings": vars(args), "holdout_seeds": seeds, "runs": {}}
    for k in counts:
        if k in cells:
            best, wall, train_val = sc.load_scenario(cells[k] / "best.yaml"), None, None
        else:
            d = out / f"train{k}"
            t = time.perf_counter()
            st = StudySettings(budget=args.budget, train_instances=k, seed=args.seed)
            r = optimize(scenario, cell_search_settings(
                args.formation, st, out=d, workers=args.workers,
                resume=(d / "journal.jsonl").exists(),
                label=f"{args.formation}__{args.terrain}"))
            best, wall, train_val = r.best_scenario, time.perf_counter() - t, r.best_objective
        rows = rescore(best, seeds, workers=args.workers)
        report["runs"][str(k)] = {
            "success": [bool(x["success"]) for x in rows],
            "crossed": sum(bool(x["success"]) for x in rows) / len(rows),
            "val": [x.get("val") for x in rows], "train_val": train_val,
            "optimisation_wall_s": wall}
        print(f"train {k}: {report['runs'][str(k)]['crossed']:.0%} crossed", file=sys.stderr,
              flush=True)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
