"""Derivative-free optimisers behind one batch-evaluate interface (SPEC §1, issue 14 §4).

SPEC §1 names Powell's method (Sproewitz 2008), a genetic algorithm
(Kamimura 2003) and — ours — CMA-ES; issue 14 §4 adds CMA-ES with
increasing-population restarts (IPOP, BIPOP). All come from kept libraries and
are driven the same way: :func:`minimize` hands them a *batch objective*
``f(U) -> values`` over points ``U`` (m, d) of the unit cube ``[0, 1]^d``
(minimised), a budget of evaluations and a seed.

* ``powell``: ``scipy.optimize.minimize(method="Powell", bounds=[0, 1]^d)``.
  It is sequential and not ask/tell, so its objective callback evaluates
  batches of one. When it converges before the budget is spent it restarts
  from a uniformly random point (drawn from the run's seeded generator).
* ``cmaes``: ``cma.CMAEvolutionStrategy`` ask/tell with ``bounds=[0, 1]``,
  σ0 = 0.25 (``sigma0``), population λ (``popsize``, default pycma's 4 + ⌊3 ln d⌋), one
  batch per generation; restarts (same λ) from a random point when pycma
  reports a termination. pycma draws from numpy's *global* generator; it is
  seeded from the run's seed and swapped in and out around every pycma call,
  so nothing else in the process perturbs it (or is perturbed by it).
* ``ipop`` / ``bipop``: pycma's own restart strategies, ``cma.fmin2(None, x0,
  0.25, opts, restarts=9, incpopsize=2, bipop=False/True,
  parallel_objective=...)`` — each generation is one batch. IPOP-CMA-ES
  (Auger & Hansen 2005) doubles λ at every restart; BIPOP-CMA-ES (Hansen
  2009) interleaves those large-population runs with small-population,
  small-σ local runs whose λ and σ0 pycma draws at random, so the
  budget of each regime stays about equal. The first run starts at ``x0``,
  every restart at a uniformly random point of the cube (drawn from the
  run's seeded generator, as in IPOP's uniform restarts); after pycma's 9
  restarts a fresh schedule (λ back to the default) starts from a random
  point. A run stops (and restarts) on pycma's criteria with ``tolx = 1e-4``
  (unit coordinates) and ``tolfun = 1e-6``, Powell's tolerances here, not
  pycma's 1e-11. pycma seeds each restart with ``seed + 1``; its global-generator
  draws (BIPOP's λ and σ factor, the samples) run on a generator state of
  their own as for ``cmaes``, and the objective runs on the caller's. Those
  stretches hold one process-wide lock, so that runs in threads of one process
  (the study's parallel cells) each follow their own seed.
* ``ga``: the evolutionary option is ``scipy.optimize.differential_evolution``
  (an evolutionary algorithm: mutation, crossover, selection over a
  population), with ``updating="deferred"`` and a ``workers=`` map callback
  that evaluates one generation as one batch, ``polish=False``,
  ``init="latinhypercube"``, the start point injected via ``x0``, and
  ``popsize`` as scipy's multiplier (default **5**, not scipy's 15: the
  population is ``max(5, popsize·d)``, so budgets of a few hundred still
  give about ten generations). pygad/pymoo are not dependencies.

Budget and caching (shared by all): a point whose exact coordinates
were evaluated before (e.g. Powell's and DE's ``x0``, which is also the run's
evaluation 0) is answered from a cache and costs nothing; each new point
costs one evaluation. When a batch would exceed the budget, only its first
points (up to the budget) are evaluated and the optimiser is stopped, so a
run with budget B evaluates exactly B points (fewer only if 10 000
consecutive batches bring nothing new: ``stopped == "stalled"``). With the
same seed, budget and objective values the sequence of evaluated points is
identical — that is what makes journal replay (resume) exact — and a
budget-B run is a prefix of a budget-B' > B run.
"""

from __future__ import annotations

import contextlib
import math
import threading
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

__all__ = ["OPTIMIZERS", "POPULATION_OPTIMIZERS", "CMA_OPTIMIZERS", "OptimizerTrace", "minimize",
           "BudgetExhausted", "DEFAULT_SIGMA0", "check_sigma0"]

#: The optimiser names :func:`minimize` accepts.
OPTIMIZERS = ("powell", "cmaes", "ipop", "bipop", "ga")

#: The optimisers that evaluate populations (batches of more than one point).
POPULATION_OPTIMIZERS = ("cmaes", "ipop", "bipop", "ga")
#: The CMA-ES step size σ0 in unit coordinates (``minimize``'s ``sigma0``).
DEFAULT_SIGMA0 = 0.25
#: The CMA-ES variants (their popsize is λ, at least 2).
CMA_OPTIMIZERS = ("cmaes", "ipop", "bipop")

