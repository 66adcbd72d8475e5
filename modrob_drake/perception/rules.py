"""Decision rules of the surface classifier and their calibration (SPEC §2 stage 3).

The rules (ours; SPEC §2 stage 3 leaves them to us) read the features of
:mod:`.features`:

- **variable** slope if the tangent angle of the quadratic trend changes by
  at least ``variable_min_tangent_change_deg`` across the patch *and* the
  trend explains at least ``variable_min_trend_r2`` of the cell-mean
  variance *and* the points do not lie on separated horizontal levels;
- otherwise **horizontal** if the plane's slope is ≤ ``horizontal_max_deg``,
  else **inclined** (stairs included, as the ground truth has it);
- height: ``height_m`` (:func:`_effective_height`); **flat** if <
  ``small_min_m``, **small** if < ``significant_min_m``, else
  **significant**.

The thresholds live in ``rules_default.json`` and are re-fitted on a
calibration set by :func:`calibrate_rules` (never on an evaluation set).
"""

from __future__ import annotations

import copy
import functools
import json
import math
import os
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from modrob_drake._io import atomic_write_json

__all__ = ["SLOPE_TYPES", "HEIGHT_TYPES", "RULES_VERSION", "METHODS", "group_of", "load_rules",
           "save_rules", "classify", "calibrate_rules"]

SLOPE_TYPES = ("horizontal", "inclined", "variable")
HEIGHT_TYPES = ("flat", "small", "significant")
MIN_POINTS = 50
RULES_VERSION = 1
#: Plane-fit methods of :func:`~.surface.estimate_surface`: "robust" (support
#: plane by consensus, :func:`~.plane.fit_support_plane`) and "baseline"
#: (the report's eq. 4–9 as they stand: the L1 plane of all points).
METHODS = ("robust", "baseline")
#: Fewer finite points than this is a ValueError, never a class.
MIN_POINTS = 50

_THRESHOLD_KEYS = ("horizontal_max_deg", "variable_min_tangent_change_deg",
                   "variable_min_trend_r2", "small_min_m", "significant_min_m")
_PARAM_DEFAULTS = {
    "max_points": 8192,
    "cell_target_points": 16,
    "cell_min_m": 0.01,
    "cell_max_m": 0.08,
    "cell_min_per_axis": 6,
    "cell_min_points": 3,
    "cell_trim_min_m": 0.05,
    "cell_aspect": 3.0,
    "cell_aspect_min_slope_deg": 1.0,
    "amplitude_percentile": 1.0,
    "profile_strip_halfwidth": 0.5,
    "level_halfwidth_m": 0.005,
    "level_min_gap_m": 0.015,
    "level_min_fraction": 0.03,
    "level_max_gap_fraction": 0.01,
    "level_min_cover": 0.8,
    "l1_rel_tol": 1e-4,
    "support_tau_min_m": 0.003,
    "support_tau_sigmas": 3.0,
    "support_min_fraction": 0.5,
    "support_max_trend_r2": 0.7,
    "support_max_profile_r2": 0.65,
    "support_hypotheses": 128,
    "support_confidence": 0.99,
    "support_l1_steps": 3,
    "camera_height_m": 0.25,
    "noise_sigma_scale": 1.0,
}


def group_of(slope_type: str, height_type: str) -> tuple[int, int]:
    """(U, V) classification group of SPEC §2 / §4 for a pair of classes."""
    if slope_type not in SLOPE_TYPES:
        raise ValueError(f"slope_type: {slope_type!r} is not one of {SLOPE_TYPES}")
    if height_type not in HEIGHT_TYPES:
        raise ValueError(f"height_type: {height_type!r} is not one of {HEIGHT_TYPES}")
    return (2 if slope_type == "variable" else 1, HEIGHT_TYPES.index(height_type) + 1)


# --------------------------------------------------------------------------
# rules
# --------------------------------------------------------------------------

