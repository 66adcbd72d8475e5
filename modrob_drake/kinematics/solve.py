"""Solving IK with the learned network, and refining its answer (SPEC §3).

:class:`LearnedIkModel` loads a weights file (``train_ik``; its numpy copy, so no
torch is needed), checks it against the formation, and answers a batch of
working-point targets (base frame ``m0``) with the network's joint angles —
a float32 numpy forward pass, like torch's — optionally refined by
:func:`~.refine.refine_ik`, a damped least-squares (Levenberg–Marquardt)
iteration on the analytic DH model that starts from the network's answer and
stays inside the joint limits (:mod:`.refine`).
"""

from __future__ import annotations

import os

import numpy as np

from modrob_drake.formation import Formation, from_name

from .branches import multistart_starts
from .fk import DhChain, as_formation, chain_fk
from .refine import (CONVERGED_TOL, SMALL_BATCH, IkResult, _check_iters, _check_tol,
                     check_targets, refine_ik, refine_single)
from .load import load_ik_weights
from .weights import Layers, Normalization, check_model_matches

__all__ = ["LearnedIkModel"]

def _folded_layers(raw: Layers, norm: Normalization) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(Wᵀ, b)`` of every layer in order, the normalisation folded in, float32.

    The first layer takes the raw position (``W₁ (p − μ)/σ + b₁``), the last
    one gives the angles (``(W_L h + b_L) ⊙ q_half + q_mid``); the products
    are formed in float64, then rounded to float32 (torch's precision).
    """
    layers = [(np.asarray(W, dtype=float).T.copy(), np.asarray(b, dtype=float)) for W, b in raw]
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


class LearnedIkModel:
    """The learned IK of one chain formation (SPEC §3): network answer, optionally refined.

    Build with :meth:`load`. ``solve`` takes targets ``p`` (B, 3) of the
    working point (far end of the last module) in the base module frame
    ``m0`` and returns an :class:`IkResult`.
    """

    def __init__(self, layers: Layers, meta: dict, formation: Formation) -> None:
        """``layers``: the network's ``(W (out, in), b)`` in order (:func:`~.load.load_ik_weights`)."""
        self.formation = as_formation(formation)
        check_model_matches(meta, self.formation)
        self.layers = [(np.asarray(W, dtype=np.float32), np.asarray(b, dtype=np.float32))
                       for W, b in layers]
        self.meta = meta
        self.normalization = Normalization.from_dict(meta["normalization"])
        self.chain: DhChain = chain_fk(self.formation, "dh")
        self.joint_names = tuple(self.formation.joint_names)
        self.lower = np.asarray(meta["lower"], dtype=float)
        self.upper = np.asarray(meta["upper"], dtype=float)
        self._np_layers = _folded_layers(self.layers, self.normalization)
        self._np_act = _NUMPY_ACTIVATIONS[meta["activation"]]
        self._fallback_starts = multistart_starts(self.formation)

    @classmethod
    def load(cls, path: str | os.PathLike, formation: Formation | str | None = None
             ) -> "LearnedIkModel":
        """Load weights written by ``train_ik``; ``ValueError`` if they are not ``formation``'s.

        A ``.pt`` is read from its numpy copy beside it when that is current
        (no torch needed), else with torch; a ``.npz`` directly.
        ``formation`` ``None``: the preset named in the file (default module).
        """
        layers, meta = load_ik_weights(path)
        if formation is None:
            formation = from_name(meta["formation"])
        f = as_formation(formation)
        check_model_matches(meta, f, where=f"{path}: ")
        return cls(layers, meta, f)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def training(self) -> dict:
        """Training figures stored in the file (CV curve, chosen epochs, MAE, times)."""
        return dict(self.meta.get("training", {}))

    def predict(self, p_targets) -> np.ndarray:
        """The network's joint angles (B, n) for targets (B, 3), clamped into the limits.

        A float32 numpy forward pass of the network in eval mode (no
        dropout), the normalisation folded into the first and last layers;
        agrees with torch's forward pass to ~1e-6 of the normalised output.
        """
        return self._forward_numpy(check_targets(p_targets))

    #: The former name of :meth:`predict` (both are the numpy forward pass).
    predict_numpy = predict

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
            q0 = self._forward_numpy(p) if q_init is None else q_init
            res = refine_ik(self.chain, p, q0, tol=tol, max_iters=max_iters)
        if refine:
            return self._fallback(p, res, tol, max_iters) if fallback else res
        q0 = self._forward_numpy(p) if q_init is None else q_init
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
