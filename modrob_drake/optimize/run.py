"""``optimize()``: CPG gait optimisation over closed-loop Drake rollouts (SPEC §1).

Ties the parts together: the scenario's named gait parameters
(:mod:`.space`) in unit coordinates → one of the three optimisers
(:mod:`.optimizers`) → batches of evaluations on an executor
(:mod:`.executors`), each appended to the journal (:mod:`.journal`) as it
finishes → the best gait as a Scenario again, re-scored on instance seeds
never used during the search, with its outputs written whole.

Evaluation 0 is always the preset gait (the start point), so the result is
never worse than the preset on the training seeds; the budget counts it.

Resume: the optimisers are seeded and deterministic, so replaying the
journal — handing the optimiser the journaled objective of each evaluation
it asks for, in order, instead of simulating it — brings a killed run back
to where it stopped; from there it continues, and it ends exactly where an
uninterrupted run ends. A replayed point must equal the journaled one
bit for bit, otherwise the run stops with a :class:`JournalError`.

With successive halving (``fidelity="halving"``, :mod:`.fidelity`) a batch's
values depend on all of its candidates, so a batch is journaled once both of
its rungs are done; a batch the journal holds only in part (killed while its
lines were written) is simulated again whole on resume and its journaled
lines must come out identical.
"""

from __future__ import annotations

import copy
import math
import time
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .. import scenario as sc
from ..early_stop import EarlyStop
from .._io import atomic_write_json, atomic_write_text
from .evaluation import OBJECTIVES, EvalConfig, check_objective
from .executors import EXECUTORS, default_workers, make_executor
from .fidelity import check_fidelity, low_config, simulated_seconds
from .journal import FORMAT, Journal, JournalError, scenario_hash
from .optimizers import CMA_OPTIMIZERS, DEFAULT_SIGMA0, OPTIMIZERS, check_sigma0, minimize
from .report import best_so_far, history_csv, natural, plot_convergence
from .space import ParameterSpace, short_names

__all__ = ["optimize", "OptimizeResult", "OptimizeSettings", "OUTPUT_FILES"]

#: Files ``optimize(out=DIR)`` writes into DIR.
OUTPUT_FILES = ("journal.jsonl", "best.yaml", "history.csv", "convergence.png",
                "best_recording.html", "result.json")


@dataclass
class OptimizeResult:
    """What :func:`optimize` found.

    Attributes:
        best_scenario: the preset scenario with the best gait (``best.yaml``).
        best_parameters: ``{name: value}`` of the best gait.
        best_unit: its unit coordinates.
        best_index: its evaluation index.
        best_objective: its minimised objective on the training seeds
            (``speed``: −m/s; ``val``: Val).
        best_figures / best_status: its figures and status.
        start_objective / start_figures: evaluation 0, the preset gait.
        holdout: re-scores of the best and the start gait on held-out seeds:
            ``{"seeds", "best": {...}, "start": {...}}`` (objective, status,
            figures), or None when ``holdout_instances == 0``.
        history: every journal entry, in index order.
        evaluations: number of evaluations (<= budget).
        simulated / replayed: of them, run now / read from the journal.
        objective, optimizer, seed, names, lower, upper, space: the run's settings.
        stopped: "budget" or "stalled" (see :mod:`.optimizers`).
        restarts: optimiser restarts.
        eval_wall_s: wall time spent waiting for simulated evaluations.
        startup_s: time to start the executor (pool, Ray, builds).
        files: ``{name: path}`` of what was written (empty without ``out``).
        reproduced_objective: ``f`` of the rebuilt best scenario on the first
            training seed (the recording run), or None without a recording.
        warnings: e.g. preset values clipped into the bounds.
    """

    best_scenario: sc.Scenario
    best_parameters: dict[str, float]
    best_unit: np.ndarray
    best_index: int
    best_objective: float
    best_status: str
    best_figures: dict
    start_objective: float
    start_figures: dict
    holdout: dict | None
    history: list[dict]
    evaluations: int
    simulated: int
    replayed: int
    objective: str
    optimizer: str
    seed: int
    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    stopped: str
    restarts: int
    eval_wall_s: float
    startup_s: float
    files: dict[str, Path] = field(default_factory=dict)
    #: "full" or "halving" (:mod:`.fidelity`).
    fidelity: str = "full"
    #: Simulated seconds of every evaluation in ``history`` (both rungs).
    simulated_s: float = 0.0
    #: The named gait space searched (:data:`~.space.SPACES`, or "custom").
    space: str = "default"
    reproduced_objective: float | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def evals_per_s(self) -> float:
        """Simulated evaluations per second of waiting (NaN if none were simulated)."""
        return self.simulated / self.eval_wall_s if self.simulated and self.eval_wall_s > 0 \
            else float("nan")

    def best_value(self) -> float:
        """Best objective in natural units (speed m/s, or Val)."""
        return float(natural(self.objective, self.best_objective))

    def start_value(self) -> float:
        """The preset gait's objective in natural units."""
        return float(natural(self.objective, self.start_objective))

    def curve(self) -> np.ndarray:
        """Running best in natural units, one value per evaluation."""
        return best_so_far(self.objective, [e["objective"] for e in self.history])

    def summary(self) -> dict:
        """The JSON of ``result.json``."""
        return {
            "optimizer": self.optimizer, "objective": self.objective, "seed": self.seed,
            "evaluations": self.evaluations, "simulated": self.simulated,
            "replayed": self.replayed, "stopped": self.stopped, "restarts": self.restarts,
            "space": self.space, "fidelity": self.fidelity, "simulated_s": self.simulated_s,
            "names": list(self.names), "lower": [float(x) for x in self.lower],
            "upper": [float(x) for x in self.upper],
            "best_index": self.best_index, "best_objective": self.best_objective,
            "best_value": self.best_value(), "best_status": self.best_status,
            "best_parameters": self.best_parameters,
            "best_figures": _strip_instances(self.best_figures),
            "start_objective": self.start_objective, "start_value": self.start_value(),
            "start_figures": _strip_instances(self.start_figures),
            "holdout": self.holdout, "reproduced_objective": self.reproduced_objective,
            "eval_wall_s": self.eval_wall_s, "startup_s": self.startup_s,
            "evals_per_s": None if math.isnan(self.evals_per_s) else self.evals_per_s,
            "warnings": self.warnings,
        }


