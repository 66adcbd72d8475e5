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

Single targets (the :class:`~modrob_drake.systems.learned_ik.LearnedIkSystem`
solves one target, two starts, per control update) take the other road:
for ``B ≤ SMALL_BATCH`` rows :func:`refine_ik` runs :func:`refine_single`,
the same iteration in plain Python floats (DH product and Jacobian from
:meth:`~modrob_drake.kinematics.fk.DhChain.end_point_and_jacobian_single`,
closed-form solve of the n×n normal equations), and :meth:`LearnedIk.predict`
runs the network as a numpy forward pass (float32, like torch) instead of
torch — per-call overheads, not arithmetic, dominate one 3-joint problem.
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass

import numpy as np
import torch

from modrob_drake.formation import Formation, from_name

from .branches import multistart_starts
from .fk import DhChain, as_formation, chain_fk
from .model import Normalization, check_model_matches, load_model_file

__all__ = ["CONVERGED_TOL", "IkResult", "LearnedIk", "SMALL_BATCH", "check_targets",
           "refine_ik", "refine_single"]

#: A target counts as reached when the working point is this close [m].
CONVERGED_TOL = 1e-6
#: Up to this many rows :func:`refine_ik` and :meth:`LearnedIk.predict` take
#: the per-row Python / numpy path (faster than the batched one for few rows).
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


