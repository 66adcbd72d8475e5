"""The report's aim (SPEC §6): which formation for which surface.

For each terrain class and each formation (each made of the same module):
optimise the CPG gait on training instances of the terrain (the optimisation
engine of :mod:`modrob_drake.optimize`, objective Val, eq. 21), then re-score
the best gait with Val on ``instances`` terrain instances never used during
optimisation (their height variation is drawn from other seeds). The result is
the table "terrain class × formation → Val" and the policy that says which
formation and gait to use for which surface group.

Outputs in ``out``:

* ``cells/<formation>__<terrain>/`` — each cell's optimisation (journal,
  best.yaml, history.csv, convergence.png) and ``cell.json`` (its re-scores);
* ``table.csv`` (one row per cell), ``table.md`` (terrain × formation);
* ``policy.yaml`` (:class:`~modrob_drake.policy.GaitPolicy`);
* ``heatmap.png``;
* ``recordings/<terrain>.html`` — the best formation on each terrain.

Resumable: a cell whose ``cell.json`` exists (for the same settings) is
skipped; an interrupted cell resumes its optimisation journal.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import scenario as sc
from .._io import atomic_path, atomic_write_json, atomic_write_text
from ..formation import from_name
from ..gaits import preset_gait
from ..policy import GaitPolicy, PolicyEntry

DEFAULT_FORMATIONS = ("caterpillar-6", "snake-8", "quadruped")
DEFAULT_TERRAINS = ("flat", "incline_10", "rough_small", "arc_hump_small",
                    "stairs_up_small", "stairs_up_large")
#: Target speed V of the score per formation kind: about 80 % of what the
#: preset gait reaches on flat ground (SPEC §5: "at most 80 % of its top speed").
TARGET_SPEED = {"caterpillar": 0.08, "snake": 0.15, "quadruped": 0.1}
#: Seeds of the held-out instances start here (training uses random_seed + 0..K-1).
HOLDOUT_SEED_BASE = 1000
#: A cell "can cross" a terrain when at least this share of unseen instances succeed.
MIN_SUCCESS = 0.8
#: Where the formation's centre of mass starts (x, y) [m], on the course's flat run-in.
START_XY = (0.35, 0.0)


def _kind(formation: str) -> str:
    return formation.split("-")[0]


def cell_scenario(formation: str, terrain: str, *, duration: float, seed: int = 0
                  ) -> sc.Scenario:
    """The scenario of one study cell: the formation's preset gait, heading +x, on ``terrain``."""
    gait = preset_gait(formation)
    f = from_name(formation)
    if f.fixed_base:
        raise ValueError(f"formation {formation!r} has a fixed base: it cannot travel")
    s = sc.Scenario()
    s.formation.preset = formation
    s.formation.base_yaw_deg = gait.heading_yaw_deg
    # Put the centre of mass (equal module masses: the mean module position) on START_XY.
    c = np.mean([X[:3, 3] for X in f.module_poses()], axis=0)
    yaw = math.radians(gait.heading_yaw_deg)
    cx = math.cos(yaw) * c[0] - math.sin(yaw) * c[1]
    cy = math.sin(yaw) * c[0] + math.cos(yaw) * c[1]
    s.formation.base_xyz = [START_XY[0] - cx, START_XY[1] - cy, 0.0]
    s.controller = copy.deepcopy(gait.controller)
    s.terrain.preset = terrain
    s.terrain.seed = -1  # the scenario's random_seed: one terrain instance per seed
    s.duration = float(duration)
    s.random_seed = int(seed)
    s.route.target_speed = TARGET_SPEED.get(_kind(formation), 0.08)
    s.visualization.recording = False
    return s.validate()


def terrain_group(terrain: str) -> tuple[int, int]:
    """The classification group (U, V) of a terrain preset: its features' (largest V) group."""
    from ..terrain import preset

    groups = [tuple(p["group"]) for p in preset(terrain).sidecar()["patches"] if p["group"]]
    if not groups:
        return (1, 1)
    u = max(g[0] for g in groups)
    v = max(g[1] for g in groups)
    return (u, v)


