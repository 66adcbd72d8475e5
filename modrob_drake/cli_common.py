"""What every ``modrob`` sub-CLI shares: the one-line error, exit codes, project folders.

The entry point (:mod:`modrob_drake.cli`) and the area CLIs
(``perception``, ``optimize``, ``kinematics``, ``study``) import these from
here; no module but the entry point imports :mod:`modrob_drake.cli`.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from pathlib import Path
from typing import Iterator

#: Exit code of bad input (a typo, a missing file, a refused output folder).
EXIT_BAD_INPUT = 2
#: Exit code of a failed simulation (diverged, left the world).
EXIT_FAILED = 1
#: Exit codes after SIGINT / SIGTERM (128 + signal number).
EXIT_SIGINT = 130
EXIT_SIGTERM = 143


class CliError(Exception):
    """A user-facing error: printed as one line ``modrob: error: ...``, exit code ``code``."""

    def __init__(self, message: str, code: int = EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


def bad_input(e: BaseException) -> CliError:
    """``e``'s message as a :class:`CliError` with exit code 2 (first line only)."""
    return CliError(str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__)


def repo_root() -> Path:
    """The project folder holding ``systems/`` and ``models/`` (editable installs)."""
    return Path(__file__).resolve().parents[1]


def systems_dir() -> Path:
    """Folder of the scenario files: ``./systems`` if present, else the project's."""
    local = Path.cwd() / "systems"
    return local if local.is_dir() else repo_root() / "systems"


def resolve_scenario_file(arg: str) -> Path:
    """A scenario file path, or the stem of a file in ``systems/``."""
    path = Path(arg)
    if path.is_file():
        return path
    for candidate in (systems_dir() / arg, systems_dir() / f"{arg}.yaml"):
        if candidate.is_file():
            return candidate
    raise CliError(f"scenario file not found: {arg} (nor in {systems_dir()})")


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM (like ``KeyboardInterrupt`` on SIGINT), so
    that ``finally`` blocks stop workers and close journals; exit code 143."""


#: The signal received within :func:`sigterm_raises` (None: none yet).
_RECEIVED: list[int] = []


def _raise_terminated(signum, frame):  # noqa: ARG001
    _RECEIVED.append(signum)
    raise Terminated()


def _raise_interrupt(signum, frame):  # noqa: ARG001
    _RECEIVED.append(signum)
    raise KeyboardInterrupt()


class Cancelled(BaseException):
    """Raised in a worker thread by :func:`raise_if_signalled` once :func:`request_stop`
    asked every thread to stop (another thread failed or was interrupted)."""


#: The exception each thread raises at its next check after :func:`request_stop`.
_STOP: list[type[BaseException]] = []


def request_stop(kind: type[BaseException] = Cancelled) -> None:
    """Ask every thread's work loop to stop: their next :func:`raise_if_signalled`
    raises ``kind`` (a study's parallel cell chains, when one of them fails or the
    main thread is interrupted)."""
    _STOP.append(kind)


def clear_stop() -> None:
    """Undo :func:`request_stop` (once the threads it stopped have ended)."""
    _STOP.clear()


def raise_if_signalled() -> None:
    """Raise again for a SIGINT / SIGTERM received earlier whose exception some code
    swallowed, or raise in a thread that :func:`request_stop` asked to stop (long
    loops call it between work items)."""
    if _RECEIVED:
        raise Terminated() if _RECEIVED[-1] == signal.SIGTERM else KeyboardInterrupt()
    if _STOP:
        raise _STOP[-1]()


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` and SIGINT
    ``KeyboardInterrupt`` in the main thread (outside the main thread, or where
    the handlers cannot be set, nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    try:
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
        # SIGINT too: a shell starts background jobs with SIGINT ignored, and
        # then `kill -INT` would not stop a command at all.
        previous_int = signal.signal(signal.SIGINT, _raise_interrupt)
    except (ValueError, OSError):
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
        _RECEIVED.clear()
