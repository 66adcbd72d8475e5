"""Where a study cell's plant time goes: CPU per simulated second with and without mesh contact.

    python bench/contact_cost.py STUDY_DIR CELL [CELL ...] [--duration 30] [--seed 1000]
                                 [--chunk 0.5] [--json OUT]

A cell is a folder name under ``STUDY_DIR/cells`` (``caterpillar-9__rough@0.03``).
Its optimised gait (``best.yaml``) runs open loop on the cell's terrain, held-out
instance ``--seed`` (:func:`modrob_drake.study.cells.gait_scenario`), with every
set-point prepared beforehand, so what is timed is the plant alone: one
``AdvanceTo`` per ``--chunk`` simulated seconds, its CPU time. After each chunk
the plant's contact results are read: hydroelastic contact surfaces (the modules'
compliant boxes against a rigid terrain *mesh*: rough patches, arcs) and their
polygons, and point contacts (boxes and spheres against the ground's and the
stairs' boxes). A chunk is a *mesh* chunk when it ends with a hydroelastic
surface, else a *point* chunk.

Prints one JSON object per cell (and ``--json``: them as a list): the terrain's
collision-mesh triangles, and for the point and mesh chunks their count and
the median and largest CPU seconds per simulated second. On the same rollout
the two medians say how much a mesh patch costs the plant against the ground
and the stairs, whatever the machine's speed that hour. The peer's counterpart
is ``bench/peer_revolve2.py --terrain flat`` against ``--terrain rugged``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from modrob_drake._io import atomic_write_json  # noqa: E402
from modrob_drake.builder import build  # noqa: E402
from modrob_drake.outdir import check_file_arg  # noqa: E402
from modrob_drake.study.cells import gait_scenario, load_cell  # noqa: E402
from modrob_drake.systems.playback import prepared_simulator  # noqa: E402


def _mesh_triangles(built) -> int:
    """Triangles of the course's collision meshes (0 for boxes-only courses)."""
    side = built.course_sidecar or {}
    total = 0
    for entry in side.get("patches", []):
        rel = entry.get("collision_mesh")
        if rel and built.course_sdf is not None:
            mesh = trimesh.load(Path(built.course_sdf).parent / rel, force="mesh")
            total += len(mesh.faces)
    return total


def _summary(cpu: list[float]) -> dict:
    return {"chunks": len(cpu),
            "cpu_s_per_sim_s_median": float(np.median(cpu)) if cpu else None,
            "cpu_s_per_sim_s_max": float(np.max(cpu)) if cpu else None}


def measure_cell(cell_dir: Path, duration: float, seed: int, chunk: float) -> dict:
    """The chunked plant-only rollout of one cell's gait (module docstring)."""
    cell = load_cell(cell_dir / "cell.json")
    built = build(gait_scenario(cell, cell.terrain, cell_dir, max(duration, 1.0), seed),
                  open_loop=True)
    sim = prepared_simulator(built, duration)
    plant = built.plant
    plant_context = plant.GetMyContextFromRoot(sim.get_context())
    port = plant.get_contact_results_output_port()
    point, mesh, polygons = [], [], []
    k = 0
    while (k + 1) * chunk <= duration + 1e-9:
        k += 1
        c0 = time.process_time()
        sim.AdvanceTo(k * chunk)
        cpu = (time.process_time() - c0) / chunk
        results = port.Eval(plant_context)
        n_hydro = results.num_hydroelastic_contacts()
        if n_hydro:
            mesh.append(cpu)
            polygons.append(sum(results.hydroelastic_contact_info(i).contact_surface()
                                .num_faces() for i in range(n_hydro)))
        else:
            point.append(cpu)
    return {"cell": cell_dir.name, "seed": seed, "duration": k * chunk, "chunk": chunk,
            "time_step": built.scenario.plant_config.time_step,
            "collision_mesh_triangles": _mesh_triangles(built),
            "point_chunks": _summary(point), "mesh_chunks": _summary(mesh),
            "mesh_polygons_median": float(np.median(polygons)) if polygons else None,
            "mesh_over_point": (float(np.median(mesh) / np.median(point))
                                if mesh and point else None)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", help="a study folder (holds cells/)")
    ap.add_argument("cells", nargs="+", help="cell folder names under STUDY/cells")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--chunk", type=float, default=0.5)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    if not args.chunk > 0 or not args.duration >= args.chunk:
        ap.error(f"need 0 < --chunk <= --duration; got {args.chunk}, {args.duration}")
    check_file_arg(ap, args.json)
    dirs = [Path(args.study) / "cells" / name for name in args.cells]
    missing = [str(d) for d in dirs if not (d / "cell.json").is_file()]
    if missing:
        ap.error(f"no finished cell (cell.json) in {missing}")
    rows = []
    for d in dirs:
        rows.append(measure_cell(d, args.duration, args.seed, args.chunk))
        print(json.dumps(rows[-1]), flush=True)
    if args.json:
        atomic_write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
