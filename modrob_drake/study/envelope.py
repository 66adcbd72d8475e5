"""The capability envelope (issue 14 §2): per formation and ladder, the hardest level crossed.

    ladder_of(terrain)          (ladder name, level) of a ladder level's name, else None
    envelope(cells)             per (formation, ladder): every level tried and the hardest crossed
    envelope_csv / envelope_md  ``envelope.csv``, ``envelope.md``
    plot_envelope               ``envelope.png``

A level counts as *crossed* by a formation when its cell's own optimised gait
reached the route's end on at least :data:`~.settings.MIN_SUCCESS` (80 %) of
the held-out instances (``Cell.can_cross``); the *hardest level crossed* is
the largest such level of the ladder (None if none is). Levels of a ladder
that no formation crosses carry each formation's measured reason
(:mod:`.reasons`, from the held-out rollouts).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Sequence

from .._io import atomic_path
from .cells import Cell
from .reasons import instance_reason
from .settings import MIN_SUCCESS

__all__ = ["ladder_of", "envelope", "uncrossed_levels", "envelope_csv", "envelope_md",
           "plot_envelope", "success_interval"]


def success_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float] | None:
    """The Wilson score interval of a success share, ``k`` of ``n`` held-out runs crossed
    (``scipy.stats.binomtest(...).proportion_ci(method="wilson")``); None for n = 0.

    A level's 3 held-out courses tell crossed from not crossed, not how reliably:
    3 of 3 is (0.44, 1.0) at 95 %.
    """
    if n <= 0:
        return None
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def ladder_of(terrain: str) -> tuple[str, float] | None:
    """``("stairs_up", 0.08)`` of ``"stairs_up@0.08"``; None for a preset."""
    from ..terrain.ladders import is_ladder_name, parse_level_name

    if not is_ladder_name(terrain):
        return None
    ladder, level = parse_level_name(terrain)
    return ladder.name, level


def envelope(cells: Sequence[Cell], cross: Sequence[dict] | None = None, *,
             min_success: float = MIN_SUCCESS) -> list[dict]:
    """One record per (formation, ladder) of the cells on ladder levels (issue 14 §2).

    Each holds ``formation``, ``ladder``, ``unit``, ``levels`` (by level:
    ``level``, ``terrain``, ``group``, ``val_mean``, ``val_std``,
    ``success``, ``crossed`` = success ≥ ``min_success``, ``invalid`` = how
    many of the ``n`` held-out runs broke the validity rule) and ``hardest``
    (the largest crossed level, or None). Formations and ladders in the
    order of first appearance. With ``cross`` (:func:`~.cross.cross_evaluate`)
    each level also holds ``any_success`` and ``any_gait``: the best success
    of any of the formation's gaits on that level's cross-evaluation
    instances (and where that gait was optimised), ``any_crossed``; and the
    record ``hardest_any``, the largest level some gait of the formation
    crosses.
    """
    from ..terrain.ladders import LADDERS

    best_any: dict[tuple[str, str], tuple[float, str]] = {}
    for r in cross or ():
        key = (r["formation"], r["terrain"])
        cand = (float(r["success"]), r["gait_terrain"])
        if key not in best_any or cand[0] > best_any[key][0]:
            best_any[key] = cand
    recs: dict[tuple[str, str], dict] = {}
    for c in cells:
        lad = ladder_of(c.terrain)
        if lad is None:
            continue
        rec = recs.setdefault((c.formation, lad[0]), {
            "formation": c.formation, "ladder": lad[0], "unit": LADDERS[lad[0]].unit,
            "levels": []})
        n = len(c.instances)
        k = int(round(c.success * n))  # held-out runs crossed
        rec["levels"].append({"level": lad[1], "terrain": c.terrain, "group": tuple(c.group),
                              "val_mean": c.val_mean, "val_std": c.val_std,
                              "success": c.success, "crossed": c.success >= min_success,
                              "invalid": sum(1 for i in c.instances
                                             if i.get("valid") is False),
                              "n": n, "k": k, "ci": success_interval(k, n)})
        if (c.formation, c.terrain) in best_any:
            succ, gait = best_any[(c.formation, c.terrain)]
            rec["levels"][-1].update(any_success=succ, any_gait=gait,
                                     any_crossed=succ >= min_success)
    for rec in recs.values():
        rec["levels"].sort(key=lambda lv: lv["level"])
        crossed = [lv["level"] for lv in rec["levels"] if lv["crossed"]]
        rec["hardest"] = max(crossed) if crossed else None
        if cross is not None:
            crossed = [lv["level"] for lv in rec["levels"] if _crossed(lv)]
            rec["hardest_any"] = max(crossed) if crossed else None
    return list(recs.values())


def _crossed(lv: dict) -> bool:
    """Crossed by the level's own gait or, if cross-evaluated, by any of the formation's."""
    return lv["crossed"] or lv.get("any_crossed", False)


def uncrossed_levels(env: list[dict]) -> list[str]:
    """The ladder levels (course names) that no formation crosses (with its own gait or,
    where cross-evaluated, any of its gaits), in ladder order."""
    tried: dict[str, bool] = {}
    for rec in env:
        for lv in rec["levels"]:
            tried[lv["terrain"]] = tried.get(lv["terrain"], False) or _crossed(lv)
    return [t for t, ok in tried.items() if not ok]


def envelope_csv(env: list[dict]) -> str:
    """``envelope.csv``: one row per (formation, ladder, level), with the ladder's hardest
    level crossed (own gait, and any gait where cross-evaluated)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["formation", "ladder", "level", "unit", "terrain", "group", "val_mean",
                "val_std", "success", "crossed", "hardest_crossed", "any_gait",
                "any_success", "any_crossed", "hardest_crossed_any_gait", "n", "k",
                "success_ci95_low", "success_ci95_high"])

    def fmt(v):
        return "" if v is None else f"{v:g}"

    for rec in env:
        for lv in rec["levels"]:
            w.writerow([rec["formation"], rec["ladder"], f"{lv['level']:g}", rec["unit"],
                        lv["terrain"], "(%d;%d)" % lv["group"], f"{lv['val_mean']:.6g}",
                        f"{lv['val_std']:.6g}", f"{lv['success']:.6g}", lv["crossed"],
                        fmt(rec["hardest"]), lv.get("any_gait", ""),
                        fmt(lv.get("any_success")), lv.get("any_crossed", ""),
                        fmt(rec.get("hardest_any")), lv["n"], lv["k"],
                        "" if lv["ci"] is None else f"{lv['ci'][0]:.4g}",
                        "" if lv["ci"] is None else f"{lv['ci'][1]:.4g}"])
    return buf.getvalue()