def _strip_instances(figures: Mapping) -> dict:
    return {k: v for k, v in figures.items() if k != "instances"}


class _Engine:
    """Batch objective for :func:`minimize`: replay, simulate, journal, report progress."""

    def __init__(self, space: ParameterSpace, executor, journal: Journal, s_hash: str,
                 budget: int, objective: str, progress: bool, desc: str,
                 on_evaluation: Callable[[dict], None] | None,
                 halving: tuple[EvalConfig, float] | None = None) -> None:
        """``halving``: (the low rung's :class:`EvalConfig`, the promoted share) for
        successive halving (:mod:`.fidelity`); None = every evaluation at full fidelity."""
        from tqdm import tqdm

        self.halving = halving
        self.space, self.executor, self.journal = space, executor, journal
        self.s_hash, self.objective = s_hash, objective
        self.on_evaluation = on_evaluation
        self.replay = list(journal.entries)
        self.next_index = 0
        self.simulated = 0
        self.replayed = 0
        self.wall = 0.0
        self.best = math.inf
        for e in self.replay[:budget]:
            self.best = min(self.best, e["objective"])
        initial = min(len(self.replay), budget)
        self.bar = tqdm(total=budget, initial=initial, unit="eval", desc=desc, leave=True,
                        disable=not progress or None)
        self._postfix()

    def _postfix(self) -> None:
        if math.isfinite(self.best):
            value = float(natural(self.objective, self.best))
            self.bar.set_postfix_str(f"best {self.objective} {value:.4g}", refresh=False)

    def close(self) -> None:
        self.bar.close()

    def __call__(self, U: np.ndarray) -> np.ndarray:
        U = np.asarray(U, dtype=float)
        first = self.next_index
        indices = list(range(first, first + len(U)))
        if self.halving is not None:
            out = self._halving_batch(U, indices)
            self.next_index += len(U)
            return out
        values: dict[int, float] = {}
        tasks, units = [], {}
        for i, u in zip(indices, U):
            if i < len(self.replay):
                values[i] = float(self._check_replay(i, u)["objective"])
                self.replayed += 1
            else:
                tasks.append((i, self.space.controller_vector(u), None))
                units[i] = u
        if tasks:
            buffer: dict[int, dict] = {}
            write = tasks[0][0]
            start = time.perf_counter()
            for i, res in self.executor.run(tasks):
                buffer[i] = res
                while write in buffer:  # journal strictly in index order
                    self._record(write, units[write], buffer.pop(write), values)
                    write += 1
            self.wall += time.perf_counter() - start
        self.next_index += len(U)
        return np.array([values[i] for i in indices])

    def _check_replay(self, i: int, u: np.ndarray) -> dict:
        e = self.replay[i]
        if e["u"] != [float(x) for x in u]:
            raise JournalError(
                f"{self._journal_name()} diverges from this run at evaluation {i}: it holds "
                f"u = {e['u']}, the optimiser asks for {[float(x) for x in u]}"
                f"{self._diverged_hint()}")
        return e

    def _journal_name(self) -> str:
        return "the journal" if self.journal.path is None else str(self.journal.path)

    def _diverged_hint(self) -> str:
        return ("" if self.journal.path is None else
                f" (this run cannot continue it: move {self.journal.path.parent} aside to "
                "start it afresh, or use another --out)")

    def _run_all(self, tasks: list) -> dict[int, dict]:
        start = time.perf_counter()
        got = dict(self.executor.run(tasks))
        self.wall += time.perf_counter() - start
        return got

    def _halving_batch(self, U: np.ndarray, indices: list[int]) -> np.ndarray:
        """One batch in two rungs (:mod:`.fidelity`); journaled whole once both are done.

        A batch wholly in the journal is replayed. A batch only partly in it
        (a kill while its lines were written) is simulated again whole — its
        values depend on every candidate of the batch — and its journaled
        lines must come out identical.
        """
        from .fidelity import promoted, rung_values
        from .journal import _canonical

        n_replay = len(self.replay)
        checked = [self._check_replay(i, u) for i, u in zip(indices, U) if i < n_replay]
        if len(checked) == len(indices):
            self.replayed += len(indices)
            return np.array([float(e["objective"]) for e in checked])
        low_cfg, share = self.halving
        vec = {i: self.space.controller_vector(u) for i, u in zip(indices, U)}
        low = self._run_all([(i, vec[i], None, low_cfg) for i in indices])
        f_low = np.array([float(low[i]["objective"]) for i in indices])
        prom = promoted(f_low, share)
        full = self._run_all([(indices[k], vec[indices[k]], None) for k in prom])
        values = rung_values(f_low, prom, [float(full[indices[k]]["objective"]) for k in prom])
        for k, (i, u) in enumerate(zip(indices, U)):
            res = full.get(i, low[i])
            entry = {"kind": "evaluation", "index": i, "u": [float(x) for x in u],
                     "parameters": self.space.named(u), "objective": float(values[k]),
                     "fidelity": "full" if i in full else "low",
                     "measured": float(res["objective"]), "batch": indices[0],
                     "status": res["status"], "figures": res["figures"],
                     "scenario_hash": self.s_hash}
            if i in full:
                entry["low"] = {"objective": float(low[i]["objective"]),
                                "status": low[i]["status"], "figures": low[i]["figures"]}
            if i < n_replay:
                if _canonical(entry) != self.replay[i]:
                    raise JournalError(f"{self._journal_name()} diverges from this run at "
                                       f"evaluation {i}: its batch simulated again gave "
                                       f"another record{self._diverged_hint()}")
                self.simulated += 1
                continue
            self._append(entry)
        return values

    def _record(self, i: int, u: np.ndarray, res: dict, values: dict) -> None:
        entry = {"kind": "evaluation", "index": i, "u": [float(x) for x in u],
                 "parameters": self.space.named(u), "objective": float(res["objective"]),
                 "status": res["status"], "figures": res["figures"],
                 "scenario_hash": self.s_hash}
        values[i] = self._append(entry)["objective"]

    def _append(self, entry: dict) -> dict:
        entry = self.journal.append(entry)
        self.simulated += 1
        self.best = min(self.best, entry["objective"])
        self.bar.update(1)
        self._postfix()
        if self.on_evaluation is not None:
            self.on_evaluation(entry)
        return entry


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


