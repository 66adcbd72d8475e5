"""Outputs of a study (SPEC §6): its tables, the cross-evaluation's tables, the heatmap.

    table_csv / table_md   terrain class × formation -> Val (``table.csv``, ``table.md``)
    cross_csv / cross_md   the cross-evaluation (``cross.csv``, ``cross.md``)
    plot_heatmap           ``heatmap.png``
    best_formation         the formation a terrain's row names best
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from .._io import atomic_path
from .cells import Cell, cell_note, terrain_group
from .settings import MIN_SUCCESS

__all__ = ["table_csv", "table_md", "best_formation", "cross_csv", "cross_md", "plot_heatmap"]


def table_csv(cells: list[Cell]) -> str:
    """``table.csv``: one row per (terrain, formation) cell — Val (eq. 21) and its terms, speed, success."""
    buf = io.StringIO()
    cols = ["terrain", "group", "formation", "val_mean", "val_std", "tr_mean", "v_tr_mean",
            "a_tr_mean", "speed_mean", "success", "can_cross", "note"]
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for c in cells:
        w.writerow([c.terrain, "(%d;%d)" % tuple(c.group), c.formation]
                   + [f"{getattr(c, k):.6g}" for k in cols[3:10]] + [c.can_cross, cell_note(c)])
    return buf.getvalue()


def table_md(cells: list[Cell], formations: Sequence[str], terrains: Sequence[str]) -> str:
    """``table.md``: terrain class × formation → Val ± std (success), and the best formation."""
    by = {(c.terrain, c.formation): c for c in cells}
    lines = ["| terrain (group) | " + " | ".join(formations) + " | best |",
             "|---|" + "---|" * (len(formations) + 1)]
    for t in terrains:
        row = []
        best = best_formation(cells, t)
        group = None
        for f in formations:
            c = by.get((t, f))
            if c is None:
                row.append("–")
                continue
            group = c.group
            mark = "" if c.can_cross else " ✗"
            row.append(f"{c.val_mean:.2f} ± {c.val_std:.2f} ({c.success:.0%}){mark}")
        g = "" if group is None else " (%d;%d)" % tuple(group)
        crosses = any(c.can_cross for c in cells if c.terrain == t)
        best_txt = (best or "–") if crosses else f"none crosses (lowest Val: {best or '–'})"
        lines.append(f"| {t}{g} | " + " | ".join(row) + f" | {best_txt} |")
    lines.append("")
    lines.append("Val = Tr + V_tr + A_tr + T (report eq. 21; smaller is better), mean ± std "
                 "over unseen terrain instances; (x%) = share of them crossed; ✗ = cannot "
                 f"cross (success < {MIN_SUCCESS:.0%}), see table.csv for the reason.")
    return "\n".join(lines) + "\n"


def best_formation(cells: list[Cell], terrain: str) -> str | None:
    """The formation of ``terrain``'s lowest mean Val among the cells that can cross it
    (among all with a finite Val if none can); None if none has one."""
    cands = [c for c in cells if c.terrain == terrain and math.isfinite(c.val_mean)]
    good = [c for c in cands if c.can_cross] or cands
    return min(good, key=lambda c: c.val_mean).formation if good else None


def cross_csv(cross: list[dict], chosen: dict) -> str:
    """``cross.csv`` (SPEC §6): one row per (formation, gait, terrain) of the cross-evaluation."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["formation", "gait_terrain", "terrain", "group", "val_mean", "val_std",
                "success", "chosen_for_group"])
    for r in cross:
        g = tuple(r["group"])
        ch = chosen.get((r["formation"], g))
        w.writerow([r["formation"], r["gait_terrain"], r["terrain"], "(%d;%d)" % g,
                    f"{r['val_mean']:.6g}", f"{r['val_std']:.6g}", f"{r['success']:.6g}",
                    bool(ch and ch["gait_terrain"] == r["gait_terrain"])])
    return buf.getvalue()


def cross_md(cross: list[dict], chosen: dict) -> str:
    """``cross.md`` (SPEC §6): per formation, gait × terrain → Val (success); * = chosen."""
    lines = []
    for f in dict.fromkeys(r["formation"] for r in cross):
        rs = [r for r in cross if r["formation"] == f]
        terrains = list(dict.fromkeys(r["terrain"] for r in rs))
        gaits = list(dict.fromkeys(r["gait_terrain"] for r in rs))
        by = {(r["gait_terrain"], r["terrain"]): r for r in rs}
        heads = [f"{t} (%d;%d)" % terrain_group(t) for t in terrains]
        lines += [f"### {f}", "", "| gait optimised on | " + " | ".join(heads) + " |",
                  "|---|" + "---|" * len(terrains)]
        for g in gaits:
            cells_ = []
            for t in terrains:
                r = by.get((g, t))
                if r is None:  # --cross-scope group: a gait runs on its own group's terrains
                    cells_.append("—")
                    continue
                ch = chosen.get((f, tuple(r["group"])))
                mark = " *" if ch and ch["gait_terrain"] == g else ""
                cells_.append(f"{r['val_mean']:.2f} ({r['success']:.0%}){mark}")
            lines.append(f"| {g} | " + " | ".join(cells_) + " |")
        lines.append("")
    lines.append("Val (eq. 21, T to the route's end) on the cross-evaluation's held-out instances; "
                 "(x%) = share that reached the route's end; — = not run (--cross-scope group: "
                 "each gait runs on its own group's terrains); * = the gait the policy uses for "
                 "that terrain's group (lowest mean Val over the group's terrains, success ≥ "
                 f"{MIN_SUCCESS:.0%} preferred).")
    return "\n".join(lines) + "\n"


def plot_heatmap(cells: list[Cell], formations: Sequence[str], terrains: Sequence[str],
                 path: Path) -> Path:
    """``heatmap.png``: mean Val per cell (red ✗: cannot cross)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = {(c.terrain, c.formation): c for c in cells}
    M = np.full((len(terrains), len(formations)), np.nan)
    for i, t in enumerate(terrains):
        for j, f in enumerate(formations):
            if (t, f) in by:
                M[i, j] = by[(t, f)].val_mean
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(formations), 1.2 + 0.55 * len(terrains)))
    im = ax.imshow(M, cmap="viridis_r", aspect="auto")
    for i, t in enumerate(terrains):
        for j, f in enumerate(formations):
            c = by.get((t, f))
            if c is None:
                continue
            txt = f"{c.val_mean:.1f}\n{c.success:.0%}" + ("" if c.can_cross else " ✗")
            ax.text(j, i, txt, ha="center", va="center", fontsize=8,
                    color="white" if c.can_cross else "red")
    ax.set_xticks(range(len(formations)), formations)
    ax.set_yticks(range(len(terrains)), terrains)
    ax.set_title("Val (eq. 21, lower is better) on unseen instances")
    fig.colorbar(im, ax=ax, label="Val")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
    return path
