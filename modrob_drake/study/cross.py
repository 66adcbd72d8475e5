"""Cross-evaluation (SPEC §6): every optimised gait of a formation on every terrain.

    cross_evaluate(cells, settings, out)  re-score each gait on held-out instances of
                                          each terrain (``cross/*.json``)
    choose_gaits(cells, cross)            per (formation, group): the cross-best gait
    make_policy(cells, chosen)            the policy (:class:`~modrob_drake.policy.GaitPolicy`)
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write_json, read_json_file
from ..policy import GaitPolicy, PolicyEntry
from .cells import Cell, gait_scenario, init_study_worker, rescore, stats, terrain_group
from .settings import (CROSS_SEED_BASE, MIN_SUCCESS, StudySettings,
                       course_seeds)

__all__ = ["cross_evaluate", "cross_candidates", "choose_gaits", "choose_group_gaits", "difficulty", "make_policy"]


def _cross_job(job: tuple[Cell, str, Path, float, int, list[int]]) -> list[dict]:
    cell, terrain, cell_dir, duration, seed, seeds = job
    return rescore(gait_scenario(cell, terrain, cell_dir, duration, seed), seeds)


def cross_evaluate(cells: list[Cell], st: StudySettings, out: str | Path, *,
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
    With ``st.cross_scope == "group"`` a gait runs only on the terrains of its
    own terrain's group, and only the gaits of :func:`cross_candidates` run.
    With ``"chosen"``: that, and then each gait :func:`choose_gaits` picks from it
    for a (formation, group) also runs on every other terrain of the study, so a
    group's choice can fall on a gait optimised for another group (the default
    study's caterpillar-9 (1;3) gait crosses stairs up of 1-3 cm at a Val of 20-27,
    against about 35 for the (1;2) gait the group scope chose, which it never ran
    there). Returns one dict per pair: ``formation``, ``gait_terrain`` (where the
    gait was optimised), ``terrain``, ``group`` (the terrain's), ``instances``,
    ``val_mean``, ``val_std``, ``success``.
    """
    k = st.instances if st.cross_instances is None else st.cross_instances
    if k < 1:
        return []
    out = Path(out)
    seeds = course_seeds(CROSS_SEED_BASE, st, k)
    terrains = list(dict.fromkeys(c.terrain for c in cells))
    groups = {t: terrain_group(t) for t in terrains}
    if st.cross_scope == "all":
        pairs = [(c, t) for c in cells for t in terrains]
    else:
        pairs = [(c, t) for c in cross_candidates(cells) for t in terrains
                 if groups[t] == tuple(c.group)]
    results = _evaluate_pairs(pairs, st, out, seeds, workers=workers, progress=progress)
    if st.cross_scope == "chosen":
        first = list(results.values())
        by_cell = {(c.formation, c.terrain): c for c in cells}
        picked = list(dict.fromkeys((f, ch["gait_terrain"])
                                    for (f, _), ch in choose_gaits(cells, first).items()))
        more = [(by_cell[key], t) for key in picked for t in terrains
                if (key[0], key[1], t) not in results]
        results.update(_evaluate_pairs(more, st, out, seeds, workers=workers,
                                       progress=progress))
    return [results[(c.formation, c.terrain, t)] for c in cells for t in terrains
            if (c.formation, c.terrain, t) in results]