@dataclass
class OptimizeSettings:
    """Everything that decides an optimisation run (:func:`optimize`), as
    :class:`~modrob_drake.study.settings.StudySettings` is for a study.

    Fields (the journal header records ``optimizer``, ``seed``, ``popsize``,
    the gait space, the evaluation settings and, for halving, the fidelity):
        optimizer: "powell", "cmaes", "ipop", "bipop" (CMA-ES with pycma's
            IPOP / BIPOP restarts) or "ga" (scipy differential evolution);
            see :mod:`.optimizers`.
        objective: "speed" (mean forward speed along the route, maximised) or
            "val" (the report's Val, eq. 21, minimised).
        budget: evaluations (>= 1), evaluation 0 (the preset) included.
        workers: processes / actors (default ``min(2, cpu count)``).
        executor: "serial", "process" or "ray".
        seed: seeds the optimiser; same seed → same journal on every executor.
        out: folder for the outputs (:data:`OUTPUT_FILES`); None = nothing written.
        resume: continue the journal in ``out`` (start afresh if there is none).
        duration: simulated seconds per rollout (default the scenario's).
        instances: K, the number of instance seeds averaged per evaluation:
            ``scenario.random_seed + 0 .. K−1``.
        progress: show a tqdm bar (evaluations, best so far, evaluations/s).
        params: parameter names (default the controller's default set plus
            the names in ``bounds``); see :mod:`.space`.
        gait_space: a named space (:data:`~.space.SPACES`) instead of
            ``params`` (default "default"); recorded in the journal header
            and ``best.yaml``.
        bounds: ``{name: (lo, hi)}`` overriding default bounds.
        address: Ray cluster address (``executor="ray"``); None = local Ray.
        popsize: CMA-ES λ or the GA's population multiplier.
        sigma0: CMA-ES's initial step size in unit coordinates (None: 0.25,
            :func:`~.optimizers.minimize`); recorded in the journal header when set.
        holdout_instances: H held-out seeds ``random_seed + K .. K+H−1`` on
            which the best and the preset gait are re-scored (default K; 0 = none).
        record: write ``best_recording.html`` (Meshcat) when ``out`` is given.
        label: scenario name in ``best.yaml``.
        stuck_speed, fall_drop, penalty: see :mod:`.evaluation`.
        early_stop: end stuck / fallen / flipped rollouts early, scored as run
            to the end (:mod:`modrob_drake.early_stop`, issue 14 §4; recorded
            in the journal header); None = every rollout runs to the end
            (``modrob optimize --no-early-stop``). The held-out re-scores use
            the same rules, so their figures compare with the training ones.
        force: write into an ``out`` holding files modrob did not write (they
            are kept; see :mod:`modrob_drake.outdir`).
        fidelity: "full" (every evaluation on the full horizon and all K
            instances) or "halving" (successive halving per batch, issue 14 §4:
            see :mod:`.fidelity`); the budget counts evaluations either way.
        low_fraction: halving's low rung horizon, a share of ``duration``.
        promote: the share of each batch promoted to full fidelity.
        incomplete_penalty: added to the Val of a valid rollout that did not
            reach the route's end (:class:`~.evaluation.EvalConfig`; 0 = none).
    """

    optimizer: str = "cmaes"
    objective: str = "speed"
    budget: int = 100
    workers: int | None = None
    executor: str = "process"
    seed: int = 0
    out: str | Path | None = None
    resume: bool = False
    duration: float | None = None
    instances: int = 1
    progress: bool = True
    params: Sequence[str] | None = None
    gait_space: str | None = None
    bounds: Mapping[str, tuple[float, float]] | None = None
    address: str | None = None
    popsize: int | None = None
    sigma0: float | None = None
    holdout_instances: int | None = None
    record: bool = True
    label: str = "optimized"
    stuck_speed: float = 0.001
    fall_drop: float | None = None
    penalty: float | None = None
    early_stop: EarlyStop | None = EarlyStop()
    force: bool = False
    fidelity: str = "full"
    low_fraction: float = 1.0 / 3.0
    promote: float = 1.0 / 3.0
    incomplete_penalty: float = 0.0


