"""Terrain benchmark: generation time per preset and the caterpillar's realtime factor on each.

    python bench/terrain.py [--duration 10] [--presets flat,mixed,...]

Prints JSON: per preset the course generation time (fresh, no cache), the
number of triangles, the contact mode the builder chose, and the 6-module
caterpillar's realtime factor (wall and CPU-time) and progress at the
scenario's default time step, beside the same on the plain flat ground.
Issue target: every preset >= 5x realtime, single process.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modrob_drake import scenario as sc  # noqa: E402
from modrob_drake.builder import build  # noqa: E402
from modrob_drake.simulate import simulate  # noqa: E402
from modrob_drake.terrain import PRESETS, preset  # noqa: E402


def run(terrain: str | None, duration: float, cache: str) -> dict:
    text = "s:\n  formation: {preset: caterpillar-6}\n"
    if terrain:
        text += f"  terrain: {{preset: {terrain}, cache_dir: '{cache}'}}\n"
    built = build(sc.load_scenario(data=text))
    r = simulate(built, duration, progress=False)
    inspector = built.scene_graph.model_inspector()
    names = [inspector.GetName(g) for g in inspector.GetAllGeometryIds()]
    mode = "hydroelastic" if any(n.endswith("_box") for n in names) else "points"
    return {"realtime_factor": r.realtime_factor, "cpu_realtime_factor": duration / r.cpu_time,
            "progress": r.progress(), "contact": mode}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--presets", default=",".join(PRESETS))
    args = ap.parse_args()
    out = {"duration": args.duration, "flat_ground": None, "presets": {}}
    with tempfile.TemporaryDirectory() as cache:
        out["flat_ground"] = run(None, args.duration, cache)
        for name in args.presets.split(","):
            t0 = time.perf_counter()
            course = preset(name)
            gen = time.perf_counter() - t0
            tris = sum(p.triangle_count for p in course.patches)
            row = {"generation_s": gen, "triangles": tris}
            row.update(run(name, args.duration, cache))
            out["presets"][name] = row
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