def _evaluate_pairs(pairs: list[tuple[Cell, str]], st: StudySettings, out: Path,
                    seeds: list[int], *, workers: int | None, progress: bool
                    ) -> dict[tuple[str, str, str], dict]:
    """Each (gait's cell, terrain) pair re-scored on ``seeds`` (or read back from its
    ``cross/`` file when its gait, seeds and settings match); by (formation, gait
    terrain, terrain)."""
    results: dict[tuple[str, str, str], dict] = {}
    todo = []
    for c, t in pairs:
        key = (c.formation, c.terrain, t)
        path = out / "cross" / f"{key[0]}__{key[1]}__on__{key[2]}.json"
        ident = {"settings": st.key(), "seeds": seeds, "parameters": list(c.parameters),
                 "controller": c.controller}
        if path.is_file():
            old = read_json_file(path, "cross-evaluation file")
            if {k_: old.get(k_) for k_ in ident} == ident:
                results[key] = old
                continue
        cell_dir = out / "cells" / f"{c.formation}__{c.terrain}"
        todo.append((key, path, ident, (c, t, cell_dir, st.duration, st.seed, seeds)))

    def store(item, rows: list[dict]) -> None:
        key, path, ident, _ = item
        rec: dict[str, Any] = {"formation": key[0], "gait_terrain": key[1], "terrain": key[2],
                               "group": list(terrain_group(key[2])), **ident, "instances": rows}
        rec["val_mean"], rec["val_std"] = stats(rows, "val")
        rec["success"] = float(np.mean([r["success"] for r in rows]))
        atomic_write_json(path, rec)  # one file per pair: an interrupted run resumes here
        results[key] = rec

    def say(i: int, item) -> None:
        if progress:
            print(f"cross-evaluation {i + 1}/{len(todo)}: gait of "
                  f"{item[0][0]}__{item[0][1]} on {item[0][2]}", flush=True)

    if workers and workers > 1 and len(todo) > 1:
        from ..workers import as_finished, spawned_pool, stop_pool

        # The optimiser's pool: spawned workers (no forked Drake state), one OpenMP
        # thread each (two workers on two cores otherwise oversubscribe them),
        # stopped at once on Ctrl-C / SIGTERM. Each pair is stored as soon as it is
        # done (in any order), so an interrupted cross-evaluation loses no finished pair.
        pool = spawned_pool(min(workers, len(todo)), init_study_worker)
        try:
            futures = {pool.submit(_cross_job, item[3]): item for item in todo}
            for i, (item, rows) in enumerate(as_finished(futures)):
                store(item, rows)
                say(i, item)
        finally:
            stop_pool(pool)
    else:
        for i, item in enumerate(todo):
            say(i, item)
            store(item, _cross_job(item[3]))
    return results


def cross_candidates(cells: list[Cell]) -> list[Cell]:
    """The gaits the group-scoped cross-evaluation runs, per (formation, group).

    A gait that does not cross the level it was optimised for (held-out
    success < 80 %) is not a candidate for the other levels of its group when
    another gait of that formation crosses one: the candidates are the cells
    that cross their own level; if none does, the optimised cells (ladder
    levels not optimised, :func:`~.cells.carry_cell`, repeat a gait already
    there); if none was optimised, every cell. Cells with the same gait are
    run once (the first kept). The order of ``cells`` is kept.
    """
    by_group: dict[tuple[str, tuple[int, int]], list[Cell]] = {}
    for c in cells:
        by_group.setdefault((c.formation, tuple(c.group)), []).append(c)
    keep: set[int] = set()
    for group_cells in by_group.values():
        chosen = ([c for c in group_cells if c.can_cross]
                  or [c for c in group_cells if c.evaluations] or group_cells)
        seen: set[tuple] = set()
        for c in chosen:
            gait = (c.controller, tuple(c.parameters))
            if gait not in seen:
                seen.add(gait)
                keep.add(id(c))
    return [c for c in cells if id(c) in keep]


def difficulty(terrain: str) -> float:
    """How hard a terrain is within its ladder: its level over the ladder's largest listed
    level (``stairs_up@0.06`` → 0.5); 0 for a preset (no ladder)."""
    from .envelope import ladder_of
    from ..terrain.ladders import LADDERS

    lad = ladder_of(terrain)
    return 0.0 if lad is None else lad[1] / max(LADDERS[lad[0]].levels)


