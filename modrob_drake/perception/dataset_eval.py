"""Evaluation of the classifier on a dataset and calibration of its rules (SPEC §2).

:func:`evaluate_dataset` runs the classifier on every surface of a dataset
and scores it as report Tables 1–2 do (:func:`~.evaluation.evaluate`),
with the accuracy by camera range; :func:`calibrate` fits the decision
thresholds on a calibration set (another seed or another family than the
evaluation set, SPEC §2: never on the evaluation set).
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from modrob_drake._io import atomic_write_json
from modrob_drake.perception.samples import list_samples, load_manifest, load_sample, sample_points
from modrob_drake.perception.surface import (HEIGHT_TYPES, METHODS, SLOPE_TYPES, calibrate_rules,
                                             estimate_surface, load_rules, save_rules,
                                             surface_features)

__all__ = ["evaluate_dataset", "calibrate"]


_MODELS = ("pinhole", "report")
_MASKS = ("label", "net")


def _wrong(true: str, classes: Sequence[str]) -> str:
    return classes[(classes.index(true) + 1) % len(classes)]


#: Range bins [m] of :func:`evaluate_dataset`'s ``by_range`` (issue 15).
RANGE_BINS = ((0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, float("inf")))


def _patch_range(sample: dict) -> float:
    """Median distance [m] from the camera to the target patch's points (exact depth)."""
    P = sample_points(sample, noisy=False)
    if not len(P):
        return float("nan")
    return float(np.median(np.linalg.norm(P - np.asarray(sample["X_WC"])[:3, 3], axis=1)))


def _by_range(rng: np.ndarray, ok: np.ndarray, err_abs: np.ndarray) -> dict:
    """Both-correct share and slope error per range bin (the first bin also
    takes ranges below 0.3 m; the bins are labelled 0.3–1, 1–2, 2–3, > 3)."""
    out = {}
    for lo, hi in RANGE_BINS:
        name = f"{max(lo, 0.3):g}-{hi:g}" if math.isfinite(hi) else f">{lo:g}"
        sel = (rng >= lo) & (rng < hi)
        e = err_abs[sel & np.isfinite(err_abs)]
        out[name] = {"n": int(sel.sum()),
                     "both_correct": float(np.mean(ok[sel])) if sel.any() else None,
                     "slope_error_deg": ({"median": float(np.median(e)),
                                          "p95": float(np.percentile(e, 95))} if e.size else None)}
    return out


def _check_choices(**given: tuple[str, tuple[str, ...]]) -> None:
    """ValueError naming the first keyword whose value is not among its choices."""
    for name, (value, choices) in given.items():
        if value not in choices:
            raise ValueError(f"{name}: {value!r} is not one of {choices}")