def _validate_rules(rules: Mapping[str, Any]) -> dict:
    if not isinstance(rules, Mapping):
        raise ValueError(f"rules: expected a dict or a path, got {type(rules).__name__}")
    if rules.get("version") != RULES_VERSION:
        raise ValueError(f"rules.version: {rules.get('version')!r}, this code reads version "
                         f"{RULES_VERSION}")
    out = copy.deepcopy(dict(rules))
    for key in _THRESHOLD_KEYS:
        if key not in out:
            raise ValueError(f"rules.{key}: missing")
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"rules.{key}: {v!r} is not a finite number")
        out[key] = float(v)
    ranges = {"horizontal_max_deg": (0.0, 90.0), "variable_min_tangent_change_deg": (0.0, 180.0),
              "variable_min_trend_r2": (0.0, 1.0), "small_min_m": (0.0, 10.0),
              "significant_min_m": (0.0, 10.0)}
    for key, (lo, hi) in ranges.items():
        if not lo <= out[key] <= hi:
            raise ValueError(f"rules.{key}: {out[key]!r} is outside [{lo}, {hi}]")
    if not out["small_min_m"] < out["significant_min_m"]:
        raise ValueError(f"rules.small_min_m, rules.significant_min_m: "
                         f"({out['small_min_m']}, {out['significant_min_m']}) must be increasing")
    params = dict(_PARAM_DEFAULTS)
    params.update(out.get("feature_params", {}) or {})
    for key, v in params.items():
        if key not in _PARAM_DEFAULTS:
            raise ValueError(f"rules.feature_params.{key}: unknown parameter "
                             f"(known: {sorted(_PARAM_DEFAULTS)})")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"rules.feature_params.{key}: {v!r} must be a positive number")
    if params["max_points"] < MIN_POINTS:
        raise ValueError(f"rules.feature_params.max_points: {params['max_points']} must be "
                         f"≥ {MIN_POINTS}")
    if params["cell_min_m"] > params["cell_max_m"]:
        raise ValueError("rules.feature_params.cell_min_m: must be ≤ cell_max_m")
    if params["support_confidence"] > 1:
        raise ValueError("rules.feature_params.support_confidence: must be ≤ 1")
    if params["amplitude_percentile"] >= 50:
        raise ValueError("rules.feature_params.amplitude_percentile: must be < 50")
    out["feature_params"] = params
    return out


@functools.lru_cache(maxsize=1)
def _default_rules_text() -> str:
    return resources.files("modrob_drake.perception").joinpath(
        "rules_default.json").read_text(encoding="utf-8")


def load_rules(rules: Mapping[str, Any] | str | os.PathLike | None = None) -> dict:
    """Return a validated rules dict.

    ``None`` loads the package's ``rules_default.json`` (via
    ``importlib.resources``); a dict is validated and copied; a path is read
    as JSON. Missing ``feature_params`` entries take their defaults.
    """
    if rules is None:
        return _validate_rules(json.loads(_default_rules_text()))
    if isinstance(rules, (str, os.PathLike)):
        path = Path(rules)
        if not path.is_file():
            raise ValueError(f"rules: file {str(path)!r} does not exist")
        return _validate_rules(json.loads(path.read_text(encoding="utf-8")))
    return _validate_rules(rules)


@functools.lru_cache(maxsize=1)
def _validated_default(text: str) -> dict:
    return _validate_rules(json.loads(text))


#: (source mapping, a deep copy of it, its validated rules) of the last
#: :func:`_rules_for_reading` call with a mapping.
_READ_CACHE: list = [None, None, None]


def _rules_for_reading(rules: Mapping[str, Any] | str | os.PathLike | None) -> dict:
    """:func:`load_rules` for a caller that only reads the result
    (:func:`~.surface.estimate_surface`, once per frame): the package
    defaults are validated once per ``rules_default.json`` text, and a
    mapping passed again unchanged (the same object, equal to the copy kept
    of it) returns the rules validated the last time. The result is shared:
    never modify it (:func:`load_rules` returns a private copy)."""
    if rules is None:
        return _validated_default(_default_rules_text())
    if isinstance(rules, Mapping):
        src, snapshot, validated = _READ_CACHE
        if src is rules and snapshot == rules:
            return validated
        validated = _validate_rules(rules)
        _READ_CACHE[:] = [rules, copy.deepcopy(dict(rules)), validated]
        return validated
    return load_rules(rules)


