"""Output folders: never lose a file modrob did not write, outputs all or nothing.

Every command that writes a folder (``run``, ``terrain``, ``models``,
``perception dataset``, ``optimize``, ``study``, ...) goes through this module:

* :func:`check_dir` runs **before** any simulation or training. It refuses a
  path that is an existing file, a folder that cannot be written, and a folder
  holding entries modrob did not write, unless ``force`` (``--force``, named in
  the error). modrob's own entries are recognised by the marker file
  :data:`MARKER` it leaves in every folder it writes (the names it wrote) or by
  the command's own output names (``own``: ``fnmatch`` patterns of files, a
  trailing ``/`` for folders).
* :func:`staged_dir` yields a private staging folder inside the target; when
  the block ends without an exception every staged entry replaces the entry of
  the same name, the previous run's own outputs that this run did not write
  again are removed (so an old ``recording.html`` never sits beside a new
  ``score.json``), and the marker is rewritten. On an exception (or Ctrl-C /
  SIGTERM) the staging folder is removed and the target is left as it was.
* :func:`claim_dir` / :func:`record_outputs` are for commands that write in
  place through a journal (``optimize``, ``study``): the same check, then the
  marker; :func:`staged_files` publishes such a command's final outputs together.

Nothing that is not listed in the marker or matched by ``own`` is ever deleted
or replaced, ``force`` or not (``force`` only allows writing beside it).
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterable, Iterator

#: The file modrob leaves in every output folder: the names it wrote there.
MARKER = ".modrob-output.json"
#: Prefix of the private staging folders inside a target (own; removed when stale).
STAGING_PREFIX = ".modrob-staging-"


class OutputDirError(ValueError):
    """An output folder modrob refuses to write (bad input: exit code 2)."""


def read_marker(directory: str | os.PathLike) -> list[str]:
    """Names listed in ``directory``'s marker (``[]`` if none or not a valid marker)."""
    try:
        data = json.loads((Path(directory) / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    outputs = data.get("outputs") if isinstance(data, dict) else None
    if not isinstance(outputs, list):
        return []
    return [n for n in outputs if isinstance(n, str) and n and "/" not in n
            and n not in (".", "..")]


def _matches(directory: Path, name: str, own: Iterable[str]) -> bool:
    """Whether entry ``name`` matches an ``own`` pattern: ``"meshes/"`` matches a
    folder, any other pattern a file (a folder named ``score.json`` is not ours)."""
    is_dir = (directory / name).is_dir()
    return any(fnmatch.fnmatchcase(name, pat.rstrip("/")) and pat.endswith("/") == is_dir
               for pat in own)


def _is_own(directory: Path, name: str, listed: Iterable[str], own: Iterable[str]) -> bool:
    return (name == MARKER or name.startswith(STAGING_PREFIX) or name in set(listed)
            or _matches(directory, name, own))


def foreign_entries(directory: str | os.PathLike, own: Iterable[str] = ()) -> list[str]:
    """Entries of ``directory`` that modrob did not write (not in its marker, not ``own``)."""
    d = Path(directory)
    listed = read_marker(d)
    own = tuple(own)
    return sorted(n for n in os.listdir(d) if not _is_own(d, n, listed, own))


def _check_creatable(p: Path, path, option: str) -> None:
    """The nearest existing ancestor of ``p`` must be a writable folder."""
    base = p.parent
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise OutputDirError(f"{option} {path}: {base} is a file, not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise OutputDirError(f"{option} {path}: cannot write there ({base} is not writable)")


def check_dir(path: str | os.PathLike, *, own: Iterable[str] = (), force: bool = False,
              option: str = "--out") -> Path:
    """Check that ``path`` may be written as an output folder; return it (absolute).

    Raises :class:`OutputDirError` (one line naming ``option`` and the path)
    if it is an existing file, not writable, or holds entries modrob did not
    write (unless ``force``).
    """
    p = Path(path).expanduser().absolute()
    if p.exists() and not p.is_dir():
        raise OutputDirError(f"{option} {path}: is an existing file, not a folder")
    if p.is_dir():
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputDirError(f"{option} {path}: folder is not writable")
        try:
            foreign = foreign_entries(p, own)
        except OSError as e:
            raise OutputDirError(f"{option} {path}: cannot list the folder ({e.strerror})") \
                from None
        if foreign and not force:
            shown = ", ".join(foreign[:3]) + (" …" if len(foreign) > 3 else "")
            raise OutputDirError(
                f"{option} {path}: folder holds {len(foreign)} entr"
                f"{'y' if len(foreign) == 1 else 'ies'} modrob did not write ({shown}); "
                "choose an empty or new folder, or pass --force to write beside them")
    else:
        _check_creatable(p, path, option)
    return p


def check_file(path: str | os.PathLike, *, option: str = "--out") -> Path:
    """Check that ``path`` may be written as an output file (before any work); return it.

    Refuses an existing folder, a parent that is a file, and an unwritable
    parent, with one line naming ``option``.
    """
    p = Path(path).expanduser().absolute()
    if p.is_dir():
        raise OutputDirError(f"{option} {path}: is an existing folder, not a file")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputDirError(f"{option} {path}: file is not writable")
    _check_creatable(p, path, option)
    return p


def check_file_arg(parser, path: str | os.PathLike | None, option: str = "--json") -> None:
    """:func:`check_file` for an optional ``argparse`` option: on a refusal,
    ``parser.error`` (exit code 2, the line naming ``option``); nothing if ``path``
    is ``None``. For scripts (the benches) that check their output file first."""
    if path is None:
        return
    try:
        check_file(path, option=option)
    except OutputDirError as e:
        parser.error(str(e))


def _write_marker(directory: Path, names: Iterable[str], command: str) -> None:
    from ._io import atomic_write_json

    atomic_write_json(directory / MARKER, {"written_by": "modrob_drake", "command": command,
                                           "outputs": sorted(set(names))})


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def _fresh_staging(target: Path) -> Path:
    """A new staging folder in ``target`` (stale ones of a killed run removed first),
    with the permissions of a folder made under the current umask."""
    for stale in target.glob(STAGING_PREFIX + "*"):
        _remove(stale)
    staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=target))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(staging, 0o777 & ~umask)
    return staging


@contextlib.contextmanager
def staged_dir(path: str | os.PathLike, *, own: Iterable[str] = (), force: bool = False,
               option: str = "--out", command: str = "") -> Iterator[Path]:
    """Yield a staging folder whose entries replace ``path``'s when the block succeeds.

    :func:`check_dir` first (so call this before the work, or call
    :func:`check_dir` earlier too). Stale own outputs of an earlier run (in its
    marker or matching ``own``) that this run does not write are removed; other
    entries are never touched. On an exception nothing in ``path`` changes and
    a folder created for the run is removed again.
    """
    own = tuple(own)
    target = check_dir(path, own=own, force=force, option=option)
    created = not target.exists()
    target.mkdir(parents=True, exist_ok=True)
    staging = _fresh_staging(target)
    try:
        yield staging
        old = set(read_marker(target)) | {n for n in os.listdir(target)
                                          if _matches(target, n, own)}
        new = [n for n in os.listdir(staging) if n != MARKER]
        for name in new:
            dst = target / name
            if (dst.exists() or dst.is_symlink()) and name not in old:
                raise OutputDirError(f"{option} {path}: {name} is in the way (modrob did not "
                                     "write it); move it away")
            if dst.is_dir() and not dst.is_symlink():
                shutil.rmtree(dst)
            os.replace(staging / name, dst)
        for name in sorted(old - set(new) - {MARKER}):
            if not name.startswith(STAGING_PREFIX):
                _remove(target / name)
        _write_marker(target, new, command)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        if created:
            with contextlib.suppress(OSError):
                target.rmdir()
        raise
    shutil.rmtree(staging, ignore_errors=True)


@contextlib.contextmanager
def staged_files(directory: str | os.PathLike, *, own: Iterable[str] = (),
                 command: str = "") -> Iterator[Path]:
    """Yield a staging folder whose entries are moved into ``directory`` together when the
    block succeeds (for in-place writers: a study's tables, policy and plots after its
    cells). Unlike :func:`staged_dir` nothing else in ``directory`` is removed; an entry
    in the way that modrob did not write (not in the marker, not matching ``own``) is
    refused. On an exception nothing in ``directory`` changes. ``directory`` must exist
    (:func:`claim_dir`)."""
    target = Path(directory)
    staging = _fresh_staging(target)
    try:
        yield staging
        old = set(read_marker(target)) | {n for n in os.listdir(target)
                                          if _matches(target, n, tuple(own))}
        new = sorted(os.listdir(staging))
        for name in new:  # all checked before the first is moved
            dst = target / name
            if (dst.exists() or dst.is_symlink()) and name not in old:
                raise OutputDirError(f"{target}: {name} is in the way (modrob did not "
                                     "write it); move it away")
        for name in new:
            dst = target / name
            if dst.is_dir() and not dst.is_symlink():
                shutil.rmtree(dst)
            os.replace(staging / name, dst)
        record_outputs(target, new, command=command)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def claim_dir(path: str | os.PathLike, *, own: Iterable[str] = (), force: bool = False,
              option: str = "--out", command: str = "") -> Path:
    """:func:`check_dir`, create the folder, and leave the marker (for in-place writers)."""
    target = check_dir(path, own=own, force=force, option=option)
    target.mkdir(parents=True, exist_ok=True)
    record_outputs(target, (), command=command)
    return target


def record_outputs(directory: str | os.PathLike, names: Iterable[str], *,
                   command: str = "") -> None:
    """Add ``names`` (entries of ``directory``) to its marker."""
    d = Path(directory)
    _write_marker(d, set(read_marker(d)) | set(names), command)
