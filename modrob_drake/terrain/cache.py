"""The terrain cache: a course written once per parameter set, verified by SHA-256.

    generate_cached(name_or_callable, params, cache_dir)  model.sdf of the cached course
    verify_cached(folder)    whether a cached folder is complete and unaltered
    terrain_cache_dir(spec)  the folder courses are cached in
    course_from_spec_data(spec)  the callable that keys a course spec file's courses

A course comes from a callable returning a :class:`~.course.Course` (its
``__module__.__qualname__`` keys the cache), or from a preset / ladder level
name (``stairs_up@0.08``, :mod:`.ladders`), which stands for
:func:`~.presets.preset`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable

from .._io import atomic_write_json
from .course import FORMAT, Course, _json_ready, canonical_json
from .presets import check_name, preset

__all__ = ["course_from_spec_data", "generate_cached", "generator_code_hash", "terrain_cache_dir",
           "verify_cached"]


def terrain_cache_dir(spec: Any) -> Path:
    """Folder of generated courses: ``spec.cache_dir`` (a scenario's
    :class:`~modrob_drake.scenario.TerrainSpec`) if set, else $MODROB_CACHE, or
    ~/.cache/modrob_drake (``$XDG_CACHE_HOME``), each with ``terrain/`` appended
    but the first."""
    if spec.cache_dir:
        return Path(spec.cache_dir).expanduser()
    root = os.environ.get("MODROB_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "modrob_drake")
    return Path(root) / "terrain"


def course_from_spec_data(spec: dict) -> Course:
    """Module-level (so its name keys the cache) builder of a course from a spec mapping
    (:func:`~.spec.course_from_spec`)."""
    from .spec import course_from_spec

    return course_from_spec(spec)

_CODE_HASH: str | None = None


def generator_code_hash() -> str:
    """SHA-256 (16 hex digits) of the terrain package's source files: part of every cache key.

    The courses a name or callable makes change when the generators change
    (e.g. the ladders' instance variation); keying the cache by this hash makes a
    new version of the package generate its courses anew instead of reusing a
    folder written by the old code. Computed once per process.
    """
    global _CODE_HASH
    if _CODE_HASH is None:
        h = hashlib.sha256()
        for src in sorted(Path(__file__).parent.glob("*.py")):
            h.update(src.name.encode() + b"\0" + src.read_bytes())
        _CODE_HASH = h.hexdigest()[:16]
    return _CODE_HASH


def _file_hashes(root: Path) -> dict[str, str]:
    """SHA-256 of every file under ``root`` but ``cache_key.json``, by relative path."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.name != "cache_key.json":
            out[p.relative_to(root).as_posix()] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def verify_cached(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` holds a complete cached course: its ``cache_key.json``
    parses and every file it lists has the recorded SHA-256 (and no file is missing)."""
    folder = Path(folder)
    try:
        key = json.loads((folder / "cache_key.json").read_text(encoding="utf-8"))
        files = key["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    if not isinstance(files, dict) or "course.json" not in files or "model.sdf" not in files:
        return False
    try:
        return _file_hashes(folder) == files
    except OSError:
        return False


def generate_cached(spec_or_preset_name: str | Callable[..., Course],
                    params_dict: dict[str, Any] | None,
                    cache_dir: str | os.PathLike) -> Path:
    """Write a course once per parameter set; return its model.sdf path.

    ``spec_or_preset_name``: a preset name (see :data:`~.presets.PRESETS`, or a
    ladder level such as ``stairs_up@0.08``, :mod:`.ladders`;
    ``params_dict`` goes to :func:`~.presets.preset` as keywords, e.g.
    ``{"seed": 3}``) or a callable returning a :class:`Course` from
    ``**params_dict`` (its ``__module__.__qualname__`` is part of the key). The
    folder is ``cache_dir/<sha256 of the canonical JSON of {format, spec,
    params, code}>[:16]`` (code: :func:`generator_code_hash`, so a changed
    generator does not reuse an old folder; a callable's own code outside the
    terrain package is not hashed); it is generated only if it does not hold a verified
    course: ``cache_key.json`` lists the SHA-256 of every file written, and a
    folder whose files are missing, truncated or altered (or whose key file is
    unreadable) is discarded and generated again.
    Concurrent processes are safe: each writes a private temporary folder and
    the first ``os.replace`` wins; a loser discards its copy.
    """
    params = dict(params_dict or {})
    if isinstance(spec_or_preset_name, str):
        try:  # one cache entry per course: stairs_up@0.080 is stairs_up@0.08
            spec_or_preset_name = check_name(spec_or_preset_name)
        except ValueError as e:
            raise ValueError(f"spec_or_preset_name = {spec_or_preset_name!r}: {e}") from None
        unknown = set(params) - {"seed"}
        if unknown:
            raise ValueError(f"params_dict: unknown keys {sorted(unknown)} for a preset "
                             "(allowed: 'seed')")
        spec_name = f"preset:{spec_or_preset_name}"
        build = lambda: preset(spec_or_preset_name, **params)  # noqa: E731
    elif callable(spec_or_preset_name):
        fn = spec_or_preset_name
        spec_name = f"{fn.__module__}.{getattr(fn, '__qualname__', repr(fn))}"
        build = lambda: fn(**params)  # noqa: E731
    else:
        raise ValueError(f"spec_or_preset_name = {spec_or_preset_name!r}: must be a preset "
                         "name or a callable returning a Course")
    key = hashlib.sha256(canonical_json({"format": FORMAT, "spec": spec_name, "params": params,
                                         "code": generator_code_hash()}
                                        ).encode()).hexdigest()[:16]
    cache_dir = Path(cache_dir)
    target = cache_dir / key
    if verify_cached(target):
        return target / "model.sdf"
    if target.exists() and not verify_cached(target):  # corrupted / older format: regenerate
        trash = Path(tempfile.mkdtemp(prefix=f".{key}.bad.", dir=cache_dir))
        with contextlib.suppress(OSError):
            os.replace(target, trash / "old")
        shutil.rmtree(trash, ignore_errors=True)
    course = build()
    if not isinstance(course, Course):
        raise ValueError(f"{spec_name} returned {type(course).__name__}, not a Course")
    cache_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}.", dir=cache_dir))
    os.chmod(tmp, 0o755)
    try:
        course._write_tree(tmp)
        atomic_write_json(tmp / "cache_key.json", {"format": FORMAT, "spec": spec_name,
                                                   "params": _json_ready(params),
                                                   "files": _file_hashes(tmp)})
        try:
            os.replace(tmp, target)
        except OSError:
            if not verify_cached(target):
                raise
    finally:
        with contextlib.suppress(FileNotFoundError):
            shutil.rmtree(tmp)
    return target / "model.sdf"
