"""The evaluation journal: one JSON line per evaluation, written as it is made.

Layout of ``journal.jsonl``:

* line 1, the header: ``{"kind": "header", "format": 1, "scenario_hash": …,
  "config": {…}}`` — the scenario hash (SHA-256 of the scenario's
  ``dump_scenario`` text, duration override included) and everything that
  decides which points the optimiser asks for (optimiser, objective, seed,
  parameter names and bounds, instance seeds, penalty, popsize). The
  budget is not in it: a resumed run may extend the budget.
* then one line per evaluation, in index order 0, 1, 2, …: ``{"kind":
  "evaluation", "index", "u" (unit coordinates), "parameters" ({name:
  value}), "objective", "status", "figures", "scenario_hash"}``. Only
  deterministic content: two runs with the same seed write identical files,
  whatever executor ran them.

Every line carries ``"check"``: the SHA-256 (first 16 hex digits) of the
line's canonical JSON without it (:func:`record_check`). A line whose check
does not match (edited by hand, corrupted) or that is not a record is an
error when the journal is read for resuming, so a replay never reports a
value no evaluation produced.

Each line is written whole, flushed and fsynced before the next evaluation
is reported. Floats are written with Python's shortest round-trip repr, so a
replayed value is bit-identical to the one first computed. A line cut off by
a kill (the last line, not parseable) is dropped when the journal is opened
for resuming.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from .._io import atomic_write_text

__all__ = ["Journal", "JournalError", "scenario_hash", "FORMAT", "record_check", "record_line"]

#: Journal format version (2: every line carries its checksum ``"check"``).
FORMAT = 2


class JournalError(ValueError):
    """A journal that cannot be resumed or must not be overwritten."""


def scenario_hash(scenario_yaml: str) -> str:
    """SHA-256 hex digest of a scenario's YAML text (``dump_scenario``)."""
    return hashlib.sha256(scenario_yaml.encode("utf-8")).hexdigest()


def _dumps(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _canonical(obj: Any) -> Any:
    return json.loads(_dumps(obj))


def record_check(record: dict) -> str:
    """The checksum of a journal record: SHA-256 of its canonical JSON without ``"check"``."""
    body = {k: v for k, v in record.items() if k != "check"}
    return hashlib.sha256(_dumps(body).encode("utf-8")).hexdigest()[:16]


def record_line(record: dict) -> str:
    """One journal line: the record with its ``"check"`` (no newline)."""
    body = {k: v for k, v in record.items() if k != "check"}
    return _dumps({**body, "check": record_check(body)})


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class Journal:
    """An append-only journal file (or an in-memory one when ``path`` is None).

    Use :meth:`open`; ``entries`` holds the evaluations read back for replay.
    """

    def __init__(self, path: Path | None, header: dict, entries: list[dict]) -> None:
        self.path = path
        self.header = header
        self.entries = entries
        self._fh = None

    @classmethod
    def open(cls, path: str | os.PathLike | None, header: dict, *, resume: bool) -> "Journal":
        """Check ``path`` against ``header`` and return the journal (nothing written yet).

        Raises:
            JournalError: the file exists and ``resume`` is False (refuse to
                overwrite); or, resuming, it is not a journal, belongs to
                another scenario (hash mismatch) or another configuration,
                or its evaluations are not the sequence 0, 1, 2, ….
        """
        header = _canonical(header)
        if path is None:
            if resume:
                raise JournalError("resume needs an output folder holding journal.jsonl")
            return cls(None, header, [])
        path = Path(path)
        if path.exists() and not resume:
            raise JournalError(f"{path} exists: pass --resume (resume=True) to continue that "
                               "run, or choose another output folder")
        if not path.exists():
            return cls(path, header, [])
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        records, truncated = [], False
        for k, line in enumerate(lines):
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                if k == len(lines) - 1:
                    truncated = True  # cut off by a kill: drop it
                    break
                raise JournalError(f"{path}: line {k + 1} is not JSON") from None
            if not isinstance(rec, dict):
                raise JournalError(f"{path}: line {k + 1} is not a journal record")
            if k == 0 and rec.get("format") != FORMAT:
                raise JournalError(f"{path}: journal format {rec.get('format')!r}, expected "
                                   f"{FORMAT}; use another --out")
            if rec.get("check") != record_check(rec):
                raise JournalError(f"{path}: line {k + 1} fails its checksum (edited or "
                                   "corrupted); restore it or use another --out")
            records.append({k2: v for k2, v in rec.items() if k2 != "check"})
        if not records or records[0].get("kind") != "header":
            raise JournalError(f"{path} is not an optimisation journal (no header line)")
        old = records[0]
        if old.get("scenario_hash") != header["scenario_hash"]:
            raise JournalError(
                f"{path} belongs to another scenario (scenario hash "
                f"{str(old.get('scenario_hash'))[:12]}…, this one {header['scenario_hash'][:12]}…)"
                "; resume with the same scenario and --duration, or choose another output folder")
        if old.get("config") != header["config"]:
            a, b = old.get("config") or {}, header["config"]
            diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            raise JournalError(f"{path} was written with other settings ({', '.join(diff)} "
                               "differ); resume with the same settings")
        entries = records[1:]
        for k, e in enumerate(entries):
            if e.get("kind") != "evaluation" or e.get("index") != k:
                raise JournalError(f"{path}: record {k + 2} is not evaluation {k}")
            if not (_number(e.get("objective")) and isinstance(e.get("u"), list)
                    and all(map(_number, e["u"])) and isinstance(e.get("status"), str)):
                raise JournalError(f"{path}: record {k + 2} lacks a numeric objective, "
                                   "unit vector u or status")
        journal = cls(path, header, entries)
        if truncated or not text.endswith("\n"):  # rewrite without the partial line, whole
            atomic_write_text(path, "".join(record_line(r) + "\n" for r in records))
        return journal

    def append(self, entry: dict) -> dict:
        """Write one evaluation line (flush + fsync); returns the canonical entry."""
        entry = _canonical(entry)
        if self.path is not None:
            if self._fh is None:
                new = not self.path.exists()
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._fh = open(self.path, "a", encoding="utf-8")
                if new:
                    self._write(self.header)
            self._write(entry)
        self.entries.append(entry)
        return entry

    def _write(self, record: dict) -> None:
        self._fh.write(record_line(record) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def ensure_header(self) -> None:
        """Create the file with its header if nothing was written yet."""
        if self.path is not None and not self.path.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "a", encoding="utf-8")
            self._write(self.header)

    def close(self) -> None:
        """Close the file."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
