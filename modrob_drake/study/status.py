"""``modrob study --status``: how far a study (SPEC §6) has got, read from its folder.

A study of the default size runs overnight or longer, in resumable parts. Its
folder says what is done: each finished cell has a ``cell.json``, a cell being
optimised has a ``journal.jsonl`` with one line per evaluation made, and the
outputs (``table.csv``, ``policy.yaml``, the envelope) appear once every cell
and the cross-evaluation are done. :func:`study_status` reads that and writes
nothing, so it can run beside the study.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from .._io import read_json_file
from .cells import Cell, load_cell

__all__ = ["study_status", "status_md", "finished_cells", "load_study_json"]

#: The outputs a finished study writes (after every cell and the cross-evaluation).
FINAL_OUTPUTS = ("table.csv", "policy.yaml", "envelope.csv", "envelope.md")


def _evaluations(journal: Path) -> int:
    """Evaluations recorded in an optimisation journal (its complete evaluation lines)."""
    n = 0
    with journal.open(encoding="utf-8") as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except ValueError:
                continue  # the last line, cut off by a kill
            n += isinstance(rec, dict) and rec.get("kind") == "evaluation"
    return n


def load_study_json(out: Path) -> dict:
    """``out``'s ``study.json`` (:meth:`~.settings.StudySettings.meta`), checked to name
    formations and terrains; ``ValueError`` if there is none or it is not one."""
    meta_path = out / "study.json"
    if not meta_path.is_file():
        raise ValueError(f"{out}: no study here (no study.json)")
    meta = read_json_file(meta_path, "study file")
    if not isinstance(meta, dict) or not isinstance(meta.get("formations"), list) \
            or not isinstance(meta.get("terrains"), list):
        raise ValueError(f"{meta_path}: not a study file (no formations and terrains)")
    return meta


def _cell_at(out: Path, formation: str, terrain: str) -> Cell | None:
    done = out / "cells" / f"{formation}__{terrain}" / "cell.json"
    if not done.is_file():
        return None
    return load_cell(done)


def finished_cells(out: str | Path) -> list[Cell]:
    """The finished cells of the study in ``out`` (those with a ``cell.json``), in the
    study's order (terrain, then formation): what the envelope (:mod:`.envelope`) and the
    tables of a study still running can be computed from. Reads only."""
    out = Path(out)
    meta = load_study_json(out)
    cells = (_cell_at(out, f, t) for t in meta["terrains"] for f in meta["formations"])
    return [c for c in cells if c is not None]


def study_status(out: str | Path) -> dict:
    """Every cell of the study in ``out``: done (optimised or carried), started, or not yet.

    Returns ``{"out", "settings", "cells": [...], "counts", "wall_s", "outputs"}``;
    each cell row has ``formation``, ``terrain``, ``state`` (``optimised``,
    ``carried`` — measured with an easier level's gait by the ladder stop —,
    ``started`` or ``pending``), ``evaluations`` and, when done, ``wall_s``,
    ``val_mean``, ``success`` and ``can_cross``. ``wall_s`` sums the finished
    cells' own wall times (pauses of the process included; a resumed cell's is
    that of the part that finished it; cells run at once overlap, so the sum
    is not the study's elapsed time). ``ValueError`` if
    ``out`` holds no study.
    """
    out = Path(out)
    meta = load_study_json(out)
    rows = []
    for t in meta["terrains"]:
        for f in meta["formations"]:
            d = out / "cells" / f"{f}__{t}"
            row = {"formation": f, "terrain": t, "state": "pending", "evaluations": 0}
            cell = _cell_at(out, f, t)
            if cell is not None:
                row.update(state="optimised" if cell.evaluations else "carried",
                           evaluations=cell.evaluations, wall_s=cell.wall_s,
                           val_mean=cell.val_mean, success=cell.success,
                           can_cross=cell.can_cross)
            elif (d / "journal.jsonl").is_file():
                row.update(state="started", evaluations=_evaluations(d / "journal.jsonl"))
            rows.append(row)
    counts = {s: sum(r["state"] == s for r in rows)
              for s in ("optimised", "carried", "started", "pending")}
    return {"out": str(out), "settings": meta.get("settings", {}), "cells": rows,
            "counts": counts, "wall_s": sum(r.get("wall_s", 0.0) for r in rows),
            "outputs": {name: (out / name).is_file() for name in FINAL_OUTPUTS}}


def status_md(status: dict) -> str:
    """:func:`study_status` as text: a summary line, then one table row per cell."""
    c = status["counts"]
    rows = status["cells"]
    opt = [r["wall_s"] for r in rows if r["state"] == "optimised"]
    budget = status["settings"].get("budget")
    lines = [f"study in {status['out']}: {c['optimised'] + c['carried']} of {len(rows)} cells "
             f"done ({c['optimised']} optimised, {c['carried']} carried by the ladder stop), "
             f"{c['started']} started, {c['pending']} not started",
             f"sum of the finished cells' wall times: {status['wall_s'] / 3600:.2f} h"
             + (f" (optimised cells: mean {sum(opt) / len(opt) / 60:.1f} min)" if opt else "")
             + "; a resumed cell counts only the part that finished it, and cells run "
               "at once (--parallel-cells) overlap",
             "outputs: " + (", ".join(k for k, v in status["outputs"].items() if v)
                            if any(status["outputs"].values()) else
                            "not yet (written together after every cell and the "
                            "cross-evaluation)"),
             "", "| formation | terrain | state | evaluations | success | Val | wall |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        done = r["state"] in ("optimised", "carried")
        ev = f"{r['evaluations']}" + (f" of {budget}" if r["state"] == "started" and budget
                                      else "")
        val = r.get("val_mean", math.nan)
        lines.append(f"| {r['formation']} | {r['terrain']} | {r['state']} | {ev} | "
                     + (f"{r['success']:.0%} | {val:.1f} | {r['wall_s'] / 60:.1f} min |"
                        if done else "| | |"))
    return "\n".join(lines) + "\n"