def rescore(scenario: sc.Scenario, seeds: Sequence[int], *, duration: float | None = None
            ) -> list[dict]:
    """Run ``scenario`` on each terrain seed; Val and its terms, speed, success per instance.

    Success (SPEC §6: "reached the route's end without falling or diverging"):
    the centre of mass reached the end of the course's route within the
    duration (then the score stops there, T = the time it took). ``val`` is the
    report's Val with T the time of motion along the whole route
    (:meth:`~modrob_drake.simulate.RunResult.val_to_route_end`: extrapolated at
    the target speed for a run that did not finish); ``val_scored`` is Val of
    the simulated part alone.
    """
    from ..builder import build
    from ..simulate import SimulationDiverged, simulate

    rows = []
    for seed in seeds:
        s = copy.deepcopy(scenario)
        s.random_seed = int(seed)
        built = build(s)
        d = s.duration if duration is None else duration
        try:
            r = simulate(built, d, progress=False, stop_at_route_end=True)
        except SimulationDiverged as e:
            rows.append({"seed": int(seed), "success": False, "reason": f"diverged: {e}"[:200]})
            continue
        sc_ = r.score
        t_end = r.completion_time if r.route_completed else d
        row = {"seed": int(seed), "val": r.val_to_route_end(), "val_scored": sc_.val,
               "tr": sc_.tr, "v_tr": sc_.v_tr, "a_tr": sc_.a_tr, "total_time": sc_.total_time,
               "speed": r.progress() / t_end, "progress": r.progress(),
               "completion_time": r.completion_time,
               "success": bool(r.route_completed and np.all(np.isfinite(r.com_p)))}
        if not row["success"]:
            length = float(np.sum(np.linalg.norm(np.diff(built.route_W[:, :2], axis=0), axis=1)))
            row["reason"] = f"{row['progress']:.2f} m of the {length:.2f} m route in {d:g} s"
        rows.append(row)
    return rows


def _stats(rows: list[dict], key: str) -> tuple[float, float]:
    vals = [r[key] for r in rows if r.get(key) is not None and math.isfinite(r[key])]
    if not vals:
        return float("nan"), float("nan")
    return float(np.mean(vals)), float(np.std(vals))


@dataclass
class StudySettings:
    """Everything that decides a study's numbers (part of each cell's identity)."""

    formations: tuple[str, ...] = DEFAULT_FORMATIONS
    terrains: tuple[str, ...] = DEFAULT_TERRAINS
    budget: int = 40
    instances: int = 3
    train_instances: int = 1
    optimizer: str = "cmaes"
    duration: float = 60.0
    seed: int = 0

    def key(self) -> dict:
        """The settings that decide a cell's numbers (a cell is reused only for the same key)."""
        return {"budget": self.budget, "instances": self.instances,
                "train_instances": self.train_instances, "optimizer": self.optimizer,
                "duration": self.duration, "seed": self.seed}


def _validate(st: StudySettings) -> None:
    from ..terrain import PRESETS

    if not st.formations:
        raise ValueError("--formations: give at least one formation")
    for f in st.formations:
        preset_gait(f)  # unknown formation → ValueError
        if from_name(f).fixed_base:
            raise ValueError(f"--formations: {f!r} has a fixed base and cannot travel")
    if not st.terrains:
        raise ValueError("--terrains: give at least one terrain")
    for t in st.terrains:
        if t not in PRESETS:
            raise ValueError(f"--terrains: {t!r} is not one of {list(PRESETS)}")
    if st.budget < 1:
        raise ValueError(f"--budget must be >= 1; got {st.budget}")
    if st.instances < 1:
        raise ValueError(f"--instances must be >= 1; got {st.instances}")
    if not (math.isfinite(st.duration) and st.duration > 0):
        raise ValueError(f"--duration must be positive; got {st.duration}")