def save_rules(rules: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """Validate ``rules`` and write them as JSON, whole (temporary file + replace)."""
    return atomic_write_json(path, _validate_rules(rules))


# --------------------------------------------------------------------------

_REQUIRED = ("slope_deg", "tangent_change_deg", "trend_r2", "height_m")


def _effective_height(features: Mapping[str, float], variable: bool) -> float:
    """The height the height rules read: ``height_m``; for a surface classed
    variable-slope, max(``trend_range_m``, ``step_amplitude_m``,
    ``level_step_m``) when ``trend_range_m`` is given — the vertical range of
    the smooth fit is an arc's rise a − Cut (SPEC §2) even when only its
    near flank is visible, where the quadratic's sagitta is a fraction of it."""
    if variable and "trend_range_m" in features:
        return max(float(features["trend_range_m"]), float(features.get("step_amplitude_m", 0.0)),
                   float(features.get("level_step_m", 0.0)))
    return float(features["height_m"])


def classify(features: Mapping[str, float], rules: Any = None) -> tuple[str, str]:
    """(slope_type, height_type) from :func:`surface_features` and a rules dict
    (SPEC §2 stage 3; the rules are stated in this module's docstring)."""
    return _classify(features, _rules_for_reading(rules))


def _classify_slope(features: Mapping[str, float], r: Mapping[str, Any]) -> str:
    if (features["tangent_change_deg"] >= r["variable_min_tangent_change_deg"]
            and features["trend_r2"] >= r["variable_min_trend_r2"]
            and not float(features.get("level_step_m", 0.0)) > 0.0):
        return "variable"
    if features["slope_deg"] <= r["horizontal_max_deg"]:
        return "horizontal"
    return "inclined"


def _classify(features: Mapping[str, float], r: dict) -> tuple[str, str]:
    for key in _REQUIRED:
        v = features.get(key) if isinstance(features, Mapping) else None
        if v is None or not math.isfinite(float(v)):
            raise ValueError(f"features.{key}: {v!r} must be a finite number")
    slope = _classify_slope(features, r)
    hgt = _effective_height(features, slope == "variable")
    if hgt < r["small_min_m"]:
        height = "flat"
    elif hgt < r["significant_min_m"]:
        height = "small"
    else:
        height = "significant"
    return slope, height


# --------------------------------------------------------------------------

def _best_threshold(values: np.ndarray, positive: np.ndarray) -> float | None:
    """Threshold t maximising the accuracy of "value ≥ t ⇒ positive"; among
    equally accurate cuts the one in the widest gap between consecutive
    distinct values (max margin), placed at the gap's midpoint. None when
    one class is missing."""
    if positive.all() or not positive.any():
        return None
    order = np.argsort(values, kind="stable")
    v, y = values[order], positive[order]
    n = len(v)
    # cut i: predicted positive = sorted indices ≥ i, allowed where v[i-1] < v[i]
    neg_before = np.concatenate(([0], np.cumsum(~y)))       # negatives in [0, i)
    pos_after = np.concatenate((np.cumsum(y[::-1])[::-1], [0]))  # positives in [i, n)
    correct = neg_before + pos_after
    cuts = np.concatenate(([0], np.nonzero(np.diff(v) > 0)[0] + 1, [n]))
    acc = correct[cuts]
    best = cuts[acc == acc.max()]
    span = float(v[-1] - v[0]) or 1.0
    gaps = np.array([(v[i] - v[i - 1]) if 0 < i < n else span for i in best])
    i = int(best[int(np.argmax(gaps))])
    if i == 0:
        return float(v[0] - 0.5 * span)
    if i == n:
        return float(v[-1] + 0.5 * span)
    return float(0.5 * (v[i - 1] + v[i]))


def _best_threshold_pair(a: np.ndarray, b: np.ndarray, positive: np.ndarray
                         ) -> tuple[float, float] | None:
    """Thresholds (t_a, t_b) maximising the accuracy of "a ≥ t_a and b ≥ t_b
    ⇒ positive" by an exhaustive search over t_a (every cut between distinct
    values of a, and below them all), with t_b the best cut of b among the
    samples above t_a (:func:`_best_threshold`). Among equally accurate t_a
    the middle one of the best (a plateau's centre: a margin on both sides).
    None when one class is missing."""
    if positive.all() or not positive.any():
        return None
    va = np.unique(a)
    span = float(va[-1] - va[0]) or 1.0
    cuts = np.concatenate(([va[0] - 0.5 * span], 0.5 * (va[1:] + va[:-1])))
    best_acc, found = -1, []
    n_neg = int(np.sum(~positive))
    for ta in cuts:
        sel = a >= ta
        tb = _best_threshold(b[sel], positive[sel]) if sel.any() else None
        if tb is None:           # one class only above t_a: b cannot help, take all
            tb = float(b.min()) - 1.0 if positive[sel].all() else float(b.max()) + 1.0
        pred = sel & (b >= tb)
        acc = int(np.sum(pred & positive)) + n_neg - int(np.sum(pred & ~positive))
        if acc > best_acc:
            best_acc, found = acc, [(float(ta), float(tb))]
        elif acc == best_acc:
            found.append((float(ta), float(tb)))
    return found[len(found) // 2]


def calibrate_rules(features_list: Sequence[Mapping[str, float]],
                    labels: Iterable[tuple[str, str]], *, base_rules: Any = None,
                    rounds: int = 2) -> dict:
    """Fit the thresholds of :func:`classify` on a calibration set (SPEC §2:
    never on the evaluation set).

    ``features_list``: feature dicts from :func:`surface_features` (computed
    with the same ``feature_params`` as ``base_rules``); ``labels``: the
    ground-truth (slope_type, height_type) pairs. Each threshold is the
    accuracy-maximising cut of one feature, max-margin among ties
    (:func:`_best_threshold`):

    - variable vs constant slope: ``variable_min_tangent_change_deg`` on
      tangent_change_deg over all samples; then, ``rounds`` times
      (coordinate ascent), ``variable_min_trend_r2`` on trend_r2 among the
      samples above the tangent threshold and the tangent threshold again
      among those above the trend_r2 threshold;
    - ``horizontal_max_deg`` on slope_deg among the true constant-slope samples;
    - ``small_min_m`` on height_m (flat vs small ∪ significant), then
      ``significant_min_m`` among the true non-flat samples (small vs
      significant), kept above small_min_m.

    A threshold whose two classes are not both present keeps its value from
    ``base_rules``. Returns a new validated rules dict (version 1) with a
    ``calibration`` entry: number of samples and the accuracies on them.
    """
    rules = load_rules(base_rules)
    rules.pop("calibration", None)
    labels = list(labels)
    if len(labels) != len(features_list) or not labels:
        raise ValueError(f"features_list, labels: lengths {len(features_list)} and "
                         f"{len(labels)} must be equal and > 0")
    for i, (sl, he) in enumerate(labels):
        group_of(sl, he)  # validates
    F = {k: np.array([float(f[k]) for f in features_list]) for k in _REQUIRED}
    for k, arr in F.items():
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"features_list[*].{k}: contains non-finite values")
    true_sl = np.array([sl for sl, _ in labels])
    true_he = np.array([he for _, he in labels])
    is_var = true_sl == "variable"
    # Surfaces with separated height levels are never "variable" (see _classify):
    # the variable-slope thresholds are fitted on the others.
    cand = np.array([not float(f.get("level_step_m", 0.0)) > 0.0 for f in features_list])
    pair = _best_threshold_pair(F["tangent_change_deg"][cand], F["trend_r2"][cand],
                                is_var[cand]) if cand.any() else None
    if pair is not None:
        rules["variable_min_tangent_change_deg"] = float(np.clip(pair[0], 0.0, 180.0))
        rules["variable_min_trend_r2"] = float(np.clip(pair[1], 0.0, 1.0))
    const = ~is_var
    th = _best_threshold(F["slope_deg"][const], true_sl[const] == "inclined") if const.any() else None
    if th is not None:
        rules["horizontal_max_deg"] = float(np.clip(th, 0.0, 90.0))
    # Heights as the rules read them, given the fitted slope rules.
    hgt = np.array([_effective_height(f, _classify_slope(f, rules) == "variable")
                    for f in features_list])
    th = _best_threshold(hgt, true_he != "flat")
    if th is not None:
        rules["small_min_m"] = float(max(th, 0.0))
    nf = true_he != "flat"
    th = _best_threshold(hgt[nf], true_he[nf] == "significant") if nf.any() else None
    if th is not None:
        rules["significant_min_m"] = float(th)
    if rules["significant_min_m"] <= rules["small_min_m"]:
        rules["significant_min_m"] = rules["small_min_m"] + 1e-4
    rules = _validate_rules(rules)
    pred = [_classify(f, rules) for f in features_list]
    rules["calibration"] = {
        "n_samples": len(labels),
        "slope_accuracy": float(np.mean([p[0] == t for p, t in zip(pred, true_sl)])),
        "height_accuracy": float(np.mean([p[1] == t for p, t in zip(pred, true_he)])),
    }
    return rules
