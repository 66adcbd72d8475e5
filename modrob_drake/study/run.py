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
* ``envelope.csv``, ``envelope.md``, ``envelope.png`` — the capability
  envelope (:mod:`.envelope`, issue 14 §2): per formation and ladder the
  hardest level crossed on ≥ 80 % of held-out instances, Val at every level
  tried, the measured reasons (:mod:`.reasons`) of the levels no formation
  crosses, and the (formation, gait) chosen per surface group over all its
  levels (:func:`~.cross.choose_group_gaits`);
* ``recordings/<terrain>.html`` — the best formation on each terrain.

Warm start (``StudySettings.warm_start``, ``--warm-start TERRAIN``): the
named terrain's cells run first, and every other cell of the same formation
starts its optimisation from that cell's best gait instead of the preset — a
general gait first, then one refined per terrain. The optimiser evaluates its
start, so each terrain's gait is at least as good as the general one on its
training instance; without it, a small budget often ends near the preset.

Curriculum (``StudySettings.curriculum``, on unless ``--no-curriculum``):
the levels of a difficulty ladder (``--terrains stairs_up`` or
``stairs_up@0.05,stairs_up@0.08``) run easiest first, and each level's
optimisation starts from the best gait of the next easier level of the same
ladder for the same formation (recorded as the cell's ``warm_start``); a
ladder's easiest level and the presets follow the warm-start rule above.

Preset start (``StudySettings.preset_start``, on unless ``--no-preset-start``):
a cell that would start from another cell's gait (either rule above) first
runs that gait and the formation's preset gait on its training courses and
starts from the preset where it does better (:func:`~.cells.choose_start`; the
cell's ``note`` says so). An easier level's best gait can be a dead end on the
harder level where the preset gait is not: the default study's caterpillar-9
started 8 cm stairs from the 6 cm gait, stuck at the first riser, while its
preset gait climbs them on 2 of 3 held-out courses.

Validation (``StudySettings.validation_instances``, ``--validation-instances V``,
default 3; 0: off): after a cell's search, its best gait and the gait it started
from both run on V validation courses (seeds from 3000: neither training, nor
held-out, nor cross-evaluation) and the cell keeps the start where that does
better there (same rule; the note says so). A search can return a gait that
beats its start on the training course and loses on others: the default
study's caterpillar-9 on ``stairs_down@0.02`` kept one that flips on 1 of 3
held-out courses, and its ladder stopped there.

Ladder stop (``StudySettings.ladder_stop``, ``--ladder-stop N``, default 2;
with the curriculum): once a formation's optimised gaits have failed N
consecutive levels of a ladder (held-out success < 80 %), its harder levels
of that ladder are not optimised but measured: the gait of the last level
optimised re-scored on each (:func:`~.cells.carry_cell`; ``evaluations`` 0,
the measured reason for not crossing kept). A level that is crossed resets
the count.

Modules: :mod:`.settings` (StudySettings, constants), :mod:`.cells` (a cell:
its scenario, optimisation and re-scores, :class:`~.cells.Cell`),
:mod:`.cross` (cross-evaluation, the gait per group, the policy),
:mod:`.report` (tables, heatmap), :mod:`.envelope` and :mod:`.reasons`
(the capability envelope, measured non-crossing reasons); this module runs
them in order.

Resumable: a cell whose ``cell.json`` exists (for the same settings) is
skipped; an interrupted cell resumes its optimisation journal.

Parallel cells (``parallel_cells``, ``--parallel-cells K``): the cells form
chains that share nothing (:func:`cell_chains`: one formation's ladder, or
one preset terrain); K chains run at once in threads of this process, each
cell's rollouts and re-scores in worker processes (or Ray actors), so each
cell gets the numbers it gets when the cells run one at a time. The longest
chains (most ladder levels) start first, so that the chains still running
at the end, when fewer than K are left, are short ones. A failing chain or
an interrupt stops the others (:func:`run_in_threads`).
"""

from __future__ import annotations

import shlex
from pathlib import Path

from .. import scenario as sc
from .._io import atomic_write_json, atomic_write_text, read_json_file
from .cells import Cell, carry_cell, cell_scenario, rescore, run_cell, terrain_group
from .cross import choose_gaits, choose_group_gaits, cross_evaluate, make_policy
from .envelope import envelope, envelope_csv, envelope_md, ladder_of, plot_envelope
from .report import best_formation, cross_csv, cross_md, plot_heatmap, table_csv, table_md
from .settings import (DEFAULT_FORMATIONS, DEFAULT_TERRAINS, StudySettings, space_for,
                       validate_settings)

__all__ = ["DEFAULT_FORMATIONS", "DEFAULT_TERRAINS", "STUDY_OUTPUTS", "Cell", "StudySettings",
           "cell_scenario", "choose_gaits", "cross_evaluate", "make_policy", "record_best",
           "rescore", "study", "terrain_group"]


def record_best(cells: list[Cell], terrain: str, out: Path, duration: float) -> Path | None:
    """A Meshcat recording of the best formation's optimised gait on ``terrain``."""
    from pydrake.geometry import Meshcat

    from ..builder import build
    from ..simulate import simulate

    best = best_formation(cells, terrain)
    if best is None:
        return None
    cell = next(c for c in cells if c.terrain == terrain and c.formation == best)
    scenario = sc.load_scenario(out / "cells" / f"{best}__{terrain}" / "best.yaml")
    scenario.random_seed = cell.holdout_seeds[0]
    built = build(scenario, meshcat=Meshcat())
    r = simulate(built, duration, progress=False, record=True)
    return atomic_write_text(out / "recordings" / f"{terrain}.html", r.recording_html)


#: Names a study folder holds (its own outputs).
STUDY_OUTPUTS = ("study.json", "table.csv", "table.md", "cross.csv", "cross.md", "policy.yaml",
                 "heatmap.png", "envelope.csv", "envelope.md", "envelope.png", "cells/",
                 "cross/", "recordings/")
#: Names a study folder may hold that modrob wrote: its outputs and, in a folder made by
#: ``modrob study --export`` (:mod:`.export`), the export's note.
STUDY_OWN = STUDY_OUTPUTS + ("export.md",)


def policy_header(settings: StudySettings, chosen: dict | None) -> str:
    """The comment on top of a study's ``policy.yaml``: what made it and how it was chosen."""
    from .. import __version__

    cmd = shlex.join(["modrob", "study", *settings.command_args()])
    how = ("each (group, formation) entry chosen by the cross-evaluation on held-out "
           "instances (cross.md; success >= 80 % first, then the lowest Val)" if chosen else
           "one entry per cell: each terrain's own gait, scored on that terrain")
    spaces = ", ".join(f"{f} {space_for(f, settings.space)}" for f in settings.formations)
    return (f"Gait policy of a modrob study (SPEC §6), modrob_drake {__version__}, made by:\n"
            f"  {cmd} --out DIR\n"
            f"{len(settings.formations)} formations x {len(settings.terrains)} terrains; {how}.\n"
            f"Gait spaces searched (issue 14 §3): {spaces}.")


def cell_order(settings: StudySettings) -> list[tuple[str, str | None]]:
    """The terrains in the order their cells run, each with the terrain whose cell's best
    gait starts its optimisation (None: the preset gait).

    ``warm_start`` runs first and starts from the preset gait. With
    ``curriculum`` (issue 14 §4) a ladder level starts from the next easier
    level of the same ladder among ``terrains`` (levels run easiest first);
    a ladder's easiest level, and every preset, starts from ``warm_start``
    (if set) or the preset gait. Without ``curriculum`` every terrain but
    ``warm_start`` starts from ``warm_start`` (or the preset gait).
    """
    warm = settings.warm_start
    order: list[tuple[str, str | None]] = [(warm, None)] if warm else []
    order += [(t, warm) for t in settings.terrains if ladder_of(t) is None and t != warm]
    ladders: dict[str, list[tuple[float, str]]] = {}
    for t in settings.terrains:
        lad = ladder_of(t)
        if lad is not None:
            ladders.setdefault(lad[0], []).append((lad[1], t))
    for levels in ladders.values():
        prev = None
        for _, t in sorted(levels):
            if t != warm:
                order.append((t, prev if settings.curriculum and prev is not None else warm))
            prev = t
    return order


def cell_chains(settings: StudySettings
                ) -> tuple[list[tuple[str, str | None]], list[list[tuple[str, str | None]]]]:
    """The study's cells as independent chains, for running several at once.

    Returns ``(first, chains)``: ``first`` holds the ``warm_start`` terrain (its
    cells start every other chain), each chain a list of :func:`cell_order`'s
    ``(terrain, start terrain)`` pairs that must run in order for one formation:
    with the curriculum a whole ladder (each level starts from the one before,
    and the ladder stop counts along it), otherwise one terrain. Chains of
    different formations or ladders share nothing, so running them in
    parallel gives every cell the numbers it gets when the cells run one at a
    time (each is a deterministic function of its settings and its start gait).
    """
    warm = settings.warm_start
    first: list[tuple[str, str | None]] = []
    chains: dict[str, list[tuple[str, str | None]]] = {}
    for t, start in cell_order(settings):
        if t == warm:
            first.append((t, start))
            continue
        lad = ladder_of(t)
        chains.setdefault(lad[0] if lad and settings.curriculum else t, []).append((t, start))
    return first, list(chains.values())


def run_in_threads(fn, items: list[tuple], threads: int) -> None:
    """``fn(*item)`` for every item, at most ``threads`` at once; the first error wins.

    When one call fails, or the calling (main) thread is interrupted (Ctrl-C,
    SIGTERM), the other calls are asked to stop
    (:func:`~modrob_drake.cli_common.request_stop`: their executors and
    re-scores raise at the next rollout, within about a second, and their
    journals close consistent); calls not started are dropped; the error is
    raised once every thread has ended.
    """
    from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait

    from ..cli_common import Cancelled, Terminated, clear_stop, request_stop

    pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="modrob-study")
    futures = [pool.submit(fn, *item) for item in items]
    try:
        pending = set(futures)
        while pending:  # a timeout, so that signals reach the main thread
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_EXCEPTION)
            for fut in done:
                if fut.exception() is not None:
                    raise fut.exception()
    except BaseException as e:
        request_stop(type(e) if isinstance(e, (KeyboardInterrupt, Terminated)) else Cancelled)
        try:
            pool.shutdown(wait=True, cancel_futures=True)
        finally:
            clear_stop()
        raise
    pool.shutdown(wait=True)


