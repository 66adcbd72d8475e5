"""Motion-optimality score Val of a formation moving along a route (report §5).

Pure numpy, no Drake: ``motion_score`` takes sampled times and centre-of-mass
positions (and optionally acceleration magnitudes) and returns the report's
four terms (SPEC §5, eqs. 16–21):

* ``Tr``   — trajectory deviation (eq. 16),
* ``V_tr`` — speed deviation (eq. 17),
* ``A_tr`` — (non-)uniformity of motion from accelerations (eqs. 18–20),
* ``T``    — total time of motion,

and ``Val = Tr + V_tr + A_tr + T`` (eq. 21), smaller is better. The terms have
different units, exactly as in the report; ``weighted_val`` offers a weighted
sum beside it, never in place of it.

Where the report leaves a choice, this module decides as follows (every
decision is repeated in the docstring of the function that makes it):

* all distances, lengths and speeds are horizontal (x, y); the route's z (if
  given) is ignored; acceleration magnitudes are 3-D;
* ``d_t`` is the distance to the nearest point of the route *polyline*
  (its segments, not only its vertices) and ``s_t`` the arc-length position of
  that point along the route;
* an excursion opens at the first sample with ``d > d_max`` (exit ``P1``) and
  closes at the first later sample with ``d < d_max`` (return ``P2``); samples
  with ``d == d_max`` neither open nor close one; an excursion still open at
  the end closes at the last sample;
* speed pieces are the ``floor(T / piece_duration)`` full pieces from ``t[0]``
  (a trailing partial piece is dropped), their end points interpolated
  linearly between samples;
* acceleration windows are half-open ``[T_j, T_j + T/m)``, the last one closed;
  an empty window contributes nothing.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ._checks import finite_array, real_number

from .route import route_length, route_segment_lengths

__all__ = [
    "Excursion",
    "MotionScore",
    "SCORE_PARAMETERS",
    "check_score_parameters",
    "distance_to_route",
    "ground_under",
    "motion_score",
    "score_parameters_of",
    "weighted_val",
]

# Relative slack when counting full speed pieces: T / piece_duration computed in
# floating point may land a hair below an integer (0.3 / 0.1 = 2.9999999999999996).
_PIECE_COUNT_RTOL = 1e-9

# Samples × segments handled per block by ``distance_to_route``; bounds the
# temporary arrays to a few tens of MB whatever N and M are.
_BLOCK_ELEMENTS = 1 << 21


@dataclass(frozen=True)
class Excursion:
    """One excursion from the route (report §5, the quantities of eq. 16).

    Attributes:
        exit_index: index of the exit sample ``P1`` (first sample with ``d > d_max``).
        return_index: index of the return sample ``P2`` (first later sample with
            ``d < d_max``), or the last sample if the excursion never closed.
        L_t: ``L_ti`` — route arc length between the projections of ``P1`` and
            ``P2``, ``|s(return) − s(exit)|`` [m].
        R_t: ``R_ti`` — horizontal length of the path travelled from the exit
            sample to the return sample [m].
        D_t: ``D_ti`` — mean distance to the route over the excursion's samples
            with ``d > d_max`` [m].
        closed_at_end: True if the excursion was still open at the last sample.
    """

    exit_index: int
    return_index: int
    L_t: float
    R_t: float
    D_t: float
    closed_at_end: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of plain ints, floats and bools."""
        return {
            "exit_index": int(self.exit_index),
            "return_index": int(self.return_index),
            "L_t": float(self.L_t),
            "R_t": float(self.R_t),
            "D_t": float(self.D_t),
            "closed_at_end": bool(self.closed_at_end),
        }


