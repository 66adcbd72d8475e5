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
* ``cross/<formation>__<gait terrain>__on__<terrain>.json`` — the
  cross-evaluation: every optimised gait of a formation re-scored on
  held-out instances of every terrain of the study (:func:`cross_evaluate`),
  summarised in ``cross.csv`` and ``cross.md``;
* ``policy.yaml`` (:class:`~modrob_drake.policy.GaitPolicy`): per surface group
  and formation, the gait that the cross-evaluation found best on that group's
  terrains (:func:`choose_gaits`) — not necessarily the gait optimised on it;
* ``heatmap.png``;
* ``recordings/<terrain>.html`` — the best formation on each terrain.

Warm start (``StudySettings.warm_start``, ``--warm-start TERRAIN``): the
named terrain's cells run first, and every other cell of the same formation
starts its optimisation from that cell's best gait instead of the preset — a
general gait first, then one refined per terrain. The optimiser evaluates its
start, so each terrain's gait is at least as good as the general one on its
training instance; without it, a small budget often ends near the preset.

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
#: Seeds of the cross-evaluation's instances start here: used neither during
#: optimisation nor for the table's re-scores, so the gait chosen for a group is
#: chosen on instances of its own.
CROSS_SEED_BASE = 2000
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
    #: Held-out instances per (gait, terrain) pair of the cross-evaluation
    #: (None: ``instances``; 0: no cross-evaluation, the policy takes each
    #: cell's own gait). Not part of :meth:`key`: it decides the policy, not a cell.
    cross_instances: int | None = None
    #: Terrain whose optimised gait starts every other terrain's optimisation
    #: (None: all start from the formation's preset gait). Recorded per cell.
    warm_start: str | None = None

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
        try:
            preset_gait(f)  # unknown formation → ValueError
        except ValueError as e:
            raise ValueError(f"--formations: {e}") from None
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
    if st.train_instances < 1:
        raise ValueError(f"--train-instances must be >= 1; got {st.train_instances}")
    if st.warm_start is not None and st.warm_start not in st.terrains:
        raise ValueError(f"--warm-start: {st.warm_start!r} is not one of --terrains {list(st.terrains)}")
    if st.cross_instances is not None and st.cross_instances < 0:
        raise ValueError(f"--cross-instances must be >= 0; got {st.cross_instances}")
    if not (math.isfinite(st.duration) and st.duration > 0):
        raise ValueError(f"--duration must be positive; got {st.duration}")


def run_cell(formation: str, terrain: str, st: StudySettings, cell_dir: Path, *,
             workers: int | None, executor: str, address: str | None, resume: bool,
             progress: bool, start: dict | None = None) -> dict:
    """Optimise one (formation, terrain) cell and re-score it on unseen instances.

    ``start``: a finished cell of the same formation (its folder a sibling of
    ``cell_dir``) whose best gait the optimisation starts from (the study's
    warm start); None = the preset gait.
    """
    from ..optimize import optimize

    done = cell_dir / "cell.json"
    warm = None if start is None else start["terrain"]
    if done.is_file():
        cell = json.loads(done.read_text())
        if cell.get("settings") == st.key() and cell.get("warm_start") == warm:
            return cell
        if not resume:
            raise ValueError(f"{done} exists for other settings; use another --out")
    if start is None:
        scenario = cell_scenario(formation, terrain, duration=st.duration, seed=st.seed)
    else:
        if start["formation"] != formation:
            raise ValueError(f"warm start from a {start['formation']} cell for {formation}")
        scenario = _cross_scenario(start, terrain, cell_dir.parent / f"{formation}__{warm}",
                                   st.duration, st.seed)
    started = time.perf_counter()
    result = optimize(scenario, optimizer=st.optimizer, objective="val", budget=st.budget,
                      workers=workers, executor=executor, address=address, seed=st.seed,
                      out=cell_dir, resume=resume or (cell_dir / "journal.jsonl").exists(),
                      instances=st.train_instances, holdout_instances=0, record=False,
                      progress=progress, label=f"{formation}__{terrain}")
    seeds = [HOLDOUT_SEED_BASE + st.seed * 100 + j for j in range(st.instances)]
    best = result.best_scenario
    rows = rescore(best, seeds)
    from ..controllers import parameter_vector

    n = from_name(formation).num_joints
    vector = parameter_vector(best.controller, n)
    cell: dict[str, Any] = {
        "formation": formation, "terrain": terrain, "group": list(terrain_group(terrain)),
        "settings": st.key(), "warm_start": warm, "holdout_seeds": seeds, "instances": rows,
        "controller": type(best.controller).__name__, "parameters": vector.tolist(),
        "train_val": float(result.best_objective), "start_train_val": result.start_value(),
        "evaluations": result.evaluations, "wall_s": time.perf_counter() - started,
    }
    for key in ("val", "tr", "v_tr", "a_tr", "speed"):
        cell[f"{key}_mean"], cell[f"{key}_std"] = _stats(rows, key)
    cell["success"] = float(np.mean([r["success"] for r in rows]))
    reasons = sorted({r["reason"] for r in rows if not r["success"] and "reason" in r})
    cell["can_cross"] = cell["success"] >= MIN_SUCCESS
    cell["note"] = "" if cell["can_cross"] else \
        f"cannot cross: {cell['success']:.0%} of unseen instances succeeded ({'; '.join(reasons)})"
    atomic_write_json(done, cell)
    from ..outdir import record_outputs

    record_outputs(cell_dir, ["cell.json"], command="study")  # ours: a rerun may replace it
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


