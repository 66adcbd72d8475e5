"""Which gait should a harder ladder level's search start from? (issue 14 §4, preset start)

    python bench/start_choice.py --formation caterpillar-9 --terrain stairs_up@0.08
        --start STUDY/cells/caterpillar-9__stairs_up@0.06 [--holdout 3] [--seed-base 1000]
        [--duration 60] [--workers 2] [--reflex retry=true] [--json OUT]

Runs the formation's preset gait and the gait of the study cell ``--start``
(the easier level a curriculum starts from) on ``--terrain``'s training course
(seed 0, the nominal one) and on its first ``--holdout`` held-out courses (seeds
1000, 1001, ...; the study's table uses the first 3; ``--seed-base 3000``: the
study's validation courses instead), each run to the end as the
study re-scores (:func:`modrob_drake.study.cells.rescore`). Prints one JSON
object: per gait and course Val (report eq. 21, T to the route's end), success
and validity, the held-out courses crossed, and which start
:func:`~modrob_drake.study.cells.choose_start` picks from the training course
alone (what ``modrob study`` does with ``preset_start`` on). ``--reflex`` runs
both gaits with those settings of the scenario key ``reflex:``
(:mod:`modrob_drake.systems.reflex`: ``retry=true`` backs off where the robot
is stuck), closed loop.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modrob_drake._io import atomic_write_json  # noqa: E402
from modrob_drake.outdir import check_file_arg  # noqa: E402
from modrob_drake.scenario import reflex_from_text  # noqa: E402
from modrob_drake.study.cells import (cell_scenario, choose_start, gait_scenario,  # noqa: E402
                                      load_cell, rescore)
from modrob_drake.study.settings import HOLDOUT_SEED_BASE  # noqa: E402


def _rows(rows: list[dict], seeds: list[int]) -> list[dict]:
    return [{"seed": s, "val": round(float(r["val"]), 2), "success": bool(r["success"]),
             "valid": bool(r["valid"]), "reason": r.get("reason") or r.get("invalid_reason")}
            for s, r in zip(seeds, rows)]


def main(argv=None) -> int:
    """Print the preset gait against the ``--start`` cell's gait (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--formation", required=True)
    ap.add_argument("--terrain", required=True)
    ap.add_argument("--start", required=True, help="a study cell folder (cell.json, best.yaml)")
    ap.add_argument("--holdout", type=int, default=3)
    ap.add_argument("--seed-base", type=int, default=HOLDOUT_SEED_BASE,
                    help="first held-out seed (default the table's 1000; 3000: the study's "
                    "validation courses)")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--reflex", metavar="KEY=VALUE,...",
                    help="run with the reflex settings (scenario key reflex:), e.g. retry=true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    check_file_arg(ap, args.json)
    start_dir = Path(args.start)
    try:
        start = load_cell(start_dir / "cell.json")
    except (OSError, ValueError) as e:
        ap.error(f"--start {args.start}: {e}")
    if start.formation != args.formation:
        ap.error(f"--start {args.start}: a {start.formation} cell, not {args.formation}")
    if args.seed_base < 1:
        ap.error("--seed-base must be >= 1 (seed 0 is the training course)")
    try:
        reflex = reflex_from_text(args.reflex) if args.reflex else None
    except ValueError as e:
        ap.error(f"--reflex: {e}")
    seeds = [0] + [args.seed_base + j for j in range(args.holdout)]
    warm_name = f"gait of {start.terrain}"
    gaits = {"preset": cell_scenario(args.formation, args.terrain, duration=args.duration),
             warm_name: gait_scenario(start, args.terrain, start_dir, args.duration, 0)}
    if reflex is not None:
        for name, s in gaits.items():
            s.reflex = copy.deepcopy(reflex)
            try:
                s.validate()
            except ValueError as e:
                ap.error(f"--reflex with the {name}: {e}")
    rows = {name: rescore(s, seeds, workers=args.workers) for name, s in gaits.items()}
    out = {"formation": args.formation, "terrain": args.terrain, "duration": args.duration,
           "reflex": None if reflex is None else dataclasses.asdict(reflex),
           "training_seed": 0, "holdout_seeds": seeds[1:],
           "picked_on_training": "preset" if choose_start(
               rows[warm_name][:1], rows["preset"][:1]) == "preset" else warm_name,
           "gaits": {name: {"training": _rows(r[:1], seeds[:1])[0],
                            "holdout": _rows(r[1:], seeds[1:]),
                            "holdout_crossed": sum(bool(x["success"]) for x in r[1:])}
                     for name, r in rows.items()}}
    print(json.dumps(out, indent=1))
    if args.json:
        atomic_write_json(args.json, out, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