def run_cell(formation: str, terrain: str, st: StudySettings, cell_dir: Path, *,
             workers: int | None, executor: str, address: str | None, resume: bool,
             progress: bool) -> dict:
    """Optimise one (formation, terrain) cell and re-score it on unseen instances."""
    from ..optimize import optimize

    done = cell_dir / "cell.json"
    if done.is_file():
        cell = json.loads(done.read_text())
        if cell.get("settings") == st.key():
            return cell
        if not resume:
            raise ValueError(f"{done} exists for other settings; use another --out")
    scenario = cell_scenario(formation, terrain, duration=st.duration, seed=st.seed)
    start = time.perf_counter()
    result = optimize(scenario, optimizer=st.optimizer, objective="val", budget=st.budget,
                      workers=workers, executor=executor, address=address, seed=st.seed,
                      out=cell_dir, resume=resume or (cell_dir / "journal.jsonl").exists(),
                      instances=st.train_instances, holdout_instances=0, record=False,
                      progress=progress, label=f"{formation}__{terrain}")
    seeds = [HOLDOUT_SEED_BASE + st.seed * 100 + j for j in range(st.instances)]
    best = result.best_scenario
    rows = rescore(best, seeds)
    from ..builder import make_controller

    n = from_name(formation).num_joints
    vector = make_controller(best.controller, n).params.to_vector()
    cell: dict[str, Any] = {
        "formation": formation, "terrain": terrain, "group": list(terrain_group(terrain)),
        "settings": st.key(), "holdout_seeds": seeds, "instances": rows,
        "controller": type(best.controller).__name__, "parameters": vector.tolist(),
        "train_val": float(result.best_objective), "start_train_val": result.start_value(),
        "evaluations": result.evaluations, "wall_s": time.perf_counter() - start,
    }
    for key in ("val", "tr", "v_tr", "a_tr", "speed"):
        cell[f"{key}_mean"], cell[f"{key}_std"] = _stats(rows, key)
    cell["success"] = float(np.mean([r["success"] for r in rows]))
    reasons = sorted({r["reason"] for r in rows if not r["success"] and "reason" in r})
    cell["can_cross"] = cell["success"] >= MIN_SUCCESS
    cell["note"] = "" if cell["can_cross"] else \
        f"cannot cross: {cell['success']:.0%} of unseen instances succeeded ({'; '.join(reasons)})"
    atomic_write_json(done, cell)
    return cell


def table_csv(cells: list[dict]) -> str:
    """``table.csv``: one row per (terrain, formation) cell — Val (eq. 21) and its terms, speed, success."""
    buf = io.StringIO()
    cols = ["terrain", "group", "formation", "val_mean", "val_std", "tr_mean", "v_tr_mean",
            "a_tr_mean", "speed_mean", "success", "can_cross", "note"]
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for c in cells:
        w.writerow([c["terrain"], "(%d;%d)" % tuple(c["group"]), c["formation"]]
                   + [f"{c[k]:.6g}" for k in cols[3:10]] + [c["can_cross"], c["note"]])
    return buf.getvalue()


def table_md(cells: list[dict], formations: Sequence[str], terrains: Sequence[str]) -> str:
    """``table.md``: terrain class × formation → Val ± std (success), and the best formation."""
    by = {(c["terrain"], c["formation"]): c for c in cells}
    lines = ["| terrain (group) | " + " | ".join(formations) + " | best |",
             "|---|" + "---|" * (len(formations) + 1)]
    for t in terrains:
        row = []
        best = _best_formation(cells, t)
        group = None
        for f in formations:
            c = by.get((t, f))
            if c is None:
                row.append("–")
                continue
            group = c["group"]
            mark = "" if c["can_cross"] else " ✗"
            row.append(f"{c['val_mean']:.2f} ± {c['val_std']:.2f} ({c['success']:.0%}){mark}")
        g = "" if group is None else " (%d;%d)" % tuple(group)
        crosses = any(c["can_cross"] for c in cells if c["terrain"] == t)
        best_txt = (best or "–") if crosses else f"none crosses (lowest Val: {best or '–'})"
        lines.append(f"| {t}{g} | " + " | ".join(row) + f" | {best_txt} |")
    lines.append("")
    lines.append("Val = Tr + V_tr + A_tr + T (report eq. 21; smaller is better), mean ± std "
                 "over unseen terrain instances; (x%) = share of them crossed; ✗ = cannot "
                 f"cross (success < {MIN_SUCCESS:.0%}), see table.csv for the reason.")
    return "\n".join(lines) + "\n"


def _best_formation(cells: list[dict], terrain: str) -> str | None:
    cands = [c for c in cells if c["terrain"] == terrain and math.isfinite(c["val_mean"])]
    good = [c for c in cands if c["can_cross"]] or cands
    return min(good, key=lambda c: c["val_mean"])["formation"] if good else None


