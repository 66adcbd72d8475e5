"""A study's settings and constants (SPEC §6): what decides its numbers.

:class:`StudySettings` is part of each cell's identity (:meth:`StudySettings.key`);
the seed bases keep training, the table's re-scores and the cross-evaluation
on instances of their own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..formation import from_name
from ..gaits import preset_gait

__all__ = ["DEFAULT_FORMATIONS", "DEFAULT_TERRAINS", "TARGET_SPEED", "HOLDOUT_SEED_BASE",
           "CROSS_SEED_BASE", "MIN_SUCCESS", "START_XY", "StudySettings", "validate_settings"]

DEFAULT_FORMATIONS = ("caterpillar-6", "snake-8", "quadruped")
DEFAULT_TERRAINS = ("flat", "incline_10", "rough_small", "arc_hump_small",
                    "stairs_up_small", "stairs_up_large")
#: Target speed V of the score per formation kind: about 80 % of what the
#: preset gait reaches on flat ground (SPEC §5: "at most 80 % of its top speed").
TARGET_SPEED = {"caterpillar": 0.08, "snake": 0.15, "quadruped": 0.1}
#: Seeds of the held-out instances start here (training uses random_seed + 0..K-1).
HOLDOUT_SEED_BASE = 1000
#: Seeds of the cross-evaluation's instances start here: used neither during
#: optimisation nor for the table's re-scores, so the gait chosen for a group is
#: chosen on instances of its own.
CROSS_SEED_BASE = 2000
#: A cell "can cross" a terrain when at least this share of unseen instances succeed.
MIN_SUCCESS = 0.8
#: Where the formation's centre of mass starts (x, y) [m], on the course's flat run-in.
START_XY = (0.35, 0.0)


@dataclass
class StudySettings:
    """Everything that decides a study's numbers (part of each cell's identity)."""

    formations: tuple[str, ...] = DEFAULT_FORMATIONS
    terrains: tuple[str, ...] = DEFAULT_TERRAINS
    budget: int = 40
    instances: int = 3
    train_instances: int = 1
    optimizer: str = "cmaes"
    duration: float = 60.0
    seed: int = 0
    #: Held-out instances per (gait, terrain) pair of the cross-evaluation
    #: (None: ``instances``; 0: no cross-evaluation, the policy takes each
    #: cell's own gait). Not part of :meth:`key`: it decides the policy, not a cell.
    cross_instances: int | None = None
    #: Terrain whose optimised gait starts every other terrain's optimisation
    #: (None: all start from the formation's preset gait). Recorded per cell.
    warm_start: str | None = None
    #: Stop stuck / fallen / flipped rollouts of the optimisation early
    #: (:mod:`modrob_drake.early_stop`, scored as run to the end); the
    #: table's re-scores on held-out instances always run to the end (their
    #: success is measured, not predicted). Part of :meth:`key` (when on).
    early_stop: bool = True

    def key(self) -> dict:
        """The settings that decide a cell's numbers (a cell is reused only for the same key)."""
        return {"budget": self.budget, "instances": self.instances,
                "train_instances": self.train_instances, "optimizer": self.optimizer,
                "duration": self.duration, "seed": self.seed,
                # only when on: a study made before early termination (all rollouts
                # to the end) resumes with --no-early-stop
                **({"early_stop": True} if self.early_stop else {})}


def validate_settings(st: StudySettings) -> None:
    """``ValueError`` naming the option (``--budget`` ...) of the first bad setting."""
    from ..terrain import PRESETS

    if not st.formations:
        raise ValueError("--formations: give at least one formation")
    for f in st.formations:
        try:
            preset_gait(f)  # unknown formation → ValueError
        except ValueError as e:
            raise ValueError(f"--formations: {e}") from None
        if from_name(f).fixed_base:
            raise ValueError(f"--formations: {f!r} has a fixed base and cannot travel")
    if not st.terrains:
        raise ValueError("--terrains: give at least one terrain")
    for t in st.terrains:
        if t not in PRESETS:
            raise ValueError(f"--terrains: {t!r} is not one of {list(PRESETS)}")
    if st.budget < 1:
        raise ValueError(f"--budget must be >= 1; got {st.budget}")
    if st.instances < 1:
        raise ValueError(f"--instances must be >= 1; got {st.instances}")
    if st.train_instances < 1:
        raise ValueError(f"--train-instances must be >= 1; got {st.train_instances}")
    if st.warm_start is not None and st.warm_start not in st.terrains:
        raise ValueError(f"--warm-start: {st.warm_start!r} is not one of --terrains {list(st.terrains)}")
    if st.cross_instances is not None and st.cross_instances < 0:
        raise ValueError(f"--cross-instances must be >= 0; got {st.cross_instances}")
    if not (math.isfinite(st.duration) and st.duration > 0):
        raise ValueError(f"--duration must be positive; got {st.duration}")
