"""Flicker and delay of the surface class seen in the loop (issue 15 §5).

Runs a scenario with a camera (default ``mixed_course_adaptive``, its whole
duration) with the classifier's temporal fusion off (``camera.fusion: 1``)
and on (the scenario's value), writes each run to ``OUT/fusion_<n>/`` and
prints :func:`modrob_drake.perception.loop.flicker_report` for each: changes
of the seen group per metre against the true changes, and the delay until a
new surface is seen stably.

    python bench/perception_loop.py [--scenario NAME] [--duration S] [--out DIR]
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path


def main() -> int:
    from modrob_drake import scenario as sc
    from modrob_drake.builder import build
    from modrob_drake.cli import resolve_scenario_file
    from modrob_drake.perception.loop import flicker_report
    from modrob_drake.simulate import simulate, write_outputs

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="mixed_course_adaptive")
    ap.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    ap.add_argument("--fusion", default="1,default", help="fusion values to compare")
    ap.add_argument("--out", default="out/perception_loop")
    args = ap.parse_args()
    base = sc.load_scenario(resolve_scenario_file(args.scenario))
    if args.duration:
        base.duration = args.duration
    report = {}
    for f in args.fusion.split(","):
        s = copy.deepcopy(base)
        if f != "default":
            s.camera.fusion = int(f)
        built = build(s)
        res = simulate(built, progress=False, record=False)
        out = Path(args.out) / f"fusion_{s.camera.fusion}"
        write_outputs(res, out)
        r = flicker_report(out, Path(built.course_sdf).parent / "course.json")
        report[f"fusion_{s.camera.fusion}"] = r
        print(f"fusion {s.camera.fusion}: {r['distance_m']:.2f} m travelled; seen group changed "
              f"{r['seen_changes']} times ({r['seen_changes_per_m']:.2f}/m), true group "
              f"{r['true_changes']} times ({r['true_changes_per_m']:.2f}/m): ratio "
              f"{r['ratio']:.2f}; route changes {r['route_changes']} (ratio "
              f"{r['ratio_route']:.1f}); agreement {100 * r['agreement']:.1f} %; delay median "
              f"{r['delay_median_s']} s, never stable {r['never_stable']} of "
              f"{len(r['delays_s'])}")
    (Path(args.out) / "report.json").write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
