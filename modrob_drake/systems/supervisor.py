"""GaitSupervisor: the surface class seen ahead, or reached, → the CPG's gait parameters (SPEC §6)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..policy import (GROUPS, SWITCH_ON, GaitPolicy, SurfaceMemory, group_from_vector,
                      hysteresis_step)

#: ``active_group`` while the scenario's default gait runs (no group chosen yet).
_DEFAULT_GROUP = (0, 0)


class GaitSupervisor(LeafSystem):
    """Chooses the gait from the policy for the surface group the camera reports.

    SPEC §6: "the robot's camera classifies the surface ahead and a supervisor
    selects the gait (and, as a recommendation, the formation) from that
    table". Input ``estimate`` is the
    :class:`~modrob_drake.systems.surface_classifier.SurfaceClassifier`'s vector
    ``(slope_deg, U, V, A, B, C, D)``; every ``period`` seconds the observed
    group (U, V) goes through a hysteresis (:func:`~modrob_drake.policy.hysteresis_step`):
    a new group must persist for ``hold_time`` seconds before the gait
    switches, so the gait does not chatter on a flickering class. Outputs:
    ``parameters`` — the active gait's parameter vector for the CPG's
    ``parameters`` input (the CPG's state converges, so the joint set-points stay
    continuous through a switch); ``active_group`` — (U, V) of the active gait,
    (0, 0) while the default gait runs; ``recommended_formation`` — index into
    :attr:`formations` of the formation the policy recommends for the active group;
    ``observed_group`` — the group the latest update fed to the hysteresis
    (with ``switch_on="reached"`` the one remembered where the robot is), (0, 0)
    for none.

    Groups without an entry for this formation keep the current gait.

    ``switch_on`` — which class is the observation fed to the hysteresis:

    * ``"seen"`` (default): the classifier's latest estimate, i.e. the
      surface the camera sees ahead (0.6–0.9 m ahead of the centre of mass
      for the caterpillar's camera): the gait changes before the robot gets
      there, by as much as ``hold_time`` makes up;
    * ``"reached"``: the class of the surface the robot has reached. Each
      estimate's area (input ``extent``: the world xy box of its edge points
      P1..P4) and group go into a :class:`~modrob_drake.policy.SurfaceMemory`
      of ``memory`` rows; each update recalls the group seen most often over
      the point ``lead`` metres ahead of the centre of mass (input
      ``com_state``, its first three entries; "ahead" = towards the latest
      estimate's area; boxes grown by ``margin``), None — keep what runs —
      where no remembered area covers it (until the first gait is chosen, the
      estimate seen is used instead). With ``lead`` = the distance to the
      robot's front, the gait changes when the front reaches a surface of
      another group — a gait that cannot climb onto it still gets there — and
      ``hold_time`` only guards against a class that flickers there.

    The first valid estimate with a gait in the policy is adopted at once
    (``hold_first=False``, the default): the scenario's own gait is nobody's
    choice for the surface ahead, and the hysteresis is for changes between
    chosen gaits. ``hold_first=True`` makes the first choice wait ``hold_time``
    as well (the behaviour before; on the ``mixed`` course it kept the preset
    gait — which alone gets stuck there — for the first 26.7 s).
    """

    def __init__(self, policy: GaitPolicy, formation: str, default_parameters, *,
                 hold_time: float = 1.0, period: float = 0.1, hold_first: bool = False,
                 switch_on: str = "seen", lead: float = 0.0, margin: float = 0.05,
                 memory: int = 128):
        super().__init__()
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive; got {period!r}")
        if not (math.isfinite(hold_time) and hold_time >= 0):
            raise ValueError(f"hold_time must be >= 0; got {hold_time!r}")
        if switch_on not in SWITCH_ON:
            raise ValueError(f"switch_on must be one of {SWITCH_ON}; got {switch_on!r}")
        if not math.isfinite(lead):
            raise ValueError(f"lead must be a finite distance [m]; got {lead!r}")
        if not (math.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be a distance >= 0 [m]; got {margin!r}")
        default = np.asarray(default_parameters, dtype=float)
        self._table: dict[tuple[int, int], np.ndarray] = {}
        for g in GROUPS:
            e = policy.best(g, formation)
            if e is not None:
                p = np.asarray(e.parameters)
                if p.size != default.size:
                    raise ValueError(f"policy gait for {formation} group {g} has {p.size} "
                                     f"parameters; the controller takes {default.size}")
                self._table[g] = p
        if not self._table:
            raise ValueError(f"the policy has no entry for formation {formation!r}")
        self.formations = sorted({e.formation for e in policy.entries})
        self._recommend = {g: self.formations.index(policy.recommend_formation(g))
                           for g in GROUPS if policy.recommend_formation(g) is not None}
        self._hold = float(hold_time)
        # hysteresis_step's "nothing chosen yet" marker, unless the first choice waits too.
        self._unset = {} if hold_first else {"unset": _DEFAULT_GROUP}
        self._period = float(period)
        self._default = default
        self._estimate_port = self.DeclareVectorInputPort(name="estimate", size=7)
        self.switch_on = switch_on
        self._lead, self._margin = float(lead), float(margin)
        self._extent_port = self._com_port = self._memory_group = None
        if switch_on == "reached":
            self._extent_port = self.DeclareVectorInputPort(name="extent", size=4)
            self._com_port = self.DeclareVectorInputPort(name="com_state", size=6)
            self._memory_group = self.DeclareDiscreteState(
                SurfaceMemory(memory).to_vector())
        self._params_group = self.DeclareDiscreteState(default)
        # [active U, active V, candidate U, candidate V, candidate since, recommended,
        #  observed U, observed V]
        self._book_group = self.DeclareDiscreteState(
            np.array([0.0, 0.0, 0.0, 0.0, -1e9, -1.0, 0.0, 0.0]))
        self.DeclareStateOutputPort("parameters", self._params_group)
        self.DeclareVectorOutputPort("active_group", 2, self._CalcActiveGroup,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("recommended_formation", 1, self._CalcRecommended,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("observed_group", 2, self._CalcObserved,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._DoUpdate)

    @property
    def groups_with_gait(self) -> list[tuple[int, int]]:
        """The groups for which this formation has a gait in the policy."""
        return sorted(self._table)

    def _DoUpdate(self, context, discrete_state):
        book = context.get_discrete_state(self._book_group).get_value()
        active = (int(book[0]), int(book[1]))
        candidate = (int(book[2]), int(book[3]))
        seen = group_from_vector(self._estimate_port.Eval(context)) \
            if self._estimate_port.HasValue(context) else None
        observed = shown = seen
        if self.switch_on == "reached":
            shown = self._recall(context, discrete_state, seen)
            # Before the robot reaches any surface it has seen, the first choice
            # comes from what it sees (nothing better is known yet).
            if shown is not None or active != _DEFAULT_GROUP:
                observed = shown
        shown = shown if shown is not None else _DEFAULT_GROUP
        if observed is not None and observed not in self._table:
            observed = None  # no gait for it: keep what runs
        active, candidate, since = hysteresis_step(
            active, candidate, float(book[4]), context.get_time(), observed, self._hold,
            **self._unset)
        params = self._table.get(active, self._default)
        discrete_state.get_mutable_vector(self._params_group).SetFromVector(params)
        discrete_state.get_mutable_vector(self._book_group).SetFromVector(
            [active[0], active[1], candidate[0], candidate[1], since,
             self._recommend.get(active, -1), shown[0], shown[1]])

    def _recall(self, context, discrete_state, seen):
        """Remember the estimate seen now; the group remembered where the robot is."""
        memory = SurfaceMemory.from_vector(
            context.get_discrete_state(self._memory_group).get_value())
        box = np.asarray(self._extent_port.Eval(context))
        if seen is not None and np.all(np.isfinite(box)):
            if memory.add(box, seen):
                discrete_state.get_mutable_vector(self._memory_group).SetFromVector(
                    memory.to_vector())
        p = np.asarray(self._com_port.Eval(context))[:2]
        last = memory.last()
        if last is None or not np.all(np.isfinite(p)):
            return None
        ahead = 0.5 * (last[0][:2] + last[0][2:]) - p
        norm = float(np.hypot(*ahead))
        point = p + (self._lead * ahead / norm if norm > 1e-9 else 0.0)
        return memory.recall(point, self._margin)

    def _CalcActiveGroup(self, context, output: BasicVector):
        book = context.get_discrete_state(self._book_group).get_value()
        output.SetFromVector(book[:2])

    def _CalcObserved(self, context, output: BasicVector):
        book = context.get_discrete_state(self._book_group).get_value()
        output.SetFromVector(book[6:8])

    def _CalcRecommended(self, context, output: BasicVector):
        book = context.get_discrete_state(self._book_group).get_value()
        output.SetFromVector(book[5:6])

    def get_estimate_input_port(self):
        """The classifier's vector ``(slope_deg, U, V, A, B, C, D)``."""
        return self._estimate_port

    def get_extent_input_port(self):
        """The classifier's ``extent`` (world xy box of P1..P4); only with ``switch_on="reached"``."""
        return self._extent_port

    def get_com_state_input_port(self):
        """The formation's ``[p_WScm; v_WScm]``; only with ``switch_on="reached"``."""
        return self._com_port

    def get_parameters_output_port(self):
        """The active gait's parameter vector (connect to the CPG's ``parameters`` input)."""
        return self.GetOutputPort("parameters")