#: pycma's restarts per ``cma.fmin2`` schedule (its default when restarts are on).
_CMA_RESTARTS = 9
#: IPOP/BIPOP stop a run (and restart) when the steps fall below this in unit
#: coordinates, or the values vary by less than ``_CMA_TOLFUN``: Powell's
#: ``xtol`` / ``ftol`` here, instead of pycma's 1e-11 (which a gait search never
#: reaches within hundreds of evaluations, so it would never restart).
_CMA_TOLX = 1e-4
_CMA_TOLFUN = 1e-6

#: Consecutive batches with no new point after which a run counts as stalled.
_MAX_IDLE_BATCHES = 10_000

BatchObjective = Callable[[np.ndarray], np.ndarray]


class BudgetExhausted(Exception):
    """Raised inside the optimisers' callbacks to stop them at the budget."""


@dataclass
class OptimizerTrace:
    """What :func:`minimize` evaluated, in evaluation order.

    Attributes:
        x: (k, d) evaluated unit points, k <= budget, in evaluation order.
        f: (k,) their objective values (minimised).
        best_index: index of the first minimum of ``f``.
        restarts: how many times the optimiser was restarted.
        stopped: "budget" or "stalled".
    """

    x: np.ndarray
    f: np.ndarray
    best_index: int
    restarts: int
    stopped: str

    @property
    def best_x(self) -> np.ndarray:
        """The best evaluated point."""
        return self.x[self.best_index]

    @property
    def best_f(self) -> float:
        """Its objective value."""
        return float(self.f[self.best_index])

    def best_so_far(self) -> np.ndarray:
        """Running minimum of ``f`` (the convergence curve)."""
        return np.minimum.accumulate(self.f)


class _Ledger:
    """Budget, cache and record of evaluations between an optimiser and ``fun``."""

    def __init__(self, fun: BatchObjective, dim: int, budget: int) -> None:
        self.fun, self.dim, self.budget = fun, dim, budget
        self.cache: dict[bytes, float] = {}
        self.xs: list[np.ndarray] = []
        self.fs: list[float] = []
        self.idle = 0
        self.restarts = 0

    def __call__(self, U) -> np.ndarray:
        U = np.array(U, dtype=float).reshape(-1, self.dim)
        U = np.clip(U, 0.0, 1.0) + 0.0  # + 0.0 turns -0.0 into 0.0 (one cache key)
        keys = [row.tobytes() for row in U]
        new: list[int] = []
        pending: set[bytes] = set()
        truncated = False
        for k, key in enumerate(keys):
            if key in self.cache or key in pending:
                continue
            if len(self.xs) + len(new) >= self.budget:
                truncated = True
                break
            new.append(k)
            pending.add(key)
        if new:
            values = np.asarray(self.fun(U[new].copy()), dtype=float).reshape(-1)
            if values.shape != (len(new),):
                raise ValueError(f"the batch objective returned {values.shape[0]} values "
                                 f"for {len(new)} points")
            for k, v in zip(new, values):
                self.cache[keys[k]] = float(v)
                self.xs.append(U[k].copy())
                self.fs.append(float(v))
            self.idle = 0
        else:
            self.idle += 1
            if self.idle >= _MAX_IDLE_BATCHES:
                raise BudgetExhausted("stalled")
        if truncated:
            raise BudgetExhausted("budget")
        return np.array([self.cache[key] for key in keys])

    def one(self, x) -> float:
        return float(self(np.asarray(x)[None, :])[0])


#: Held while pycma draws from numpy's global generator with a run's own state. Optimisers
#: run in threads of one process (the study's ``--parallel-cells``) would otherwise switch
#: the one global generator under each other and draw each other's numbers, so that a run
#: no longer follows its seed (and a journal no longer resumes). pycma's arithmetic is
#: cheap against a rollout, so holding it costs nothing measurable; it is released while
#: the objective runs.
_GLOBAL_RANDOM_LOCK = threading.Lock()


@contextlib.contextmanager
def _swapped_global_random(holder: dict) -> Iterator[None]:
    """Run a block with numpy's global generator state ``holder['state']`` (under
    :data:`_GLOBAL_RANDOM_LOCK`, so that no other run's block interleaves)."""
    with _GLOBAL_RANDOM_LOCK:
        outer = np.random.get_state()
        if holder.get("state") is not None:
            np.random.set_state(holder["state"])
        try:
            yield
        finally:
            holder["state"] = np.random.get_state()
            np.random.set_state(outer)


