"""Plane fits of a surface patch: the report's eq. (3)–(4) L1 plane and a
support plane found by consensus (SPEC §2 stage 2)."""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["fit_plane_lsq", "fit_plane_l1", "fit_support_plane"]

# --------------------------------------------------------------------------

def _orient(n: np.ndarray, d: float) -> np.ndarray:
    n = n / np.linalg.norm(n)
    n0, n1, n2 = n.tolist()
    out = np.empty(4)
    if n2 < 0 or (n2 == 0 and (n1 < 0 or (n1 == 0 and n0 < 0))):
        np.negative(n, out=out[:3])
        out[3] = -d
    else:
        out[:3] = n
        out[3] = d
    return out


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


def _moments(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean o of the (N, 3) points, their centred coordinates as rows
    Q = (P − o)ᵀ (3, N) and their second moments as rows
    S = (Qx, Qy, Qz, Qx², QxQy, QxQz, Qy², QyQz, Qz²) (9, N): a weighted
    scatter is then one product S @ w (:func:`_weighted_tls`)."""
    o = np.ones(len(P)) @ P / len(P)
    S = np.empty((9, len(P)))
    np.subtract(P.T, o[:, None], out=S[:3])
    x, y, z = S[:3]
    for k, (a, b) in enumerate(((x, x), (x, y), (x, z), (y, y), (y, z), (z, z)), start=3):
        np.multiply(a, b, out=S[k])
    return o, S[:3], S


def _weighted_tls(S: np.ndarray, o: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The weighted total-least-squares plane of :func:`fit_plane_lsq` from the
    moments of :func:`_moments`: the same minimiser of Σ w_i·dist_i², with
    M = Σ w q qᵀ − W c cᵀ (c = Σ w q / W, W = Σ w)."""
    m = S @ w
    W = float(w.sum())
    c = m[:3] / W
    cx, cy, cz = c.tolist()
    sxx, sxy, sxz, syy, syz, szz = m[3:].tolist()
    # M_ij = s_ij − W·(c_i·c_j), in Python floats (the same IEEE operations).
    mxy, mxz, myz = sxy - W * (cx * cy), sxz - W * (cx * cz), syz - W * (cy * cz)
    M = np.array([[sxx - W * (cx * cx), mxy, mxz], [mxy, syy - W * (cy * cy), myz],
                  [mxz, myz, szz - W * (cz * cz)]])
    n = np.linalg.eigh(M)[1][:, 0]
    return _orient(n, -float(n @ (c + o)))


def fit_plane_l1(points: np.ndarray, *, max_iter: int = 50, rel_tol: float = 1e-5,
                 eps: float = 1e-7, warm_start_points: int = 2048,
                 final_iter: int = 2) -> np.ndarray:
    """Plane A x + B y + C z + D = 0 minimising the mean absolute point–plane
    distance, report eq. (3)–(4) (an L1 fit, robust to outliers).

    Start: total least squares (:func:`fit_plane_lsq`). Refinement:
    iteratively reweighted least squares with weights 1/max(|r_i|, eps) — each step is a weighted
    total-least-squares fit, which minimises the majoriser
    Σ r_i²/(2·max(|r_i|, eps)) of Σ |r_i| exactly, so the mean absolute
    distance never increases (a step that would increase it is rejected;
    the weighted scatter of each step is one product with the points'
    precomputed second moments, :func:`_weighted_tls`). The iterations run
    on a deterministic stride subsample of at most ``warm_start_points``
    points until the relative decrease is below ``rel_tol`` (or ``max_iter``
    steps), then ``final_iter`` more steps on all points. ``eps`` [m]
    regularises zero residuals. Returns (A, B, C, D) with a unit normal and
    C ≥ 0.
    """
    P_all = np.asarray(points, dtype=np.float64)
    n_all = len(P_all)
    if n_all > warm_start_points:
        P = P_all[(np.arange(warm_start_points, dtype=np.int64) * n_all) // warm_start_points]
    else:
        P = P_all

    def residuals(plane: np.ndarray, o: np.ndarray, Q: np.ndarray) -> np.ndarray:
        r = plane[:3] @ Q                   # |n·(q + o) + D| without temporaries
        r += o @ plane[:3] + plane[3]
        return np.abs(r, out=r)

    def iterate(moments: tuple, plane: np.ndarray, steps: int) -> np.ndarray:
        o, Q, S = moments
        n = Q.shape[1]
        r = residuals(plane, o, Q)
        f = float(r.sum()) / n              # r.mean(): the same sum and division
        for _ in range(steps):
            w = np.maximum(r, eps)
            new = _weighted_tls(S, o, np.divide(1.0, w, out=w))
            r_new = residuals(new, o, Q)
            f_new = float(r_new.sum()) / n
            if f_new > f:
                break
            done = f - f_new <= rel_tol * max(f, eps)
            plane, r, f = new, r_new, f_new
            if done:
                break
        return plane

    mom = _moments(P)
    plane = _weighted_tls(mom[2], mom[0], np.ones(len(P)))
    plane = iterate(mom, plane, max_iter)
    if P is not P_all:
        plane = iterate(_moments(P_all), plane, final_iter)
    return plane


def _grid_cells(xy: np.ndarray, size: float) -> tuple[np.ndarray, int]:
    """Cell index of each xy point on a square grid of side ``size`` [m]
    spanning the points (cells numbered 0..n−1, row-major), and n."""
    x, y = xy[:, 0], xy[:, 1]
    i = ((x - x.min()) / size).astype(np.int64)
    j = ((y - y.min()) / size).astype(np.int64)
    n_j = int(j.max()) + 1
    return i * n_j + j, (int(i.max()) + 1) * n_j


@functools.lru_cache(maxsize=64)
def _seeded(seed: int) -> tuple[np.random.Generator, dict]:
    """A generator and the state ``numpy.random.default_rng(seed)`` starts
    from (seeding hashes the seed: restoring the state is 3x cheaper)."""
    rng = np.random.default_rng(seed)
    return rng, rng.bit_generator.state


@functools.lru_cache(maxsize=2048)
def _triples(seed: int, M: int, hypotheses: int) -> np.ndarray:
    """The MSAC draws of :func:`fit_support_plane`: ``hypotheses`` triples of
    cell indices in [0, M) from ``numpy.random.default_rng(seed)`` (the same
    draws, from its restored start state; cached: the same arguments draw
    the same triples; read-only)."""
    rng, state = _seeded(seed)
    rng.bit_generator.state = state
    idx = rng.integers(0, M, size=(hypotheses, 3))
    idx.setflags(write=False)
    return idx


def _msac_block(nrm: np.ndarray, d: np.ndarray, cent: np.ndarray, ray: np.ndarray,
                sig_k: np.ndarray, tau_min_m: float
                ) -> tuple[int, float, np.ndarray, np.ndarray]:
    """MSAC cost Σ_c min((r_c/τ_c)², 1) of the planes (nrm, d) (one row each)
    over the cells, τ_c = max(tau_min_m, |n·ū_c|·sig_k_c) with sig_k =
    tau_sigmas·σ_c: (index of the cheapest, its cost, its |r_c| and τ_c)."""
    res = nrm @ cent.T
    res += d[:, None]
    np.abs(res, out=res)
    tau = nrm @ ray.T
    np.abs(tau, out=tau)
    tau *= sig_k
    np.maximum(tau, tau_min_m, out=tau)
    q = res / tau
    np.square(q, out=q)
    cost = np.minimum(q, 1.0, out=q).sum(axis=1)
    k = int(np.argmin(cost))
    return k, float(cost[k]), res[k], tau[k]


def fit_support_plane(points: np.ndarray, sigma: np.ndarray, rays: np.ndarray, *, cell_m: float,
                      tau_min_m: float = 0.003, tau_sigmas: float = 3.0,
                      min_fraction: float = 0.5, max_trend_r2: float = 0.7,
                      max_profile_r2: float = 0.65, profile_min_slope_deg: float = 3.0,
                      min_cell_points: int = 3,
                      hypotheses: int = 128, rel_tol: float = 1e-4, seed: int = 0,
                      confidence: float = 0.99, block: int = 32, l1_steps: int = 3
                      ) -> tuple[np.ndarray, float] | None:
    """The plane the robot walks on, found by consensus (SPEC §2 stage 2,
    issue 15): MSAC on cell centroids, then the eq. (4) L1 fit on the inliers.

    The points are binned into a horizontal grid of ``cell_m`` squares (equal
    areas: the near field, which holds most pixels, does not outvote the far
    field). A cell with at least ``min_cell_points`` points is represented by
    its centroid, whose expected noise across a plane of normal n is
    σ_c = rms(σ_i)·|ū_c·n|/√n_c, with ``sigma`` the per-point depth noise of
    the camera model (σ(z) of :func:`~.geometry.d435_depth_sigma` at each
    point's range) and ū_c the cell's mean unit ray (``rays``: the noise
    moves a point along its ray). A cell is an inlier of a plane when its
    centroid lies within τ_c = max(``tau_min_m``, ``tau_sigmas``·σ_c) of it.
    Up to ``hypotheses`` planes through three random cells (drawn with
    replacement, from ``numpy.random.default_rng(seed)``: deterministic; a
    triple with a repeated cell is dropped) are scored by the MSAC cost
    Σ_c min((r_c/τ_c)², 1) (Torr & Zisserman 2000), ``block`` at a time,
    stopping once the best one's inlier share w, or ``min_fraction`` where
    w is smaller, gives (1 − w³)^k ≤ 1 − ``confidence`` after k hypotheses
    (the adaptive RANSAC bound: a triple of inliers has then been drawn with
    that probability, and with w below ``min_fraction`` a plane holding that
    share would have been drawn with it too; 1 = all of them); when the best
    one's inlier cells are at least ``min_fraction`` of all, their points are
    what the L1 plane of eq. (3)–(4) (:func:`fit_plane_l1`) is fitted to —
    its IRLS limited to ``l1_steps`` steps on the stride subsample and one
    on all inliers (each step lowers the mean absolute distance; the
    consensus has already removed the relief, so the refinement only has
    the within-cell outliers left to discount) — and that plane's inlier
    cells are counted again.

    Returns (plane (A, B, C, D), inlier fraction of the cells) when the
    inliers cover at least ``min_fraction`` of the cells — a dominant support
    plane, such as a floor carrying blocks — and a linear trend in x, y
    explains less than ``max_trend_r2`` of the variance of the cells'
    offsets from it (offsets growing steadily along one direction are the
    treads of a staircase seen from one tread: its slope is the stairs' mean
    incline, SPEC §2), and — on a plane inclined by at least
    ``profile_min_slope_deg`` — the means of the offsets in strips across the
    uphill direction (strips ``cell_m`` wide) explain less than
    ``max_profile_r2`` of their variance (a sawtooth that depends on the
    uphill coordinate alone: treads and risers about the stairs' mid-plane);
    else None (stairs, arcs, a surface without one dominant plane: the
    caller keeps the L1 plane of all points).
    """
    P = np.asarray(points, dtype=np.float64)
    cell, n_cells = _grid_cells(P[:, :2], cell_m)
    cnt = np.bincount(cell, minlength=n_cells).astype(np.float64)
    use = cnt >= min_cell_points
    if int(use.sum()) < 6:
        return None
    safe = np.maximum(cnt, 1.0)
    cent = np.column_stack([np.bincount(cell, weights=P[:, k], minlength=n_cells) / safe
                            for k in range(3)])[use]
    var = np.bincount(cell, weights=np.asarray(sigma, dtype=np.float64) ** 2,
                      minlength=n_cells)[use] / cnt[use]
    ray = np.column_stack([np.bincount(cell, weights=rays[:, k], minlength=n_cells)
                           for k in range(3)])[use]
    ray /= np.maximum(np.linalg.norm(ray, axis=1), 1e-12)[:, None]
    sig_c = np.sqrt(var / cnt[use])
    M = len(cent)
    idx = _triples(int(seed), M, int(hypotheses))
    a = cent[idx[:, 0]]
    (ux, uy, uz), (vx, vy, vz) = (cent[idx[:, 1]] - a).T, (cent[idx[:, 2]] - a).T
    # u × v (repeated cells: no normal, dropped), as np.cross computes it
    nrm = np.column_stack((uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx))
    length = np.linalg.norm(nrm, axis=1)
    ok = length > 1e-12
    if not ok.any():
        return None
    nrm = nrm[ok] / length[ok, None]
    d = -np.einsum("ij,ij->i", nrm, a[ok])
    # Blocks of hypotheses until the best one's inlier share w makes a
    # better all-inlier triple unlikely to be still undrawn: (1 − w³)^k ≤
    # 1 − confidence after k hypotheses (the usual RANSAC bound).
    best_cost, inl = np.inf, None
    sig_k = tau_sigmas * sig_c
    for start in range(0, len(nrm), block):
        k, cost, r_k, tau_k = _msac_block(nrm[start:start + block], d[start:start + block],
                                          cent, ray, sig_k, tau_min_m)
        if cost < best_cost:
            best_cost, inl = cost, r_k <= tau_k
        w = max(float(np.mean(inl)), min_fraction)
        if (1.0 - w ** 3) ** min(start + block, len(nrm)) <= 1.0 - confidence:
            break
    if float(np.mean(inl)) < min_fraction:      # no dominant plane: spare the L1 fit
        return None
    in_cell = np.zeros(n_cells, dtype=bool)
    in_cell[np.flatnonzero(use)[inl]] = True
    sel = in_cell[cell]
    if int(sel.sum()) < 3:
        return None
    plane = fit_plane_l1(P[sel], rel_tol=rel_tol, max_iter=l1_steps, final_iter=1)
    tau = np.maximum(tau_min_m, tau_sigmas * sig_c * np.abs(ray @ plane[:3]))
    frac = float(np.mean(np.abs(cent @ plane[:3] + plane[3]) <= tau))
    if frac < min_fraction:
        return None
    # Offsets that a tilt explains (treads of a staircase: k·h growing along
    # the stairs) mean a staircase or ramp, whose plane is its mean incline.
    off = cent @ plane[:3] + plane[3]
    X = np.column_stack((cent[:, 0] - cent[:, 0].mean(), cent[:, 1] - cent[:, 1].mean(),
                         np.ones(M)))
    beta, *_ = np.linalg.lstsq(X, off, rcond=None)
    ss = float(np.sum((off - off.mean()) ** 2))
    if ss > 0 and 1.0 - float(np.sum((off - X @ beta) ** 2)) / ss >= max_trend_r2:
        return None
    # Offsets that depend on the uphill coordinate alone (a sawtooth about an
    # inclined plane: the treads and risers of stairs) mean a staircase too.
    g = np.hypot(plane[0], plane[1])
    if ss > 0 and np.degrees(np.arctan2(g, plane[2])) >= profile_min_slope_deg:
        s_up = cent[:, :2] @ (-plane[:2] / g)
        b = ((s_up - s_up.min()) / cell_m).astype(np.int64)
        mean_b = np.bincount(b, weights=off) / np.maximum(np.bincount(b), 1)
        if float(np.sum((mean_b[b] - off.mean()) ** 2)) / ss >= max_profile_r2:
            return None
    return plane, frac