def _cross_scenario(cell: dict, terrain: str, cell_dir: Path, duration: float, seed: int
                    ) -> sc.Scenario:
    """``terrain``'s study cell scenario driven by ``cell``'s optimised gait (its ``best.yaml``)."""
    from ..controllers import parameter_vector

    best = sc.load_scenario(cell_dir / "best.yaml")
    n = from_name(cell["formation"]).num_joints
    vector = parameter_vector(best.controller, n)
    if type(best.controller).__name__ != cell["controller"] \
            or not np.allclose(vector, cell["parameters"], rtol=1e-9, atol=1e-12):
        raise ValueError(f"{cell_dir / 'best.yaml'}: its gait is not the one in cell.json")
    s = cell_scenario(cell["formation"], terrain, duration=duration, seed=seed)
    s.controller = copy.deepcopy(best.controller)
    return s.validate()


def _init_cross_worker() -> None:
    """Pool initializer: load Drake (the pool then caps its OpenMP at one thread)."""
    import pydrake.multibody.plant  # noqa: F401  (maps Drake's libgomp into the process)


def _cross_job(job: tuple[dict, str, Path, float, int, list[int]]) -> list[dict]:
    cell, terrain, cell_dir, duration, seed, seeds = job
    return rescore(_cross_scenario(cell, terrain, cell_dir, duration, seed), seeds)


