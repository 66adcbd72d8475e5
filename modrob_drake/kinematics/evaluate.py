"""Table 3 re-measured: random joint tuples → FK → learned IK → compare (SPEC §3).

The report's test (Table 3): 1000 random joint tuples, their FK positions
given to the network, the predicted angles compared with the drawn ones
(angle MAE) and — the honest figure where IK has several solutions — the
end-point error of FK(predicted angles). We add the refined answer
(LM from the network's start, :func:`~modrob_drake.kinematics.refine.refine_ik`),
and — since a network trained on canonical targets
(:mod:`~modrob_drake.kinematics.branches`) answers the canonical branch,
not necessarily the drawn tuple's — the angle MAE against the canonical
solution of each test target as well.
"""

from __future__ import annotations

import math
import numbers
import os
import time

import numpy as np

from modrob_drake.formation import Formation

from .branches import canonical_solutions
from .fk import as_formation
from .solve import LearnedIkModel

__all__ = ["EVAL_STREAM", "evaluate_ik", "evaluation_tuples"]

#: Extra entropy word of the test-tuple stream: ``default_rng([seed, EVAL_STREAM])``
#: never repeats the training tuples drawn with ``default_rng(seed)``.
EVAL_STREAM = 0x7E57


def evaluation_tuples(formation: Formation | str, count: int, seed: int) -> np.ndarray:
    """Test joint tuples (count, n), uniform in the limits, from the stream ``[seed, EVAL_STREAM]``."""
    f = as_formation(formation)
    rng = np.random.default_rng([int(seed), EVAL_STREAM])
    lim = f.module.joint_limit
    return rng.uniform(-lim, lim, size=(int(count), f.num_joints))


def evaluate_ik(formation_name: Formation | str, model_path: str | os.PathLike, *,
                tuples: int = 1000, seed: int = 0, max_iters: int = 100) -> dict:
    """Table 3 of the report for one formation (SPEC §3), raw network and refined.

    Args:
        formation_name: chain preset or Formation the model was trained for.
        model_path: weights file from ``train_ik`` (checked against it).
        tuples: number of random test tuples (report: 1000).
        seed: seed of the test tuples (a stream distinct from training's).
        max_iters: LM iterations at most for the refined answer.

    Returns a dict: ``formation``, ``tuples``, ``targets`` (the model's
    training targets, ``"drawn"`` or ``"canonical"``), ``angle_mae_deg``
    (network vs drawn angles, mean over tuples and joints — the report's
    figure), ``canonical_angle_mae_deg`` (network vs the canonical IK
    solution of each test target; equal to the former where IK is unique),
    ``position_mae_m`` /
    ``position_max_m`` (end-point error of the network's angles),
    ``refined_angle_mae_deg``, ``refined_position_mae_m`` /
    ``refined_position_max_m``, ``refined_success_rate`` (fraction with
    error ≤ 1e-6 m), ``refined_mean_iterations``, ``time_per_target_ms`` =
    ``{"raw": …, "refined": …, "refined_single": …}`` (``raw``, ``refined``:
    one batch of all targets, wall time per target, best of three runs;
    refined includes the network; ``refined_single``: one ``solve(p,
    refine=True)`` call per target — the control-loop case — over the first
    ≤ 200 targets, best of three), and the training figures stored in the
    file (``training``: targets, chosen epochs, training MAE, training time).
    """
    f = as_formation(formation_name)
    if isinstance(tuples, bool) or not isinstance(tuples, numbers.Integral) or tuples < 1:
        raise ValueError(f"tuples must be an integer >= 1; got {tuples!r}")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0; got {seed!r}")
    ik = LearnedIkModel.load(model_path, f)
    q_true = evaluation_tuples(f, tuples, seed)
    p = ik.chain.end_point(q_true)
    ik.solve(p[:2], refine=True)  # warm-up (first calls)

    t_raw = t_ref = t_single = math.inf
    singles = p[:200]
    for _ in range(3):  # best of three: the figures are the code's, not the machine's load
        t0 = time.perf_counter()
        raw = ik.solve(p, refine=False)
        t_raw = min(t_raw, time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref = ik.solve(p, refine=True, max_iters=max_iters)
        t_ref = min(t_ref, time.perf_counter() - t0)
        t0 = time.perf_counter()
        for pt in singles:
            ik.solve(pt, refine=True, max_iters=max_iters)
        t_single = min(t_single, time.perf_counter() - t0)
    q_canon = canonical_solutions(f, p, q_true)
    train = ik.training
    return {
        "formation": f.name,
        "tuples": int(tuples),
        "targets": train.get("targets", "drawn"),
        "angle_mae_deg": float(np.degrees(np.abs(raw.q - q_true)).mean()),
        "canonical_angle_mae_deg": float(np.degrees(np.abs(raw.q - q_canon)).mean()),
        "position_mae_m": float(raw.position_error.mean()),
        "position_max_m": float(raw.position_error.max()),
        "refined_angle_mae_deg": float(np.degrees(np.abs(ref.q - q_true)).mean()),
        "refined_position_mae_m": float(ref.position_error.mean()),
        "refined_position_max_m": float(ref.position_error.max()),
        "refined_success_rate": float(ref.converged.mean()),
        "refined_mean_iterations": float(ref.iterations.mean()),
        "time_per_target_ms": {"raw": 1e3 * t_raw / tuples, "refined": 1e3 * t_ref / tuples,
                               "refined_single": 1e3 * t_single / len(singles)},
        "training": {k: train.get(k, "drawn" if k == "targets" else None)
                     for k in ("targets", "num_samples", "tuples_drawn", "chosen_epochs",
                               "training_mae_deg", "training_time_s", "torch_threads")},
    }
