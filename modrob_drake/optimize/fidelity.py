"""Multi-fidelity evaluation by successive halving over each batch (issue 14 §4, "Multi-fidelity").

With ``fidelity="halving"`` (:class:`~modrob_drake.optimize.run.OptimizeSettings`)
every batch the optimiser asks for (a CMA-ES generation, a GA generation) is
evaluated in two rungs, as in successive halving (Jamieson & Talwalkar 2016;
Hyperband's inner loop, Li et al. 2018) with one halving step:

1. **low rung**: every candidate on a short horizon, ``low_fraction`` of the
   rollout duration (default ⅓), on the first training instance only;
2. **full rung**: the best ``ceil(promote · m)`` of the m candidates by their
   low-rung value (at least one; ties go to the earlier candidate) are promoted
   and evaluated as without halving: the full duration, all K training
   instances.

One scale for the optimiser (:func:`rung_values`): a promoted candidate gets
its full-fidelity objective. A candidate not promoted gets
``F_top + (f_low − f_cut)``, moved up by one ulp, where ``F_top`` is the worst
full-fidelity objective of its batch and ``f_cut`` the worst low-rung value
that was promoted. So within a batch every promoted candidate ranks above
every other one (their full values are the only full-horizon evidence), the
others keep their low-rung order and gaps, and no value handed back is below
the best full-fidelity value ever measured: the best of a run
(``OptimizerTrace.best_index``) is always a full-fidelity evaluation. CMA-ES
only uses the ranks within a generation, so it sees exactly "promoted first,
by full value; then the rest, by low value". The GA (differential evolution)
compares a trial with its parent's value from an earlier generation: a trial
that was not promoted replaces its parent only if it is below that value,
i.e. below the worst promoted trial of its own batch.

Powell evaluates batches of one, where halving would promote everything, so
halving requires a population optimiser
(:data:`~modrob_drake.optimize.optimizers.POPULATION_OPTIMIZERS`).

Journal (halving runs only; the header's ``config`` holds ``"fidelity"``):
each entry adds ``"fidelity"`` ("full": promoted, or "low"), ``"measured"``
(its objective at that fidelity; ``"objective"`` is the value the optimiser
got, equal to it for "full"), ``"batch"`` (index of its batch's first entry)
and, when promoted, ``"low"``: its low-rung ``objective``, ``status`` and
``figures``. ``status`` and ``figures`` are those of its fidelity.

Budget: the budget still counts **evaluations** — candidates the optimiser
proposed (journal entries), whatever rungs they reached. What they cost is
reported separately in simulated seconds (:func:`simulated_seconds`; a low-rung
candidate costs about ``low_fraction / K`` of a full one).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Iterable, Mapping

import numpy as np

from .evaluation import EvalConfig

__all__ = ["FIDELITIES", "check_fidelity", "low_config", "promoted", "rung_values",
           "simulated_seconds"]

#: Fidelity modes: every candidate at full fidelity, or successive halving.
FIDELITIES = ("full", "halving")


def check_fidelity(fidelity: str, low_fraction: float, promote: float, optimizer: str) -> None:
    """Raise ``ValueError`` naming the option for bad multi-fidelity settings."""
    from .optimizers import POPULATION_OPTIMIZERS

    if fidelity not in FIDELITIES:
        raise ValueError(f"fidelity must be one of {', '.join(FIDELITIES)}; got {fidelity!r}")
    for name, v in (("low_fraction", low_fraction), ("promote", promote)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or not 0 < v < 1:
            raise ValueError(f"{name} must be a number in (0, 1); got {v!r}")
    if fidelity == "halving" and optimizer not in POPULATION_OPTIMIZERS:
        raise ValueError(f"fidelity 'halving' needs a population optimiser "
                         f"({', '.join(POPULATION_OPTIMIZERS)}); {optimizer!r} evaluates "
                         "one point at a time")


def low_config(config: EvalConfig, low_fraction: float) -> EvalConfig:
    """The low rung's :class:`EvalConfig`: ``low_fraction`` of the duration, the first seed.

    Everything else (objective, stuck rule, validity, an explicit penalty) is
    the full rung's; the default penalty follows the shorter duration
    (:func:`~modrob_drake.optimize.evaluation.penalty_value`).
    """
    return dataclasses.replace(config, duration=float(config.duration) * float(low_fraction),
                               seeds=tuple(config.seeds[:1]))


def promoted(f_low, promote: float) -> np.ndarray:
    """Indices (ascending) of the ``max(1, ceil(promote · m))`` best low-rung values.

    Ties are broken by position (a stable sort), so the choice is deterministic.
    """
    f_low = np.asarray(f_low, dtype=float).reshape(-1)
    k = max(1, math.ceil(promote * len(f_low) - 1e-12))
    return np.sort(np.argsort(f_low, kind="stable")[:k])


def rung_values(f_low, promoted_idx, f_full) -> np.ndarray:
    """The values handed to the optimiser for one batch (module docstring, "One scale").

    Args:
        f_low: (m,) low-rung objectives of the batch.
        promoted_idx: indices of the promoted candidates (:func:`promoted`).
        f_full: their full-fidelity objectives, in the order of ``promoted_idx``.
    """
    f_low = np.asarray(f_low, dtype=float).reshape(-1)
    idx = np.asarray(promoted_idx, dtype=int).reshape(-1)
    f_full = np.asarray(f_full, dtype=float).reshape(-1)
    if idx.size < 1 or f_full.shape != idx.shape:
        raise ValueError("rung_values needs at least one promoted candidate and one full "
                         "value per promoted candidate")
    out = np.empty_like(f_low)
    out[idx] = f_full
    top, cut = float(np.max(f_full)), float(np.max(f_low[idx]))
    rest = np.setdiff1d(np.arange(f_low.size), idx)
    out[rest] = np.nextafter(top + (f_low[rest] - cut), math.inf)
    return out


def simulated_seconds(entries: Iterable[Mapping]) -> float:
    """Simulated seconds spent on journal ``entries`` (both rungs), from each instance's
    ``sim_s`` (a rollout stops early at the route's end; an invalid gait
    simulates nothing)."""
    total = 0.0
    for e in entries:
        for figures in (e.get("figures"), (e.get("low") or {}).get("figures")):
            for row in (figures or {}).get("instances", ()):
                total += float(row.get("sim_s") or 0.0)
    return total