def cross_evaluate(cells: list[dict], st: StudySettings, out: str | Path, *,
                   workers: int | None = None, progress: bool = False) -> list[dict]:
    """Re-score every optimised gait of a formation on every terrain of the study (SPEC §6).

    The study optimises each terrain's gait on that terrain alone; which gait
    to *use* for a surface group is a separate question, answered here on
    held-out instances (seeds from :data:`CROSS_SEED_BASE`, used neither to
    optimise nor for the table): for each formation, each of its cells' best
    gaits runs on ``cross_instances`` instances of each terrain of the study
    (:func:`rescore`: Val with T to the route's end, success = reached the
    route's end). One JSON per (formation, gait, terrain) under
    ``out/cross/``, reused when its gait, seeds and settings match (resumable).
    Returns one dict per pair: ``formation``, ``gait_terrain`` (where the gait
    was optimised), ``terrain``, ``group`` (the terrain's), ``instances``,
    ``val_mean``, ``val_std``, ``success``.
    """
    k = st.instances if st.cross_instances is None else st.cross_instances
    if k < 1:
        return []
    out = Path(out)
    seeds = [CROSS_SEED_BASE + st.seed * 100 + j for j in range(k)]
    terrains = list(dict.fromkeys(c["terrain"] for c in cells))
    results: dict[tuple[str, str, str], dict] = {}
    todo = []
    for c in cells:
        for t in terrains:
            key = (c["formation"], c["terrain"], t)
            path = out / "cross" / f"{key[0]}__{key[1]}__on__{key[2]}.json"
            ident = {"settings": st.key(), "seeds": seeds, "parameters": list(c["parameters"]),
                     "controller": c["controller"]}
            if path.is_file():
                old = json.loads(path.read_text())
                if {k_: old.get(k_) for k_ in ident} == ident:
                    results[key] = old
                    continue
            cell_dir = out / "cells" / f"{c['formation']}__{c['terrain']}"
            todo.append((key, path, ident, (c, t, cell_dir, st.duration, st.seed, seeds)))

    def store(item, rows: list[dict]) -> None:
        key, path, ident, _ = item
        rec: dict[str, Any] = {"formation": key[0], "gait_terrain": key[1], "terrain": key[2],
                               "group": list(terrain_group(key[2])), **ident, "instances": rows}
        rec["val_mean"], rec["val_std"] = _stats(rows, "val")
        rec["success"] = float(np.mean([r["success"] for r in rows]))
        atomic_write_json(path, rec)  # one file per pair: an interrupted run resumes here
        results[key] = rec

    if workers and workers > 1 and len(todo) > 1:
        from ..workers import spawned_pool, stop_pool

        # The optimiser's pool: spawned workers (no forked Drake state), one OpenMP
        # thread each (two workers on two cores otherwise oversubscribe them),
        # stopped at once on Ctrl-C / SIGTERM.
        pool = spawned_pool(min(workers, len(todo)), _init_cross_worker)
        try:
            for item, rows in zip(todo, pool.map(_cross_job, [j[3] for j in todo])):
                store(item, rows)
        finally:
            stop_pool(pool)
    else:
        for i, item in enumerate(todo):
            if progress:
                print(f"cross-evaluation {i + 1}/{len(todo)}: gait of "
                      f"{item[0][0]}__{item[0][1]} on {item[0][2]}", flush=True)
            store(item, _cross_job(item[3]))
    return [results[(c["formation"], c["terrain"], t)] for c in cells for t in terrains]


def choose_gaits(cells: list[dict], cross: list[dict], *, min_success: float = MIN_SUCCESS
                 ) -> dict[tuple[str, tuple[int, int]], dict]:
    """Per (formation, surface group): the gait with the lowest cross-evaluated Val (SPEC §6).

    For each formation and each group of the study's terrains, every gait of
    that formation (one per cell) is scored by its mean Val over the group's
    terrains (each terrain's mean over its cross-evaluation instances, the
    terrains weighted equally) and its success (share of all those instances
    that reached the route's end). Gaits with success ≥ ``min_success`` are
    preferred; among them (or, if none, among all with a finite Val) the lowest
    mean Val wins. Returns ``{(formation, group): choice}`` where a choice
    holds ``gait_terrain``, ``controller``, ``parameters``, ``val``,
    ``success``, ``terrains`` (the group's terrains) and ``candidates``
    (every gait's ``[val, success]``, by the terrain it was optimised on).
    """
    by_cell = {(c["formation"], c["terrain"]): c for c in cells}
    rows: dict[tuple[str, tuple[int, int]], dict[str, list[dict]]] = {}
    for r in cross:
        key = (r["formation"], tuple(int(v) for v in r["group"]))
        rows.setdefault(key, {}).setdefault(r["gait_terrain"], []).append(r)
    chosen = {}
    for key, per_gait in sorted(rows.items()):
        cands = {}
        for gait_terrain, recs in per_gait.items():
            vals = [r["val_mean"] for r in recs]
            insts = [i for r in recs for i in r["instances"]]
            val = float(np.mean(vals)) if all(math.isfinite(v) for v in vals) else float("nan")
            succ = float(np.mean([i["success"] for i in insts])) if insts else 0.0
            cands[gait_terrain] = (val, succ, sorted(r["terrain"] for r in recs))
        finite = {g: c for g, c in cands.items() if math.isfinite(c[0])}
        good = {g: c for g, c in finite.items() if c[1] >= min_success} or finite
        if not good:
            continue
        best = min(sorted(good), key=lambda g: good[g][0])
        cell = by_cell[(key[0], best)]
        chosen[key] = {"gait_terrain": best, "controller": cell["controller"],
                       "parameters": list(cell["parameters"]), "val": good[best][0],
                       "success": good[best][1], "terrains": good[best][2],
                       "candidates": {g: [c[0], c[1]] for g, c in sorted(cands.items())}}
    return chosen


