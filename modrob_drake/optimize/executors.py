"""Where evaluations run: in this process, in a local process pool, or on Ray actors.

Every executor holds :class:`~modrob_drake.optimize.evaluation.RolloutWorker`
objects — one per process or actor — that build their diagrams once and
reset the context per rollout. ``run(tasks)`` takes ``(index, vector,
seeds)`` tuples, or ``(index, vector, seeds, config)`` where an
:class:`~modrob_drake.optimize.evaluation.EvalConfig` replaces the worker's
for that task (a multi-fidelity rung's shorter horizon), and yields
``(index, result)`` as evaluations finish (in any order); the caller orders
them by index. Because a rollout is a deterministic function of (vector,
seed, config), the three executors give the same results.

* ``serial``: one worker in this process.
* ``process``: :func:`modrob_drake.workers.spawned_pool` with ``workers``
  processes (``spawn`` start method: no forked Drake/threads state; workers
  ignore Ctrl-C and die with their parent), whose initializer builds the
  worker — the diagrams — once per process and caps the process's OpenMP
  threads at one (Drake's bundled libgomp; Ray does the
  same for its workers). Measured on this 2-core machine: two processes each
  running 5 s caterpillar rollouts took 0.72 s per rollout with OpenMP's
  default thread count and 0.40 s with one thread (0.32 s for one process
  alone), so without the cap two workers were barely faster than one.
* ``ray``: ``workers`` Ray actors (``num_cpus=1`` each), each holding a
  worker. Without ``address`` Ray starts locally with
  ``ray.init(num_cpus=workers, include_dashboard=False)`` and is shut down
  on ``close``; with an address it joins that cluster (whose nodes must have
  this package installed) and leaves it running. An evaluation lost with its
  actor or node runs again on another actor (:class:`RayExecutor`).
"""

from __future__ import annotations

import collections
import os
from typing import Iterable, Iterator

import numpy as np

from ..workers import limit_openmp_threads, spawned_pool, stop_pool
from .evaluation import EvalConfig, RolloutWorker

__all__ = ["EXECUTORS", "default_workers", "make_executor", "SerialExecutor",
           "ProcessExecutor", "RayExecutor", "limit_openmp_threads"]

#: Executor names.
EXECUTORS = ("serial", "process", "ray")

Task = tuple  # (index, vector, seeds) or (index, vector, seeds, config)


def _task(task) -> tuple:
    """``(index, vector, seeds, config)`` of a 3- or 4-tuple task (config None = the worker's)."""
    i, v, s, *rest = task
    return i, np.asarray(v, dtype=float), None if s is None else tuple(s), \
        rest[0] if rest else None


def default_workers() -> int:
    """``min(2, cpu count)``: the default number of worker processes / actors."""
    return max(1, min(2, os.cpu_count() or 1))


class SerialExecutor:
    """Evaluations one after another in this process."""

    name = "serial"

    def __init__(self, scenario_yaml: str, config: EvalConfig) -> None:
        self.workers = 1
        self._worker = RolloutWorker(scenario_yaml, config)

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[int, dict]]:
        """Yield ``(index, result)`` for each task, in order."""
        from ..cli_common import raise_if_signalled

        for task in tasks:
            raise_if_signalled()
            index, vector, seeds, config = _task(task)
            yield index, self._worker.evaluate(vector, seeds, config)

    def close(self) -> None:
        """Nothing to release."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


_PROCESS_WORKER: RolloutWorker | None = None


def _init_process_worker(scenario_yaml: str, config: EvalConfig) -> None:
    global _PROCESS_WORKER
    _PROCESS_WORKER = RolloutWorker(scenario_yaml, config, build_now=True)


def _process_evaluate(vector, seeds, config=None) -> dict:
    assert _PROCESS_WORKER is not None, "worker process was not initialised"
    return _PROCESS_WORKER.evaluate(vector, seeds, config)


class ProcessExecutor:
    """A local process pool; the initializer builds each process's diagrams once."""

    name = "process"

    def __init__(self, scenario_yaml: str, config: EvalConfig, workers: int) -> None:
        self.workers = int(workers)
        self._pool = spawned_pool(self.workers, _init_process_worker, (scenario_yaml, config))

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[int, dict]]:
        """Submit every task; yield ``(index, result)`` as they finish."""
        from ..workers import as_finished

        futures = {self._pool.submit(_process_evaluate, v, s, c): i
                   for i, v, s, c in map(_task, tasks)}
        try:
            yield from as_finished(futures)
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        """Shut the pool down (pending evaluations are cancelled); during an exception
        (Ctrl-C, SIGTERM) the workers are terminated at once (:func:`~modrob_drake.workers.stop_pool`)."""
        stop_pool(self._pool)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _RayWorker:
    """Body of a Ray actor: one RolloutWorker."""

    def __init__(self, scenario_yaml: str, config: EvalConfig) -> None:
        self._worker = RolloutWorker(scenario_yaml, config, build_now=True)

    def ready(self) -> bool:
        """Answers once the actor is placed and its diagrams are built."""
        return True

    def evaluate(self, vector, seeds, config=None) -> dict:
        return self._worker.evaluate(vector, seeds, config)