class _OwnGlobalRandom:
    """numpy's global generator as pycma's own while it runs, the caller's around it.

    ``inside()`` switches to pycma's state (seeded with ``seed``) and back;
    ``outside()``, used within ``inside()`` (the objective called by
    ``cma.fmin2``), switches to the caller's state and back.
    """

    def __init__(self, seed: int) -> None:
        with _GLOBAL_RANDOM_LOCK:
            outer = np.random.get_state()
            np.random.seed(seed)
            self.state = np.random.get_state()
            np.random.set_state(outer)
        self._outer = None

    @contextlib.contextmanager
    def inside(self) -> Iterator[None]:
        """pycma's state, holding :data:`_GLOBAL_RANDOM_LOCK` (but in ``outside()``)."""
        _GLOBAL_RANDOM_LOCK.acquire()
        try:
            self._outer = np.random.get_state()
            np.random.set_state(self.state)
            try:
                yield
            finally:
                self.state = np.random.get_state()
                np.random.set_state(self._outer)
        finally:
            _GLOBAL_RANDOM_LOCK.release()

    @contextlib.contextmanager
    def outside(self) -> Iterator[None]:
        """The caller's state, with the lock released (other runs' pycma may go on)."""
        mine = np.random.get_state()
        np.random.set_state(self._outer)
        _GLOBAL_RANDOM_LOCK.release()
        try:
            yield
        finally:
            _GLOBAL_RANDOM_LOCK.acquire()
            self._outer = np.random.get_state()
            np.random.set_state(mine)


def _powell(ledger: _Ledger, x0: np.ndarray, rng: np.random.Generator, popsize,
            sigma0: float = DEFAULT_SIGMA0) -> None:
    from scipy.optimize import minimize as sp_minimize

    d = ledger.dim
    x = x0
    while True:
        sp_minimize(ledger.one, x, method="Powell", bounds=[(0.0, 1.0)] * d,
                    options={"maxiter": 10**9, "maxfev": 10**9, "xtol": 1e-4, "ftol": 1e-6})
        x = rng.uniform(size=d)
        ledger.restarts += 1


def _cmaes(ledger: _Ledger, x0: np.ndarray, rng: np.random.Generator, popsize,
           sigma0: float = DEFAULT_SIGMA0) -> None:
    import cma

    d = ledger.dim
    x = x0
    while True:
        holder: dict = {}
        opts = {"bounds": [0.0, 1.0], "seed": int(rng.integers(1, 2**31 - 1)),
                "verbose": -9, "verb_log": 0, "verb_disp": 0,
                "maxfevals": math.inf}
        if popsize is not None:
            opts["popsize"] = int(popsize)
        with _swapped_global_random(holder):
            np.random.seed(opts["seed"])  # what pycma does with the option; explicit here
            es = cma.CMAEvolutionStrategy(list(x), sigma0, opts)
        while True:
            with _swapped_global_random(holder):
                X = es.ask()
            F = ledger(np.array(X))
            with _swapped_global_random(holder):
                es.tell(X, [float(v) for v in F])
                stop = es.stop()
            if stop:
                break
        x = rng.uniform(size=d)
        ledger.restarts += 1


def _cma_restarts(ledger: _Ledger, x0: np.ndarray, rng: np.random.Generator, popsize, *,
                  bipop: bool, sigma0: float = DEFAULT_SIGMA0) -> None:
    import cma

    d = ledger.dim
    first = [True]

    def start() -> np.ndarray:  # x0 of each (re)start: x0 once, then uniform random points
        if first[0]:
            first[0] = False
            return x0.copy()
        return rng.uniform(size=d)

    starts = [0]

    def count_start(es) -> None:
        starts[0] += 1
        if starts[0] > 1:
            ledger.restarts += 1

    while True:
        seed = int(rng.integers(1, 2**31 - 1))
        own = _OwnGlobalRandom(seed)
        opts = {"bounds": [0.0, 1.0], "seed": seed, "verbose": -9, "verb_log": 0,
                "verb_disp": 0, "maxfevals": math.inf, "tolx": _CMA_TOLX, "tolfun": _CMA_TOLFUN}
        if popsize is not None:
            opts["popsize"] = int(popsize)

        def objective(X):
            with own.outside():
                return [float(v) for v in ledger(np.array(X, dtype=float))]

        with own.inside():
            cma.fmin2(None, start, sigma0, opts, restarts=_CMA_RESTARTS, incpopsize=2,
                      bipop=bipop, parallel_objective=objective, init_callback=count_start)


def _ipop(ledger, x0, rng, popsize, sigma0: float = DEFAULT_SIGMA0) -> None:
    _cma_restarts(ledger, x0, rng, popsize, bipop=False, sigma0=sigma0)