def study(settings: StudySettings, out: str | Path, *, workers: int | None = None,
          executor: str = "process", address: str | None = None, resume: bool = False,
          progress: bool = True, record: bool = True, force: bool = False,
          parallel_cells: int = 1) -> dict:
    """Run the whole study (SPEC §6) and write its outputs; returns a summary dict.

    ``workers``: processes (or Ray actors) per cell. ``parallel_cells``: how
    many cells run at once, each with its own ``workers`` (:func:`cell_chains`:
    different formations and ladders in parallel, a ladder's levels in order);
    the cells' numbers are those of one at a time. Within one cell a batch of
    candidates (about 10, then the third promoted) bounds how many workers are
    busy, so on many CPUs several cells at once use them better
    (``bench/study_workers.py``).

    Every input is validated before anything is written: the settings, and an
    existing ``out`` (a ``study.json`` of other settings is refused, resume or
    not; a folder holding files modrob did not write is refused unless
    ``force``, see :mod:`modrob_drake.outdir`).
    """
    from ..outdir import check_dir, claim_dir, staged_files

    settings = validate_settings(settings)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"--workers must be an integer >= 1; got {workers!r}")
    if isinstance(parallel_cells, bool) or not isinstance(parallel_cells, int) \
            or parallel_cells < 1:
        raise ValueError(f"--parallel-cells must be an integer >= 1; got {parallel_cells!r}")
    out = Path(out)
    check_dir(out, own=STUDY_OWN, force=force)
    meta = settings.meta()
    prev = out / "study.json"
    if prev.is_file():  # validated before anything is written
        old = read_json_file(prev, "study file")
        old_key = old.get("settings") if isinstance(old, dict) else None
        if old_key != meta["settings"]:
            diff = sorted(k for k in meta["settings"]
                          if not isinstance(old_key, dict) or old_key.get(k) != meta["settings"][k])
            try:  # name its own command, so that resuming it is one copy away
                own = " (" + shlex.join(["modrob", "study", *StudySettings.from_meta(
                    old).command_args()]) + ")"
            except ValueError:
                own = ""
            raise ValueError(f"{out} holds a study with other settings ({', '.join(diff)} "
                             f"differ); run it with its own settings{own} or use another "
                             "--out")
    elif resume and out.is_dir() and any((out / "cells").glob("*")):
        raise ValueError(f"--resume: {out} has cells but no study.json; use another --out")
    claim_dir(out, own=STUDY_OWN, force=force, command="study")
    atomic_write_json(prev, meta)
    by_key: dict[tuple[str, str], Cell] = {}
    failed: dict[tuple[str, str], list[str]] = {}  # (formation, ladder): levels not crossed
    if parallel_cells > 1 and executor == "process" and workers is None:
        from ..optimize.executors import default_workers

        workers = default_workers()  # optimize's default, named: re-scores use it too
    cell_workers = workers if executor == "process" else None

    def do_cell(f: str, t: str, start_terrain: str | None, bars: bool) -> None:
        lad = ladder_of(t)
        start = None if start_terrain is None else by_key[(f, start_terrain)]
        run_of = failed.setdefault((f, lad[0] if lad else t), [])
        cell_dir = out / "cells" / f"{f}__{t}"
        if lad and settings.curriculum and settings.ladder_stop \
                and len(run_of) >= settings.ladder_stop and start is not None:
            # The ladder stop: the harder levels measured with the last optimised gait.
            source = start if start.evaluations else by_key[(f, start.warm_start)]
            if progress:
                print(f"{f} on {t}: not optimised (did not cross {', '.join(run_of)}); "
                      + ("measured earlier" if (cell_dir / "cell.json").is_file() else
                         f"re-scoring the gait of {source.terrain}"), flush=True)
            by_key[(f, t)] = carry_cell(f, t, settings, cell_dir, source, run_of,
                                        workers=cell_workers)
            return
        earlier = (cell_dir / "cell.json").is_file()
        cell = run_cell(f, t, settings, cell_dir, workers=workers, executor=executor,
                        address=address, resume=resume, progress=bars, start=start)
        by_key[(f, t)] = cell
        if progress and not bars:
            print(f"{f} on {t}: {cell.success:.0%} of held-out instances crossed, Val "
                  f"{cell.val_mean:.1f} ({cell.evaluations} evaluations, "
                  + ("finished earlier)" if earlier else f"{cell.wall_s / 60:.1f} min)"),
                  flush=True)
        if cell.can_cross:
            run_of.clear()
        else:
            run_of.append(t)

    if parallel_cells == 1:
        for t, start_terrain in cell_order(settings):
            for f in settings.formations:
                do_cell(f, t, start_terrain, progress)
    else:
        first, chains = cell_chains(settings)

        def run_chain(f: str, chain: list[tuple[str, str | None]]) -> None:
            from ..cli_common import raise_if_signalled

            for t, start_terrain in chain:
                raise_if_signalled()
                do_cell(f, t, start_terrain, False)

        owns_ray = False
        if executor == "ray":
            from ..optimize.executors import default_workers, init_ray

            owns_ray = init_ray(address, parallel_cells * (workers or default_workers()))
        try:
            if first:
                run_in_threads(run_chain, [(f, first) for f in settings.formations],
                               parallel_cells)
            # The longest chains first, so that the last to finish are short ones (a
            # chain's cells run in order; which chain runs when changes no number).
            items = [(f, c) for c in chains for f in settings.formations]
            run_in_threads(run_chain, sorted(items, key=lambda it: -len(it[1])),
                           parallel_cells)
        finally:
            if owns_ray:
                import ray

                ray.shutdown()
    cells = [by_key[(f, t)] for t in settings.terrains for f in settings.formations]
    # The cross-evaluation's pairs are independent: one pool of every cell's workers.
    cross = cross_evaluate(cells, settings, out, workers=(workers or 1) * parallel_cells
                           if executor == "process" else None, progress=progress)
    chosen = choose_gaits(cells, cross) if cross else None
    env = envelope(cells, cross or None)
    per_group = choose_group_gaits(chosen) if chosen else None
    # The tables, policy and plots appear together, once every cell and pair is done.
    with staged_files(out, own=STUDY_OWN, command="study") as stage:
        atomic_write_text(stage / "table.csv", table_csv(cells))
        atomic_write_text(stage / "table.md",
                          table_md(cells, settings.formations, settings.terrains))
        if cross:
            atomic_write_text(stage / "cross.csv", cross_csv(cross, chosen))
            atomic_write_text(stage / "cross.md", cross_md(cross, chosen))
        make_policy(cells, chosen).write(stage / "policy.yaml",
                                         policy_header(settings, chosen))
        plot_heatmap(cells, settings.formations, settings.terrains, stage / "heatmap.png")
        atomic_write_text(stage / "envelope.csv", envelope_csv(env))
        atomic_write_text(stage / "envelope.md", envelope_md(env, cells, per_group))
        plot_envelope(env, stage / "envelope.png")
    recordings = []
    if record:
        for t in settings.terrains:
            p = record_best(cells, t, out, settings.duration)
            if p is not None:
                recordings.append(str(p))
    return {"cells": len(cells), "out": str(out), "recordings": recordings,
            "best": {t: best_formation(cells, t) for t in settings.terrains},
            "policy_gaits": {f"{f} ({g[0]};{g[1]})": ch["gait_terrain"]
                             for (f, g), ch in sorted((chosen or {}).items())},
            "group_gaits": {f"({g[0]};{g[1]})": f"{ch['formation']} {ch['gait_terrain']}"
                            for g, ch in sorted((per_group or {}).items())},
            "envelope": {f"{r['formation']} {r['ladder']}": r["hardest"] for r in env}}