@dataclass(frozen=True, eq=False)
class MotionScore:
    """The report's motion-optimality score and its details (SPEC §5, eqs. 16–21).

    ``val == tr + v_tr + a_tr + total_time`` (eq. 21), computed in that order.
    Equality is by identity (``eq=False``) because the detail fields are
    numpy arrays; compare fields, or ``to_dict()`` outputs, instead. The
    arrays are read-only.

    Attributes:
        tr: ``Tr``, trajectory deviation (eq. 16) [m].
        v_tr: ``V_tr``, speed deviation (eq. 17) [m/s].
        a_tr: ``A_tr``, acceleration non-uniformity (eq. 20) [m/s²].
        total_time: ``T = t[-1] − t[0]`` [s].
        val: ``Val = Tr + V_tr + A_tr + T`` (eq. 21), mixed units as in the report.
        excursions: the ``n`` excursions of eq. 16, in time order (a tuple).
        piece_speeds: ``v_i`` of eq. 17 for each full piece, shape (m_pieces,) [m/s].
        window_starts: ``T_j`` of eq. 18, shape (num_windows,) [s].
        window_counts: samples in each window, shape (num_windows,).
        window_means: ``A_j`` of eq. 19, shape (num_windows,), NaN for an
            empty window (which eq. 20 skips) [m/s²].
        route_length: ``L_base``, horizontal length of the route [m].
        distance: horizontal length of the travelled path [m].
        mean_speed: ``distance / total_time`` [m/s].
    """

    tr: float
    v_tr: float
    a_tr: float
    total_time: float
    val: float
    excursions: tuple[Excursion, ...]
    piece_speeds: np.ndarray
    window_starts: np.ndarray
    window_counts: np.ndarray
    window_means: np.ndarray
    route_length: float
    distance: float
    mean_speed: float

    @property
    def num_excursions(self) -> int:
        """``n`` of eq. 16."""
        return len(self.excursions)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: floats, ints, lists; an empty window's mean is ``None``."""
        return {
            "tr": float(self.tr),
            "v_tr": float(self.v_tr),
            "a_tr": float(self.a_tr),
            "total_time": float(self.total_time),
            "val": float(self.val),
            "excursions": [e.to_dict() for e in self.excursions],
            "piece_speeds": [float(v) for v in self.piece_speeds],
            "window_starts": [float(v) for v in self.window_starts],
            "window_counts": [int(v) for v in self.window_counts],
            "window_means": [None if math.isnan(v) else float(v) for v in self.window_means],
            "route_length": float(self.route_length),
            "distance": float(self.distance),
            "mean_speed": float(self.mean_speed),
        }


# --------------------------------------------------------------------------- validation


def _route_xy(route: Any) -> np.ndarray:
    arr = finite_array("route", route)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3) or arr.shape[0] < 2:
        raise ValueError(f"route must have shape (M, 2) or (M, 3) with M >= 2, got shape {arr.shape}")
    xy = np.ascontiguousarray(arr[:, :2])
    if not route_length(xy) > 0.0:
        raise ValueError("route must have a positive horizontal length (L_base > 0), got 0")
    return xy


#: The score's parameters besides the route and target speed (SPEC §5, eqs. 16–20):
#: the keywords of :func:`motion_score` and the fields of a scenario's ``ScoreSpec``.
SCORE_PARAMETERS = ("d_max", "piece_duration", "v_max", "num_windows", "a_max")


def score_parameters_of(spec: Any) -> dict[str, Any]:
    """``{name: spec.name}`` for the :data:`SCORE_PARAMETERS` (e.g. of a ``ScoreSpec``)."""
    return {name: getattr(spec, name) for name in SCORE_PARAMETERS}


def check_score_parameters(
    route: Any,
    target_speed: float,
    *,
    d_max: float,
    piece_duration: float,
    v_max: float,
    num_windows: int,
    a_max: float,
) -> tuple[np.ndarray, dict[str, float | int]]:
    """Validate the trajectory-independent arguments of ``motion_score`` (SPEC §5).

    Returns the route's horizontal vertices as an (M, 2) float array and a dict of
    the scalar parameters as plain floats (``num_windows`` as an int). Raises
    ``ValueError`` naming the argument, its value and the allowed range:
    ``route`` (M, 2) or (M, 3), M >= 2, finite, horizontal length > 0;
    ``d_max`` > 0, ``piece_duration`` > 0, ``num_windows`` integer >= 1;
    ``target_speed``, ``v_max``, ``a_max`` >= 0.
    """
    xy = _route_xy(route)
    if isinstance(num_windows, bool) or not isinstance(num_windows, numbers.Integral):
        raise ValueError(f"num_windows must be an integer >= 1, got {num_windows!r}")
    if int(num_windows) < 1:
        raise ValueError(f"num_windows must be an integer >= 1, got {num_windows!r}")
    params: dict[str, float | int] = {
        "target_speed": real_number("target_speed", target_speed, positive=False),
        "d_max": real_number("d_max", d_max, positive=True),
        "piece_duration": real_number("piece_duration", piece_duration, positive=True),
        "v_max": real_number("v_max", v_max, positive=False),
        "num_windows": int(num_windows),
        "a_max": real_number("a_max", a_max, positive=False),
    }
    return xy, params


# --------------------------------------------------------------------------- geometry


