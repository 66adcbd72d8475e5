"""IK training samples: random joint tuples → FK → (position, angles) (SPEC §3, report Fig. 5).

* joint tuples are drawn uniformly within the joint limits
  (``±module.joint_limit``) from a seeded ``numpy.random.Generator``;
* one FK pass of the *parent* formation gives a sample of the parent and of
  every child formation (its first ``k`` modules, ``Formation.children()``):
  the child's working point is the parent's intermediate frame
  ``m<k-1>_end`` and its joint tuple the first ``k`` modules' angles — the
  report's key trick;
* de-duplication (SPEC §3): coordinates rounded to 0.01 m (two decimals);
  of the samples whose rounded coordinates repeat only the first is kept.
  With 0.1 m modules this leaves few samples of the 1- and 2-module chains
  (their working points lie on a curve / a surface): that is the report's
  rule, kept as the default; ``dedup_decimals=None`` turns it off;
* training targets (``targets``): ``"drawn"`` — the report's: the drawn
  tuple itself; ``"canonical"`` — the canonical IK solution of the same
  working point (:func:`~modrob_drake.kinematics.branches.canonical_solutions`),
  which makes ``p → q`` single-valued where IK has several solutions (the
  3-module elbow); computed after de-duplication, per formation;
* sample files are ``.npz`` (no pickles) written whole, with the formation
  name, joint names, limits, seed and FK method; :func:`load_samples`
  validates them.
"""

from __future__ import annotations

import dataclasses
import numbers
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from modrob_drake._io import atomic_path
from modrob_drake.formation import Formation

from .branches import TARGETS, canonical_solutions
from .fk import FK_METHODS, as_formation, chain_fk, check_joint_batch

__all__ = ["IkSamples", "deduplicate", "generate_samples", "load_samples", "make_samples",
           "sample_joint_tuples", "samples_from_parent", "save_samples"]

#: Report's rounding for de-duplication: two decimals of a metre (SPEC §3).
DEDUP_DECIMALS = 2
_FORMAT = "modrob_drake.ik_samples/1"


