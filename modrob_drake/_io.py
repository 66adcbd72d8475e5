"""Whole-file writes: a temporary file in the same folder, then ``os.replace``.

Every file the package writes goes through these helpers so that a crash never
leaves a half-written output behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    Use it for writers that want a file name (matplotlib's ``savefig``,
    ``torch.save``, trimesh's ``export``). On an exception the temporary file
    is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=suffix if suffix is not None else path.suffix,
        dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; give the usual mode
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` whole (temporary file + ``os.replace``)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` whole."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int = 2) -> Path:
    """Write ``obj`` as JSON to ``path`` whole."""
    return atomic_write_text(path, json.dumps(obj, indent=indent, sort_keys=False) + "\n")


def read_yaml_file(path: str | os.PathLike, what: str = "file") -> Any:
    """Plain YAML data of a file; ``ValueError`` naming ``what`` and the path if it is
    missing or not valid YAML."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} not found: {path}")
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML: {yaml_error_line(e)}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text (UTF-8) file") from None


def yaml_error_line(e: Exception) -> str:
    """A PyYAML error on one line: the problem and where (line, column)."""
    mark = getattr(e, "problem_mark", None)
    problem = getattr(e, "problem", None) or str(e).splitlines()[0]
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    context = getattr(e, "context", None)
    return f"{problem}{where}" + (f" ({context})" if context else "")


def read_json_file(path: str | os.PathLike, what: str = "file") -> Any:
    """JSON data of a file; ``ValueError`` naming ``what`` and the path if it is missing,
    not UTF-8 text, or not valid JSON (truncated, corrupted)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} not found: {path}")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise ValueError(f"{path}: not a valid {what} (invalid JSON: {e})") from None


def load_weights_file(path: str | os.PathLike, what: str = "modrob weights file") -> dict:
    """``torch.load(path, weights_only=True)`` of a modrob weights file (a dict).

    Random bytes, a truncated file, or a pickle of code (which ``weights_only``
    refuses, with a multi-line message) all become one ``ValueError``:
    "PATH is not a modrob weights file".
    """
    import pickle
    import warnings

    import torch

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} not found: {path}")
    try:
        with warnings.catch_warnings():  # torch warns (multi-line) about foreign pickles
            warnings.simplefilter("ignore")
            blob = torch.load(path, map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError,
            AttributeError, TypeError, KeyError, IndexError):
        blob = None
    if not isinstance(blob, dict):
        raise ValueError(f"{path} is not a {what}")
    return blob