def evaluate_dataset(data_dir: str | os.PathLike, *, model: str = "pinhole",
                     mask: str = "label", noisy: bool = True, rules: Any = None,
                     json_out: str | os.PathLike | None = None,
                     plots_dir: str | os.PathLike | None = None,
                     segnet: Any = None, K: int = 10, progress: bool = False,
                     method: str = "robust") -> dict:
    """Classify every surface of a dataset and score it (report Tables 1–2, eq. 10–12).

    ``model``: back-projection, "pinhole" (exact, SPEC §2 default) or
    "report" (eq. 1–2 angle-linear, with z-depth); ``mask``: "label" (the
    label image's target patch) or "net" (the segmentation net, ``segnet`` =
    a model or a weights path, default ``out/perception/segnet.pt``);
    ``noisy``: use the D435-noise depth; ``rules``: as
    :func:`~.surface.load_rules`; ``method``: the plane fit of
    :func:`~.surface.estimate_surface` ("robust" or "baseline"), given the
    camera position of each sample.

    A frame the classifier cannot handle (too few points, degenerate) is
    scored wrong in both groupings (its prediction is the class after the
    true one) and counted in ``n_failed``. Returns the dict of
    :func:`~.evaluation.evaluate` (``both_correct``, ``slope_only``,
    ``height_only``, ``neither``, ``slope``, ``height``, ``slope_error_deg``,
    ``n_surfaces``) plus ``n_failed``, ``slope_error_by_category``,
    ``by_category`` (both-correct share per category), ``by_range`` (per
    bin of :data:`RANGE_BINS` of the median camera range of the patch's
    points: n, both_correct, slope_error_deg median/p95), ``timing_ms``
    (geometric pipeline per frame: median, p95) and ``config``; written as
    JSON to ``json_out`` and as PNG plots (confusion matrices, the Fig. 2-like
    bars beside the report's) into ``plots_dir`` when given.
    """
    from modrob_drake.perception.evaluation import evaluate, plot_confusion, plot_table2_bars

    _check_choices(model=(model, _MODELS), method=(method, METHODS), mask=(mask, _MASKS))
    r = load_rules(rules)
    files = list_samples(data_dir)
    if not files:
        raise ValueError(f"data_dir: {str(data_dir)!r} holds no surfaces")
    net = None
    if mask == "net":
        from modrob_drake.perception import segnet as sn
        net = sn.load_segnet(segnet if segnet is not None else sn.DEFAULT_WEIGHTS) \
            if not isinstance(segnet, sn.SegNet) else segnet
    from .._progress import progress_bar

    ts, ps, th, ph, err, cats, times, failed, ious = [], [], [], [], [], [], [], 0, []
    ranges = []
    for f in progress_bar(files, desc="eval", enabled=progress):
        s = load_sample(f)
        t = s["truth"]
        m = None
        if net is not None:
            from modrob_drake.perception import segnet as sn
            m = sn.segment(net, s["rgb"], s["depth_noisy"] if noisy else s["depth"])
            gt = s["label"] == s["target_label"]
            union = int(np.sum(m | gt))
            ious.append(float(np.sum(m & gt)) / union if union else 1.0)
        t0 = time.perf_counter()
        try:
            P = sample_points(s, model=model, noisy=noisy, mask=m)
            cam = np.asarray(s["X_WC"])[:3, 3]
            est = estimate_surface(P, K=K, rules=r, method=method, camera_position_W=cam)
            pred = (est.slope_type, est.height_type)
            e = (est.slope_deg - t["slope_deg"]) if t["slope_deg"] is not None else float("nan")
        except ValueError:
            failed += 1
            pred = (_wrong(t["slope_type"], SLOPE_TYPES), _wrong(t["height_type"], HEIGHT_TYPES))
            e = float("nan")
        times.append(time.perf_counter() - t0)
        ranges.append(_patch_range(s))
        ts.append(t["slope_type"])
        th.append(t["height_type"])
        ps.append(pred[0])
        ph.append(pred[1])
        err.append(e)
        cats.append(t["category"])
    res = evaluate(ts, ps, th, ph, slope_err_deg=err)
    cats_a, err_a = np.array(cats), np.abs(np.array(err, dtype=float))
    ok = (np.array(ts) == np.array(ps)) & (np.array(th) == np.array(ph))
    res["n_failed"] = failed
    res["by_category"] = {c: {"n": int(np.sum(cats_a == c)),
                              "both_correct": float(np.mean(ok[cats_a == c]))}
                          for c in dict.fromkeys(cats)}
    res["slope_error_by_category"] = {
        c: ({"median": float(np.median(e)), "p95": float(np.percentile(e, 95))}
            if (e := err_a[(cats_a == c) & np.isfinite(err_a)]).size else None)
        for c in dict.fromkeys(cats)}
    res["by_range"] = _by_range(np.array(ranges), ok, err_a)
    ms = 1e3 * np.array(times)
    res["timing_ms"] = {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95))}
    if ious:
        res["segnet_iou"] = {"mean": float(np.mean(ious)), "median": float(np.median(ious))}
    res["config"] = {"data_dir": str(data_dir), "model": model, "mask": mask, "noisy": noisy,
                     "K": K, "method": method,
                     "rules_calibration": r.get("calibration"),
                     "family": load_manifest(data_dir).get("family", "dataset")}
    if json_out is not None:
        atomic_write_json(json_out, res)
    if plots_dir is not None:
        plots_dir = Path(plots_dir)
        tag = f"{model}_{mask}{'_noisy' if noisy else ''}"
        plot_confusion(res, plots_dir / f"confusion_slope_{tag}.png", grouping="slope")
        plot_confusion(res, plots_dir / f"confusion_height_{tag}.png", grouping="height")
        plot_table2_bars(res, plots_dir / f"table2_{tag}.png")
    return res


def calibrate(data_dir: str | os.PathLike, out_rules: str | os.PathLike | None = None, *,
              model: str = "pinhole", noisy: bool = True, base_rules: Any = None,
              K: int = 10, progress: bool = False, method: str = "robust") -> dict:
    """Fit the thresholds of :func:`~.surface.classify` on a calibration set
    (SPEC §2: generated with a seed other than the evaluation set's).

    Features (method ``method``, each sample's camera position) come from
    the noisy depth (``noisy``) through the label masks;
    frames the features cannot be computed for are skipped (counted).
    The result (:func:`~.surface.calibrate_rules`) records in its
    ``calibration`` entry the dataset's seed, size and folder name, and is
    written to ``out_rules`` (default: the package's ``rules_default.json``).
    """
    _check_choices(model=(model, _MODELS), method=(method, METHODS))
    base = load_rules(base_rules)
    man = load_manifest(data_dir)
    from .._progress import progress_bar

    feats, labels, skipped = [], [], 0
    for f in progress_bar(list_samples(data_dir), desc="features", enabled=progress):
        s = load_sample(f)
        try:
            fe, _ = surface_features(sample_points(s, model=model, noisy=noisy), K, rules=base,
                                     method=method,
                                     camera_position_W=np.asarray(s["X_WC"])[:3, 3])
        except ValueError:
            skipped += 1
            continue
        feats.append(fe)
        labels.append((s["truth"]["slope_type"], s["truth"]["height_type"]))
    if not feats:
        raise ValueError(f"data_dir: no usable surface in {str(data_dir)!r}")
    rules = calibrate_rules(feats, labels, base_rules=base)
    rules["description"] = (
        "Decision thresholds of modrob_drake.perception.surface.classify (SPEC section 2, "
        "stage 3), fitted by modrob_drake.perception.dataset.calibrate on a rendered "
        "calibration set (D435 noise model, label masks); never on an evaluation set.")
    rules["calibration"].update({"seed": man["seed"], "set_size": man["n_surfaces"],
                                 "skipped": skipped, "model": model, "noisy": noisy,
                                 "resolution": man["resolution"], "method": method,
                                 "family": man.get("family", "dataset"),
                                 "dataset": Path(data_dir).name})
    if out_rules is None:
        out_rules = Path(__file__).with_name("rules_default.json")
    save_rules(rules, out_rules)
    from modrob_drake.perception import rules as _rules
    _rules._default_rules_text.cache_clear()     # load_rules(None) sees the new file
    return rules
