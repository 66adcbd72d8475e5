"""Projected Levenberg–Marquardt refinement of IK answers on the analytic DH model (SPEC §3).

:func:`refine_ik` solves ``FK(q) = p_target`` for a batch of targets from
given starts (the learned network's answer, or fixed starts), staying inside
the joint limits; :func:`refine_single` is the same iteration for one target
in plain Python floats. Used by :class:`~modrob_drake.kinematics.solve.LearnedIkModel`
(the refined learned IK) and by :mod:`~modrob_drake.kinematics.branches`
(all IK solutions of a training target). Numpy only.

Why a batched LM of our own rather than ``scipy.optimize.least_squares``:
scipy solves one problem per call (≈ ms of Python overhead each), the IK is
asked for batches of thousands of 3-equation problems, and every target
needs its own stopping test; one numpy pass per iteration over the whole
batch (``np.linalg.solve`` on (B, n, n)) is ~100× faster.

Single targets (the :class:`~modrob_drake.systems.learned_ik.LearnedIkSystem`
solves one target, two starts, per control update) take the other road:
for ``B ≤ SMALL_BATCH`` rows :func:`refine_ik` runs :func:`refine_single`,
the same iteration in plain Python floats (DH product and Jacobian from
:meth:`~modrob_drake.kinematics.fk.DhChain.end_point_and_jacobian_single`,
closed-form solve of the n×n normal equations) — per-call overheads, not
arithmetic, dominate one 3-joint problem.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .fk import DhChain

__all__ = ["CONVERGED_TOL", "IkResult", "LAMBDA0", "SMALL_BATCH", "check_targets", "refine_ik",
           "refine_single"]

#: A target counts as reached when the working point is this close [m].
CONVERGED_TOL = 1e-6
#: Up to this many rows :func:`refine_ik` (and ``LearnedIkModel.solve``) take the
#: per-row Python path (faster than the batched one for few rows).
SMALL_BATCH = 4
#: Initial LM damping, relative to the squared reach ``L²`` of the chain. 1e-5:
#: from the network's start (manipulator-3, 1000 targets) 3.1 iterations on
#: average instead of 4.2 with 1e-3, the same success from random starts.
LAMBDA0 = 1e-5


@dataclass(frozen=True)
class IkResult:
    """Answer of the IK for a batch of B targets.

    Attributes:
        q: joint angles (B, n) [rad], within the joint limits.
        position_error: ``|FK(q) − p_target|`` (B,) [m] (analytic FK).
        converged: ``position_error ≤ CONVERGED_TOL`` (1e-6 m) (B,).
        iterations: LM iterations spent per target (B,) (0 without refinement).
    """

    q: np.ndarray
    position_error: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray


def check_targets(p_targets) -> np.ndarray:
    """``p_targets`` as a finite float array (B, 3); a single (3,) target becomes (1, 3)."""
    p = np.asarray(p_targets, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"p_targets must have shape (B, 3) or (3,); got {np.shape(p_targets)}")
    if not np.all(np.isfinite(p)):
        raise ValueError("p_targets must be finite")
    return p


def _check_tol(tol) -> float:
    if isinstance(tol, bool) or not isinstance(tol, numbers.Real) or not math.isfinite(tol) \
            or tol <= 0:
        raise ValueError(f"tol must be a finite number > 0 [m]; got {tol!r}")
    return float(tol)


def _check_iters(max_iters) -> int:
    if isinstance(max_iters, bool) or not isinstance(max_iters, numbers.Integral) \
            or max_iters < 0:
        raise ValueError(f"max_iters must be an integer >= 0; got {max_iters!r}")
    return int(max_iters)


def _lm_step(J: list[list[float]], e0: float, e1: float, e2: float, lam: float
             ) -> list[float]:
    """``(JᵀJ + λI)⁻¹ Jᵀe`` for Jacobian columns ``J`` (n × 3), in Python floats.

    Closed form (Cramer's rule on the symmetric normal matrix) for n ≤ 3,
    ``numpy.linalg.solve`` beyond.
    """
    n = len(J)
    if n == 1:
        (a0, a1, a2), = J
        return [(a0 * e0 + a1 * e1 + a2 * e2) / (a0 * a0 + a1 * a1 + a2 * a2 + lam)]
    if n == 2:
        (a0, a1, a2), (b0, b1, b2) = J
        A = a0 * a0 + a1 * a1 + a2 * a2 + lam
        B = a0 * b0 + a1 * b1 + a2 * b2
        D = b0 * b0 + b1 * b1 + b2 * b2 + lam
        g0 = a0 * e0 + a1 * e1 + a2 * e2
        g1 = b0 * e0 + b1 * e1 + b2 * e2
        det = A * D - B * B
        return [(D * g0 - B * g1) / det, (A * g1 - B * g0) / det]
    if n == 3:
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = J
        A = a0 * a0 + a1 * a1 + a2 * a2 + lam
        B = a0 * b0 + a1 * b1 + a2 * b2
        C = a0 * c0 + a1 * c1 + a2 * c2
        D = b0 * b0 + b1 * b1 + b2 * b2 + lam
        F = b0 * c0 + b1 * c1 + b2 * c2
        G = c0 * c0 + c1 * c1 + c2 * c2 + lam
        g0 = a0 * e0 + a1 * e1 + a2 * e2
        g1 = b0 * e0 + b1 * e1 + b2 * e2
        g2 = c0 * e0 + c1 * e1 + c2 * e2
        k00 = D * G - F * F
        k01 = C * F - B * G
        k02 = B * F - C * D
        k11 = A * G - C * C
        k12 = B * C - A * F
        k22 = A * D - B * B
        det = A * k00 + B * k01 + C * k02
        return [(k00 * g0 + k01 * g1 + k02 * g2) / det,
                (k01 * g0 + k11 * g1 + k12 * g2) / det,
                (k02 * g0 + k12 * g1 + k22 * g2) / det]
    Jm = np.array(J)  # (n, 3): rows are the columns of the Jacobian
    return np.linalg.solve(Jm @ Jm.T + lam * np.eye(n), Jm @ np.array([e0, e1, e2])).tolist()


def _single_limits(chain: DhChain) -> tuple[list[float], list[float], float]:
    """Joint limits as lists and the squared reach ``L²`` of ``chain`` (cached on it)."""
    cached = getattr(chain, "_refine_single_limits", None)
    if cached is None:
        L2 = float((chain.num_modules * chain.formation.module.size) ** 2)
        cached = (chain.lower.tolist(), chain.upper.tolist(), L2)
        chain._refine_single_limits = cached
    return cached


def refine_single(chain: DhChain, p_target, q_init, *, tol: float = 1e-7,
                  max_iters: int = 100) -> tuple[np.ndarray, float, int]:
    """:func:`refine_ik` for one target in plain Python floats: ``(q (n,), error [m], iterations)``.

    The same projected Levenberg–Marquardt iteration (SPEC §3 refinement;
    same damping schedule, acceptance and stopping rules) as the batched
    code, for the single-target control-loop case (SPEC §3: ≤ 0.2 ms per
    target): with n = 3 a numpy iteration is ~30 calls on tiny arrays, this
    one a few hundred float operations. Arguments are not validated here
    (:func:`refine_ik` does).
    """
    fk = chain.end_point_and_jacobian_single
    lo, hi, L2 = _single_limits(chain)
    t0, t1, t2 = p_target.tolist() if isinstance(p_target, np.ndarray) else map(float, p_target)
    q_init = q_init.tolist() if isinstance(q_init, np.ndarray) else q_init
    q = [min(max(float(v), l), h) for v, l, h in zip(q_init, lo, hi)]
    lam_min, lam_max = 1e-12 * L2, 1e3 * L2
    lam = LAMBDA0 * L2
    p, J = fk(q)
    e0, e1, e2 = t0 - p[0], t1 - p[1], t2 - p[2]
    err = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    iters = 0
    while iters < max_iters and err > tol and lam <= lam_max:
        dq = _lm_step(J, e0, e1, e2, lam)
        q_try = [min(max(v + d, l), h) for v, d, l, h in zip(q, dq, lo, hi)]
        p_try, J_try = fk(q_try)
        f0, f1, f2 = t0 - p_try[0], t1 - p_try[1], t2 - p_try[2]
        err_try = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        if err_try < err:
            q, J, e0, e1, e2, err = q_try, J_try, f0, f1, f2, err_try
            lam = max(lam / 3.0, lam_min)
        else:
            lam *= 4.0
        iters += 1
    return np.array(q), err, iters


def refine_ik(chain: DhChain, p_targets, q_init, *, tol: float = 1e-7,
              max_iters: int = 100) -> IkResult:
    """Projected Levenberg–Marquardt on ``FK(q) = p_target``, vectorised over the batch (SPEC §3).

    Each iteration solves ``(JᵀJ + λI) Δq = Jᵀ e`` per target (``e = p −
    FK(q)``, ``J`` the analytic DH Jacobian), projects ``q + Δq`` onto the
    joint limits (clamp) and keeps the step only if ``|e|`` decreases
    (then ``λ ← λ/3``, else ``λ ← 4λ``). A target stops when ``|e| ≤ tol``,
    when ``λ`` exceeds ``1e3 L²`` (``L`` the chain's reach: no step helps —
    a local minimum of the distance, e.g. an unreachable target) or after
    ``max_iters``. Never raises for unreachable targets: they return the
    closest configuration found, ``converged=False``. Up to ``SMALL_BATCH``
    rows are solved one by one by :func:`refine_single` (same iteration,
    no numpy overhead).
    """
    if not isinstance(chain, DhChain):
        raise ValueError(f"chain must be a DhChain; got {type(chain).__name__}")
    p_t = check_targets(p_targets)
    q = np.array(q_init, dtype=float, copy=True)
    if q.ndim == 1:
        q = q[None, :]
    if q.shape != (p_t.shape[0], chain.num_joints):
        raise ValueError(f"q_init must have shape ({p_t.shape[0]}, {chain.num_joints}); "
                         f"got {np.shape(q_init)}")
    if not np.all(np.isfinite(q)):
        raise ValueError("q_init must be finite")
    tol = _check_tol(tol)
    max_iters = _check_iters(max_iters)
    lo, hi = chain.lower, chain.upper
    np.clip(q, lo, hi, out=q)
    B, n = q.shape
    if B <= SMALL_BATCH:
        rows = [refine_single(chain, p_t[b], q[b], tol=tol, max_iters=max_iters)
                for b in range(B)]
        err = np.array([r[1] for r in rows])
        return IkResult(q=np.array([r[0] for r in rows]).reshape(B, n), position_error=err,
                        converged=err <= CONVERGED_TOL,
                        iterations=np.array([r[2] for r in rows], dtype=int))
    L2 = (chain.num_modules * chain.formation.module.size) ** 2
    lam_min, lam_max = 1e-12 * L2, 1e3 * L2
    p, J = chain.end_point_and_jacobian(q)
    e = p_t - p
    err = np.linalg.norm(e, axis=1)
    lam = np.full(B, LAMBDA0 * L2)
    iters = np.zeros(B, dtype=int)
    eye = np.eye(n)
    active = err > tol
    for _ in range(max_iters):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        Ja, ea = J[idx], e[idx]
        Jt = np.transpose(Ja, (0, 2, 1))
        A = Jt @ Ja + lam[idx, None, None] * eye
        g = np.einsum("bij,bj->bi", Jt, ea)
        dq = np.linalg.solve(A, g[..., None])[..., 0]
        q_try = np.clip(q[idx] + dq, lo, hi)
        p_try, J_try = chain.end_point_and_jacobian(q_try)
        e_try = p_t[idx] - p_try
        err_try = np.linalg.norm(e_try, axis=1)
        better = err_try < err[idx]
        acc, rej = idx[better], idx[~better]
        q[acc], J[acc], e[acc], err[acc] = q_try[better], J_try[better], e_try[better], \
            err_try[better]
        lam[acc] = np.maximum(lam[acc] / 3.0, lam_min)
        lam[rej] = lam[rej] * 4.0
        iters[idx] += 1
        active = (err > tol) & (lam <= lam_max)
    return IkResult(q=q, position_error=err, converged=err <= CONVERGED_TOL, iterations=iters)
