"""Solving IK with the learned network, and refining its answer (SPEC §3).

:class:`LearnedIk` loads a weights file (``train_ik``), checks it against the
formation, and answers a batch of working-point targets (base frame ``m0``)
with the network's joint angles — optionally refined by
:func:`refine_ik`, a damped least-squares (Levenberg–Marquardt) iteration on
the analytic DH model that starts from the network's answer and stays inside
the joint limits.

Why a batched LM of our own rather than ``scipy.optimize.least_squares``:
scipy solves one problem per call (≈ ms of Python overhead each), the IK is
asked for batches of thousands of 3-equation problems, and every target
needs its own stopping test; one numpy pass per iteration over the whole
batch (``np.linalg.solve`` on (B, n, n)) is ~100× faster.
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass

import numpy as np
import torch

from modrob_drake.formation import Formation, from_name

from .fk import DhChain, as_formation, chain_fk
from .model import Normalization, check_model_matches, load_model_file

__all__ = ["CONVERGED_TOL", "IkResult", "LearnedIk", "check_targets", "refine_ik"]

#: A target counts as reached when the working point is this close [m].
CONVERGED_TOL = 1e-6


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
    closest configuration found, ``converged=False``.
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
    L2 = (chain.num_modules * chain.formation.module.size) ** 2
    lam_min, lam_max = 1e-12 * L2, 1e3 * L2
    p, J = chain.end_point_and_jacobian(q)
    e = p_t - p
    err = np.linalg.norm(e, axis=1)
    lam = np.full(B, 1e-3 * L2)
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


class LearnedIk:
    """The learned IK of one chain formation (SPEC §3): network answer, optionally refined.

    Build with :meth:`load`. ``solve`` takes targets ``p`` (B, 3) of the
    working point (far end of the last module) in the base module frame
    ``m0`` and returns an :class:`IkResult`.
    """

    def __init__(self, model: torch.nn.Module, meta: dict, formation: Formation) -> None:
        self.formation = as_formation(formation)
        check_model_matches(meta, self.formation)
        self.model = model.eval()
        self.meta = meta
        self.normalization = Normalization.from_dict(meta["normalization"])
        self.chain: DhChain = chain_fk(self.formation, "dh")
        self.joint_names = tuple(self.formation.joint_names)
        self.lower = np.asarray(meta["lower"], dtype=float)
        self.upper = np.asarray(meta["upper"], dtype=float)

    @classmethod
    def load(cls, path: str | os.PathLike, formation: Formation | str | None = None
             ) -> "LearnedIk":
        """Load weights written by ``train_ik``; ``ValueError`` if they are not ``formation``'s.

        ``formation`` ``None``: the preset named in the file (default module).
        """
        model, meta = load_model_file(path)
        if formation is None:
            formation = from_name(meta["formation"])
        f = as_formation(formation)
        check_model_matches(meta, f, where=f"{path}: ")
        return cls(model, meta, f)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def training(self) -> dict:
        """Training figures stored in the file (CV curve, chosen epochs, MAE, times)."""
        return dict(self.meta.get("training", {}))

    def predict(self, p_targets) -> np.ndarray:
        """The network's joint angles (B, n) for targets (B, 3), clamped into the limits."""
        p = check_targets(p_targets)
        x = torch.as_tensor(self.normalization.p_in(p), dtype=torch.float32)
        with torch.no_grad():
            y = self.model(x).numpy().astype(float)
        return np.clip(self.normalization.q_out(y), self.lower, self.upper)

    def solve(self, p_targets, *, refine: bool = False, tol: float = 1e-7, max_iters: int = 100,
              q_init=None) -> IkResult:
        """IK of a batch of targets (SPEC §3).

        Args:
            p_targets: working-point targets (B, 3) or (3,) in ``m0`` [m].
            refine: refine with :func:`refine_ik` (LM on the DH model).
            tol: refinement stops at this end-point error [m]
                (``converged`` is always ``error ≤ 1e-6 m``).
            max_iters: refinement iterations at most.
            q_init: start of the refinement (B, n) instead of the network's
                answer (a warm start, e.g. the previous control step's).
        """
        p = check_targets(p_targets)
        tol = _check_tol(tol)
        max_iters = _check_iters(max_iters)
        q0 = self.predict(p) if q_init is None else q_init
        if refine:
            return refine_ik(self.chain, p, q0, tol=tol, max_iters=max_iters)
        q0 = np.clip(np.asarray(q0, dtype=float).reshape(p.shape[0], self.num_joints),
                     self.lower, self.upper)
        err = np.linalg.norm(self.chain.end_point(q0) - p, axis=1)
        return IkResult(q=q0, position_error=err, converged=err <= CONVERGED_TOL,
                        iterations=np.zeros(p.shape[0], dtype=int))