def make_policy(cells: list[dict], chosen: dict | None = None) -> GaitPolicy:
    """The policy (SPEC §6): surface group → formation → gait.

    With ``chosen`` (:func:`choose_gaits`): for each (formation, group), one
    entry per gait of that formation with a finite cross-evaluated Val — its
    ``val``/``success`` those over the group's terrains, ``terrain`` the
    terrain class it was optimised on — so that
    :meth:`~modrob_drake.policy.GaitPolicy.best` (the supervisor's lookup)
    returns exactly the cross-evaluation's choice, and the file still lists
    every gait that was considered. Without: one entry per cell that produced
    a finite Val (each terrain's own gait, scored on that terrain only).
    """
    by_cell = {(c["formation"], c["terrain"]): c for c in cells}
    entries = []
    if chosen is None:
        for c in cells:
            if not math.isfinite(c["val_mean"]):
                continue
            entries.append(PolicyEntry(group=tuple(c["group"]), formation=c["formation"],
                                       controller=c["controller"],
                                       parameters=tuple(c["parameters"]), val=c["val_mean"],
                                       terrain=c["terrain"], success=c["success"]))
        return GaitPolicy(tuple(entries))
    for (formation, group), ch in sorted(chosen.items()):
        for gait_terrain, (val, success) in ch["candidates"].items():
            if not math.isfinite(val):
                continue
            cell = by_cell[(formation, gait_terrain)]
            entries.append(PolicyEntry(group=group, formation=formation,
                                       controller=cell["controller"],
                                       parameters=tuple(cell["parameters"]), val=val,
                                       terrain=gait_terrain, success=success))
    policy = GaitPolicy(tuple(entries))
    for (formation, group), ch in chosen.items():
        best = policy.best(group, formation, min_success=MIN_SUCCESS)
        if best is None or best.terrain != ch["gait_terrain"]:
            raise AssertionError(f"policy lookup for {formation} {group} gives "
                                 f"{best and best.terrain!r}, not the cross-evaluation's "
                                 f"{ch['gait_terrain']!r}")
    return policy


