"""The one spawned process pool of the package (optimiser rollouts, the study's cross-evaluation).

:func:`spawned_pool` is a ``concurrent.futures.ProcessPoolExecutor`` with the
``spawn`` start method (no forked Drake / thread state) whose workers

* ignore SIGINT: Ctrl-C reaches the whole process group, and the parent, not
  each worker, decides what to do (no worker tracebacks);
* die with their parent: ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux, and a
  daemon thread that exits the worker once ``os.getppid()`` changes (the
  parent died, even by SIGKILL), within :data:`PARENT_POLL_S` seconds;
* run the caller's initializer, then cap OpenMP at one thread
  (:func:`limit_openmp_threads`).

:func:`stop_pool` ends a pool: normally it waits for the idle workers; while
an exception (KeyboardInterrupt, SIGTERM's ``Terminated``, an error) is
propagating it cancels what is pending and terminates the workers at once.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Any, Callable, Iterator

#: How often a worker checks that its parent is alive [s].
PARENT_POLL_S = 0.5

_PR_SET_PDEATHSIG = 1


def limit_openmp_threads(n: int = 1) -> bool:
    """Cap the OpenMP threads of this process's later parallel regions at ``n``.

    Calls ``omp_set_num_threads`` of every OpenMP runtime mapped into the
    process (Drake wheels bundle ``libgomp``), found in ``/proc/self/maps``;
    ``OMP_NUM_THREADS`` is set too, for child processes. Returns whether a
    runtime was found (False off Linux: then nothing changes).
    """
    import ctypes
    import re

    os.environ["OMP_NUM_THREADS"] = str(int(n))
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            paths = {m.group(1) for line in fh
                     if (m := re.search(r"(/\S*/lib(?:g|i)?omp[^/\s]*\.so[^/\s]*)", line))}
    except OSError:
        return False
    found = False
    for path in sorted(paths):
        try:
            ctypes.CDLL(path).omp_set_num_threads(int(n))
            found = True
        except (OSError, AttributeError):
            continue
    return found


def watch_parent(parent_pid: int, poll_s: float = PARENT_POLL_S) -> None:
    """Make this process exit when ``parent_pid`` is no longer its parent.

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` (immediate); everywhere: a
    daemon thread polling ``os.getppid()`` every ``poll_s`` seconds.
    """
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            pass
    if os.getppid() != parent_pid:  # the parent died before we got here
        os._exit(1)

    def poll() -> None:
        import time

        while True:
            time.sleep(poll_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=poll, name="parent-watch", daemon=True).start()


def _init_worker(parent_pid: int, initializer: Callable | None, initargs: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    watch_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)
    limit_openmp_threads(1)  # after the initializer: Drake (and its libgomp) are loaded


def spawned_pool(workers: int, initializer: Callable | None = None,
                 initargs: tuple = ()) -> Any:
    """A ``ProcessPoolExecutor`` of ``workers`` spawned workers (module docstring)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # Workers terminated by stop_pool (Ctrl-C, SIGTERM) may hold a queue's lock;
    # the resource tracker then unlinks that semaphore itself and warns in two
    # lines about it. It cleans up either way: start it with that warning off.
    quiet = "ignore::UserWarning:multiprocessing.resource_tracker"
    if quiet not in sys.warnoptions:
        sys.warnoptions.append(quiet)
    return ProcessPoolExecutor(
        max_workers=int(workers), mp_context=multiprocessing.get_context("spawn"),
        initializer=_init_worker, initargs=(os.getpid(), initializer, tuple(initargs)))


def as_finished(futures: dict, poll_s: float = 1.0) -> Iterator[tuple[Any, Any]]:
    """Yield ``(futures[f], f.result())`` as each future finishes, checking for a stop
    (:func:`~modrob_drake.cli_common.raise_if_signalled`) at least every ``poll_s``
    seconds, so that a thread waiting on a pool ends promptly when asked to."""
    from concurrent.futures import FIRST_COMPLETED, wait

    from .cli_common import raise_if_signalled

    pending = set(futures)
    while pending:
        done, pending = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
        raise_if_signalled()
        for fut in done:
            yield futures[fut], fut.result()


def stop_pool(pool: Any, *, force: bool | None = None, timeout: float = 5.0) -> None:
    """Shut ``pool`` down; with ``force`` (default: an exception is propagating, e.g.
    Ctrl-C or SIGTERM) cancel pending work and terminate the workers now."""
    if force is None:
        force = sys.exc_info()[0] is not None
    if not force:
        pool.shutdown(wait=True, cancel_futures=True)
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout)
        if p.is_alive():  # pragma: no cover - SIGTERM is not ignored by workers
            p.kill()
            p.join(timeout)
    pool.shutdown(wait=True)  # the manager thread releases the queues (no leaked semaphores)
