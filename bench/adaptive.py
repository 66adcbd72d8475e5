"""The adaptive robot against fixed gaits on the mixed course (SPEC §6, issue: the report's aim).

    python bench/adaptive.py [--scenario systems/mixed_course_adaptive.yaml] [--duration S] [--json OUT]

Runs the adaptive scenario (camera → SurfaceClassifier → GaitSupervisor →
CPG parameters) and then the same formation on the same course with
every gait the policy lists for that formation held fixed (no camera, no
supervisor; ``policy_groups``: the groups the policy uses it for), plus the
scenario's own preset gait. Prints JSON: per run Val with T the time
along the whole route (``val_to_route_end``), whether and when it reached the
route's end, progress, and the gait switches of the adaptive run.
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
from modrob_drake.builder import build, resolve_data_path  # noqa: E402
from modrob_drake.policy import GaitPolicy  # noqa: E402
from modrob_drake.simulate import simulate  # noqa: E402


def _figures(result) -> dict:
    s = result.summary()
    return {k: s[k] for k in ("val", "val_to_route_end", "route_completed", "completion_time",
                              "progress", "tr", "v_tr", "a_tr", "total_time", "wall_time")}


def _fixed(base: sc.Scenario, vector: np.ndarray) -> sc.Scenario:
    """The base scenario with the gait of a policy vector fixed, no camera, no supervisor."""
    s = copy.deepcopy(base)
    c = s.controller
    n = (len(vector) - 2) // 2
    c.frequency = float(vector[0])
    c.amplitude = [float(v) for v in vector[1:1 + n]]
    c.offset = [float(v) for v in vector[1 + n:1 + 2 * n]]
    if c.phase_offsets:
        c.phase_offsets = [float(vector[-1]) * p for p in c.phase_offsets]
    else:
        c.phase_lag = float(vector[-1])
    s.camera.enabled = False
    s.supervisor.policy = ""
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "systems" / "mixed_course_adaptive.yaml"))
    ap.add_argument("--duration", type=float)
    ap.add_argument("--json")
    args = ap.parse_args()
    base = sc.load_scenario(args.scenario)
    if args.duration:
        base.duration = args.duration
    policy = GaitPolicy.load(resolve_data_path(base.supervisor.policy))
    runs = {}
    built = build(base)
    r = simulate(built, progress=False)
    runs["adaptive"] = _figures(r)
    g = r.timeline["active_group"][1]
    t = r.timeline["active_group"][0]
    switches = [(float(t[k]), [int(v) for v in g[k]]) for k in range(1, len(t))
                if np.any(g[k] != g[k - 1])]
    runs["adaptive"]["switches"] = switches
    preset = copy.deepcopy(base)
    preset.camera.enabled = False
    preset.supervisor.policy = ""
    runs["fixed: preset gait"] = _figures(simulate(build(preset), progress=False))
    # Every gait the policy lists for this formation (a cross-evaluated policy lists
    # every optimised gait under each group, not only the chosen ones), each once.
    gaits: dict[tuple, dict] = {}
    for e in policy.entries:
        if e.formation != built.formation.name:
            continue
        g = gaits.setdefault(e.parameters, {"terrain": e.terrain, "used_for": []})
        best = policy.best(e.group, e.formation)
        if best is not None and best.parameters == e.parameters \
                and list(e.group) not in g["used_for"]:
            g["used_for"].append(list(e.group))
    for params, g in gaits.items():
        name = f"fixed: gait of {g['terrain']}"
        runs[name] = _figures(simulate(build(_fixed(base, np.asarray(params))), progress=False))
        runs[name]["policy_groups"] = g["used_for"]
    fixed_vals = [v["val_to_route_end"] for k, v in runs.items() if k.startswith("fixed")]
    out = {"scenario": Path(args.scenario).stem, "duration": base.duration, "runs": runs,
           "adaptive_beats_every_fixed_gait": bool(runs["adaptive"]["val_to_route_end"]
                                                   < min(fixed_vals))}
    text = json.dumps(out, indent=2)
    if args.json:
        atomic_write_json(args.json, out)
    print(text)


if __name__ == "__main__":
    main()
