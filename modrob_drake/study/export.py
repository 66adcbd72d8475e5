"""``modrob study --export DIR``: a study's results without its optimisation records.

A study folder (SPEC §6) holds, besides its results, every cell's optimisation
journal, history and convergence plot, and the recordings: tens of MB for the
default study. Its results are small: ``study.json``, each finished cell's
``cell.json`` (the gait, its held-out re-scores and measured reasons) and
``best.yaml`` (that gait as a runnable scenario), the cross-evaluation's pair
files, and the tables, policy and plots once the study is done. That is what a
lab shares, commits beside an analysis, or carries to another machine.

The export is itself a study folder: ``modrob study --resume --out DIR`` (with
the study's settings) reuses every exported cell and pair and runs only what
is missing. A cell still being optimised is exported as its journal, so the
resume continues its search where it was (a journal is the one record of a
search; those of finished cells are left out). :func:`export_study` writes
nothing in the study folder, so it can run beside the study: a cell that
finishes meanwhile is exported as it was when the export listed it.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from .cells import load_cell
from .settings import StudySettings
from .status import load_study_json

__all__ = ["EXPORTED", "export_study", "export_note"]

#: A study's own top-level results that an export copies (when present).
EXPORTED = ("study.json", "table.csv", "table.md", "cross.csv", "cross.md", "policy.yaml",
            "heatmap.png", "envelope.csv", "envelope.md", "envelope.png")
#: What an export copies of each finished cell.
CELL_FILES = ("cell.json", "best.yaml")


def export_note(out: Path, settings: StudySettings) -> str:
    """The export's ``export.md``: when it was made, the command that resumes it, and how
    far the study had got (:func:`~.status.status_md`). It names the study by its folder's
    name only, not by its path: the export travels to other machines."""
    import datetime
    import shlex

    from .. import __version__
    from .status import status_md, study_status

    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = shlex.join(["modrob", "study", *settings.command_args(), "--resume", "--out"])
    status = {**study_status(out), "out": out.resolve().name}
    return (f"# Export of the study `{out.resolve().name}`\n\n"
            f"Made by `modrob study --export` (modrob_drake {__version__}) at {when}. "
            "It holds the study's results without its optimisation journals (a started "
            "cell's journal is kept). It is a study folder: this continues it (add "
            "`--workers`, `--parallel-cells` as you like; they do not change a cell's "
            f"numbers):\n\n    {cmd} THIS_FOLDER\n\n"
            "How far the study had got when exported (`modrob study --status`):\n\n"
            + status_md(status))


def export_study(out: str | Path, dest: str | Path) -> dict:
    """Copy the results of the study in ``out`` to the new folder ``dest``; all together.

    Copies :data:`EXPORTED` (those present), each finished cell's
    :data:`CELL_FILES` (a cell is finished when its ``cell.json`` is a valid
    study cell; its ``best.yaml`` must be there too), each started cell's
    ``journal.jsonl`` and ``cross/*.json``, and writes ``export.md``
    (:func:`export_note`). ``dest`` must not exist or be empty, or hold only
    modrob's marker file (an export never replaces files), and must not be
    inside ``out``. The files appear together or not at all
    (:func:`~modrob_drake.outdir.staged_dir`). Returns ``{"dest", "cells",
    "started", "cross", "bytes"}``. ``ValueError`` for a folder that holds no
    study, a finished cell without its ``best.yaml``, or a ``dest`` that is not
    new.
    """
    from ..outdir import MARKER, OutputDirError, staged_dir
    from .run import STUDY_OWN

    out, dest = Path(out), Path(dest)
    try:
        settings = StudySettings.from_meta(load_study_json(out))
    except ValueError as e:
        raise ValueError(f"{out}: {e}" if str(out) not in str(e) else str(e)) from None
    if dest.resolve() == out.resolve() or out.resolve() in dest.resolve().parents:
        raise ValueError(f"--export {dest}: must be a folder outside the study {out}")
    # A folder holding only modrob's marker is empty: an earlier export whose files were
    # removed (``git rm`` leaves the marker, which git ignores).
    if dest.exists() and (not dest.is_dir()
                          or any(p.name != MARKER for p in dest.iterdir())):
        raise OutputDirError(f"--export {dest}: exists and is not an empty folder; "
                             "choose a new folder")
    cells, started = [], []
    for d in sorted(p for p in (out / "cells").glob("*") if p.is_dir()):
        if (d / "cell.json").is_file():
            load_cell(d / "cell.json")  # a valid cell only
            if not (d / "best.yaml").is_file():
                raise ValueError(f"{d}: a finished cell without its best.yaml")
            cells.append(d)
        elif (d / "journal.jsonl").is_file():
            started.append(d)
    pairs = sorted((out / "cross").glob("*.json"))
    size = 0
    with staged_dir(dest, own=STUDY_OWN, option="--export", command="study") as stage:
        copies = [(out / name, stage / name) for name in EXPORTED if (out / name).is_file()]
        copies += [(d / name, stage / "cells" / d.name / name) for d in cells
                   for name in CELL_FILES]
        copies += [(d / "journal.jsonl", stage / "cells" / d.name / "journal.jsonl")
                   for d in started]
        copies += [(p, stage / "cross" / p.name) for p in pairs]
        for src, dst in copies:
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
            size += dst.stat().st_size
        (stage / "export.md").write_text(export_note(out, settings), encoding="utf-8")
    return {"dest": str(dest), "cells": len(cells), "started": len(started),
            "cross": len(pairs), "bytes": size}
