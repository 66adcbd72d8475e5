"""A study's settings and constants (SPEC §6): what decides its numbers.

:class:`StudySettings` is part of each cell's identity (:meth:`StudySettings.key`);
the seed bases keep training, the table's re-scores and the cross-evaluation
on instances of their own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from ..formation import from_name
from ..gaits import preset_gait

__all__ = ["DEFAULT_BUDGET", "DEFAULT_FORMATIONS", "DEFAULT_TERRAINS", "TARGET_SPEED",
           "HOLDOUT_SEED_BASE", "CROSS_SEED_BASE", "MIN_SUCCESS", "START_XY", "StudySettings",
           "expand_terrains", "space_for", "validate_settings"]

#: The formations of one robot (issue 14 §6): each is made of the same 9 modules, so
#: a choice between them is one a real robot can make (``caterpillar-6``, ``snake-8``
#: ... stay accepted).
DEFAULT_FORMATIONS = ("quadruped", "snake-9", "caterpillar-9")


def _all_ladder_levels() -> tuple[str, ...]:
    from ..terrain.ladders import LADDERS, ladder_levels

    return tuple(lv.preset for name in LADDERS for lv in ladder_levels(name))


#: Every level of every difficulty ladder (issue 14 §1, :mod:`modrob_drake.terrain.ladders`).
DEFAULT_TERRAINS = _all_ladder_levels()
#: Target speed V of the score per formation kind: about 80 % of what the
#: preset gait reaches on flat ground (SPEC §5: "at most 80 % of its top speed").
#: A full formation name overrides its kind: the preset sidewinding of ``snake-9``
#: reaches 0.06 m/s on flat ground in 20 s (0.07 in 40 s; ``out/flat_speed.py``),
#: where ``snake-8``'s reaches 0.18.
TARGET_SPEED = {"caterpillar": 0.08, "snake": 0.15, "quadruped": 0.1, "snake-9": 0.05}
#: Seeds of the held-out instances start here (training uses random_seed + 0..K-1).
HOLDOUT_SEED_BASE = 1000
#: Seeds of the cross-evaluation's instances start here: used neither during
#: optimisation nor for the table's re-scores, so the gait chosen for a group is
#: chosen on instances of its own.
CROSS_SEED_BASE = 2000
#: Seeds of the validation instances (``StudySettings.validation_instances``) start
#: here: neither training, nor the table's held-out, nor the cross-evaluation's.
VALIDATION_SEED_BASE = 3000


def course_seeds(base: int, st: "StudySettings", n: int) -> list[int]:
    """The seeds of ``n`` courses of one kind (``base``: :data:`HOLDOUT_SEED_BASE`,
    :data:`CROSS_SEED_BASE` or :data:`VALIDATION_SEED_BASE`) for a study of ``st.seed``."""
    return [base + st.seed * 100 + j for j in range(n)]


#: ``StudySettings.cross_scope`` values (:func:`~.cross.cross_evaluate`).
CROSS_SCOPES = ("all", "group", "chosen")
#: Evaluations per cell of the default study (5x the 40 of the first study, issue 14 §7).
DEFAULT_BUDGET = 200
#: A cell "can cross" a terrain when at least this share of unseen instances succeed.
MIN_SUCCESS = 0.8
#: Where the formation's centre of mass starts (x, y) [m], on the course's flat run-in.
START_XY = (0.35, 0.0)


@dataclass
class StudySettings:
    """Everything that decides a study's numbers (part of each cell's identity)."""

    formations: tuple[str, ...] = DEFAULT_FORMATIONS
    terrains: tuple[str, ...] = DEFAULT_TERRAINS
    budget: int = DEFAULT_BUDGET
    instances: int = 3
    train_instances: int = 1
    optimizer: str = "bipop"
    duration: float = 60.0
    seed: int = 0
    #: Held-out instances per (gait, terrain) pair of the cross-evaluation
    #: (None: ``instances``; 0: no cross-evaluation, the policy takes each
    #: cell's own gait). Not part of :meth:`key`: it decides the policy, not a cell.
    cross_instances: int | None = None
    #: Terrain whose optimised gait starts every other terrain's optimisation
    #: (None: all start from the formation's preset gait). Recorded per cell.
    #: With ``curriculum`` it starts only the presets and each ladder's easiest level.
    warm_start: str | None = None
    #: Curriculum along each ladder (issue 14 §4): a ladder level's optimisation
    #: starts from the best gait of the next easier level of the same ladder in
    #: ``terrains`` (same formation); cells run easiest first. Recorded per cell
    #: (``warm_start``).
    curriculum: bool = True
    #: Which gaits the cross-evaluation runs on which terrains: ``all`` (every gait of a
    #: formation on every terrain), ``group`` (only the gaits of
    #: :func:`~.cross.cross_candidates`, each on the terrains of its own group: over
    #: the default ladders at most 205 instead of 841 pairs per formation; a gait
    #: of another group is then never chosen) or ``chosen`` (the default: ``group``,
    #: then each (formation, group)'s chosen gait on every other terrain too, at
    #: most 5 gaits × the other groups' levels more; the default study's group-scoped
    #: policy put a slower (1;2) gait on the caterpillar-9 than its (1;3) gait, which
    #: it never ran there). Not part of :meth:`key`.
    cross_scope: str = "chosen"
    #: Stop stuck / fallen / flipped rollouts of the optimisation early
    #: (:mod:`modrob_drake.early_stop`, scored as run to the end); the
    #: table's re-scores on held-out instances always run to the end (their
    #: success is measured, not predicted). Part of :meth:`key` (when on).
    early_stop: bool = True
    #: The gait space searched (issue 14 §3; :data:`~modrob_drake.optimize.space.SPACES`),
    #: or ``auto``: per formation, :func:`space_for` (recorded per cell).
    space: str = "auto"
    #: ``full`` or ``halving`` (:mod:`modrob_drake.optimize.fidelity`: each batch on ⅓
    #: of the horizon and one instance first, the best ⅓ promoted to the full run).
    fidelity: str = "halving"
    #: The ladder stop: after this many consecutive levels of one ladder that a
    #: formation's optimised gait did not cross (held-out success < MIN_SUCCESS),
    #: its harder levels of that ladder are not optimised; each is measured with
    #: the gait of the last level optimised (:func:`~.cells.carry_cell`). 0: off
    #: (every level optimised). Part of :meth:`key` (when on).
    ladder_stop: int = 2
    #: CMA-ES's initial step (unit coordinates) for a cell that starts from another
    #: cell's gait (the curriculum's easier level or ``warm_start``); None: the
    #: optimiser's 0.25, as for a cell that starts from the preset gait. A start that
    #: already crosses the easier level is refined near it instead of sampled a quarter
    #: of each range away. Part of :meth:`key` (when set).
    warm_sigma0: float | None = None
    #: A cell that starts from another cell's gait (the curriculum's easier level or
    #: ``warm_start``) starts instead from the formation's preset gait where that one
    #: does better on the cell's own training courses (more of them crossed, then fewer
    #: invalid runs, then the lower mean Val; a tie keeps the other cell's gait;
    #: :func:`~.cells.choose_start`). The default study's caterpillar-9 on
    #: ``stairs_up@0.08`` started from the 6 cm gait (training Val 93.0, stuck at the
    #: first riser) while the preset gait crosses it (58.2): no search from the former
    #: found the latter. Part of :meth:`key` (when on): a study made before it resumes
    #: with ``--no-preset-start``.
    preset_start: bool = True
    #: After an optimised cell's search, its best gait and the gait the search started
    #: from (the preset, or the easier level's) both run on this many validation
    #: courses (seeds from :data:`VALIDATION_SEED_BASE`); the cell keeps the start gait
    #: where that does better there (more crossed, then fewer invalid, then the lower
    #: mean Val: :func:`~.cells.choose_start`'s rule). The default study's caterpillar-9
    #: on ``stairs_down@0.02`` kept a gait that flips on 1 of 3 held-out courses; its
    #: preset gait crosses 10 of 10 ``stairs_down@0.10`` courses. 0: off (the study
    #: reports the search's best, as studies made before this did). Part of
    #: :meth:`key` (when on).
    validation_instances: int = 3

    def key(self) -> dict:
        """The settings that decide a cell's numbers (a cell is reused only for the same key)."""
        return {"budget": self.budget, "instances": self.instances,
                "train_instances": self.train_instances, "optimizer": self.optimizer,
                "duration": self.duration, "seed": self.seed,
                # only when on / not the earlier fixed choice: a study made before
                # these settings existed (every rollout to the end, the 4-number
                # space, full fidelity) resumes with --no-early-stop --space default
                # --fidelity full
                **({"early_stop": True} if self.early_stop else {}),
                **({"space": self.space} if self.space != "default" else {}),
                **({"fidelity": self.fidelity} if self.fidelity != "full" else {}),
                **({"ladder_stop": self.ladder_stop} if self.ladder_stop else {}),
                **({"warm_sigma0": self.warm_sigma0} if self.warm_sigma0 is not None else {}),
                **({"preset_start": True} if self.preset_start else {}),
                **({"validation_instances": self.validation_instances}
                   if self.validation_instances else {})}

    def meta(self) -> dict:
        """The content of a study folder's ``study.json``: :meth:`key` and the cells'
        layout (formations, terrains, curriculum, warm start)."""
        return {"settings": self.key(), "formations": list(self.formations),
                "terrains": list(self.terrains), "curriculum": self.curriculum,
                "warm_start": self.warm_start}

    @classmethod
    def from_meta(cls, meta: dict) -> "StudySettings":
        """The settings of a study folder's ``study.json`` (:meth:`meta`):
        ``from_meta(st.meta()).key() == st.key()``.
        The cross-evaluation's ``cross_instances`` and ``cross_scope`` are not recorded
        there (they decide the policy, not a cell) and come back as the defaults.
        ``ValueError`` if ``meta`` lacks one of them."""
        try:
            k = meta["settings"]
            return cls(formations=tuple(meta["formations"]), terrains=tuple(meta["terrains"]),
                       budget=k["budget"], instances=k["instances"],
                       train_instances=k["train_instances"], optimizer=k["optimizer"],
                       duration=k["duration"], seed=k["seed"],
                       warm_start=meta.get("warm_start"),
                       curriculum=bool(meta.get("curriculum", True)),
                       early_stop=bool(k.get("early_stop", False)),
                       space=k.get("space", "default"), fidelity=k.get("fidelity", "full"),
                       ladder_stop=k.get("ladder_stop", 0), warm_sigma0=k.get("warm_sigma0"),
                       preset_start=bool(k.get("preset_start", False)),
                       validation_instances=k.get("validation_instances", 0))
        except (KeyError, TypeError, AttributeError) as e:
            raise ValueError(f"not a study's settings (study.json): missing or bad {e}"
                             ) from None

    def command_args(self) -> list[str]:
        """The ``modrob study`` options that make these settings (defaults left out).

        ``terrains`` is given as the expanded course list unless it is the
        default; ``--out``, ``--workers`` and the executor are not settings.
        Parsing the result with ``modrob study`` gives these settings back
        (tested), so a study's outputs can name the command that made them.
        """
        d = StudySettings()
        args: list[str] = []
        if tuple(self.formations) != d.formations:
            args += ["--formations", ",".join(self.formations)]
        if expand_terrains(self.terrains) != d.terrains:
            args += ["--terrains", ",".join(expand_terrains(self.terrains))]
        for name, flag in (("budget", "--budget"), ("instances", "--instances"),
                           ("cross_instances", "--cross-instances"),
                           ("cross_scope", "--cross-scope"), ("warm_start", "--warm-start"),
                           ("ladder_stop", "--ladder-stop"),
                           ("train_instances", "--train-instances"),
                           ("optimizer", "--optimizer"), ("space", "--space"),
                           ("fidelity", "--fidelity"), ("duration", "--duration"),
                           ("seed", "--seed"), ("warm_sigma0", "--warm-sigma0"),
                           ("validation_instances", "--validation-instances")):
            v = getattr(self, name)
            if v != getattr(d, name) and v is not None:
                args += [flag, repr(v) if isinstance(v, float) else str(v)]
        if not self.curriculum:
            args.append("--no-curriculum")
        if not self.early_stop:
            args.append("--no-early-stop")
        if not self.preset_start:
            args.append("--no-preset-start")
        return args


