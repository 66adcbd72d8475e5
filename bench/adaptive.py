"""The adaptive robot against fixed gaits on the mixed course (SPEC §6, issue: the report's aim).

    python bench/adaptive.py [--scenario systems/mixed_course_adaptive.yaml] [--terrain PRESET]
                             [--policy FILE] [--switch-on seen|reached] [--hold-time S]
                             [--seeds 0,1,2] [--duration S] [--json OUT]

Runs the adaptive scenario (camera → SurfaceClassifier → GaitSupervisor →
CPG parameters) and then the same formation on the same course with
every gait the policy lists for that formation held fixed (no camera, no
supervisor; ``policy_groups``: the groups the policy uses it for), plus the
scenario's own preset gait (:func:`modrob_drake.study.adaptive.compare_adaptive`). Prints JSON, per random seed (``--seeds``: the
terrain instance and the camera's noise): per run Val with T the time
along the whole route (``val_to_route_end``), whether and when it reached the
route's end, progress, and the gait switches of the adaptive run (time,
group, x of the centre of mass); then each run's mean Val over the seeds and
on how many seeds the adaptive run beat every fixed gait.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modrob_drake import scenario as sc  # noqa: E402
from modrob_drake._io import atomic_write_json  # noqa: E402
from modrob_drake.builder import resolve_data_path  # noqa: E402
from modrob_drake.outdir import check_file_arg  # noqa: E402
from modrob_drake.policy import SWITCH_ON, GaitPolicy  # noqa: E402
from modrob_drake.study.adaptive import compare_adaptive  # noqa: E402


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "systems" / "mixed_course_adaptive.yaml"))
    ap.add_argument("--terrain", help="terrain preset instead of the scenario's "
                    "(e.g. mixed: the small-feature course)")
    ap.add_argument("--policy", help="policy file instead of the scenario's")
    ap.add_argument("--switch-on", choices=SWITCH_ON,
                    help="the supervisor's switch_on instead of the scenario's")
    ap.add_argument("--hold-time", type=float, help="the supervisor's hold_time [s]")
    ap.add_argument("--seeds", default="",
                    help="comma-separated random seeds (terrain instance and camera noise); "
                    "default the scenario's")
    ap.add_argument("--duration", type=float)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    check_file_arg(ap, args.json)
    base = sc.load_scenario(args.scenario)
    if args.duration:
        base.duration = args.duration
    if args.terrain:
        base.terrain.preset = args.terrain
    if args.policy:
        base.supervisor.policy = args.policy
    if args.switch_on:
        base.supervisor.switch_on = args.switch_on
    if args.hold_time is not None:
        base.supervisor.hold_time = args.hold_time
    base.validate()
    policy = GaitPolicy.load(resolve_data_path(base.supervisor.policy))
    seeds = [int(v) for v in args.seeds.split(",") if v.strip()] or [base.random_seed]
    per_seed = {}
    for seed in seeds:
        s = copy.deepcopy(base)
        s.random_seed = seed
        per_seed[str(seed)] = compare_adaptive(s, policy)
    names = list(per_seed[str(seeds[0])]["runs"])
    mean_val = {k: float(np.mean([per_seed[str(sd)]["runs"][k]["val_to_route_end"]
                                  for sd in seeds])) for k in names}
    sup = base.supervisor
    out = {"scenario": Path(args.scenario).stem, "terrain": base.terrain.preset,
           "policy": sup.policy, "switch_on": sup.switch_on, "hold_time": sup.hold_time,
           "duration": base.duration, "seeds": seeds, "per_seed": per_seed,
           "mean_val_to_route_end": mean_val,
           "adaptive_beats_every_fixed_gait_on": sum(
               per_seed[str(sd)]["adaptive_beats_every_fixed_gait"] for sd in seeds)}
    text = json.dumps(out, indent=2)
    if args.json:
        atomic_write_json(args.json, out)
    print(text)


if __name__ == "__main__":
    main()
