"""Study cells (SPEC §6): one formation's gait optimised on one terrain, then re-scored.

    cell_scenario(formation, terrain)  the cell's scenario (preset gait, on the terrain)
    rescore(scenario, seeds)   Val and its terms on terrain instances (eq. 21)
    run_cell(...)              optimise + re-score one cell -> :class:`Cell` (``cell.json``)
    carry_cell(...)            a ladder level not optimised: an easier level's gait re-scored
    gait_scenario(cell, terrain, ...)  a terrain's cell scenario with a cell's best gait
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import scenario as sc
from .._io import atomic_write_json, read_json_file
from ..formation import from_name
from ..gaits import preset_gait
from .settings import (HOLDOUT_SEED_BASE, MIN_SUCCESS, START_XY, TARGET_SPEED,
                       VALIDATION_SEED_BASE, StudySettings, course_seeds, space_for)

__all__ = ["CELL_KEYS", "Cell", "cell_scenario", "terrain_group", "rescore", "stats", "run_cell",
           "carry_cell", "gait_scenario", "cell_search_settings", "cell_note",
           "cannot_cross_text", "load_cell"]


def formation_kind(formation: str) -> str:
    """``caterpillar`` of ``caterpillar-6``: the key of :data:`TARGET_SPEED`."""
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
    s.route.target_speed = TARGET_SPEED.get(formation,
                                            TARGET_SPEED.get(formation_kind(formation), 0.08))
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


def init_study_worker() -> None:
    """Pool initializer of the study's re-scores and cross-evaluation: load Drake (the
    pool then caps its OpenMP at one thread)."""
    import pydrake.multibody.plant  # noqa: F401  (maps Drake's libgomp into the process)


def _rescore_job(job: tuple[str, int, float | None]) -> list[dict]:
    yaml_text, seed, duration = job  # a Scenario holds Drake objects that do not pickle
    return rescore(sc.load_scenario(data=yaml_text, name="scenario"), [seed], duration=duration)


def rescore(scenario: sc.Scenario, seeds: Sequence[int], *, duration: float | None = None,
            workers: int | None = None) -> list[dict]:
    """Run ``scenario`` on each terrain seed; Val and its terms, speed, success per instance.

    Success (SPEC §6: "reached the route's end without falling or diverging"):
    the centre of mass reached the end of the course's route within the
    duration (then the score stops there, T = the time it took). ``val`` is the
    report's Val with T the time of motion along the whole route
    (:meth:`~modrob_drake.simulate.RunResult.val_to_route_end`: extrapolated at
    the target speed for a run that did not finish); ``val_scored`` is Val of
    the simulated part alone; ``valid``/``invalid_reason`` are the run's
    :mod:`~modrob_drake.validity` rule; an invalid run (flipped or airborne,
    issue 14 §5: a gait no robot could use) is not a success even where it
    reached the route's end. An instance that did not cross carries ``measured``
    (:func:`.reasons.measure_stop`: where it stopped, torque limit, slip,
    feature height against lift) and ``reason`` (its text).
    ``workers`` > 1 runs the instances in a pool of spawned processes (the
    same rows: each instance is its own deterministic run); so does
    ``workers`` = 1 outside the main thread (a study's parallel cells), where
    simulations of different threads would take turns holding the GIL.
    """
    import threading

    from ..builder import build
    from ..simulate import SimulationDiverged, simulate

    in_thread = threading.current_thread() is not threading.main_thread()
    if workers is not None and seeds and (workers > 1 and len(seeds) > 1
                                          or workers >= 1 and in_thread):
        from ..workers import as_finished, spawned_pool, stop_pool

        pool = spawned_pool(min(int(workers), len(seeds)), init_study_worker)
        try:
            text = sc.dump_scenario(scenario, name="scenario")
            futures = {pool.submit(_rescore_job, (text, int(seed), duration)): k
                       for k, seed in enumerate(seeds)}
            got = dict(as_finished(futures))  # a stop request is seen within a second
            return [row for k in range(len(seeds)) for row in got[k]]
        finally:
            stop_pool(pool)
    from ..cli_common import raise_if_signalled

    rows = []
    for seed in seeds:
        raise_if_signalled()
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
               "valid": bool((r.validity or {}).get("valid", True)),
               "invalid_reason": (r.validity or {}).get("invalid_reason", "")}
        row["success"] = bool(r.route_completed and np.all(np.isfinite(r.com_p))
                              and row["valid"])
        if not row["success"]:
            from .reasons import instance_reason, measure_stop

            if r.route_completed:  # it arrived but broke the validity rule
                row["reason"] = f"invalid gait ({row['invalid_reason']})"
            else:
                row["measured"] = measure_stop(built, r)
                row["reason"] = instance_reason(row)
        rows.append(row)
    return rows


def stats(rows: list[dict], key: str) -> tuple[float, float]:
    """Mean and standard deviation of ``key`` over the rows where it is finite (NaN, NaN if none)."""
    vals = [r[key] for r in rows if r.get(key) is not None and math.isfinite(r[key])]
    if not vals:
        return float("nan"), float("nan")
    return float(np.mean(vals)), float(np.std(vals))


#: The keys of ``cell.json``, in the order they are written.
CELL_KEYS = ("formation", "terrain", "group", "settings", "warm_start", "holdout_seeds",
             "instances", "controller", "parameters", "train_val", "start_train_val",
             "evaluations", "wall_s", "val_mean", "val_std", "tr_mean", "tr_std", "v_tr_mean",
             "v_tr_std", "a_tr_mean", "a_tr_std", "speed_mean", "speed_std", "success",
             "can_cross", "note", "space")


@dataclass
class Cell:
    """One study cell (SPEC §6): a formation's gait optimised on one terrain, re-scored
    with Val (eq. 21) on unseen instances of it; the content of its ``cell.json``.

    Attributes:
        formation, terrain: the cell's formation preset and terrain preset.
        group: the terrain's classification group (U, V) (:func:`terrain_group`).
        controller: the gait's controller kind (``IjspeertCpg`` ...).
        parameters: the best gait's controller vector.
        val_mean, success: mean Val over the held-out instances, and the share
            of them that reached the route's end.
        settings: :meth:`StudySettings.key` of the run that made the cell.
        warm_start: the terrain whose cell's gait started the optimisation, or None;
            where the preset gait did better on the training courses and started it
            instead (``StudySettings.preset_start``), ``note`` begins by saying so.
        holdout_seeds, instances: the held-out seeds and one :func:`rescore` row each.
        train_val, start_train_val: Val of the best and the start gait in training.
        evaluations, wall_s: the optimisation's evaluations and the cell's wall time.
        val_std, tr_mean, tr_std, v_tr_mean, v_tr_std, a_tr_mean, a_tr_std,
            speed_mean, speed_std: the other statistics over ``instances``.
        can_cross: ``success >= MIN_SUCCESS``; note: why not, if not.
        space: the gait space the optimisation searched.
    """

    formation: str
    terrain: str
    group: tuple[int, int]
    controller: str
    parameters: list[float]
    val_mean: float
    success: float
    settings: dict = field(default_factory=dict)
    warm_start: str | None = None
    holdout_seeds: list[int] = field(default_factory=list)
    instances: list[dict] = field(default_factory=list)
    train_val: float = math.nan
    start_train_val: float = math.nan
    evaluations: int = 0
    wall_s: float = 0.0
    val_std: float = math.nan
    tr_mean: float = math.nan
    tr_std: float = math.nan
    v_tr_mean: float = math.nan
    v_tr_std: float = math.nan
    a_tr_mean: float = math.nan
    a_tr_std: float = math.nan
    speed_mean: float = math.nan
    speed_std: float = math.nan
    can_cross: bool = False
    note: str = ""
    #: The gait space searched (:func:`~.settings.space_for`; cells made before
    #: the study chose it searched ``default``).
    space: str = "default"

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``cell.json`` (keys in :data:`CELL_KEYS` order, ``group`` a list)."""
        d = {k: getattr(self, k) for k in CELL_KEYS}
        d["group"] = list(self.group)
        return d

    @classmethod
    def from_dict(cls, d: Any, where: str = "cell") -> "Cell":
        """The cell of a ``cell.json`` mapping; ``ValueError`` naming ``where`` if it is none."""
        if isinstance(d, dict) and "space" not in d:  # a cell made before the study chose it
            d = {**d, "space": "default"}
        if not isinstance(d, dict) or set(d) != set(CELL_KEYS):
            got = sorted(d) if isinstance(d, dict) else type(d).__name__
            raise ValueError(f"{where}: not a study cell (keys {got})")
        return cls(**{**d, "group": tuple(int(v) for v in d["group"])})


def load_cell(path: str | Path) -> Cell:
    """The :class:`Cell` of a ``cell.json`` file; ``ValueError`` naming it if it is not one."""
    return Cell.from_dict(read_json_file(path, "study cell"), str(path))


def _existing_cell(cell_dir: Path, st: StudySettings, warm: str | None, *,
                   carried: bool = False, may_redo: bool = False) -> Cell | None:
    """The finished cell in ``cell_dir`` if it was made with these settings, else None.

    A cell made with the same settings key and warm start (and, for a carried
    cell, with no evaluations) is reused. A ``cell.json`` of other settings
    raises ``ValueError`` unless ``may_redo`` (``--resume`` of an optimised
    cell redoes it); so does one that is not a study cell.
    """
    done = cell_dir / "cell.json"
    if not done.is_file():
        return None
    try:
        old = read_json_file(done, "study cell")
    except ValueError as e:
        raise ValueError(f"{e}; use another --out") from None
    if isinstance(old, dict) and old.get("settings") == st.key() \
            and old.get("warm_start") == warm and (not carried or old.get("evaluations") == 0):
        return Cell.from_dict(old, str(done))
    if may_redo:
        return None
    raise ValueError(f"{done} exists for other settings; use another --out")


def cell_search_settings(formation: str, st: StudySettings, *, out: Path | None,
                         workers: int | None = None, executor: str = "process",
                         address: str | None = None, resume: bool = False,
                         progress: bool = False, label: str = "", warm: bool = False):
    """The :class:`~modrob_drake.optimize.OptimizeSettings` of one study cell's search
    (issue 14 §4): ``st``'s optimizer, budget, seed and training instances, objective
    Val (report eq. 21), no held-out instances or recording (the study re-scores
    itself), early termination when ``st.early_stop``, ``st.fidelity`` and the
    formation's gait space (:func:`space_for`), and for a ``warm`` start (another
    cell's gait) ``st.warm_sigma0``. The study, ``bench/study_workers.py`` and
    ``bench/cell_search.py`` search with exactly these settings."""
    from ..early_stop import EarlyStop
    from ..optimize import OptimizeSettings

    return OptimizeSettings(
        optimizer=st.optimizer, objective="val", budget=st.budget, workers=workers,
        executor=executor, address=address, seed=st.seed, out=out, resume=resume,
        instances=st.train_instances, holdout_instances=0, record=False, progress=progress,
        label=label, early_stop=EarlyStop() if st.early_stop else None,
        gait_space=space_for(formation, st.space), fidelity=st.fidelity,
        sigma0=st.warm_sigma0 if warm else None)


def run_cell(formation: str, terrain: str, st: StudySettings, cell_dir: Path, *,
             workers: int | None, executor: str, address: str | None, resume: bool,
             progress: bool, start: Cell | None = None) -> Cell:
    """Optimise one (formation, terrain) cell and re-score it on unseen instances.

    ``start``: a finished cell of the same formation (its folder a sibling of
    ``cell_dir``) whose best gait the optimisation starts from (the study's
    warm start); None = the preset gait. With ``st.preset_start`` both gaits are
    first run on the training courses and the search starts from the better
    (:func:`choose_start`; two rollouts each course). With
    ``st.validation_instances`` the search's best (unless it is the start itself)
    and the start gait then run on the validation courses, and the cell keeps the
    one that does better there (:func:`_validate`; the note says when it kept the
    start). The table's held-out courses are used by neither step.
    """
    from ..optimize import optimize

    warm = None if start is None else start.terrain
    existing = _existing_cell(cell_dir, st, warm, may_redo=resume)
    if existing is not None:
        return existing
    started = time.perf_counter()
    pool = workers if executor == "process" else None  # the re-scores' process pool
    preset = cell_scenario(formation, terrain, duration=st.duration, seed=st.seed)
    scenario, note, from_other = preset, "", start is not None
    if start is not None:
        if start.formation != formation:
            raise ValueError(f"warm start from a {start.formation} cell for {formation}")
        scenario = gait_scenario(start, terrain, cell_dir.parent / f"{formation}__{warm}",
                                 st.duration, st.seed)
        if st.preset_start:
            seeds = [st.seed + k for k in range(st.train_instances)]
            rows = {"warm": rescore(scenario, seeds, workers=pool),
                    "preset": rescore(preset, seeds, workers=pool)}
            if choose_start(rows["warm"], rows["preset"]) == "preset":
                scenario, from_other = preset, False
                note = (f"started from the preset gait, not the gait of {warm} (on the "
                        f"training course{'s' if len(seeds) > 1 else ''}: "
                        f"{_start_text(rows['preset'])} against {_start_text(rows['warm'])}); ")
    result = optimize(scenario, cell_search_settings(
        formation, st, out=cell_dir, workers=workers, executor=executor, address=address,
        resume=resume or (cell_dir / "journal.jsonl").exists(), progress=progress,
        label=f"{formation}__{terrain}", warm=from_other))
    best, train_val = result.best_scenario, float(result.best_objective)
    if st.validation_instances and result.best_index != 0:
        kept = _validate(formation, terrain, st, cell_dir, best, scenario, pool,
                         f"the gait of {warm}" if from_other else "the preset gait")
        if kept is not None:
            best, train_val = scenario, result.start_value()
            note += kept
    return _finish_cell(
        formation, terrain, st, cell_dir, best, warm=warm, started=started, workers=pool,
        train_val=train_val, start_train_val=result.start_value(),
        evaluations=result.evaluations, note_prefix=note)


def validation_seeds(st: StudySettings) -> list[int]:
    """The seeds of a cell's validation courses (``StudySettings.validation_instances``)."""
    return course_seeds(VALIDATION_SEED_BASE, st, st.validation_instances)


def _validate(formation: str, terrain: str, st: StudySettings, cell_dir: Path,
              best: sc.Scenario, start: sc.Scenario, workers: int | None, start_name: str
              ) -> str | None:
    """The validation step of :func:`run_cell` (``StudySettings.validation_instances``).

    Runs the search's best gait and its start gait on the validation courses, to
    the end (:func:`rescore`). Where the start does better (more crossed, then
    fewer invalid, then the lower mean Val; :func:`choose_start`'s key; a tie keeps
    the best) the cell's ``best.yaml`` is rewritten with the start gait and the
    note's text is returned; else None (``best.yaml`` stays the search's).
    """
    seeds = validation_seeds(st)
    rows = {"best": rescore(best, seeds, workers=workers),
            "start": rescore(start, seeds, workers=workers)}
    if not _start_key(rows["start"]) < _start_key(rows["best"]):
        return None
    text = (f"kept {start_name}, the search's start: on {len(seeds)} validation course"
            f"{'s' if len(seeds) > 1 else ''} {_start_text(rows['start'])} against "
            f"{_start_text(rows['best'])} for the search's best; ")
    _write_best(cell_dir, f"{text.rstrip('; ')} (the search's best is in result.json)",
                start, f"{formation}__{terrain}")
    return text


def _write_best(cell_dir: Path, comment: str, scenario: sc.Scenario, name: str) -> None:
    """Write a cell's ``best.yaml`` that the study, not the optimiser, chose: ``scenario``
    under a one-line ``comment``, recorded as the study's output."""
    from .._io import atomic_write_text
    from ..outdir import record_outputs

    atomic_write_text(cell_dir / "best.yaml",
                      f"# {comment}\n" + sc.dump_scenario(scenario, name=name))
    record_outputs(cell_dir, ["best.yaml"], command="study")


def _start_key(rows: Sequence[dict]) -> tuple[int, int, float]:
    return (-sum(bool(r["success"]) for r in rows), sum(not r["valid"] for r in rows),
            float(np.mean([r["val"] for r in rows])))


def choose_start(warm_rows: Sequence[dict], preset_rows: Sequence[dict]) -> str:
    """Which gait a warm-started cell's search starts from (``StudySettings.preset_start``):
    ``"preset"`` where the formation's preset gait does better than the other cell's
    gait on the cell's training courses (``rescore`` rows of each, run to the end):
    more courses crossed, then fewer invalid runs (issue 14 §5), then the lower
    mean Val (report eq. 21, T to the route's end); else ``"warm"`` (a tie too)."""
    return "preset" if _start_key(preset_rows) < _start_key(warm_rows) else "warm"


def _start_text(rows: Sequence[dict]) -> str:
    crossed, invalid, val = _start_key(rows)
    return (f"Val {val:.1f}, {-crossed} of {len(rows)} crossed"
            + (f", {invalid} invalid" if invalid else ""))


def carry_cell(formation: str, terrain: str, st: StudySettings, cell_dir: Path, start: Cell,
               failed: Sequence[str], *, workers: int | None = None) -> Cell:
    """A ladder level not optimised: ``start``'s gait re-scored on it (the ladder stop).

    The study stops optimising a formation's ladder after
    :attr:`~.settings.StudySettings.ladder_stop` consecutive levels it could not
    cross (``failed``): a harder level of the same feature is then measured with
    the gait of the last level optimised (``start``: re-scored on this level's
    held-out instances, so its Val, success and the measured reason for not
    crossing are those of a real run), with ``evaluations`` 0, no training Val
    and a ``note`` saying so. Its ``best.yaml`` is that gait on this terrain.
    """
    existing = _existing_cell(cell_dir, st, start.terrain, carried=True)
    if existing is not None:
        return existing
    from ..outdir import claim_dir

    started = time.perf_counter()
    scenario = gait_scenario(start, terrain, cell_dir.parent / f"{formation}__{start.terrain}",
                             st.duration, st.seed)
    claim_dir(cell_dir, own=("best.yaml", "cell.json"), command="study")
    _write_best(cell_dir, f"not optimised: the gait of {formation}__{start.terrain} "
                f"(ladder stop after {', '.join(failed)})", scenario, f"{formation}__{terrain}")
    return _finish_cell(formation, terrain, st, cell_dir, scenario, warm=start.terrain,
                        started=started, workers=workers, train_val=math.nan,
                        start_train_val=math.nan, evaluations=0,
                        note_prefix=f"not optimised (the ladder stop: {formation} did not "
                                    f"cross {', '.join(failed)}); the gait of "
                                    f"{start.terrain} re-scored; ")


def _finish_cell(formation: str, terrain: str, st: StudySettings, cell_dir: Path,
                 best: sc.Scenario, *, warm: str | None, started: float, workers: int | None,
                 train_val: float, start_train_val: float, evaluations: int,
                 note_prefix: str = "") -> Cell:
    """Re-score ``best`` on the held-out instances and write the cell's ``cell.json``."""
    seeds = course_seeds(HOLDOUT_SEED_BASE, st, st.instances)
    rows = rescore(best, seeds, workers=workers)
    from ..controllers import parameter_vector

    n = from_name(formation).num_joints
    vector = parameter_vector(best.controller, n)
    means = {}
    for key in ("val", "tr", "v_tr", "a_tr", "speed"):
        means[f"{key}_mean"], means[f"{key}_std"] = stats(rows, key)
    success = float(np.mean([r["success"] for r in rows]))
    can_cross = success >= MIN_SUCCESS
    cell = Cell(
        formation=formation, terrain=terrain, group=terrain_group(terrain),
        settings=st.key(), warm_start=warm, holdout_seeds=seeds, instances=rows,
        controller=type(best.controller).__name__, parameters=vector.tolist(),
        train_val=train_val, start_train_val=start_train_val,
        evaluations=evaluations, wall_s=time.perf_counter() - started,
        success=success, can_cross=can_cross,
        note=note_prefix + ("" if can_cross else cannot_cross_text(success, rows)),
        space=space_for(formation, st.space), **means)
    atomic_write_json(cell_dir / "cell.json", cell.to_dict())
    from ..outdir import record_outputs

    record_outputs(cell_dir, ["cell.json"], command="study")  # ours: a rerun may replace it
    return cell


_CANNOT = "cannot cross: "


def cannot_cross_text(success: float, instances: Sequence[dict]) -> str:
    """A cell's note when it does not cross: its success and every failed held-out
    instance's measured reason (:func:`.reasons.instance_reason`)."""
    from .reasons import instance_reason

    reasons = sorted({instance_reason(r) for r in instances if not r.get("success")})
    return f"{_CANNOT}{success:.0%} of unseen instances succeeded ({'; '.join(reasons)})"


def cell_note(cell: Cell) -> str:
    """``cell.note`` with its reasons written by today's rule (:func:`cannot_cross_text`;
    a cell written before a change of the wording reads the same as a new one)."""
    prefix = cell.note.split(_CANNOT, 1)[0]
    return prefix + ("" if cell.can_cross else cannot_cross_text(cell.success, cell.instances))


def gait_scenario(cell: Cell, terrain: str, cell_dir: Path, duration: float, seed: int
                  ) -> sc.Scenario:
    """``terrain``'s study cell scenario driven by ``cell``'s optimised gait (its ``best.yaml``)."""
    from ..controllers import parameter_vector

    best = sc.load_scenario(cell_dir / "best.yaml")
    n = from_name(cell.formation).num_joints
    vector = parameter_vector(best.controller, n)
    if type(best.controller).__name__ != cell.controller \
            or not np.allclose(vector, cell.parameters, rtol=1e-9, atol=1e-12):
        raise ValueError(f"{cell_dir / 'best.yaml'}: its gait is not the one in cell.json")
    s = cell_scenario(cell.formation, terrain, duration=duration, seed=seed)
    s.controller = copy.deepcopy(best.controller)
    return s.validate()
