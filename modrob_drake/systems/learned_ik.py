"""The learned IK as a Drake system (SPEC §3): working-point target → desired joint state.

``LearnedIkSystem`` is the thin Drake side of
:class:`modrob_drake.kinematics.LearnedIkModel`: at a control rate it turns the
target ``p_target`` of the working point (far end of the last module, in the
base module frame ``m0``) into the desired joint state ``[q; v]`` for the
plant's ``desired_state`` input (the joint PD of the SDFormat model,
``drake:controller_gains``, applied inside SAP).
"""

from __future__ import annotations

import numbers

import numpy as np
from pydrake.systems.framework import Context, InputPort, LeafSystem, OutputPort

from modrob_drake._checks import period
from modrob_drake.kinematics import CONVERGED_TOL, DrakeChainFk, LearnedIkModel, refine_single

__all__ = ["LearnedIkSystem"]

VELOCITY_MODES = ("zero", "finite_difference")


class LearnedIkSystem(LeafSystem):
    """Learned IK (network + LM refinement) as a discrete-time LeafSystem (SPEC §3).

    Ports:
        input ``p_target`` (3): working-point target in the base frame ``m0`` [m];
        output ``desired_state`` (2n) = ``[q; v]`` in actuator order
        (``Formation.joint_names``) — a *state* output port of its own
        discrete-state group, so the plant evaluating it every step never
        calls Python.

    At every update (period ``update_period``, offset 0) the system reads
    ``p_target`` and solves the IK:

    * with ``refine=True`` (default) it refines two starts — the previous
      desired ``q`` (warm start) and the network's answer — and keeps the
      warm start when it converges (error ≤ 1e-6 m), otherwise the start
      that ends closer to the target; this keeps the arm on one IK
      branch while the target moves and still recovers when the warm start
      is stuck (unreachable target: the closest configuration found);
    * with ``refine=False`` it outputs the network's answer.

    The first update prefers the network's answer (the initial ``q`` is no
    solution yet); later updates prefer the warm start. One update is a
    single-target problem: the network runs as a numpy forward pass and the
    preferred start through ``refine_single`` (Python floats), the other one
    (and, for the warm start, the network) only when the preferred one does
    not converge (``bench/ik.py``'s ``system_update`` row times it).

    Gravity: the joint PD alone sags under gravity (manipulator-3 with the
    default 4 N·m/rad gains, target FK(0.5, −0.6, 0.9): ≈ 0.07 rad at the
    shoulder, ≈ 10 mm at the tip after 2 s; with compensation ≈ 0.4 mm —
    measured by ``tests/test_learned_ik.py``'s diagram). With ``gravity_compensation=True`` the system
    outputs the shaped set-point ``q_d = q* − τ_g(q*) / k_p``, whose PD
    equilibrium under gravity is exactly the IK answer ``q*`` (``τ_g`` from
    ``MultibodyPlant.CalcGravityGeneralizedForces`` of the formation's model
    with ``m0`` fixed, gravity ``gravity_m0`` expressed in ``m0``; ``k_p`` the
    module's PD gain). ``q_d`` may then lie slightly outside the joint
    limits; the plant's limits still hold ``q``. Only meaningful for a
    fixed base (a manipulator).

    ``v``: ``velocity="zero"`` (default) outputs ``v = 0`` — a set-point
    regulator; the PD then damps towards rest. ``"finite_difference"``
    outputs ``(q_k − q_{k−1}) / update_period`` (useful when the target moves
    smoothly; on a jump it is one large spike, which is why it is not the
    default).

    Args:
        ik: a :class:`~modrob_drake.kinematics.LearnedIkModel`.
        update_period: control period [s] (default 0.02: 50 Hz).
        refine: refine the network's answer (see above).
        tol, max_iters: refinement stopping rule (see ``refine_ik``).
        velocity: ``"zero"`` or ``"finite_difference"``.
        initial_q: desired ``q`` before the first update (default zeros,
            the model's straight configuration).
        gravity_compensation: shape the set-point against gravity (above).
        gravity_m0: gravity vector in the base frame ``m0`` [m/s²] (default
            ``(0, 0, -9.81)``: ``m0`` welded level, as the builder does).
    """

    def __init__(self, ik: LearnedIkModel, *, update_period: float = 0.02, refine: bool = True,
                 tol: float = 1e-7, max_iters: int = 50, velocity: str = "zero",
                 initial_q=None, gravity_compensation: bool = False,
                 gravity_m0=(0.0, 0.0, -9.81)) -> None:
        super().__init__()
        if not isinstance(ik, LearnedIkModel):
            raise ValueError(f"ik must be a LearnedIkModel; got {type(ik).__name__}")
        update_period = period("update_period", update_period)
        if velocity not in VELOCITY_MODES:
            raise ValueError(f"velocity must be one of {VELOCITY_MODES}; got {velocity!r}")
        if isinstance(max_iters, bool) or not isinstance(max_iters, numbers.Integral) \
                or max_iters < 0:
            raise ValueError(f"max_iters must be an integer >= 0; got {max_iters!r}")
        if isinstance(tol, bool) or not isinstance(tol, numbers.Real) or not tol > 0:
            raise ValueError(f"tol must be a number > 0 [m]; got {tol!r}")
        self._ik = ik
        self._h = float(update_period)
        self._refine = bool(refine)
        self._tol = float(tol)
        self._max_iters = int(max_iters)
        self._velocity = velocity
        n = ik.num_joints
        q0 = np.zeros(n) if initial_q is None else np.asarray(initial_q, dtype=float)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"initial_q must be {n} finite numbers; got {initial_q!r}")
        q0 = np.clip(q0, ik.lower, ik.upper)
        self._n = n
        self._gravity = None
        if gravity_compensation:
            g = np.asarray(gravity_m0, dtype=float)
            if g.shape != (3,) or not np.all(np.isfinite(g)):
                raise ValueError(f"gravity_m0 must be 3 finite numbers; got {gravity_m0!r}")
            kp = ik.formation.module.kp
            if not kp > 0:
                raise ValueError(f"gravity_compensation needs module.kp > 0; got {kp!r}")
            fk = DrakeChainFk(ik.formation)  # own plant: the gravity vector is ours to set
            fk.plant.mutable_gravity_field().set_gravity_vector(g)
            self._gravity = (fk, kp)

        self._target_port = self.DeclareVectorInputPort(name="p_target", size=3)
        self._desired_group = self.DeclareDiscreteState(np.concatenate([q0, np.zeros(n)]))
        # [q*] the last IK answer (before gravity shaping), [solved] 0 until the first update.
        self._solution_group = self.DeclareDiscreteState(np.concatenate([q0, [0.0]]))
        self._desired_port = self.DeclareStateOutputPort("desired_state", self._desired_group)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._h, offset_sec=0.0, update=self._DoUpdate)

    # ------------------------------------------------------------ accessors
    @property
    def num_joints(self) -> int:
        """n, the number of joints (desired_state has size 2n)."""
        return self._n

    @property
    def update_period(self) -> float:
        """Control period [s]."""
        return self._h

    @property
    def ik(self) -> LearnedIkModel:
        """The IK core."""
        return self._ik

    @property
    def desired_state_group(self) -> int:
        """Index of the discrete-state group holding ``[q; v]``."""
        return int(self._desired_group)

    def get_p_target_input_port(self) -> InputPort:
        """Input ``p_target`` (3): working-point target in ``m0`` [m]."""
        return self._target_port

    def get_desired_state_output_port(self) -> OutputPort:
        """Output ``desired_state`` (2n) = ``[q; v]``, held between updates."""
        return self._desired_port

    # ------------------------------------------------------------ update
    def solve(self, p_target, q_prev, *, prefer_warm_start: bool = True) -> np.ndarray:
        """One control step's IK answer ``q*`` for ``p_target`` (SPEC §3), warm-started."""
        p = np.asarray(p_target, dtype=float).reshape(1, 3)
        if not self._refine:
            return self._ik.predict(p)[0]
        # Refine the preferred start first; the other one only if it does not converge
        # (the answer is the same as refining both: the preferred one when it converges,
        # else the closer one, the warm start on a tie).
        chain, tol, iters = self._ik.chain, self._tol, self._max_iters
        if prefer_warm_start:
            q_w, err_w, _ = refine_single(chain, p[0], np.asarray(q_prev, dtype=float), tol=tol,
                                          max_iters=iters)
            if err_w <= CONVERGED_TOL:
                return q_w
            q_n, err_n, _ = refine_single(chain, p[0], self._ik.predict(p)[0], tol=tol,
                                          max_iters=iters)
        else:
            q_n, err_n, _ = refine_single(chain, p[0], self._ik.predict(p)[0], tol=tol,
                                          max_iters=iters)
            if err_n <= CONVERGED_TOL:
                return q_n
            q_w, err_w, _ = refine_single(chain, p[0], np.asarray(q_prev, dtype=float), tol=tol,
                                          max_iters=iters)
        return q_w if err_w <= err_n else q_n

    def gravity_setpoint(self, q: np.ndarray) -> np.ndarray:
        """``q − τ_g(q) / k_p`` (gravity-shaped set-point), or ``q`` without compensation."""
        if self._gravity is None:
            return np.asarray(q, dtype=float)
        fk, kp = self._gravity
        q = np.asarray(q, dtype=float)
        return q - fk.gravity_torques(q)[0] / kp

    def _DoUpdate(self, context: Context, discrete_state) -> None:
        sol = context.get_discrete_state(self._solution_group).get_value()
        q_prev_star = sol[:self._n]
        solved = sol[self._n] > 0.5
        q_prev = context.get_discrete_state(self._desired_group).get_value()[:self._n]
        q_star = self.solve(self._target_port.Eval(context), q_prev_star,
                            prefer_warm_start=solved)
        q = self.gravity_setpoint(q_star)
        if self._velocity == "finite_difference":
            v = (q - q_prev) / self._h
        else:
            v = np.zeros(self._n)
        discrete_state.get_mutable_vector(self._desired_group).SetFromVector(
            np.concatenate([q, v]))
        discrete_state.get_mutable_vector(self._solution_group).SetFromVector(
            np.concatenate([q_star, [1.0]]))
