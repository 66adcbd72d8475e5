"""Flicker and delay of the surface class seen in the loop (issue 15 §5), and the adaptive Val.

Runs a scenario with a camera (default ``mixed_course_adaptive``, its whole
duration) once per camera setting and random seed, writes each run to
``OUT/<setting>/seed<k>/`` and prints, per run,
:func:`modrob_drake.perception.loop.flicker_report` (changes of the seen
group per metre against the true changes, the delay until a new surface is
seen stably) with the run's Val to the route's end (eq. 21, as
``bench/adaptive.py`` reports it for the adaptive run) and the supervisor's
gait switches; then per setting the means over the seeds.

A setting is ``default`` (the scenario's camera) or ``key=value`` pairs of
the scenario's ``camera`` joined by ``+``, e.g. ``fusion=1+lookahead=0``.

    python bench/perception_loop.py [--scenario NAME] [--settings fusion=1+lookahead=0,default]
                                    [--seeds 0,1,2,3,4] [--duration S] [--out DIR]
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np


def _apply(camera, setting: str) -> None:
    if setting == "default":
        return
    for kv in setting.split("+"):
        key, _, value = kv.partition("=")
        if not hasattr(camera, key):
            raise SystemExit(f"--settings: camera has no key {key!r}")
        setattr(camera, key, type(getattr(camera, key))(value))


def main(argv=None) -> int:
    from modrob_drake import scenario as sc
    from modrob_drake._io import atomic_write_json
    from modrob_drake.builder import build
    from modrob_drake.cli import resolve_scenario_file
    from modrob_drake.outdir import OutputDirError, check_dir, check_file
    from modrob_drake.perception.loop import flicker_report
    from modrob_drake.simulate import RUN_OUTPUTS, simulate, write_outputs
    from modrob_drake.study.adaptive import run_figures

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="mixed_course_adaptive")
    ap.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    ap.add_argument("--settings", default="fusion=1+lookahead=0,default",
                    help="camera settings to compare (comma-separated)")
    ap.add_argument("--seeds", default="", help="random seeds (default: the scenario's)")
    ap.add_argument("--out", default="out/perception_loop")
    args = ap.parse_args(argv)
    base = sc.load_scenario(resolve_scenario_file(args.scenario))
    if args.duration:
        base.duration = args.duration
    seeds = [int(v) for v in args.seeds.split(",") if v.strip()] or [base.random_seed]
    settings = args.settings.split(",")

    def run_dir(setting: str, seed: int) -> Path:
        return Path(args.out) / setting.replace("=", "").replace("+", "_") / f"seed{seed}"

    try:  # every folder and file this bench writes, checked before the first run
        check_file(Path(args.out) / "report.json", option="--out")
        for setting in settings:
            for seed in seeds:
                check_dir(run_dir(setting, seed), own=RUN_OUTPUTS, option="--out")
    except OutputDirError as e:
        ap.error(str(e))
    report = {}
    for setting in settings:
        runs = {}
        for seed in seeds:
            s = copy.deepcopy(base)
            s.random_seed = seed
            s.visualization.recording = False
            _apply(s.camera, setting)
            s.validate()
            built = build(s)
            res = simulate(built, progress=False, record=False)
            out = run_dir(setting, seed)
            write_outputs(res, out)
            r = flicker_report(out, Path(built.course_sdf).parent / "course.json")
            t, g = res.timeline["active_group"]
            x = np.interp(t, res.com_t, res.com_p[:, 0])
            r["val_to_route_end"] = run_figures(res)["val_to_route_end"]
            r["switches"] = [(round(float(t[k]), 2), [int(v) for v in g[k]], round(float(x[k]), 3))
                             for k in range(1, len(t)) if np.any(g[k] != g[k - 1])]
            runs[str(seed)] = r
            print(f"{setting} seed {seed}: Val {r['val_to_route_end']:.2f}; seen group changed "
                  f"{r['seen_changes']} times, true {r['true_changes']} (ratio {r['ratio']:.2f}); "
                  f"delay median {r['delay_median_s']} s, never stable {r['never_stable']} of "
                  f"{len(r['delays_s'])}; agreement {100 * r['agreement']:.1f} %; switches "
                  f"{r['switches']}", flush=True)
        report[setting] = {
            "runs": runs,
            "val_mean": float(np.mean([r["val_to_route_end"] for r in runs.values()])),
            "ratio_mean": float(np.mean([r["ratio"] for r in runs.values()])),
            "ratio_max": float(np.max([r["ratio"] for r in runs.values()]))}
        print(f"{setting}: Val mean {report[setting]['val_mean']:.2f}, flicker ratio mean "
              f"{report[setting]['ratio_mean']:.2f} (max {report[setting]['ratio_max']:.2f})",
              flush=True)
    atomic_write_json(Path(args.out) / "report.json", report, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