def optimize(scenario: sc.Scenario, settings: OptimizeSettings | None = None, *,
             on_evaluation: Callable[[dict], None] | None = None,
             **overrides: Any) -> OptimizeResult:
    """Optimise the scenario's CPG gait parameters (SPEC §1, "Optimisation of gait parameters").

    Args:
        scenario: a scenario with an ``!IjspeertCpg`` or ``!MatsuokaCpg`` controller.
        settings: the run's :class:`OptimizeSettings` (default: its defaults).
        on_evaluation: called with each new journal entry after it is written.
        overrides: fields of :class:`OptimizeSettings` replacing those of
            ``settings`` (``optimize(s, budget=10, executor="serial")``); an
            unknown name is a ``TypeError``.

    Raises:
        ValueError (incl. :class:`JournalError`): bad arguments, unknown
        parameter names or bounds, an objective the scenario cannot compute,
        an existing journal without ``resume``, a journal of another scenario
        or other settings, an ``out`` that is a file or holds files modrob did
        not write. All are raised before anything is written.
    """
    st = dataclasses.replace(settings or OptimizeSettings(), **overrides)
    optimizer, objective, executor, address = st.optimizer, st.objective, st.executor, st.address
    out, resume, duration, popsize = st.out, st.resume, st.duration, st.popsize
    # ---------------------------------------------------------------- validation
    if optimizer not in OPTIMIZERS:
        raise ValueError(f"optimizer must be one of {', '.join(OPTIMIZERS)}; got {optimizer!r}")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}; got {objective!r}")
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}; got {executor!r}")
    budget = _check_int("budget", st.budget, 1)
    seed = _check_int("seed", st.seed, 0)
    instances = _check_int("instances", st.instances, 1)
    holdout = instances if st.holdout_instances is None else _check_int(
        "holdout_instances", st.holdout_instances, 0)
    workers = default_workers() if st.workers is None else _check_int("workers", st.workers, 1)
    if address and executor != "ray":
        raise ValueError(f"address {address!r} is only for executor 'ray'")
    if resume and out is None:
        raise ValueError("resume needs an output folder (out)")
    base = copy.deepcopy(scenario)
    if duration is not None:
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) \
                or not math.isfinite(duration) or duration <= 0:
            raise ValueError(f"duration must be a positive number of seconds; got {duration!r}")
        base.duration = float(duration)
    base.validate()
    check_objective(base, objective)
    space = ParameterSpace(base, names=st.params, bounds=st.bounds,
                           space=None if st.params is not None else st.gait_space)
    warnings = []
    if space.clipped:
        warnings.append("preset value outside the bounds, start clipped into them: "
                        + ", ".join(space.clipped))
    if popsize is not None:
        _check_int("popsize", popsize, 2 if optimizer in CMA_OPTIMIZERS else 1)
    if st.sigma0 is not None:
        check_sigma0(st.sigma0)
    check_fidelity(st.fidelity, st.low_fraction, st.promote, optimizer)
    train_seeds = tuple(base.random_seed + k for k in range(instances))
    holdout_seeds = tuple(base.random_seed + instances + j for j in range(holdout))
    config = EvalConfig(objective=objective, duration=base.duration, seeds=train_seeds,
                        stuck_speed=st.stuck_speed, fall_drop=st.fall_drop, penalty=st.penalty,
                        early_stop=st.early_stop, incomplete_penalty=st.incomplete_penalty)
    yaml_text = sc.dump_scenario(base, name="scenario")
    s_hash = scenario_hash(yaml_text)
    header = {"kind": "header", "format": FORMAT, "scenario_hash": s_hash, "config": {
        "optimizer": optimizer, "seed": seed, "popsize": popsize,
        "space": space.describe(), "evaluation": config.to_dict()}}
    if st.sigma0 is not None:  # only when set: journals made before it resume unchanged
        header["config"]["sigma0"] = float(st.sigma0)
    halving = None
    if st.fidelity == "halving":  # full runs keep the header they always had
        halving = (low_config(config, st.low_fraction), float(st.promote))
        header["config"]["fidelity"] = {
            "mode": "halving", "low_fraction": float(st.low_fraction),
            "promote": float(st.promote), "low_evaluation": halving[0].to_dict()}
    out_dir = None if out is None else Path(out)
    if out_dir is not None:
        from ..outdir import check_dir, claim_dir

        check_dir(out_dir, own=OUTPUT_FILES, force=st.force)
    journal = Journal.open(None if out_dir is None else out_dir / "journal.jsonl", header,
                           resume=resume)
    if len(journal.entries) > budget:  # its best may lie beyond the budget: never write worse
        raise JournalError(f"--budget {budget} is below the journal's {len(journal.entries)} "
                           f"evaluations; resume with --budget >= {len(journal.entries)}")
    if out_dir is not None:  # every check passed: claim the folder (its marker)
        claim_dir(out_dir, own=OUTPUT_FILES, force=st.force, command="optimize")

    # ---------------------------------------------------------------- search
    t0 = time.perf_counter()
    ex = make_executor(executor, yaml_text, config, workers=workers, address=address)
    startup = time.perf_counter() - t0
    engine = None
    try:
        journal.ensure_header()
        engine = _Engine(space, ex, journal, s_hash, budget, objective, st.progress,
                         f"{optimizer} {objective}", on_evaluation, halving=halving)
        trace = minimize(optimizer, engine, space.start_unit(), budget, seed=seed,
                         popsize=popsize,
                         sigma0=DEFAULT_SIGMA0 if st.sigma0 is None else float(st.sigma0))
        engine.close()
        entries = journal.entries[:len(trace.f)]
        best = entries[trace.best_index]
        if best.get("fidelity", "full") != "full":  # pragma: no cover - fidelity.rung_values
            raise RuntimeError(f"the best evaluation {trace.best_index} is not full-fidelity")
        start = entries[0]
        holdout_result = None
        if holdout_seeds:
            tasks = [(0, space.controller_vector(best["u"]), holdout_seeds),
                     (1, space.controller_vector(start["u"]), holdout_seeds)]
            got = dict(ex.run(tasks))
            holdout_result = {"seeds": list(holdout_seeds)}
            for k, key in ((0, "best"), (1, "start")):
                r = got[k]
                holdout_result[key] = {"objective": r["objective"], "status": r["status"],
                                       "value": float(natural(objective, r["objective"])),
                                       "figures": _strip_instances(r["figures"])}
    finally:
        if engine is not None:
            engine.close()
        journal.close()
        ex.close()

    best_u = np.array(best["u"])
    result = OptimizeResult(
        best_scenario=space.scenario_for(best_u), best_parameters=dict(best["parameters"]),
        best_unit=best_u, best_index=int(best["index"]), best_objective=float(best["objective"]),
        best_status=best["status"], best_figures=best["figures"],
        start_objective=float(start["objective"]), start_figures=start["figures"],
        holdout=holdout_result, history=list(entries), evaluations=len(entries),
        simulated=engine.simulated, replayed=engine.replayed, objective=objective,
        optimizer=optimizer, seed=seed, names=space.names, lower=space.lower.copy(),
        upper=space.upper.copy(), space=space.space, stopped=trace.stopped, restarts=trace.restarts,
        eval_wall_s=engine.wall, startup_s=startup, warnings=warnings, fidelity=st.fidelity,
        simulated_s=simulated_seconds(entries))
    if out_dir is not None:
        _write_outputs(result, out_dir, st.label, st.record, config)
    return result


