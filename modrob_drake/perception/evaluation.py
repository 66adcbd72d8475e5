"""Scoring a surface classifier the way the report does (SPEC §2 evaluation).

- per class, one-vs-rest confusion matrices (TP, FP, FN, TN) — report Table 1;
- accuracy A = (TP + TN)/(TP + FP + FN + TN) (eq. 10), recall
  R = TP/(TP + FN) (eq. 11), precision Pr = TP/(TP + FP) (eq. 12), and their
  means per grouping (slope type, height type);
- report Table 2: share of surfaces correct in both groupings, in the slope
  grouping only, in the height grouping only, in neither.

Conventions where the report is silent:

- a ratio with a zero denominator (a class never predicted → precision 0/0,
  a class absent from the truth → recall 0/0) is undefined: ``None`` in the
  JSON result, and it is left out of the means (never counted as 0 or 1);
- the means run over the classes that occur in the truth or in the
  predictions of that grouping (a class absent from both would add a trivial
  accuracy of 1); every canonical class is still listed in ``per_class`` with
  its ``support`` (number of true members);
- ``overall_accuracy`` (share of surfaces whose class is right) is given
  beside the mean of the one-vs-rest accuracies, which is always higher.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from modrob_drake._io import atomic_path
from modrob_drake.perception.surface import HEIGHT_TYPES, SLOPE_TYPES

__all__ = ["REPORT_TABLE2", "REPORT_MEANS", "one_vs_rest", "evaluate", "plot_confusion",
           "plot_table2_bars"]

#: Report Table 2 (4500 real images, 6000 surfaces), shares 0–1.
REPORT_TABLE2 = {"both_correct": 0.626, "slope_only": 0.094, "height_only": 0.128,
                 "neither": 0.152}
#: Report's mean (A, R, Pr) per grouping.
REPORT_MEANS = {"slope": {"accuracy": 0.74, "recall": 0.68, "precision": 0.67},
                "height": {"accuracy": 0.76, "recall": 0.68, "precision": 0.74}}

_TABLE2_KEYS = ("both_correct", "slope_only", "height_only", "neither")


def _ratio(num: int, den: int) -> float | None:
    return None if den == 0 else num / den


def _labels(values: Sequence[str], allowed: Sequence[str], name: str) -> np.ndarray:
    arr = np.asarray(list(values), dtype=object)
    bad = sorted({str(v) for v in arr if v not in allowed})
    if bad:
        raise ValueError(f"{name}: labels {bad} are not in {tuple(allowed)}")
    return arr


def one_vs_rest(true: Sequence[str], pred: Sequence[str], classes: Sequence[str]) -> dict:
    """Per-class one-vs-rest confusion counts and eq. (10)–(12), plus the
    multi-class confusion matrix (rows = true, columns = predicted, in
    ``classes`` order) and the means (module conventions)."""
    t = _labels(true, classes, "true")
    p = _labels(pred, classes, "pred")
    if len(t) != len(p) or len(t) == 0:
        raise ValueError(f"true, pred: lengths {len(t)} and {len(p)} must be equal and > 0")
    n = len(t)
    per_class: dict[str, dict[str, Any]] = {}
    present = []
    for c in classes:
        tp = int(np.sum((t == c) & (p == c)))
        fp = int(np.sum((t != c) & (p == c)))
        fn = int(np.sum((t == c) & (p != c)))
        tn = n - tp - fp - fn
        per_class[c] = {"TP": tp, "FP": fp, "FN": fn, "TN": tn, "support": tp + fn,
                        "accuracy": (tp + tn) / n,                # eq. (10)
                        "recall": _ratio(tp, tp + fn),           # eq. (11)
                        "precision": _ratio(tp, tp + fp)}        # eq. (12)
        if tp + fn + fp > 0:
            present.append(c)

    def mean(key: str) -> float | None:
        vals = [per_class[c][key] for c in present if per_class[c][key] is not None]
        return float(np.mean(vals)) if vals else None

    confusion = [[int(np.sum((t == a) & (p == b))) for b in classes] for a in classes]
    return {"classes": list(classes), "per_class": per_class, "confusion": confusion,
            "accuracy": mean("accuracy"), "recall": mean("recall"),
            "precision": mean("precision"), "overall_accuracy": float(np.mean(t == p))}


def evaluate(true_slope: Sequence[str], pred_slope: Sequence[str], true_height: Sequence[str],
             pred_height: Sequence[str], slope_err_deg: Sequence[float] | None = None) -> dict:
    """Report Tables 1–2 and eq. (10)–(12) for a set of classified surfaces.

    Returns a JSON-ready dict: ``both_correct``, ``slope_only``,
    ``height_only``, ``neither`` (shares 0–1), ``counts`` (the same as
    integers), ``slope`` and ``height`` (:func:`one_vs_rest`: ``accuracy``,
    ``recall``, ``precision`` means, ``per_class``, ``confusion``,
    ``overall_accuracy``), ``slope_error_deg`` (``median`` and ``p95`` of
    |slope_err_deg| over its finite entries, or None when not given) and
    ``n_surfaces``.
    """
    lens = {len(true_slope), len(pred_slope), len(true_height), len(pred_height)}
    if len(lens) != 1 or 0 in lens:
        raise ValueError(f"true_slope, pred_slope, true_height, pred_height: lengths "
                         f"{[len(true_slope), len(pred_slope), len(true_height), len(pred_height)]}"
                         " must be equal and > 0")
    slope = one_vs_rest(true_slope, pred_slope, SLOPE_TYPES)
    height = one_vs_rest(true_height, pred_height, HEIGHT_TYPES)
    s_ok = np.asarray(list(true_slope), dtype=object) == np.asarray(list(pred_slope), dtype=object)
    h_ok = np.asarray(list(true_height), dtype=object) == np.asarray(list(pred_height), dtype=object)
    n = int(len(s_ok))
    counts = {"both_correct": int(np.sum(s_ok & h_ok)), "slope_only": int(np.sum(s_ok & ~h_ok)),
              "height_only": int(np.sum(~s_ok & h_ok)), "neither": int(np.sum(~s_ok & ~h_ok))}
    err = None
    if slope_err_deg is not None:
        e = np.abs(np.asarray(slope_err_deg, dtype=float))
        if e.shape != (n,):
            raise ValueError(f"slope_err_deg: shape {e.shape}, expected ({n},)")
        e = e[np.isfinite(e)]
        err = ({"median": float(np.median(e)), "p95": float(np.percentile(e, 95))}
               if e.size else {"median": None, "p95": None})
    out: dict[str, Any] = {k: counts[k] / n for k in _TABLE2_KEYS}
    out.update({"counts": counts, "slope": slope, "height": height, "slope_error_deg": err,
                "n_surfaces": n})
    return out


# --------------------------------------------------------------------------
# plots
# --------------------------------------------------------------------------

def _pyplot():
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    return plt


def _save(fig: Any, path: str | os.PathLike) -> Path:
    plt = _pyplot()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_confusion(result: Mapping[str, Any], path: str | os.PathLike, *,
                   grouping: str = "slope", title: str | None = None) -> Path:
    """Draw the multi-class confusion matrix of one grouping of an
    :func:`evaluate` result with each class's one-vs-rest (TP, FP, FN, TN)
    and (A, R, Pr) beside it (report Table 1); written whole to ``path``."""
    if grouping not in ("slope", "height"):
        raise ValueError(f"grouping: {grouping!r} is not 'slope' or 'height'")
    g = result[grouping]
    classes, M = g["classes"], np.asarray(g["confusion"])
    plt = _pyplot()
    fig, (ax, ax_t) = plt.subplots(1, 2, figsize=(9.5, 3.8),
                                   gridspec_kw={"width_ratios": [1, 1.3]})
    ax.imshow(M, cmap="Blues")
    for i in range(len(classes)):
        for j in range(len(classes)):
            ax.text(j, i, str(M[i, j]), ha="center", va="center",
                    color="white" if M[i, j] > M.max() / 2 else "black")
    ax.set_xticks(range(len(classes)), classes, rotation=20)
    ax.set_yticks(range(len(classes)), classes)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    fmt = lambda v: "–" if v is None else f"{v:.2f}"  # noqa: E731
    rows = [[c, *(str(g["per_class"][c][k]) for k in ("TP", "FP", "FN", "TN")),
             *(fmt(g["per_class"][c][k]) for k in ("accuracy", "recall", "precision"))]
            for c in classes]
    rows.append(["mean", "", "", "", "", fmt(g["accuracy"]), fmt(g["recall"]),
                 fmt(g["precision"])])
    ax_t.axis("off")
    tbl = ax_t.table(cellText=rows, colLabels=["class", "TP", "FP", "FN", "TN", "A", "R", "Pr"],
                     loc="center")
    tbl.auto_set_font_size(False)
    tbl.set_fontsize(9)
    tbl.auto_set_column_width(list(range(8)))
    tbl.scale(1, 1.5)
    fig.suptitle(title or f"{grouping} type (n = {result['n_surfaces']})")
    return _save(fig, path)


def plot_table2_bars(result: Mapping[str, Any], path: str | os.PathLike, *,
                     report: Mapping[str, float] | None = REPORT_TABLE2,
                     title: str | None = None) -> Path:
    """Bar chart of report Table 2 / Fig. 2 — both correct, slope only,
    height only, neither (percent) — ours beside the report's figures
    (``report=None`` draws ours alone); written whole to ``path``."""
    plt = _pyplot()
    labels = ["both correct", "slope only", "height only", "neither"]
    ours = [100.0 * float(result[k]) for k in _TABLE2_KEYS]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    x = np.arange(4)
    width = 0.38 if report is not None else 0.6
    b1 = ax.bar(x - (width / 2 if report is not None else 0), ours, width,
                label=f"ours (n = {result['n_surfaces']})")
    bars = [b1]
    if report is not None:
        rep = [100.0 * float(report[k]) for k in _TABLE2_KEYS]
        bars.append(ax.bar(x + width / 2, rep, width, label="report (n = 6000)"))
    for b in bars:
        for rect in b:
            hgt = rect.get_height()
            if math.isfinite(hgt):
                ax.annotate(f"{hgt:.1f}", (rect.get_x() + rect.get_width() / 2, hgt),
                            ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, labels)
    ax.set_ylabel("share of surfaces, %")
    ax.set_ylim(0, 105)
    ax.legend()
    ax.set_title(title or "Surface classification (report Table 2)")
    return _save(fig, path)
