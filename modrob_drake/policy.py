"""The report's aim as data: which formation and gait for which surface group (SPEC §6).

A :class:`GaitPolicy` maps a surface group (U, V) of the report's
classification (U: 1 constant slope, 2 variable; V: 1 flat, 2 small, 3
significant height differences — SPEC §2 stage 3, report Table 4) to the
formations the study found able to cross it, each with its optimised gait
parameters and its score Val (eq. 21, smaller is better). ``modrob study``
writes it as ``policy.yaml``; the :class:`~modrob_drake.systems.supervisor.GaitSupervisor`
reads it online.

File layout (plain YAML)::

    version: 1
    entries:
      - group: [1, 1]
        terrain: flat                 # the terrain class the gait was optimised on
        formation: caterpillar-6
        controller: IjspeertCpg       # which parameter vector layout (a supervisable
                                      # kind of modrob_drake.controllers)
        parameters: [1.0, 0.5, ...]   # the controller's `parameters` port vector
        val: 25.4                     # mean Val on unseen instances
        success: 1.0                  # share of unseen instances crossed

and, written by a study with cross-evaluation, which formation to use per group
(the study's choice over formations, ``modrob_drake.study.cross.choose_group_gaits``:
the gait that crosses every level of the group first, then more levels, then the
harder hardest level, then the lower Val)::

    recommended:
      - group: [1, 3]
        formation: caterpillar-9

A study with cross-evaluation (``modrob_drake.study.run.choose_gaits``) writes
one entry per (group, formation): the gait, among all that formation's
optimised gaits, with the lowest mean Val over unseen instances of every
terrain of the group, so ``terrain`` may differ from the group's own terrains
and ``val``/``success`` are those over the group's terrains. Without it, one
entry per study cell (the terrain's own gait, scored on that terrain). Both
are the same layout (version 1); :meth:`GaitPolicy.best` reads either.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ._io import atomic_write_text
from .controllers import supervisable_names, vector_size

#: Surface groups of the report's classification (Table 4 columns).
GROUPS: tuple[tuple[int, int], ...] = tuple((u, v) for u in (1, 2) for v in (1, 2, 3))
#: When the supervisor acts on a class: as soon as it is "seen" ahead, or once the
#: robot has "reached" the surface where it was seen (:class:`SurfaceMemory`).
SWITCH_ON = ("seen", "reached")


@dataclass(frozen=True)
class PolicyEntry:
    """One (group, formation) cell of the study: the gait to use and how well it did."""

    group: tuple[int, int]
    formation: str
    controller: str
    parameters: tuple[float, ...]
    val: float
    terrain: str = ""
    success: float = 1.0

    def __post_init__(self) -> None:
        from .formation import from_name

        g = tuple(int(v) for v in self.group)
        if g not in GROUPS:
            raise ValueError(f"policy entry group {list(self.group)!r}: must be one of "
                             f"{[list(x) for x in GROUPS]} (U in 1..2, V in 1..3)")
        object.__setattr__(self, "group", g)
        try:
            formation = from_name(self.formation)
        except ValueError as e:
            raise ValueError(f"policy entry formation {self.formation!r}: {e}") from None
        allowed = supervisable_names()
        if self.controller not in allowed:
            raise ValueError(f"policy entry controller {self.controller!r}: must be one of "
                             f"{list(allowed)}")
        p = tuple(float(v) for v in self.parameters)
        n = formation.num_joints
        expected = vector_size(self.controller, n)
        if len(p) != expected or not all(math.isfinite(v) for v in p):
            raise ValueError(f"policy entry parameters for {self.formation} "
                             f"({self.controller}): need {expected} finite numbers; got {len(p)}")
        object.__setattr__(self, "parameters", p)
        if not math.isfinite(float(self.val)):
            raise ValueError(f"policy entry val {self.val!r}: must be finite")
        if not 0.0 <= float(self.success) <= 1.0:
            raise ValueError(f"policy entry success {self.success!r}: must be in [0, 1]")

    def to_dict(self) -> dict[str, Any]:
        """The entry as plain data (one item of ``policy.yaml``'s ``entries``)."""
        return {"group": list(self.group), "terrain": self.terrain, "formation": self.formation,
                "controller": self.controller, "parameters": list(self.parameters),
                "val": float(self.val), "success": float(self.success)}


@dataclass(frozen=True)
class GaitPolicy:
    """Surface group → formations with their gaits (SPEC §6)."""

    entries: tuple[PolicyEntry, ...] = field(default_factory=tuple)
    #: ``(group, formation)`` pairs: the formation to use per group, as the study chose
    #: it over formations (module docstring); a group not named falls back to
    #: :meth:`best` over every formation's entries.
    recommended: tuple[tuple[tuple[int, int], str], ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        rec, seen = [], set()
        for item in self.recommended:
            try:
                group, formation = item
                g = tuple(int(v) for v in group)
            except (TypeError, ValueError):
                raise ValueError(f"policy recommended {item!r}: need (group, formation)"
                                 ) from None
            if g in seen:
                raise ValueError(f"policy recommended: group {list(g)} named twice")
            if not any(e.group == g and e.formation == formation for e in self.entries):
                raise ValueError(f"policy recommended: {formation!r} for group {list(g)} "
                                 "has no entry for that group")
            seen.add(g)
            rec.append((g, str(formation)))
        object.__setattr__(self, "recommended", tuple(rec))

    def groups(self) -> list[tuple[int, int]]:
        """The groups the policy has an entry for."""
        return sorted({e.group for e in self.entries})

    def best(self, group: Iterable[int], formation: str | None = None,
             min_success: float = 0.8) -> PolicyEntry | None:
        """The entry with the lowest Val for ``group`` (optionally for one formation).

        Entries that crossed fewer than ``min_success`` of the unseen instances
        are skipped unless none is left. Without ``formation``, a group the policy
        recommends a formation for (``recommended``) looks only at that formation's
        entries: the study's choice over formations (SPEC §6, issue 14 §2), which
        weighs the levels crossed before Val.
        """
        g = tuple(int(v) for v in group)
        if formation is None:
            formation = dict(self.recommended).get(g)
        cands = [e for e in self.entries if e.group == g
                 and (formation is None or e.formation == formation)]
        good = [e for e in cands if e.success >= min_success] or cands
        return min(good, key=lambda e: e.val) if good else None

    def recommend_formation(self, group: Iterable[int]) -> str | None:
        """The formation the policy recommends for ``group`` (the report's aim): the
        study's choice where it names one (``recommended``), else :meth:`best`'s."""
        e = self.best(group)
        return None if e is None else e.formation

    def to_yaml(self, header: str = "") -> str:
        """The policy file's text (see the module docstring for the layout).

        ``header``: text written first as ``#`` comment lines (for example the
        command that made the policy); reading the file ignores it.
        """
        import yaml

        lines = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
        data: dict[str, Any] = {"version": 1, "entries": [e.to_dict() for e in self.entries]}
        if self.recommended:
            data["recommended"] = [{"group": list(g), "formation": f}
                                   for g, f in self.recommended]
        return lines + yaml.safe_dump(data, sort_keys=False)

    def write(self, path: str | Path, header: str = "") -> Path:
        """Write the policy file whole (``header``: see :meth:`to_yaml`)."""
        return atomic_write_text(path, self.to_yaml(header))

    @classmethod
    def from_dict(cls, data: Any, where: str = "policy") -> "GaitPolicy":
        """Validate plain data (a loaded ``policy.yaml``); errors name ``where`` and the entry."""
        if not isinstance(data, dict) or data.get("version") != 1 \
                or not isinstance(data.get("entries"), list):
            raise ValueError(f"{where}: expected a mapping with version: 1 and a list 'entries'")
        entries = []
        for i, item in enumerate(data["entries"]):
            if not isinstance(item, dict):
                raise ValueError(f"{where}: entries[{i}] must be a mapping")
            unknown = set(item) - {"group", "terrain", "formation", "controller", "parameters",
                                   "val", "success"}
            if unknown:
                raise ValueError(f"{where}: entries[{i}] has unknown keys {sorted(unknown)}")
            try:
                entries.append(PolicyEntry(
                    group=tuple(item["group"]), formation=item["formation"],
                    controller=item.get("controller", "IjspeertCpg"),
                    parameters=tuple(item["parameters"]), val=item["val"],
                    terrain=item.get("terrain", ""), success=item.get("success", 1.0)))
            except KeyError as e:
                raise ValueError(f"{where}: entries[{i}] lacks {e.args[0]!r}") from None
            except ValueError as e:
                raise ValueError(f"{where}: entries[{i}]: {e}") from None
        unknown = set(data) - {"version", "entries", "recommended"}
        if unknown:
            raise ValueError(f"{where}: unknown keys {sorted(unknown)}")
        rec = data.get("recommended", [])
        if not isinstance(rec, list) or not all(
                isinstance(r, dict) and set(r) == {"group", "formation"} for r in rec):
            raise ValueError(f"{where}: recommended must be a list of "
                             "{group: [U, V], formation: NAME}")
        try:
            return cls(tuple(entries), tuple((tuple(r["group"]), r["formation"]) for r in rec))
        except (TypeError, ValueError) as e:
            raise ValueError(f"{where}: {e}") from None

    @classmethod
    def load(cls, path: str | Path) -> "GaitPolicy":
        """Read and validate a policy file (unknown formation or group: ``ValueError``)."""
        from ._io import read_yaml_file

        return cls.from_dict(read_yaml_file(path, "policy file"), str(path))


_NO_UNSET = object()


def hysteresis_step(active: Any, candidate: Any, since: float, t: float, observed: Any,
                    hold_time: float, *, unset: Any = _NO_UNSET) -> tuple[Any, Any, float]:
    """One step of the supervisor's hysteresis (SPEC §6).

    Returns ``(active, candidate, since)`` after ``observed`` at time ``t``.

    A candidate replaces ``active`` once it has been observed without
    interruption for ``hold_time`` seconds; an invalid observation (None)
    neither confirms nor resets the candidate; observing ``active`` again
    cancels a pending candidate. While ``active == unset`` (no choice made yet,
    e.g. the scenario's preset gait still runs) the first valid observation
    is adopted at once: the hysteresis guards *changes* of the choice against
    a flickering class, it is no reason to keep a gait nobody chose.
    """
    if observed is None:
        return active, candidate, since
    if unset is not _NO_UNSET and active == unset:
        return observed, observed, t
    if observed == active:
        return active, observed, t
    if observed != candidate:
        candidate, since = observed, t
    if t - since >= hold_time - 1e-12:
        active = observed
    return active, candidate, since


class HysteresisSwitch:
    """Switch to a new discrete value only after it has persisted for ``hold_time`` (SPEC §6).

    The supervisor's guard against chattering gaits: a candidate group
    replaces the active one once it has been observed without interruption
    for ``hold_time`` seconds; an invalid observation (None) neither confirms
    nor resets the candidate. With ``hold_first=False`` the ``initial`` value
    stands for "nothing chosen yet" and the first valid observation replaces
    it at once (see :func:`hysteresis_step`).
    """

    def __init__(self, initial: Any, hold_time: float, *, hold_first: bool = True):
        if not (math.isfinite(hold_time) and hold_time >= 0):
            raise ValueError(f"hold_time must be a non-negative number of seconds; got {hold_time!r}")
        self.hold_time = float(hold_time)
        self.active = initial
        self.candidate = initial
        self.since = -math.inf
        self._unset = _NO_UNSET if hold_first else initial

    def update(self, t: float, observed: Any) -> Any:
        """Feed the observation at time ``t``; return the active value."""
        self.active, self.candidate, self.since = hysteresis_step(
            self.active, self.candidate, self.since, t, observed, self.hold_time,
            unset=self._unset)
        return self.active


def group_from_vector(estimate: np.ndarray) -> tuple[int, int] | None:
    """The (U, V) group of a classifier vector ``(slope_deg, U, V, A, B, C, D)``; None if invalid."""
    from .systems.surface_classifier import U, V  # the vector's named entries

    est = np.asarray(estimate, dtype=float)
    if est.size <= max(U, V) or not (np.isfinite(est[U]) and np.isfinite(est[V])):
        return None
    g = (int(round(est[U])), int(round(est[V])))
    return g if g in GROUPS else None


class SurfaceMemory:
    """Where each surface group was seen: the supervisor's map of the ground ahead (SPEC §6).

    The camera classifies the surface 0.6–0.9 m ahead of the robot, so the
    class it reports *now* is the class of ground the robot reaches only
    seconds later. Each estimate covers an area: the horizontal bounding box
    of its edge points P1..P4 (SPEC §2, eq. 5–8: the surface points nearest
    the corners of the points' xy bounding box), in the world frame. The memory
    stores each box (x_min, y_min, x_max, y_max) with its group in a ring buffer
    of ``capacity`` rows; :meth:`recall` answers "which group was seen
    here": the most frequent group among the remembered boxes that contain a
    point, grown by ``margin`` (ties: the group seen last), None when none
    does (e.g. the bare ground between two patches). The plurality vote also
    steadies a class that flickers between frames of the same patch.

    The rows live in a flat vector (:meth:`to_vector` / :meth:`from_vector`:
    ``capacity`` × (x_min, y_min, x_max, y_max, U, V) followed by the count of
    rows ever added), so a ``LeafSystem`` keeps them in its discrete state.
    """

    COLUMNS = 6

    def __init__(self, capacity: int = 128):
        if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)) \
                or capacity < 1:
            raise ValueError(f"capacity must be an integer >= 1; got {capacity!r}")
        self.capacity = int(capacity)
        self.rows = np.zeros((self.capacity, self.COLUMNS))
        self.count = 0

    def to_vector(self) -> np.ndarray:
        """The rows and the count as one flat vector."""
        return np.concatenate([self.rows.reshape(-1), [float(self.count)]])

    @classmethod
    def from_vector(cls, v: np.ndarray) -> "SurfaceMemory":
        """The memory stored in ``v`` (:meth:`to_vector`'s layout)."""
        v = np.asarray(v, dtype=float)
        if v.size < cls.COLUMNS + 1 or (v.size - 1) % cls.COLUMNS:
            raise ValueError(f"a surface-memory vector has {cls.COLUMNS}·capacity + 1 entries; "
                             f"got {v.size}")
        m = cls((v.size - 1) // cls.COLUMNS)
        m.rows = v[:-1].reshape(m.capacity, cls.COLUMNS).copy()
        m.count = int(round(v[-1]))
        return m

    def _valid(self) -> np.ndarray:
        n = min(self.count, self.capacity)
        # Oldest first: with a full buffer the oldest row is at count % capacity.
        start = self.count % self.capacity if self.count > self.capacity else 0
        return np.roll(self.rows, -start, axis=0)[:n]

    def last(self) -> tuple[np.ndarray, tuple[int, int]] | None:
        """The box (x_min, y_min, x_max, y_max) and group of the latest row, or None."""
        if self.count == 0:
            return None
        r = self.rows[(self.count - 1) % self.capacity]
        return r[:4].copy(), (int(r[4]), int(r[5]))

    def add(self, box, group) -> bool:
        """Remember that ``group`` was seen over ``box`` = (x_min, y_min, x_max, y_max).

        A row equal to the latest one (the classifier kept its previous
        estimate) is not added again. Returns whether a row was added.
        """
        b = np.asarray(box, dtype=float).reshape(-1)
        if b.size != 4 or not np.all(np.isfinite(b)) or b[2] < b[0] or b[3] < b[1]:
            raise ValueError(f"box must be finite (x_min, y_min, x_max, y_max); got {box!r}")
        if tuple(group) not in GROUPS:
            raise ValueError(f"group must be one of {GROUPS}; got {group!r}")
        last = self.last()
        if last is not None and np.array_equal(last[0], b) and last[1] == tuple(group):
            return False
        self.rows[self.count % self.capacity] = [*b, group[0], group[1]]
        self.count += 1
        return True

    def recall(self, point_xy, margin: float = 0.0) -> tuple[int, int] | None:
        """The group seen most often over ``point_xy`` (boxes grown by ``margin``; ties: seen last)."""
        rows = self._valid()
        if not len(rows):
            return None
        x, y = np.asarray(point_xy, dtype=float)[:2]
        m = float(margin)
        inside = (rows[:, 0] - m <= x) & (x <= rows[:, 2] + m) & \
            (rows[:, 1] - m <= y) & (y <= rows[:, 3] + m)
        near = rows[inside]
        if not len(near):
            return None
        groups = [(int(u), int(v)) for u, v in near[:, 4:6]]
        counts = Counter(groups)
        top = max(counts.values())
        return next(g for g in reversed(groups) if counts[g] == top)
