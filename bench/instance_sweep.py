"""How robust is a gait to a stairs level's instance parameters? One parameter varied at a time.

    python bench/instance_sweep.py --formation caterpillar-9 --terrain stairs_up@0.08
        [--gait STUDY/cells/caterpillar-9__stairs_up@0.08] [--vary shift=-0.15:0.15:9]
        [--vary mu=0.7,0.75,0.85,0.9] [--vary tread=0.17,0.2,0.23] [--duration 60]
        [--reflex retry=true] [--json OUT]

A ladder level's held-out instances differ from its nominal course (seed 0) in
several parameters at once (:func:`modrob_drake.terrain.ladders.instance_variation`:
the stairs' start ``shift``, their ``tread`` depth, the friction ``mu``; for
``stairs_down`` the top ``landing`` instead of the shift). So "2 of 6 held-out
courses crossed" does not say which of them decides. This bench runs the gait
(the formation's preset gait, or ``--gait``: a study cell's ``best.yaml``) on
the nominal course and on copies of it with one parameter set to each value
of a ``--vary`` (``name=v1,v2,...`` or ``name=lo:hi:n``), the others nominal.
Each course is written as a course spec file (:mod:`modrob_drake.terrain.spec`,
``end_on_top`` for the climbing route) into a temporary folder, after checking
that the nominal spec gives exactly the level's own course (the same sidecar),
and is run to the end as the study re-scores
(:func:`modrob_drake.study.cells.rescore`). Prints one JSON object: per case
the parameter, its value, success, Val (report eq. 21, T to the route's end)
and the measured reason where it did not cross; per parameter the cases
crossed. ``--reflex`` runs every case with those settings of the scenario key
``reflex:`` (:mod:`modrob_drake.systems.reflex`), closed loop.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modrob_drake._io import atomic_write_json  # noqa: E402
from modrob_drake.outdir import check_file_arg  # noqa: E402
from modrob_drake.scenario import reflex_from_text  # noqa: E402
from modrob_drake.study.cells import cell_scenario, gait_scenario, load_cell, rescore  # noqa: E402
from modrob_drake.terrain import ladders  # noqa: E402
from modrob_drake.terrain.presets import preset  # noqa: E402
from modrob_drake.terrain.spec import course_from_spec  # noqa: E402

#: Parameters each stairs ladder's instances vary (ladders._stairs_up / _stairs_down).
PARAMS = {"stairs_up": ("shift", "tread", "mu"), "stairs_down": ("tread", "landing", "mu")}


def level_spec(ladder: str, height: float, v: ladders.Variation) -> dict:
    """The course spec of stairs ladder ``ladder`` at step ``height`` with instance ``v``."""
    if ladder == "stairs_up":
        return {"patches": [{"kind": "stairs", "direction": 1, "width": ladders.WIDTH,
                             "steps": 4, "step_height": height, "step_depth": v.tread,
                             "landing_depth": 1.0}],
                "start": ladders.START + v.shift, "mu": v.mu, "end_on_top": True}
    return {"patches": [{"kind": "stairs", "direction": -1, "width": ladders.WIDTH, "steps": 3,
                         "step_height": height, "step_depth": v.tread,
                         "landing_depth": v.landing}], "start": 0.0, "mu": v.mu}


def _values(text: str) -> tuple[str, list[float]]:
    name, sep, rest = text.partition("=")
    if not sep or not rest:
        raise ValueError(f"--vary {text!r}: give name=v1,v2,... or name=lo:hi:n")
    try:
        if ":" in rest:
            lo, hi, n = rest.split(":")
            if int(n) < 1:
                raise ValueError
            return name, [float(x) for x in np.linspace(float(lo), float(hi), int(n))]
        return name, [float(x) for x in rest.split(",")]
    except ValueError:
        raise ValueError(f"--vary {text!r}: values must be numbers (lo:hi:n with n >= 1)") \
            from None


def main(argv=None) -> int:
    """Print the sweep (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--formation", required=True)
    ap.add_argument("--terrain", required=True, help="a stairs_up or stairs_down level")
    ap.add_argument("--gait", help="a study cell folder (cell.json, best.yaml); default the "
                    "formation's preset gait")
    ap.add_argument("--vary", action="append", default=[],
                    help="name=v1,v2,... or name=lo:hi:n (repeatable)")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--reflex", metavar="KEY=VALUE,...",
                    help="run with the reflex settings (scenario key reflex:), e.g. retry=true")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    check_file_arg(ap, args.json)
    ladder, _, level = args.terrain.partition("@")
    if ladder not in PARAMS or not level:
        ap.error(f"--terrain {args.terrain!r}: a level of {' or '.join(PARAMS)} "
                 "(e.g. stairs_up@0.08)")
    try:
        height = float(level)
        varies = [_values(v) for v in args.vary]
    except ValueError as e:
        ap.error(str(e))
    for name, _ in varies:
        if name not in PARAMS[ladder]:
            ap.error(f"--vary {name}: {ladder}'s instances vary {', '.join(PARAMS[ladder])}")
    nominal = ladders.instance_variation(0)
    try:
        want = preset(args.terrain, seed=0).sidecar()
    except ValueError as e:
        ap.error(f"--terrain {args.terrain!r}: {e}")
    if course_from_spec(level_spec(ladder, height, nominal)).sidecar() != want:
        ap.error(f"the nominal spec of {args.terrain} is not the level's course (has "
                 "modrob_drake.terrain.ladders changed?)")
    if args.gait:
        try:
            cell = load_cell(Path(args.gait) / "cell.json")
            base = gait_scenario(cell, args.terrain, Path(args.gait), args.duration, 0)
        except (OSError, ValueError) as e:
            ap.error(f"--gait {args.gait}: {e}")
        if cell.formation != args.formation:
            ap.error(f"--gait {args.gait}: a {cell.formation} cell, not {args.formation}")
    else:
        base = cell_scenario(args.formation, args.terrain, duration=args.duration)
    if args.reflex:
        try:
            base.reflex = reflex_from_text(args.reflex)
            base.validate()
        except ValueError as e:
            ap.error(f"--reflex: {e}")
    cases = [("nominal", None)] + [(n, x) for n, xs in varies for x in xs]
    rows = []
    with tempfile.TemporaryDirectory(prefix="instance_sweep_") as tmp:
        for k, (name, value) in enumerate(cases):
            v = nominal if value is None else nominal._replace(**{name: value})
            path = Path(tmp) / f"case{k}.yaml"
            path.write_text(yaml.safe_dump(level_spec(ladder, height, v)))
            base.terrain.preset, base.terrain.spec_file = "", str(path)
            r = rescore(base.validate(), [0])[0]
            rows.append({"param": name, "value": value, "success": bool(r["success"]),
                         "val": None if r.get("val") is None else round(float(r["val"]), 2),
                         "reason": r.get("reason") or r.get("invalid_reason") or None})
            shown = value if value is None else round(value, 4)
            print(f"{name}={shown}: {'crossed' if r['success'] else 'not crossed'}",
                  file=sys.stderr, flush=True)
    summary = {n: f"{sum(r['success'] for r in rows if r['param'] == n)} of "
               f"{sum(r['param'] == n for r in rows)}" for n, _ in [("nominal", 0)] + varies}
    report = {"settings": vars(args),
              "reflex": dataclasses.asdict(base.reflex) if args.reflex else None,
              "nominal": nominal._asdict(), "cases": rows,
              "crossed": summary}
    if args.json:
        atomic_write_json(args.json, report)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