def _unit(v: float, unit: str) -> str:
    return f"{v:g}°" if unit == "deg" else f"{v * 100:g} cm"


def envelope_md(env: list[dict], cells: Sequence[Cell], group_choice: dict | None = None
                ) -> str:
    """``envelope.md``: hardest level crossed per ladder × formation, Val at every level,
    the levels no formation crosses with each formation's measured reasons, and (if
    given, :func:`~.cross.choose_group_gaits`) the gait chosen per surface group."""
    formations = list(dict.fromkeys(r["formation"] for r in env))
    ladders = list(dict.fromkeys(r["ladder"] for r in env))
    by = {(r["formation"], r["ladder"]): r for r in env}
    lines = ["# Capability envelope", "",
             f"Hardest level crossed (≥ {MIN_SUCCESS:.0%} of held-out instances reach the "
             "route's end with the level's own optimised gait); – = none crossed; (any gait: "
             "…) = the hardest level some gait of the formation crosses on the "
             "cross-evaluation's instances, where that differs.", "",
             "| ladder | " + " | ".join(formations) + " |", "|---|" + "---|" * len(formations)]
    for lad in ladders:
        row = []
        for f in formations:
            r = by.get((f, lad))
            if r is None:
                row.append("")
                continue
            txt = "–" if r["hardest"] is None else _unit(r["hardest"], r["unit"])
            if "hardest_any" in r and r["hardest_any"] != r["hardest"]:
                txt += (" (any gait: " + ("–" if r["hardest_any"] is None
                                          else _unit(r["hardest_any"], r["unit"])) + ")")
            row.append(txt)
        lines.append(f"| {lad} | " + " | ".join(row) + " |")
    for lad in ladders:
        levels = sorted({lv["level"] for r in env if r["ladder"] == lad for lv in r["levels"]})
        unit = next(r["unit"] for r in env if r["ladder"] == lad)
        lines += ["", f"## {lad}", "", "| level (group) | " + " | ".join(formations) + " |",
                  "|---|" + "---|" * len(formations)]
        for level in levels:
            row, group = [], None
            for f in formations:
                lv = next((x for x in by.get((f, lad), {"levels": []})["levels"]
                           if x["level"] == level), None)
                if lv is None:
                    row.append("")
                    continue
                group = lv["group"]
                txt = (f"{lv['val_mean']:.2f} ± {lv['val_std']:.2f} ({lv['success']:.0%})"
                       + ("" if lv["crossed"] else " ✗"))
                if lv["invalid"]:
                    txt += f" ⚠ {lv['invalid']}/{lv['n']} invalid"
                if lv.get("any_crossed") and not lv["crossed"]:
                    txt += f" (crossed by the {lv['any_gait']} gait, {lv['any_success']:.0%})"
                row.append(txt)
            lines.append(f"| {_unit(level, unit)} (%d;%d) | " % group + " | ".join(row) + " |")
    lines += ["", "Val = Tr + V_tr + A_tr + T (report eq. 21; smaller is better), mean ± std over "
              "the held-out instances; (x%) = share crossed; ✗ = not crossed; ⚠ k/n invalid = "
              "k of the n held-out runs broke the validity rule (flipped or airborne, "
              "`modrob_drake/validity.py`; an invalid run is not a success)."]
    sizes = sorted({lv["n"] for r in env for lv in r["levels"] if lv["n"]})
    if sizes:
        lines += ["", "How sure a share is (95 % Wilson interval, `envelope.csv`'s "
                  "success_ci95_low/high): " + "; ".join(
                      f"{k} of {n} crossed → {lo:.0%}–{hi:.0%}" for n in sizes
                      for k in range(n, -1, -1)
                      for lo, hi in [success_interval(k, n)]) + "."]
    missing = uncrossed_levels(env)
    lines += ["", "## Levels crossed by no formation", ""]
    if not missing:
        lines += ["None: every level tried is crossed by at least one formation.", ""]
    by_cell = {(c.formation, c.terrain): c for c in cells}
    for t in missing:
        lines.append(f"### {t}")
        lines.append("")
        for f in formations:
            c = by_cell.get((f, t))
            if c is None:
                continue
            lines.append(f"- **{f}** ({c.success:.0%} crossed):")
            for inst in c.instances:
                if not inst.get("success"):
                    lines.append(f"  - seed {inst['seed']}: {instance_reason(inst)}")
        lines.append("")
    if group_choice:
        lines += ["## Gait per surface group (over all its levels)", "",
                  "| group | formation | gait optimised on | levels crossed | hardest crossed "
                  "| Val |", "|---|---|---|---|---|---|"]
        for g, ch in sorted(group_choice.items()):
            lines.append(f"| ({g[0]};{g[1]}) | {ch['formation']} | {ch['gait_terrain']} | "
                         f"{len(ch['crossed'])} of {len(ch['terrains'])} | "
                         f"{ch['hardest'] or '–'} | {ch['val']:.2f} |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def plot_envelope(env: list[dict], path: Path) -> Path:
    """``envelope.png``: per ladder a panel, level on x, mean Val (± std) per formation;
    levels not crossed are marked with a red ✗."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ladders = list(dict.fromkeys(r["ladder"] for r in env)) or ["(no ladder levels)"]
    fig, axes = plt.subplots(1, len(ladders), figsize=(4.2 * len(ladders), 3.6), squeeze=False)
    for ax, lad in zip(axes[0], ladders):
        for r in (r for r in env if r["ladder"] == lad):
            xs = [lv["level"] * (1 if r["unit"] == "deg" else 100) for lv in r["levels"]]
            ys = [lv["val_mean"] if math.isfinite(lv["val_mean"]) else math.nan
                  for lv in r["levels"]]
            es = [lv["val_std"] if math.isfinite(lv["val_std"]) else 0.0 for lv in r["levels"]]
            ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, label=r["formation"])
            bad = [(x, y) for x, y, lv in zip(xs, ys, r["levels"]) if not lv["crossed"]]
            if bad:
                marked = "not crossed" in ax.get_legend_handles_labels()[1]
                ax.plot(*zip(*bad), "x", color="red", markersize=10, mew=2,
                        label=None if marked else "not crossed")
        unit = next((r["unit"] for r in env if r["ladder"] == lad), "m")
        ax.set_xlabel(f"{lad} level [{'deg' if unit == 'deg' else 'cm'}]")
        ax.set_ylabel("Val (eq. 21, lower is better)")
        ax.set_title(lad)
        ax.grid(alpha=0.3)
        if env:
            ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path