def _check_int(name: str, value, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo \
            or (hi is not None and value > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{name} must be an integer {rng}; got {value!r}")
    return int(value)


def _check_seed(seed) -> int:
    return _check_int("seed", seed, 0)


def _check_decimals(decimals) -> int | None:
    if decimals is None:
        return None
    return _check_int("dedup_decimals", decimals, 0, 12)


@dataclass(frozen=True)
class IkSamples:
    """Samples ``(p_i, q_i)`` of one chain formation (SPEC §3).

    Attributes:
        formation: formation name (``manipulator-3``).
        joint_names: joint names in actuator order (columns of ``q``).
        lower, upper: joint limits (n,) [rad].
        seed: seed of the joint-tuple generator.
        fk_method: ``"dh"`` or ``"drake"``.
        parent: name of the formation whose FK produced the samples (itself
            or its parent).
        tuples_drawn: number of joint tuples drawn (before de-duplication).
        dedup_decimals: rounding used for de-duplication, ``None`` if off.
        q: joint angles (N, n) [rad] — the drawn tuples, or their canonical
            solutions (``targets``).
        p: working point (N, 3) in the base module frame ``m0`` [m].
        targets: ``"drawn"`` (report §3) or ``"canonical"`` (see
            :mod:`~modrob_drake.kinematics.branches`).
    """

    formation: str
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    seed: int
    fk_method: str
    parent: str
    tuples_drawn: int
    dedup_decimals: int | None
    q: np.ndarray
    p: np.ndarray
    targets: str = "drawn"

    def __post_init__(self) -> None:
        if self.targets not in TARGETS:
            raise ValueError(f"IkSamples.targets must be one of {TARGETS}; got {self.targets!r}")
        n = len(self.joint_names)
        if self.q.ndim != 2 or self.q.shape[1] != n:
            raise ValueError(f"IkSamples.q must have shape (N, {n}); got {self.q.shape}")
        if self.p.shape != (self.q.shape[0], 3):
            raise ValueError(f"IkSamples.p must have shape ({self.q.shape[0]}, 3); "
                             f"got {self.p.shape}")
        if self.lower.shape != (n,) or self.upper.shape != (n,):
            raise ValueError(f"IkSamples.lower/upper must have shape ({n},)")
        if self.fk_method not in FK_METHODS:
            raise ValueError(f"IkSamples.fk_method must be one of {FK_METHODS}; "
                             f"got {self.fk_method!r}")
        if not (np.all(np.isfinite(self.q)) and np.all(np.isfinite(self.p))):
            raise ValueError("IkSamples.q and p must be finite")
        if np.any(self.q < self.lower - 1e-12) or np.any(self.q > self.upper + 1e-12):
            raise ValueError("IkSamples.q must lie within [lower, upper]")

    def __len__(self) -> int:
        return int(self.q.shape[0])


def sample_joint_tuples(formation: Formation | str, count: int, seed: int | np.random.Generator
                        ) -> np.ndarray:
    """``count`` joint tuples (count, n) uniform within ``±module.joint_limit`` (report Fig. 5)."""
    f = as_formation(formation)
    count = _check_int("count", count, 1)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(_check_seed(seed))
    lim = f.module.joint_limit
    return rng.uniform(-lim, lim, size=(count, f.num_joints))


def deduplicate(p, decimals: int = DEDUP_DECIMALS) -> np.ndarray:
    """Indices (sorted) of the samples kept by SPEC §3's de-duplication.

    The coordinates are rounded to ``decimals`` (2: centimetres); of the
    samples whose rounded coordinates are equal, the first (lowest index) is
    kept. ``-0.0`` and ``0.0`` count as equal.
    """
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"p must have shape (N, 3); got {p.shape}")
    decimals = _check_int("decimals", decimals, 0, 12)
    r = np.round(p, decimals) + 0.0
    _, first = np.unique(r, axis=0, return_index=True)
    return np.sort(first)


def _check_targets_kind(targets) -> str:
    if targets not in TARGETS:
        raise ValueError(f"targets must be one of {TARGETS}; got {targets!r}")
    return targets


def samples_from_parent(parent: Formation | str, q, *, method: str = "dh", seed: int = 0,
                        dedup_decimals: int | None = DEDUP_DECIMALS,
                        targets: str = "drawn") -> dict[str, IkSamples]:
    """One FK of the parent's joint tuples → samples of the parent and every child (report §3).

    Args:
        parent: chain formation (or preset name) whose joint tuples ``q`` are.
        q: joint tuples (N, n) of the parent.
        method: FK method, ``"dh"`` (analytic) or ``"drake"`` (MultibodyPlant).
        seed: recorded in the samples (the seed that drew ``q``).
        dedup_decimals: de-duplication rounding (each formation separately),
            ``None`` for none.
        targets: ``"drawn"`` (report §3: the drawn tuples) or
            ``"canonical"`` (each de-duplicated sample's canonical IK
            solution, :func:`~modrob_drake.kinematics.branches.canonical_solutions`).

    Returns ``{name: IkSamples}``: the parent first, then the children
    (``Formation.children()``, largest first). Child ``k`` gets the first
    ``k × joints-per-module`` columns of ``q`` and the parent's frame
    ``m<k-1>_end`` as its working point.
    """
    f = as_formation(parent)
    seed = _check_seed(seed)
    decimals = _check_decimals(dedup_decimals)
    targets = _check_targets_kind(targets)
    q, _ = check_joint_batch(q, f.num_joints)
    lim = f.module.joint_limit
    if np.any(np.abs(q) > lim + 1e-12):
        raise ValueError(f"q must lie within the joint limits ±{lim:g} rad")
    ends = chain_fk(f, method).module_ends(q)  # (N, K, 3)
    jpm = f.module.joints
    out: dict[str, IkSamples] = {}
    for form in [f] + f.children():
        k = form.num_modules
        qk = q[:, :k * jpm]
        pk = ends[:, k - 1]
        if decimals is not None:
            keep = deduplicate(pk, decimals)
            qk, pk = qk[keep], pk[keep]
        if targets == "canonical":
            qk = canonical_solutions(form, pk, qk)
        n = form.num_joints
        out[form.name] = IkSamples(
            formation=form.name, joint_names=tuple(form.joint_names),
            lower=np.full(n, -lim), upper=np.full(n, lim), seed=seed, fk_method=method,
            parent=f.name, tuples_drawn=int(q.shape[0]), dedup_decimals=decimals,
            q=np.ascontiguousarray(qk), p=np.ascontiguousarray(pk), targets=targets)
    return out


def generate_samples(formation: Formation | str, *, tuples: int = 5000, seed: int = 0,
                     method: str = "dh", dedup_decimals: int | None = DEDUP_DECIMALS,
                     children: bool = True, targets: str = "drawn") -> dict[str, IkSamples]:
    """Draw ``tuples`` joint tuples of ``formation`` (seeded) and sample it and its children.

    See :func:`samples_from_parent` (``targets``: drawn tuples or canonical
    solutions); with ``children=False`` only the formation itself is
    returned (and only it is canonicalised).
    """
    f = as_formation(formation)
    q = sample_joint_tuples(f, tuples, seed)
    if not children:
        s = samples_from_parent(f, q, method=method, seed=seed, dedup_decimals=dedup_decimals,
                                targets="drawn")[f.name]
        if _check_targets_kind(targets) == "canonical":
            s = dataclasses.replace(s, q=canonical_solutions(f, s.p, s.q), targets=targets)
        return {f.name: s}
    out = samples_from_parent(f, q, method=method, seed=seed, dedup_decimals=dedup_decimals,
                              targets=targets)
    return out


def save_samples(samples: IkSamples, path: str | os.PathLike) -> Path:
    """Write ``samples`` to ``path`` (``.npz``, no pickles) whole."""
    if not isinstance(samples, IkSamples):
        raise ValueError(f"samples must be IkSamples; got {type(samples).__name__}")
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"path must end in .npz; got {str(path)!r}")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(
                fh, format=np.array(_FORMAT), formation=np.array(samples.formation),
                joint_names=np.array(samples.joint_names), lower=samples.lower,
                upper=samples.upper, seed=np.array(samples.seed),
                fk_method=np.array(samples.fk_method), parent=np.array(samples.parent),
                tuples_drawn=np.array(samples.tuples_drawn),
                dedup_decimals=np.array(-1 if samples.dedup_decimals is None
                                        else samples.dedup_decimals),
                q=samples.q, p=samples.p, targets=np.array(samples.targets))
    return path