def space_for(formation: str, space: str = "auto") -> str:
    """The gait space a study cell of ``formation`` searches (issue 14 §3).

    ``auto``: ``shape`` for a chain (amplitude and offset as profiles along the
    body: head lift, arching, tail push in 10 numbers), ``per_joint`` for any
    other formation (the quadruped: each joint's amplitude and offset, Ijspeert
    ``[ν, R_1..R_n, X_1..X_n, ϕ]``); any other value is used as given.
    """
    if space != "auto":
        return space
    return "shape" if from_name(formation).is_chain() else "per_joint"


def expand_terrains(names) -> tuple[str, ...]:
    """``--terrains`` as course names: presets, ladder levels and whole ladders expanded.

    Each name is a preset (:data:`~modrob_drake.terrain.PRESETS`), a ladder
    level ``LADDER@LEVEL`` (canonical form: ``stairs_up@0.080`` reads
    ``stairs_up@0.08``), or a whole ladder: ``LADDER@all``, or the bare ladder
    name when no preset has that name (``stairs_up``, ``incline``, ``rough``,
    ``arc_hump``; ``stairs_down`` is the preset, its ladder is
    ``stairs_down@all``), which expands to the ladder's levels, easiest first.
    Duplicates are dropped (first kept). ``ValueError`` naming ``--terrains``.
    """
    from ..terrain import PRESETS
    from ..terrain.ladders import LADDERS, ladder_levels
    from ..terrain.presets import check_name

    out: list[str] = []
    for t in names:
        head, sep, tail = str(t).partition("@")
        if t not in PRESETS and ((not sep and head in LADDERS) or (sep and tail == "all")):
            if head not in LADDERS:
                raise ValueError(f"--terrains: {t!r}: no ladder {head!r} (ladders: "
                                 f"{list(LADDERS)})")
            out += [lv.preset for lv in ladder_levels(head)]
            continue
        try:
            out.append(check_name(t))
        except ValueError as e:
            raise ValueError(f"--terrains: {e}; a whole ladder is one of {list(LADDERS)} "
                             "or LADDER@all") from None
    return tuple(dict.fromkeys(out))