def make_policy(cells: list[dict]) -> GaitPolicy:
    """The policy: one entry per cell that produced a finite Val."""
    entries = []
    for c in cells:
        if not math.isfinite(c["val_mean"]):
            continue
        entries.append(PolicyEntry(group=tuple(c["group"]), formation=c["formation"],
                                   controller=c["controller"],
                                   parameters=tuple(c["parameters"]), val=c["val_mean"],
                                   terrain=c["terrain"], success=c["success"]))
    return GaitPolicy(tuple(entries))


def plot_heatmap(cells: list[dict], formations: Sequence[str], terrains: Sequence[str],
                 path: Path) -> Path:
    """``heatmap.png``: mean Val per cell (red ✗: cannot cross)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = {(c["terrain"], c["formation"]): c for c in cells}
    M = np.full((len(terrains), len(formations)), np.nan)
    for i, t in enumerate(terrains):
        for j, f in enumerate(formations):
            if (t, f) in by:
                M[i, j] = by[(t, f)]["val_mean"]
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(formations), 1.2 + 0.55 * len(terrains)))
    im = ax.imshow(M, cmap="viridis_r", aspect="auto")
    for i, t in enumerate(terrains):
        for j, f in enumerate(formations):
            c = by.get((t, f))
            if c is None:
                continue
            txt = f"{c['val_mean']:.1f}\n{c['success']:.0%}" + ("" if c["can_cross"] else " ✗")
            ax.text(j, i, txt, ha="center", va="center", fontsize=8,
                    color="white" if c["can_cross"] else "red")
    ax.set_xticks(range(len(formations)), formations)
    ax.set_yticks(range(len(terrains)), terrains)
    ax.set_title("Val (eq. 21, lower is better) on unseen instances")
    fig.colorbar(im, ax=ax, label="Val")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
    return path


def record_best(cells: list[dict], terrain: str, out: Path, duration: float) -> Path | None:
    """A Meshcat recording of the best formation's optimised gait on ``terrain``."""
    from pydrake.geometry import Meshcat

    from ..builder import build
    from ..simulate import simulate

    best = _best_formation(cells, terrain)
    if best is None:
        return None
    cell = next(c for c in cells if c["terrain"] == terrain and c["formation"] == best)
    scenario = sc.load_scenario(out / "cells" / f"{best}__{terrain}" / "best.yaml")
    scenario.random_seed = cell["holdout_seeds"][0]
    built = build(scenario, meshcat=Meshcat())
    r = simulate(built, duration, progress=False, record=True)
    return atomic_write_text(out / "recordings" / f"{terrain}.html", r.recording_html)


def study(settings: StudySettings, out: str | Path, *, workers: int | None = None,
          executor: str = "process", address: str | None = None, resume: bool = False,
          progress: bool = True, record: bool = True) -> dict:
    """Run the whole study (SPEC §6) and write its outputs; returns a summary dict."""
    _validate(settings)
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not resume \
            and not (out / "study.json").is_file():
        raise ValueError(f"{out} exists and is not empty; use --resume or another --out")
    out.mkdir(parents=True, exist_ok=True)
    meta = {"settings": settings.key(), "formations": list(settings.formations),
            "terrains": list(settings.terrains)}
    prev = out / "study.json"
    if prev.is_file():
        old = json.loads(prev.read_text())
        if old.get("settings") != meta["settings"] and not resume:
            raise ValueError(f"{out} holds a study with other settings; use another --out")
    atomic_write_json(prev, meta)
    cells = []
    for t in settings.terrains:
        for f in settings.formations:
            cells.append(run_cell(f, t, settings, out / "cells" / f"{f}__{t}",
                                  workers=workers, executor=executor, address=address,
                                  resume=resume, progress=progress))
    atomic_write_text(out / "table.csv", table_csv(cells))
    atomic_write_text(out / "table.md", table_md(cells, settings.formations, settings.terrains))
    make_policy(cells).write(out / "policy.yaml")
    plot_heatmap(cells, settings.formations, settings.terrains, out / "heatmap.png")
    recordings = []
    if record:
        for t in settings.terrains:
            p = record_best(cells, t, out, settings.duration)
            if p is not None:
                recordings.append(str(p))
    return {"cells": len(cells), "out": str(out), "recordings": recordings,
            "best": {t: _best_formation(cells, t) for t in settings.terrains}}