def load_samples(path: str | os.PathLike, formation: Formation | str | None = None) -> IkSamples:
    """Read a sample file written by :func:`save_samples` and validate it.

    Raises ``ValueError`` if the file is not a sample file, its arrays are
    inconsistent, or (when ``formation`` is given) its formation name, joint
    names or limits differ from ``formation``'s.
    """
    keys = {"format", "formation", "joint_names", "lower", "upper", "seed", "fk_method",
            "parent", "tuples_drawn", "dedup_decimals", "q", "p"}
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = keys - set(z.files)
            if missing:
                raise ValueError(f"{path}: not an IK sample file (missing {sorted(missing)})")
            data = {k: z[k] for k in keys}
            # Files written before the ``targets`` option hold the drawn tuples.
            targets = str(z["targets"]) if "targets" in z.files else "drawn"
    except (OSError, EOFError) as exc:
        raise ValueError(f"{path}: cannot read an IK sample file ({exc})") from exc
    if str(data["format"]) != _FORMAT:
        raise ValueError(f"{path}: format {str(data['format'])!r}, expected {_FORMAT!r}")
    dd = int(data["dedup_decimals"])
    samples = IkSamples(
        formation=str(data["formation"]),
        joint_names=tuple(str(s) for s in data["joint_names"]),
        lower=np.asarray(data["lower"], dtype=float), upper=np.asarray(data["upper"], dtype=float),
        seed=int(data["seed"]), fk_method=str(data["fk_method"]), parent=str(data["parent"]),
        tuples_drawn=int(data["tuples_drawn"]), dedup_decimals=None if dd < 0 else dd,
        q=np.asarray(data["q"], dtype=float), p=np.asarray(data["p"], dtype=float),
        targets=targets)
    if formation is not None:
        f = as_formation(formation)
        lim = f.module.joint_limit
        if samples.formation != f.name:
            raise ValueError(f"{path}: samples of {samples.formation!r}, expected {f.name!r}")
        if samples.joint_names != tuple(f.joint_names):
            raise ValueError(f"{path}: joint names {samples.joint_names}, expected "
                             f"{tuple(f.joint_names)}")
        if not (np.allclose(samples.lower, -lim) and np.allclose(samples.upper, lim)):
            raise ValueError(f"{path}: joint limits differ from the formation's ±{lim:g} rad")
    return samples


def make_samples(formation: Formation | str, out_dir: str | os.PathLike, *, tuples: int = 5000,
                 seed: int = 0, method: str = "dh",
                 dedup_decimals: int | None = DEDUP_DECIMALS,
                 targets: str = "drawn") -> dict[str, Path]:
    """Sample ``formation`` and its children and write ``<out_dir>/<name>.samples.npz`` each.

    The CLI entry point for sample generation (SPEC §3); ``targets`` as in
    :func:`samples_from_parent`. Returns ``{name: path}``.
    """
    out = {}
    for name, s in generate_samples(formation, tuples=tuples, seed=seed, method=method,
                                    dedup_decimals=dedup_decimals, targets=targets).items():
        out[name] = save_samples(s, Path(out_dir) / f"{name}.samples.npz")
    return out
