"""Where evaluations run: in this process, in a local process pool, or on Ray actors.

Every executor holds :class:`~modrob_drake.optimize.evaluation.RolloutWorker`
objects — one per process or actor — that build their diagrams once and
reset the context per rollout. ``run(tasks)`` takes ``(index, vector,
seeds)`` tuples and yields ``(index, result)`` as evaluations finish (in any
order); the caller orders them by index. Because a rollout is a deterministic
function of (vector, seed), the three executors give the same results.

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
  this package installed) and leaves it running.
"""

from __future__ import annotations

import collections
import os
from typing import Iterable, Iterator, Sequence

import numpy as np

from ..workers import limit_openmp_threads, spawned_pool, stop_pool
from .evaluation import EvalConfig, RolloutWorker

__all__ = ["EXECUTORS", "default_workers", "make_executor", "SerialExecutor",
           "ProcessExecutor", "RayExecutor", "limit_openmp_threads"]

#: Executor names.
EXECUTORS = ("serial", "process", "ray")

Task = tuple[int, np.ndarray, Sequence[int] | None]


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
        for index, vector, seeds in tasks:
            yield index, self._worker.evaluate(vector, seeds)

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


def _process_evaluate(vector, seeds) -> dict:
    assert _PROCESS_WORKER is not None, "worker process was not initialised"
    return _PROCESS_WORKER.evaluate(vector, seeds)


class ProcessExecutor:
    """A local process pool; the initializer builds each process's diagrams once."""

    name = "process"

    def __init__(self, scenario_yaml: str, config: EvalConfig, workers: int) -> None:
        self.workers = int(workers)
        self._pool = spawned_pool(self.workers, _init_process_worker, (scenario_yaml, config))

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[int, dict]]:
        """Submit every task; yield ``(index, result)`` as they finish."""
        from concurrent.futures import as_completed

        futures = {self._pool.submit(_process_evaluate, np.asarray(v, dtype=float),
                                     None if s is None else tuple(s)): i
                   for i, v, s in tasks}
        from ..cli_common import raise_if_signalled

        try:
            for fut in as_completed(futures):
                raise_if_signalled()
                yield futures[fut], fut.result()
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

    def evaluate(self, vector, seeds) -> dict:
        return self._worker.evaluate(vector, seeds)


class RayExecutor:
    """``workers`` Ray actors, each holding a built diagram (module docstring)."""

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
        self._owns = False
        import signal
        import threading

        # ray.init installs its own SIGTERM handler (it logs a stack dump and
        # aborts): keep the command's one-line, exit-143 handling.
        main_thread = threading.current_thread() is threading.main_thread()
        handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)} \
            if main_thread else {}
        if not ray.is_initialized():
            if address:
                ray.init(address=address, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(num_cpus=self.workers, include_dashboard=False, log_to_driver=False,
                         object_store_memory=100 * 1024 * 1024)
                self._owns = True
        for sig, handler in handlers.items():
            if handler is not None:
                signal.signal(sig, handler)
        actor = ray.remote(num_cpus=1)(_RayWorker)
        self._actors = [actor.remote(scenario_yaml, config) for _ in range(self.workers)]

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[int, dict]]:
        """Hand tasks to idle actors; yield ``(index, result)`` as they finish."""
        ray = self._ray
        queue = collections.deque(tasks)
        idle = list(self._actors)
        pending: dict = {}
        try:
            while queue or pending:
                while idle and queue:
                    a = idle.pop(0)
                    i, v, s = queue.popleft()
                    ref = a.evaluate.remote(np.asarray(v, dtype=float),
                                            None if s is None else tuple(s))
                    pending[ref] = (i, a)
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    i, a = pending.pop(ref)
                    idle.append(a)
                    yield i, ray.get(ref)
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
