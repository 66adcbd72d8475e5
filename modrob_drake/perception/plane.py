"""Plane fits of a surface patch: the report's eq. (3)–(4) L1 plane and a
support plane found by consensus (SPEC §2 stage 2)."""

from __future__ import annotations

import numpy as np

__all__ = ["fit_plane_lsq", "fit_plane_l1"]

# --------------------------------------------------------------------------

def _orient(n: np.ndarray, d: float) -> np.ndarray:
    n = n / np.linalg.norm(n)
    if n[2] < 0 or (n[2] == 0 and (n[1] < 0 or (n[1] == 0 and n[0] < 0))):
        n, d = -n, -d
    return np.array([n[0], n[1], n[2], d])


def fit_plane_lsq(points: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Total-least-squares plane (A, B, C, D) (unit normal, C ≥ 0): the normal is
    the eigenvector of the (weighted) scatter matrix with the smallest
    eigenvalue. Minimises Σ w_i · dist_i² — the start for :func:`fit_plane_l1`
    and the comparison for its robustness."""
    P = np.asarray(points, dtype=np.float64)
    o = P[0]
    Q = P - o                           # shift for conditioning
    if weights is None:
        W = float(len(P))
        c = (np.ones(len(P)) @ Q) / W
        M = Q.T @ Q
    else:
        w = np.asarray(weights, dtype=np.float64)
        W = float(w.sum())
        c = (w @ Q) / W
        M = (Q * w[:, None]).T @ Q
    M = M - W * np.outer(c, c)
    _, vecs = np.linalg.eigh(M)
    n = vecs[:, 0]
    return _orient(n, -float(n @ (c + o)))


def fit_plane_l1(points: np.ndarray, *, max_iter: int = 50, rel_tol: float = 1e-5,
                 eps: float = 1e-7, warm_start_points: int = 2048,
                 final_iter: int = 2) -> np.ndarray:
    """Plane A x + B y + C z + D = 0 minimising the mean absolute point–plane
    distance, report eq. (3)–(4) (an L1 fit, robust to outliers).

    Start: total least squares (:func:`fit_plane_lsq`). Refinement:
    iteratively reweighted least squares with weights 1/max(|r_i|, eps) —
    each step is a weighted total-least-squares fit, which minimises the
    majoriser Σ r_i²/(2·max(|r_i|, eps)) of Σ |r_i| exactly, so the mean
    absolute distance never increases (a step that would increase it is
    rejected). The iterations run on a deterministic stride subsample of at
    most ``warm_start_points`` points until the relative decrease is below
    ``rel_tol`` (or ``max_iter`` steps), then ``final_iter`` more steps on all
    points. ``eps`` [m] regularises zero residuals. Returns (A, B, C, D) with
    a unit normal and C ≥ 0.
    """
    P_all = np.asarray(points, dtype=np.float64)
    n_all = len(P_all)
    if n_all > warm_start_points:
        P = P_all[(np.arange(warm_start_points, dtype=np.int64) * n_all) // warm_start_points]
    else:
        P = P_all

    def step(Pts: np.ndarray, plane: np.ndarray, f: float) -> tuple[np.ndarray, float, bool]:
        r = np.abs(Pts @ plane[:3] + plane[3])
        new = fit_plane_lsq(Pts, 1.0 / np.maximum(r, eps))
        f_new = float(np.mean(np.abs(Pts @ new[:3] + new[3])))
        if f_new > f:
            return plane, f, True
        return new, f_new, f - f_new <= rel_tol * max(f, eps)

    plane = fit_plane_lsq(P)
    f = float(np.mean(np.abs(P @ plane[:3] + plane[3])))
    for _ in range(max_iter):
        plane, f, done = step(P, plane, f)
        if done:
            break
    if P is not P_all:
        f = float(np.mean(np.abs(P_all @ plane[:3] + plane[3])))
        for _ in range(final_iter):
            plane, f, done = step(P_all, plane, f)
            if done:
                break
    return plane