def validate_settings(st: StudySettings) -> StudySettings:
    """``ValueError`` naming the option (``--budget`` ...) of the first bad setting.

    Returns the settings with ``terrains`` expanded (:func:`expand_terrains`)
    and ``warm_start`` in canonical form: what the study runs.
    """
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
    terrains = expand_terrains(st.terrains)
    if st.budget < 1:
        raise ValueError(f"--budget must be >= 1; got {st.budget}")
    if st.instances < 1:
        raise ValueError(f"--instances must be >= 1; got {st.instances}")
    if st.train_instances < 1:
        raise ValueError(f"--train-instances must be >= 1; got {st.train_instances}")
    if st.warm_sigma0 is not None:
        from ..optimize.optimizers import check_sigma0

        check_sigma0(st.warm_sigma0, "--warm-sigma0")
    warm = st.warm_start
    if warm is not None:
        try:
            warm = expand_terrains([warm])
        except ValueError:
            warm = ()
        if len(warm) != 1 or warm[0] not in terrains:
            raise ValueError(f"--warm-start: {st.warm_start!r} is not one of --terrains "
                             f"{list(terrains)}")
        warm = warm[0]
    if st.cross_scope not in CROSS_SCOPES:
        raise ValueError(f"--cross-scope must be one of {list(CROSS_SCOPES)}; "
                         f"got {st.cross_scope!r}")
    from ..optimize import OptimizeSettings
    from ..optimize.fidelity import check_fidelity
    from ..optimize.optimizers import OPTIMIZERS
    from ..optimize.space import SPACES

    if st.optimizer not in OPTIMIZERS:
        raise ValueError(f"--optimizer must be one of {list(OPTIMIZERS)}; got {st.optimizer!r}")
    try:  # the optimiser's own check, before any cell runs (cells use its default rungs)
        rungs = {f.name: f.default for f in fields(OptimizeSettings)}
        check_fidelity(st.fidelity, rungs["low_fraction"], rungs["promote"], st.optimizer)
    except ValueError as e:
        raise ValueError(f"--fidelity {st.fidelity}: {e}") from None
    if st.space != "auto" and st.space not in SPACES:
        raise ValueError(f"--space must be 'auto' or one of {list(SPACES)}; got {st.space!r}")
    for f in st.formations:
        if space_for(f, st.space) == "shape" and not from_name(f).is_chain():
            raise ValueError(f"--space shape needs chain formations; {f!r} is not one "
                             "(--space auto: shape for chains, per_joint otherwise)")
    if isinstance(st.ladder_stop, bool) or not isinstance(st.ladder_stop, int) \
            or st.ladder_stop < 0:
        raise ValueError(f"--ladder-stop must be an integer >= 0; got {st.ladder_stop!r}")
    if not isinstance(st.preset_start, bool):
        raise ValueError(f"preset_start must be True or False; got {st.preset_start!r}")
    if isinstance(st.validation_instances, bool) or not isinstance(
            st.validation_instances, int) or st.validation_instances < 0:
        raise ValueError(f"--validation-instances must be an integer >= 0; got "
                         f"{st.validation_instances!r}")
    if st.cross_instances is not None and st.cross_instances < 0:
        raise ValueError(f"--cross-instances must be >= 0; got {st.cross_instances}")
    if not (math.isfinite(st.duration) and st.duration > 0):
        raise ValueError(f"--duration must be positive; got {st.duration}")
    return replace(st, terrains=terrains, warm_start=warm)