#: How long :meth:`RayExecutor.run` waits for a replacement actor when no
#: actor is left alive (e.g. the cluster lost every node with a free CPU) [s].
RAY_REPLACEMENT_TIMEOUT_S = 300.0


def init_ray(address: str | None, num_cpus: int) -> bool:
    """Start Ray unless it is running: connect to ``address``, or start a local
    instance of ``num_cpus`` CPUs. True if this call started a local instance
    (the caller then shuts it down).

    ``ray.init`` installs its own SIGTERM handler (it logs a stack dump and
    aborts); the command's one-line, exit-143 handling is put back.
    """
    import signal
    import threading

    try:
        import ray
    except ImportError:  # pragma: no cover - ray is in the venv
        raise ValueError("--executor ray needs the 'ray' package (pip install "
                         "'modrob-drake[cluster]')") from None
    if ray.is_initialized():
        return False
    main_thread = threading.current_thread() is threading.main_thread()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)} \
        if main_thread else {}
    try:
        if address:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(num_cpus=int(num_cpus), include_dashboard=False, log_to_driver=False,
                     object_store_memory=100 * 1024 * 1024)
    finally:
        for sig, handler in handlers.items():
            if handler is not None:
                signal.signal(sig, handler)
    return not address


class RayExecutor:
    """``workers`` Ray actors, each holding a built diagram (module docstring).

    Fault tolerance: an evaluation whose actor died (its node went down, its
    process was killed) is handed to another actor; a replacement actor is
    started for each lost one and joins the pool once it is placed and built
    (on a node with a free CPU). A rollout is a deterministic function of
    (vector, seeds), so the re-run evaluation gives the result the lost one
    would have: every task's result is yielded exactly once.
    """

    name = "ray"

    def __init__(self, scenario_yaml: str, config: EvalConfig, workers: int,
                 address: str | None = None) -> None:
        try:
            import ray
        except ImportError:  # pragma: no cover - ray is in the venv
            raise ValueError("--executor ray needs the 'ray' package (pip install "
                             "'modrob-drake[cluster]')") from None
        self._ray = ray
        self.workers = int(workers)
        self._owns = init_ray(address, self.workers)
        self._actor_class = ray.remote(num_cpus=1)(_RayWorker)
        self._args = (scenario_yaml, config)
        self._actors = [self._new_actor() for _ in range(self.workers)]
        #: Replacement actors not placed yet, by their ``ready()`` ref (kept across runs).
        self._starting: dict = {}
        #: Evaluations re-run after their actor was lost (for reports and tests).
        self.resubmitted = 0

    def _new_actor(self):
        return self._actor_class.remote(*self._args)

    def _replace(self, actor) -> None:
        """Drop a lost actor; start a replacement that joins once placed (``_starting``)."""
        self._actors = [a for a in self._actors if a is not actor]
        b = self._new_actor()
        self._actors.append(b)
        self._starting[b.ready.remote()] = b

    def _lost(self, exc: BaseException) -> bool:
        """Whether ``exc`` means the actor (or its node) is gone, not that the rollout failed."""
        e = self._ray.exceptions
        return isinstance(exc, (e.RayActorError, e.WorkerCrashedError, e.NodeDiedError,
                                e.ObjectLostError, e.OwnerDiedError))

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[int, dict]]:
        """Hand tasks to idle actors; yield ``(index, result)`` as they finish.

        A task lost with its actor goes back to the front of the queue and a
        replacement actor is started (class docstring).
        """
        import sys

        from ..cli_common import raise_if_signalled

        ray = self._ray
        queue = collections.deque(tasks)
        starting = self._starting  # ready() ref -> replacement actor
        idle = [a for a in self._actors if not any(a is b for b in starting.values())]
        pending: dict = {}  # ref -> (task, actor)
        try:
            while queue or pending:
                while idle and queue:
                    a = idle.pop(0)
                    task = queue.popleft()
                    i, v, s, c = _task(task)
                    ref = a.evaluate.remote(v, s, c)
                    pending[ref] = (task, a)
                if not pending:  # every actor lost: wait for a replacement to come up
                    if not starting:
                        raise RuntimeError("every Ray actor was lost and none could be started")
                    done, _ = ray.wait(list(starting), num_returns=1,
                                       timeout=RAY_REPLACEMENT_TIMEOUT_S)
                    if not done:
                        raise RuntimeError(
                            f"every Ray actor was lost and no replacement was placed within "
                            f"{RAY_REPLACEMENT_TIMEOUT_S:.0f} s (no node with a free CPU?)")
                else:  # with a timeout: a stop request is seen within a second
                    done, _ = ray.wait(list(pending) + list(starting), num_returns=1,
                                       timeout=1.0)
                    raise_if_signalled()
                for ref in done:
                    if ref in starting:
                        a = starting.pop(ref)
                        try:
                            ray.get(ref)
                        except Exception as exc:  # noqa: BLE001 - re-raised unless lost
                            if not self._lost(exc):
                                raise
                            self._replace(a)
                            continue
                        idle.append(a)
                        continue
                    task, a = pending.pop(ref)
                    try:
                        result = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - re-raised unless lost
                        if not self._lost(exc):
                            raise
                        queue.appendleft(task)
                        self.resubmitted += 1
                        print(f"modrob: Ray actor lost ({type(exc).__name__}); evaluation "
                              f"{task[0]} runs again on another actor", file=sys.stderr,
                              flush=True)
                        self._replace(a)
                        continue
                    idle.append(a)
                    yield task[0], result
        finally:
            for ref in pending:  # actor tasks cannot be force-cancelled: close() kills the actors
                try:
                    ray.cancel(ref)
                except Exception:  # pragma: no cover - best effort while stopping
                    pass

    def close(self) -> None:
        """Kill the actors; shut Ray down if this executor started it."""
        for a in self._actors:
            try:
                self._ray.kill(a)
            except Exception:  # pragma: no cover - best effort on shutdown
                pass
        self._actors = []
        self._starting = {}
        if self._owns:
            self._ray.shutdown()
            self._owns = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def make_executor(kind: str, scenario_yaml: str, config: EvalConfig, *, workers: int | None = None,
                  address: str | None = None):
    """The executor ``kind`` ("serial", "process", "ray") with ``workers`` workers.

    Raises ``ValueError`` for an unknown kind, ``workers < 1``, or an address
    with a non-Ray executor.
    """
    if kind not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}; got {kind!r}")
    w = default_workers() if workers is None else workers
    if isinstance(w, bool) or not isinstance(w, int) or w < 1:
        raise ValueError(f"workers must be an integer >= 1; got {workers!r}")
    if address and kind != "ray":
        raise ValueError(f"address {address!r} is only for --executor ray")
    if kind == "serial":
        return SerialExecutor(scenario_yaml, config)
    if kind == "process":
        return ProcessExecutor(scenario_yaml, config, w)
    return RayExecutor(scenario_yaml, config, w, address)