def _numpy_layers(model: torch.nn.Module, norm: Normalization
                  ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(Wᵀ, b)`` of every ``Linear`` in order, the normalisation folded in, float32.

    The first layer takes the raw position (``W₁ (p − μ)/σ + b₁``), the last
    one gives the angles (``(W_L h + b_L) ⊙ q_half + q_mid``); the products
    are formed in float64, then rounded to float32 (torch's precision).
    """
    layers = [(m.weight.detach().double().numpy().T.copy(), m.bias.detach().double().numpy())
              for m in model.modules() if isinstance(m, torch.nn.Linear)]
    W, b = layers[0]
    layers[0] = (W / norm.p_scale[:, None], b - (norm.p_mean / norm.p_scale) @ W)
    W, b = layers[-1]
    layers[-1] = (W * norm.q_half[None, :], b * norm.q_half + norm.q_mid)
    return [(W.astype(np.float32), b.astype(np.float32)) for W, b in layers]


_NUMPY_ACTIVATIONS = {
    "relu": lambda x: np.maximum(x, np.float32(0.0), out=x),
    "tanh": np.tanh,
    "silu": lambda x: x / (np.float32(1.0) + np.exp(-x)),
}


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
        self._np_layers = _numpy_layers(self.model, self.normalization)
        self._np_act = _NUMPY_ACTIVATIONS[meta["activation"]]
        self._fallback_starts = multistart_starts(self.formation)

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
        """The network's joint angles (B, n) for targets (B, 3), clamped into the limits.

        Up to ``SMALL_BATCH`` targets run through :meth:`predict_numpy`
        (float32 numpy, same weights; agrees with torch to ~1e-6 of the
        normalised output), larger batches through torch.
        """
        return self._predict(check_targets(p_targets))

    def _predict(self, p: np.ndarray) -> np.ndarray:
        if p.shape[0] <= SMALL_BATCH:
            return self._forward_numpy(p)
        x = torch.as_tensor(self.normalization.p_in(p), dtype=torch.float32)
        with torch.no_grad():
            y = self.model(x).numpy().astype(float)
        return np.clip(self.normalization.q_out(y), self.lower, self.upper)

    def predict_numpy(self, p_targets) -> np.ndarray:
        """SPEC §3: :meth:`predict` by a numpy forward pass (eval mode: no dropout)."""
        return self._forward_numpy(check_targets(p_targets))

    def _forward_numpy(self, p: np.ndarray) -> np.ndarray:
        """Angles (B, n), clamped, from raw positions (B, 3): the folded float32 layers."""
        *hidden, (W, b) = self._np_layers
        act = self._np_act
        x = p.astype(np.float32)
        for Wh, bh in hidden:  # np.dot: less per-call overhead than `@` for one row
            x = act(np.dot(x, Wh) + bh)
        y = (np.dot(x, W) + b).astype(float)
        return np.minimum(np.maximum(y, self.lower), self.upper)

    def solve(self, p_targets, *, refine: bool = False, tol: float = 1e-7, max_iters: int = 100,
              q_init=None, fallback: bool = True) -> IkResult:
        """IK of a batch of targets (SPEC §3).

        Args:
            p_targets: working-point targets (B, 3) or (3,) in ``m0`` [m].
            refine: refine with :func:`refine_ik` (LM on the DH model).
            tol: refinement stops at this end-point error [m]
                (``converged`` is always ``error ≤ 1e-6 m``).
            max_iters: refinement iterations at most.
            q_init: start of the refinement (B, n) instead of the network's
                answer (a warm start, e.g. the previous control step's).
            fallback: with ``refine``, a target that does not converge from
                its start is refined again from the ``2^n`` fixed starts of
                :func:`~modrob_drake.kinematics.branches.multistart_starts`,
                one after another until it converges, keeping the closest
                answer — the network's answer near a branch seam can lie in the basin of a
                joint-limit corner (manipulator-3: 2 of 1000 test targets).
                Unreachable targets pay for it; ``False`` skips it.

        Up to ``SMALL_BATCH`` targets take the per-row path (numpy forward
        pass, :func:`refine_single`): ≈ 0.1–0.2 ms per refined target on a
        shared 2-core VM, see ``bench/ik.py``.
        """
        p = check_targets(p_targets)
        tol = _check_tol(tol)
        max_iters = _check_iters(max_iters)
        if refine and q_init is None and p.shape[0] <= SMALL_BATCH:
            q0 = self._forward_numpy(p)
            rows = [refine_single(self.chain, p[b], q0[b], tol=tol, max_iters=max_iters)
                    for b in range(p.shape[0])]
            err = np.array([r[1] for r in rows])
            res = IkResult(q=np.array([r[0] for r in rows]), position_error=err,
                           converged=err <= CONVERGED_TOL,
                           iterations=np.array([r[2] for r in rows], dtype=int))
        elif refine:
            q0 = self._predict(p) if q_init is None else q_init
            res = refine_ik(self.chain, p, q0, tol=tol, max_iters=max_iters)
        if refine:
            return self._fallback(p, res, tol, max_iters) if fallback else res
        q0 = self._predict(p) if q_init is None else q_init
        q0 = np.clip(np.asarray(q0, dtype=float).reshape(p.shape[0], self.num_joints),
                     self.lower, self.upper)
        err = np.linalg.norm(self.chain.end_point(q0) - p, axis=1)
        return IkResult(q=q0, position_error=err, converged=err <= CONVERGED_TOL,
                        iterations=np.zeros(p.shape[0], dtype=int))

    def _fallback(self, p: np.ndarray, res: IkResult, tol: float, max_iters: int) -> IkResult:
        """Refine the unconverged targets of ``res`` from the fixed starts, one start after
        another until each converges; keep the closest answer."""
        q, e = res.q.copy(), res.position_error.copy()
        iters = res.iterations.copy()
        bad = np.flatnonzero(~res.converged)
        for start in self._fallback_starts:
            if bad.size == 0:
                break
            again = refine_ik(self.chain, p[bad], np.tile(start, (bad.size, 1)), tol=tol,
                              max_iters=max_iters)
            iters[bad] += again.iterations
            better = again.position_error < e[bad]
            q[bad[better]], e[bad[better]] = again.q[better], again.position_error[better]
            bad = bad[e[bad] > CONVERGED_TOL]
        return IkResult(q=q, position_error=e, converged=e <= CONVERGED_TOL, iterations=iters)