def _write_outputs(result: OptimizeResult, out: Path, label: str, record: bool,
                   config: EvalConfig) -> None:
    files = {"journal.jsonl": out / "journal.jsonl"}
    files["best.yaml"] = atomic_write_text(
        out / "best.yaml", f"# gait space: {result.space} ({len(result.names)} parameters: "
        f"{short_names(result.names)})\n"
        + sc.dump_scenario(result.best_scenario, name=label))
    files["history.csv"] = atomic_write_text(
        out / "history.csv", history_csv(result.history, result.names, result.objective))
    plot_convergence({result.optimizer: result.history}, result.objective,
                     out / "convergence.png",
                     title=f"{result.optimizer}: {result.objective}, budget {result.evaluations}")
    files["convergence.png"] = out / "convergence.png"
    if record:
        html, f = _record_best(result.best_scenario, config)
        result.reproduced_objective = f
        files["best_recording.html"] = atomic_write_text(out / "best_recording.html", html)
    result.files = files
    summary = result.summary()
    summary["files"] = {k: str(v) for k, v in files.items()}
    files["result.json"] = atomic_write_json(out / "result.json", summary)


def _record_best(best: sc.Scenario, config: EvalConfig) -> tuple[str, float]:
    """Rebuild the best scenario with a Meshcat visualiser and record one rollout.

    Returns the static HTML and the rollout's ``f`` on the first training seed,
    scored like an evaluation (the visualiser only publishes; it does not
    change the dynamics): a check that ``best.yaml`` reproduces the journaled
    gait.
    """
    from pydrake.geometry import Meshcat

    from ..builder import build
    from ..simulate import SimulationDiverged, simulate
    from .evaluation import classify

    s = copy.deepcopy(best)
    s.random_seed = int(config.seeds[0])
    s.duration = config.duration
    meshcat = Meshcat()
    built = build(s, meshcat=meshcat)
    try:
        r = simulate(built, config.duration, progress=False, record=True)
    except SimulationDiverged:
        return "<html><body>the best gait diverged when re-run</body></html>", config.penalty_f
    return r.recording_html or "", float(classify(r, config, built.formation.module.size)["f"])