def _bipop(ledger, x0, rng, popsize, sigma0: float = DEFAULT_SIGMA0) -> None:
    _cma_restarts(ledger, x0, rng, popsize, bipop=True, sigma0=sigma0)


def _ga(ledger: _Ledger, x0: np.ndarray, rng: np.random.Generator, popsize,
        sigma0: float = DEFAULT_SIGMA0) -> None:
    from scipy.optimize import differential_evolution

    d = ledger.dim

    def mapper(func, iterable):
        return list(ledger(np.array(list(iterable), dtype=float)))

    x = x0
    while True:
        res = differential_evolution(
            ledger.one, [(0.0, 1.0)] * d, x0=x, popsize=int(popsize or 5), maxiter=10**9,
            tol=0.0, atol=0.0, polish=False, updating="deferred", workers=mapper,
            init="latinhypercube", rng=np.random.default_rng(int(rng.integers(2**63))))
        x = np.clip(res.x, 0.0, 1.0)
        ledger.restarts += 1


_RUNNERS = {"powell": _powell, "cmaes": _cmaes, "ipop": _ipop, "bipop": _bipop, "ga": _ga}


def check_sigma0(sigma0, option: str = "sigma0") -> None:
    """``ValueError`` naming ``option`` unless ``sigma0`` is a number in (0, 1]."""
    if isinstance(sigma0, bool) or not isinstance(sigma0, (int, float, np.floating)) \
            or not 0.0 < float(sigma0) <= 1.0:
        raise ValueError(f"{option} must be a number in (0, 1]; got {sigma0!r}")


def minimize(optimizer: str, fun: BatchObjective, x0, budget: int, *, seed: int = 0,
             popsize: int | None = None, evaluate_start: bool = True,
             sigma0: float = DEFAULT_SIGMA0) -> OptimizerTrace:
    """Minimise ``fun`` over ``[0, 1]^d`` with ``budget`` evaluations (SPEC §1 optimisers).

    Args:
        optimizer: "powell", "cmaes", "ipop", "bipop" or "ga" (module docstring).
        fun: batch objective, ``fun(U (m, d)) -> (m,)`` values to minimise;
            called only with points never evaluated before, in order.
        x0: start point (d,) in [0, 1] (clipped), e.g. the preset gait.
        budget: number of evaluations, >= 1.
        seed: seeds every random choice (``numpy.random.Generator``); same
            seed and same values → same points.
        popsize: CMA-ES λ (IPOP/BIPOP: the first run's λ) or the GA's
            population multiplier; ignored by Powell.
        evaluate_start: evaluate ``x0`` first (evaluation 0), so the result is
            never worse than the start point.
        sigma0: CMA-ES's initial step size in unit coordinates (every run of
            IPOP/BIPOP's schedule starts from it); 0 < sigma0 <= 1; ignored by
            Powell and the GA. A smaller one searches closer to ``x0`` (a warm start
            from a good gait).

    Returns:
        :class:`OptimizerTrace` of the evaluations.

    Raises:
        ValueError: unknown optimiser, budget < 1, bad ``x0``/``seed``/``popsize``/
            ``sigma0``.
        Whatever ``fun`` raises (e.g. an interruption) propagates.
    """
    if optimizer not in _RUNNERS:
        raise ValueError(f"optimizer must be one of {', '.join(OPTIMIZERS)}; got {optimizer!r}")
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise ValueError(f"budget must be an integer >= 1 (evaluations); got {budget!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    if popsize is not None and (isinstance(popsize, bool) or not isinstance(
            popsize, (int, np.integer)) or popsize < (2 if optimizer in CMA_OPTIMIZERS else 1)):
        raise ValueError(f"popsize must be an integer >= 2 (CMA-ES) or >= 1 (GA); "
                         f"got {popsize!r}")
    check_sigma0(sigma0)
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim != 1 or x0.size < 1 or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 must be a finite 1-D point of [0, 1]^d; got {x0!r}")
    x0 = np.clip(x0, 0.0, 1.0)
    ledger = _Ledger(fun, x0.size, int(budget))
    rng = np.random.default_rng(int(seed))
    stopped = "budget"
    try:
        if evaluate_start:
            ledger.one(x0)
        _RUNNERS[optimizer](ledger, x0, rng, popsize, sigma0=float(sigma0))
    except BudgetExhausted as e:
        stopped = str(e) or "budget"
    if not ledger.xs:  # pragma: no cover - budget >= 1 always evaluates something
        raise RuntimeError("no evaluation was made")
    f = np.array(ledger.fs)
    return OptimizerTrace(x=np.array(ledger.xs), f=f, best_index=int(np.argmin(f)),
                          restarts=ledger.restarts, stopped=stopped)