def ground_under(p: Any, route: Any) -> tuple[np.ndarray, np.ndarray]:
    """Terrain height under points ``p`` (N, 2|3) and their arc length along the route.

    Course routes run over the terrain at its surface height (their z), so the
    height under a point is the route's z at the nearest route point
    (:func:`distance_to_route`'s ``s_t``, SPEC §5); a route without heights
    (M, 2) is flat ground: 0. Returns ``(z, s)``, each (N,).
    """
    route = np.asarray(route, dtype=float)
    _, s = distance_to_route(np.asarray(p)[:, :2], route)
    if route.ndim != 2 or route.shape[1] < 3:
        return np.zeros(len(s)), s
    cum = np.concatenate([[0.0], np.cumsum(route_segment_lengths(route))])
    return np.interp(s, cum, route[:, 2]), s


def distance_to_route(p: Any, route: Any) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal distance ``d_t`` to the route and arc-length position ``s_t`` (SPEC §5, eq. 16).

    For every point (x, y taken from the first two columns of ``p``, shape (N, 2)
    or (N, 3)), finds the nearest point of the route polyline — over all its
    segments, not only its vertices — and returns ``(d, s)``: ``d[k]`` the
    horizontal distance to it, ``s[k]`` its arc length from the route's first
    vertex. On a tie between segments (e.g. at a corner, or on a route that
    passes the same place twice) the earliest segment wins. Vectorised in
    blocks of samples, so memory stays bounded for N ~ 10^5 and long routes.
    """
    pts = finite_array("p", p)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"p must have shape (N, 2) or (N, 3), got shape {pts.shape}")
    xy = _route_xy(route)
    return _distance_to_route(pts[:, :2], xy)


def _distance_to_route(q: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = xy[:-1]                                   # (S, 2) segment starts
    ab = xy[1:] - a                               # (S, 2)
    seg_len = np.hypot(ab[:, 0], ab[:, 1])        # (S,)
    seg_s0 = np.concatenate(([0.0], np.cumsum(seg_len)[:-1]))
    len2 = seg_len**2
    inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0.0)  # degenerate -> u = 0

    n, n_seg = q.shape[0], a.shape[0]
    d = np.empty(n)
    s = np.empty(n)
    block = max(1, _BLOCK_ELEMENTS // n_seg)
    for lo in range(0, n, block):
        qb = q[lo:lo + block]
        rx = qb[:, None, 0] - a[None, :, 0]       # (B, S)
        ry = qb[:, None, 1] - a[None, :, 1]
        u = np.clip((rx * ab[:, 0] + ry * ab[:, 1]) * inv_len2, 0.0, 1.0)
        dx = rx - u * ab[:, 0]
        dy = ry - u * ab[:, 1]
        dist2 = dx * dx + dy * dy
        j = np.argmin(dist2, axis=1)
        rows = np.arange(qb.shape[0])
        d[lo:lo + block] = np.sqrt(dist2[rows, j])
        s[lo:lo + block] = seg_s0[j] + u[rows, j] * seg_len[j]
    return d, s


# --------------------------------------------------------------------------- the terms


def _excursions(d: np.ndarray, s: np.ndarray, cum: np.ndarray, d_max: float) -> list[Excursion]:
    """Excursions of eq. 16 from per-sample distances (vectorised state machine)."""
    n = d.shape[0]
    code = np.where(d > d_max, 1, np.where(d < d_max, -1, 0))   # 0: d == d_max, keeps the state
    idx = np.where(code != 0, np.arange(n), -1)
    last = np.maximum.accumulate(idx)                           # last deciding sample so far
    state = np.where(last >= 0, code[np.maximum(last, 0)], -1)  # before any: on the route
    out = state == 1
    prev_out = np.concatenate(([False], out[:-1]))
    exits = np.flatnonzero(out & ~prev_out)
    if exits.size == 0:
        return []
    below = np.flatnonzero(code == -1)
    k = np.searchsorted(below, exits, side="right")             # first d < d_max after exit
    closed_at_end = k >= below.size
    below_ext = np.append(below, n - 1)                         # sentinel: the last sample
    returns = below_ext[k]

    above = (d > d_max).astype(float)
    c_cnt = np.concatenate(([0.0], np.cumsum(above)))
    c_sum = np.concatenate(([0.0], np.cumsum(d * above)))
    # Samples of the excursion: exit .. return-1, or exit .. last if never returned.
    stop = np.where(closed_at_end, n, returns)
    counts = c_cnt[stop] - c_cnt[exits]
    means = (c_sum[stop] - c_sum[exits]) / counts              # counts >= 1 (the exit sample)
    lengths = np.abs(s[returns] - s[exits])
    paths = cum[returns] - cum[exits]
    return [
        Excursion(int(e), int(r), float(L), float(R), float(D), bool(c))
        for e, r, L, R, D, c in zip(exits, returns, lengths, paths, means, closed_at_end)
    ]


def _piece_speeds(t: np.ndarray, cum: np.ndarray, piece_duration: float) -> np.ndarray:
    """``v_i`` of eq. 17: path length of each full piece / piece duration."""
    total = t[-1] - t[0]
    m = int(math.floor(total / piece_duration * (1.0 + _PIECE_COUNT_RTOL)))
    if m == 0:
        return np.zeros(0)
    edges = np.minimum(t[0] + piece_duration * np.arange(m + 1), t[-1])
    # The path is piecewise linear between samples, so its length is linear in t
    # there: interpolating the cumulative length gives the exact length between
    # linearly interpolated end points.
    return np.diff(np.interp(edges, t, cum)) / piece_duration


def _windows(t: np.ndarray, accel: np.ndarray, num_windows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``T_j``, sample counts and ``A_j`` of eqs. 18–19 (NaN for an empty window)."""
    total = t[-1] - t[0]
    starts = t[0] + (total / num_windows) * np.arange(num_windows)
    j = np.searchsorted(starts[1:], t, side="right")            # [T_j, T_j+1); last closed
    counts = np.bincount(j, minlength=num_windows)
    sums = np.bincount(j, weights=accel, minlength=num_windows)
    means = np.full(num_windows, np.nan)
    np.divide(sums, counts, out=means, where=counts > 0)
    return starts, counts, means


