"""A study cell's search with other settings, re-scored beside the study's cell (issue 14 §4).

    python bench/cell_search.py --formation caterpillar-9 --terrain stairs_up@0.06
        --variant sigma0=0.08,train=2 [--variant train=3,miss=100 ...] [--start DIR] [--compare DIR]
        [--budget 200] [--duration 60] [--holdout 6] [--workers 2] [--reflex retry=true]
        [--out DIR]

Runs the cell's search exactly as ``modrob study`` does
(:func:`modrob_drake.study.cells.cell_search_settings`: Val, BIPOP, successive
halving, the formation's gait space, early stop, ``--budget``), once per
``--variant``: ``sigma0=S`` (CMA-ES's initial step in unit coordinates; the
study's is 0.25, ``--warm-sigma0`` for warm starts) and ``train=K`` (training
courses per evaluation, ``--train-instances``; the low rung runs on the first,
the promoted candidates on all K) and ``miss=P`` (P added to the Val of each
training course not crossed: ``OptimizeSettings.incomplete_penalty``, which
ranks by courses crossed first). The search starts from the formation's
preset gait, as a ladder's easiest level does, or with ``--start DIR`` (a
folder with a ``best.yaml``: a study cell's, or a variant's written here) from
that gait, as the curriculum starts a harder level from the easier one's. It
then re-scores each best gait, and the gait of the study cell ``--compare``
(this level's own cell), on the same ``--holdout`` held-out courses (seeds
1000, 1001, ...; the study's table uses the first 3;
:func:`~modrob_drake.study.cells.rescore`: success = reached the route's end
with a valid gait). ``--reflex`` runs the searches and every re-score with
those settings of the scenario key ``reflex:`` (:mod:`modrob_drake.systems.reflex`;
closed loop; a robot that backs off and tries again moves more than the stuck
rule allows, so such runs go on to the horizon).

Prints one JSON object: per variant the training Val of the start and of the
best gait, the optimisation's wall seconds, and per held-out course success and
Val; the same for ``--compare``. Each variant's journal and ``best.yaml`` are
kept under ``--out`` (a rerun resumes them, so re-scoring saved searches costs
only the re-scores). One cell is an anecdote: run several.
"""

from __future__ import annotations

import argparse
import dataclasses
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


def _variant(text: str) -> dict:
    out = {"sigma0": None, "train": 1, "miss": 0.0}
    for item in filter(None, text.split(",")):
        key, sep, value = item.partition("=")
        if not sep or key not in out:
            raise ValueError(f"--variant {text!r}: items are sigma0=S, train=K and miss=P")
        try:
            out[key] = int(value) if key == "train" else float(value)
        except ValueError:
            raise ValueError(f"--variant {text!r}: {key} needs a number, got {value!r}") from None
    return out


def _rows(rows: list[dict]) -> dict:
    return {"success": [bool(x["success"]) for x in rows],
            "crossed": sum(bool(x["success"]) for x in rows),
            "val": [x.get("val") for x in rows]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--formation", required=True)
    ap.add_argument("--terrain", required=True)
    ap.add_argument("--start", help="folder with the start gait's best.yaml (default: the "
                    "formation's preset gait)")
    ap.add_argument("--compare", help="the study cell of --terrain (its best.yaml)")
    ap.add_argument("--variant", action="append", required=True,
                    help="sigma0=S,train=K,miss=P (repeatable; an item left out is the "
                    "study's: sigma0 0.25, train 1, miss 0)")
    ap.add_argument("--budget", type=int, default=200)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--holdout", type=int, default=6)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reflex", metavar="KEY=VALUE,...",
                    help="search and re-score with these settings of the scenario key reflex: "
                    "(e.g. retry=true), closed loop")
    ap.add_argument("--out", default="out/bench_cell_search")
    args = ap.parse_args(argv)
    try:
        variants = [_variant(v) for v in args.variant]
    except ValueError as e:
        ap.error(str(e))
    try:
        reflex = sc.reflex_from_text(args.reflex) if args.reflex else None
    except ValueError as e:
        ap.error(f"--reflex: {e}")
    for d in filter(None, (args.start, args.compare)):
        if not (Path(d) / "best.yaml").is_file():
            ap.error(f"{d}: no best.yaml there")
    start_gait = (sc.load_scenario(Path(args.start) / "best.yaml").controller if args.start
                  else None)
    seeds = [HOLDOUT_SEED_BASE + j for j in range(args.holdout)]
    report = {"settings": vars(args), "holdout_seeds": seeds, "variants": []}
    for v in variants:
        scenario = cell_scenario(args.formation, args.terrain, duration=args.duration,
                                 seed=args.seed)
        if start_gait is not None:
            scenario.controller = start_gait
        if reflex is not None:
            scenario.reflex = dataclasses.replace(reflex)
        try:
            scenario.validate()
        except ValueError as e:
            ap.error(f"--start {args.start}: {e}" if args.start else str(e))
        name = f"sigma{v['sigma0'] or 'default'}_train{v['train']}" + (
            f"_miss{v['miss']:g}" if v["miss"] else "") + ("_reflex" if reflex else "")
        d = Path(args.out) / f"{args.formation}__{args.terrain}" / name
        st = StudySettings(budget=args.budget, train_instances=v["train"], seed=args.seed,
                           duration=args.duration)
        settings = cell_search_settings(args.formation, st, out=d, workers=args.workers,
                                        resume=(d / "journal.jsonl").exists(),
                                        label=f"{args.formation}__{args.terrain}",
                                        warm=start_gait is not None)
        if v["sigma0"] is not None:  # else the study's (its warm_sigma0 for a warm start)
            settings = dataclasses.replace(settings, sigma0=v["sigma0"])
        if v["miss"]:
            settings = dataclasses.replace(settings, incomplete_penalty=v["miss"])
        t = time.perf_counter()
        r = optimize(scenario, settings)
        wall = time.perf_counter() - t
        row = {**v, "start_train_val": r.start_value(), "train_val": r.best_objective,
               "optimisation_wall_s": wall,
               **_rows(rescore(r.best_scenario, seeds, workers=args.workers))}
        report["variants"].append(row)
        print(f"{name}: {row['crossed']} of {len(seeds)} crossed", file=sys.stderr, flush=True)
    if args.compare:
        best = sc.load_scenario(Path(args.compare) / "best.yaml")
        best.duration = args.duration
        if reflex is not None:
            best.reflex = dataclasses.replace(reflex)
        report["compare"] = _rows(rescore(best, seeds, workers=args.workers))
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