def cross_csv(cross: list[dict], chosen: dict) -> str:
    """``cross.csv`` (SPEC §6): one row per (formation, gait, terrain) of the cross-evaluation."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["formation", "gait_terrain", "terrain", "group", "val_mean", "val_std",
                "success", "chosen_for_group"])
    for r in cross:
        g = tuple(r["group"])
        ch = chosen.get((r["formation"], g))
        w.writerow([r["formation"], r["gait_terrain"], r["terrain"], "(%d;%d)" % g,
                    f"{r['val_mean']:.6g}", f"{r['val_std']:.6g}", f"{r['success']:.6g}",
                    bool(ch and ch["gait_terrain"] == r["gait_terrain"])])
    return buf.getvalue()


def cross_md(cross: list[dict], chosen: dict) -> str:
    """``cross.md`` (SPEC §6): per formation, gait × terrain → Val (success); * = chosen."""
    lines = []
    for f in dict.fromkeys(r["formation"] for r in cross):
        rs = [r for r in cross if r["formation"] == f]
        terrains = list(dict.fromkeys(r["terrain"] for r in rs))
        gaits = list(dict.fromkeys(r["gait_terrain"] for r in rs))
        by = {(r["gait_terrain"], r["terrain"]): r for r in rs}
        heads = [f"{t} (%d;%d)" % terrain_group(t) for t in terrains]
        lines += [f"### {f}", "", "| gait optimised on | " + " | ".join(heads) + " |",
                  "|---|" + "---|" * len(terrains)]
        for g in gaits:
            cells_ = []
            for t in terrains:
                r = by[(g, t)]
                ch = chosen.get((f, tuple(r["group"])))
                mark = " *" if ch and ch["gait_terrain"] == g else ""
                cells_.append(f"{r['val_mean']:.2f} ({r['success']:.0%}){mark}")
            lines.append(f"| {g} | " + " | ".join(cells_) + " |")
        lines.append("")
    lines.append("Val (eq. 21, T to the route's end) on the cross-evaluation's held-out instances; "
                 "(x%) = share that reached the route's end; * = the gait the policy uses for "
                 "that terrain's group (lowest mean Val over the group's terrains, success ≥ "
                 f"{MIN_SUCCESS:.0%} preferred).")
    return "\n".join(lines) + "\n"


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


#: Names a study folder holds (its own outputs).
STUDY_OUTPUTS = ("study.json", "table.csv", "table.md", "cross.csv", "cross.md", "policy.yaml",
                 "heatmap.png", "cells/", "cross/", "recordings/")


def study(settings: StudySettings, out: str | Path, *, workers: int | None = None,
          executor: str = "process", address: str | None = None, resume: bool = False,
          progress: bool = True, record: bool = True, force: bool = False) -> dict:
    """Run the whole study (SPEC §6) and write its outputs; returns a summary dict.

    Every input is validated before anything is written: the settings, and an
    existing ``out`` (a ``study.json`` of other settings is refused, resume or
    not; a folder holding files modrob did not write is refused unless
    ``force``, see :mod:`modrob_drake.outdir`).
    """
    from ..outdir import check_dir, claim_dir

    _validate(settings)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"--workers must be an integer >= 1; got {workers!r}")
    out = Path(out)
    check_dir(out, own=STUDY_OUTPUTS, force=force)
    meta = {"settings": settings.key(), "formations": list(settings.formations),
            "terrains": list(settings.terrains)}
    prev = out / "study.json"
    if prev.is_file():  # validated before anything is written
        try:
            old = json.loads(prev.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as e:
            raise ValueError(f"{prev}: not a study file ({e})") from None
        old_key = old.get("settings") if isinstance(old, dict) else None
        if old_key != meta["settings"]:
            diff = sorted(k for k in meta["settings"]
                          if not isinstance(old_key, dict) or old_key.get(k) != meta["settings"][k])
            raise ValueError(f"{out} holds a study with other settings ({', '.join(diff)} "
                             "differ); run it with its own settings or use another --out")
    elif resume and out.is_dir() and any((out / "cells").glob("*")):
        raise ValueError(f"--resume: {out} has cells but no study.json; use another --out")
    claim_dir(out, own=STUDY_OUTPUTS, force=force, command="study")
    atomic_write_json(prev, meta)
    first = [settings.warm_start] if settings.warm_start else []
    order = first + [t for t in settings.terrains if t not in first]
    by_key: dict[tuple[str, str], dict] = {}
    for t in order:
        for f in settings.formations:
            start = by_key[(f, settings.warm_start)] \
                if settings.warm_start and t != settings.warm_start else None
            by_key[(f, t)] = run_cell(f, t, settings, out / "cells" / f"{f}__{t}",
                                      workers=workers, executor=executor, address=address,
                                      resume=resume, progress=progress, start=start)
    cells = [by_key[(f, t)] for t in settings.terrains for f in settings.formations]
    atomic_write_text(out / "table.csv", table_csv(cells))
    atomic_write_text(out / "table.md", table_md(cells, settings.formations, settings.terrains))
    cross = cross_evaluate(cells, settings, out, workers=workers if executor == "process"
                           else None, progress=progress)
    chosen = choose_gaits(cells, cross) if cross else None
    if cross:
        atomic_write_text(out / "cross.csv", cross_csv(cross, chosen))
        atomic_write_text(out / "cross.md", cross_md(cross, chosen))
    make_policy(cells, chosen).write(out / "policy.yaml")
    plot_heatmap(cells, settings.formations, settings.terrains, out / "heatmap.png")
    recordings = []
    if record:
        for t in settings.terrains:
            p = record_best(cells, t, out, settings.duration)
            if p is not None:
                recordings.append(str(p))
    return {"cells": len(cells), "out": str(out), "recordings": recordings,
            "best": {t: _best_formation(cells, t) for t in settings.terrains},
            "policy_gaits": {f"{f} ({g[0]};{g[1]})": ch["gait_terrain"]
                             for (f, g), ch in sorted((chosen or {}).items())}}
