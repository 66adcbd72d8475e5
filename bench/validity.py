"""Could a robot use the shipped gaits? Tilt, flight and torque saturation of each (issue 14 §5).

    python bench/validity.py [--duration 60] [--seed 2000] [--json OUT]
                             [--policy FILE ...] [--no-scenarios] [--full-horizon]

Runs every shipped gait once and prints one row each (and ``--json``: the
rows as a list): the scenarios of ``systems/`` that travel (a floating
formation on its own ground or course, its own controller; ``--no-scenarios``
skips them), and each gait of ``systems/policies/*.yaml`` (or the ``--policy``
files) that the policy picks for a group, for each formation it has entries
for (``GaitPolicy.best(group, formation)``; a gait picked for several groups
runs once), on the terrain it was optimised on
(``study.run.cell_scenario``, instance ``--seed``, a held-out seed of the
study by default), up to the route's end as the study scores them
(``--full-horizon``: the whole ``--duration``). A run that diverges or leaves the
world is a row too (invalid, the error its reason). Columns: ``max_tilt_deg``
(base or camera module),
``flipped_time`` (tilt > 120°, ``validity.FLIP_TILT_DEG``), ``airborne_time`` (no ground support),
``torque_limit_share`` (joints at the effort limit), ``valid`` and the
reason (:mod:`modrob_drake.validity`), the route progress and the time the
route's end was reached (``route_end_s``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modrob_drake import scenario as sc  # noqa: E402
from modrob_drake._io import atomic_write_json  # noqa: E402
from modrob_drake.builder import build  # noqa: E402
from modrob_drake.outdir import check_file_arg  # noqa: E402
from modrob_drake.optimize.evaluation import simulate_gait  # noqa: E402
from modrob_drake.policy import GaitPolicy  # noqa: E402
from modrob_drake.simulate import SimulationDiverged, simulate  # noqa: E402
from modrob_drake.study.run import cell_scenario  # noqa: E402

#: The scenarios of systems/ whose gaits travel (the rest weld the base or need a camera).
SCENARIOS = ("caterpillar_flat", "snake_flat", "quadruped_flat", "caterpillar_baselines",
             "caterpillar_incline_10", "caterpillar_rough_small", "caterpillar_arc_hump_small",
             "caterpillar_stairs_up_small")


def _row(label: str, result) -> dict:
    v = result.validity
    return {"gait": label, "max_tilt_deg": round(v["max_tilt_deg"], 1),
            "flipped_time": round(v["flipped_time"], 2),
            "airborne_time": round(v["airborne_time"], 2),
            "torque_limit_share": round(v["torque_limit_share"], 4),
            "valid": v["valid"], "invalid_reason": v["invalid_reason"],
            "progress": round(result.progress(), 3),
            "route_end_s": (round(result.completion_time, 2) if result.route_completed
                            else None)}


def _run(label: str, run) -> dict:
    """``_row`` of ``run()``; a run that diverged or left the world is a row too (invalid,
    its error the reason), so one such gait does not lose the others' figures."""
    try:
        return _row(label, run())
    except SimulationDiverged as e:
        return {"gait": label, "valid": False, "invalid_reason": str(e)}


def main(argv=None) -> int:
    """Print the validity figures of every shipped gait (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--json")
    ap.add_argument("--policy", action="append", default=[],
                    help="policy file (repeatable); default systems/policies/*.yaml")
    ap.add_argument("--full-horizon", action="store_true",
                    help="run the policies' gaits for the whole --duration; default: up to the "
                    "route's end, as the study scores them (a run that reaches it ends there)")
    ap.add_argument("--no-scenarios", action="store_true",
                    help="only the policies' gaits, not the systems/ scenarios")
    args = ap.parse_args(argv)
    check_file_arg(ap, args.json)
    rows = []
    for stem in () if args.no_scenarios else SCENARIOS:
        path = ROOT / "systems" / f"{stem}.yaml"
        for name in sc.scenario_names(path):
            built = build(sc.load_scenario(path, name=name))
            rows.append(_run(f"systems/{stem}.yaml:{name}",
                             lambda: simulate(built, args.duration, progress=False)))
            print(json.dumps(rows[-1]), flush=True)
    paths = ([Path(p).resolve() for p in args.policy] if args.policy
             else sorted((ROOT / "systems" / "policies").glob("*.yaml")))
    for path in paths:
        policy = GaitPolicy.load(path)
        picked: dict[tuple, list[str]] = {}  # gait -> the groups it is picked for
        first = {}
        for group in policy.groups():
            for formation in sorted({e.formation for e in policy.entries if e.group == group}):
                e = policy.best(group, formation)
                key = (e.formation, e.terrain, e.parameters)
                picked.setdefault(key, []).append(f"({group[0]};{group[1]})")
                first.setdefault(key, e)
        name = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
        for key, groups in picked.items():
            e = first[key]
            built = build(cell_scenario(e.formation, e.terrain, duration=args.duration,
                                        seed=args.seed))
            label = f"{name}:{', '.join(groups)} {e.formation} gait of {e.terrain} on {e.terrain}"
            rows.append(_run(label, lambda: simulate_gait(
                built, e.parameters, duration=args.duration,
                stop_at_route_end=not args.full_horizon)))
            print(json.dumps(rows[-1]), flush=True)
    if args.json:
        atomic_write_json(args.json, rows, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