def _capability(per_terrain: dict[str, float], min_success: float) -> tuple[bool, int, float]:
    """(crosses every terrain, how many it crosses, difficulty of the hardest crossed)."""
    crossed = [t for t, s in per_terrain.items() if s >= min_success]
    return (len(crossed) == len(per_terrain), len(crossed),
            max((difficulty(t) for t in crossed), default=-1.0))


def choose_gaits(cells: list[Cell], cross: list[dict], *, min_success: float = MIN_SUCCESS
                 ) -> dict[tuple[str, tuple[int, int]], dict]:
    """Per (formation, surface group): the gait chosen over all the group's levels (SPEC §6,
    issue 14 §2).

    For each formation and each group of the study's terrains (presets and
    ladder levels alike), every gait of that formation (one per cell) is
    cross-evaluated on every terrain of the group: per terrain its success
    (share of instances reaching the route's end) and over the group its mean
    Val (each terrain's mean, the terrains weighted equally). A gait *crosses*
    a terrain when its success there is ≥ ``min_success``. The rule, in order:

    1. a gait that crosses every terrain (level) of the group is preferred;
    2. then the one that crosses more of the group's terrains;
    3. then the one whose hardest crossed terrain is harder (:func:`difficulty`:
       the level over its ladder's largest level; presets count 0);
    4. then the lowest mean Val (gaits without a finite Val are not chosen).

    Returns ``{(formation, group): choice}`` where a choice holds
    ``gait_terrain``, ``controller``, ``parameters``, ``val``, ``success``
    (over all the group's instances), ``terrains`` (the group's),
    ``crossed`` (those the gait crosses), ``hardest`` (the hardest of them, or
    None), ``capability`` (the rule's key 1-3 per gait) and ``candidates``
    (every gait's ``[val, success]``, by the terrain it was optimised on).
    """
    by_cell = {(c.formation, c.terrain): c for c in cells}
    rows: dict[tuple[str, tuple[int, int]], dict[str, list[dict]]] = {}
    for r in cross:
        key = (r["formation"], tuple(int(v) for v in r["group"]))
        rows.setdefault(key, {}).setdefault(r["gait_terrain"], []).append(r)
    chosen = {}
    for key, per_gait in sorted(rows.items()):
        cands, caps, per = {}, {}, {}
        for gait_terrain, recs in per_gait.items():
            vals = [r["val_mean"] for r in recs]
            insts = [i for r in recs for i in r["instances"]]
            val = float(np.mean(vals)) if all(math.isfinite(v) for v in vals) else float("nan")
            succ = float(np.mean([i["success"] for i in insts])) if insts else 0.0
            per[gait_terrain] = {r["terrain"]: float(np.mean([i["success"]
                                                              for i in r["instances"]]))
                                 if r["instances"] else 0.0 for r in recs}
            cands[gait_terrain] = (val, succ, sorted(r["terrain"] for r in recs))
            caps[gait_terrain] = _capability(per[gait_terrain], min_success)
        finite = sorted(g for g, c in cands.items() if math.isfinite(c[0]))
        if not finite:
            continue
        best = min(finite, key=lambda g: (tuple(-x for x in caps[g]), cands[g][0]))
        cell = by_cell[(key[0], best)]
        crossed = sorted(t for t, s_ in per[best].items() if s_ >= min_success)
        chosen[key] = {"gait_terrain": best, "controller": cell.controller,
                       "parameters": list(cell.parameters), "val": cands[best][0],
                       "success": cands[best][1], "terrains": cands[best][2],
                       "crossed": crossed,
                       "hardest": max(crossed, key=difficulty) if crossed else None,
                       "capability": {g: list(caps[g]) for g in sorted(caps)},
                       "candidates": {g: [c[0], c[1]] for g, c in sorted(cands.items())}}
    return chosen