def motion_score(
    t: Any,
    p: Any,
    route: Any,
    target_speed: float,
    *,
    d_max: float,
    piece_duration: float,
    v_max: float,
    num_windows: int,
    a_max: float,
    accel: Any = None,
) -> MotionScore:
    """Motion-optimality score ``Val`` of a sampled motion along a route (SPEC §5, eqs. 16–21).

    Args:
        t: (N,) sample times [s], strictly increasing, N >= 2.
        p: (N, 3) centre-of-mass positions p_WScm [m].
        route: (M, 2) or (M, 3) reference polyline, M >= 2; only x, y are used.
        target_speed: ``V`` [m/s], >= 0.
        d_max: ``D_max`` of eq. 16 [m], > 0.
        piece_duration: duration ``t`` of a speed piece, eq. 17 [s], > 0.
        v_max: speed tolerance of eq. 17 [m/s], >= 0.
        num_windows: ``m`` of eq. 18, integer >= 1.
        a_max: ``A_max`` of eq. 20 [m/s²], >= 0.
        accel: optional (N,) acceleration magnitudes |a_k| [m/s²], >= 0. If
            omitted they are ``|d²p/dt²|`` (3-D) from ``np.gradient`` applied
            twice over the non-uniform ``t``.

    Definitions (the report's, with its open choices settled):

    * ``T = t[-1] − t[0]``; ``L_base`` = horizontal route length.
    * eq. 16: ``d_t``, ``s_t`` as in ``distance_to_route``. An excursion opens
      at its first sample with ``d > d_max`` (exit) and closes at the first
      later sample with ``d < d_max`` (return; ``d == d_max`` neither opens nor
      closes) or at the last sample. ``L_ti = |s(return) − s(exit)|``,
      ``R_ti`` = horizontal path length from exit to return sample, ``D_ti`` =
      mean ``d`` over the excursion's samples with ``d > d_max``.
      ``Tr = [Σ (L_ti + |R_ti − L_ti|) / L_base] · [Σ D_ti / n]``, 0 if n = 0.
      (Arc length is measured along the route as drawn; a closed route that
      is crossed at its start/end seam gives the long way round.)
    * eq. 17: the ``floor(T / piece_duration)`` consecutive full pieces from
      ``t[0]``; a trailing partial piece is dropped (none at all if
      ``piece_duration > T``). ``v_i`` = horizontal path length of piece ``i``
      (end points interpolated linearly in ``p``) / ``piece_duration``;
      ``V_tr = Σ |V − v_i|`` over pieces with ``|V − v_i| > v_max``.
    * eqs. 18–20: windows ``[T_j, T_j + T/m)``, ``T_j = t[0] + (T/m)·j``, the last
      window closed; ``A_j`` = mean ``accel`` over its samples, empty windows
      skipped; ``A_tr = Σ A_j`` over windows with ``A_j > a_max``.
    * eq. 21: ``Val = Tr + V_tr + A_tr + T`` exactly (mixed units, as the report).

    Raises:
        ValueError: naming the argument, for a wrong shape, N < 2, ``t`` not
            strictly increasing, a non-finite value or a parameter out of range.
    """
    xy, prm = check_score_parameters(
        route, target_speed, d_max=d_max, piece_duration=piece_duration,
        v_max=v_max, num_windows=num_windows, a_max=a_max)
    t_arr = finite_array("t", t)
    if t_arr.ndim != 1 or t_arr.shape[0] < 2:
        raise ValueError(f"t must have shape (N,) with N >= 2, got shape {t_arr.shape}")
    n = t_arr.shape[0]
    if not np.all(np.diff(t_arr) > 0.0):
        k = int(np.argmin(np.diff(t_arr) > 0.0))
        raise ValueError(f"t must be strictly increasing, got t[{k}]={t_arr[k]!r} >= t[{k + 1}]={t_arr[k + 1]!r}")
    p_arr = finite_array("p", p)
    if p_arr.shape != (n, 3):
        raise ValueError(f"p must have shape (N, 3) = ({n}, 3) to match t, got shape {p_arr.shape}")
    if accel is None:
        vel = np.gradient(p_arr, t_arr, axis=0)
        acc = np.linalg.norm(np.gradient(vel, t_arr, axis=0), axis=1)
    else:
        acc = finite_array("accel", accel)
        if acc.shape != (n,):
            raise ValueError(f"accel must have shape (N,) = ({n},) to match t, got shape {acc.shape}")
        if np.any(acc < 0.0):
            raise ValueError(f"accel holds magnitudes and must be >= 0, got min {acc.min()!r}")

    total_time = float(t_arr[-1] - t_arr[0])
    q = p_arr[:, :2]
    step = np.diff(q, axis=0)
    cum = np.concatenate(([0.0], np.cumsum(np.hypot(step[:, 0], step[:, 1]))))
    L_base = route_length(xy)

    # eq. 16
    d, s = _distance_to_route(q, xy)
    excursions = _excursions(d, s, cum, prm["d_max"])
    if excursions:
        spread = sum(e.L_t + abs(e.R_t - e.L_t) for e in excursions) / L_base
        tr = float(spread * (sum(e.D_t for e in excursions) / len(excursions)))
    else:
        tr = 0.0

    # eq. 17
    speeds = _piece_speeds(t_arr, cum, prm["piece_duration"])
    dev = np.abs(prm["target_speed"] - speeds)
    v_tr = float(np.sum(dev[dev > prm["v_max"]]))

    # eqs. 18-20
    starts, counts, means = _windows(t_arr, acc, prm["num_windows"])
    significant = (counts > 0) & (np.nan_to_num(means, nan=-np.inf) > prm["a_max"])
    a_tr = float(np.sum(means[significant]))

    # eq. 21
    val = tr + v_tr + a_tr + total_time
    for arr in (speeds, starts, counts, means):
        arr.setflags(write=False)
    distance = float(cum[-1])
    return MotionScore(
        tr=tr, v_tr=v_tr, a_tr=a_tr, total_time=total_time, val=val,
        excursions=tuple(excursions), piece_speeds=speeds, window_starts=starts,
        window_counts=counts, window_means=means, route_length=L_base,
        distance=distance, mean_speed=distance / total_time)


_TERMS = ("tr", "v_tr", "a_tr", "total_time")


def weighted_val(score: MotionScore, weights: Mapping[str, float]) -> float:
    """A weighted variant of eq. 21: ``Σ w_k · term_k`` over the four terms of ``Val``.

    Offered *beside* ``score.val`` (SPEC §5: keep Val exactly as the report's
    unweighted sum) for studies that want to balance the mixed units, e.g.
    ``{"tr": 1 / D_max, "v_tr": 1 / V, "a_tr": 1 / A_max, "total_time": 1 / T_ref}``.
    Keys are ``"tr"``, ``"v_tr"``, ``"a_tr"``, ``"total_time"``; a missing key
    weighs 1 (so ``weighted_val(s, {}) == s.val``). Raises ``ValueError`` for an
    unknown key or a weight that is not a finite number >= 0.
    """
    unknown = set(weights) - set(_TERMS)
    if unknown:
        raise ValueError(f"weights has unknown keys {sorted(unknown)}; allowed: {list(_TERMS)}")
    total = 0.0
    for key in _TERMS:
        w = real_number(f"weights[{key!r}]", weights.get(key, 1.0), positive=False)
        total += w * float(getattr(score, key))
    return total
