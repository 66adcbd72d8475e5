"""Outputs of an optimisation: ``history.csv`` and convergence plots (SPEC §1).

Values are shown in the objective's natural units: ``speed`` in m/s
(maximised, so the curve is the running *maximum* of ``−f``), ``val`` as Val
(running minimum). Penalised evaluations (status other than ``ok``) are
left out of the scatter and of the axis range, but count in the running best.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .._io import atomic_path

__all__ = ["natural", "best_so_far", "history_csv", "plot_convergence", "objective_label"]


def natural(objective: str, f) -> np.ndarray:
    """Minimised values ``f`` in natural units: speed = −f, Val = f."""
    f = np.asarray(f, dtype=float)
    return (-f + 0.0) if objective == "speed" else f  # + 0.0: no "-0.0"


def objective_label(objective: str) -> str:
    """Axis label of an objective."""
    return "mean forward speed [m/s]" if objective == "speed" else "Val (eq. 21)"


def best_so_far(objective: str, f) -> np.ndarray:
    """Running best in natural units (max speed, min Val)."""
    return natural(objective, np.minimum.accumulate(np.asarray(f, dtype=float)))


def history_csv(entries: Sequence[Mapping], names: Sequence[str], objective: str) -> str:
    """CSV text: one row per evaluation.

    Columns: ``index``, ``objective`` (minimised f) and ``best_objective``
    (running minimum), ``value`` / ``best_value`` (the same in natural units:
    speed m/s or Val), ``status``, the figures ``speed, val, progress,
    displacement`` (empty where a rollout produced none), then the named
    parameters. A multi-fidelity journal (:mod:`.fidelity`) adds ``fidelity``
    and ``measured`` (the objective at that fidelity; ``objective`` is the value
    the optimiser got) after ``status``; the figures are those of its fidelity.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    multi = any("fidelity" in e for e in entries)
    w.writerow(["index", "objective", "best_objective", "value", "best_value", "status"]
               + (["fidelity", "measured"] if multi else [])
               + ["speed", "val", "progress", "displacement"] + list(names))
    f = np.array([e["objective"] for e in entries], dtype=float)
    best = np.minimum.accumulate(f) if f.size else f
    nat, nat_best = natural(objective, f), natural(objective, best)
    for k, e in enumerate(entries):
        fig = e["figures"]
        row = [e["index"], repr(float(f[k])), repr(float(best[k])), repr(float(nat[k])),
               repr(float(nat_best[k])), e["status"]]
        if multi:
            row += [e.get("fidelity", "full"), repr(float(e.get("measured", e["objective"])))]
        row += ["" if fig.get(key) is None else repr(float(fig[key]))
                for key in ("speed", "val", "progress", "displacement")]
        row += [repr(float(e["parameters"][n])) for n in names]
        w.writerow(row)
    return buf.getvalue()


def plot_convergence(curves: Mapping[str, Sequence[Mapping]], objective: str,
                     path: str | Path | None = None, *, title: str | None = None):
    """Plot the running best of one or more runs (``{label: journal entries}``).

    Writes ``path`` whole (PNG) if given; returns the matplotlib figure.
    """
    from matplotlib.figure import Figure  # no pyplot: no global backend or figure state

    fig = Figure(figsize=(6.4, 4.0), dpi=100)
    ax = fig.subplots()
    ok_values, plotted = [], False
    for k, (label, entries) in enumerate(curves.items()):
        if not entries:
            continue
        idx = np.array([e["index"] for e in entries])
        f = np.array([e["objective"] for e in entries], dtype=float)
        ok = np.array([e["status"] == "ok" for e in entries])
        color = f"C{k}"
        best = best_so_far(objective, f)
        first_ok = np.flatnonzero(ok)
        if first_ok.size:
            start = first_ok[0]
            ax.step(idx[start:], best[start:], where="post", color=color, label=label)
            plotted = True
            vals = natural(objective, f[ok])
            ax.scatter(idx[ok], vals, s=6, color=color, alpha=0.35)
            ok_values.append(vals)
    if ok_values:
        v = np.concatenate(ok_values)
        lo, hi = float(np.min(v)), float(np.max(v))
        pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1e-3) * 0.05
        ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel("evaluation")
    ax.set_ylabel(objective_label(objective))
    ax.set_title(title or "convergence (line: best so far; dots: evaluations)")
    ax.grid(True, alpha=0.3)
    if plotted:
        ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    if path is not None:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, format="png")
    return fig