def choose_group_gaits(chosen: dict[tuple[str, tuple[int, int]], dict]
                       ) -> dict[tuple[int, int], dict]:
    """Per surface group: the (formation, gait) over all formations, by the rule of
    :func:`choose_gaits` applied to each formation's choice (every level crossed first,
    then more levels, the harder hardest level, the lower Val). Each value is the
    formation's choice with ``formation`` added."""
    out: dict[tuple[int, int], dict] = {}
    for (formation, group), ch in sorted(chosen.items()):
        cand = {**ch, "formation": formation}
        key = (tuple(-x for x in ch["capability"][ch["gait_terrain"]]), ch["val"])
        old = out.get(group)
        if old is None or key < (tuple(-x for x in old["capability"][old["gait_terrain"]]),
                                 old["val"]):
            out[group] = cand
    return out


def make_policy(cells: list[Cell], chosen: dict | None = None) -> GaitPolicy:
    """The policy (SPEC §6): surface group → formation → gait, and with ``chosen`` the
    formation to use per group (``recommended``: :func:`choose_group_gaits`, so that
    :meth:`~modrob_drake.policy.GaitPolicy.recommend_formation` is the study's choice
    over formations, levels crossed before Val).

    With ``chosen`` (:func:`choose_gaits`): for each (formation, group), the
    chosen gait and every other gait of that formation with a finite
    cross-evaluated Val that is as capable on the group's levels (the same
    key of rules 1-3 of :func:`choose_gaits`) and that the lookup ranks after
    it — its ``val``/``success`` those over the group's terrains, ``terrain``
    the terrain class it was optimised on — so that
    :meth:`~modrob_drake.policy.GaitPolicy.best` (the supervisor's lookup:
    success ≥ 80 % first, then lowest Val) returns exactly the
    cross-evaluation's choice; ``cross.csv`` lists every gait considered.
    Without: one entry per cell that produced a finite Val (each terrain's
    own gait, scored on that terrain only).
    """
    by_cell = {(c.formation, c.terrain): c for c in cells}
    entries = []
    if chosen is None:
        for c in cells:
            if not math.isfinite(c.val_mean):
                continue
            entries.append(PolicyEntry(group=tuple(c.group), formation=c.formation,
                                       controller=c.controller,
                                       parameters=tuple(c.parameters), val=c.val_mean,
                                       terrain=c.terrain, success=c.success))
        return GaitPolicy(tuple(entries))
    for (formation, group), ch in sorted(chosen.items()):
        best = ch["gait_terrain"]
        rank = (ch["success"] < MIN_SUCCESS, ch["val"])  # the lookup's order
        for gait_terrain, (val, success) in ch["candidates"].items():
            if not math.isfinite(val):
                continue
            # Only gaits as capable as the chosen one (choose_gaits' rule 1-3) that the
            # lookup ranks after it: the lookup then returns the choice.
            if gait_terrain != best and (ch["capability"][gait_terrain]
                                         != ch["capability"][best]
                                         or (success < MIN_SUCCESS, val) < rank):
                continue
            cell = by_cell[(formation, gait_terrain)]
            entries.append(PolicyEntry(group=group, formation=formation,
                                       controller=cell.controller,
                                       parameters=tuple(cell.parameters), val=val,
                                       terrain=gait_terrain, success=success))
    per_group = choose_group_gaits(chosen)
    policy = GaitPolicy(tuple(entries), tuple((g, ch["formation"])
                                              for g, ch in sorted(per_group.items())))
    for g, ch in per_group.items():
        if policy.recommend_formation(g) != ch["formation"]:  # pragma: no cover - by design
            raise AssertionError(f"policy recommends {policy.recommend_formation(g)!r} for "
                                 f"{g}, not the study's {ch['formation']!r}")
    for (formation, group), ch in chosen.items():
        best = policy.best(group, formation, min_success=MIN_SUCCESS)
        if best is None or best.terrain != ch["gait_terrain"]:
            raise AssertionError(f"policy lookup for {formation} {group} gives "
                                 f"{best and best.terrain!r}, not the cross-evaluation's "
                                 f"{ch['gait_terrain']!r}")
    return policy
