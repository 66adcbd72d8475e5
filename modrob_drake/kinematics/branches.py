"""Canonical IK branch: single-valued training targets (SPEC §3, beyond report §3).

The report trains on the drawn joint tuples ``(p_i, q_i)``. Where IK has
several solutions that is not a function ``p → q``: the 3-module manipulator
(yaw, pitch, pitch) reaches most points elbow-up *and* elbow-down, and a
network trained with MSE on such pairs answers the *mean* of the branches —
an angle tuple that reaches neither (≈ 13 mm end-point MAE, above the
report's 8 mm).

:func:`canonical_solutions` replaces each drawn tuple by one *canonical*
solution of the same working point, chosen by a fixed rule, so that the
targets are a function of ``p`` on each branch region:

1. all solutions within the joint limits are found numerically — projected
   Levenberg–Marquardt (:func:`~modrob_drake.kinematics.refine.refine_ik`)
   on the analytic DH model from the drawn tuple and from the ``2^n``
   corners of the half-range box ``{±limit/2}^n`` (a deterministic set of
   starts; for ``n > 8``, 256 seeded random starts), one batch; a start
   counts when it ends within ``SOLUTION_TOL`` of ``p``;
2. the canonical one is the lexicographic maximum read from the *last*
   joint: the largest ``q_n``; among solutions within ``TIE_RAD`` of it the
   largest ``q_{n-1}``; and so on. For the 3-module manipulator that is
   "elbow angle ≥ 0 wherever that branch is within the limits, else the
   other one" — the map is continuous on both regions and across
   ``q_3 = 0`` (where the branches meet); it jumps only where the preferred
   branch leaves the pitch limits.

For chains with a single solution per point (1 and 2 manipulator modules:
yaw is ``atan2(y, x)``, pitch from ``z``) the canonical tuple *is* the drawn
one (up to the LM tolerance, ≈ 1e-10 rad), so the option changes nothing there.
"""

from __future__ import annotations

import numpy as np

from modrob_drake.formation import Formation

from .fk import as_formation, chain_fk, check_joint_batch
from .refine import refine_ik

__all__ = ["SOLUTION_TOL", "TARGETS", "TIE_RAD", "canonical_solutions", "ik_solutions",
           "multistart_starts"]

#: Training-target kinds: ``"drawn"`` (the report's: the drawn tuple itself) or
#: ``"canonical"`` (:func:`canonical_solutions`).
TARGETS = ("drawn", "canonical")
#: A start is a solution when its end point is this close to the target [m].
SOLUTION_TOL = 1e-9
#: Joint values this close [rad] count as equal in the lexicographic rule.
TIE_RAD = 1e-4


def multistart_starts(formation: Formation | str, seed: int = 0) -> np.ndarray:
    """Fixed starts (S, n) of the solution search (SPEC §3): the corners of ``{±limit/2}^n``.

    For ``n > 8`` joints (more than 256 corners), 256 uniform random tuples
    within the limits from ``default_rng(seed)`` instead.
    """
    f = as_formation(formation)
    n = f.num_joints
    lim = f.module.joint_limit
    if n > 8:
        return np.random.default_rng(seed).uniform(-lim, lim, size=(256, n))
    corners = (np.arange(2 ** n)[:, None] >> np.arange(n)[None, :]) & 1
    return (corners * 2.0 - 1.0) * (lim / 2.0)


def ik_solutions(formation: Formation | str, p, q_drawn, *, max_iters: int = 200
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Candidate IK solutions of every target (SPEC §3): ``(q (N, S, n), is_solution (N, S))``.

    ``S = 1 + len(multistart_starts)``: index 0 is refined from the drawn
    tuple ``q_drawn`` (N, n) (so every target with ``FK(q_drawn) = p`` has a
    solution), the others from the fixed starts. Duplicates are not removed.
    """
    f = as_formation(formation)
    chain = chain_fk(f, "dh")
    q_drawn, _ = check_joint_batch(q_drawn, f.num_joints, "q_drawn")
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    if p.shape[0] != q_drawn.shape[0]:
        raise ValueError(f"p and q_drawn must have as many rows; got {p.shape[0]} and "
                         f"{q_drawn.shape[0]}")
    starts = multistart_starts(f)
    N, S, n = p.shape[0], starts.shape[0] + 1, f.num_joints
    q0 = np.empty((N, S, n))
    q0[:, 0] = q_drawn
    q0[:, 1:] = starts[None]
    res = refine_ik(chain, np.repeat(p, S, axis=0), q0.reshape(N * S, n), tol=SOLUTION_TOL / 10,
                    max_iters=max_iters)
    return res.q.reshape(N, S, n), (res.position_error <= SOLUTION_TOL).reshape(N, S)


def canonical_solutions(formation: Formation | str, p, q_drawn) -> np.ndarray:
    """The canonical IK solution (N, n) of every target ``p`` (N, 3) (SPEC §3; module docstring).

    ``q_drawn`` (N, n) are tuples with ``FK(q_drawn) ≈ p`` (the sampled
    ones); a target where no start — the drawn tuple included — reaches
    ``SOLUTION_TOL`` keeps its drawn tuple.
    """
    f = as_formation(formation)
    q_drawn, _ = check_joint_batch(q_drawn, f.num_joints, "q_drawn")
    if q_drawn.shape[0] == 0:
        return q_drawn.copy()
    q, ok = ik_solutions(f, p, q_drawn)
    alive = ok.copy()
    for j in range(f.num_joints - 1, -1, -1):  # lexicographic from the last joint
        v = np.where(alive, q[:, :, j], -np.inf)
        best = v.max(axis=1, keepdims=True)
        alive &= v >= best - TIE_RAD
    pick = np.argmax(alive, axis=1)  # first remaining candidate (the drawn tuple if it is one)
    out = q[np.arange(q.shape[0]), pick]
    none = ~ok.any(axis=1)
    out[none] = q_drawn[none]
    return out
